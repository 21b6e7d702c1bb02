//! Analytic walls: exact signed distances and exact surface velocities.
//!
//! A wall answers, for a bead centre x, the distance from x to its surface (positive on the
//! domain side), the unit normal there pointing into the domain (towards the bead), and the
//! surface velocity at the closest point. Bead–wall contact and lubrication use these as if
//! the wall were a bead of infinite mass and radius.

use glam::DVec3;

/// What a wall looks like from a bead centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallPoint {
    /// Signed distance from the bead centre to the surface (positive inside the domain).
    pub distance: f64,
    /// Unit normal at the closest surface point, pointing into the domain.
    pub normal: DVec3,
    /// Velocity of the surface at the closest point.
    pub velocity: DVec3,
}

/// Wall shapes. Only planes (and boxes, as six planes) so far.
#[derive(Clone, Debug, PartialEq)]
pub enum Wall {
    /// An infinite plane through `point` with unit `normal` pointing into the domain.
    Plane { point: DVec3, normal: DVec3 },
}

impl Wall {
    pub fn plane(point: DVec3, normal: DVec3) -> Self {
        Wall::Plane {
            point,
            normal: normal.normalize(),
        }
    }

    /// The six inward-facing planes of an axis-aligned box.
    pub fn boxed(min: DVec3, max: DVec3) -> Vec<Wall> {
        vec![
            Wall::plane(min, DVec3::X),
            Wall::plane(max, -DVec3::X),
            Wall::plane(min, DVec3::Y),
            Wall::plane(max, -DVec3::Y),
            Wall::plane(min, DVec3::Z),
            Wall::plane(max, -DVec3::Z),
        ]
    }

    /// True when the surface never moves or changes shape (a bead's wall list then stays
    /// valid until the bead has moved half the skin).
    pub fn is_static(&self) -> bool {
        match self {
            Wall::Plane { .. } => true,
        }
    }

    #[inline(always)]
    pub fn query(&self, x: DVec3) -> WallPoint {
        match *self {
            Wall::Plane { point, normal } => WallPoint {
                distance: (x - point).dot(normal),
                normal,
                velocity: DVec3::ZERO,
            },
        }
    }
}
