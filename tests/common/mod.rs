//! Helpers shared by the physics tests: the paper's bead material and small worlds built
//! directly through the library.
#![allow(dead_code)]

use beadmill::dem::{
    self, Beads, ContactMaterial, ContactModel, Effects, LubricationModel, Numerics, Stiffness,
    Wall, World,
};
use glam::DVec3;

pub const DENSITY: f64 = 6000.0;
pub const D: f64 = 1.8e-3;
pub const A: f64 = 0.9e-3;

/// The paper's material (E = 5 MPa, ν = 0.45, V_c = 1 m/s) with restitution `e` and friction `mu`.
pub fn material(e: f64, mu: f64) -> ContactMaterial {
    ContactMaterial {
        stiffness: Stiffness::Hooke {
            youngs_modulus: 5e6,
            poisson: 0.45,
            characteristic_velocity: 1.0,
        },
        kt_ratio: 2.0 / 7.0,
        gamma_t_ratio: 1.0,
        restitution: e,
        friction: mu,
    }
}

pub fn contact_model(beads: &Beads, e: f64, mu: f64) -> ContactModel {
    let uniform = beads
        .monodisperse()
        .then(|| (beads.radius[0], beads.mass[0]));
    ContactModel::new(material(e, mu), uniform)
}

pub fn lubrication(eta: f64) -> LubricationModel {
    LubricationModel {
        viscosity: eta,
        inner_cutoff: 0.001,
        outer_cutoff: 0.05,
        walls: false,
    }
}

/// A world at the automatic time step of its effects (or `dt` if given).
pub fn world(beads: Beads, walls: Vec<Wall>, effects: Effects, dt: Option<f64>) -> World {
    let numerics = Numerics::default();
    let dt = dt.unwrap_or_else(|| {
        let b = dem::stability_bounds(&beads, !walls.is_empty(), &effects, &numerics);
        dem::tightest(&b).expect("some bound").dt()
    });
    World::new(beads, walls, effects, numerics, dt)
}

/// Relative difference |a − b| / |b|.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

pub fn v3(a: [f64; 3]) -> DVec3 {
    DVec3::from_array(a)
}

/// Path of the beadmill binary built with the tests.
pub fn bin() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_BIN_EXE_beadmill"))
}
