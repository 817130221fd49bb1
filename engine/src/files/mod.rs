//! How uvo writes files, so that no failure, kill or second writer leaves a
//! half-written or mixed output: a lock on each output for the whole command
//! ([`lock`]), temporaries made only where nothing stood ([`temporary`]),
//! files written in full and renamed into place ([`staged`]), finished
//! folders moved over only what stood there at the start ([`folder`]), and
//! the removal of what a killed uvo left behind ([`sweep`]).

pub mod folder;
pub mod lock;
pub mod staged;
pub mod sweep;
pub mod temporary;

pub use folder::{replace_folder, FolderTarget};
pub use lock::OutputLock;
pub use staged::{write_atomic, write_error, Staged};
pub use sweep::remove_stale_temporaries;
pub use temporary::{
    create_file as create_temporary_file, create_folder as create_temporary_folder,
};
