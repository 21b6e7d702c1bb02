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

/// A copy of the state to draw and show.
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    pub beads: Vec<Instance>,
    pub time: f64,
    pub steps: u64,
    pub stirrer_angle: f64,
    pub stirrer_torque: f64,
    pub stirrer_power: f64,
    pub kinetic_energy: f64,
    /// Largest value of the coloured quantity.
    pub max_value: f32,
}

impl Snapshot {
    /// The value below which a fraction `p` of the beads lie, to within 1/256 of the largest
    /// value (a histogram, not a sort).
    pub fn percentile(&self, p: f32) -> f32 {
        if self.beads.is_empty() || self.max_value <= 0.0 {
            return self.max_value;
        }
        let mut bins = [0usize; 256];
        let scale = 255.0 / self.max_value;
        for b in &self.beads {
            bins[((b.value * scale) as usize).min(255)] += 1;
        }
        let want = (p.clamp(0.0, 1.0) * self.beads.len() as f32).ceil() as usize;
        let mut seen = 0;
        for (k, n) in bins.iter().enumerate() {
            seen += n;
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
        self.time = world.time;
        self.steps = world.steps;
        self.stirrer_angle = world.rotation.angle;
        self.stirrer_torque = world.last.stirrer_torque;
        self.stirrer_power = world.last.stirrer_torque * world.rotation.omega;
        self.kinetic_energy = b.kinetic_energy() + b.rotational_energy();
    }
}
