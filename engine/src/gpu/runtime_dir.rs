//! A private `XDG_RUNTIME_DIR` when the environment has none. The Vulkan
//! loader's window-system layers print "error: XDG_RUNTIME_DIR is invalid or
//! not set" twice on headless machines (containers, CI, `ssh` without a
//! login session) although compute needs no display; uvo gives them a
//! directory of the user's own (mode 0700, as the XDG spec asks) before the
//! instance is created, and leaves a valid one alone.

#[cfg(target_os = "linux")]
pub fn ensure_runtime_dir() {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
    let Ok(uid) = std::fs::metadata("/proc/self").map(|m| m.uid()) else {
        return;
    };
    let usable = |p: &std::path::Path| {
        std::fs::metadata(p)
            .is_ok_and(|m| m.is_dir() && m.uid() == uid && m.permissions().mode() & 0o077 == 0)
    };
    if std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| usable(std::path::Path::new(&d))) {
        return;
    }
    let dir = std::env::temp_dir().join(format!("uvo-runtime-{uid}"));
    let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
    if usable(&dir) {
        // Edition 2021: set_var is safe; this runs before the GPU threads exist.
        std::env::set_var("XDG_RUNTIME_DIR", &dir);
    }
}

#[cfg(not(target_os = "linux"))]
pub fn ensure_runtime_dir() {}
