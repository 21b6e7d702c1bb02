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

/// Mesa's Vulkan device-select layer, asked for the adapters, looks for a Wayland compositor,
/// and on a machine without a session (a server, CI, `xvfb-run`) prints "error: XDG_RUNTIME_DIR
/// is invalid or not set in the environment." twice for every device opened, though nothing is
/// wrong. wgpu picks the adapter itself (by power preference; `WGPU_BACKEND`,
/// `WGPU_ADAPTER_NAME`), so there, unless the layer is configured (`MESA_VK_DEVICE_SELECT`,
/// `NODEVICE_SELECT`), it is turned off for this process.
#[cfg(unix)]
fn quiet_device_select() {
    let set = |k: &str| std::env::var_os(k).is_some();
    if !set("XDG_RUNTIME_DIR") && !set("MESA_VK_DEVICE_SELECT") && !set("NODEVICE_SELECT") {
        // Before any thread starts: nothing else reads the environment yet.
        std::env::set_var("NODEVICE_SELECT", "1");
    }
}

fn main() {
    #[cfg(unix)]
    default_sigpipe();
    #[cfg(unix)]
    quiet_device_select();
    let cli = cli::Cli::parse();
    if let Err(e) = cli::main(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
