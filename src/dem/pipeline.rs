//! The force pipeline: one type per effect, chosen once from the scene's [`Effects`].
//!
//! Each effect of the pair and per-bead stages is a type that implements the law of its slot:
//! [`Solid`] (what touching surfaces do: nothing, frictionless contact, contact with friction
//! and tangential history), [`PairFilm`] (the bead–bead liquid: none, explicit, or left to the
//! implicit films and only counted) and [`WallFilm`] (the bead–wall liquid in the explicit
//! step). The kernels ([`super::kernels`]) are generic over these laws and monomorphised for
//! the combination a world runs, so the hot loops carry no `Option` and no branch on an
//! effect. [`Pipeline`] is that combination as data; [`Pipeline::pairs`] and
//! [`Pipeline::beads`] hand the laws, as types, to a stage.
//!
//! A new law of a slot is a type implementing its trait plus one arm where the slot's kind is
//! dispatched (`with_film`, `Pipeline::pairs`, `Pipeline::beads`).

use super::contact::{self, ContactBatch, ContactModel, ContactOut, PairCoeffs, RelativeMotion};
use super::ledger::Tally;
use super::lubrication::{
    self, LubOut, LubricationModel, PairFactors, PairResistance, WallResistance,
};
use glam::DVec3;

/// The effects a world computes, resolved from a scene. What is `None`/false is not built.
#[derive(Clone, Debug, Default)]
pub struct Effects {
    pub gravity: Option<DVec3>,
    pub contact: Option<ContactModel>,
    /// Tangential history and Coulomb cap (ignored without `contact`).
    pub friction: bool,
    pub lubrication: Option<LubricationModel>,
}

impl Effects {
    /// Names of the effects computed, in a fixed order.
    pub fn names(&self, walls: bool) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.gravity.is_some() {
            v.push("gravity");
        }
        if self.contact.is_some() {
            v.push("contact");
        }
        if self.frictional() {
            v.push("friction");
        }
        if let Some(l) = &self.lubrication {
            v.push("lubrication");
            if l.walls && walls {
                v.push("wall_lubrication");
            }
        }
        if walls {
            v.push("walls");
        }
        v
    }

    /// Whether contacts carry tangential history and friction: declared, and with contact.
    pub fn frictional(&self) -> bool {
        self.friction && self.contact.is_some()
    }
}

/// Who touches: two beads (radii and masses), or a bead and a wall.
#[derive(Clone, Copy, Debug)]
pub enum Partners {
    Beads { ai: f64, aj: f64, mi: f64, mj: f64 },
    Wall { a: f64, m: f64 },
}

/// A contact of the step: the overlap `delta` along the unit normal `n` (pointing at bead i),
/// the relative motion at the end of the step (`now`, seen by the dashpots) and at its middle
/// (`half`, whose slip moves the tangential spring).
#[derive(Clone, Copy, Debug)]
pub struct Touch {
    pub n: DVec3,
    pub delta: f64,
    pub now: RelativeMotion,
    pub half: RelativeMotion,
}

/// What touching surfaces do (bead–bead and bead–wall).
pub trait Solid: Copy + Send + Sync {
    /// Whether surfaces touch at all (without, the walls are skipped unless a film needs them).
    const ON: bool;
    /// Contacts keep a tangential spring (the pair's history slot is read and written).
    const FRICTION: bool;

    /// Partners that overlap; `hist` is their tangential spring. None without contact.
    fn touch(&self, p: Partners, t: &Touch, dt: f64, hist: &mut DVec3) -> Option<ContactOut>;

    /// Bead–bead contacts gathered in a batch ([`ContactBatch::run`]). Only called with `ON`.
    fn touch_batch(&self, b: &mut ContactBatch, dt: f64);

    /// Partners apart whose tangential spring holds a stretch (the kernels call it only then):
    /// the spring is cleared, the contact having opened, and its energy returned, to be
    /// tallied as lost to friction.
    fn apart(&self, p: Partners, hist: &mut DVec3) -> f64;
}

/// No contact law: beads pass through each other and the walls.
#[derive(Clone, Copy, Debug)]
pub struct NoContact;

impl Solid for NoContact {
    const ON: bool = false;
    const FRICTION: bool = false;
    #[inline(always)]
    fn touch(&self, _: Partners, _: &Touch, _: f64, _: &mut DVec3) -> Option<ContactOut> {
        None
    }
    #[inline(always)]
    fn touch_batch(&self, _: &mut ContactBatch, _: f64) {}
    #[inline(always)]
    fn apart(&self, _: Partners, _: &mut DVec3) -> f64 {
        0.0
    }
}

/// The spring–dashpot contact of [`contact::contact`], with friction and tangential history
/// when `FRICTION`.
#[derive(Clone, Copy, Debug)]
pub struct Contact<const FRICTION: bool>(pub ContactModel);

impl<const FRICTION: bool> Contact<FRICTION> {
    /// The partners' coefficients and the lever arms of their torques.
    #[inline(always)]
    fn coeffs(&self, p: Partners) -> (PairCoeffs, f64, f64) {
        match p {
            Partners::Beads { ai, aj, mi, mj } => (self.0.pair(ai, aj, mi, mj), ai, aj),
            Partners::Wall { a, m } => (self.0.wall(a, m), a, 0.0),
        }
    }
}

/// [`ContactBatch::run`] with the coefficients' source chosen once, outside the loop.
#[inline(always)]
fn touch_batch<const FRICTION: bool>(model: &ContactModel, b: &mut ContactBatch, dt: f64) {
    match model.uniform_pair() {
        Some(c) => b.run::<FRICTION>(|_, _, _, _| c, dt),
        None => b.run::<FRICTION>(|ai, aj, mi, mj| model.pair(ai, aj, mi, mj), dt),
    }
}

/// The same loop four contacts wide, where the processor has AVX2. The same bits: each lane
/// rounds as the scalar operation does (no fused multiply–add).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn touch_batch_avx2<const FRICTION: bool>(
    model: &ContactModel,
    b: &mut ContactBatch,
    dt: f64,
) {
    touch_batch::<FRICTION>(model, b, dt)
}

/// A contact has opened: its tangential spring's energy is lost.
#[cold]
fn forget(c: PairCoeffs, hist: &mut DVec3) -> f64 {
    let lost = 0.5 * c.kt * hist.length_squared();
    *hist = DVec3::ZERO;
    lost
}

impl<const FRICTION: bool> Solid for Contact<FRICTION> {
    const ON: bool = true;
    const FRICTION: bool = FRICTION;
    #[inline(always)]
    fn touch(&self, p: Partners, t: &Touch, dt: f64, hist: &mut DVec3) -> Option<ContactOut> {
        let (co, ai, aj) = self.coeffs(p);
        Some(contact::contact::<FRICTION>(
            &co, t.n, t.delta, t.now, t.half, ai, aj, dt, hist,
        ))
    }
    #[inline(never)]
    fn touch_batch(&self, b: &mut ContactBatch, dt: f64) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2.
            return unsafe { touch_batch_avx2::<FRICTION>(&self.0, b, dt) };
        }
        touch_batch::<FRICTION>(&self.0, b, dt)
    }
    #[inline(always)]
    fn apart(&self, p: Partners, hist: &mut DVec3) -> f64 {
        if FRICTION {
            forget(self.coeffs(p).0, hist)
        } else {
            0.0
        }
    }
}

/// One bead–bead pair within reach, as a film sees it: radii, gap `h` (centre distance less
/// a_i + a_j), normal `n` from j to i, the end-of-step velocities and spins.
#[derive(Clone, Copy, Debug)]
pub struct FilmSite {
    pub ai: f64,
    pub aj: f64,
    pub aij: f64,
    pub h: f64,
    pub n: DVec3,
    pub vi: DVec3,
    pub vj: DVec3,
    pub wi: DVec3,
    pub wj: DVec3,
}

/// What the liquid between two beads does in the explicit pair stage.
pub trait PairFilm: Copy + Send + Sync {
    /// Whether the film applies forces in the pair stage (without, [`PairFilm::pair`] only
    /// counts, through [`PairFilm::count`], and the stage batches its contacts).
    const FORCES: bool;

    /// Whether [`PairFilm::count`] tallies anything (it needs each listed pair's gap, a
    /// square root, where nothing else of the walk needs one outside contact).
    const COUNTS: bool;

    /// How far beyond contact the film reaches, as a fraction of a_i + a_j (0: none).
    fn reach(&self) -> f64;

    /// What a film that applies no force tallies of a listed pair at gap `h`, where it is
    /// `within` reach (without a branch on it).
    fn count(&self, within: bool, h: f64, aij: f64, tally: &mut Tally);

    /// The film of a pair within reach: its force on i and torques on i and j (None where it
    /// applies none), with what it dissipates over `dt` tallied.
    fn pair(&self, s: &FilmSite, dt: f64, tally: &mut Tally) -> Option<LubOut>;
}

/// No liquid between the beads.
#[derive(Clone, Copy, Debug)]
pub struct NoFilm;

impl PairFilm for NoFilm {
    const FORCES: bool = false;
    const COUNTS: bool = false;
    #[inline(always)]
    fn reach(&self) -> f64 {
        0.0
    }
    #[inline(always)]
    fn count(&self, _: bool, _: f64, _: f64, _: &mut Tally) {}
    #[inline(always)]
    fn pair(&self, _: &FilmSite, _: f64, _: &mut Tally) -> Option<LubOut> {
        None
    }
}

/// Films applied in the pair stage at the step's velocities (physics.md §2).
#[derive(Clone, Copy, Debug)]
pub struct ExplicitFilm {
    pub model: LubricationModel,
    /// The pair factors when every bead is the same (else computed per pair).
    pub uniform: Option<PairFactors>,
    /// Tally the squeeze and the rolling resistance apart.
    pub mechanisms: bool,
}

impl PairFilm for ExplicitFilm {
    const FORCES: bool = true;
    const COUNTS: bool = false;
    #[inline(always)]
    fn reach(&self) -> f64 {
        self.model.outer_cutoff
    }
    #[inline(always)]
    fn count(&self, _: bool, _: f64, _: f64, _: &mut Tally) {}
    #[inline(always)]
    fn pair(&self, s: &FilmSite, dt: f64, tally: &mut Tally) -> Option<LubOut> {
        let lm = &self.model;
        if s.h >= lm.outer_cutoff * s.aij || s.h.is_nan() {
            return None;
        }
        let factors = match self.uniform {
            Some(u) => u,
            None => PairFactors::new(s.ai, s.aj).with_log_weight(lm.log_weight()),
        };
        let h_in = lm.inner_cutoff * s.aij;
        let r = PairResistance::new(&factors, lm.viscosity, s.h, h_in, s.aij, s.n);
        let out = lubrication::pair_with(&r, s.vi, s.vj, s.wi, s.wj);
        tally.dissipated_lubrication += out.power * dt;
        if self.mechanisms {
            tally.dissipated_squeeze += r.squeeze(s.vi, s.vj) * dt;
            tally.dissipated_film_rolling += r.rolling(s.wi, s.wj) * dt;
        }
        tally.lubricated_pairs += 1;
        Some(out)
    }
}

/// Films integrated by the implicit solver ([`super::films`]): the pair stage only counts them
/// (the list must still reach them).
#[derive(Clone, Copy, Debug)]
pub struct ImplicitFilm {
    pub outer_cutoff: f64,
}

impl PairFilm for ImplicitFilm {
    const FORCES: bool = false;
    const COUNTS: bool = true;
    #[inline(always)]
    fn reach(&self) -> f64 {
        self.outer_cutoff
    }
    #[inline(always)]
    fn count(&self, within: bool, h: f64, aij: f64, tally: &mut Tally) {
        tally.lubricated_pairs += (within & (h < self.outer_cutoff * aij)) as u64;
    }
    #[inline(always)]
    fn pair(&self, s: &FilmSite, _: f64, tally: &mut Tally) -> Option<LubOut> {
        self.count(true, s.h, s.aij, tally);
        None
    }
}

/// One bead facing a wall, as a film sees it: the bead's radius, the gap `h`, the wall's
/// normal `n` (pointing at the bead), the bead's velocity relative to the wall's surface and
/// its spin.
#[derive(Clone, Copy, Debug)]
pub struct WallSite {
    pub a: f64,
    pub h: f64,
    pub n: DVec3,
    pub v: DVec3,
    pub w: DVec3,
}

/// What the liquid between a bead and a wall does in the explicit per-bead stage.
pub trait WallFilm: Copy + Send + Sync {
    /// Whether any wall film is computed (without one, and without contact, the per-bead stage
    /// skips the walls).
    const ON: bool;

    /// The film of a bead at a wall: its force and torque on the bead (None where it applies
    /// none), with what it dissipates over `dt` tallied.
    fn wall(&self, s: &WallSite, dt: f64, tally: &mut Tally) -> Option<LubOut>;
}

/// Dry walls (or wall films left to the implicit solver).
#[derive(Clone, Copy, Debug)]
pub struct DryWalls;

impl WallFilm for DryWalls {
    const ON: bool = false;
    #[inline(always)]
    fn wall(&self, _: &WallSite, _: f64, _: &mut Tally) -> Option<LubOut> {
        None
    }
}

/// Wall films applied at the step's velocities.
#[derive(Clone, Copy, Debug)]
pub struct ExplicitWallFilm {
    pub model: LubricationModel,
    /// Tally the squeeze apart.
    pub mechanisms: bool,
}

impl WallFilm for ExplicitWallFilm {
    const ON: bool = true;
    #[inline(always)]
    fn wall(&self, s: &WallSite, dt: f64, tally: &mut Tally) -> Option<LubOut> {
        let lm = &self.model;
        let d = 2.0 * s.a;
        if s.h >= lm.outer_cutoff * d || s.h.is_nan() {
            return None;
        }
        let r = WallResistance::new(
            lm.viscosity,
            s.h,
            lm.inner_cutoff * d,
            s.a,
            s.n,
            lm.log_weight(),
        );
        let out = lubrication::wall_with(&r, s.v, s.w);
        tally.dissipated_lubrication += out.power * dt;
        if self.mechanisms {
            tally.dissipated_squeeze += r.squeeze(s.v) * dt;
        }
        Some(out)
    }
}

/// The contact law of a world, as data.
#[derive(Clone, Copy, Debug)]
pub enum SolidKind {
    None,
    Frictionless(ContactModel),
    Frictional(ContactModel),
}

/// The bead–bead films of a world, as data.
#[derive(Clone, Copy, Debug)]
pub enum FilmKind {
    None,
    Explicit(ExplicitFilm),
    Implicit(ImplicitFilm),
}

/// A stage run with the laws of the pair slots as types.
pub trait PairStage {
    type Out;
    fn run<S: Solid, M: PairFilm>(self, solid: S, film: M) -> Self::Out;
}

/// A stage run with the laws of the per-bead wall slots as types.
pub trait BeadStage {
    type Out;
    fn run<S: Solid, W: WallFilm>(self, solid: S, film: W) -> Self::Out;
}

/// The laws a world's step runs, resolved once from its effects and walls.
#[derive(Clone, Copy, Debug)]
pub struct Pipeline {
    pub solid: SolidKind,
    pub film: FilmKind,
    /// Whether the per-bead stage has walls to touch.
    pub walls: bool,
    /// Explicit wall films (None: dry walls, or wall films in the implicit solver).
    pub wall_film: Option<ExplicitWallFilm>,
}

impl Pipeline {
    /// The pipeline of `effects` over beads all alike (`uniform`: their pair factors, else
    /// computed per pair), with or without walls. With `implicit` the films, bead–bead and
    /// bead–wall, are left to the implicit solver; with `mechanisms` the films' dissipation is
    /// tallied by mechanism.
    pub fn new(
        effects: &Effects,
        walls: bool,
        uniform: Option<PairFactors>,
        implicit: bool,
        mechanisms: bool,
    ) -> Self {
        let solid = match effects.contact {
            None => SolidKind::None,
            Some(c) if effects.friction => SolidKind::Frictional(c),
            Some(c) => SolidKind::Frictionless(c),
        };
        let film = match effects.lubrication {
            None => FilmKind::None,
            Some(l) if implicit => FilmKind::Implicit(ImplicitFilm {
                outer_cutoff: l.outer_cutoff,
            }),
            Some(l) => FilmKind::Explicit(ExplicitFilm {
                model: l,
                uniform: uniform.map(|u| u.with_log_weight(l.log_weight())),
                mechanisms,
            }),
        };
        let wall_film = effects
            .lubrication
            .filter(|l| l.walls && walls && !implicit)
            .map(|model| ExplicitWallFilm { model, mechanisms });
        Self {
            solid,
            film,
            walls,
            wall_film,
        }
    }

    /// Runs `stage` with the pair laws.
    pub fn pairs<V: PairStage>(&self, stage: V) -> V::Out {
        match self.solid {
            SolidKind::None => with_film(NoContact, self.film, stage),
            SolidKind::Frictionless(c) => with_film(Contact::<false>(c), self.film, stage),
            SolidKind::Frictional(c) => with_film(Contact::<true>(c), self.film, stage),
        }
    }

    /// Runs `stage` with the per-bead wall laws (no contact law without walls).
    pub fn beads<V: BeadStage>(&self, stage: V) -> V::Out {
        let solid = if self.walls {
            self.solid
        } else {
            SolidKind::None
        };
        match solid {
            SolidKind::None => with_wall_film(NoContact, self.wall_film, stage),
            SolidKind::Frictionless(c) => {
                with_wall_film(Contact::<false>(c), self.wall_film, stage)
            }
            SolidKind::Frictional(c) => with_wall_film(Contact::<true>(c), self.wall_film, stage),
        }
    }
}

fn with_film<S: Solid, V: PairStage>(solid: S, film: FilmKind, stage: V) -> V::Out {
    match film {
        FilmKind::None => stage.run(solid, NoFilm),
        FilmKind::Explicit(m) => stage.run(solid, m),
        FilmKind::Implicit(m) => stage.run(solid, m),
    }
}

fn with_wall_film<S: Solid, V: BeadStage>(
    solid: S,
    film: Option<ExplicitWallFilm>,
    stage: V,
) -> V::Out {
    match film {
        None => stage.run(solid, DryWalls),
        Some(m) => stage.run(solid, m),
    }
}
