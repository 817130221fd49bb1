//! uvo's errors as Python exceptions, with uvo's own messages (the whole
//! context chain, as the command line prints it). Nothing here panics: a
//! PyO3 panic would reach Python as `PanicException`, which callers cannot
//! tell from a bug.
//!
//! - a file that cannot be read: `FileNotFoundError` / `OSError`;
//! - data that uvo refuses (a checkpoint, poses, options): `ValueError`;
//! - the GPU failing: `RuntimeError`.

use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::PyErr;

fn io_error(e: &anyhow::Error) -> Option<PyErr> {
    let io = e.chain().find_map(|c| c.downcast_ref::<std::io::Error>())?;
    let message = format!("{e:#}");
    Some(match io.kind() {
        std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(message),
        _ => PyOSError::new_err(message),
    })
}

/// An error about what the caller passed.
pub fn value(e: anyhow::Error) -> PyErr {
    io_error(&e).unwrap_or_else(|| PyValueError::new_err(format!("{e:#}")))
}

/// An error of the GPU or of the engine's plans.
pub fn runtime(e: anyhow::Error) -> PyErr {
    io_error(&e).unwrap_or_else(|| PyRuntimeError::new_err(format!("{e:#}")))
}
