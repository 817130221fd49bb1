//! Faults of outputs, round two: two writers on one output (the second is
//! refused at once naming the first, whose result is byte for byte a solo
//! run's), links planted where a temporary will be, a person's files named
//! like temporaries, a full disk under commands with several outputs,
//! outputs that are inputs, configs over the machine's memory (under
//! `ulimit -v`), and inputs whose numbers overflow, each under a time limit.
//! The counts (races, probes, bytes lost) are printed for the record.
#![cfg(unix)]

use crate::faults_support;
use crate::train_support;
use faults_support::*;
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};
use train_support::temp_dir;
use uvo::model::tensor_file::TensorFile;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// Starts `args` in `dir`, stops it (SIGSTOP) once it holds the lock of
/// `locked` (its pid in the lock file), runs `args` again beside it, lets
/// the first go on and returns both outcomes.
fn race(dir: &Path, locked: &str, args: &[&str]) -> (Output, Output) {
    let first = uvo_command(dir, args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = first.id();
    let lock = dir.join(format!(".{locked}.uvo-lock"));
    let start = Instant::now();
    while std::fs::read_to_string(&lock)
        .ok()
        .map(|t| t.trim().to_string())
        != Some(pid.to_string())
    {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "uvo {args:?} took no lock on {locked} in 60 s"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    // SAFETY: signalling our own child.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGSTOP) };
    let second = uvo(dir, args);
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGCONT) };
    let first = first.wait_with_output().unwrap();
    let refusal = text(&second);
    assert_eq!(second.status.code(), Some(1), "{args:?}: {refusal}");
    assert!(
        refusal.contains(&format!("in use by uvo process {pid}")),
        "{args:?}: the refusal does not name the holder {pid}: {refusal}"
    );
    (first, second)
}

/// The same files with the same bytes under both folders.
fn assert_same_files(a: &Path, b: &Path, what: &str) {
    let (x, y) = (relative_hashes(a), relative_hashes(b));
    assert!(!x.is_empty(), "{what}: {} is empty", a.display());
    assert_eq!(x, y, "{what}: the raced result differs from the solo run");
}

#[test]
fn a_second_writer_is_refused_and_the_first_writes_what_it_would_alone() {
    let dir = temp_dir("faults-race");
    checkpoint_and_world(&dir, 1);
    let (solo, raced) = (dir.join("solo"), dir.join("raced"));
    let w = dir.join("w");
    let ck = dir.join("ck.safetensors");
    let (w, ck) = (w.to_str().unwrap(), ck.to_str().unwrap());
    let (gt, est) = (
        data("kitti00/00_gt.txt"),
        data("kitti00/00_orbslam2_stereo.txt"),
    );
    let graph = data("posegraph/sphere2500.g2o");
    let (gt, est, graph) = (
        gt.to_str().unwrap(),
        est.to_str().unwrap(),
        graph.to_str().unwrap(),
    );
    let train = train_args(w, "run", "6");
    let cases: Vec<(&str, &str, Vec<&str>)> = vec![
        (
            "synth",
            "world",
            vec![
                "synth", "--out", "world", "--frames", "40", "--size", "40x24", "--seed", "2",
            ],
        ),
        ("train", "run", train),
        (
            "infer",
            "o",
            vec![
                "infer",
                "--checkpoint",
                ck,
                "--data",
                w,
                "--sequences",
                "00",
                "--out",
                "o",
            ],
        ),
        (
            "eval",
            "report.md",
            vec![
                "eval",
                "--gt",
                gt,
                "--est",
                est,
                "--plots",
                "figs",
                "--report",
                "report.md",
            ],
        ),
        (
            "posegraph",
            "p.txt",
            vec![
                "posegraph",
                "--in",
                graph,
                "--iters",
                "3",
                "--out-g2o",
                "g.g2o",
                "--out-poses",
                "p.txt",
            ],
        ),
    ];
    let mut races = 0;
    for (name, locked, args) in &cases {
        for d in [&solo, &raced] {
            let _ = std::fs::remove_dir_all(d);
            std::fs::create_dir_all(d).unwrap();
        }
        let alone = uvo(&solo, args);
        assert!(alone.status.success(), "{name}: {}", text(&alone));
        let (first, _) = race(&raced, locked, args);
        assert!(first.status.success(), "{name}: {}", text(&first));
        races += 1;
        match *name {
            // Training logs its speed (in the metrics and the checkpoint's
            // run state): its tensors and its config are its result.
            "train" => {
                let tensors = |d: &Path| {
                    TensorFile::read(&d.join("run/last.safetensors"))
                        .unwrap()
                        .tensors
                };
                assert!(
                    tensors(&solo) == tensors(&raced),
                    "train: the tensors differ from the solo run's"
                );
                assert_eq!(
                    std::fs::read(solo.join("run/config.json")).unwrap(),
                    std::fs::read(raced.join("run/config.json")).unwrap(),
                    "train: config.json differs from the solo run's"
                );
            }
            _ => assert_same_files(&solo, &raced, name),
        }
        assert!(
            temporaries_in(&raced).is_empty(),
            "{name}: {:?}",
            temporaries_in(&raced)
        );
    }
    eprintln!("faults: {races} races (synth, train, infer, eval, posegraph): every second writer refused naming the first; every first result equal to a solo run's");
    let _ = std::fs::remove_dir_all(&dir);
}

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap();
}

/// Three poses 1 m apart and their two step covariances (6 numbers a line).
fn small_trajectory(dir: &Path) {
    write(
        &dir.join("p.txt"),
        "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 1\n1 0 0 0 0 1 0 0 0 0 1 2\n",
    );
    write(
        &dir.join("c.txt"),
        "1e-2 1e-2 1e-2 1e-4 1e-4 1e-4\n1e-2 1e-2 1e-2 1e-4 1e-4 1e-4\n",
    );
}

/// `uvo propagate` of [`small_trajectory`] into `out`.
fn propagate_to(dir: &Path, out: &str) -> Output {
    uvo(
        dir,
        &[
            "propagate",
            "--poses",
            "p.txt",
            "--cov",
            "c.txt",
            "--out",
            out,
        ],
    )
}

#[test]
fn planted_links_and_a_persons_temporaries_are_left_alone() {
    let dir = temp_dir("faults-links");
    small_trajectory(&dir);
    std::fs::create_dir_all(dir.join("out")).unwrap();
    write(&dir.join("victim.txt"), "precious");
    // The temporary name of earlier releases, planted before the exec.
    let mut cmd = std::process::Command::new("sh");
    cmd.current_dir(&dir).args([
        "-c",
        &format!(
            "ln -s ../victim.txt out/.prop.txt.tmp$$ && exec {UVO} propagate --poses p.txt --cov c.txt --out out/prop.txt"
        ),
    ]);
    let o = within(cmd, Duration::from_secs(60));
    assert!(o.status.success(), "{}", text(&o));
    // The output itself a link: the link is replaced, what it points at is not written.
    std::os::unix::fs::symlink("../victim.txt", dir.join("out/link.txt")).unwrap();
    let o = propagate_to(&dir, "out/link.txt");
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read_to_string(dir.join("victim.txt")).unwrap(),
        "precious"
    );
    let link = std::fs::symlink_metadata(dir.join("out/link.txt")).unwrap();
    assert!(link.file_type().is_file());
    assert_eq!(
        std::fs::read(dir.join("out/link.txt")).unwrap(),
        std::fs::read(dir.join("out/prop.txt")).unwrap()
    );

    // The sweep: a person's files named like temporaries stay; uvo's own
    // stale temporary of a dead process goes.
    let par = dir.join("par");
    std::fs::create_dir_all(par.join(".thesis.tmp999999")).unwrap();
    write(&par.join(".thesis.tmp999999/ch1.txt"), "chapter one");
    write(&par.join(".notes.txt.tmp999999"), "notes");
    write(&par.join(".x.uvo-tmp.999999.notours"), "not ours either");
    let stale = par.join(".world.uvo-tmp.999999999.0badcafe");
    write(&stale, "left by a killed uvo");
    std::fs::File::options()
        .write(true)
        .open(&stale)
        .unwrap()
        .set_modified(std::time::SystemTime::UNIX_EPOCH + Duration::from_secs(1_000_000_000))
        .unwrap();
    let before = hashes(&par);
    let o = uvo(
        &dir,
        &[
            "synth",
            "--out",
            "par/world",
            "--frames",
            "3",
            "--size",
            "40x24",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(!stale.exists(), "the stale uvo temporary stayed");
    let after = hashes(&par);
    let lost = bytes_lost(
        &before.into_iter().filter(|(p, _)| *p != stale).collect(),
        &after,
    );
    assert_eq!(lost, 0, "the sweep removed a person's files");
    eprintln!("faults: 2 planted links not followed, 3 look-alike files kept by the sweep, {lost} bytes lost");
    let _ = std::fs::remove_dir_all(&dir);
}

const V: &str = "VERTEX_SE3:QUAT";
const E: &str = "EDGE_SE3:QUAT";

/// Three vertices in a row, two edges of `info` on the diagonal, the second `dx` long.
fn line_graph(dx: f64, info: &str) -> String {
    let i = format!("{info} 0 0 0 0 0 {info} 0 0 0 0 {info} 0 0 0 {info} 0 0 {info} 0 {info}");
    format!(
        "{V} 0 0 0 0 0 0 0 1\n{V} 1 1.1 0 0 0 0 0 1\n{V} 2 1.9 0.1 0 0 0 0 1\nFIX 0\n{E} 0 1 1 0 0 0 0 0 1 {i}\n{E} 1 2 {dx} 0 0 0 0 0 1 {i}\n"
    )
}

#[test]
fn a_full_disk_leaves_every_output_of_posegraph_and_eval_as_it_was() {
    let dir = temp_dir("faults-disk-multi");
    let mut lost = 0;

    // posegraph: the g2o file (staged first) fits under the limit, the poses do not.
    write(&dir.join("old.g2o"), &line_graph(1.0, "100"));
    write(&dir.join("new.g2o"), &line_graph(1.5, "100"));
    let solve = |dir: &Path, input: &str, g: &str, p: &str| {
        uvo(
            dir,
            &["posegraph", "--in", input, "--out-g2o", g, "--out-poses", p],
        )
    };
    let o = solve(&dir, "new.g2o", "scratch.g2o", "scratch.txt");
    assert!(o.status.success(), "{}", text(&o));
    let poses_len = std::fs::metadata(dir.join("scratch.txt")).unwrap().len();
    let g2o_len = std::fs::metadata(dir.join("scratch.g2o")).unwrap().len();
    assert!(g2o_len < poses_len, "{g2o_len} {poses_len}");
    let o = solve(&dir, "old.g2o", "A.g2o", "B.txt");
    assert!(o.status.success(), "{}", text(&o));
    let before = hashes(&dir);
    let o = uvo_on_full_disk(
        &dir,
        g2o_len,
        &[
            "posegraph",
            "--in",
            "new.g2o",
            "--out-g2o",
            "A.g2o",
            "--out-poses",
            "B.txt",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("B.txt") && text(&o).contains("ulimit -f"),
        "{}",
        text(&o)
    );
    lost += bytes_lost(&before, &hashes(&dir));
    assert!(
        temporaries_in(&dir).is_empty(),
        "{:?}",
        temporaries_in(&dir)
    );

    // eval: over an earlier report and its figures, the new ones fail part-way.
    let (gt, est) = (
        data("kitti00/00_gt.txt"),
        data("kitti00/00_orbslam2_stereo.txt"),
    );
    let (gt, est) = (gt.to_str().unwrap(), est.to_str().unwrap());
    let args = |e: &'static str| -> Vec<String> {
        [
            "eval",
            "--gt",
            gt,
            "--est",
            e,
            "--plots",
            "figs",
            "--report",
            "report.md",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let shifted: String = std::fs::read_to_string(est)
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            v[3] += 0.5;
            v.iter().map(f64::to_string).collect::<Vec<_>>().join(" ") + "\n"
        })
        .collect();
    write(&dir.join("shifted.txt"), &shifted);
    let run = |a: &[String]| uvo(&dir, &a.iter().map(String::as_str).collect::<Vec<_>>());
    let earlier = run(&args("shifted.txt"));
    assert!(earlier.status.success(), "{}", text(&earlier));
    let sizes: Vec<u64> = hashes(&dir.join("figs")).values().map(|v| v.0).collect();
    let limit = *sizes.iter().min().unwrap();
    let mut new_args = args("shifted.txt");
    new_args[4] = est.to_string();
    let before = hashes(&dir);
    let argv: Vec<&str> = new_args.iter().map(String::as_str).collect();
    let o = uvo_on_full_disk(&dir, limit, &argv);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("ulimit -f"), "{}", text(&o));
    lost += bytes_lost(&before, &hashes(&dir));
    assert!(temporaries_in(&dir.join("figs")).is_empty() && temporaries_in(&dir).is_empty());
    assert_eq!(lost, 0);
    eprintln!("faults: full disk for posegraph (two outputs) and eval (figures and report): exit 1 naming the limit, {lost} bytes lost");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A network config with one field changed from micro's.
fn config_with(dir: &Path, name: &str, field: &str) -> String {
    let base = "image_height = 24\nimage_width = 40\nconv_widths = [5, 6, 7, 7, 9, 9, 10, 10, 11]\nlstm_hidden = 13\nlstm_layers = 2\nfc_width = 9\n";
    let key = field.split(" =").next().unwrap();
    let text: String = base
        .lines()
        .map(|l| {
            if l.starts_with(key) {
                field.to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    write(&dir.join(name), &text);
    name.to_string()
}

#[test]
fn bounds_overflows_and_outputs_that_are_inputs_are_refused_in_time() {
    let dir = temp_dir("faults-bounds");
    let mut probes = 0;
    let mut lost = 0;
    let refused = |o: &Output, needles: &[&str]| {
        assert_eq!(o.status.code(), Some(1), "{}", text(o));
        for n in needles {
            assert!(text(o).contains(n), "does not name {n:?}: {}", text(o));
        }
        assert!(
            !text(o).contains("panicked") && !text(o).contains("memory allocation"),
            "{}",
            text(o)
        );
    };

    // Configs over the memory of a 2 GB address space: refused, not aborted.
    let wide = config_with(
        &dir,
        "wide.toml",
        "conv_widths = [5, 6, 7, 7, 9, 9, 10, 10, 4000000000]",
    );
    let deep = config_with(&dir, "deep.toml", "lstm_layers = 1000000");
    let hidden = config_with(&dir, "hidden.toml", "lstm_hidden = 10000000");
    for (cfg, needles) in [
        (
            &wide,
            vec![
                "conv_widths[8] (conv6) (4000000000)",
                "ulimit -v",
                "at most",
            ],
        ),
        (&deep, vec!["lstm_layers (1000000)", "at most 64"]),
        (
            &hidden,
            vec!["lstm_hidden (10000000)", "ulimit -v", "at most"],
        ),
    ] {
        let o = uvo_limited(
            &dir,
            libc::RLIMIT_AS,
            2 << 30,
            &["init", "--preset", cfg, "--out", "ck.safetensors"],
        );
        refused(&o, &needles);
        assert!(!dir.join("ck.safetensors").exists());
        probes += 1;
    }

    // An adapter that cannot open under a small address space: the limit is
    // named, not only a missing driver. No GPU driver maps its device in
    // 64 MB; at 300 MB one may (then `info` succeeds), lavapipe does not.
    let o = uvo_limited(&dir, libc::RLIMIT_AS, 64 << 20, &["info"]);
    refused(&o, &["ulimit -v", "raise"]);
    let o = uvo_limited(&dir, libc::RLIMIT_AS, 300 << 20, &["info"]);
    assert!(
        o.status.success() || text(&o).contains("ulimit -v"),
        "{}",
        text(&o)
    );
    probes += 2;

    // The error told to a stderr whose reader has gone (`2>&1 | head`): the
    // exit code still says what happened, no panic.
    let mut fds = [0; 2];
    // SAFETY: a fresh pipe; each end is owned below exactly once.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    let (reader, writer) = unsafe {
        use std::os::fd::FromRawFd;
        (
            std::os::fd::OwnedFd::from_raw_fd(fds[0]),
            std::os::fd::OwnedFd::from_raw_fd(fds[1]),
        )
    };
    drop(reader);
    let status = uvo_command(&dir, &["eval", "--gt", "absent.txt", "--est", "p.txt"])
        .stdout(Stdio::null())
        .stderr(Stdio::from(writer))
        .status()
        .unwrap();
    assert_eq!(status.code(), Some(1), "{status:?}");
    probes += 1;

    // Overflowing inputs, each under a time limit (a hang fails the test).
    small_trajectory(&dir);
    let far = "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1e200 0 1 0 0 0 0 1 1\n1 0 0 2e200 0 1 0 0 0 0 1 2\n";
    write(&dir.join("far.txt"), far);
    let in_a_minute = |args: &[&str]| within(uvo_command(&dir, args), Duration::from_secs(60));
    let o = in_a_minute(&[
        "eval", "--gt", "p.txt", "--est", "far.txt", "--plots", "far-figs",
    ]);
    refused(&o, &["far.txt:2"]);
    assert!(!dir.join("far-figs").exists());
    write(
        &dir.join("huge_cov.txt"),
        "1e300 1e300 1e300 1e300 1e300 1e300\n1e300 1e300 1e300 1e300 1e300 1e300\n",
    );
    let o = in_a_minute(&[
        "eval",
        "--gt",
        "p.txt",
        "--est",
        "p.txt",
        "--cov",
        "huge_cov.txt",
        "--plots",
        "cov-figs",
    ]);
    assert!(!text(&o).contains("panicked"), "{}", text(&o));
    // The other plotted inputs: a learning curve of overflowing ratios and pairs.
    std::fs::create_dir_all(dir.join("run")).unwrap();
    write(
        &dir.join("run/metrics.jsonl"),
        "{\"step\":1,\"pairs_seen\":10,\"validation\":{\"t_ratio\":1e200,\"r_ratio\":0.5}}\n{\"step\":2,\"pairs_seen\":1e250,\"validation\":{\"t_ratio\":0.4,\"r_ratio\":1e300}}\n",
    );
    let o = in_a_minute(&["curve", "--run", "a=run", "--out", "curve"]);
    assert!(!text(&o).contains("panicked"), "{}", text(&o));
    write(&dir.join("heavy.g2o"), &line_graph(1.5, "1e300"));
    let o = in_a_minute(&["posegraph", "--in", "heavy.g2o", "--out-poses", "heavy.txt"]);
    refused(&o, &["heavy.g2o:5", "information", "1e100"]);
    assert!(!dir.join("heavy.txt").exists());
    probes += 4;

    // No 100 m segment: no KITTI figure, said so, instead of a perfect 0.0.
    let o = uvo(&dir, &["eval", "--gt", "p.txt", "--est", "p.txt", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["sequences"][0]["t_rel_pct"].is_null(), "{v}");
    assert!(
        v["pooled"]["t_rel_pct"].is_null() && v["mean_of_sequences"]["r_deg_per_100m"].is_null(),
        "{v}"
    );
    assert!(
        v["notes"][0].as_str().unwrap().contains("no segment"),
        "{v}"
    );
    let o = uvo(
        &dir,
        &[
            "eval", "--gt", "p.txt", "--est", "p.txt", "--report", "short.md",
        ],
    );
    assert!(
        o.status.success() && text(&o).contains("no segment"),
        "{}",
        text(&o)
    );
    assert!(std::fs::read_to_string(dir.join("short.md"))
        .unwrap()
        .contains("no segment"));
    probes += 2;

    // Outputs that are inputs, or one another.
    let before = hashes(&dir);
    let o = uvo(
        &dir,
        &[
            "eval", "--gt", "p.txt", "--est", "p.txt", "--report", "./p.txt",
        ],
    );
    refused(&o, &["--report ./p.txt", "--gt p.txt"]);
    write(&dir.join("g.g2o"), &line_graph(1.5, "100"));
    let o = uvo(
        &dir,
        &[
            "posegraph",
            "--in",
            "g.g2o",
            "--out-g2o",
            "same.txt",
            "--out-poses",
            "same.txt",
        ],
    );
    refused(
        &o,
        &["--out-poses same.txt", "--out-g2o same.txt", "one file"],
    );
    let o = uvo(&dir, &["posegraph", "--in", "g.g2o", "--out-g2o", "g.g2o"]);
    refused(&o, &["--out-g2o g.g2o", "--in g.g2o"]);
    // A missing parent folder is named with its option, not as a temporary.
    for (o, option) in [
        (propagate_to(&dir, "nowhere/x.txt"), "--out nowhere/x.txt"),
        (
            uvo(
                &dir,
                &["posegraph", "--in", "g.g2o", "--out-poses", "nowhere/p.txt"],
            ),
            "--out-poses nowhere/p.txt",
        ),
        (
            uvo(
                &dir,
                &[
                    "init",
                    "--preset",
                    "micro",
                    "--out",
                    "nowhere/ck.safetensors",
                ],
            ),
            "--out nowhere/ck.safetensors",
        ),
    ] {
        refused(&o, &[option, "nowhere does not exist"]);
        assert!(!text(&o).contains("uvo-tmp"), "{}", text(&o));
    }
    assert!(!dir.join("nowhere").exists());
    lost += bytes_lost(&before, &hashes(&dir));
    probes += 6;

    // A report path with a space: its figure links still resolve.
    std::fs::create_dir_all(dir.join("my reports")).unwrap();
    let o = uvo(
        &dir,
        &[
            "eval",
            "--gt",
            "p.txt",
            "--est",
            "p.txt",
            "--report",
            "my reports/r 1.md",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let md = std::fs::read_to_string(dir.join("my reports/r 1.md")).unwrap();
    let link = md
        .lines()
        .find_map(|l| {
            l.strip_prefix("![")
                .and_then(|r| r.split_once("]("))
                .map(|(_, t)| t.trim_end_matches(')').to_string())
        })
        .expect("a figure link");
    assert!(!link.contains(' '), "{link}");
    assert!(
        dir.join("my reports")
            .join(link.replace("%20", " "))
            .is_file(),
        "{link}"
    );
    probes += 1;
    assert_eq!(lost, 0);
    eprintln!("faults: {probes} probes of bounds, overflows and outputs against inputs refused in time, {lost} bytes lost");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_failing_infer_or_demo_changes_no_earlier_file() {
    let dir = temp_dir("faults-staged");
    checkpoint_and_world(&dir, 2);
    let infer = |seqs: &str| {
        uvo(
            &dir,
            &[
                "infer",
                "--checkpoint",
                "ck.safetensors",
                "--data",
                "w",
                "--sequences",
                seqs,
                "--out",
                "o",
            ],
        )
    };
    let o = infer("00,01");
    assert!(o.status.success(), "{}", text(&o));
    // A --chunk over what the adapter can index: the option is named, with the steps it asked for.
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
            "o-chunk",
            "--chunk",
            "100000000",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("--chunk") && text(&o).contains("1 x 100000000 steps"),
        "{}",
        text(&o)
    );
    assert!(!text(&o).contains("panicked"), "{}", text(&o));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("o/manifest.json")).unwrap()).unwrap();
    let detail = &manifest["groups"]["00"]["detail"];
    assert_eq!(detail["checkpoint"], "ck.safetensors", "{manifest}");
    assert!(
        detail["checkpoint_fnv1a"]
            .as_str()
            .is_some_and(|h| h.len() == 16),
        "{manifest}"
    );
    assert!(
        detail["revision"].as_str().is_some_and(|r| !r.is_empty()),
        "{manifest}"
    );
    // The second sequence's last frame is no PNG: the first sequence's files stay as they were.
    write(&dir.join("w/sequences/01/image_2/000029.png"), "not a png");
    let before = hashes(&dir.join("o"));
    let o = infer("00,01");
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("000029.png"), "{}", text(&o));
    let lost = bytes_lost(&before, &hashes(&dir.join("o")));
    assert_eq!(lost, 0);
    assert!(
        temporaries_in(&dir.join("o")).is_empty(),
        "{:?}",
        temporaries_in(&dir.join("o"))
    );
    // The demo into a dataset: refused before anything is written there.
    let before = hashes(&dir.join("w"));
    let o = uvo(&dir, &["demo", "--out", "w"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("--out w") && text(&o).contains("dataset"),
        "{}",
        text(&o)
    );
    assert_eq!(hashes(&dir.join("w")), before);
    eprintln!(
        "faults: infer failing on its second sequence and demo into a dataset: {lost} bytes lost"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
