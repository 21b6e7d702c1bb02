//! The step's energy accounts: the cumulative ledger, the per-step tallies of the kernels and
//! the guards' counts.

/// Cumulative energy exchanges since the start, J.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergyLedger {
    /// The normal dashpots of the contacts (bead–bead and bead–wall).
    pub dissipated_contact: f64,
    /// Friction: Coulomb sliding, the tangential dashpots and the tangential springs' energy
    /// lost when a contact opens.
    pub dissipated_friction: f64,
    /// The lubrication films, all modes.
    pub dissipated_lubrication: f64,
    /// Work done on the beads by the rotating walls.
    pub work_walls: f64,
    /// Of `dissipated_lubrication`: the films' squeeze (normal approach), bead–bead and
    /// bead–wall.
    pub dissipated_squeeze: f64,
    /// Of `dissipated_lubrication`: the bead–bead films' rolling resistance
    /// ([`super::lubrication::PairResistance::rolling`]).
    pub dissipated_film_rolling: f64,
}

impl EnergyLedger {
    pub fn dissipated(&self) -> f64 {
        self.dissipated_contact + self.dissipated_friction + self.dissipated_lubrication
    }

    /// Of `dissipated_lubrication`: the films' shear (everything but squeeze and rolling).
    pub fn dissipated_film_shear(&self) -> f64 {
        self.dissipated_lubrication - self.dissipated_squeeze - self.dissipated_film_rolling
    }

    /// The dissipation by mechanism, in the order of [`MECHANISMS`]: normal damping, squeeze,
    /// friction, film shear, film rolling. They sum to [`EnergyLedger::dissipated`].
    pub fn by_mechanism(&self) -> [f64; 5] {
        [
            self.dissipated_contact,
            self.dissipated_squeeze,
            self.dissipated_friction,
            self.dissipated_film_shear(),
            self.dissipated_film_rolling,
        ]
    }
}

impl EnergyLedger {
    /// Adds a step's tally.
    pub fn add(&mut self, t: &Tally) {
        self.dissipated_contact += t.dissipated_contact;
        self.dissipated_friction += t.dissipated_friction;
        self.dissipated_lubrication += t.dissipated_lubrication;
        self.dissipated_squeeze += t.dissipated_squeeze;
        self.dissipated_film_rolling += t.dissipated_film_rolling;
        self.work_walls += t.work_walls;
    }

    /// The accounts in the order a checkpoint stores them: dissipated contact, friction,
    /// lubrication; work of the walls; the squeeze and rolling parts of the lubrication.
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.dissipated_contact,
            self.dissipated_friction,
            self.dissipated_lubrication,
            self.work_walls,
            self.dissipated_squeeze,
            self.dissipated_film_rolling,
        ]
    }

    /// The ledger of [`EnergyLedger::to_array`]'s order.
    pub fn from_array([c, f, l, w, sq, ro]: [f64; 6]) -> Self {
        Self {
            dissipated_contact: c,
            dissipated_friction: f,
            dissipated_lubrication: l,
            work_walls: w,
            dissipated_squeeze: sq,
            dissipated_film_rolling: ro,
        }
    }
}

/// The mechanisms of [`EnergyLedger::by_mechanism`], as the tables name them.
pub const MECHANISMS: [&str; 5] = [
    "normal_damping",
    "squeeze_film",
    "friction",
    "film_shear",
    "film_rolling",
];

/// Per-step tallies, summed over chunks in a fixed order.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Tally {
    pub dissipated_contact: f64,
    pub dissipated_friction: f64,
    pub dissipated_lubrication: f64,
    pub dissipated_squeeze: f64,
    pub dissipated_film_rolling: f64,
    pub work_walls: f64,
    /// Elastic energy stored in normal and tangential springs (pairs and walls).
    pub elastic: f64,
    /// Torque the beads exert on the fixed walls about the x axis, N m.
    pub wall_torque: f64,
    /// Torque the rotating walls exert on the beads about the x axis (the torque a motor must
    /// supply to hold the speed), N m.
    pub stirrer_torque: f64,
    pub contacts: u64,
    pub wall_contacts: u64,
    pub lubricated_pairs: u64,
    /// Pairs whose centres (nearly) coincide, given an arbitrary normal.
    pub coincident: u64,
    /// Beads whose centre lies inside a wall's material, and the first of them: (bead, wall,
    /// depth of the centre as a fraction of the bead's radius).
    pub in_wall: u64,
    pub in_wall_first: Option<(u32, u32, f64)>,
}

impl Tally {
    pub(super) fn add(&mut self, o: &Tally) {
        self.dissipated_contact += o.dissipated_contact;
        self.dissipated_friction += o.dissipated_friction;
        self.dissipated_lubrication += o.dissipated_lubrication;
        self.dissipated_squeeze += o.dissipated_squeeze;
        self.dissipated_film_rolling += o.dissipated_film_rolling;
        self.work_walls += o.work_walls;
        self.elastic += o.elastic;
        self.wall_torque += o.wall_torque;
        self.stirrer_torque += o.stirrer_torque;
        self.contacts += o.contacts;
        self.wall_contacts += o.wall_contacts;
        self.lubricated_pairs += o.lubricated_pairs;
        self.coincident += o.coincident;
        self.in_wall += o.in_wall;
        self.in_wall_first = self.in_wall_first.or(o.in_wall_first);
    }
}

/// Guards that fired, counted over the whole run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Guards {
    /// Pairs whose centres coincided (normal chosen arbitrarily), counted per pair-step.
    pub coincident_centres: u64,
    /// Bead–wall pairs found with the bead's centre inside the wall's material (the step that
    /// finds one fails with [`StepError::InWall`]).
    pub beads_in_walls: u64,
}
