mod cli;

use clap::Parser;

fn main() {
    let parsed = cli::Cli::parse();
    if let Err(e) = cli::run(parsed) {
        eprintln!("uvo: error: {e:#}");
        std::process::exit(cli::exit::code_of(&e));
    }
}
