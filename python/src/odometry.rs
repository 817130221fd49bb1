//! `Odometry`: uvo's streaming odometry (`uvo::infer::Odometry`) from
//! Python, one RGB frame in, the step's pose and covariance out.
//!
//! The engine's plans are single-threaded (`Rc` tape nodes, `Cell`
//! counters), so a stream cannot move between the threads Python calls it
//! from. Each `Odometry` owns a worker thread that creates its stream and
//! runs every step; a call hands it the frame, copied out of the numpy
//! array (so Python may write to the array meanwhile), and waits for the
//! answer with the GIL released. The hop costs microseconds against a
//! network step of milliseconds (`python/bench/odometry_step.py`).

use crate::arrays::{self, value_error};
use crate::{errors, gpu, json};
use nalgebra::Matrix6;
use numpy::prelude::*;
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Mutex;
use std::thread::JoinHandle;
use std::time::Instant;
use uvo::infer::Odometry as Stream;
use uvo::lie::Pose;
use uvo::model::NetworkConfig;

/// What ``Odometry.step`` returns for every frame after the first.
///
/// All arrays float64. Covariances are of LEFT perturbations in tangent
/// order ``[rho; phi]`` (translation first): ``T = exp(eps^) Tbar`` with
/// ``eps ~ N(0, covariance)``.
#[pyclass(module = "uvo", name = "OdometryStep", frozen)]
pub struct OdometryStep {
    /// ``(4, 4)``: the motion from the previous frame's camera to this one's,
    /// ``T_i = P_{i-1}^-1 P_i``.
    #[pyo3(get)]
    relative: Py<PyArrayDyn<f64>>,
    /// ``(6, 6)``: its covariance.
    #[pyo3(get)]
    covariance: Py<PyArrayDyn<f64>>,
    /// ``(4, 4)``: this frame's pose ``P_i`` in the frame of the first one.
    #[pyo3(get)]
    global_pose: Py<PyArrayDyn<f64>>,
    /// ``(6, 6)``: its covariance, compounded to 4th order (world frame).
    #[pyo3(get)]
    global_covariance: Py<PyArrayDyn<f64>>,
}

#[pymethods]
impl OdometryStep {
    fn __repr__(&self, py: Python<'_>) -> String {
        let m = self.relative.bind(py).readonly();
        let m = m.as_array();
        format!(
            "OdometryStep(relative translation [{:.4}, {:.4}, {:.4}])",
            m[[0, 3]],
            m[[1, 3]],
            m[[2, 3]]
        )
    }
}

enum Request {
    /// A frame (the buffer comes back with the answer, for the next frame).
    Step(Vec<u8>),
    Reset,
}

/// A step's motion and covariance, and the global pose and covariance after it.
struct Answer {
    step: Option<(Pose, Matrix6<f64>)>,
    /// Seconds the Rust `Odometry::step` itself took (0 for a reset).
    seconds: f64,
    global: Pose,
    global_covariance: Matrix6<f64>,
}

struct Worker {
    requests: Option<Sender<Request>>,
    answers: Receiver<(anyhow::Result<Answer>, Option<Vec<u8>>)>,
    thread: Option<JoinHandle<()>>,
    /// The frame buffer, while the worker does not hold it.
    frame: Vec<u8>,
}

impl Worker {
    /// Opens the device and the stream on a thread of their own; returns
    /// once the stream is made (or failed to be).
    fn start(
        checkpoint: PathBuf,
        adapter: Option<String>,
    ) -> anyhow::Result<(Worker, NetworkConfig)> {
        let (req_tx, req_rx) = channel::<Request>();
        let (ans_tx, ans_rx) = channel();
        let (ready_tx, ready_rx) = channel();
        let thread = std::thread::Builder::new()
            .name("uvo-odometry".into())
            .spawn(move || {
                let made = (|| -> anyhow::Result<Stream> {
                    let checkpoint = uvo::model::Checkpoint::load(&checkpoint)?;
                    let gpu = gpu::device(adapter.as_deref())?;
                    Stream::new(&gpu, &checkpoint)
                })();
                let mut stream = match made {
                    Ok(s) => {
                        let _ = ready_tx.send(Ok(s.config().clone()));
                        s
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                // Ends when the Python object is dropped (its sender with it).
                for request in req_rx {
                    let start = Instant::now();
                    let (result, frame) = match request {
                        Request::Step(frame) => {
                            let r = stream
                                .step(&frame)
                                .map(|s| s.map(|s| (s.relative, s.covariance)));
                            (r, Some(frame))
                        }
                        Request::Reset => (stream.reset().map(|()| None), None),
                    };
                    let seconds = start.elapsed().as_secs_f64();
                    let answer = result.map(|step| Answer {
                        step,
                        seconds,
                        global: *stream.global_pose(),
                        global_covariance: *stream.global_covariance(),
                    });
                    if ans_tx.send((answer, frame)).is_err() {
                        return;
                    }
                }
            })?;
        let config = ready_rx.recv().map_err(|_| {
            anyhow::anyhow!("the odometry thread ended before its stream was made")
        })??;
        let frame = vec![0; config.image_height * config.image_width * 3];
        Ok((
            Worker {
                requests: Some(req_tx),
                answers: ans_rx,
                thread: Some(thread),
                frame,
            },
            config,
        ))
    }

    /// Sends a request and waits for its answer (without the GIL).
    fn ask(&mut self, request: Request) -> anyhow::Result<Answer> {
        let lost = || anyhow::anyhow!("the odometry thread has ended");
        self.requests
            .as_ref()
            .ok_or_else(lost)?
            .send(request)
            .map_err(|_| lost())?;
        let (answer, frame) = self.answers.recv().map_err(|_| lost())?;
        if let Some(frame) = frame {
            self.frame = frame;
        }
        answer
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.requests = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Streaming visual odometry on the GPU: one frame in, the motion since the
/// previous frame and its 6x6 covariance out, the global pose and its
/// compounded covariance kept.
///
/// Args:
///     checkpoint: path of a uvo checkpoint (``.safetensors``, e.g. the
///         bundled ``models/uvo-small.safetensors`` or one of ``uvo init`` /
///         ``uvo train``).
///     adapter: the GPU adapter, by (part of) its name as ``UVO_ADAPTER``
///         takes it; ``None`` for uvo's default choice.
///
/// The network runs at batch 1 with its LSTM state kept on the GPU, exactly
/// as ``uvo odometry`` and the Rust ``uvo::infer::Odometry`` run it. Frames
/// are ``(H, W, 3)`` uint8 RGB at the network's size (``config``'s
/// ``image_height`` x ``image_width``). ``step`` releases the GIL.
///
/// Raises:
///     FileNotFoundError: no such checkpoint.
///     ValueError: a file that is no uvo checkpoint, or no adapter of that name.
#[pyclass(module = "uvo", name = "Odometry")]
pub struct Odometry {
    worker: Mutex<Worker>,
    config: NetworkConfig,
    global: Pose,
    global_covariance: Matrix6<f64>,
    /// What the latest request took inside the worker.
    inner_seconds: f64,
}

impl Odometry {
    fn ask(&mut self, py: Python<'_>, request: Request) -> PyResult<Answer> {
        let worker = self.worker.get_mut().unwrap_or_else(|p| p.into_inner());
        let answer = py.detach(|| worker.ask(request)).map_err(errors::runtime)?;
        self.global = answer.global;
        self.global_covariance = answer.global_covariance;
        self.inner_seconds = answer.seconds;
        Ok(answer)
    }
}

#[pymethods]
impl Odometry {
    #[new]
    #[pyo3(signature = (checkpoint, adapter=None))]
    fn new(py: Python<'_>, checkpoint: PathBuf, adapter: Option<String>) -> PyResult<Self> {
        let (worker, config) = py
            .detach(|| Worker::start(checkpoint, adapter))
            .map_err(errors::value)?;
        Ok(Self {
            worker: Mutex::new(worker),
            config,
            global: Pose::identity(),
            global_covariance: Matrix6::zeros(),
            inner_seconds: 0.0,
        })
    }

    /// Feeds one frame.
    ///
    /// Args:
    ///     frame: ``(H, W, 3)`` uint8 RGB at the network's size, any strides.
    ///
    /// Returns:
    ///     ``None`` for the first frame (it only primes the pair), then an
    ///     ``OdometryStep`` for every frame.
    ///
    /// Raises:
    ///     ValueError: ``frame`` not a uint8 array of that shape.
    fn step(&mut self, py: Python<'_>, frame: &Bound<'_, PyAny>) -> PyResult<Option<OdometryStep>> {
        let array = arrays::typed::<u8>(frame, "frame", "uint8 (RGB)")?;
        let (h, w) = (self.config.image_height, self.config.image_width);
        let shape = array.shape();
        if shape != [h, w, 3] {
            return Err(value_error(
                "frame",
                format!("expected shape ({h}, {w}, 3) (the network's height, width, RGB), got {shape:?}"),
            ));
        }
        let mut buffer = {
            let worker = self.worker.get_mut().unwrap_or_else(|p| p.into_inner());
            std::mem::take(&mut worker.frame)
        };
        buffer.resize(h * w * 3, 0);
        let readonly = array.readonly();
        match readonly.as_slice() {
            Ok(s) => buffer.copy_from_slice(s),
            // Not C-contiguous (a crop, a BGR-to-RGB flip): copied in order.
            Err(_) => {
                for (d, s) in buffer.iter_mut().zip(readonly.as_array().iter()) {
                    *d = *s;
                }
            }
        }
        drop(readonly);
        let answer = self.ask(py, Request::Step(buffer))?;
        let Some((relative, covariance)) = answer.step else {
            return Ok(None);
        };
        Ok(Some(OdometryStep {
            relative: arrays::pose4(py, &relative)?.unbind(),
            covariance: arrays::matrix6(py, &covariance)?.unbind(),
            global_pose: arrays::pose4(py, &self.global)?.unbind(),
            global_covariance: arrays::matrix6(py, &self.global_covariance)?.unbind(),
        }))
    }

    /// Starts over: the next frame is a first frame; the LSTM state, the
    /// global pose and its covariance are reset.
    fn reset(&mut self, py: Python<'_>) -> PyResult<()> {
        self.ask(py, Request::Reset).map(|_| ())
    }

    /// The network's configuration (the checkpoint's ``config``) as a dict:
    /// ``image_height``, ``image_width``, ``conv_widths``, ``lstm_hidden``, ...
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json::to_python(py, &self.config)
    }

    /// ``(4, 4)`` float64: the latest frame's pose in the frame of the first.
    #[getter]
    fn global_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        arrays::pose4(py, &self.global)
    }

    /// ``(6, 6)`` float64: its covariance (left perturbation, ``[rho; phi]``).
    #[getter]
    fn global_covariance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        arrays::matrix6(py, &self.global_covariance)
    }

    /// Seconds the Rust ``Odometry::step`` took inside the latest ``step``
    /// call (not part of the API: what ``python/bench/odometry_step.py``
    /// subtracts from the call's time to give the binding's own cost).
    #[getter(_inner_step_seconds)]
    fn inner_step_seconds(&self) -> f64 {
        self.inner_seconds
    }

    fn __repr__(&self) -> String {
        format!(
            "Odometry({}x{} RGB frames)",
            self.config.image_width, self.config.image_height
        )
    }
}
