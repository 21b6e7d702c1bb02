//! beadmill: a discrete-element simulator of wet stirred bead mills.
//!
//! Data flows one way: a [`scene::Scene`] (TOML) builds a [`dem::World`], which steps; the
//! [`run`] driver samples it into the outputs.

pub mod analysis;
pub mod checkpoint;
pub mod dem;
pub mod output;
pub mod rng;
pub mod run;
pub mod scene;
