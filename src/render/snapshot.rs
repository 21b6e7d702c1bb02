//! What the renderer needs from the simulation, copied out once per frame into buffers that
//! are reused (no allocation once they have grown to the bead count).

use crate::analysis::regions::Regions;
use crate::dem::World;

/// One bead as the sphere shader reads it: centre, radius and the value to colour by.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Instance {
    pub centre_radius: [f32; 4],
    pub value: f32,
}

/// The quantity beads are coloured by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ColourBy {
    /// Translational speed |v|, m/s.
    #[default]
    Speed,
    /// Angular speed |ω|, rad/s.
    Spin,
    /// Region index 0 … 8 (`1B` … `3F`), for mills.
    Region,
}

impl ColourBy {
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "speed" => ColourBy::Speed,
            "spin" => ColourBy::Spin,
            "region" => ColourBy::Region,
            _ => return None,
        })
    }

    pub fn label(self) -> &'static str {
        match self {
            ColourBy::Speed => "speed (m/s)",
            ColourBy::Spin => "angular speed (rad/s)",
            ColourBy::Region => "region (1B … 3F)",
        }
    }
}

/// Bins of the colour range's histogram, from zero to the largest value.
pub const LEVELS: usize = 256;

/// Beads in a buffer of the device that draws them, as the GPU stepper paints them
/// ([`Instance`]s, usable as a vertex buffer).
#[derive(Clone, Debug)]
pub struct DeviceBeads {
    pub buffer: wgpu::Buffer,
    pub count: u32,
}

/// A copy of the state to draw and show.
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    /// The beads, copied out on the host; empty when they are `on_device`.
    pub beads: Vec<Instance>,
    /// The beads where the device that steps them painted them, instead of `beads`.
    pub on_device: Option<DeviceBeads>,
    /// Beads per bin of the coloured quantity, [`LEVELS`] bins from zero to `max_value` (the
    /// bin of a value v is ⌊v · 255 / max⌋, the largest in the last).
    pub levels: Vec<u32>,
    /// The stirrer's angle, rad, for the walls drawn with the beads.
    pub stirrer_angle: f64,
    /// Largest value of the coloured quantity.
    pub max_value: f32,
}

impl Snapshot {
    /// The beads to draw, wherever they are.
    pub fn count(&self) -> usize {
        self.on_device
            .as_ref()
            .map_or(self.beads.len(), |d| d.count as usize)
    }

    /// The value below which a fraction `p` of the beads lie, to within 1/256 of the largest
    /// value (from the histogram, not a sort).
    pub fn percentile(&self, p: f32) -> f32 {
        let n = self.count();
        if n == 0 || self.max_value <= 0.0 {
            return self.max_value;
        }
        let want = (p.clamp(0.0, 1.0) * n as f32).ceil() as usize;
        let scale = (LEVELS - 1) as f32 / self.max_value;
        let mut seen = 0;
        for (k, c) in self.levels.iter().enumerate() {
            seen += *c as usize;
            if seen >= want {
                return (k + 1) as f32 / scale;
            }
        }
        self.max_value
    }

    /// Copies `world` in, reusing this snapshot's buffers.
    pub fn fill(&mut self, world: &World, by: ColourBy, regions: Option<&Regions>) {
        let b = &world.beads;
        self.beads.resize(b.len(), Instance::default());
        let mut max = 0.0f32;
        for (i, inst) in self.beads.iter_mut().enumerate() {
            let x = b.x[i];
            let value = match by {
                ColourBy::Speed => b.v[i].length() as f32,
                ColourBy::Spin => b.w[i].length() as f32,
                ColourBy::Region => regions.map_or(0.0, |g| g.index(x) as f32),
            };
            max = max.max(value);
            *inst = Instance {
                centre_radius: [x.x as f32, x.y as f32, x.z as f32, b.radius[i] as f32],
                value,
            };
        }
        self.max_value = max;
        self.levels.clear();
        self.levels.resize(LEVELS, 0);
        if max > 0.0 {
            let scale = (LEVELS - 1) as f32 / max;
            for b in &self.beads {
                self.levels[((b.value * scale) as usize).min(LEVELS - 1)] += 1;
            }
        }
        self.on_device = None;
        self.stirrer_angle = world.rotation.angle;
    }

    /// Takes the beads painted on the device (`beads`, the histogram `levels` of their values
    /// up to `max`) and the stirrer's angle from `world` (whose beads may be older).
    pub fn painted(&mut self, world: &World, beads: DeviceBeads, levels: &[u32], max: f32) {
        self.beads.clear();
        self.on_device = Some(beads);
        self.levels.clear();
        self.levels.extend_from_slice(levels);
        self.max_value = max;
        self.stirrer_angle = world.rotation.angle;
    }
}
