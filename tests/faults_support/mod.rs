//! What the fault tests share: running the binary (under a resource limit,
//! within a time limit), hashing every file of a folder, and finding the
//! temporaries left behind.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

pub const UVO: &str = env!("CARGO_BIN_EXE_uvo");

pub fn uvo(dir: &Path, args: &[&str]) -> Output {
    within(uvo_command(dir, args), Duration::from_secs(300))
}

pub fn uvo_command(dir: &Path, args: &[&str]) -> Command {
    let mut cmd = Command::new(UVO);
    cmd.current_dir(dir).args(args);
    cmd
}

/// Runs `cmd` to its end, failing the test if it takes longer than `limit` (a hang).
pub fn within(mut cmd: Command, limit: Duration) -> Output {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            child.kill().ok();
            let o = child.wait_with_output().unwrap();
            panic!("{cmd:?} still ran after {limit:?} (a hang): {}", text(&o));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

/// `uvo` under `resource` (RLIMIT_FSIZE, RLIMIT_AS) of `max_bytes`. uvo
/// itself ignores SIGXFSZ, so a file over RLIMIT_FSIZE fails with EFBIG as
/// on a full file system, rather than ending the process.
pub fn uvo_limited(
    dir: &Path,
    resource: libc::__rlimit_resource_t,
    max_bytes: u64,
    args: &[&str],
) -> Output {
    let mut cmd = uvo_command(dir, args);
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            let limit = libc::rlimit {
                rlim_cur: max_bytes as libc::rlim_t,
                rlim_max: max_bytes as libc::rlim_t,
            };
            if libc::setrlimit(resource, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    within(cmd, Duration::from_secs(300))
}

/// `uvo` whose files may grow to `max_bytes` at most: writes beyond fail with EFBIG.
pub fn uvo_on_full_disk(dir: &Path, max_bytes: u64, args: &[&str]) -> Output {
    uvo_limited(dir, libc::RLIMIT_FSIZE, max_bytes, args)
}

pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Every file under `dir` (recursively) with its length and a hash of its bytes.
pub fn hashes(dir: &Path) -> BTreeMap<PathBuf, (u64, u64)> {
    fn walk(dir: &Path, out: &mut BTreeMap<PathBuf, (u64, u64)>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if let Ok(bytes) = std::fs::read(&p) {
                let mut h: u64 = 0xcbf2_9ce4_8422_2325;
                for b in &bytes {
                    h = (h ^ *b as u64).wrapping_mul(0x0100_0000_01b3);
                }
                out.insert(p, (bytes.len() as u64, h));
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, &mut out);
    out
}

/// [`hashes`] keyed by the path below `dir`, to compare two folders.
pub fn relative_hashes(dir: &Path) -> BTreeMap<PathBuf, (u64, u64)> {
    hashes(dir)
        .into_iter()
        .map(|(p, h)| (p.strip_prefix(dir).unwrap().to_path_buf(), h))
        .collect()
}

/// Bytes of `before` that are gone or different in `after`.
pub fn bytes_lost(
    before: &BTreeMap<PathBuf, (u64, u64)>,
    after: &BTreeMap<PathBuf, (u64, u64)>,
) -> u64 {
    before
        .iter()
        .filter(|(p, v)| after.get(*p) != Some(v))
        .map(|(_, v)| v.0)
        .sum()
}

/// The temporaries in `dir`: uvo's names and those of its earlier releases.
pub fn temporaries_in(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|d| {
            d.flatten()
                .filter_map(|e| e.file_name().to_str().map(str::to_string))
                .filter(|n| n.starts_with('.') && (n.contains(".uvo-tmp.") || n.contains(".tmp")))
                .collect()
        })
        .unwrap_or_default()
}

pub fn train_args<'a>(data: &'a str, out: &'a str, steps: &'a str) -> Vec<&'a str> {
    vec![
        "train",
        "--data",
        data,
        "--train",
        "00",
        "--preset",
        "micro",
        "--batch",
        "2",
        "--seq-len",
        "4",
        "--steps",
        steps,
        "--checkpoint-every",
        "1",
        "--validate-every",
        "0",
        "--seed",
        "5",
        "--quiet",
        "--out",
        out,
    ]
}

/// A micro checkpoint and a world of `n` sequences of 30 frames in `dir`.
pub fn checkpoint_and_world(dir: &Path, n: usize) {
    crate::train_support::micro_world(&dir.join("w"), n, 30, 4);
    let o = uvo(
        dir,
        &["init", "--preset", "micro", "--out", "ck.safetensors"],
    );
    assert!(o.status.success(), "{}", text(&o));
}
