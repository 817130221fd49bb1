//! Errors that end `uvo` with their own exit code, so that scripts can tell
//! an interrupted or diverged run from a failed one (1) and a finished one (0).

use std::fmt;

/// A training run that stopped on non-finite steps, or a solver that diverged.
/// (A run stopped by SIGINT/SIGTERM exits 128 + the signal, as a shell reports.)
pub const EXIT_DIVERGED: i32 = 3;

#[derive(Debug)]
pub struct ExitError {
    pub code: i32,
    pub message: String,
}

impl ExitError {
    pub fn interrupted(signal: i32, what: String) -> anyhow::Error {
        let name = uvo::train::interrupt::signal_name(signal);
        anyhow::Error::new(ExitError {
            code: uvo::train::interrupt::exit_code(signal),
            message: format!("interrupted by {name}: {what}"),
        })
    }

    pub fn diverged(message: String) -> anyhow::Error {
        anyhow::Error::new(ExitError {
            code: EXIT_DIVERGED,
            message,
        })
    }
}

impl fmt::Display for ExitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ExitError {}

/// The exit code for an error: its own, that of a diverged training run, or 1.
pub fn code_of(e: &anyhow::Error) -> i32 {
    if let Some(x) = e.downcast_ref::<ExitError>() {
        return x.code;
    }
    if e.chain()
        .any(|c| c.downcast_ref::<uvo::train::Diverged>().is_some())
    {
        return EXIT_DIVERGED;
    }
    1
}
