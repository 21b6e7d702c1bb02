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

use super::contact::{self, ContactModel, ContactOut, PairCoeffs, RelativeMotion};
use super::ledger::Tally;
use super::lubrication::{self, LubricationModel, PairFactors, PairResistance, WallResistance};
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

/// What touching surfaces do (bead–bead and bead–wall).
pub trait Solid: Copy + Send + Sync {
    /// Whether surfaces touch at all (without, the walls are skipped unless a film needs them).
    const ON: bool;
    /// Contacts keep a tangential spring (the pair's history slot is read and written).
    const FRICTION: bool;

    /// A bead pair overlapping by `delta` along `n` (from j to i); `hist` is its tangential
    /// spring. None without contact.
    #[allow(clippy::too_many_arguments)]
    fn pair(
        &self,
        ai: f64,
        aj: f64,
        mi: f64,
        mj: f64,
        n: DVec3,
        delta: f64,
        now: RelativeMotion,
        half: RelativeMotion,
        dt: f64,
        hist: &mut DVec3,
    ) -> Option<ContactOut>;

    /// A bead of radius `a` and mass `m` overlapping a wall by `delta` along `n`.
    #[allow(clippy::too_many_arguments)]
    fn wall(
        &self,
        a: f64,
        m: f64,
        n: DVec3,
        delta: f64,
        now: RelativeMotion,
        half: RelativeMotion,
        dt: f64,
        hist: &mut DVec3,
    ) -> Option<ContactOut>;

    /// A pair apart: the energy its tangential spring held is tallied as lost, the contact
    /// having opened, and the spring cleared (nothing when it held none).
    fn pair_apart(&self, ai: f64, aj: f64, mi: f64, mj: f64, hist: &mut DVec3, tally: &mut Tally);

    /// A bead apart from a wall, as [`Solid::pair_apart`].
    fn wall_apart(&self, a: f64, m: f64, hist: &mut DVec3, tally: &mut Tally);
}

/// No contact law: beads pass through each other and the walls.
#[derive(Clone, Copy, Debug)]
pub struct NoContact;

impl Solid for NoContact {
    const ON: bool = false;
    const FRICTION: bool = false;
    #[inline(always)]
    fn pair(
        &self,
        _: f64,
        _: f64,
        _: f64,
        _: f64,
        _: DVec3,
        _: f64,
        _: RelativeMotion,
        _: RelativeMotion,
        _: f64,
        _: &mut DVec3,
    ) -> Option<ContactOut> {
        None
    }
    #[inline(always)]
    fn wall(
        &self,
        _: f64,
        _: f64,
        _: DVec3,
        _: f64,
        _: RelativeMotion,
        _: RelativeMotion,
        _: f64,
        _: &mut DVec3,
    ) -> Option<ContactOut> {
        None
    }
    #[inline(always)]
    fn pair_apart(&self, _: f64, _: f64, _: f64, _: f64, _: &mut DVec3, _: &mut Tally) {}
    #[inline(always)]
    fn wall_apart(&self, _: f64, _: f64, _: &mut DVec3, _: &mut Tally) {}
}

/// The spring–dashpot contact of [`contact::contact`], with friction and tangential history
/// when `FRICTION`.
#[derive(Clone, Copy, Debug)]
pub struct Contact<const FRICTION: bool>(pub ContactModel);

/// A contact has opened: its tangential spring's energy is lost.
#[cold]
fn forget(c: PairCoeffs, hist: &mut DVec3, tally: &mut Tally) {
    tally.dissipated_friction += 0.5 * c.kt * hist.length_squared();
    *hist = DVec3::ZERO;
}

impl<const FRICTION: bool> Solid for Contact<FRICTION> {
    const ON: bool = true;
    const FRICTION: bool = FRICTION;
    #[inline(always)]
    fn pair(
        &self,
        ai: f64,
        aj: f64,
        mi: f64,
        mj: f64,
        n: DVec3,
        delta: f64,
        now: RelativeMotion,
        half: RelativeMotion,
        dt: f64,
        hist: &mut DVec3,
    ) -> Option<ContactOut> {
        let co = self.0.pair(ai, aj, mi, mj);
        Some(contact::contact::<FRICTION>(
            &co, n, delta, now, half, ai, aj, dt, hist,
        ))
    }
    #[inline(always)]
    fn wall(
        &self,
        a: f64,
        m: f64,
        n: DVec3,
        delta: f64,
        now: RelativeMotion,
        half: RelativeMotion,
        dt: f64,
        hist: &mut DVec3,
    ) -> Option<ContactOut> {
        let co = self.0.wall(a, m);
        Some(contact::contact::<FRICTION>(
            &co, n, delta, now, half, a, 0.0, dt, hist,
        ))
    }
    #[inline(always)]
    fn pair_apart(&self, ai: f64, aj: f64, mi: f64, mj: f64, hist: &mut DVec3, tally: &mut Tally) {
        if FRICTION && *hist != DVec3::ZERO {
            forget(self.0.pair(ai, aj, mi, mj), hist, tally);
        }
    }
    #[inline(always)]
    fn wall_apart(&self, a: f64, m: f64, hist: &mut DVec3, tally: &mut Tally) {
        if FRICTION && *hist != DVec3::ZERO {
            forget(self.0.wall(a, m), hist, tally);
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
    /// How far beyond contact the film reaches, as a fraction of a_i + a_j (0: none).
    fn reach(&self) -> f64;

    /// The film of a pair within reach: adds its force on i and torques on i and j, and
    /// tallies what it dissipates over `dt`.
    fn pair(
        &self,
        s: &FilmSite,
        dt: f64,
        force_i: &mut DVec3,
        torque_i: &mut DVec3,
        torque_j: &mut DVec3,
        tally: &mut Tally,
    );
}

/// No liquid between the beads.
#[derive(Clone, Copy, Debug)]
pub struct NoFilm;

impl PairFilm for NoFilm {
    #[inline(always)]
    fn reach(&self) -> f64 {
        0.0
    }
    #[inline(always)]
    fn pair(
        &self,
        _: &FilmSite,
        _: f64,
        _: &mut DVec3,
        _: &mut DVec3,
        _: &mut DVec3,
        _: &mut Tally,
    ) {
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
    #[inline(always)]
    fn reach(&self) -> f64 {
        self.model.outer_cutoff
    }
    #[inline(always)]
    fn pair(
        &self,
        s: &FilmSite,
        dt: f64,
        force_i: &mut DVec3,
        torque_i: &mut DVec3,
        torque_j: &mut DVec3,
        tally: &mut Tally,
    ) {
        let lm = &self.model;
        if s.h < lm.outer_cutoff * s.aij {
            self.film(s, dt, force_i, torque_i, torque_j, tally);
        }
    }
}

impl ExplicitFilm {
    #[inline(always)]
    fn film(
        &self,
        s: &FilmSite,
        dt: f64,
        force_i: &mut DVec3,
        torque_i: &mut DVec3,
        torque_j: &mut DVec3,
        tally: &mut Tally,
    ) {
        let lm = &self.model;
        let factors = match self.uniform {
            Some(u) => u,
            None => PairFactors::new(s.ai, s.aj).with_log_weight(lm.log_weight()),
        };
        let r = PairResistance::new(
            &factors,
            lm.viscosity,
            s.h,
            lm.inner_cutoff * s.aij,
            s.aij,
            s.n,
        );
        let out = lubrication::pair_with(&r, s.vi, s.vj, s.wi, s.wj);
        *force_i += out.force_i;
        *torque_i += out.torque_i;
        *torque_j += out.torque_j;
        tally.dissipated_lubrication += out.power * dt;
        if self.mechanisms {
            tally.dissipated_squeeze += r.squeeze(s.vi, s.vj) * dt;
            tally.dissipated_film_rolling += r.rolling(s.wi, s.wj) * dt;
        }
        tally.lubricated_pairs += 1;
    }
}

/// Films integrated by the implicit solver ([`super::films`]): the pair stage only counts them
/// (the list must still reach them).
#[derive(Clone, Copy, Debug)]
pub struct ImplicitFilm {
    pub outer_cutoff: f64,
}

impl PairFilm for ImplicitFilm {
    #[inline(always)]
    fn reach(&self) -> f64 {
        self.outer_cutoff
    }
    #[inline(always)]
    fn pair(
        &self,
        s: &FilmSite,
        _: f64,
        _: &mut DVec3,
        _: &mut DVec3,
        _: &mut DVec3,
        t: &mut Tally,
    ) {
        if s.h < self.outer_cutoff * s.aij {
            t.lubricated_pairs += 1;
        }
    }
}

/// What the liquid between a bead and a wall does in the explicit per-bead stage.
pub trait WallFilm: Copy + Send + Sync {
    /// Whether any wall film is computed (without one, and without contact, the per-bead stage
    /// skips the walls).
    const ON: bool;

    /// The film of a bead of radius `a` at gap `h` from a wall whose normal `n` points at it,
    /// moving at `v` relative to the wall with spin `w`: adds its force and torque on the bead.
    #[allow(clippy::too_many_arguments)]
    fn wall(
        &self,
        a: f64,
        h: f64,
        n: DVec3,
        v: DVec3,
        w: DVec3,
        dt: f64,
        force: &mut DVec3,
        torque: &mut DVec3,
        tally: &mut Tally,
    );
}

/// Dry walls (or wall films left to the implicit solver).
#[derive(Clone, Copy, Debug)]
pub struct DryWalls;

impl WallFilm for DryWalls {
    const ON: bool = false;
    #[inline(always)]
    fn wall(
        &self,
        _: f64,
        _: f64,
        _: DVec3,
        _: DVec3,
        _: DVec3,
        _: f64,
        _: &mut DVec3,
        _: &mut DVec3,
        _: &mut Tally,
    ) {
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
    fn wall(
        &self,
        a: f64,
        h: f64,
        n: DVec3,
        v: DVec3,
        w: DVec3,
        dt: f64,
        force: &mut DVec3,
        torque: &mut DVec3,
        tally: &mut Tally,
    ) {
        let lm = &self.model;
        let d = 2.0 * a;
        if h < lm.outer_cutoff * d {
            self.film(a, h, n, v, w, dt, force, torque, tally);
        }
    }
}

impl ExplicitWallFilm {
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn film(
        &self,
        a: f64,
        h: f64,
        n: DVec3,
        v: DVec3,
        w: DVec3,
        dt: f64,
        force: &mut DVec3,
        torque: &mut DVec3,
        tally: &mut Tally,
    ) {
        let lm = &self.model;
        let d = 2.0 * a;
        let r = WallResistance::new(lm.viscosity, h, lm.inner_cutoff * d, a, n, lm.log_weight());
        let out = lubrication::wall_with(&r, v, w);
        *force += out.force_i;
        *torque += out.torque_i;
        tally.dissipated_lubrication += out.power * dt;
        if self.mechanisms {
            tally.dissipated_squeeze += r.squeeze(v) * dt;
        }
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
