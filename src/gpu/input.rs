//! What the device is given: the beads with their uniform coefficients, the walls, and the
//! stirrer's speed while it changes.

use super::*;

/// Beads, with the contact's uniform coefficients and the neighbour list's skin.
pub struct Input<'a> {
    pub x: &'a [DVec3],
    pub v: &'a [DVec3],
    /// Spins, rad/s.
    pub w: &'a [DVec3],
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    pub inv_inertia: &'a [f64],
    /// Normal stiffness, N/m, and damping, kg/s.
    pub kn: f64,
    pub gn: f64,
    pub dt: f64,
    /// Edge of the cells the positions are split by and the neighbours found in, m: at least
    /// the largest reach (two radii and the skin).
    pub cell: f64,
    /// A pair is listed within a_i + a_j + skin, m; the list is rebuilt once a bead has moved
    /// half of it.
    pub skin: f64,
    /// The acceleration of gravity, m/s² (zero without it).
    pub gravity: DVec3,
    /// Coulomb friction with a tangential spring and dashpot: (k_t N/m, γ_t kg/s, μ); None:
    /// frictionless (at the walls too).
    pub friction: Option<(f64, f64, f64)>,
    /// The walls, if any.
    pub walls: Option<Walls<'a>>,
    /// Lubrication films (beads all alike), at the walls too where the model says so:
    /// integrated explicitly unless `implicit`.
    pub films: Option<LubricationModel>,
    /// The films solved implicitly (`dem::films`, between beads and at wetted walls), to this
    /// tolerance in at most this many iterations a solve (and [`MAX_ITERATIONS`]); None:
    /// explicitly.
    pub implicit: Option<(f64, u64)>,
    /// While the turning walls' speed changes (a ramp, a schedule): their angular velocity at
    /// each step to come, rad/s, the first for the first step; after the last they keep it.
    /// Empty: they turn at `walls.rotation.omega` throughout.
    pub speeds: Vec<f64>,
    /// Where the beads go on from: a world's last forces and its contacts' springs (None: the
    /// forces evaluated afresh on the device, the springs unstretched).
    pub continued: Option<Continued<'a>>,
    /// Whether the device re-sorts the beads into its cells' order at each build of the list
    /// (the same bits either way; what is read back is in the order given).
    pub resort: bool,
}

/// A world's step to go on from on the device, taken over as it is.
pub struct Continued<'a> {
    /// The forces of the last evaluation, gravity included as the world holds them, N, and
    /// the torques, N m.
    pub forces: &'a [DVec3],
    pub torques: &'a [DVec3],
    /// The tangential springs (with friction): each pair's that holds one, slots i < j, the
    /// stretch as bead i sees it ([`crate::dem::World::springs`]).
    pub pairs: crate::dem::PairSprings,
    /// Each bead's with each wall, bead i's at i × walls + w.
    pub walls: Vec<DVec3>,
}

/// The most steps of a changing stirrer speed the device takes as a table (64 MiB of it).
pub const MAX_SPEED_STEPS: usize = 1 << 22;

/// The turning walls' angular velocity at each step from `time` on, while `drive` changes it:
/// as `dem::World::step` takes it, the speed at the end of each step.
pub fn speeds(drive: &crate::dem::Drive, time: f64, dt: f64) -> Result<Vec<f64>, GpuError> {
    let end = drive.last_change();
    let mut out = Vec::new();
    let mut t = time;
    // Up to the last change, and at least the first step: a world whose stirrer stands still
    // where its drive turns it (a fill not settled, at t = 0) starts turning at that step, as
    // `World::advance_clock` has it.
    loop {
        t += dt;
        out.push(drive.omega_at(t));
        if t >= end {
            break;
        }
        if out.len() > MAX_SPEED_STEPS {
            return Err(GpuError::Input(format!(
                "the stirrer's speed changes for {:.3e} s, more than the {MAX_SPEED_STEPS} \
                 steps the device takes as a table: start the device after the last change",
                end - time
            )));
        }
    }
    Ok(out)
}

impl<'a> Input<'a> {
    /// A world as the device steps it: its beads and walls, its contact and friction, its
    /// films, gravity and skin, the stirrer at its angle turning at its present speed, going on
    /// from its last forces with its contacts' springs.
    /// Refused: what the device takes as uniform (the contact's and films' coefficients, so
    /// beads of one size).
    pub fn of_world(w: &'a crate::dem::World) -> Result<Self, GpuError> {
        let e = &w.effects;
        let b = &w.beads;
        if b.is_empty() {
            return Err(GpuError::Input("no beads".into()));
        }
        if (e.contact.is_some() || e.lubrication.is_some()) && !b.monodisperse() {
            return Err(GpuError::Input(
                "the GPU engine takes one set of contact coefficients: beads of one size and \
                 density only"
                    .into(),
            ));
        }
        let (a, m) = (b.radius[0], b.mass[0]);
        let none = PairCoeffs::default();
        let (pair, wall) = match &e.contact {
            Some(cm) => (cm.pair(a, a, m, m), cm.wall(a, m)),
            None => (none, none),
        };
        let skin = w.uniform_skin();
        let outer = e.lubrication.map_or(0.0, |l| l.outer_cutoff);
        Ok(Input {
            x: &b.x,
            v: &b.v,
            w: &b.w,
            radius: &b.radius,
            mass: &b.mass,
            inv_inertia: &b.inv_inertia,
            kn: pair.kn,
            gn: pair.gn,
            dt: w.dt,
            cell: 2.0 * b.max_radius() * (1.0 + outer) + skin,
            skin,
            gravity: e.gravity.unwrap_or(DVec3::ZERO),
            friction: e.frictional().then_some((pair.kt, pair.gt, pair.mu)),
            walls: (!w.walls.is_empty()).then_some(Walls {
                walls: &w.walls,
                law: wall,
                rotation: w.rotation,
            }),
            films: e.lubrication,
            implicit: (e.lubrication.is_some() && w.lubrication_implicit())
                .then_some((w.numerics.film_tolerance, w.numerics.film_max_iterations)),
            speeds: if w.walls.iter().any(|w| w.rotating) {
                speeds(&w.drive, w.time, w.dt)?
            } else {
                Vec::new()
            },
            continued: Some({
                let (pairs, walls) = w.springs();
                Continued {
                    forces: &b.f,
                    torques: &b.t,
                    pairs,
                    walls,
                }
            }),
            // `numerics.spatial_order = false` keeps the beads in the world's order.
            resort: w.numerics.spatial_order != Some(false),
        })
    }
}

/// The analytic walls of a scene, at most [`MAX_WALLS`].
pub struct Walls<'a> {
    pub walls: &'a [Wall],
    /// The bead–wall contact's coefficients (`ContactModel::wall`; all beads alike).
    pub law: PairCoeffs,
    /// The turning walls' angle at the start and their angular velocity about x.
    pub rotation: Rotation,
}
