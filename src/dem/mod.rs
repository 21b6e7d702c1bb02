//! The discrete-element core: bead state, neighbour search, contact, lubrication, walls and
//! the integrator. Knows nothing of scenes files, windows or recordings.

pub mod contact;
pub mod drive;
pub mod films;
mod kernels;
pub mod ledger;
pub mod lubrication;
pub mod neighbour;
pub mod params;
pub mod pipeline;
pub mod stability;
pub mod state;
pub mod timing;
pub mod walls;
pub mod world;

pub use contact::{ContactMaterial, ContactModel, Stiffness};
pub use drive::Drive;
pub use ledger::{EnergyLedger, Tally, MECHANISMS};
pub use lubrication::LubricationModel;
pub use params::{LubricationIntegrator, Numerics, SKIN_CAP};
pub use pipeline::Effects;
pub use stability::{stability_bounds, tightest, DtBound};
pub use state::Beads;
pub use timing::{Stage, StageTimers};
pub use walls::{Rotation, Shape, Wall};
pub use world::{DynamicState, PairSprings, RestoreError, StepError, World};
