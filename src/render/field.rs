//! A coarse-grained field on the cut plane: the grid of an [`analysis::coarse::Slab`] as a
//! rectangle in the world, its values as a texture that the shader colours through the same
//! colour map and range as the beads, so one legend serves both.
//!
//! [`analysis::coarse::Slab`]: crate::analysis::coarse::Slab

use crate::analysis::coarse::{Field, Slab};
use glam::Vec3;

/// The value that marks a texel without beads (the values themselves are magnitudes, ≥ 0).
pub const EMPTY: f32 = -1.0;

/// A scalar image (row-major, rows top to bottom; [`EMPTY`] where there is no field) and the
/// world corners of the rectangle it covers: top left, top right, bottom right, bottom left.
#[derive(Clone, Debug, PartialEq)]
pub struct FieldImage {
    pub corners: [Vec3; 4],
    pub values: Vec<f32>,
    pub size: [u32; 2],
}

impl FieldImage {
    /// The speed (or, with `spin`, rotational speed) of a field on a slab's grid, placed on the
    /// slab's mid-plane so that each texel is centred on its grid node.
    pub fn on_slab(slab: &Slab, f: &Field, density: f64, spin: bool) -> Self {
        let (values, [nu, nv]) = crate::analysis::coarse::image(slab, f, density, spin);
        let [au, av] = slab.plane_axes();
        let h = 0.5 * slab.cell;
        let (u0, u1) = (slab.lo[0] - h, slab.coord(0, nu - 1) + h);
        let (v0, v1) = (slab.lo[1] - h, slab.coord(1, nv - 1) + h);
        let point = |u: f64, v: f64| {
            let mut p = [0.0f32; 3];
            p[slab.axis] = slab.at as f32;
            p[au] = u as f32;
            p[av] = v as f32;
            Vec3::from_array(p)
        };
        FieldImage {
            corners: [point(u0, v1), point(u1, v1), point(u1, v0), point(u0, v0)],
            values: values
                .iter()
                .map(|v| v.map_or(EMPTY, |v| v as f32))
                .collect(),
            size: [nu as u32, nv as u32],
        }
    }

    /// The largest value, 0 when the image is empty.
    pub fn max(&self) -> f32 {
        self.values.iter().fold(0.0, |a, &b| a.max(b))
    }
}
