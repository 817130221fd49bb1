//! Fault injection on the real binary, on a `micro` world: kill -9 at seeded
//! random moments of training, `uvo synth` and `uvo infer`; a full disk
//! (RLIMIT_FSIZE: uvo ignores SIGXFSZ, so that a write fails as it does on
//! a full file system); and the bad inputs of a user's probes. Every case
//! asserts the exit code, the message naming the file or option, and that no
//! earlier output changed (hashes of every file before and after). The counts
//! (kills survived, bad inputs tried, bytes lost) are printed for the record.
#![cfg(unix)]

use crate::faults_support;
use crate::train_support;
use faults_support::*;

use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
use train_support::{micro_world, temp_dir};
use uvo::model::tensor_file::TensorFile;
use uvo::model::Checkpoint;

/// The last step line of a run's metrics log (0 without one).
fn last_logged_step(run: &Path) -> u64 {
    let Ok(text) = std::fs::read_to_string(run.join("metrics.jsonl")) else {
        return 0;
    };
    text.lines()
        .rev()
        .find_map(|l| {
            serde_json::from_str::<serde_json::Value>(l)
                .ok()
                .and_then(|v| v["step"].as_u64())
        })
        .unwrap_or(0)
}

fn tensors(path: &Path) -> BTreeMap<String, uvo::model::tensor_file::StoredTensor> {
    TensorFile::read(path).unwrap().tensors
}

#[test]
fn kill_9_during_training_never_leaves_an_unresumable_run() {
    let dir = temp_dir("faults-train");
    micro_world(&dir.join("w"), 1, 24, 3);
    let reference = uvo(&dir, &train_args("w", "ref", "150"));
    assert!(reference.status.success(), "{}", text(&reference));

    // Kill moments: every third one in the start-up (a random delay from the
    // spawn), the others a few steps into training plus a random delay, so
    // that a loaded machine moves them in time but not out of the run.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(16);
    let (mut kills, mut resumes) = (0, 0);
    for attempt in 0..40 {
        let resume = dir.join("run/last.safetensors").exists();
        let mut args = train_args("w", "run", "150");
        if resume {
            args.push("--resume");
            resumes += 1;
        }
        let before = last_logged_step(&dir.join("run"));
        let target = before + rng.random_range(1..12);
        let delay = Duration::from_millis(rng.random_range(0..400));
        let in_start_up = attempt % 3 == 0;
        let mut child = Command::new(UVO)
            .current_dir(&dir)
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let start = Instant::now();
        let mut finished = None;
        let mut reached: Option<Instant> = None;
        loop {
            if let Some(status) = child.try_wait().unwrap() {
                finished = Some(status);
                break;
            }
            if reached.is_none() && (in_start_up || last_logged_step(&dir.join("run")) >= target) {
                reached = Some(Instant::now());
            }
            if reached.is_some_and(|t| t.elapsed() >= delay) {
                break;
            }
            assert!(
                start.elapsed() < Duration::from_secs(300),
                "attempt {attempt}: no progress in 300 s"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        match finished {
            Some(status) => {
                let mut err = String::new();
                std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
                assert!(
                    status.success(),
                    "attempt {attempt} (resume: {resume}) failed after {kills} kills: {err}"
                );
                break;
            }
            None => {
                child.kill().unwrap();
                child.wait().unwrap();
                kills += 1;
            }
        }
        // Whatever the moment of the kill, the checkpoint left loads.
        let last = dir.join("run/last.safetensors");
        if last.exists() {
            Checkpoint::load(&last).unwrap_or_else(|e| panic!("after kill {kills}: {e:#}"));
        }
        if kills >= 8 {
            let resume = if dir.join("run/last.safetensors").exists() {
                vec!["--resume"]
            } else {
                vec![]
            };
            let done = uvo(&dir, &[train_args("w", "run", "150"), resume].concat());
            assert!(done.status.success(), "{}", text(&done));
            break;
        }
    }
    assert_eq!(kills, 8, "the run finished before 8 kills");
    let (a, b) = (
        tensors(&dir.join("ref/last.safetensors")),
        tensors(&dir.join("run/last.safetensors")),
    );
    assert_eq!(a.len(), b.len());
    for (name, t) in &a {
        assert!(
            b.get(name) == Some(t),
            "tensor {name} differs from the uninterrupted run after {kills} kills"
        );
    }
    assert!(
        temporaries_in(&dir.join("run")).is_empty(),
        "{:?}",
        temporaries_in(&dir.join("run"))
    );
    eprintln!("faults: training survived {kills} kill -9s ({resumes} resumes), final tensors bit-identical to the uninterrupted run");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigint_and_sigterm_checkpoint_and_exit_with_their_codes() {
    let dir = temp_dir("faults-signals");
    micro_world(&dir.join("w"), 1, 24, 3);
    for (signal, code, name) in [
        (libc::SIGINT, 130, "SIGINT"),
        (libc::SIGTERM, 143, "SIGTERM"),
    ] {
        let out = format!("run-{name}");
        let child = Command::new(UVO)
            .current_dir(&dir)
            .args(train_args("w", &out, "100000"))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Signal once training is under way (the first checkpoint is written).
        let start = Instant::now();
        while !dir.join(&out).join("last.safetensors").exists() {
            assert!(
                start.elapsed() < Duration::from_secs(120),
                "no checkpoint after 120 s"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        unsafe { libc::kill(child.id() as libc::pid_t, signal) };
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{name}: {err}");
        assert!(err.contains(name) && err.contains("--resume"), "{err}");
        let resumed = uvo(
            &dir,
            &[
                train_args("w", &out, "100000"),
                vec!["--resume", "--max-seconds", "0"],
            ]
            .concat(),
        );
        assert_eq!(
            resumed.status.code(),
            Some(0),
            "a run stopped by its time limit exits 0: {}",
            text(&resumed)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn kill_9_during_synth_leaves_the_old_world_or_none() {
    let dir = temp_dir("faults-synth");
    let old = uvo(
        &dir,
        &[
            "synth",
            "--out",
            "w",
            "--sequences",
            "2",
            "--frames",
            "20",
            "--size",
            "40x24",
            "--seed",
            "3",
        ],
    );
    assert!(old.status.success(), "{}", text(&old));
    let before = hashes(&dir.join("w"));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut kills = 0;
    for target in ["w", "fresh"] {
        for _ in 0..3 {
            let mut args = vec![
                "synth",
                "--out",
                target,
                "--sequences",
                "3",
                "--frames",
                "400",
                "--size",
                "40x24",
                "--seed",
                "9",
            ];
            if target == "w" {
                args.push("--overwrite");
            }
            let mut child = Command::new(UVO)
                .current_dir(&dir)
                .args(&args)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap();
            std::thread::sleep(Duration::from_millis(rng.random_range(200..2500)));
            child.kill().unwrap();
            child.wait().unwrap();
            kills += 1;
            // The old world is whole; a fresh one is not there at all.
            assert_eq!(bytes_lost(&before, &hashes(&dir.join("w"))), 0);
            assert_eq!(hashes(&dir.join("w")).len(), before.len());
            assert!(
                !dir.join("fresh").exists(),
                "a killed synth left a partial world"
            );
        }
    }
    // Readers refuse what is not a world; the next synth removes the stale temporaries.
    let o = uvo(
        &dir,
        &[
            "infer",
            "--checkpoint",
            "none.safetensors",
            "--data",
            "fresh",
            "--sequences",
            "00",
            "--out",
            "o",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    let again = uvo(
        &dir,
        &[
            "synth", "--out", "other", "--frames", "3", "--size", "40x24",
        ],
    );
    assert!(again.status.success(), "{}", text(&again));
    assert!(
        temporaries_in(&dir).is_empty(),
        "{:?}",
        temporaries_in(&dir)
    );
    eprintln!("faults: synth survived {kills} kill -9s, 0 bytes of the old world lost");
    let _ = std::fs::remove_dir_all(&dir);
}

fn eval(dir: &Path, seq: &str) -> Output {
    uvo(
        dir,
        &[
            "eval",
            "--gt",
            &format!("w/poses/{seq}.txt"),
            "--est",
            &format!("o/{seq}.txt"),
            "--cov",
            &format!("o/{seq}_cov.txt"),
        ],
    )
}

#[test]
fn kill_9_during_infer_is_refused_by_eval() {
    let dir = temp_dir("faults-infer");
    checkpoint_and_world(&dir, 4);
    let args = [
        "infer",
        "--checkpoint",
        "ck.safetensors",
        "--data",
        "w",
        "--sequences",
        "00,01,02,03",
        "--out",
        "o",
        "--chunk",
        "4",
    ];
    let start = Instant::now();
    let full = uvo(&dir, &args);
    assert!(full.status.success(), "{}", text(&full));
    let lifetime = start.elapsed().as_millis() as u64;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let (mut kills, mut refused) = (0, 0);
    for _ in 0..8 {
        let mut child = Command::new(UVO)
            .current_dir(&dir)
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(
            rng.random_range(lifetime / 3..lifetime.max(4)),
        ));
        let _ = child.kill();
        child.wait().unwrap();
        kills += 1;
        // Whatever the moment: a listed sequence evaluates, an unlisted one is refused by name.
        let manifest: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("o/manifest.json")).unwrap()).unwrap();
        for seq in ["00", "01", "02", "03"] {
            let o = eval(&dir, seq);
            if manifest["groups"].get(seq).is_some() {
                assert!(o.status.success(), "{seq}: {}", text(&o));
            } else {
                refused += 1;
                assert_eq!(o.status.code(), Some(1));
                assert!(
                    text(&o).contains(&format!("{seq}.txt")) && text(&o).contains("uvo infer"),
                    "{}",
                    text(&o)
                );
            }
        }
    }
    eprintln!("faults: infer killed {kills} times; eval refused {refused} unfinished sequences by name and read every listed one");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_full_disk_fails_cleanly_and_loses_nothing() {
    let dir = temp_dir("faults-disk");
    checkpoint_and_world(&dir, 1);
    let mut lost = 0;

    // synth: no world appears and no temporary stays.
    let o = uvo_on_full_disk(
        &dir,
        1500,
        &[
            "synth", "--out", "full", "--frames", "10", "--size", "40x24",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains(".png") || text(&o).contains(".txt"),
        "{}",
        text(&o)
    );
    assert!(
        !dir.join("full").exists() && temporaries_in(&dir).is_empty(),
        "{:?}",
        temporaries_in(&dir)
    );

    // infer: the earlier output stays whole and listed.
    let ok = uvo(
        &dir,
        &[
            "infer",
            "--checkpoint",
            "ck.safetensors",
            "--data",
            "w",
            "--sequences",
            "00",
            "--out",
            "o",
        ],
    );
    assert!(ok.status.success(), "{}", text(&ok));
    let before = hashes(&dir.join("o"));
    let o = uvo_on_full_disk(
        &dir,
        1000,
        &[
            "infer",
            "--checkpoint",
            "ck.safetensors",
            "--data",
            "w",
            "--sequences",
            "00",
            "--out",
            "o",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("00"), "{}", text(&o));
    lost += bytes_lost(&before, &hashes(&dir.join("o")));
    assert!(eval(&dir, "00").status.success());
    assert!(temporaries_in(&dir.join("o")).is_empty());

    // train: a checkpoint that cannot be written leaves the last one, and the run resumes to the uninterrupted result.
    let reference = uvo(&dir, &train_args("w", "ref", "12"));
    assert!(reference.status.success(), "{}", text(&reference));
    let first = uvo(
        &dir,
        &[train_args("w", "run", "12"), vec!["--stop-after", "5"]].concat(),
    );
    assert!(first.status.success(), "{}", text(&first));
    let checkpoint = hashes(&dir.join("run"))
        .into_iter()
        .filter(|(p, _)| p.ends_with("last.safetensors"))
        .collect();
    let o = uvo_on_full_disk(
        &dir,
        20_000,
        &[train_args("w", "run", "12"), vec!["--resume"]].concat(),
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("last.safetensors"), "{}", text(&o));
    lost += bytes_lost(&checkpoint, &hashes(&dir.join("run")));
    assert!(
        temporaries_in(&dir.join("run")).is_empty(),
        "{:?}",
        temporaries_in(&dir.join("run"))
    );
    let done = uvo(
        &dir,
        &[train_args("w", "run", "12"), vec!["--resume"]].concat(),
    );
    assert!(done.status.success(), "{}", text(&done));
    assert_eq!(
        tensors(&dir.join("ref/last.safetensors")),
        tensors(&dir.join("run/last.safetensors"))
    );
    assert_eq!(lost, 0);
    eprintln!("faults: full disk for synth, infer and train: clean errors, {lost} bytes lost");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_inputs_are_refused_by_name_and_change_nothing() {
    let dir = temp_dir("faults-input");
    checkpoint_and_world(&dir, 2);
    let run = uvo(&dir, &train_args("w", "run", "3"));
    assert!(run.status.success(), "{}", text(&run));
    // A checkpoint with one NaN weight.
    let mut f = TensorFile::read(&dir.join("ck.safetensors")).unwrap();
    let name = f
        .tensors
        .keys()
        .find(|k| k.ends_with("weight"))
        .unwrap()
        .clone();
    if let Some(uvo::model::tensor_file::StoredTensor::F32(t)) = f.tensors.get_mut(&name) {
        t.data[1] = f32::NAN;
    }
    f.write(&dir.join("nan.safetensors")).unwrap();
    std::fs::write(dir.join("diverging.g2o"), "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nVERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\nFIX 0\nEDGE_SE3:QUAT 0 1 5 0 0 0 0 0 1 1e308 0 0 0 0 0 1e308 0 0 0 0 1e308 0 0 0 1e308 0 0 1e308 0 1e308\n").unwrap();
    let train = |extra: &[&'static str]| -> Vec<String> {
        let mut a: Vec<String> = [
            "train", "--data", "w", "--preset", "micro", "--quiet", "--out", "new-run",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for (flag, default) in [("--train", "00"), ("--steps", "2")] {
            if !extra.contains(&flag) {
                a.extend([flag.to_string(), default.to_string()]);
            }
        }
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<String>>();
    let cases: Vec<(Vec<String>, i32, Vec<&str>)> = vec![
        (
            s(&["synth", "--out", "w", "--frames", "5", "--size", "40x24"]),
            1,
            vec!["--out w", "--overwrite"],
        ),
        (
            s(&[
                "synth",
                "--out",
                "x",
                "--frames",
                "5",
                "--size",
                "100000x100000",
            ]),
            1,
            vec!["--size 100000x100000"],
        ),
        (
            s(&["synth", "--out", "x", "--frames", "0", "--size", "40x24"]),
            1,
            vec!["--frames"],
        ),
        (
            train(&["--val", "00"]),
            1,
            vec!["--val", "\"00\"", "--train"],
        ),
        (train(&["--train", "00,00"]), 1, vec!["--train", "twice"]),
        (train(&["--mirror", "2"]), 1, vec!["--mirror"]),
        (train(&["--mirror=-0.5"]), 1, vec!["--mirror"]),
        (train(&["--reverse", "5"]), 1, vec!["--reverse"]),
        (train(&["--jitter=-1"]), 1, vec!["--jitter"]),
        (train(&["--lr", "-1"]), 1, vec!["--lr must be positive"]),
        (train(&["--steps", "0"]), 1, vec!["--steps"]),
        (
            train(&["--batch", "4000", "--seq-len", "20"]),
            1,
            vec!["images", "--batch", "over this adapter's limit"],
        ),
        (train(&["--train", "07"]), 1, vec!["--train", "\"07\""]),
        (
            s(&[
                "train", "--data", "w", "--train", "00", "--preset", "micro", "--steps", "3",
                "--out", "run",
            ]),
            1,
            vec!["run", "--resume"],
        ),
        (
            s(&[
                "train", "--data", "w", "--train", "00", "--preset", "micro", "--steps", "3",
                "--lr", "0.1", "--out", "run", "--resume",
            ]),
            1,
            vec!["lr"],
        ),
        (
            s(&[
                "infer",
                "--checkpoint",
                "nan.safetensors",
                "--data",
                "w",
                "--sequences",
                "00",
                "--out",
                "o",
            ]),
            1,
            vec!["nan.safetensors", &name, "non-finite"],
        ),
        (
            s(&[
                "train",
                "--data",
                "w",
                "--train",
                "00",
                "--preset",
                "micro",
                "--steps",
                "2",
                "--batch",
                "2",
                "--seq-len",
                "4",
                "--init-encoder",
                "nan.safetensors",
                "--out",
                "new-run",
            ]),
            1,
            vec!["nan.safetensors", "non-finite"],
        ),
        (
            s(&["posegraph", "--in", "diverging.g2o", "--out-poses", "p.txt"]),
            1,
            vec!["diverging.g2o:4", "information", "1e100"],
        ),
        (
            train(&[
                "--lr",
                "1e30",
                "--max-bad-steps",
                "2",
                "--batch",
                "2",
                "--seq-len",
                "4",
                "--steps",
                "10",
            ]),
            3,
            vec!["NaN/Inf", "--lr"],
        ),
    ];
    let mut tried = 0;
    let mut lost = 0;
    for (args, code, needles) in &cases {
        let before = hashes(&dir);
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = uvo(&dir, &argv);
        let out = text(&o);
        assert_eq!(
            o.status.code(),
            Some(*code),
            "uvo {}: {out}",
            args.join(" ")
        );
        for n in needles {
            assert!(
                out.contains(n),
                "uvo {}: the message does not name {n:?}: {out}",
                args.join(" ")
            );
        }
        assert!(!out.contains("panicked"), "uvo {}: {out}", args.join(" "));
        let after = hashes(&dir);
        lost += bytes_lost(&before, &after);
        // Nothing of the earlier files changed; a refused command wrote nothing but (at most) a new run folder's start.
        let new: Vec<&PathBuf> = after
            .keys()
            .filter(|p| !before.contains_key(*p) && !p.starts_with(dir.join("new-run")))
            .collect();
        assert!(new.is_empty(), "uvo {}: wrote {new:?}", args.join(" "));
        let _ = std::fs::remove_dir_all(dir.join("new-run"));
        tried += 1;
    }
    assert_eq!(lost, 0);
    eprintln!(
        "faults: {tried} bad inputs refused with their exit codes and messages, {lost} bytes lost"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_world_changed_since_synth_is_refused() {
    let dir = temp_dir("faults-changed-world");
    checkpoint_and_world(&dir, 1);
    std::fs::remove_file(dir.join("w/sequences/00/image_2/000029.png")).unwrap();
    let o = uvo(
        &dir,
        &[
            "infer",
            "--checkpoint",
            "ck.safetensors",
            "--data",
            "w",
            "--sequences",
            "00",
            "--out",
            "o",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("synth.json")
            && text(&o).contains("29 images")
            && text(&o).contains("30 frames"),
        "{}",
        text(&o)
    );
    assert!(!dir.join("o").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
