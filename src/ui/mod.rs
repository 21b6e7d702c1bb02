//! The viewer: the mill live in a window (winit + wgpu + egui). The simulation runs on its own
//! thread ([`sim`]); the window ([`app`]) draws the newest snapshot with the shared renderer
//! and the panels that steer the run.

pub mod app;
pub mod panels;
pub mod sim;

pub use app::{run, ViewOptions};
