//! The front ends: the renderer's pixels on the CPU Vulkan driver, and the headless commands
//! (frames, videos, recordings). Built with the `gui` feature only.
#![cfg(feature = "gui")]

#[path = "../common/mod.rs"]
mod common;

mod backend;
mod gpu;
mod headless;
mod render;

/// Whether a graphics adapter exists; where none does, says so on stderr and the calling test
/// returns without checking anything (CI installs lavapipe, so there it always runs).
fn adapter_or_skip(test: &str) -> bool {
    static ADAPTER: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();
    match ADAPTER.get_or_init(beadmill::render::adapter_name) {
        Some(_) => true,
        None => {
            eprintln!(
                "skipped {test}: no graphics adapter (install a Vulkan driver: \
                 scripts/setup-debian.sh --render)"
            );
            false
        }
    }
}
