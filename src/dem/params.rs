//! Every knob that trades accuracy for speed, in one place, with what it buys and costs.

/// Numerical parameters of a world. Defaults are those of a scene that does not name them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Numerics {
    /// Automatic Δt = t_c / `steps_per_contact`, t_c the shortest head-on contact time
    /// (bead–bead or bead–wall). Default 50: restitution within 0.3% of its target and the
    /// friction impulse within 0.5%; 20 is the usual DEM minimum (about 1% error) at 2.5× less
    /// cost. Larger values cost proportionally more steps.
    pub steps_per_contact: f64,
    /// Verlet skin as a fraction of the largest bead diameter. Default 0.1. A larger skin
    /// rebuilds the list less often but scans more pairs every step.
    pub skin: f64,
    /// Steps a bead takes, at its speed at a list build, to cross what that speed adds to its
    /// skin: each bead's skin is then `skin` plus 2 · `skin_steps` · Δt · |v| (the list holds
    /// while each bead stays within half its skin), up to [`SKIN_CAP`] largest diameters. So
    /// the few fastest beads (the disk tips') no longer set how often the whole list is
    /// rebuilt, and the slow majority lists fewer pairs. Default 0: one skin for every bead.
    /// Buys speed only: which pairs are listed changes, never a force.
    pub skin_steps: f64,
    /// Coordination assumed by the explicit lubrication time-step bound: Δt ≤ 2 m*/(z c), with
    /// c = η X11A(h_in) the squeeze damping of one pair at the inner cut-off. With z = 12 (the
    /// kissing number of equal spheres) the bound holds for any packing by Gershgorin's theorem
    /// on the damping matrix; a smaller z risks instability in dense packs at high viscosity.
    pub lubrication_coordination: f64,
    /// Initial overlaps deeper than this fraction of a_i + a_j are refused. Default 0.02.
    pub max_initial_overlap: f64,
    /// How bead–bead lubrication is integrated. Default `Auto`: explicitly while its stability
    /// bound is within 9× of the contact's (the measured break-even of the two paths' costs
    /// per step), implicitly beyond, so the contact alone sets the time step at any high
    /// viscosity.
    pub lubrication: LubricationIntegrator,
    /// Relative tolerance of the implicit films' conjugate-gradient solves (the residual in the
    /// preconditioner's norm against the right-hand side's). Default 1e-6: on ls1-small at
    /// 1 Pa s the stirrer's work moves by 3e-7 of itself between 1e-6 and 1e-10, and each
    /// decade below costs about 3 iterations more of the 12 a solve takes (docs/tradeoff.md).
    pub film_tolerance: f64,
    /// The most conjugate-gradient iterations a solve may take; a solve stopped there is
    /// counted in the run's summary (`guards.film_solves_unconverged`). Default 500.
    pub film_max_iterations: u64,
    /// Keep the beads in the order of the neighbour cells, renumbering them at every list
    /// build, so that the beads a bead meets lie near it in memory. Buys speed only: the
    /// physics is the same but for the order of floating-point sums (positions agree to
    /// rounding, tests/physics/spatial_order.rs); outputs name beads by id either way. Default
    /// `None`: from [`super::world::REORDER_MIN_BEADS`] beads, once the list is rebuilt every
    /// few steps ([`super::world::FREQUENT_BUILDS`]: a stirred mill from its first
    /// revolution) or mixing has scrambled the numbering ([`super::world::SCRAMBLED_RATIO`]):
    /// the stirred `ls1` mill's dry step is then 1.4–1.8× faster, while a fill's lattice
    /// order, which a slow drum keeps, is left alone (on a 100,000-bead drum the cells' order
    /// is 12% slower than that lattice; docs/performance.md).
    pub spatial_order: Option<bool>,
}

/// The largest skin a bead's speed gives it, × the largest diameter (`Numerics::skin_steps`).
/// The cells of a build are as wide as the common beads' reach and the few wider beads search
/// the cells around them apart (`neighbour::NeighbourList::build_sorted`), as far as their
/// reach: the cap bounds that search. On the steady full mill, 1 d with skin_steps 16
/// rebuilds the list every 11 steps where 0.5 d rebuilt it every 7.6, whatever skin_steps
/// (docs/performance.md).
pub const SKIN_CAP: f64 = 1.0;

/// The integrator of the bead–bead lubrication damping.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LubricationIntegrator {
    #[default]
    Auto,
    /// Forces evaluated with the other forces; needs Δt ≤ 2 m*/(z c).
    Explicit,
    /// Every film of the step (bead–bead and, when lubricated, bead–wall) solved together
    /// with the other forces carried through (see `dem::films`): stable at any viscosity,
    /// and under a sustained load the beads drift at exactly the rate their films allow.
    Implicit,
}

impl Default for Numerics {
    fn default() -> Self {
        Self {
            steps_per_contact: 50.0,
            skin: 0.1,
            skin_steps: 0.0,
            lubrication_coordination: 12.0,
            max_initial_overlap: 0.02,
            lubrication: LubricationIntegrator::Auto,
            film_tolerance: 1e-4,
            film_max_iterations: 500,
            spatial_order: None,
        }
    }
}
