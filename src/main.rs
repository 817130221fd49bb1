mod cli;

use clap::Parser;
use std::io::Write;

fn main() {
    // The sweep removes only temporaries older than this process.
    uvo::files::sweep::process_start();
    // Over the file-size limit (`ulimit -f`) a write then fails with EFBIG
    // and is reported like a full disk, instead of the signal ending uvo
    // (exit 153) with a partial temporary behind.
    #[cfg(unix)]
    // SAFETY: setting a signal to be ignored, before any thread starts.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    let parsed = cli::Cli::parse();
    if let Err(e) = cli::run(parsed) {
        // Not eprintln!: with stderr piped into a reader that has gone
        // (`2>&1 | head`), that would panic instead of exiting with the code.
        let _ = writeln!(std::io::stderr(), "uvo: error: {e:#}");
        std::process::exit(cli::exit::code_of(&e));
    }
}
