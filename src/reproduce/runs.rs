//! The training runs of a reproduction, one per loss and seed, each in
//! `DIR/runs/LOSS-seedS`. A finished run whose recorded options match is
//! reused (also one trained by `uvo train` outside the reproduction, with
//! the same options); an unfinished one is resumed; one recorded with other
//! options is refused, naming what differs (it is not deleted).

use super::data::DataSplit;
use super::plan::{Evaluated, TrainPlan};
use crate::gpu::Gpu;
use crate::ops::loss_config::LossKind;
use crate::train::run_folder::{
    check_resume_options, check_warmup_options, data_fingerprint, warmup_checkpoint_path,
};
use crate::train::state::TrainState;
use crate::train::trainer::{
    average_checkpoint_path, best_checkpoint_path, decisive, last_checkpoint_path,
};
use crate::train::{train, AxisWeights, TrainOptions};
use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

impl TrainedModel {
    /// The run's folder name, `LOSS-seedS`.
    pub fn run_name(&self) -> String {
        format!("{}-seed{}", self.loss, self.seed)
    }
}

/// The four losses of Table I, in the paper's order of the methods they stand for.
pub const LOSSES: [LossKind; 4] = [
    LossKind::Mse,
    LossKind::Nll,
    LossKind::MseComposed,
    LossKind::Uvo,
];

#[derive(Clone, Debug, Serialize)]
pub struct TrainedModel {
    pub loss: String,
    pub seed: u64,
    pub run_dir: PathBuf,
    /// The parameters `evaluated` names: `best.safetensors` (by validation
    /// t_rel) when there is one, else `last`; or `average.safetensors`. None
    /// for a run known only from its record (a finished run of an earlier
    /// session whose checkpoint was not kept: its recorded predictions stand
    /// for it).
    pub checkpoint: Option<PathBuf>,
    pub evaluated: Evaluated,
    pub steps: u64,
    pub best_step: Option<u64>,
    /// The step of the scored parameters: the best's, or the last (the
    /// final average's, whose validation is the run's last).
    pub scored_step: Option<u64>,
    /// Training seconds over every invocation of the run.
    pub train_seconds: f64,
    /// Finished by an earlier `uvo reproduce` and reused as it was.
    pub reused: bool,
    pub command: String,
}

pub fn train_options(
    split: &DataSplit,
    plan: &TrainPlan,
    preset: &str,
    encoder: Option<&Path>,
    loss: LossKind,
    seed: u64,
    runs_dir: &Path,
) -> TrainOptions {
    let mut o = TrainOptions::new(
        &split.root,
        split.train.clone(),
        split.val.clone(),
        runs_dir.join(format!("{loss}-seed{seed}")),
    );
    o.preset = preset.to_string();
    o.loss = loss;
    o.steps = Some(plan.steps);
    o.batch = plan.batch;
    o.seq_len = plan.seq_len;
    o.window = plan.window;
    o.lr = plan.lr;
    o.warmup_steps = plan.warmup_steps;
    o.validate_every = plan.validate_every;
    o.checkpoint_every = plan.checkpoint_every;
    o.seed = seed;
    o.resize = split.resize;
    o.clip_norm = plan.clip_norm;
    o.final_lr_fraction = plan.final_lr_fraction;
    o.jitter = plan.jitter;
    o.mirror_probability = plan.mirror_probability;
    o.mean_warmup = plan.mean_warmup;
    o.ema_decay = plan.ema_decay;
    o.bn_refresh_batches = plan.bn_refresh_batches;
    o.select_after = plan.select_after;
    if plan.standardised_squared_losses && matches!(loss, LossKind::Mse | LossKind::MseComposed) {
        o.axis_weights = AxisWeights::Standardised;
    }
    o.init_encoder = encoder.map(Path::to_path_buf);
    o
}

/// The `uvo train` command line with the same options.
pub fn train_command(o: &TrainOptions) -> String {
    let mut optional = String::new();
    if o.axis_weights == AxisWeights::Standardised {
        optional.push_str(" --axis-weights standardised");
    }
    if let Some(e) = &o.init_encoder {
        optional.push_str(&format!(" --init-encoder {}", e.display()));
    }
    if o.mean_warmup > 0 {
        optional.push_str(&format!(" --mean-warmup {}", o.mean_warmup));
    }
    if o.max_frame_skip > 1 {
        optional.push_str(&format!(" --max-frame-skip {}", o.max_frame_skip));
    }
    if o.turn_balance > 0.0 {
        optional.push_str(&format!(" --turn-balance {}", o.turn_balance));
    }
    if o.ema_decay > 0.0 {
        optional.push_str(&format!(" --ema-decay {}", o.ema_decay));
    }
    if o.bn_refresh_batches > 0 {
        optional.push_str(&format!(" --bn-refresh-batches {}", o.bn_refresh_batches));
    }
    if o.select_after > 0 {
        optional.push_str(&format!(" --select-after {}", o.select_after));
    }
    if o.resize {
        optional.push_str(" --resize");
    }
    format!(
        "uvo train --data {} --train {} --val {} --preset {} --loss {} --steps {} --batch {} --seq-len {} --window {} --lr {} --seed {} \
         --checkpoint-every {} --validate-every {} --clip-norm {} --warmup {} --final-lr-fraction {} --jitter {} --mirror {} --reverse {}{optional} --out {}",
        o.data.display(),
        o.train.join(","),
        o.val.join(","),
        o.preset,
        o.loss,
        o.steps.unwrap_or(0),
        o.batch,
        o.seq_len,
        o.window,
        o.lr,
        o.seed,
        o.checkpoint_every,
        o.validate_every,
        o.clip_norm,
        o.warmup_steps,
        o.final_lr_fraction,
        o.jitter,
        o.mirror_probability,
        o.reverse_probability,
        o.out.display()
    )
}

enum Recorded {
    None,
    Other(String),
    Same { total_steps: u64 },
}

/// What `run` holds: nothing, a run of `opts` (compared as `--resume`
/// compares them: the data by its fingerprint wherever it lies, the run
/// folder and encoder path not at all), or a run of other options.
fn recorded(run: &Path, opts: &TrainOptions) -> Result<Recorded> {
    let path = run.join("config.json");
    if !path.is_file() {
        return Ok(Recorded::None);
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let saved: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let fingerprint = data_fingerprint(&opts.data, &opts.train);
    if let Err(e) = check_resume_options(run, &decisive(opts), Some(&fingerprint)) {
        if !kept_what_select_after_keeps(run, opts, &saved, &fingerprint) {
            return Ok(Recorded::Other(format!("{e:#}")));
        }
    }
    let total_steps = saved
        .get("total_steps")
        .and_then(|v| v.as_u64())
        .with_context(|| format!("{}: no total_steps", path.display()))?;
    Ok(Recorded::Same { total_steps })
}

/// Whether `run` is a finished run of `opts` but for a smaller
/// `--select-after` whose kept best came after `opts.select_after` anyway:
/// the training is the same, and the best of all its eligible validations,
/// lying after the threshold, is also the best of those after it, so the
/// run is the one `opts` would train.
fn kept_what_select_after_keeps(
    run: &Path,
    opts: &TrainOptions,
    saved: &serde_json::Value,
    fingerprint: &str,
) -> bool {
    let saved_select_after = match saved.pointer("/options/select_after") {
        None => 0,
        Some(v) => match v.as_u64() {
            Some(n) => n,
            None => return false,
        },
    };
    if saved_select_after >= opts.select_after {
        return false;
    }
    let mut as_trained = opts.clone();
    as_trained.select_after = saved_select_after;
    if check_resume_options(run, &decisive(&as_trained), Some(fingerprint)).is_err() {
        return false;
    }
    let Some(total_steps) = saved.get("total_steps").and_then(|v| v.as_u64()) else {
        return false;
    };
    TrainState::load(&run.join("last.json"))
        .is_ok_and(|s| s.step >= total_steps && s.best_step.is_some_and(|b| b > opts.select_after))
}

/// The finished run of `opts` in `run` (its folder, or its record), its
/// `evaluated` parameters the ones scored.
fn finished_model(
    run: &Path,
    opts: &TrainOptions,
    reused: bool,
    evaluated: Evaluated,
) -> Result<TrainedModel> {
    let state = TrainState::load(&run.join("last.json"))?;
    let (candidates, scored_step) = match evaluated {
        Evaluated::Best => (
            vec![best_checkpoint_path(run), last_checkpoint_path(run)],
            state.best_step,
        ),
        Evaluated::FinalAverage => (vec![average_checkpoint_path(run)], Some(state.step)),
    };
    let checkpoint = candidates.into_iter().find(|p| p.is_file());
    if evaluated == Evaluated::FinalAverage && checkpoint.is_none() && !reused {
        // Trained here just now: the average must be there.
        bail!(
            "{}: no average.safetensors after training; the run keeps no weight average (--ema-decay 0)",
            run.display()
        );
    }
    Ok(TrainedModel {
        loss: opts.loss.to_string(),
        seed: opts.seed,
        run_dir: run.to_path_buf(),
        checkpoint,
        evaluated,
        steps: state.step,
        best_step: state.best_step,
        scored_step,
        train_seconds: state.seconds,
        reused,
        command: train_command(opts),
    })
}

/// A run of the same seed and options but another loss that saved the end
/// of its mean warm-up, which this run can start from (it is the same for
/// every loss, so the result is the run trained from scratch).
fn warmup_source(opts: &TrainOptions) -> Option<PathBuf> {
    if opts.mean_warmup == 0 {
        return None;
    }
    let runs = opts.out.parent()?;
    let fingerprint = data_fingerprint(&opts.data, &opts.train);
    LOSSES
        .iter()
        .filter(|l| **l != opts.loss)
        .map(|l| runs.join(format!("{l}-seed{}", opts.seed)))
        .find(|dir| {
            warmup_checkpoint_path(dir).is_file()
                && check_warmup_options(dir, &decisive(opts), Some(&fingerprint)).is_ok()
        })
}

/// Whether `run` holds a finished run of `opts`.
fn finished(run: &Path, opts: &TrainOptions) -> Result<bool> {
    Ok(match recorded(run, opts)? {
        Recorded::Same { total_steps } => {
            TrainState::load(&run.join("last.json")).is_ok_and(|s| s.step >= total_steps)
        }
        _ => false,
    })
}

/// What to do with a run that is not finished.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Unfinished {
    Train,
    /// Leave it (`--no-training`): `train_or_reuse` returns `None`.
    Skip,
}

/// Trains the run of `opts`, or reuses / resumes what an earlier
/// reproduction left: the finished run in its folder, else the finished
/// run's record in `record` (the reproduction's own `runs/LOSS-seedS`, kept
/// in the repository with its predictions), else the unfinished run resumed.
pub fn train_or_reuse(
    gpu: &Arc<Gpu>,
    opts: &TrainOptions,
    record: &Path,
    unfinished: Unfinished,
    evaluated: Evaluated,
) -> Result<Option<TrainedModel>> {
    let run = &opts.out;
    let mut o = opts.clone();
    // A run recorded as finished stands, whatever its folder holds now:
    // nothing (a fresh clone), or a start trained again only for its
    // warm-up (tools/reproduce-small-lanes.sh).
    if record != run.as_path() && !finished(run, opts)? && finished(record, opts)? {
        eprintln!(
            "uvo reproduce: reusing the recorded run {} ({} holds no finished run)",
            record.display(),
            run.display()
        );
        return finished_model(record, opts, true, evaluated).map(Some);
    }
    match recorded(run, opts)? {
        Recorded::Same { total_steps } => {
            let state = TrainState::load(&run.join("last.json")).ok();
            if state.as_ref().is_some_and(|s| s.step >= total_steps) {
                eprintln!("uvo reproduce: reusing the finished run {}", run.display());
                return finished_model(run, opts, true, evaluated).map(Some);
            }
            o.resume = last_checkpoint_path(run).is_file() && state.is_some();
        }
        Recorded::Other(why) => {
            // Hours of training may be in it: the user decides, not reproduce.
            bail!(
                "{} holds a training run of other options than this reproduction's ({why}); move or remove it, or choose another --out",
                run.display()
            );
        }
        Recorded::None => {}
    }
    if unfinished == Unfinished::Skip {
        eprintln!(
            "uvo reproduce: {} is not finished; left as it is (--no-training)",
            run.display()
        );
        return Ok(None);
    }
    if !o.resume && run.exists() {
        // A run that never wrote a checkpoint: nothing to continue.
        std::fs::remove_dir_all(run)
            .with_context(|| format!("{}: cannot remove the unfinished run", run.display()))?;
    }
    if !o.resume {
        o.from_warmup = warmup_source(&o);
    }
    eprintln!(
        "uvo reproduce: training {} (loss {}, seed {}, {} steps){}",
        run.display(),
        o.loss,
        o.seed,
        o.steps.unwrap_or(0),
        match (&o.from_warmup, o.resume) {
            (_, true) => ", resumed".to_string(),
            (Some(w), _) => format!(", from the warm-up of {}", w.display()),
            _ => String::new(),
        }
    );
    let outcome = train(gpu, &o).with_context(|| format!("training {}", run.display()))?;
    if outcome.interrupted {
        bail!("training {} was interrupted at step {} of {}; run the same `uvo reproduce` again to continue", run.display(), outcome.step, outcome.total_steps);
    }
    finished_model(run, opts, false, evaluated).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reproduce::plan::{Scale, ScalePlan};
    use clap::{Args, FromArgMatches};

    fn parsed(command: &str) -> TrainOptions {
        let words: Vec<&str> = command.split_whitespace().skip(1).collect();
        let matches = TrainOptions::augment_args(clap::Command::new("train"))
            .try_get_matches_from(words)
            .unwrap_or_else(|e| panic!("{command}: {e}"));
        let mut o = TrainOptions::from_arg_matches(&matches).unwrap();
        o.progress = false;
        o
    }

    /// The report's `uvo train` lines are what the reproduction ran: parsed
    /// by `uvo train`'s own parser they give the same options, for every scale and loss.
    #[test]
    fn train_commands_parse_back_to_the_options_they_print() {
        let split = DataSplit {
            source: "synthetic".into(),
            root: "/data/world".into(),
            train: vec!["00".into(), "01".into()],
            val: vec!["02".into()],
            test: vec!["03".into()],
            loop_root: "/data/loops".into(),
            loops: vec!["00".into()],
            unseen: None,
            resize: true,
            commands: vec![],
            render_seconds: 0.0,
        };
        for scale in [Scale::Micro, Scale::Quick, Scale::Small, Scale::Full] {
            let plan = ScalePlan::new(scale);
            let encoder = plan
                .train
                .needs_encoder
                .then(|| Path::new("/enc.safetensors"));
            for loss in LOSSES {
                let o = train_options(
                    &split,
                    &plan.train,
                    "small",
                    encoder,
                    loss,
                    3,
                    Path::new("/runs"),
                );
                assert_eq!(parsed(&train_command(&o)), o, "{scale:?} {loss}");
            }
        }
        let small = ScalePlan::new(Scale::Small);
        let o = train_options(
            &split,
            &small.train,
            "small",
            Some(Path::new("/e")),
            LossKind::Mse,
            1,
            Path::new("/r"),
        );
        assert_eq!(o.axis_weights, AxisWeights::Standardised);
        let o = train_options(
            &split,
            &small.train,
            "small",
            Some(Path::new("/e")),
            LossKind::Uvo,
            1,
            Path::new("/r"),
        );
        assert_eq!(
            (
                o.axis_weights,
                o.mean_warmup,
                o.ema_decay,
                o.bn_refresh_batches,
                o.select_after
            ),
            (AxisWeights::Deepvo, 800, 0.995, 32, 1200)
        );
    }

    /// The options of a 1600-step run in `out` (on no world: only compared).
    fn options_of_1600_steps(out: &str) -> TrainOptions {
        let mut o = TrainOptions::new(
            Path::new("/no/such/world"),
            vec!["00".into()],
            vec!["01".into()],
            PathBuf::from(out),
        );
        o.steps = Some(1600);
        o
    }

    /// A run folder holding `as_trained`'s finished (or not) run with its
    /// best at `best_step`.
    fn run_folder(
        name: &str,
        as_trained: &TrainOptions,
        step: u64,
        best_step: Option<u64>,
    ) -> PathBuf {
        let run =
            std::env::temp_dir().join(format!("uvo-select-after-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&run);
        std::fs::create_dir_all(&run).unwrap();
        let config = serde_json::json!({ "options": decisive(as_trained), "total_steps": 1600 });
        std::fs::write(run.join("config.json"), config.to_string()).unwrap();
        let mut state = TrainState::fresh(as_trained.seed);
        state.step = step;
        state.best_step = best_step;
        state.best_score = best_step.map(|_| 1.0);
        state.save(&run.join("last.json")).unwrap();
        run
    }

    /// A finished run trained before `--select-after` stands for the run
    /// with it only where its kept best already lies after the threshold.
    #[test]
    fn a_run_without_select_after_stands_where_its_best_came_after_the_threshold() {
        let mut now = options_of_1600_steps("/r/uvo-seed1");
        now.mean_warmup = 800;
        now.select_after = 1200;
        let mut before = now.clone();
        before.select_after = 0;
        let check = |run: &Path, opts: &TrainOptions| {
            let saved: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).unwrap())
                    .unwrap();
            kept_what_select_after_keeps(run, opts, &saved, "fingerprint")
        };
        let late = run_folder("late", &before, 1600, Some(1440));
        assert!(check(&late, &now));
        assert!(matches!(
            recorded(&late, &now).unwrap(),
            Recorded::Same { .. }
        ));
        let early = run_folder("early", &before, 1600, Some(880));
        assert!(
            !check(&early, &now),
            "its best is not among those after step 1200"
        );
        assert!(
            matches!(recorded(&early, &now).unwrap(), Recorded::Other(why) if why.contains("select_after"))
        );
        let at_threshold = run_folder("at", &before, 1600, Some(1200));
        assert!(
            !check(&at_threshold, &now),
            "step 1200 itself is not after it"
        );
        let unfinished = run_folder("unfinished", &before, 1440, Some(1440));
        assert!(
            !check(&unfinished, &now),
            "a later validation could still have won"
        );
        let mut other_lr = before.clone();
        other_lr.lr = 5e-4;
        let other = run_folder("other-lr", &other_lr, 1600, Some(1440));
        assert!(!check(&other, &now), "another option differs too");
        let mut stricter = now.clone();
        stricter.select_after = 1400;
        let from_stricter = run_folder("stricter", &stricter, 1600, Some(1440));
        assert!(
            !check(&from_stricter, &now),
            "a larger threshold may have passed over this one's best"
        );
        for run in [late, early, at_threshold, unfinished, other, from_stricter] {
            let _ = std::fs::remove_dir_all(run);
        }
    }

    /// The tables score the parameters the plan names, at their step: the
    /// best at its step, or the final average at the last step; a record
    /// without the file stands by its predictions, a run trained here
    /// without its average is an error.
    #[test]
    fn the_scored_checkpoint_is_the_one_the_plan_evaluates() {
        let o = options_of_1600_steps("/r/uvo-seed2");
        let run = run_folder("scored", &o, 1600, Some(1440));
        std::fs::write(best_checkpoint_path(&run), b"best").unwrap();
        let best = finished_model(&run, &o, true, Evaluated::Best).unwrap();
        assert_eq!(best.checkpoint, Some(best_checkpoint_path(&run)));
        assert_eq!((best.best_step, best.scored_step), (Some(1440), Some(1440)));
        let without = finished_model(&run, &o, true, Evaluated::FinalAverage).unwrap();
        assert_eq!(without.checkpoint, None, "best is not the average");
        assert!(finished_model(&run, &o, false, Evaluated::FinalAverage).is_err());
        std::fs::write(average_checkpoint_path(&run), b"average").unwrap();
        let average = finished_model(&run, &o, false, Evaluated::FinalAverage).unwrap();
        assert_eq!(average.checkpoint, Some(average_checkpoint_path(&run)));
        assert_eq!(
            (average.best_step, average.scored_step),
            (Some(1440), Some(1600))
        );
        let _ = std::fs::remove_dir_all(run);
    }
}
