//! The git revision of the source tree the binary was built from, recorded
//! by `build.rs` at build time ("unknown" when built outside a git checkout;
//! "-dirty" when tracked files differed from it). Nothing runs `git` at run
//! time: a `git` planted on PATH cannot change what a run records.

pub fn git_revision() -> String {
    env!("UVO_GIT_REVISION").to_string()
}
