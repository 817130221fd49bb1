//! Bytes of GPU buffers created by this thread (storage buffers and the
//! kernels' uniform blocks), so that what a plan or network allocates while
//! it is recorded, including scratch an op creates out of the graph's sight
//! (conv2d's packed operands and split-K partials), can be counted exactly
//! even while other threads (parallel tests) use the same device.

use std::cell::Cell;

thread_local! {
    static CREATED: Cell<u64> = const { Cell::new(0) };
}

/// Called by every buffer-creating helper of [`super::Gpu`].
pub(crate) fn note(bytes: u64) {
    CREATED.with(|c| c.set(c.get() + bytes));
}

/// Bytes created on this thread so far (monotone; drops are not subtracted).
pub fn created_on_this_thread() -> u64 {
    CREATED.with(|c| c.get())
}

/// Runs `f` and returns its value with the bytes it created on this thread.
pub fn counting<T>(f: impl FnOnce() -> T) -> (T, u64) {
    let before = created_on_this_thread();
    let v = f();
    (v, created_on_this_thread() - before)
}

/// Runs `f` without counting what it creates (scratch it frees before
/// returning, such as the autotune's buffers).
pub fn uncounted<T>(f: impl FnOnce() -> T) -> T {
    let before = created_on_this_thread();
    let v = f();
    CREATED.with(|c| c.set(before));
    v
}
