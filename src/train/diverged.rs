//! The error of a run that stopped because its steps kept going non-finite,
//! distinct from other failures so that the command line can exit with its
//! own code (3) and a script can tell "lower the learning rate" from "fix the input".

use std::fmt;

#[derive(Debug)]
pub struct Diverged(pub String);

impl Diverged {
    /// `bad` steps in a row up to `step` were non-finite; `last` is the run's checkpoint.
    pub fn after_bad_steps(bad: u32, step: u64, last: &std::path::Path) -> Self {
        let kept = if last.exists() {
            format!("the last good checkpoint {} is kept", last.display())
        } else {
            format!(
                "no checkpoint had been written yet ({} does not exist)",
                last.display()
            )
        };
        Diverged(format!("stopping: {bad} steps in a row (up to step {step}) had a NaN/Inf loss or gradient; {kept} (try a lower --lr or a --clip-norm)"))
    }
}

impl fmt::Display for Diverged {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Diverged {}
