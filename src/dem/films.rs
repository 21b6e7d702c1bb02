//! Implicit films: the lubrication of every film of a step (bead–bead and bead–wall) solved
//! together, so that beads move at the rate their films allow under any load, with any number
//! of films per bead, at the contact's time step and at any viscosity.
//!
//! With q = (v, ω) of every bead, M its masses and moments of inertia, the films give the
//! force −C q + g: C the assembled resistance (symmetric positive semi-definite, physics.md §2)
//! held over the step (its magnitudes from the gaps at the step's start, its directions — the
//! pairs' lines of centres, the walls' normals — at the middle of the step, where a sliding pair
//! has turned its line by u_t Δt / 2r), g the drag of the moving walls' films. Every other force P
//! (contacts, walls, gravity) is taken from the last evaluation, as in velocity Verlet. With
//! A = Δt M⁻¹C and α = 1 + 1/√2, a step is
//!
//! ```text
//! (1 + αA)² q_d = (1 + α²A) q_n + Δt (½ + α²A) M⁻¹P       the drift velocity
//! x_{n+1} = x_n + Δt v_d
//! J = Δt (g − C q_d)                                       the films' impulse
//! q_{n+1} = q_n + M⁻¹ (½Δt (P_n + P_{n+1}) + J)
//! ```
//!
//! Without films it is velocity Verlet. For a film alone (P = 0) each mode of A decays by
//! (1 + (2α−1)x)/(1 + αx)² per step, x its exponent: the L-stable, second-order accurate
//! approximation of e^{−x}, so a film of any stiffness stops its pair without overshoot. The
//! impulse is the film's resistance times the distance actually travelled, so with the squeeze
//! resistance averaged over the gap a pair sweeps in the step ([`lubrication::swept_exponent`])
//! the momentum a film takes is ∫ c dh, as in the exact motion. Under a sustained load the
//! steady state is C q_d = P exactly: the beads drift at the rate their films allow, with
//! q_{n+1} = q_d, whatever x (a split that decays the films before and after the other forces'
//! kicks drifts (x/2)·coth(x/2) times too fast, physics.md §2).
//!
//! The two factors (1 + αA) make two solves of the symmetric positive definite
//! K = M + αΔt C by conjugate gradients, preconditioned by K's 3 × 3 blocks of each bead's
//! translation and rotation. Only beads with a film enter the solve; pair sums run over fixed
//! chunks of beads in a fixed order, so the result does not depend on the thread count.

use super::contact::{Lanes, Lanes3, BATCH};
use super::ledger::Tally;
use super::lubrication::{
    self, LubricationModel, PairFactors, PairResistance, WallFactors, WallResistance,
};
use super::neighbour::{split_mut, NeighbourList, CHUNK};
use super::state::Beads;
use super::walls::{Rotation, Wall};
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use std::time::Instant;

/// The scheme's α = 1 + 1/√2: both factors of (1 + αx)² real, and second order.
pub const ALPHA: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;

/// The drift velocity of a free mode of exponent x = cΔt/m as a fraction of its velocity at
/// the step's start: φ(x) = (1 + α²x)/(1 + αx)².
#[inline]
pub fn drift_factor(x: f64) -> f64 {
    let d = 1.0 + ALPHA * x;
    (1.0 + ALPHA * ALPHA * x) / (d * d)
}

/// The velocity of a free mode of exponent x at the step's end as a fraction of its velocity at
/// the start: 1 − x φ(x) = (1 + (2α − 1)x)/(1 + αx)², in (0, 1] and falling to 0 as x grows.
#[inline]
pub fn decay_factor(x: f64) -> f64 {
    1.0 - x * drift_factor(x)
}

/// Solver figures, summed over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FilmStats {
    /// Linear solves (two per step).
    pub solves: u64,
    /// Conjugate-gradient iterations over all solves.
    pub iterations: u64,
    /// Solves stopped at the iteration limit before reaching the tolerance.
    pub unconverged: u64,
    /// The most iterations one solve took.
    pub max_iterations: u64,
    /// Where the films' time went.
    pub times: FilmTimes,
}

/// Wall time of the films' parts, seconds summed over a run: collecting the films with their
/// swept exponents, indices and preconditioner ([`Films::build`]); the passes over the films
/// by bead i; the gathers of their j sides, with each pass's per-bead terms; the solver's
/// vector updates. The rest of the films' stage is the step's own loops over the beads and
/// the energy tally.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FilmTimes {
    pub build: f64,
    pub passes: f64,
    pub gather: f64,
    pub updates: f64,
}

impl FilmTimes {
    /// The parts by name, in the order they are listed.
    pub fn parts(&self) -> [(&'static str, f64); 4] {
        [
            ("build", self.build),
            ("passes", self.passes),
            ("gather", self.gather),
            ("updates", self.updates),
        ]
    }
}

/// A bead–bead film: compact indices i < j, its normal at the middle of the step, its X11A
/// (averaged over the gap it sweeps) and the ln(1/ξ) of its Y functions, which with the
/// pairs' factors and η give its resistance ([`Films::resistance`]): 48 bytes, half the
/// resistance's own, for the solve's passes to stream.
#[derive(Clone, Copy, Debug)]
struct PairFilm {
    i: u32,
    j: u32,
    n: DVec3,
    xa: f64,
    log: f64,
}

/// The pair factors of the films, log weight applied: one set when every bead is the same,
/// else one per film.
#[derive(Clone, Debug)]
enum Factors {
    Uniform(PairFactors),
    PerFilm(Vec<PairFactors>),
}

impl Default for Factors {
    fn default() -> Self {
        Self::PerFilm(Vec::new())
    }
}

impl Factors {
    /// The resistance of film `p` at viscosity `eta`.
    #[inline(always)]
    fn resistance(&self, eta: f64, p: usize, f: &PairFilm) -> PairResistance {
        let factors = match self {
            Self::Uniform(u) => u,
            Self::PerFilm(v) => &v[p],
        };
        PairResistance::at(factors, eta, f.xa, f.log, f.n)
    }
}

/// A bead–wall film: compact bead, wall, resistance, the wall's velocity and the closest point
/// on its surface.
#[derive(Clone, Copy, Debug)]
struct WallFilm {
    k: u32,
    wall: u32,
    r: WallResistance,
    vw: DVec3,
    point: DVec3,
}

/// Bead–bead films of one chunk side by side, one array per quantity, so that
/// [`FilmBatch::run`] evaluates their forces as one loop the compiler vectorises (beads of one
/// size: the factors are the same for every film). The same bits as one film at a time.
#[derive(Default)]
struct FilmBatch {
    len: usize,
    /// Each film's slot in the chunk's j-side shares and its bead i, counted in the chunk.
    slot: [u32; BATCH],
    bead: [u32; BATCH],
    n: Lanes3,
    xa: Lanes,
    log: Lanes,
    /// v_i − v_j, ω_i, ω_j.
    u: Lanes3,
    wi: Lanes3,
    wj: Lanes3,
    /// Force and torque on i, torque on j.
    fi: Lanes3,
    ti: Lanes3,
    tj: Lanes3,
}

impl FilmBatch {
    /// Whether the processor runs the batch four films wide (AVX2), else two (SSE2).
    fn wide() -> bool {
        #[cfg(target_arch = "x86_64")]
        return std::arch::is_x86_feature_detected!("avx2");
        #[allow(unreachable_code)]
        false
    }

    #[inline(always)]
    fn run(&mut self, factors: &PairFactors, eta: f64) {
        for q in 0..self.len.min(BATCH) {
            let r = PairResistance::at(factors, eta, self.xa[q], self.log[q], self.n.get(q));
            let (fi, ti, tj) = r.forces_at(self.u.get(q), self.wi.get(q), self.wj.get(q));
            self.fi.set(q, fi);
            self.ti.set(q, ti);
            self.tj.set(q, tj);
        }
    }

    /// [`Self::run`] four films wide. The same bits: each lane rounds as the scalar operation
    /// does (no fused multiply–add).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(&mut self, factors: &PairFactors, eta: f64) {
        self.run(factors, eta)
    }

    /// The films' forces on the beads `k0..k0 + ov.len()` (as i) into `ov`, `ow`, and on their
    /// partners into `side` (the chunk's j-side shares), films in order: the sums of the
    /// film-by-film pass to the last bit.
    #[allow(clippy::too_many_arguments)]
    fn resist_chunk(
        factors: &PairFactors,
        eta: f64,
        wide: bool,
        pairs: &[PairFilm],
        start: &[usize],
        k0: usize,
        q: &Q,
        ov: &mut [DVec3],
        ow: &mut [DVec3],
        side: &mut [(DVec3, DVec3)],
    ) {
        let p0 = start[k0];
        let mut b = Self::default();
        let flush = |b: &mut Self, ov: &mut [DVec3], ow: &mut [DVec3], side: &mut [_]| {
            #[cfg(target_arch = "x86_64")]
            if wide {
                // SAFETY: `wide` is true only where the processor has AVX2.
                unsafe { b.run_avx2(factors, eta) }
            } else {
                b.run(factors, eta)
            }
            #[cfg(not(target_arch = "x86_64"))]
            b.run(factors, eta);
            for l in 0..b.len {
                let kk = b.bead[l] as usize;
                let fi = b.fi.get(l);
                ov[kk] -= fi;
                ow[kk] -= b.ti.get(l);
                side[b.slot[l] as usize] = (fi, -b.tj.get(l));
            }
            b.len = 0;
        };
        ov.fill(DVec3::ZERO);
        ow.fill(DVec3::ZERO);
        for kk in 0..ov.len() {
            let k = k0 + kk;
            let (vk, wk) = (q.v[k], q.w[k]);
            for (p, film) in (start[k]..).zip(&pairs[start[k]..start[k + 1]]) {
                let j = film.j as usize;
                let l = b.len;
                b.slot[l] = (p - p0) as u32;
                b.bead[l] = kk as u32;
                b.n.set(l, film.n);
                b.xa[l] = film.xa;
                b.log[l] = film.log;
                b.u.set(l, vk - q.v[j]);
                b.wi.set(l, wk);
                b.wj.set(l, q.w[j]);
                b.len += 1;
                if b.len == BATCH {
                    flush(&mut b, ov, ow, side);
                }
            }
        }
        flush(&mut b, ov, ow, side);
    }
}

/// How many beads ahead the gather of the j-side shares asks for its shares: the shares lie
/// scattered over the films' order, which the processor cannot guess (4 and 16 beads ahead
/// measured no faster).
const AHEAD: usize = 8;

/// Asks the processor to bring `x` (both ends of it) into the cache.
#[inline(always)]
fn prefetch<T>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch reads nothing and faults on no address.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let a = x as *const T as *const i8;
        _mm_prefetch::<_MM_HINT_T0>(a);
        _mm_prefetch::<_MM_HINT_T0>(a.wrapping_add(std::mem::size_of::<T>() - 1));
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
}

/// Velocities (or forces) of the beads of the solve: translation and rotation.
#[derive(Clone, Debug, Default)]
struct Q {
    v: Vec<DVec3>,
    w: Vec<DVec3>,
}

impl Q {
    /// `n` beads, all zero.
    fn zeroed(&mut self, n: usize) {
        self.v.clear();
        self.v.resize(n, DVec3::ZERO);
        self.w.clear();
        self.w.resize(n, DVec3::ZERO);
    }

    /// `n` beads, what was there left as it was: for the vectors whose every entry the step
    /// writes before it reads it (clearing them cost a pass over memory each).
    fn sized(&mut self, n: usize) {
        self.v.resize(n, DVec3::ZERO);
        self.w.resize(n, DVec3::ZERO);
    }

    /// Calls `f(k, v_k, w_k)` for every bead k, in parallel over fixed chunks; returns the sum
    /// of what it returns, chunk by chunk in order.
    fn update(&mut self, f: impl Fn(usize, &mut DVec3, &mut DVec3) -> f64 + Sync) -> f64 {
        let partial: Vec<f64> = self
            .v
            .par_chunks_mut(CHUNK)
            .zip(self.w.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (v, w))| {
                let mut sum = 0.0;
                for kk in 0..v.len() {
                    sum += f(c * CHUNK + kk, &mut v[kk], &mut w[kk]);
                }
                sum
            })
            .collect();
        partial.iter().sum()
    }
}

/// Σ a·b over both parts, summed chunk by chunk in order.
fn dot(a: &Q, b: &Q) -> f64 {
    let partial: Vec<f64> =
        a.v.par_chunks(CHUNK)
            .zip(a.w.par_chunks(CHUNK))
            .zip(b.v.par_chunks(CHUNK).zip(b.w.par_chunks(CHUNK)))
            .map(|((av, aw), (bv, bw))| {
                let mut s = 0.0;
                for k in 0..av.len() {
                    s += av[k].dot(bv[k]) + aw[k].dot(bw[k]);
                }
                s
            })
            .collect();
    partial.iter().sum()
}

/// The films of one step and their solver.
#[derive(Default)]
pub struct Films {
    /// Compact index → bead id, ascending.
    beads: Vec<u32>,
    /// Bead id → compact index (`u32::MAX`: no film), from the build of the step (cleared when
    /// the beads are renumbered).
    index: Vec<u32>,
    /// By compact i; `start[k]..start[k + 1]` are the films of compact bead k as i.
    pairs: Vec<PairFilm>,
    /// The films each chunk of beads found at the build, by bead id (kept for the next).
    found: Vec<Vec<PairFilm>>,
    factors: Factors,
    eta: f64,
    start: Vec<usize>,
    /// `rstart[k]..rstart[k + 1]` index `rpair`: the films in which compact bead k is j.
    rstart: Vec<usize>,
    rpair: Vec<u32>,
    /// By compact bead; `wstart[k]..wstart[k + 1]` are its wall films.
    walls: Vec<WallFilm>,
    wstart: Vec<usize>,
    mass: Vec<f64>,
    inertia: Vec<f64>,
    /// Inverses of K's translational and rotational 3 × 3 blocks of each bead.
    pre: Vec<(DMat3, DMat3)>,
    /// The walls' drag g, the velocities q_n, the other forces P = G + g, the drift velocity
    /// q_d and the films' impulse J, of the beads of the solve.
    g: Q,
    q0: Q,
    p0: Q,
    qd: Q,
    impulse: Q,
    /// Scratch of the solver (`kq0`: K q_n).
    rhs: Q,
    kq0: Q,
    y: Q,
    r: Q,
    z: Q,
    p: Q,
    kp: Q,
    /// j-side resistance of each pair film, gathered after the pair pass.
    side_j: Vec<(DVec3, DVec3)>,
    dt: f64,
    pub stats: FilmStats,
}

/// What the films make of a step, per bead: the drift velocity (the positions move by Δt
/// times it), the velocity predicted at the step's end (seen by the dashpots), and what the
/// second half kick must add to the drift velocity besides the forces' half kick.
pub struct FilmMotion<'a> {
    pub v_mid: &'a mut [DVec3],
    pub w_mid: &'a mut [DVec3],
    pub v_end: &'a mut [DVec3],
    pub w_end: &'a mut [DVec3],
    pub kick_v: &'a mut [DVec3],
    pub kick_w: &'a mut [DVec3],
}

impl Films {
    /// Beads that take part in the solve.
    pub fn len(&self) -> usize {
        self.beads.len()
    }

    pub fn is_empty(&self) -> bool {
        self.beads.is_empty()
    }

    /// Bead–bead films of the step.
    pub fn pair_films(&self) -> usize {
        self.pairs.len()
    }

    /// The resistance of bead–bead film `p`.
    #[inline(always)]
    fn resistance(&self, p: usize) -> PairResistance {
        self.factors.resistance(self.eta, p, &self.pairs[p])
    }

    /// Collects the films at the step's start: every listed pair in its film or entering it
    /// within the step, and (with `lm.walls`) every bead's wall gaps below the cut-off, with
    /// the squeeze resistance averaged over the gap the film sweeps in the step.
    #[allow(clippy::too_many_arguments)]
    pub fn build(
        &mut self,
        lm: &LubricationModel,
        uniform: Option<PairFactors>,
        beads: &Beads,
        nl: &NeighbourList,
        walls: &[Wall],
        wall_mask: &[u64],
        rotation: Rotation,
        dt: f64,
    ) {
        let t0 = Instant::now();
        let (eta, lw) = (lm.viscosity, lm.log_weight());
        let n = beads.len();
        self.dt = dt;
        let b = beads;
        let pair_of = |i: usize, p: usize| -> Option<PairFilm> {
            let j = nl.j[p] as usize;
            let aij = b.radius[i] + b.radius[j];
            let d = b.x[i] - b.x[j];
            let r = d.length();
            if r <= 1e-12 * aij {
                return None;
            }
            let n = d / r;
            let h = r - aij;
            let h_out = lm.outer_cutoff * aij;
            // In the film now, or entering it within the step.
            let un = n.dot(b.v[i] - b.v[j]);
            if h >= h_out && h + un.min(0.0) * dt >= h_out {
                return None;
            }
            let h_in = lm.inner_cutoff * aij;
            let factors = uniform
                .unwrap_or_else(|| PairFactors::new(b.radius[i], b.radius[j]))
                .with_log_weight(lw);
            let m_red = b.mass[i] * b.mass[j] / (b.mass[i] + b.mass[j]);
            // The film acts along the line of centres at the middle of the step: a pair sliding
            // past its partner turns that line by u_t Δt / r within the step.
            let mid = d + (b.v[i] - b.v[j]) * (0.5 * dt);
            let n_mid = if mid.length_squared() > 0.0 {
                mid.normalize()
            } else {
                n
            };
            let (res, log) =
                PairResistance::with_log(&factors, eta, h.min(h_out), h_in, aij, n_mid);
            let swept = lubrication::xa_swept(&factors, aij, h_in, h_out, h);
            let x =
                lubrication::swept_exponent(un, h, dt, m_red, eta * res.xa, drift_factor, |h1| {
                    eta * swept(h1)
                });
            Some(PairFilm {
                i: i as u32,
                j: j as u32,
                n: n_mid,
                xa: x * m_red / (eta * dt),
                log,
            })
        };
        // Each chunk of beads collects its films into a buffer kept from step to step.
        let mut found = std::mem::take(&mut self.found);
        found.resize_with(n.div_ceil(CHUNK), Vec::new);
        found.par_iter_mut().enumerate().for_each(|(c, films)| {
            films.clear();
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                films.extend((nl.start[i]..nl.start[i + 1]).filter_map(|p| pair_of(i, p)));
            }
        });
        type Found = (u32, u32, WallResistance, DVec3, DVec3);
        let halfway = Rotation::new(rotation.angle + 0.5 * rotation.omega * dt, rotation.omega);
        let wall_of = |i: usize| -> Vec<Found> {
            let mut out = Vec::new();
            let (mut mask, a) = (wall_mask[i], b.radius[i]);
            while mask != 0 {
                let wi = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let q = walls[wi].query(b.x[i], rotation);
                let h = q.distance - a;
                let (h_in, h_out) = (lm.inner_cutoff * 2.0 * a, lm.outer_cutoff * 2.0 * a);
                let un = q.normal.dot(b.v[i] - q.velocity);
                if h >= h_out && h + un.min(0.0) * dt >= h_out {
                    continue;
                }
                // The wall as the bead meets it at the middle of the step (its normal turns as
                // the bead moves along a curved wall, and the stirrer turns).
                let xm = b.x[i] + b.v[i] * (0.5 * dt);
                let q = walls[wi].query(xm, halfway);
                let mut res = WallResistance::new(eta, h.min(h_out), h_in, a, q.normal, lw);
                let p = WallFactors::new(a).with_log_weight(lw);
                let swept = lubrication::wall_xa_swept(&p, h_in, h_out, h);
                let x = lubrication::swept_exponent(
                    un,
                    h,
                    dt,
                    b.mass[i],
                    eta * res.xa,
                    drift_factor,
                    |h1| eta * swept(h1),
                );
                res.xa = x * b.mass[i] / (eta * dt);
                out.push((
                    i as u32,
                    wi as u32,
                    res,
                    q.velocity,
                    xm - q.normal * q.distance,
                ));
            }
            out
        };
        let found_walls: Vec<Found> = if lm.walls && !walls.is_empty() {
            (0..n)
                .into_par_iter()
                .with_min_len(CHUNK)
                .flat_map_iter(wall_of)
                .collect()
        } else {
            Vec::new()
        };

        // The beads of the solve, in ascending id, and the compact indices.
        self.index.clear();
        self.index.resize(n, u32::MAX);
        for f in found.iter().flatten() {
            self.index[f.i as usize] = 0;
            self.index[f.j as usize] = 0;
        }
        for f in &found_walls {
            self.index[f.0 as usize] = 0;
        }
        self.beads.clear();
        for (i, slot) in self.index.iter_mut().enumerate() {
            if *slot == 0 {
                *slot = self.beads.len() as u32;
                self.beads.push(i as u32);
            }
        }
        let nc = self.beads.len();
        let idx = &self.index;
        self.eta = eta;
        self.factors = match uniform {
            Some(u) => Factors::Uniform(u.with_log_weight(lw)),
            None => Factors::PerFilm(
                found
                    .iter()
                    .flatten()
                    .map(|f| {
                        let (ai, aj) = (b.radius[f.i as usize], b.radius[f.j as usize]);
                        PairFactors::new(ai, aj).with_log_weight(lw)
                    })
                    .collect(),
            ),
        };
        self.pairs.clear();
        self.pairs.extend(found.iter().flatten().map(|f| PairFilm {
            i: idx[f.i as usize],
            j: idx[f.j as usize],
            ..*f
        }));
        self.found = found;
        self.walls.clear();
        self.walls
            .extend(found_walls.iter().map(|&(i, wall, r, vw, point)| WallFilm {
                k: idx[i as usize],
                wall,
                r,
                vw,
                point,
            }));
        // CSR by i (the pairs come sorted by i), the reverse index by j, and walls by bead.
        self.start.clear();
        self.start.resize(nc + 1, 0);
        for f in &self.pairs {
            self.start[f.i as usize + 1] += 1;
        }
        self.rstart.clear();
        self.rstart.resize(nc + 1, 0);
        for f in &self.pairs {
            self.rstart[f.j as usize + 1] += 1;
        }
        self.wstart.clear();
        self.wstart.resize(nc + 1, 0);
        for f in &self.walls {
            self.wstart[f.k as usize + 1] += 1;
        }
        for k in 0..nc {
            self.start[k + 1] += self.start[k];
            self.rstart[k + 1] += self.rstart[k];
            self.wstart[k + 1] += self.wstart[k];
        }
        self.rpair.clear();
        self.rpair.resize(self.pairs.len(), 0);
        let mut fill = self.rstart.clone();
        for (p, f) in self.pairs.iter().enumerate() {
            let s = &mut fill[f.j as usize];
            self.rpair[*s] = p as u32;
            *s += 1;
        }
        // Every share is written by the films' pass before the gather reads it.
        self.side_j
            .resize(self.pairs.len(), (DVec3::ZERO, DVec3::ZERO));

        // Masses, the walls' drag and the preconditioner.
        self.mass.clear();
        self.inertia.clear();
        for &i in &self.beads {
            self.mass.push(b.mass[i as usize]);
            self.inertia.push(1.0 / b.inv_inertia[i as usize]);
        }
        // The walls' drag is summed into g; the rest are written whole by the step.
        self.g.zeroed(nc);
        for q in [&mut self.q0, &mut self.p0, &mut self.qd, &mut self.impulse] {
            q.sized(nc);
        }
        self.prepare();
        self.stats.times.build += t0.elapsed().as_secs_f64();
    }

    /// The walls' drag g and the preconditioner, from the films' resistances.
    fn prepare(&mut self) {
        let nc = self.beads.len();
        for f in &self.walls {
            // g = C_w (v_w, 0): the film's force on a bead at rest.
            let (force, torque) = f.r.forces(-f.vw, DVec3::ZERO);
            self.g.v[f.k as usize] += force;
            self.g.w[f.k as usize] += torque;
        }
        let mut pre = std::mem::take(&mut self.pre);
        let s = ALPHA * self.dt;
        let block = |r: &PairResistance, yc: f64| {
            let nn = DMat3::from_cols(r.n * r.n.x, r.n * r.n.y, r.n * r.n.z);
            let t = DMat3::IDENTITY - nn;
            ((nn * r.xa + t * r.ya) * (r.eta * s), t * (yc * r.eta * s))
        };
        let one = |k: usize| {
            let mut dv = DMat3::from_diagonal(DVec3::splat(self.mass[k]));
            let mut dw = DMat3::from_diagonal(DVec3::splat(self.inertia[k]));
            for p in self.start[k]..self.start[k + 1] {
                let r = self.resistance(p);
                let (a, c) = block(&r, r.yc11);
                dv += a;
                dw += c;
            }
            for &p in &self.rpair[self.rstart[k]..self.rstart[k + 1]] {
                let r = self.resistance(p as usize);
                let (a, c) = block(&r, r.yc22);
                dv += a;
                dw += c;
            }
            for f in &self.walls[self.wstart[k]..self.wstart[k + 1]] {
                let r = PairResistance {
                    n: f.r.n,
                    eta: f.r.eta,
                    xa: f.r.xa,
                    ya: f.r.ya,
                    ..Default::default()
                };
                let (a, c) = block(&r, f.r.yc);
                dv += a;
                dw += c;
            }
            (dv.inverse(), dw.inverse())
        };
        (0..nc)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(one)
            .collect_into_vec(&mut pre);
        self.pre = pre;
    }

    /// `out` = C q: the films' resistance to the velocities `q` (the negative of their forces,
    /// without the walls' drag).
    fn resist(&mut self, q: &Q, out: &mut Q) {
        self.resist_then(q, out, |_, _, _| 0.0);
    }

    /// [`Self::resist`], then `then(k, out_v, out_w)` on each bead's sum in the same pass;
    /// returns the sum of what it returns, chunk by chunk in order.
    fn resist_then(
        &mut self,
        q: &Q,
        out: &mut Q,
        then: impl Fn(usize, &mut DVec3, &mut DVec3) -> f64 + Sync,
    ) -> f64 {
        let nc = self.beads.len();
        let (pairs, start, walls, wstart) = (&self.pairs, &self.start, &self.walls, &self.wstart);
        let (factors, eta) = (&self.factors, self.eta);
        let pair_sizes =
            (0..nc.div_ceil(CHUNK)).map(|c| start[((c + 1) * CHUNK).min(nc)] - start[c * CHUNK]);
        let sides = split_mut(&mut self.side_j, pair_sizes);
        let wide = FilmBatch::wide();
        let t0 = Instant::now();
        out.v
            .par_chunks_mut(CHUNK)
            .zip(out.w.par_chunks_mut(CHUNK))
            .zip(sides)
            .enumerate()
            .for_each(|(c, ((ov, ow), side))| {
                let k0 = c * CHUNK;
                // The bead–bead films first: of beads of one size in batches, else one by one.
                match factors {
                    Factors::Uniform(u) => {
                        FilmBatch::resist_chunk(u, eta, wide, pairs, start, k0, q, ov, ow, side)
                    }
                    Factors::PerFilm(_) => {
                        let p0 = start[k0];
                        for kk in 0..ov.len() {
                            let k = k0 + kk;
                            let (mut f, mut t) = (DVec3::ZERO, DVec3::ZERO);
                            for p in start[k]..start[k + 1] {
                                let film = &pairs[p];
                                let j = film.j as usize;
                                let r = factors.resistance(eta, p, film);
                                let (fi, ti, tj) = r.forces(q.v[k], q.v[j], q.w[k], q.w[j]);
                                f -= fi;
                                t -= ti;
                                side[p - p0] = (fi, -tj);
                            }
                            ov[kk] = f;
                            ow[kk] = t;
                        }
                    }
                }
                // Then the walls' films, onto each bead's sum.
                for kk in 0..ov.len() {
                    let k = k0 + kk;
                    for film in &walls[wstart[k]..wstart[k + 1]] {
                        let (fw, tw) = film.r.forces(q.v[k], q.w[k]);
                        ov[kk] -= fw;
                        ow[kk] -= tw;
                    }
                }
            });
        let t1 = Instant::now();
        self.stats.times.passes += (t1 - t0).as_secs_f64();
        let (rstart, rpair, side) = (&self.rstart, &self.rpair, &self.side_j);
        let sum = out.update(|k, v, w| {
            if let Some(r) = rstart.get(k + AHEAD..k + AHEAD + 2) {
                for &p in &rpair[r[0]..r[1]] {
                    prefetch(&side[p as usize]);
                }
            }
            for &p in &rpair[rstart[k]..rstart[k + 1]] {
                let (f, t) = side[p as usize];
                *v += f;
                *w += t;
            }
            then(k, v, w)
        });
        self.stats.times.gather += t1.elapsed().as_secs_f64();
        sum
    }

    /// `out` = K q = M q + αΔt C q; returns q · K q. (The masses are taken out of `self` for
    /// the pass, which borrows the rest of it.)
    fn apply_k(&mut self, q: &Q, out: &mut Q) -> f64 {
        let s = ALPHA * self.dt;
        let (m, inertia) = (
            std::mem::take(&mut self.mass),
            std::mem::take(&mut self.inertia),
        );
        let qkq = self.resist_then(q, out, |k, v, w| {
            *v = q.v[k] * m[k] + *v * s;
            *w = q.w[k] * inertia[k] + *w * s;
            q.v[k].dot(*v) + q.w[k].dot(*w)
        });
        (self.mass, self.inertia) = (m, inertia);
        qkq
    }

    /// z = P⁻¹ r with the block preconditioner.
    fn precondition(pre: &[(DMat3, DMat3)], r: &Q, z: &mut Q) {
        z.update(|k, v, w| {
            *v = pre[k].0 * r.v[k];
            *w = pre[k].1 * r.w[k];
            0.0
        });
    }

    /// Solves K x = `self.rhs` from the guess in `x` by preconditioned conjugate gradients, to
    /// ‖r‖ ≤ `tol` ‖rhs‖ in the preconditioner's norm or `max_iter` iterations. `kx` is K x of
    /// the guess where it is known already (a pass over the films saved).
    fn solve(&mut self, x: &mut Q, kx: Option<&Q>, tol: f64, max_iter: u64) {
        // The solve's own time, less its passes and gathers, is its vector updates.
        let t0 = Instant::now();
        let films_before = self.stats.times.passes + self.stats.times.gather;
        let nc = self.beads.len();
        let mut r = std::mem::take(&mut self.r);
        let mut z = std::mem::take(&mut self.z);
        let mut p = std::mem::take(&mut self.p);
        let mut kp = std::mem::take(&mut self.kp);
        for q in [&mut r, &mut z, &mut p, &mut kp] {
            q.sized(nc);
        }
        Self::precondition(&self.pre, &self.rhs, &mut z);
        let target = tol * tol * dot(&self.rhs, &z);
        match kx {
            Some(kx) => axpy_into(&mut r, &self.rhs, -1.0, kx),
            None => {
                self.apply_k(x, &mut kp);
                axpy_into(&mut r, &self.rhs, -1.0, &kp);
            }
        }
        Self::precondition(&self.pre, &r, &mut z);
        p.v.copy_from_slice(&z.v);
        p.w.copy_from_slice(&z.w);
        let mut rz = dot(&r, &z);
        let mut iterations = 0;
        while rz > target && iterations < max_iter {
            let pkp = self.apply_k(&p, &mut kp);
            if pkp <= 0.0 {
                break;
            }
            let rz_new = step_cg(&self.pre, x, &mut r, &mut z, &p, &kp, rz / pkp);
            xpay(&mut p, &z, rz_new / rz);
            rz = rz_new;
            iterations += 1;
        }
        self.stats.solves += 1;
        self.stats.iterations += iterations;
        self.stats.max_iterations = self.stats.max_iterations.max(iterations);
        if rz > target {
            self.stats.unconverged += 1;
        }
        (self.r, self.z, self.p, self.kp) = (r, z, p, kp);
        let films = self.stats.times.passes + self.stats.times.gather - films_before;
        self.stats.times.updates += t0.elapsed().as_secs_f64() - films;
    }

    /// The drift velocities and the films' impulses of the step, from the beads' velocities
    /// q_n and the other forces of the last evaluation (in `beads.f`, `beads.t`), written into
    /// `out` for every bead.
    pub fn step(&mut self, beads: &Beads, tol: f64, max_iter: u64, out: FilmMotion) {
        let dt = self.dt;
        if !self.beads.is_empty() {
            let ids = &self.beads;
            self.q0.update(|k, v, w| {
                let i = ids[k] as usize;
                (*v, *w) = (beads.v[i], beads.w[i]);
                0.0
            });
            self.drift(beads, tol, max_iter);
            // J = Δt (g − C q_d), with C q_d from the second solve's residual
            // r = M y − K q_d, K = M + αΔt C (no pass over the films).
            let s = 1.0 / (ALPHA * dt);
            let (rhs, r, g, qd) = (&self.rhs, &self.r, &self.g, &self.qd);
            let (mass, inertia) = (&self.mass, &self.inertia);
            self.impulse.update(|k, jv, jw| {
                let cv = (rhs.v[k] - r.v[k] - qd.v[k] * mass[k]) * s;
                let cw = (rhs.w[k] - r.w[k] - qd.w[k] * inertia[k]) * s;
                (*jv, *jw) = ((g.v[k] - cv) * dt, (g.w[k] - cw) * dt);
                0.0
            });
        }
        // Each bead writes its own slots, in parallel: a bead of the solve ends the step at
        // q_n + M⁻¹(½Δt(G_n + G_{n+1}) + J), from the drift velocity, the forces' second half
        // kick and what the films add besides; any other as if it had no film (velocity Verlet).
        let (index, jq, qd, q0) = (&self.index, &self.impulse, &self.qd, &self.q0);
        let (mass, inertia) = (&self.mass, &self.inertia);
        out.v_mid
            .par_iter_mut()
            .zip(out.w_mid.par_iter_mut())
            .zip(out.v_end.par_iter_mut().zip(out.w_end.par_iter_mut()))
            .zip(out.kick_v.par_iter_mut().zip(out.kick_w.par_iter_mut()))
            .enumerate()
            .for_each(|(i, (((vm, wm), (ve, we)), (kv, kw)))| {
                let k = index[i];
                if k == u32::MAX {
                    let dv = beads.f[i] * (0.5 * dt * beads.inv_mass[i]);
                    let dw = beads.t[i] * (0.5 * dt * beads.inv_inertia[i]);
                    *vm = beads.v[i] + dv;
                    *wm = beads.w[i] + dw;
                    *ve = *vm + dv;
                    *we = *wm + dw;
                    *kv = DVec3::ZERO;
                    *kw = DVec3::ZERO;
                    return;
                }
                let k = k as usize;
                let (jv, jw) = (jq.v[k], jq.w[k]);
                let (hv, hw) = (beads.f[i] * (0.5 * dt) + jv, beads.t[i] * (0.5 * dt) + jw);
                let (im, ii) = (1.0 / mass[k], 1.0 / inertia[k]);
                *vm = qd.v[k];
                *wm = qd.w[k];
                *ve = q0.v[k] + (hv + beads.f[i] * (0.5 * dt)) * im;
                *we = q0.w[k] + (hw + beads.t[i] * (0.5 * dt)) * ii;
                *kv = q0.v[k] + hv * im - qd.v[k];
                *kw = q0.w[k] + hw * ii - qd.w[k];
            });
    }

    /// Solves for the drift velocity q_d, from q_n.
    fn drift(&mut self, beads: &Beads, tol: f64, max_iter: u64) {
        let (dt, nc) = (self.dt, self.beads.len());
        let (ids, g) = (&self.beads, &self.g);
        self.p0.update(|k, v, w| {
            let i = ids[k] as usize;
            (*v, *w) = (beads.f[i] + g.v[k], beads.t[i] + g.w[k]);
            0.0
        });
        // rhs = M q_n + ½Δt P + α²Δt C (q_n + Δt M⁻¹ P).
        let mut u = std::mem::take(&mut self.y);
        u.sized(nc);
        let (q0, p0, mass, inertia) = (&self.q0, &self.p0, &self.mass, &self.inertia);
        u.update(|k, v, w| {
            *v = q0.v[k] + p0.v[k] * (dt / mass[k]);
            *w = q0.w[k] + p0.w[k] * (dt / inertia[k]);
            0.0
        });
        let mut cu = std::mem::take(&mut self.rhs);
        cu.sized(nc);
        self.resist(&u, &mut cu);
        let s = ALPHA * ALPHA * dt;
        let (q0, p0, mass, inertia) = (&self.q0, &self.p0, &self.mass, &self.inertia);
        cu.update(|k, v, w| {
            *v = q0.v[k] * mass[k] + p0.v[k] * (0.5 * dt) + *v * s;
            *w = q0.w[k] * inertia[k] + p0.w[k] * (0.5 * dt) + *w * s;
            0.0
        });
        self.rhs = cu;
        // K y = rhs, guessed from q_d ≈ q_n (exact in a steady drift): y = M⁻¹ K q_n.
        // (u is spent: its storage takes y.)
        let q0 = std::mem::take(&mut self.q0);
        let mut kq0 = std::mem::take(&mut self.kq0);
        kq0.sized(nc);
        self.apply_k(&q0, &mut kq0);
        let mut y = u;
        let (mass, inertia) = (&self.mass, &self.inertia);
        y.update(|k, v, w| {
            *v = kq0.v[k] / mass[k];
            *w = kq0.w[k] / inertia[k];
            0.0
        });
        self.solve(&mut y, None, tol, max_iter);
        // K q_d = M y, from q_n, whose K q_n is known.
        let (mass, inertia) = (&self.mass, &self.inertia);
        self.rhs.update(|k, v, w| {
            *v = y.v[k] * mass[k];
            *w = y.w[k] * inertia[k];
            0.0
        });
        let mut qd = std::mem::take(&mut self.qd);
        qd.v.copy_from_slice(&q0.v);
        qd.w.copy_from_slice(&q0.w);
        self.solve(&mut qd, Some(&kq0), tol, max_iter);
        (self.qd, self.q0, self.y, self.kq0) = (qd, q0, y, kq0);
    }

    /// The beads were moved to other slots (`new_slot[old]`); the films of the step follow.
    pub fn renumber(&mut self, new_slot: &[u32]) {
        for b in &mut self.beads {
            *b = new_slot[*b as usize];
        }
        self.index.clear();
    }

    /// The films' energy and torques over the step, once the beads have their velocities at its
    /// end: the energy they took is W_walls − Σ J · (q_n + q_{n+1})/2, the exact change of
    /// kinetic energy their impulses made; the walls' films do the work J_w · v_w.
    /// Of the tally, the squeeze and the rolling resistance are apportioned by the share each
    /// has of the films' dissipation rate at the drift velocities (with `mechanisms`).
    pub fn tally(&self, beads: &Beads, walls: &[Wall], mechanisms: bool) -> Tally {
        let dt = self.dt;
        let mut t = Tally::default();
        let mut kinetic = 0.0;
        for k in 0..self.beads.len() {
            let i = self.beads[k] as usize;
            kinetic += self.impulse.v[k].dot(0.5 * (self.q0.v[k] + beads.v[i]))
                + self.impulse.w[k].dot(0.5 * (self.q0.w[k] + beads.w[i]));
        }
        for f in &self.walls {
            let k = f.k as usize;
            let (force, _) = f.r.forces(self.qd.v[k] - f.vw, self.qd.w[k]);
            let j = force * dt;
            t.work_walls += j.dot(f.vw);
            let torque = f.point.cross(j).x / dt;
            if walls[f.wall as usize].rotating {
                t.stirrer_torque += torque;
            } else {
                t.wall_torque -= torque;
            }
        }
        t.dissipated_lubrication = t.work_walls - kinetic;
        if !mechanisms {
            return t;
        }
        let [total, squeeze, rolling] = self.dissipation_rates();
        if total > 0.0 {
            t.dissipated_squeeze = t.dissipated_lubrication * (squeeze / total);
            t.dissipated_film_rolling = t.dissipated_lubrication * (rolling / total);
        }
        t
    }

    /// The films' dissipation rate at the drift velocities, W: [all, squeeze, rolling]
    /// (summed over fixed chunks: the same on any number of threads).
    fn dissipation_rates(&self) -> [f64; 3] {
        let q = &self.qd;
        let pairs: Vec<[f64; 3]> = self
            .pairs
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(c, chunk)| {
                let mut s = [0.0; 3];
                for (pp, film) in chunk.iter().enumerate() {
                    let r = self.resistance(c * CHUNK + pp);
                    let (i, j) = (film.i as usize, film.j as usize);
                    let (vi, vj, wi, wj) = (q.v[i], q.v[j], q.w[i], q.w[j]);
                    let (fi, ti, tj) = r.forces(vi, vj, wi, wj);
                    s[0] -= fi.dot(vi - vj) + ti.dot(wi) + tj.dot(wj);
                    s[1] += r.squeeze(vi, vj);
                    s[2] += r.rolling(wi, wj);
                }
                s
            })
            .collect();
        let mut s = [0.0; 3];
        for p in &pairs {
            for m in 0..3 {
                s[m] += p[m];
            }
        }
        for film in &self.walls {
            let k = film.k as usize;
            let u = q.v[k] - film.vw;
            let (f, t) = film.r.forces(u, q.w[k]);
            s[0] -= f.dot(u) + t.dot(q.w[k]);
            s[1] += film.r.squeeze(u);
        }
        s
    }
}

/// out = a + s b.
fn axpy_into(out: &mut Q, a: &Q, s: f64, b: &Q) {
    out.update(|k, v, w| {
        *v = a.v[k] + b.v[k] * s;
        *w = a.w[k] + b.w[k] * s;
        0.0
    });
}

/// One conjugate-gradient update with step `a`: x += a p, r −= a K p, z = P⁻¹ r; returns r · z.
fn step_cg(pre: &[(DMat3, DMat3)], x: &mut Q, r: &mut Q, z: &mut Q, p: &Q, kp: &Q, a: f64) -> f64 {
    let partial: Vec<f64> =
        x.v.par_chunks_mut(CHUNK)
            .zip(x.w.par_chunks_mut(CHUNK))
            .zip(r.v.par_chunks_mut(CHUNK).zip(r.w.par_chunks_mut(CHUNK)))
            .zip(z.v.par_chunks_mut(CHUNK).zip(z.w.par_chunks_mut(CHUNK)))
            .enumerate()
            .map(|(c, (((xv, xw), (rv, rw)), (zv, zw)))| {
                let mut rz = 0.0;
                for kk in 0..xv.len() {
                    let k = c * CHUNK + kk;
                    xv[kk] += p.v[k] * a;
                    xw[kk] += p.w[k] * a;
                    rv[kk] -= kp.v[k] * a;
                    rw[kk] -= kp.w[k] * a;
                    zv[kk] = pre[k].0 * rv[kk];
                    zw[kk] = pre[k].1 * rw[kk];
                    rz += rv[kk].dot(zv[kk]) + rw[kk].dot(zw[kk]);
                }
                rz
            })
            .collect();
    partial.iter().sum()
}

/// p = z + β p.
fn xpay(p: &mut Q, z: &Q, beta: f64) {
    p.update(|k, v, w| {
        *v = z.v[k] + *v * beta;
        *w = z.w[k] + *w * beta;
        0.0
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A free film's decay matches e^{−x} to second order (the series of the error starts at
    /// α²(2α − 3) + 1/6 ≈ 1.37 x³; a first-order scheme would be off by x²/2), and is
    /// monotone in (0, 1] for any x (L-stable: no overshoot, no sign flip).
    #[test]
    fn a_free_film_decays_monotonically_to_second_order() {
        for x in [1e-4, 1e-3, 1e-2] {
            let err = decay_factor(x) - (-x).exp();
            assert!(err.abs() < 1.5 * x * x * x, "x = {x}: {err:e}");
        }
        let mut last = 1.0;
        for k in 0..200 {
            let x = 1e-3 * 1.1f64.powi(k);
            let g = decay_factor(x);
            assert!(g > 0.0 && g <= last, "x = {x}: {g}");
            last = g;
        }
        assert!(decay_factor(1e6) < 2e-6);
    }

    /// The batched pass over a chunk's films gives each bead's sum and each partner's share the
    /// bits of the film-by-film pass: one `PairResistance::forces` call per film, summed in
    /// order. Beads with none to many films, so that batches fill, flush mid-bead and end part
    /// full; gaps from touching to a radius; both widths the processor offers.
    #[test]
    fn the_batched_films_pass_gives_the_bits_of_the_film_by_film_pass() {
        use crate::rng::SplitMix64;
        let mut rng = SplitMix64::new(15);
        let (a, eta) = (0.9e-3, 0.37);
        let factors = PairFactors::new(a, a);
        let nb = 121;
        let vec =
            |rng: &mut SplitMix64, s: f64| DVec3::new(rng.normal(), rng.normal(), rng.normal()) * s;
        let mut q = Q::default();
        q.zeroed(nb);
        for k in 0..nb {
            q.v[k] = vec(&mut rng, 2.0);
            q.w[k] = vec(&mut rng, 3e3);
        }
        let (mut pairs, mut start) = (Vec::new(), vec![0]);
        for k in 0..nb {
            for _ in 0..(k * 7) % 9 {
                let xi = 10f64.powf(rng.range(-6.0, 0.0));
                pairs.push(PairFilm {
                    i: k as u32,
                    j: ((k + 1 + (rng.range(0.0, 1.0) * (nb - 1) as f64) as usize) % nb) as u32,
                    n: vec(&mut rng, 1.0).normalize(),
                    xa: factors.xa_sing / xi,
                    log: (1.0 / xi).ln(),
                });
            }
            start.push(pairs.len());
        }
        assert!(pairs.len() > 3 * BATCH && pairs.len() % BATCH != 0);
        // The film-by-film pass.
        let (mut fv, mut fw) = (vec![DVec3::ZERO; nb], vec![DVec3::ZERO; nb]);
        let mut fside = vec![(DVec3::ZERO, DVec3::ZERO); pairs.len()];
        for k in 0..nb {
            for p in start[k]..start[k + 1] {
                let film = &pairs[p];
                let j = film.j as usize;
                let r = PairResistance::at(&factors, eta, film.xa, film.log, film.n);
                let (fi, ti, tj) = r.forces(q.v[k], q.v[j], q.w[k], q.w[j]);
                fv[k] -= fi;
                fw[k] -= ti;
                fside[p] = (fi, -tj);
            }
        }
        let bits = |a: DVec3| a.to_array().map(f64::to_bits);
        for wide in [false, FilmBatch::wide()] {
            let (mut ov, mut ow) = (vec![DVec3::ONE; nb], vec![DVec3::ONE; nb]);
            let mut side = vec![(DVec3::ZERO, DVec3::ZERO); pairs.len()];
            FilmBatch::resist_chunk(
                &factors, eta, wide, &pairs, &start, 0, &q, &mut ov, &mut ow, &mut side,
            );
            for k in 0..nb {
                assert_eq!(bits(ov[k]), bits(fv[k]), "force on bead {k} (wide: {wide})");
                assert_eq!(
                    bits(ow[k]),
                    bits(fw[k]),
                    "torque on bead {k} (wide: {wide})"
                );
            }
            for (p, (s, f)) in side.iter().zip(&fside).enumerate() {
                assert_eq!(bits(s.0), bits(f.0), "partner's force of film {p}");
                assert_eq!(bits(s.1), bits(f.1), "partner's torque of film {p}");
            }
        }
    }
}
