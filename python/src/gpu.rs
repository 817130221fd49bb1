//! The GPU devices of the process: one per adapter asked for, opened on
//! first use and shared by every `Odometry` and `loss` call after it
//! (opening a device costs far more than a step, and lavapipe's device is
//! best kept single).

use crate::{errors, json::from_json};
use pyo3::prelude::*;
use std::sync::{Arc, Mutex};
use uvo::gpu::info::AdapterReport;
use uvo::gpu::Gpu;

static DEVICES: Mutex<Vec<(Option<String>, Arc<Gpu>)>> = Mutex::new(Vec::new());

/// The device on the adapter whose name contains `adapter` (any case), or
/// uvo's default choice (`UVO_ADAPTER`, else discrete > integrated > cpu).
/// Called without the GIL.
pub fn device(adapter: Option<&str>) -> anyhow::Result<Arc<Gpu>> {
    let key = adapter.map(str::to_string);
    // A panic elsewhere cannot leave the list half-written: it is pushed to only.
    let mut devices = DEVICES.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((_, gpu)) = devices.iter().find(|(k, _)| *k == key) {
        return Ok(gpu.clone());
    }
    let gpu = match adapter {
        Some(name) => Gpu::with_adapter(Some(name))?,
        None => Gpu::new()?,
    };
    devices.push((key, gpu.clone()));
    Ok(gpu)
}

/// What ``uvo info --json`` reports of the adapter uvo runs on: name,
/// backend, device type, driver, limits and features, as a dict.
///
/// ``adapter`` picks an adapter by (part of) its name, as ``UVO_ADAPTER``
/// does; ``None`` takes uvo's default choice.
#[pyfunction]
#[pyo3(signature = (adapter=None))]
pub fn adapter_info<'py>(py: Python<'py>, adapter: Option<String>) -> PyResult<Bound<'py, PyAny>> {
    let text = py
        .detach(|| -> anyhow::Result<String> {
            let gpu = device(adapter.as_deref())?;
            Ok(serde_json::to_string(&AdapterReport::of(&gpu))?)
        })
        .map_err(errors::runtime)?;
    from_json(py, &text)
}
