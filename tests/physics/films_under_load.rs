//! Hard case: films under a sustained load, at the contact's time step, from 0.1 to 100 Pa s.
//! Guards against: an implicit film that is stable but too weak — beads that sink, close and
//! touch faster than their films allow (a split of the films' decay around the other forces'
//! kicks drifts (x/2)·coth(x/2) times too fast: 5% at 1 Pa s, 4× at 10 Pa s here).
//!
//! Three loaded films: a bead sinking onto a plane through its wall film, a column of four beads
//! sinking onto a plane (each gap carries the weight above it, so the middle beads have two films
//! each), and a pair pressed together by the upper bead's weight while the lower one rests on a
//! dry plane. The load grows with the viscosity so that every case closes its gaps in the same
//! 20 ms, from 0.04 d to a few thousandths of d, at the contact's step (6.27 µs, 3,200 steps);
//! at 100 Pa s a film at its inner cut-off is then 150 times stiffer than one step can follow
//! explicitly.
//!
//! The reference is the law of physics.md §2 on the line of centres: each gap's film resists
//! with c(h) = η X(h), X11A = 6πa (1/(4ξ) + (9/40) ln(1/ξ)) with ξ = h/a between equal beads and
//! XA = 6πa (a/h + (1/5) ln(a/h)) against a wall. Quasi-statically each gap follows
//! ∫_{h(t)}^{h₀} c dh = W t, W its load; the beads' inertia shifts that by about
//! m W h/(ηK)² (K = 6πa² for a wall): 1% at 1 Pa s, 11% at 0.1 Pa s for these loads. So the
//! simulation is held, within 2% of every gap and of its rate of closing (the beads' velocities)
//! at every sampled time, to the motion with inertia
//! (the same equations integrated by RK4 at a step far below the film's time scale), and
//! wherever inertia is below 0.2% (from 1 Pa s on the wall films, 10 Pa s on the pair films),
//! also to the quasi-static closed form. Once a gap is within twice the inner cut-off, where the
//! contact takes over, its stack is no longer compared (at 0.1 Pa s the column's inertia closes a
//! gap before the 20 ms are up).

use crate::common::build;
use std::f64::consts::PI;

const A: f64 = 0.9e-3;
const D: f64 = 1.8e-3;
const T: f64 = 0.02;
const VISCOSITIES: [f64; 4] = [0.1, 1.0, 10.0, 100.0];

fn mass() -> f64 {
    6000.0 * 4.0 / 3.0 * PI * A * A * A
}

/// A gap's film: between two equal beads or against a wall.
#[derive(Clone, Copy, PartialEq)]
enum Film {
    Pair,
    Wall,
}

impl Film {
    /// X (without η) at gap h, held at the inner cut-off h_in = 0.001 d below it.
    fn x(self, h: f64) -> f64 {
        let h = h.max(0.001 * D);
        match self {
            Film::Pair => 6.0 * PI * A * (A / (4.0 * h) + 0.225 * (A / h).ln()),
            Film::Wall => 6.0 * PI * A * (A / h + 0.2 * (A / h).ln()),
        }
    }

    /// The relative size of inertia in the quasi-static motion from gap h0 under load w: the
    /// bead's m dv/dt against w, with v = w/c(h), is m w |c'(h)|/c(h)³, largest at h0.
    fn inertia(self, m: f64, eta: f64, w: f64, h0: f64) -> f64 {
        let c = eta * self.x(h0);
        let dc = eta * (self.x(1.001 * h0) - self.x(0.999 * h0)) / (0.002 * h0);
        m * w * dc.abs() / (c * c * c)
    }

    /// A primitive of X (for gaps above the inner cut-off).
    fn primitive(self, h: f64) -> f64 {
        let log_part = h * (A / h).ln() + h;
        match self {
            Film::Pair => 6.0 * PI * A * (A / 4.0 * h.ln() + 0.225 * log_part),
            Film::Wall => 6.0 * PI * A * (A * h.ln() + 0.2 * log_part),
        }
    }

    /// The quasi-static gap after time t from h0 under load w at viscosity eta.
    fn quasi_static(self, eta: f64, w: f64, h0: f64, t: f64) -> f64 {
        let (mut lo, mut hi) = (1e-3 * D, h0);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if eta * (self.primitive(h0) - self.primitive(mid)) > w * t {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }
}

/// A vertical stack of equal beads: bead 0 at the bottom over a plane at z = 0 (a wall film if
/// `wall_film`, else a fixed bead resting on the plane's contact), each with the load `g` per
/// unit mass; `gaps[k]` the gap below bead k.
struct Stack {
    wall_film: bool,
    gaps: Vec<f64>,
}

impl Stack {
    fn films(&self) -> Vec<Film> {
        (0..self.gaps.len())
            .map(|k| {
                if k == 0 && self.wall_film {
                    Film::Wall
                } else {
                    Film::Pair
                }
            })
            .collect()
    }

    /// The load each gap carries: the weight of the beads above it.
    fn loads(&self, g: f64) -> Vec<f64> {
        let n = self.gaps.len();
        (0..n).map(|k| (n - k) as f64 * mass() * g).collect()
    }

    /// The beads' quasi-static velocities at the start (each gap closing at W/c).
    fn start_velocities(&self, eta: f64, g: f64) -> Vec<f64> {
        let (films, loads) = (self.films(), self.loads(g));
        let mut v = 0.0;
        (0..self.gaps.len())
            .map(|k| {
                v -= loads[k] / (eta * films[k].x(self.gaps[k]));
                v
            })
            .collect()
    }

    /// The gaps and their rates of change with inertia at the sample times, by RK4 (a bottom
    /// bead without wall film stays on its plane). At most `N` beads.
    fn reference(&self, eta: f64, g: f64, times: &[f64]) -> Vec<(Vec<f64>, Vec<f64>)> {
        const N: usize = 4;
        let n = self.gaps.len();
        assert!(n <= N);
        let films = self.films();
        let m = mass();
        let fixed_bottom = !self.wall_film;
        // State: gaps and velocities; d(gap_k)/dt = v_k − v_{k−1}, and each bead feels gravity
        // and the films below and above it.
        let deriv = |z: &[f64; N], v: &[f64; N]| -> ([f64; N], [f64; N]) {
            let (mut dz, mut acc) = ([0.0; N], [0.0; N]);
            for k in 0..n {
                let below = if k == 0 { 0.0 } else { v[k - 1] };
                dz[k] = v[k] - below;
                acc[k] -= g;
                let f = eta * films[k].x(z[k]) * (v[k] - below);
                acc[k] -= f / m;
                if k > 0 {
                    acc[k - 1] += f / m;
                }
            }
            if fixed_bottom {
                (dz[0], acc[0]) = (0.0, 0.0);
            }
            (dz, acc)
        };
        let (mut z, mut v) = ([0.0; N], [0.0; N]);
        let v0 = self.start_velocities(eta, g);
        for k in 0..n {
            z[k] = self.gaps[k];
            v[k] = v0[k] - if fixed_bottom { v0[0] } else { 0.0 };
        }
        // Far below the film's time scale m/c at the smallest gap reached (≥ 2 h_in here).
        let h = 0.1 * m / (eta * Film::Wall.x(0.002 * D));
        let (mut t, mut out) = (0.0, Vec::new());
        let add = |a: &[f64; N], s: f64, b: &[f64; N]| -> [f64; N] {
            std::array::from_fn(|k| a[k] + s * b[k])
        };
        for &target in times {
            while t < target {
                let dt = h.min(target - t);
                let (k1z, k1v) = deriv(&z, &v);
                let (k2z, k2v) = deriv(&add(&z, 0.5 * dt, &k1z), &add(&v, 0.5 * dt, &k1v));
                let (k3z, k3v) = deriv(&add(&z, 0.5 * dt, &k2z), &add(&v, 0.5 * dt, &k2v));
                let (k4z, k4v) = deriv(&add(&z, dt, &k3z), &add(&v, dt, &k3v));
                for k in 0..n {
                    z[k] += dt / 6.0 * (k1z[k] + 2.0 * k2z[k] + 2.0 * k3z[k] + k4z[k]);
                    v[k] += dt / 6.0 * (k1v[k] + 2.0 * k2v[k] + 2.0 * k3v[k] + k4v[k]);
                }
                t += dt;
            }
            let rates = (0..n)
                .map(|k| v[k] - if k == 0 { 0.0 } else { v[k - 1] })
                .collect();
            out.push((z[..n].to_vec(), rates));
        }
        out
    }

    /// The scene: the beads on the z axis over a plane at z = 0, at their quasi-static speeds.
    fn scene(&self, eta: f64, g: f64) -> String {
        let v = self.start_velocities(eta, g);
        let mut beads = String::new();
        let mut z = 0.0;
        for k in 0..self.gaps.len() {
            let (zk, vk) = if k == 0 && !self.wall_film {
                // Resting on the plane's contact under the whole stack's weight.
                (A - self.loads(g)[0] / plane_stiffness(), 0.0)
            } else {
                (
                    z + self.gaps[k] + A,
                    v[k] - if self.wall_film { 0.0 } else { v[0] },
                )
            };
            beads += &format!(
                "[[beads.list]]\nposition = [0.0, 0.0, {zk:e}]\nvelocity = [0.0, 0.0, {vk:e}]\ndiameter = {D:e}\n"
            );
            z = zk + A;
        }
        format!(
            r#"
name = "films under load"
[run]
duration = {T:e}
sample_every = 1e-3
[material]
density = 6000.0
youngs_modulus = 5e6
poisson = 0.45
restitution = 0.5
[effects]
gravity = [0.0, 0.0, {gz:e}]
contact = true
[effects.lubrication]
viscosity = {eta:e}
walls = {walls}
[numerics]
lubrication = "implicit"
max_initial_overlap = 0.05
[[geometry.planes]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
{beads}"#,
            gz = -g,
            walls = self.wall_film,
        )
    }

    /// The load per unit mass that closes the fastest gap from its start to `end` in T,
    /// quasi-statically.
    fn load_for(&self, eta: f64, end: f64) -> f64 {
        let (films, unit) = (self.films(), self.loads(1.0));
        (0..self.gaps.len())
            .filter(|&k| k > 0 || self.wall_film)
            .map(|k| {
                eta * (films[k].primitive(self.gaps[k]) - films[k].primitive(end)) / (unit[k] * T)
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Runs the stack at each viscosity and compares its gaps with the references.
    fn check(&self, end: f64) {
        let times: Vec<f64> = (1..=10).map(|k| k as f64 * T / 10.0).collect();
        let films = self.films();
        for eta in VISCOSITIES {
            let g = self.load_for(eta, end);
            let built = build(&self.scene(eta, g), &[]).unwrap();
            let mut w = built.world;
            assert!(w.lubrication_implicit());
            let reference = self.reference(eta, g, &times);
            let loads = self.loads(g);
            let mut compared = 0;
            for (s, &t) in times.iter().enumerate() {
                while w.time < t - 1e-3 * w.dt {
                    w.step().unwrap();
                }
                let real = |k: &usize| *k > 0 || self.wall_film;
                if (0..self.gaps.len())
                    .filter(real)
                    .any(|k| reference[s].0[k] < 2e-3 * D)
                {
                    // A gap within twice the inner cut-off, where the contact takes over.
                    break;
                }
                compared += 1;
                let z: Vec<f64> = w.beads.x.iter().map(|x| x.z).collect();
                let vz: Vec<f64> = w.beads.v.iter().map(|v| v.z).collect();
                for k in 0..self.gaps.len() {
                    if k == 0 && !self.wall_film {
                        continue;
                    }
                    let below = if k == 0 { 0.0 } else { z[k - 1] + A };
                    let h = z[k] - A - below;
                    let (want, rate) = (reference[s].0[k], reference[s].1[k]);
                    assert!(
                        (h - want).abs() <= 0.02 * want,
                        "{eta} Pa s, gap {k} at t = {t:.3}: {h:.5e} m, with inertia {want:.5e} m"
                    );
                    // The beads' velocities, not only their positions: a film that drifts
                    // right but reports the load's unopposed half kick fails here.
                    let closing = vz[k] - if k == 0 { 0.0 } else { vz[k - 1] };
                    assert!(
                        (closing - rate).abs() <= 0.02 * rate.abs(),
                        "{eta} Pa s, gap {k} at t = {t:.3}: closing at {closing:.5e} m/s, with \
                         inertia {rate:.5e} m/s"
                    );
                    if films[k].inertia(mass(), eta, loads[k], self.gaps[k]) <= 2e-3 {
                        let qs = films[k].quasi_static(eta, loads[k], self.gaps[k], w.time);
                        assert!(
                            (h - qs).abs() <= 0.02 * qs,
                            "{eta} Pa s, gap {k} at t = {t:.3}: {h:.5e} m, quasi-static {qs:.5e} m"
                        );
                    }
                }
            }
            assert!(
                compared >= 5,
                "{eta} Pa s: only {compared} samples before contact"
            );
            assert!(w.escaped() == 0);
        }
    }
}

/// The stiffness of a bead's contact with a plane for the paper's material (hooke rule, V_c =
/// 1 m/s), for placing a bead at rest on it.
fn plane_stiffness() -> f64 {
    let y = 5e6 / (1.0 - 0.45 * 0.45);
    let sr = A.sqrt();
    16.0 / 15.0 * sr * y * (15.0 * mass() / (16.0 * sr * y)).powf(0.2)
}

#[test]
fn a_bead_sinks_onto_a_plane_at_the_rate_its_film_allows() {
    Stack {
        wall_film: true,
        gaps: vec![0.04 * D],
    }
    .check(0.003 * D);
}

#[test]
fn a_column_of_beads_sinks_gap_by_gap_at_the_rates_its_films_allow() {
    Stack {
        wall_film: true,
        gaps: vec![0.04 * D; 4],
    }
    .check(0.003 * D);
}

#[test]
fn a_pressed_pair_closes_at_the_rate_its_film_allows() {
    Stack {
        wall_film: false,
        gaps: vec![0.0, 0.04 * D],
    }
    .check(0.003 * D);
}
