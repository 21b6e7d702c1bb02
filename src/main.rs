//! The `beadmill` command: the argument definitions and their dispatch are in `cli`, the
//! studies that run many simulations (sweep, calibrate, tradeoff, bench, report) beside it.

mod bench;
mod calibrate;
mod cli;
mod report;
mod sweep;
mod tradeoff;

use clap::Parser;

/// Restores the default action of SIGPIPE (Rust ignores it, so that a `println!` into a
/// closed pipe panics): `beadmill check ls1 | head -3` then ends quietly, as Unix tools do.
#[cfg(unix)]
fn default_sigpipe() {
    extern "C" {
        fn signal(signum: i32, handler: usize) -> usize;
    }
    const SIGPIPE: i32 = 13;
    const SIG_DFL: usize = 0;
    // SAFETY: setting a signal's disposition to the default before any thread starts.
    unsafe {
        signal(SIGPIPE, SIG_DFL);
    }
}

fn main() {
    #[cfg(unix)]
    default_sigpipe();
    let cli = cli::Cli::parse();
    if let Err(e) = cli::main(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
