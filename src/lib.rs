//! beadmill: a discrete-element simulator of wet stirred bead mills.
//!
//! Data flows one way: a [`scene::Scene`] (TOML) builds a [`dem::World`], which steps; the
//! [`run`] driver samples it into the outputs.

pub mod analysis;
pub mod checkpoint;
pub mod dem;
#[cfg(feature = "gui")]
pub mod gpu;
#[cfg(feature = "gui")]
pub mod headless;
pub mod output;
pub mod plot;
#[cfg(feature = "gui")]
pub mod record;
#[cfg(feature = "gui")]
pub mod render;
pub mod rng;
pub mod run;
pub mod scene;
#[cfg(feature = "gui")]
pub mod ui;
pub mod vtk;
