//! `RUN_DIR/metrics.jsonl`: one JSON object a line, per step and per
//! validation. On resume the lines after the resumed step are dropped, so a
//! resumed run's log reads as the uninterrupted run's.

use anyhow::{Context, Result};
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

pub struct MetricsLog {
    path: PathBuf,
    file: File,
}

impl MetricsLog {
    /// A new log (an old one is replaced), or with `resume_step` the old one
    /// cut to the lines of steps up to it.
    pub fn open(path: &Path, resume_step: Option<u64>) -> Result<Self> {
        let kept = match resume_step {
            Some(step) => {
                let text = std::fs::read_to_string(path).unwrap_or_default();
                let mut kept = String::new();
                for line in text.lines() {
                    let v: serde_json::Value = match serde_json::from_str(line) {
                        Ok(v) => v,
                        Err(_) => continue, // a line cut by a crash
                    };
                    if v.get("step")
                        .and_then(|s| s.as_u64())
                        .is_some_and(|s| s <= step)
                    {
                        kept.push_str(line);
                        kept.push('\n');
                    }
                }
                kept
            }
            None => String::new(),
        };
        crate::files::write_atomic(path, kept.as_bytes())?;
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .with_context(|| format!("{}: cannot open the metrics log", path.display()))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    pub fn write(&mut self, value: &serde_json::Value) -> Result<()> {
        writeln!(self.file, "{value}")
            .with_context(|| format!("{}: cannot write", self.path.display()))
    }
}
