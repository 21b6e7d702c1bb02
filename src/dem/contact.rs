//! Linear spring–dashpot contact with tangential history and a Coulomb cap (physics.md §1).
//!
//! The normal force is clipped at zero: a contact pushes, it never pulls. The closed-form
//! damping γ_n = −2 ln e √(m* k_n)/√(π² + ln² e) assumes a dashpot that may pull at the end of
//! the contact and gives too high a restitution once clipped, so the damping ratio is solved
//! here numerically from the exact clipped oscillator ([`damping_ratio_for_restitution`]).
//! Clipping also makes the friction impulse μ ∫F_n dt equal μ(1+e) m v_n exactly in gross
//! sliding, which a pulling dashpot (|F_n| > 0 while F_n < 0) would not.

use glam::DVec3;

/// How the normal stiffness is obtained.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Stiffness {
    /// k_n given directly (N/m), the same for every pair and for walls.
    Fixed { kn: f64 },
    /// LIGGGHTS "hooke" rule from Young's modulus, Poisson ratio and a characteristic
    /// impact velocity V_c: k_n = (16/15) √R* Y* (15 m* V_c² / (16 √R* Y*))^(1/5).
    Hooke {
        youngs_modulus: f64,
        poisson: f64,
        characteristic_velocity: f64,
    },
}

/// Material constants of the contact law, shared by all bead–bead and bead–wall contacts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactMaterial {
    pub stiffness: Stiffness,
    /// k_t / k_n (default 2/7).
    pub kt_ratio: f64,
    /// γ_t / γ_n (default 1).
    pub gamma_t_ratio: f64,
    /// Target coefficient of restitution of a head-on collision.
    pub restitution: f64,
    /// Coulomb friction coefficient μ.
    pub friction: f64,
}

/// Coefficients of one contact: stiffnesses (N/m) and dashpots (kg/s); the default, all
/// zero, is no contact.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairCoeffs {
    pub kn: f64,
    pub kt: f64,
    pub gn: f64,
    pub gt: f64,
    pub mu: f64,
}

/// The contact model as the pair kernels use it: the beads' material and the one bead–wall
/// contacts use, each with the damping ratio solved from its restitution, and cached
/// coefficients when every bead is the same.
#[derive(Clone, Copy, Debug)]
pub struct ContactModel {
    pub material: ContactMaterial,
    /// The law of bead–wall contacts: the beads' own unless the scene gives the walls one.
    /// Its Hooke rule takes Y* = E/(1 − ν²) of this material (a rigid wall of the beads'
    /// material by default).
    pub wall_material: ContactMaterial,
    /// Damping ratio ζ = γ_n / (2 √(m* k_n)) that gives the target restitution with clipping.
    pub zeta: f64,
    /// The same for bead–wall contacts.
    pub wall_zeta: f64,
    uniform_pair: Option<PairCoeffs>,
    uniform_wall: Option<PairCoeffs>,
}

impl ContactModel {
    /// `uniform` = Some((radius, mass)) when all beads are equal: the coefficients are then
    /// computed once instead of per contact. Walls use the beads' material.
    pub fn new(material: ContactMaterial, uniform: Option<(f64, f64)>) -> Self {
        Self::with_walls(material, material, uniform)
    }

    /// A model whose bead–wall contacts follow `wall_material`.
    pub fn with_walls(
        material: ContactMaterial,
        wall_material: ContactMaterial,
        uniform: Option<(f64, f64)>,
    ) -> Self {
        let mut m = Self {
            material,
            wall_material,
            zeta: damping_ratio_for_restitution(material.restitution),
            wall_zeta: damping_ratio_for_restitution(wall_material.restitution),
            uniform_pair: None,
            uniform_wall: None,
        };
        if let Some((a, mass)) = uniform {
            m.uniform_pair = Some(m.coeffs_raw(0.5 * a, 0.5 * mass, false));
            m.uniform_wall = Some(m.coeffs_raw(a, mass, true));
        }
        m
    }

    /// Bead–bead coefficients for radii a_i, a_j and masses m_i, m_j.
    #[inline]
    pub fn pair(&self, ai: f64, aj: f64, mi: f64, mj: f64) -> PairCoeffs {
        match self.uniform_pair {
            Some(c) => c,
            None => self.coeffs_raw(ai * aj / (ai + aj), mi * mj / (mi + mj), false),
        }
    }

    /// The coefficients of every bead–bead contact, where all beads are the same.
    #[inline]
    pub fn uniform_pair(&self) -> Option<PairCoeffs> {
        self.uniform_pair
    }

    /// Bead–wall coefficients (the wall has infinite mass and radius).
    #[inline]
    pub fn wall(&self, a: f64, m: f64) -> PairCoeffs {
        match self.uniform_wall {
            Some(c) => c,
            None => self.coeffs_raw(a, m, true),
        }
    }

    /// Coefficients for effective radius R* and effective mass m*, of a bead–wall contact when
    /// `wall`. Never inlined: inlined into a kernel, its `powf` may be computed for every
    /// contact even when the cached coefficients are used.
    #[inline(never)]
    pub fn coeffs_raw(&self, r_eff: f64, m_eff: f64, wall: bool) -> PairCoeffs {
        let (mat, zeta) = if wall {
            (&self.wall_material, self.wall_zeta)
        } else {
            (&self.material, self.zeta)
        };
        let kn = match mat.stiffness {
            Stiffness::Fixed { kn } => kn,
            Stiffness::Hooke {
                youngs_modulus,
                poisson,
                characteristic_velocity,
            } => {
                let y = if wall {
                    youngs_modulus / (1.0 - poisson * poisson)
                } else {
                    youngs_modulus / (2.0 * (1.0 - poisson * poisson))
                };
                let sr = r_eff.sqrt();
                let vc = characteristic_velocity;
                16.0 / 15.0 * sr * y * (15.0 * m_eff * vc * vc / (16.0 * sr * y)).powf(0.2)
            }
        };
        let gn = 2.0 * zeta * (m_eff * kn).sqrt();
        PairCoeffs {
            kn,
            kt: mat.kt_ratio * kn,
            gn,
            gt: mat.gamma_t_ratio * gn,
            mu: mat.friction,
        }
    }

    /// Duration of a head-on bead–bead contact with effective mass m* (s): the time during
    /// which the clipped normal force is non-zero.
    pub fn contact_duration(&self, kn: f64, m_eff: f64) -> f64 {
        (m_eff / kn).sqrt() * clipped_contact(self.zeta).1
    }

    /// The contact time of the undamped-clip closed form, t_c = π / √(k/m* − (γ/2m*)²), of a
    /// bead–bead contact (or a bead–wall one when `wall`): the time scale the automatic time
    /// step is taken from.
    pub fn oscillator_period_half(&self, kn: f64, m_eff: f64, wall: bool) -> f64 {
        let zeta = if wall { self.wall_zeta } else { self.zeta };
        let w0 = (kn / m_eff).sqrt();
        std::f64::consts::PI / (w0 * (1.0 - zeta * zeta).sqrt())
    }
}

/// Restitution and contact duration (in units of √(m*/k)) of the clipped linear
/// spring–dashpot with damping ratio ζ < 1: the overlap follows
/// x(t) = v₀/ω_d e^{−ζt} sin ω_d t until k x + γ ẋ = 0, i.e. tan ω_d t* = −2ζ ω_d/(1 − 2ζ²).
pub fn clipped_contact(zeta: f64) -> (f64, f64) {
    let wd = (1.0 - zeta * zeta).sqrt();
    let theta = std::f64::consts::PI - (2.0 * zeta * wd).atan2(1.0 - 2.0 * zeta * zeta);
    let ts = theta / wd;
    let e = -(-zeta * ts).exp() * (theta.cos() - zeta / wd * theta.sin());
    (e, ts)
}

/// Smallest restitution an underdamped clipped contact reaches: e → e⁻² ≈ 0.1353 as ζ → 1.
pub const MIN_RESTITUTION: f64 = 0.136;

/// Damping ratio ζ whose clipped contact rebounds with restitution `e` (bisection; e(ζ) is
/// monotone decreasing on [0, 1)).
pub fn damping_ratio_for_restitution(e: f64) -> f64 {
    if e >= 1.0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0f64, 0.999_999f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if clipped_contact(mid).0 > e {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// What a contact does in one step to the bead on the `n` side (bead i) and to its partner.
#[derive(Clone, Copy, Debug, Default)]
pub struct ContactOut {
    /// Force on i (the partner gets −force).
    pub force: DVec3,
    /// Torque on i.
    pub torque_i: DVec3,
    /// Torque on j (or on the wall, unused).
    pub torque_j: DVec3,
    /// Normal force magnitude (≥ 0).
    pub normal: f64,
    /// Energy dissipated in this step by the normal dashpot (and the clip), J.
    pub dissipated_normal: f64,
    /// Energy dissipated in this step by tangential slip and the tangential dashpot, J.
    pub dissipated_tangential: f64,
    /// Elastic energy stored in the contact after the step, J.
    pub elastic: f64,
}

/// Relative motion of the two surfaces at a contact: `v` = v_i − v_j and
/// `w_arm` = a_i ω_i + a_j ω_j (for a wall: a_i ω_i, with v_j the wall velocity).
#[derive(Clone, Copy, Debug, Default)]
pub struct RelativeMotion {
    pub v: DVec3,
    pub w_arm: DVec3,
}

impl RelativeMotion {
    /// Tangential slip velocity of the contact points for unit normal `n`.
    #[inline(always)]
    pub fn slip(&self, n: DVec3) -> DVec3 {
        self.v - n * self.v.dot(n) - self.w_arm.cross(n)
    }
}

/// One contact step for overlap `delta` > 0 along unit normal `n` (pointing from j to i).
/// `now` is the relative motion at the end of the step (the dashpots see it); `half` the
/// mid-step motion, whose slip times Δt is the exact tangential displacement of the step.
/// `ai`, `aj` are the lever arms of the torques. With `FRICTION`, `hist` is the tangential
/// spring displacement, updated in place (rotated into the current tangent plane,
/// incremented, and scaled with the force when Coulomb caps it).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn contact<const FRICTION: bool>(
    c: &PairCoeffs,
    n: DVec3,
    delta: f64,
    now: RelativeMotion,
    half: RelativeMotion,
    ai: f64,
    aj: f64,
    dt: f64,
    hist: &mut DVec3,
) -> ContactOut {
    let vn = now.v.dot(n);
    // Contact onset. The force of this step acts as the impulse F Δt over [t − Δt/2, t + Δt/2].
    // A contact that began within the last step (δ < |v_n| Δt), δ/|v_n| before t, has had its
    // dashpot working from then to t + Δt/2 with nothing applied yet, so this step applies the
    // dashpot impulse γ(δ + |v_n| Δt/2) of that whole interval. Without this the first step's
    // dashpot impulse depends on where the contact began within the step, an O(Δt) error that
    // dominates strongly damped contacts (e = 0.2 is off by up to 7% at Δt = t_c/50).
    // (Each quantity below is computed on both sides of its condition, then chosen: the law
    // has no branch, and a batch of contacts runs as one vector loop, [`ContactBatch::run`].)
    let approach = -vn * dt;
    let fresh = delta / approach + 0.5;
    let onset = if delta < approach { fresh } else { 1.0 };
    let fn_trial = c.kn * delta - c.gn * vn * onset;
    let fnorm = fn_trial.max(0.0);
    // Power balance of the normal part: d(KE)/dt = F_n v_n, dU/dt = −k δ v_n.
    let dissipated_normal = dt * vn * (c.kn * delta - fnorm);
    let mut out = ContactOut {
        force: n * fnorm,
        normal: fnorm,
        dissipated_normal,
        elastic: 0.5 * c.kn * delta * delta,
        ..Default::default()
    };
    if FRICTION {
        let vt = now.slip(n);
        // Keep the history in the tangent plane, preserving its length.
        let held = *hist;
        let u2_old = held.length_squared();
        let flat = held - n * held.dot(n);
        let u2 = flat.length_squared();
        let stretch = (u2_old / u2).sqrt();
        let flat = flat * if u2 > 0.0 { stretch } else { 1.0 };
        let mut u = if u2_old > 0.0 { flat } else { held };
        let u_old = u;
        let slip_half = half.slip(n);
        u += slip_half * dt;
        let ft = -(u * c.kt) - vt * c.gt;
        let cap = c.mu * fnorm;
        let ft2 = ft.length_squared();
        // Coulomb: scale spring and dashpot parts alike, so the spring keeps only the stretch
        // the slip gave it. (Resetting it to −(F_t + γ_t v_t)/k_t, as LAMMPS does, stretches it
        // backwards by γ_t v_t/k_t when the dashpot dominates, and as the slip slows that
        // stretch pulls the force below the cap in mid-slide: the friction impulse then falls
        // short of μ ∫F_n dt by 15% for e = 0.2.)
        let capped = cap / ft2.sqrt();
        let s = if ft2 > cap * cap { capped } else { 1.0 };
        let u_new = u * s;
        let ft = ft * s;
        *hist = u_new;
        out.force += ft;
        out.torque_i = (-n * ai).cross(ft);
        out.torque_j = (-n * aj).cross(ft);
        // Dissipated: the dashpot's s γ_t |v_t|² Δt, plus the work the scaled spring force did
        // over the step's slip minus the energy it kept. With u = u_old + slip Δt and s ≤ 1 the
        // latter is a positive-definite form in (u_old, slip Δt), so the ledger never decreases.
        let spring_work = s * c.kt * u.dot(slip_half) * dt;
        let kept = 0.5 * c.kt * (u_new.length_squared() - u_old.length_squared());
        out.dissipated_tangential = s * c.gt * vt.length_squared() * dt + (spring_work - kept);
        out.elastic += 0.5 * c.kt * u_new.length_squared();
    }
    out
}

/// How many contacts a [`ContactBatch`] holds (at most 32, the longest array with a `Default`).
pub const BATCH: usize = 32;

/// One value per contact of a batch.
pub type Lanes = [f64; BATCH];

/// One vector per contact of a batch, one array per component.
#[derive(Clone, Copy, Debug, Default)]
pub struct Lanes3 {
    pub x: Lanes,
    pub y: Lanes,
    pub z: Lanes,
}

impl Lanes3 {
    #[inline(always)]
    pub fn get(&self, q: usize) -> DVec3 {
        DVec3::new(self.x[q], self.y[q], self.z[q])
    }

    #[inline(always)]
    pub fn set(&mut self, q: usize, v: DVec3) {
        self.x[q] = v.x;
        self.y[q] = v.y;
        self.z[q] = v.z;
    }
}

/// Bead–bead contacts gathered from a chunk's pairs, one array per quantity, so that
/// [`ContactBatch::run`] evaluates [`contact`] over them as one loop without branches that the
/// compiler vectorises: a contact's chain of square roots and divisions is long, and only
/// independent contacts side by side keep the core busy while it runs.
#[derive(Clone, Debug, Default)]
pub struct ContactBatch {
    pub len: usize,
    /// Where each contact came from: its pair slot and its bead i, as the caller counts them.
    pub slot: [u32; BATCH],
    pub bead: [u32; BATCH],
    /// x_i − x_j and its length.
    pub d: Lanes3,
    pub r: Lanes,
    /// The overlap a_i + a_j − r.
    pub delta: Lanes,
    pub ai: Lanes,
    pub aj: Lanes,
    pub mi: Lanes,
    pub mj: Lanes,
    /// The relative motion at the end of the step and at its middle ([`RelativeMotion`]).
    pub v: Lanes3,
    pub w_arm: Lanes3,
    pub v_half: Lanes3,
    pub w_arm_half: Lanes3,
    /// The tangential springs, updated in place by [`ContactBatch::run`].
    pub hist: Lanes3,
    /// What [`ContactBatch::run`] gives each contact ([`ContactOut`]).
    pub force: Lanes3,
    pub torque_i: Lanes3,
    pub torque_j: Lanes3,
    pub dissipated_normal: Lanes,
    pub dissipated_tangential: Lanes,
    pub elastic: Lanes,
}

impl ContactBatch {
    pub fn is_full(&self) -> bool {
        self.len == BATCH
    }

    /// [`contact`] for each contact of the batch, with the coefficients `coeffs(a_i, a_j, m_i,
    /// m_j)`; the same bits as one call per contact. The normal is (x_i − x_j)/r, or x̂ where
    /// the centres coincide (r ≤ 10⁻¹² (a_i + a_j)).
    #[inline(always)]
    pub fn run<const FRICTION: bool>(
        &mut self,
        coeffs: impl Fn(f64, f64, f64, f64) -> PairCoeffs,
        dt: f64,
    ) {
        for q in 0..self.len.min(BATCH) {
            let (ai, aj, r) = (self.ai[q], self.aj[q], self.r[q]);
            let unit = self.d.get(q) / r;
            let n = if r > 1e-12 * (ai + aj) {
                unit
            } else {
                DVec3::X
            };
            let now = RelativeMotion {
                v: self.v.get(q),
                w_arm: self.w_arm.get(q),
            };
            let half = if FRICTION {
                RelativeMotion {
                    v: self.v_half.get(q),
                    w_arm: self.w_arm_half.get(q),
                }
            } else {
                now
            };
            let c = coeffs(ai, aj, self.mi[q], self.mj[q]);
            let mut hist = self.hist.get(q);
            let out = contact::<FRICTION>(&c, n, self.delta[q], now, half, ai, aj, dt, &mut hist);
            self.hist.set(q, hist);
            self.force.set(q, out.force);
            self.torque_i.set(q, out.torque_i);
            self.torque_j.set(q, out.torque_j);
            self.dissipated_normal[q] = out.dissipated_normal;
            self.dissipated_tangential[q] = out.dissipated_tangential;
            self.elastic[q] = out.elastic;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::pipeline::{Contact, Solid};
    use crate::rng::SplitMix64;

    /// Contacts of every kind the law branches on, side by side in one batch: fresh (the onset
    /// fraction below one), sticking, sliding (the Coulomb cap), springs out of the tangent
    /// plane or unstretched, and centres that coincide. 1.8 mm beads of zirconium silicate.
    fn contacts(rng: &mut SplitMix64) -> (ContactBatch, Vec<DVec3>) {
        let (a, aij) = (0.9e-3, 1.8e-3);
        let mut b = ContactBatch::default();
        let mut normals = Vec::new();
        let vec =
            |rng: &mut SplitMix64, s: f64| DVec3::new(rng.normal(), rng.normal(), rng.normal()) * s;
        for q in 0..BATCH - 3 {
            let delta = rng.range(0.0, 2e-6);
            let n = vec(rng, 1.0).normalize();
            let r = aij - delta;
            b.d.set(q, n * r);
            b.r[q] = r;
            normals.push(b.d.get(q) / r);
            b.delta[q] = delta;
            // The spring: none, small, or far past the cap (sliding); slow contacts stick,
            // fast ones may have begun within the step.
            let stretch = [0.0, 1e-9, 1e-5][q % 3];
            let speed = [0.01, 0.01, 2.0][q % 3];
            b.hist.set(q, vec(rng, stretch));
            for (v, s) in [
                (&mut b.v, speed),
                (&mut b.w_arm, speed),
                (&mut b.v_half, speed),
                (&mut b.w_arm_half, speed),
            ] {
                v.set(q, vec(rng, s));
            }
        }
        // Coincident centres.
        let q = BATCH - 3;
        b.r[q] = 0.0;
        b.delta[q] = aij;
        normals.push(DVec3::X);
        b.len = BATCH - 2;
        for q in 0..b.len {
            (b.ai[q], b.aj[q], b.mi[q], b.mj[q]) = (a, a, 1.2e-5, 1.2e-5);
            b.slot[q] = q as u32;
        }
        (b, normals)
    }

    fn check<const FRICTION: bool>() {
        let material = ContactMaterial {
            stiffness: Stiffness::Hooke {
                youngs_modulus: 2.1e11,
                poisson: 0.3,
                characteristic_velocity: 1.0,
            },
            kt_ratio: 2.0 / 7.0,
            gamma_t_ratio: 1.0,
            restitution: 0.5,
            friction: 0.3,
        };
        let model = ContactModel::new(material, Some((0.9e-3, 1.2e-5)));
        let mut rng = SplitMix64::new(7);
        let (mut b, normals) = contacts(&mut rng);
        let before = b.clone();
        let coeffs = |ai, aj, mi, mj| model.pair(ai, aj, mi, mj);
        // Through the pipeline's law, as the pair stage runs it (four wide where the
        // processor has AVX2).
        Contact::<FRICTION>(model).touch_batch(&mut b, 6e-7);
        let (mut slid, mut fresh) = (0, 0);
        for (q, &n) in normals.iter().enumerate() {
            let now = RelativeMotion {
                v: before.v.get(q),
                w_arm: before.w_arm.get(q),
            };
            let half = RelativeMotion {
                v: before.v_half.get(q),
                w_arm: before.w_arm_half.get(q),
            };
            let half = if FRICTION { half } else { now };
            let mut hist = before.hist.get(q);
            let c = coeffs(before.ai[q], before.aj[q], before.mi[q], before.mj[q]);
            let out = contact::<FRICTION>(
                &c,
                n,
                before.delta[q],
                now,
                half,
                0.9e-3,
                0.9e-3,
                6e-7,
                &mut hist,
            );
            let same = |a: DVec3, b: DVec3| {
                a.to_array().map(f64::to_bits) == b.to_array().map(f64::to_bits)
            };
            assert!(same(b.force.get(q), out.force), "force of contact {q}");
            assert!(
                same(b.torque_i.get(q), out.torque_i),
                "torque on i of contact {q}"
            );
            assert!(
                same(b.torque_j.get(q), out.torque_j),
                "torque on j of contact {q}"
            );
            assert!(same(b.hist.get(q), hist), "spring of contact {q}");
            for (x, y) in [
                (b.dissipated_normal[q], out.dissipated_normal),
                (b.dissipated_tangential[q], out.dissipated_tangential),
                (b.elastic[q], out.elastic),
            ] {
                assert_eq!(x.to_bits(), y.to_bits(), "energies of contact {q}");
            }
            let ft = out.force - n * out.normal;
            slid += (ft.length() >= 0.999 * c.mu * out.normal && out.normal > 0.0) as usize;
            fresh += (before.delta[q] < -now.v.dot(n) * 6e-7) as usize;
        }
        // The lanes past the batch's length are left as they were.
        assert_eq!(b.force.get(b.len).to_array(), [0.0; 3]);
        // The cases the law branches on were all there.
        if FRICTION {
            assert!(slid > 0 && slid < b.len, "{slid} of {} sliding", b.len);
        }
        assert!(fresh > 0 && fresh < b.len, "{fresh} of {} fresh", b.len);
    }

    /// A batch gives each contact the same bits as one call of the law per contact.
    #[test]
    fn a_batch_gives_each_contact_the_bits_of_one_call() {
        check::<true>();
        check::<false>();
    }
}
