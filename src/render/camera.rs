//! An orbit camera: it looks at a target from a distance along a direction given by yaw
//! (about the vertical z axis) and pitch; mouse drags orbit and pan, the wheel zooms. Depth
//! maps to [0, 1] as wgpu expects.

use glam::{Mat4, Vec3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub target: Vec3,
    pub distance: f32,
    /// Radians about +z; 0 puts the eye on the −y side, π/2 on the +x side.
    pub yaw: f32,
    /// Radians above the horizontal.
    pub pitch: f32,
    /// Vertical field of view, radians.
    pub fov_y: f32,
}

/// The named views.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// Three-quarter view from the front (+x), the +y side and above: a cut plane `y = 0`
    /// (which hides y > 0) opens the chamber towards the viewer.
    Perspective,
    /// Looking along the named axis (towards −axis from the + side).
    AlongX,
    AlongY,
    AlongZ,
}

impl View {
    pub fn parse(s: &str) -> Option<View> {
        Some(match s {
            "default" | "perspective" => View::Perspective,
            "x" => View::AlongX,
            "y" => View::AlongY,
            "z" => View::AlongZ,
            _ => return None,
        })
    }
}

impl Camera {
    /// A camera that frames the box (lo, hi) from the given view in a viewport of `aspect`
    /// (width / height): the box fits both across and up.
    pub fn framing_aspect(lo: Vec3, hi: Vec3, view: View, aspect: f32) -> Self {
        let mut c = Self::framing(lo, hi, view);
        c.distance *= (1.5 / aspect.max(0.1)).max(1.0);
        c
    }

    /// A camera that frames the box (lo, hi) from the given view, for a viewport half again
    /// as wide as it is high or wider (16:9 frames).
    pub fn framing(lo: Vec3, hi: Vec3, view: View) -> Self {
        let target = 0.5 * (lo + hi);
        let radius = 0.5 * (hi - lo).length();
        let fov_y = 35f32.to_radians();
        let (yaw, pitch) = match view {
            View::Perspective => (2.5, 0.45),
            View::AlongX => (std::f32::consts::FRAC_PI_2, 0.0),
            View::AlongY => (0.0, 0.0),
            View::AlongZ => (0.0, std::f32::consts::FRAC_PI_2 - 1e-3),
        };
        Camera {
            target,
            // The bounding sphere just fits the height; boxes longer than high fill more.
            distance: 0.8 * radius / (0.5 * fov_y).tan(),
            yaw,
            pitch,
            fov_y,
        }
    }

    /// Unit vector from the target to the eye.
    pub fn back(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        Vec3::new(sy * cp, -cy * cp, sp)
    }

    pub fn eye(&self) -> Vec3 {
        self.target + self.distance * self.back()
    }

    pub fn view(&self) -> Mat4 {
        Mat4::look_at_rh(self.eye(), self.target, Vec3::Z)
    }

    pub fn projection(&self, aspect: f32) -> Mat4 {
        let near = (self.distance * 0.01).max(1e-5);
        Mat4::perspective_rh(
            self.fov_y,
            aspect.max(1e-3),
            near,
            self.distance * 10.0 + 1.0,
        )
    }

    /// Orbit by a mouse drag of (dx, dy) pixels.
    pub fn orbit(&mut self, dx: f32, dy: f32) {
        self.yaw -= dx * 0.008;
        self.pitch = (self.pitch + dy * 0.008).clamp(-1.55, 1.55);
    }

    /// Move the target in the view plane by a drag of (dx, dy) pixels of a viewport `height`
    /// pixels high.
    pub fn pan(&mut self, dx: f32, dy: f32, height: f32) {
        let scale = 2.0 * self.distance * (0.5 * self.fov_y).tan() / height.max(1.0);
        let right = Vec3::Z.cross(self.back()).normalize_or_zero();
        let up = self.back().cross(right);
        self.target += (-dx * right + dy * up) * scale;
    }

    /// Zoom by wheel steps (positive = closer).
    pub fn zoom(&mut self, steps: f32) {
        self.distance = (self.distance * (-0.12 * steps).exp()).max(1e-4);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_projects_to_the_centre_and_axis_views_look_along_axes() {
        let lo = Vec3::new(0.0, -0.04, -0.04);
        let hi = Vec3::new(0.2, 0.04, 0.04);
        let c = Camera::framing(lo, hi, View::AlongX);
        assert!((c.back() - Vec3::X).length() < 1e-5);
        let clip = c.projection(1.5) * c.view() * c.target.extend(1.0);
        assert!((clip.x / clip.w).abs() < 1e-5 && (clip.y / clip.w).abs() < 1e-5);
        let z = clip.z / clip.w;
        assert!(z > 0.0 && z < 1.0);
        let c = Camera::framing(lo, hi, View::AlongZ);
        assert!((c.back() - Vec3::Z).length() < 1e-2);
    }
}
