//! Hard cases: each stays finite and physical, or is refused up front with a message that names
//! the fix.

#[path = "../common/mod.rs"]
mod common;

mod coincident_centres;
mod fast_impact;
mod initial_overlap;
mod matrix;
mod pinched_bead;
mod rpm_jump;
mod runaway_bead;
mod squeeze_implicit;
mod viscosity_jump;
