//! `uvo reproduce` end to end at the CI-sized `micro` scale: a tiny world,
//! four losses x two seeds of a few steps, every table, figure and the JSON;
//! then a second run that must reuse every finished training run.

use std::path::{Path, PathBuf};
use uvo::reproduce::plan::Scale;
use uvo::reproduce::{reproduce, ReproduceOptions, ReproduceOutcome};

fn finite(v: &serde_json::Value, what: &str) -> f64 {
    let x = v
        .as_f64()
        .unwrap_or_else(|| panic!("{what}: not a number: {v}"));
    assert!(x.is_finite(), "{what}: {x}");
    x
}

fn check_stat(v: &serde_json::Value, what: &str) {
    finite(&v["mean"], what);
    finite(&v["spread"], &format!("{what} spread"));
}

/// The runs train in `RUNS` beside `out`, as `--runs` puts them outside the
/// repository; `out/runs` keeps their records.
fn options(out: &Path) -> ReproduceOptions {
    ReproduceOptions {
        out: out.to_path_buf(),
        kitti: None,
        encoder: None,
        runs: Some(runs_of(out)),
        scale: Scale::Micro,
        seeds: 2,
        evaluate: None,
        no_training: false,
        command_line: "uvo reproduce --scale micro --seeds 2".into(),
    }
}

fn runs_of(out: &Path) -> PathBuf {
    out.with_extension("runs")
}

/// The report and the numbers of a reproduction whose runs all finished.
fn written(o: ReproduceOutcome) -> (PathBuf, PathBuf) {
    match o {
        ReproduceOutcome::Written { report, json, .. } => (report, json),
        ReproduceOutcome::Unfinished { not_finished, .. } => {
            panic!("runs not finished: {not_finished:?}")
        }
    }
}

#[test]
fn micro_reproduction_writes_every_table_with_finite_numbers_and_resumes() {
    let out = std::env::temp_dir().join(format!("uvo-test-reproduce-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(runs_of(&out));
    let (report, json) = written(reproduce(&options(&out)).unwrap());
    let md = std::fs::read_to_string(&report).unwrap();
    // The runs trained outside the report: no checkpoint of theirs in its table.
    let runs_dir = runs_of(&out).display().to_string();
    assert!(
        md.lines()
            .all(|l| !(l.contains(&runs_dir) && l.contains(".safetensors"))),
        "the report names a checkpoint in {runs_dir}"
    );
    for heading in [
        "## Table I",
        "## Table II",
        "## Table III",
        "## The weighting figure",
        "## Summary",
        "## Commands",
        "## Timing",
    ] {
        assert!(md.contains(heading), "report lacks {heading}");
    }
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();

    let rows = j["table1"]["rows"].as_array().unwrap();
    let losses: Vec<&str> = rows.iter().map(|r| r["loss"].as_str().unwrap()).collect();
    assert_eq!(losses, ["mse", "nll", "mse-composed", "uvo", "baseline"]);
    let tests = j["table1"]["sequences"].as_array().unwrap().len();
    assert_eq!(tests, 2);
    for r in &rows[..4] {
        assert_eq!(r["sequences"].as_array().unwrap().len(), tests);
        for c in r["sequences"]
            .as_array()
            .unwrap()
            .iter()
            .chain([&r["average"], &r["pooled"]])
        {
            check_stat(&c["t_rel_pct"], "t_rel");
            check_stat(&c["r_deg_per_100m"], "r_rel");
            assert!(
                c["t_rel_pct"]["mean"].as_f64().unwrap() > 0.0,
                "a trained model's t_rel is not exactly 0"
            );
        }
    }
    finite(&rows[4]["average"]["t_rel_pct"]["mean"], "baseline t_rel");

    let t2 = &j["table2"];
    assert_eq!(t2["rows"].as_array().unwrap().len(), 3, "k = 1, 2, 3");
    for r in t2["rows"].as_array().unwrap() {
        assert_eq!(r["axes"].as_array().unwrap().len(), 6);
        for a in r["axes"].as_array().unwrap() {
            for f in [
                "uvo_out_of_range_pct",
                "fixed_out_of_range_pct",
                "uvo_mean_width",
                "fixed_mean_width",
            ] {
                let x = finite(&a[f]["mean"], f);
                assert!(x >= 0.0);
            }
        }
    }
    assert!(
        out.join("figures/coverage.png").is_file() && out.join("figures/coverage.svg").is_file()
    );

    let points = j["weighting"]["points"].as_array().unwrap();
    assert!(points.len() >= 3);
    for p in points {
        finite(&p["uvo_mahalanobis"]["mean"], "uvo term");
        finite(&p["mse_composed"]["mean"], "mse-composed term");
        finite(&p["precision_translation"]["mean"], "precision");
    }
    assert!(
        (points[0]["precision_rotation"]["mean"].as_f64().unwrap() - 1.0).abs() < 1e-9,
        "normalised to one step"
    );
    for f in [
        "weighting_precision.png",
        "weighting_loss.png",
        "weighting_precision.svg",
        "weighting_loss.svg",
    ] {
        assert!(out.join("figures").join(f).is_file(), "{f}");
    }

    let tables3 = j["table3"].as_array().unwrap();
    assert_eq!(tables3.len(), 2, "one loop-closure table per uvo seed");
    let loops: Vec<&serde_json::Value> = tables3
        .iter()
        .flat_map(|t| t["sequences"].as_array().unwrap())
        .collect();
    assert!(!loops.is_empty());
    for q in loops {
        assert!(q["error"].is_null(), "loop closure failed: {}", q["error"]);
        let rows = q["rows"].as_array().unwrap();
        assert_eq!(rows.len(), 3);
        for r in rows {
            for f in [
                "unaligned_t_pct",
                "unaligned_r_deg_per_100m",
                "aligned_t_pct",
                "aligned_r_deg_per_100m",
            ] {
                finite(&r[f], f);
            }
        }
    }
    assert_eq!(j["models"].as_array().unwrap().len(), 8);
    assert!(j["models"]
        .as_array()
        .unwrap()
        .iter()
        .all(|m| m["reused"] == false));

    // Table II for the nll models too, and the consistency of steps and windows.
    assert_eq!(j["table2_nll"]["loss"], "nll");
    let rows2 = j["table2_consistency"].as_array().unwrap();
    assert_eq!(rows2.len(), 2 * 5, "nll and uvo, windows 1..5");
    for r in rows2 {
        let nees = finite(&r["nees_6d"]["mean"], "NEES");
        assert!(nees > 0.0);
        assert_eq!(r["coverage_1sigma_pct"].as_array().unwrap().len(), 6);
    }
    assert!(out.join("figures/coverage_nll.png").is_file());

    // The unseen world's Table I and the paired differences.
    let unseen_rows = j["table1_unseen"]["rows"].as_array().unwrap();
    assert_eq!(unseen_rows.len(), 5);
    finite(
        &unseen_rows[3]["pooled"]["t_rel_pct"]["mean"],
        "unseen uvo t_rel",
    );
    for paired in [&j["paired_test"], &j["paired_unseen"]] {
        let against: Vec<&str> = paired
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["against"].as_str().unwrap())
            .collect();
        assert_eq!(against, ["mse", "nll", "mse-composed"]);
        for r in paired.as_array().unwrap() {
            assert_eq!(r["seeds"].as_array().unwrap().len(), 2);
            check_stat(&r["t_rel_pct"], "paired t_rel");
        }
    }

    // summary.json: one record per run, whose predictions and ground truth are on disk.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let runs = summary["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 8);
    for r in runs {
        let predictions = Path::new(r["predictions"].as_str().unwrap());
        for seq in j["table1"]["sequences"].as_array().unwrap() {
            let seq = seq.as_str().unwrap();
            assert!(
                predictions.join(format!("{seq}.txt")).is_file(),
                "{seq} of {r}"
            );
            assert!(predictions.join(format!("{seq}_cov.txt")).is_file());
            assert!(predictions.join(format!("{seq}_global_cov.txt")).is_file());
        }
        finite(&r["test"]["t_rel_pct"], "summary t_rel");
        finite(&r["test"]["baseline_t_rel_pct"], "summary baseline");
        assert_eq!(
            r["pairs"].as_u64(),
            Some(12),
            "3 steps of batch 1 x 4 pairs"
        );
        let is_uvo = r["loss"] == "uvo";
        assert_eq!(r["checkpoint"].is_string(), is_uvo, "{r}");
        assert!(r["learned"].is_boolean());
    }
    let gt = Path::new(summary["gt"].as_str().unwrap());
    assert_eq!(
        std::fs::read_dir(gt).unwrap().count(),
        5,
        "every sequence's ground truth"
    );

    // Run again: the world and every training run are reused, the numbers agree.
    let (_, json2) = written(reproduce(&options(&out)).unwrap());
    let j2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json2).unwrap()).unwrap();
    assert!(j2["models"]
        .as_array()
        .unwrap()
        .iter()
        .all(|m| m["reused"] == true));
    assert_eq!(j2["split"]["render_seconds"].as_f64(), Some(0.0));
    assert_eq!(j2["table1"]["rows"], j["table1"]["rows"]);

    // A fresh clone: the runs' folder is gone, only the records and the
    // predictions are kept. Nothing is trained; the same tables come back.
    std::fs::remove_dir_all(runs_of(&out)).unwrap();
    let mut from_records = options(&out);
    from_records.no_training = true;
    let (_, json3) = written(reproduce(&from_records).unwrap());
    let j3: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json3).unwrap()).unwrap();
    assert!(!runs_of(&out).join("mse-seed0").exists(), "nothing trained");
    for key in [
        "table1",
        "table1_unseen",
        "table2",
        "table2_nll",
        "table2_consistency",
    ] {
        assert_eq!(j3[key], j[key], "{key} from the records");
    }
    let kept: Vec<bool> = j3["summary"]["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["checkpoint"].is_string())
        .collect();
    assert_eq!(
        kept.iter().filter(|k| **k).count(),
        2,
        "the uvo seeds' parameters: {kept:?}"
    );

    // A run neither in the runs' folder nor recorded: listed, no tables.
    std::fs::remove_dir_all(out.join("runs/nll-seed1")).unwrap();
    let report_before = std::fs::read(&report).unwrap();
    match reproduce(&from_records).unwrap() {
        ReproduceOutcome::Unfinished {
            recorded,
            not_finished,
            ..
        } => {
            assert_eq!(not_finished, ["nll-seed1"]);
            assert_eq!(recorded.len(), 7, "{recorded:?}");
        }
        ReproduceOutcome::Written { .. } => panic!("written without nll-seed1"),
    }
    assert_eq!(
        std::fs::read(&report).unwrap(),
        report_before,
        "the report is kept as it was"
    );
    // Recorded predictions without their record's checkpoint cannot be made again: said so.
    let predictions = out.join("predictions/mse-seed0/test");
    let first = std::fs::read_dir(&predictions)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "txt"))
        .unwrap();
    std::fs::remove_file(&first).unwrap();
    let mut manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(predictions.join("manifest.json")).unwrap()).unwrap();
    let name = first
        .file_stem()
        .unwrap()
        .to_string_lossy()
        .split('_')
        .next()
        .unwrap()
        .to_string();
    manifest["groups"].as_object_mut().unwrap().remove(&name);
    std::fs::write(predictions.join("manifest.json"), manifest.to_string()).unwrap();
    let e = format!("{:#}", reproduce(&from_records).err().expect("refused"));
    assert!(
        e.contains("mse-seed0") && e.contains("not on this machine"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_kitti_root_without_the_papers_sequences_or_poses_is_a_clear_error() {
    let root =
        std::env::temp_dir().join(format!("uvo-test-reproduce-kitti-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let err = uvo::reproduce::data::kitti_split(&root)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no sequences/ folder"), "{err}");
    for n in (0..=10)
        .map(|i| format!("{i:02}"))
        .chain(["13".to_string()])
    {
        std::fs::create_dir_all(root.join("sequences").join(n)).unwrap();
    }
    let err = uvo::reproduce::data::kitti_split(&root)
        .unwrap_err()
        .to_string();
    assert!(err.contains("sequences 15 are missing"), "{err}");
    std::fs::create_dir_all(root.join("sequences/15")).unwrap();
    std::fs::create_dir_all(root.join("poses")).unwrap();
    for i in 0..=9 {
        std::fs::write(root.join(format!("poses/{i:02}.txt")), "").unwrap();
    }
    let err = uvo::reproduce::data::kitti_split(&root)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("ground-truth poses missing")
            && err.contains("poses/10.txt")
            && !err.contains("poses/09.txt"),
        "{err}"
    );
    std::fs::write(root.join("poses/10.txt"), "").unwrap();
    let split = uvo::reproduce::data::kitti_split(&root).unwrap();
    assert_eq!(
        (split.train.len(), split.val, split.test, split.loops),
        (
            7,
            vec!["07".to_string()],
            vec!["08".to_string(), "09".into(), "10".into()],
            vec!["13".to_string(), "15".into()]
        )
    );
    let _ = std::fs::remove_dir_all(&root);
}
