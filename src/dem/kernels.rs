//! The force kernels of a step, chunk by chunk: the pair stage and the per-bead pass (gather,
//! walls, body forces, second half kick). Generic over the laws of [`super::pipeline`], so each
//! world runs a kernel with only its own effects compiled in.

use super::contact::{ContactBatch, RelativeMotion, BATCH};
use super::ledger::Tally;
use super::pipeline::{FilmSite, PairFilm, Partners, Solid, Touch, WallFilm, WallSite};
use super::walls::{Rotation, Wall};
use glam::DVec3;
use std::time::Instant;

/// Read-only inputs of the pair stage.
pub(super) struct PairCtx<'a> {
    pub x: &'a [DVec3],
    /// Mid-step velocities (tangential displacement increments).
    pub v_half: &'a [DVec3],
    pub w_half: &'a [DVec3],
    /// End-of-step velocities (dashpots, lubrication).
    pub v: &'a [DVec3],
    pub w: &'a [DVec3],
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    pub start: &'a [usize],
    pub j: &'a [u32],
    pub dt: f64,
    /// Where films apply no force here, walk the pairs in two passes
    /// ([`PairCtx::chunk_batched`]) rather than one with a branch on contact
    /// ([`PairCtx::chunk_one_pass`]); the same bits either way. Beads kept in spatial order
    /// touch their listed partners in no pattern the processor can guess, and two passes are
    /// faster (the steady full mill's pair stage 2.68 → 2.41 s); a numbering that keeps a
    /// packing's lattice (the slow drum beside LAMMPS) makes the branch a good guess, and one
    /// pass is faster (15.6 → 13.7 s there; docs/performance.md).
    pub two_pass: bool,
    /// Every bead's radius and mass where all beads are alike: the walks then read neither
    /// per pair (the same values, so the same bits).
    pub alike: Option<(f64, f64)>,
}

impl PairCtx<'_> {
    /// The pairs of beads `i0..i0 + f.len()`; `pf`, `pt`, `hist` are that range's pair slots.
    /// Each bead keeps the force and torque of its pairs on itself; those on j go per pair into
    /// `pf`, `pt` for the gather. `touching` is room for the batched walk's contacts, kept
    /// from chunk to chunk (its contents do not matter).
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    pub fn chunk<S: Solid, M: PairFilm>(
        &self,
        solid: &S,
        film: &M,
        i0: usize,
        f: &mut [DVec3],
        t: &mut [DVec3],
        pf: &mut [DVec3],
        pt: &mut [DVec3],
        hist: &mut [DVec3],
        touching: &mut Vec<Touching>,
    ) -> Tally {
        if S::ON && !M::FORCES {
            let out = Slots { f, t, pf, pt, hist };
            return match (self.two_pass, self.alike.is_some()) {
                (true, true) => self.chunk_batched::<S, M, true>(solid, film, i0, out, touching),
                (true, false) => self.chunk_batched::<S, M, false>(solid, film, i0, out, touching),
                (false, true) => self.chunk_one_pass::<S, M, true>(solid, film, i0, out),
                (false, false) => self.chunk_one_pass::<S, M, false>(solid, film, i0, out),
            };
        }
        // The laws as locals: their constants stay in registers, clear of the slices written.
        let (solid, film) = (*solid, *film);
        let mut tally = Tally::default();
        let k0 = self.start[i0];
        let reach_factor = 1.0 + film.reach();
        let mut scratch = DVec3::ZERO;
        for k in 0..f.len() {
            let i = i0 + k;
            let (xi, vi, wi, ai, mi) = (
                self.x[i],
                self.v[i],
                self.w[i],
                self.radius[i],
                self.mass[i],
            );
            let (mut fi, mut ti) = (DVec3::ZERO, DVec3::ZERO);
            for p in self.start[i]..self.start[i + 1] {
                let j = self.j[p] as usize;
                let s = p - k0;
                let d = xi - self.x[j];
                let r2 = d.length_squared();
                let aj = self.radius[j];
                let aij = ai + aj;
                let reach = aij * reach_factor;
                let (mut fp, mut tip, mut tjp) = (DVec3::ZERO, DVec3::ZERO, DVec3::ZERO);
                // Built only where used: the partner's mass is read for contacts alone.
                let partners = || Partners::Beads {
                    ai,
                    aj,
                    mi,
                    mj: self.mass[j],
                };
                let hk = if S::FRICTION {
                    &mut hist[s]
                } else {
                    &mut scratch
                };
                if r2 < reach * reach {
                    let r = r2.sqrt();
                    let n = if r > 1e-12 * aij {
                        d / r
                    } else {
                        tally.coincident += 1;
                        DVec3::X
                    };
                    let h = r - aij;
                    if h < 0.0 {
                        let now = RelativeMotion {
                            v: vi - self.v[j],
                            w_arm: wi * ai + self.w[j] * aj,
                        };
                        let half = if S::FRICTION {
                            RelativeMotion {
                                v: self.v_half[i] - self.v_half[j],
                                w_arm: self.w_half[i] * ai + self.w_half[j] * aj,
                            }
                        } else {
                            now
                        };
                        let touch = Touch {
                            n,
                            delta: -h,
                            now,
                            half,
                        };
                        if let Some(out) = solid.touch(partners(), &touch, self.dt, hk) {
                            fp += out.force;
                            tip += out.torque_i;
                            tjp += out.torque_j;
                            tally.dissipated_contact += out.dissipated_normal;
                            tally.dissipated_friction += out.dissipated_tangential;
                            tally.elastic += out.elastic;
                            tally.contacts += 1;
                        }
                    } else if S::FRICTION && *hk != DVec3::ZERO {
                        tally.dissipated_friction += solid.apart(partners(), hk);
                    }
                    let site = FilmSite {
                        ai,
                        aj,
                        aij,
                        h,
                        n,
                        vi,
                        vj: self.v[j],
                        wi,
                        wj: self.w[j],
                    };
                    if let Some(out) = film.pair(&site, self.dt, &mut tally) {
                        fp += out.force_i;
                        tip += out.torque_i;
                        tjp += out.torque_j;
                    }
                } else if S::FRICTION && *hk != DVec3::ZERO {
                    tally.dissipated_friction += solid.apart(partners(), hk);
                }
                fi += fp;
                ti += tip;
                pf[s] = -fp;
                pt[s] = tjp;
            }
            f[k] = fi;
            t[k] = ti;
        }
        tally
    }
}

/// A listed pair as both batched walks see it: partner j, slot s (from the chunk's first),
/// x_i − x_j and its square, j's radius and mass, a_i + a_j and the pair's reach.
struct Partner {
    j: usize,
    s: usize,
    d: DVec3,
    r2: f64,
    aj: f64,
    mj: f64,
    aij: f64,
    reach: f64,
}

/// A listed pair in contact, as the first pass of [`PairCtx::chunk`]'s batched walk finds it:
/// its slot, its bead i (counted from the chunk's first), x_i − x_j and its squared length.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Touching {
    slot: u32,
    bead: u32,
    d: DVec3,
    r2: f64,
}

/// How far from (a_i + a_j)², relative to it, the walk's test of contact takes the root: well
/// beyond the few roundings that separate r² < (a_i + a_j)² from √r² < a_i + a_j.
const ROOT_MARGIN: f64 = 1.0 / (1u64 << 40) as f64;

/// Whether a pair at squared distance `r2` touches, as the pair-by-pair walk decides it: r² is
/// below `rr` (its reach squared) and the rounded root r = √r² is below `aij` = a_i + a_j.
/// The squares decide alike beyond the margin (below aij²(1 − 2⁻⁴⁰) the root rounds below
/// aij, above aij²(1 + 2⁻⁴⁰) above it); within twice the margin the root decides (almost
/// never, so the one branch, on a single comparison, is always guessed right). Only the
/// contacts then take a square root, which would otherwise sit on every listed pair's chain.
#[inline(always)]
fn in_contact(r2: f64, aij: f64, rr: f64) -> bool {
    let a2 = aij * aij;
    let mut touches = (r2 < rr) & (r2 < a2 * (1.0 - ROOT_MARGIN));
    if (r2 - a2).abs() <= a2 * (2.0 * ROOT_MARGIN) {
        touches = by_root(r2, aij, rr);
    }
    touches
}

/// The test of contact by the root, for the rare pair at its edge.
#[cold]
#[inline(never)]
fn by_root(r2: f64, aij: f64, rr: f64) -> bool {
    (r2 < rr) & (r2.sqrt() < aij)
}

impl PairCtx<'_> {
    /// Bead i's radius and mass: with `ALIKE`, every bead's, read from no array.
    #[inline(always)]
    fn size<const ALIKE: bool>(&self, alike: (f64, f64), i: usize) -> (f64, f64) {
        if ALIKE {
            alike
        } else {
            (self.radius[i], self.mass[i])
        }
    }

    /// Listed pair `p` of a bead at `xi` of radius `ai` (slots counted from `k0`): its
    /// partner and their geometry, the reach `reach_factor` × (a_i + a_j).
    #[inline(always)]
    fn partner<const ALIKE: bool>(
        &self,
        alike: (f64, f64),
        p: usize,
        k0: usize,
        xi: DVec3,
        ai: f64,
        reach_factor: f64,
    ) -> Partner {
        let j = self.j[p] as usize;
        let d = xi - self.x[j];
        let (aj, mj) = self.size::<ALIKE>(alike, j);
        let aij = ai + aj;
        Partner {
            j,
            s: p - k0,
            d,
            r2: d.length_squared(),
            aj,
            mj,
            aij,
            reach: aij * reach_factor,
        }
    }

    /// Every bead's radius and mass with `ALIKE` (zeros, unused, without).
    #[inline(always)]
    fn alike<const ALIKE: bool>(&self) -> (f64, f64) {
        match self.alike {
            Some(s) if ALIKE => s,
            _ => (0.0, 0.0),
        }
    }

    /// Puts the contact of pair slot `s` (bead i0 + k with partner j, x_i − x_j = `d` of
    /// length `r`) at place q of the batch: its overlap, the beads' radii and masses, their
    /// relative motions and, with friction, its `spring`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn to_batch<const ALIKE: bool>(
        &self,
        alike: (f64, f64),
        batch: &mut ContactBatch,
        q: usize,
        s: usize,
        i0: usize,
        k: usize,
        j: usize,
        d: DVec3,
        r: f64,
        spring: Option<DVec3>,
    ) {
        let i = i0 + k;
        let ((ai, mi), (aj, mj)) = (self.size::<ALIKE>(alike, i), self.size::<ALIKE>(alike, j));
        batch.slot[q] = s as u32;
        batch.bead[q] = k as u32;
        batch.d.set(q, d);
        batch.r[q] = r;
        batch.delta[q] = ai + aj - r;
        batch.ai[q] = ai;
        batch.aj[q] = aj;
        batch.mi[q] = mi;
        batch.mj[q] = mj;
        batch.v.set(q, self.v[i] - self.v[j]);
        batch.w_arm.set(q, self.w[i] * ai + self.w[j] * aj);
        if let Some(u) = spring {
            batch.v_half.set(q, self.v_half[i] - self.v_half[j]);
            batch
                .w_arm_half
                .set(q, self.w_half[i] * ai + self.w_half[j] * aj);
            batch.hist.set(q, u);
        }
    }
}

impl PairCtx<'_> {
    /// [`PairCtx::chunk`] where films apply no force in this stage, in two passes over the
    /// chunk's pairs. The first finds the pairs in contact without a branch on it (a pair's
    /// contact is a coin toss that the processor cannot predict): every pair is written at the
    /// end of `touching`, which grows only where the pair touches; the others' slots get
    /// zeros and their springs, where a contact has opened, are let go. The second gathers the
    /// contacts into batches and runs the contact law over each batch at once
    /// ([`ContactBatch`]). The same bits as the pair-by-pair loop: forces, torques and springs
    /// are summed in the pairs' order, and so are the tallies, with the springs let go merged
    /// in at their places.
    #[inline(always)]
    fn chunk_batched<S: Solid, M: PairFilm, const ALIKE: bool>(
        &self,
        solid: &S,
        film: &M,
        i0: usize,
        out: Slots,
        touching: &mut Vec<Touching>,
    ) -> Tally {
        let Slots { f, t, pf, pt, hist } = out;
        let (solid, film) = (*solid, *film);
        let alike = self.alike::<ALIKE>();
        let mut tally = Tally::default();
        let k0 = self.start[i0];
        let reach_factor = 1.0 + film.reach();
        // Springs let go: (pair slot, energy lost), in the pairs' order.
        let mut let_go: Vec<(u32, f64)> = Vec::new();
        if touching.len() < pf.len() {
            touching.resize(pf.len(), Touching::default());
        }
        let mut m = 0;
        for k in 0..f.len() {
            let i = i0 + k;
            let (xi, (ai, mi)) = (self.x[i], self.size::<ALIKE>(alike, i));
            for p in self.start[i]..self.start[i + 1] {
                let Partner {
                    j: _,
                    s,
                    d,
                    r2,
                    aj,
                    mj,
                    aij,
                    reach,
                } = self.partner::<ALIKE>(alike, p, k0, xi, ai, reach_factor);
                let within = r2 < reach * reach;
                let touches = if M::COUNTS {
                    let h = r2.sqrt() - aij;
                    film.count(within, h, aij, &mut tally);
                    within & (h < 0.0)
                } else {
                    in_contact(r2, aij, reach * reach)
                };
                touching[m] = Touching {
                    slot: s as u32,
                    bead: k as u32,
                    d,
                    r2,
                };
                m += touches as usize;
                pf[s] = DVec3::ZERO;
                pt[s] = DVec3::ZERO;
                if S::FRICTION && !touches & hist[s].cmpne(DVec3::ZERO).any() {
                    let partners = Partners::Beads { ai, aj, mi, mj };
                    let_go.push((s as u32, solid.apart(partners, &mut hist[s])));
                }
            }
        }

        f.fill(DVec3::ZERO);
        t.fill(DVec3::ZERO);
        let mut batch = ContactBatch::default();
        let mut g = 0;
        for c in touching[..m].chunks(BATCH) {
            for (q, c) in c.iter().enumerate() {
                let (s, k) = (c.slot as usize, c.bead as usize);
                let j = self.j[k0 + s] as usize;
                let r = c.r2.sqrt();
                let aij = self.size::<ALIKE>(alike, i0 + k).0 + self.size::<ALIKE>(alike, j).0;
                if r <= 1e-12 * aij {
                    tally.coincident += 1;
                }
                let spring = S::FRICTION.then(|| hist[s]);
                self.to_batch::<ALIKE>(alike, &mut batch, q, s, i0, k, j, c.d, r, spring);
            }
            batch.len = c.len();
            solid.touch_batch(&mut batch, self.dt);
            let out = Slots { f, t, pf, pt, hist };
            add_back(&batch, &let_go, &mut g, S::FRICTION, &mut tally, out);
        }
        for &(_, lost) in &let_go[g..] {
            tally.dissipated_friction += lost;
        }
        tally
    }
}

impl PairCtx<'_> {
    /// [`PairCtx::chunk_batched`] in one pass over the pairs, with a branch on contact: the
    /// pairs in contact are gathered into batches and the contact law runs over each batch at
    /// once ([`ContactBatch`]). The same bits as the pair-by-pair loop: forces, torques and springs
    /// are summed in the pairs' order, and so are the tallies, with the springs let go where
    /// pairs came apart merged in at their places.
    #[inline(always)]
    fn chunk_one_pass<S: Solid, M: PairFilm, const ALIKE: bool>(
        &self,
        solid: &S,
        film: &M,
        i0: usize,
        out: Slots,
    ) -> Tally {
        let Slots { f, t, pf, pt, hist } = out;
        let (solid, film) = (*solid, *film);
        let alike = self.alike::<ALIKE>();
        let mut tally = Tally::default();
        let k0 = self.start[i0];
        let reach_factor = 1.0 + film.reach();
        let mut batch = ContactBatch::default();
        // Springs let go since the last flush: (pair slot, energy lost).
        let mut let_go = [(0u32, 0.0f64); BATCH];
        let mut gone = 0;
        f.fill(DVec3::ZERO);
        t.fill(DVec3::ZERO);
        // Each pair's slots are written once: by the flush where the pair touches, with zeros
        // in the walk where it does not.
        let flush = |batch: &mut ContactBatch,
                     let_go: &[(u32, f64)],
                     tally: &mut Tally,
                     f: &mut [DVec3],
                     t: &mut [DVec3],
                     pf: &mut [DVec3],
                     pt: &mut [DVec3],
                     hist: &mut [DVec3]| {
            solid.touch_batch(batch, self.dt);
            let mut g = 0;
            let out = Slots { f, t, pf, pt, hist };
            add_back(batch, let_go, &mut g, S::FRICTION, tally, out);
            for &(_, lost) in &let_go[g..] {
                tally.dissipated_friction += lost;
            }
            batch.len = 0;
        };
        let mut scratch = DVec3::ZERO;
        for k in 0..f.len() {
            let i = i0 + k;
            let (xi, (ai, mi)) = (self.x[i], self.size::<ALIKE>(alike, i));
            for p in self.start[i]..self.start[i + 1] {
                let Partner {
                    j,
                    s,
                    d,
                    r2,
                    aj,
                    mj,
                    aij,
                    reach,
                } = self.partner::<ALIKE>(alike, p, k0, xi, ai, reach_factor);
                let hk = if S::FRICTION {
                    &mut hist[s]
                } else {
                    &mut scratch
                };
                let mut apart = false;
                let mut touching = false;
                if r2 < reach * reach {
                    let r = r2.sqrt();
                    if r <= 1e-12 * aij {
                        tally.coincident += 1;
                    }
                    let h = r - aij;
                    if h < 0.0 {
                        touching = true;
                        let q = batch.len;
                        let spring = S::FRICTION.then_some(*hk);
                        self.to_batch::<ALIKE>(alike, &mut batch, q, s, i0, k, j, d, r, spring);
                        batch.len += 1;
                    } else {
                        apart = S::FRICTION && *hk != DVec3::ZERO;
                    }
                    film.count(true, h, aij, &mut tally);
                } else {
                    apart = S::FRICTION && *hk != DVec3::ZERO;
                }
                if !touching {
                    pf[s] = DVec3::ZERO;
                    pt[s] = DVec3::ZERO;
                }
                if apart {
                    let partners = Partners::Beads { ai, aj, mi, mj };
                    let_go[gone] = (s as u32, solid.apart(partners, hk));
                    gone += 1;
                }
                if batch.is_full() || gone == BATCH {
                    flush(&mut batch, &let_go[..gone], &mut tally, f, t, pf, pt, hist);
                    gone = 0;
                }
            }
        }
        flush(&mut batch, &let_go[..gone], &mut tally, f, t, pf, pt, hist);
        tally
    }
}

/// Where a chunk's pair stage writes: its beads' forces and torques, and its pairs' j-side
/// slots and springs.
struct Slots<'a> {
    f: &'a mut [DVec3],
    t: &'a mut [DVec3],
    pf: &'a mut [DVec3],
    pt: &'a mut [DVec3],
    hist: &'a mut [DVec3],
}

/// Adds a batch's contacts back in the pairs' order: each one's force and torque onto its
/// bead, its partner's share into the pair's slots, its spring (with `friction`) and its
/// tallies, the springs let go before it (`let_go[*g..]`, by slot) tallied at their places.
#[inline(always)]
fn add_back(
    batch: &ContactBatch,
    let_go: &[(u32, f64)],
    g: &mut usize,
    friction: bool,
    tally: &mut Tally,
    out: Slots,
) {
    for q in 0..batch.len {
        let s = batch.slot[q] as usize;
        while *g < let_go.len() && (let_go[*g].0 as usize) < s {
            tally.dissipated_friction += let_go[*g].1;
            *g += 1;
        }
        let k = batch.bead[q] as usize;
        let force = batch.force.get(q);
        out.f[k] += force;
        out.t[k] += batch.torque_i.get(q);
        out.pf[s] = -force;
        out.pt[s] = batch.torque_j.get(q);
        if friction {
            out.hist[s] = batch.hist.get(q);
        }
        tally.dissipated_contact += batch.dissipated_normal[q];
        tally.dissipated_friction += batch.dissipated_tangential[q];
        tally.elastic += batch.elastic[q];
        tally.contacts += 1;
    }
}

/// Read-only inputs of the per-bead pass.
pub(super) struct BeadCtx<'a> {
    pub x: &'a [DVec3],
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    pub inv_mass: &'a [f64],
    pub inv_inertia: &'a [f64],
    pub v_end: &'a [DVec3],
    pub w_end: &'a [DVec3],
    pub rstart: &'a [usize],
    pub rpair: &'a [u32],
    pub pair_force: &'a [DVec3],
    pub pair_torque: &'a [DVec3],
    pub walls: &'a [Wall],
    pub wall_mask: &'a [u64],
    /// `wall_start[i]..wall_start[i + 1]`: bead i's springs with the walls of its mask, in the
    /// walls' order (with friction).
    pub wall_start: &'a [u32],
    pub rotation: Rotation,
    pub gravity: Option<DVec3>,
    pub dt: f64,
    /// With implicit films, what the kick adds besides the forces' half kick.
    pub film_kick: Option<(&'a [DVec3], &'a [DVec3])>,
}

/// What one chunk of the per-bead pass returns: its wall tally, its first non-finite bead
/// (slot, what) and the seconds it spent in [gather, walls, body forces, kick].
pub(super) type BeadChunk = (Tally, Option<(usize, &'static str)>, [f64; 4]);

impl BeadCtx<'_> {
    /// Beads `i0..i0 + f.len()`; `v`, `w` are their mid-step velocities until kicked, `hist`
    /// their springs with the walls (with friction).
    #[allow(clippy::too_many_arguments)]
    pub fn chunk<S: Solid, W: WallFilm, const KICK: bool>(
        &self,
        solid: &S,
        film: &W,
        i0: usize,
        f: &mut [DVec3],
        t: &mut [DVec3],
        v: &mut [DVec3],
        w: &mut [DVec3],
        hist: &mut [DVec3],
    ) -> BeadChunk {
        let mut secs = [0.0; 4];
        let mut tally = Tally::default();
        let t0 = Instant::now();
        // Gather: the forces and torques stored for these beads as the j side of a pair.
        for k in 0..f.len() {
            let j = i0 + k;
            let (mut fj, mut tj) = (DVec3::ZERO, DVec3::ZERO);
            for &p in &self.rpair[self.rstart[j]..self.rstart[j + 1]] {
                fj += self.pair_force[p as usize];
                tj += self.pair_torque[p as usize];
            }
            f[k] += fj;
            t[k] += tj;
        }
        let t1 = Instant::now();
        secs[0] = (t1 - t0).as_secs_f64();
        if S::ON || W::ON {
            self.walls_of(solid, film, i0, f, t, v, w, hist, &mut tally);
        }
        let t2 = Instant::now();
        secs[1] = (t2 - t1).as_secs_f64();
        if let Some(g) = self.gravity {
            for (fk, m) in f.iter_mut().zip(&self.mass[i0..]) {
                *fk += g * *m;
            }
        }
        let t3 = Instant::now();
        secs[2] = (t3 - t2).as_secs_f64();
        let mut bad = None;
        if KICK {
            let dt = self.dt;
            if let Some((kv, kw)) = self.film_kick {
                for k in 0..f.len() {
                    v[k] += kv[i0 + k];
                    w[k] += kw[i0 + k];
                }
            }
            for k in 0..f.len() {
                let i = i0 + k;
                v[k] += f[k] * (0.5 * dt * self.inv_mass[i]);
                w[k] += t[k] * (0.5 * dt * self.inv_inertia[i]);
                if bad.is_none() {
                    if !self.x[i].is_finite() {
                        bad = Some((i, "position"));
                    } else if !(v[k].is_finite() && w[k].is_finite()) {
                        bad = Some((i, "velocity"));
                    }
                }
            }
        }
        secs[3] = t3.elapsed().as_secs_f64();
        (tally, bad, secs)
    }

    /// Bead–wall contact and films for the walls within reach.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn walls_of<S: Solid, W: WallFilm>(
        &self,
        solid: &S,
        film: &W,
        i0: usize,
        f: &mut [DVec3],
        t: &mut [DVec3],
        v_half: &[DVec3],
        w_half: &[DVec3],
        hist: &mut [DVec3],
        tally: &mut Tally,
    ) {
        let (solid, film) = (*solid, *film);
        let dt = self.dt;
        let mut none = DVec3::ZERO;
        for k in 0..f.len() {
            let i = i0 + k;
            let mut mask = self.wall_mask[i];
            if mask == 0 {
                continue;
            }
            // This bead's springs, one per wall of its mask in the walls' order.
            let mut spring = if S::FRICTION {
                (self.wall_start[i] - self.wall_start[i0]) as usize
            } else {
                0
            };
            let (xi, vi, wi, ai, mi) = (
                self.x[i],
                self.v_end[i],
                self.w_end[i],
                self.radius[i],
                self.mass[i],
            );
            let (mut fi, mut ti) = (DVec3::ZERO, DVec3::ZERO);
            while mask != 0 {
                let wi_idx = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let wall = &self.walls[wi_idx];
                if !W::ON && wall.beyond(xi, ai) {
                    // Out of contact at any angle of the wall: no force, no query; a spring
                    // left from a contact that opened is let go.
                    if S::FRICTION {
                        spring += 1;
                        let hk = &mut hist[spring - 1];
                        if *hk != DVec3::ZERO {
                            let partners = Partners::Wall { a: ai, m: mi };
                            tally.dissipated_friction += solid.apart(partners, hk);
                        }
                    }
                    continue;
                }
                let q = wall.query(xi, self.rotation);
                let h = q.distance - ai;
                if q.distance < 0.0 {
                    tally.in_wall += 1;
                    if tally.in_wall_first.is_none() {
                        tally.in_wall_first = Some((i as u32, wi_idx as u32, -q.distance / ai));
                    }
                }
                let mut fw = DVec3::ZERO;
                if S::ON {
                    let partners = Partners::Wall { a: ai, m: mi };
                    let hk = if S::FRICTION {
                        spring += 1;
                        &mut hist[spring - 1]
                    } else {
                        &mut none
                    };
                    if h < 0.0 {
                        let now = RelativeMotion {
                            v: vi - q.velocity,
                            w_arm: wi * ai,
                        };
                        let half = RelativeMotion {
                            v: v_half[k] - q.velocity,
                            w_arm: w_half[k] * ai,
                        };
                        let touch = Touch {
                            n: q.normal,
                            delta: -h,
                            now,
                            half,
                        };
                        if let Some(out) = solid.touch(partners, &touch, dt, hk) {
                            fw += out.force;
                            ti += out.torque_i;
                            tally.dissipated_contact += out.dissipated_normal;
                            tally.dissipated_friction += out.dissipated_tangential;
                            tally.elastic += out.elastic;
                            tally.wall_contacts += 1;
                        }
                    } else if S::FRICTION && *hk != DVec3::ZERO {
                        tally.dissipated_friction += solid.apart(partners, hk);
                    }
                }
                if W::ON {
                    let site = WallSite {
                        a: ai,
                        h,
                        n: q.normal,
                        v: vi - q.velocity,
                        w: wi,
                    };
                    if let Some(out) = film.wall(&site, dt, tally) {
                        fw += out.force_i;
                        ti += out.torque_i;
                    }
                }
                if fw != DVec3::ZERO {
                    fi += fw;
                    tally.work_walls += fw.dot(q.velocity) * dt;
                    let p = xi - q.normal * q.distance;
                    if wall.rotating {
                        tally.stirrer_torque += p.cross(fw).x;
                    } else {
                        tally.wall_torque -= p.cross(fw).x;
                    }
                }
            }
            f[k] += fi;
            t[k] += ti;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::contact::{ContactMaterial, ContactModel, Stiffness};
    use crate::dem::neighbour::NeighbourList;
    use crate::dem::pipeline::{Contact, NoFilm};
    use crate::rng::SplitMix64;

    /// The pair stage's two walks, reading the beads' radii and masses or taking them as all
    /// alike, give every force, torque, spring and tally the same bits:
    /// a cubic packing of 1.8 mm beads just touching, jittered by 1 µm so that about half its
    /// listed pairs overlap and the others are apart, some of these with springs still
    /// stretched (contacts that have just opened), and random motions.
    #[test]
    fn the_walk_in_two_passes_gives_the_bits_of_the_walk_in_one() {
        let (a, mass) = (0.9e-3, 1.2e-5);
        let mut rng = SplitMix64::new(3);
        let mut x = Vec::new();
        for i in 0..8 {
            for j in 0..8 {
                for k in 0..8 {
                    let p = DVec3::new(i as f64, j as f64, k as f64) * (2.0 * a);
                    let jitter = DVec3::new(rng.normal(), rng.normal(), rng.normal()) * 1e-6;
                    x.push(p + jitter);
                }
            }
        }
        let n = x.len();
        let vec = |rng: &mut SplitMix64, s: f64| {
            (0..n)
                .map(|_| DVec3::new(rng.normal(), rng.normal(), rng.normal()) * s)
                .collect::<Vec<_>>()
        };
        let (v, w, vh, wh) = (
            vec(&mut rng, 0.1),
            vec(&mut rng, 100.0),
            vec(&mut rng, 0.1),
            vec(&mut rng, 100.0),
        );
        let (radius, masses) = (vec![a; n], vec![mass; n]);
        let mut nl = NeighbourList::new(0.0, 0.1 * 2.0 * a);
        nl.build(&x, &radius, true);
        let hist: Vec<DVec3> = (0..nl.pairs())
            .map(|p| match p % 3 {
                0 => DVec3::ZERO,
                _ => DVec3::new(rng.normal(), rng.normal(), rng.normal()) * 1e-8,
            })
            .collect();
        let material = ContactMaterial {
            stiffness: Stiffness::Fixed { kn: 2000.0 },
            kt_ratio: 2.0 / 7.0,
            gamma_t_ratio: 1.0,
            restitution: 0.5,
            friction: 0.3,
        };
        let solid = Contact::<true>(ContactModel::new(material, Some((a, mass))));
        let walk = |two_pass: bool, alike: bool| {
            let ctx = PairCtx {
                x: &x,
                v_half: &vh,
                w_half: &wh,
                v: &v,
                w: &w,
                radius: &radius,
                mass: &masses,
                start: &nl.start,
                j: &nl.j,
                dt: 6e-6,
                two_pass,
                alike: alike.then_some((a, mass)),
            };
            let (mut f, mut t) = (vec![DVec3::ONE; n], vec![DVec3::ONE; n]);
            let (mut pf, mut pt) = (vec![DVec3::ONE; nl.pairs()], vec![DVec3::ONE; nl.pairs()]);
            let mut h = hist.clone();
            let tally = ctx.chunk(
                &solid,
                &NoFilm,
                0,
                &mut f,
                &mut t,
                &mut pf,
                &mut pt,
                &mut h,
                &mut Vec::new(),
            );
            let bits = |v: &[DVec3]| -> Vec<[u64; 3]> {
                v.iter().map(|d| d.to_array().map(f64::to_bits)).collect()
            };
            (bits(&f), bits(&t), bits(&pf), bits(&pt), bits(&h), tally)
        };
        let (one, two) = (walk(false, false), walk(true, false));
        let tally = one.5;
        // Contacts, pairs apart and springs let go were all there.
        let pairs = nl.pairs() as u64;
        assert!(
            tally.contacts > pairs / 4 && tally.contacts < 3 * pairs / 4,
            "{} of {pairs} pairs touch",
            tally.contacts
        );
        assert!(tally.dissipated_friction > 0.0);
        assert!(
            one.4
                != hist
                    .iter()
                    .map(|d| d.to_array().map(f64::to_bits))
                    .collect::<Vec<_>>()
        );
        assert!(one == two, "the two walks differ");
        // Beads all alike, their radius and mass read from no array: the same bits again.
        assert!(
            walk(false, true) == one,
            "the single pass differs for beads alike"
        );
        assert!(
            walk(true, true) == one,
            "the two passes differ for beads alike"
        );
    }

    /// The test of contact from the squares decides as the root does, ulp by ulp across
    /// contact and across the margin's edges, for sums of radii of every rounding and reaches
    /// at, just beyond and inside contact: a margin too thin (or a bound on the wrong side)
    /// disagrees at some step.
    #[test]
    fn contact_from_the_squares_is_contact_from_the_root() {
        let walk_by_root = |r2: f64, aij: f64, rr: f64| (r2 < rr) & (r2.sqrt() - aij < 0.0);
        let mut rng = SplitMix64::new(7);
        let mut checked = 0;
        for case in 0..400 {
            let aij = match case {
                0 => 1.8e-3,
                1 => 1.0,
                2 => 2.0f64.powi(-10),
                _ => 1e-4 + rng.uniform() * 4e-3,
            };
            let a2 = aij * aij;
            for rr in [a2, a2 * 1.1, (aij * 1.0001).powi(2), a2 * (1.0 - 1e-14)] {
                for centre in [a2, a2 * (1.0 - ROOT_MARGIN), a2 * (1.0 + ROOT_MARGIN), rr] {
                    let mut r2 = centre;
                    for _ in 0..64 {
                        r2 = r2.next_down();
                    }
                    for _ in 0..128 {
                        assert_eq!(
                            in_contact(r2, aij, rr),
                            walk_by_root(r2, aij, rr),
                            "r² {r2:e}, a_i + a_j {aij:e}, reach² {rr:e}"
                        );
                        r2 = r2.next_up();
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 800_000);
    }
}
