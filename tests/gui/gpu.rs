//! The GPU kernels (`shaders/contact.wgsl`) against the CPU engine: the normal contact law on
//! a lattice of beads pressed into each other and moving at random, placed away from the
//! origin as the mill's beads are; collisions of two beads stepped on each; and the neighbour
//! list the device builds, against every pair within reach and through its rebuilds.

use crate::common::{contact_model, world, A, D, DENSITY};
use beadmill::dem::contact::{contact, PairCoeffs, RelativeMotion};
use beadmill::dem::{Beads, Effects, World};
use beadmill::gpu::{Compute, Input};
use beadmill::rng::SplitMix64;
use glam::DVec3;

const KN: f64 = 750.0;
/// The dashpot of e = 0.5 for two of the paper's beads, kg/s.
const GN: f64 = 0.0357;
const DT: f64 = 6.27e-6;
/// The skin of the neighbour list, and cells that hold the reach of two beads and the skin.
const SKIN: f64 = 0.05 * D;
const CELL: f64 = 1.1 * D;

/// `b`'s beads with the normal contact of the lattice test, frictionless, in cells of `CELL`
/// with a skin of `SKIN`, nothing else: the tests override what they need.
fn beads_of(b: &Beads) -> Input<'_> {
    Input {
        x: &b.x,
        v: &b.v,
        w: &b.w,
        radius: &b.radius,
        mass: &b.mass,
        inv_inertia: &b.inv_inertia,
        kn: KN,
        gn: GN,
        dt: DT,
        cell: CELL,
        skin: SKIN,
        gravity: DVec3::ZERO,
        friction: None,
        walls: None,
        films: None,
        speeds: Vec::new(),
        continued: None,
        resort: true,
        implicit: None,
    }
}

/// A 10 × 10 × 10 lattice at 0.99 d (each bead overlaps its six neighbours by about 1% of d,
/// jittered by up to 0.5%), its corner at (0.1, −0.05, 0.07) m, velocities up to 1 m/s.
fn lattice() -> (Vec<DVec3>, Vec<DVec3>, Vec<f64>) {
    let mut rng = SplitMix64::new(7);
    let corner = DVec3::new(0.1, -0.05, 0.07);
    let (mut x, mut v, mut a) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..10 {
        for j in 0..10 {
            for k in 0..10 {
                let jitter = DVec3::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                );
                x.push(
                    corner
                        + DVec3::new(i as f64, j as f64, k as f64) * 0.99 * D
                        + jitter * 0.005 * D,
                );
                v.push(DVec3::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                ));
                a.push(0.5 * D * rng.range(0.99, 1.01));
            }
        }
    }
    (x, v, a)
}

/// Every overlapping pair, listed at both beads.
fn full_list(x: &[DVec3], a: &[f64]) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32];
    let mut partners = Vec::new();
    for i in 0..x.len() {
        for j in 0..x.len() {
            if j != i && (x[i] - x[j]).length() < a[i] + a[j] {
                partners.push(j as u32);
            }
        }
        start.push(partners.len() as u32);
    }
    (start, partners)
}

#[test]
fn the_gpu_normal_contact_agrees_with_the_cpu_law() {
    if !crate::adapter_or_skip("the_gpu_normal_contact_agrees_with_the_cpu_law") {
        return;
    }
    let gpu = Compute::new().unwrap();
    let (x, v, a) = lattice();
    let (start, partners) = full_list(&x, &a);
    assert!(
        partners.len() > 5_000,
        "the lattice must press its beads together"
    );
    let cell = CELL;
    let mass = vec![1e-5; x.len()];
    let got = gpu
        .contact_forces(&Input {
            x: &x,
            v: &v,
            w: &vec![DVec3::ZERO; x.len()],
            radius: &a,
            mass: &mass,
            // no torque without friction
            inv_inertia: &vec![0.0; x.len()],
            kn: KN,
            gn: GN,
            dt: DT,
            cell,
            skin: SKIN,
            gravity: DVec3::ZERO,
            friction: None,
            walls: None,
            films: None,
            speeds: Vec::new(),
            continued: None,
            resort: true,
            implicit: None,
        })
        .unwrap();
    let c = PairCoeffs {
        kn: KN,
        kt: 0.0,
        gn: GN,
        gt: 0.0,
        mu: 0.0,
    };
    // f32 holds a separation formed from a cell and two offsets within cells to a few units
    // of 2^-23 of the cell: an error ε in the overlap moves the spring by k_n ε and, for a
    // contact begun within the step, the dashpot's onset share by ε / (|v_n| Δt), i.e. its force
    // by γ_n ε / Δt. The bound is that for ε = 4 cell 2^-23 per pair, plus f32's rounding of the
    // sum. (Absolute f32 positions 0.1 m from the origin would err by 2^-24 × 0.1 m ≈ 6 nm, ten
    // times ε, and miss it.)
    let eps = 4.0 * cell * 2f64.powi(-23);
    let mut clipped = 0;
    for i in 0..x.len() {
        let (mut want, mut bound) = (DVec3::ZERO, 0.0);
        for &j in &partners[start[i] as usize..start[i + 1] as usize] {
            let j = j as usize;
            let d = x[i] - x[j];
            let r = d.length();
            let now = RelativeMotion {
                v: v[i] - v[j],
                w_arm: DVec3::ZERO,
            };
            let mut none = DVec3::ZERO;
            let out = contact::<false>(
                &c,
                d / r,
                a[i] + a[j] - r,
                now,
                now,
                a[i],
                a[j],
                DT,
                &mut none,
            );
            if out.normal == 0.0 {
                clipped += 1;
            }
            want += out.force;
            bound += eps * (KN + GN / DT) + 2f64.powi(-20) * out.force.length();
        }
        let err = (got[i] - want).length();
        assert!(
            err <= bound,
            "bead {i}: GPU {:?} against CPU {want:?}: off by {err:.3e} N, allowed {bound:.3e} N",
            got[i]
        );
    }
    assert!(
        clipped > 0,
        "some pairs part fast enough for the dashpot to cancel the spring"
    );
}

/// Beads at rest at `x`, of radius `a` and mass 10⁻⁵ kg, frictionless, in cells of `cell`.
fn at_rest<'a>(
    x: &'a [DVec3],
    a: &'a [f64],
    zeros: &'a [DVec3],
    cell: f64,
    skin: f64,
) -> Input<'a> {
    Input {
        x,
        v: zeros,
        w: zeros,
        radius: a,
        mass: &MASSES[..x.len()],
        inv_inertia: &[0.0; 1000][..x.len()],
        kn: KN,
        gn: GN,
        dt: DT,
        cell,
        skin,
        gravity: DVec3::ZERO,
        friction: None,
        walls: None,
        films: None,
        speeds: Vec::new(),
        continued: None,
        resort: true,
        implicit: None,
    }
}

const MASSES: [f64; 1000] = [1e-5; 1000];

#[test]
fn cells_smaller_than_the_reach_are_refused() {
    if !crate::adapter_or_skip("cells_smaller_than_the_reach_are_refused") {
        return;
    }
    let gpu = Compute::new().unwrap();
    let x = [DVec3::ZERO, DVec3::X * D];
    let zeros = [DVec3::ZERO; 2];
    // Two radii of 0.5 d and a skin of 0.05 d do not fit a cell of one d.
    let e = gpu
        .contact_forces(&at_rest(&x, &[0.5 * D; 2], &zeros, D, SKIN))
        .unwrap_err();
    assert!(e.to_string().contains("largest reach"), "{e}");
}

/// 400 beads scattered at random through a cube of 6 d, overlapping as they fall (about ten
/// within reach of each): the device's rows are, bead by bead and in increasing order, the
/// beads within a_i + a_j + skin, found by brute force in f64 (pairs within 10⁻⁶ d of the reach,
/// where f32 may decide either way, left out of the comparison). The spatial hash's buckets
/// (1,024) hold several cells each, so a bead found in a bucket but not in the cell looked for
/// would show as a duplicate or a stranger.
#[test]
fn the_device_lists_every_pair_within_reach() {
    if !crate::adapter_or_skip("the_device_lists_every_pair_within_reach") {
        return;
    }
    let gpu = Compute::new().unwrap();
    let mut rng = SplitMix64::new(11);
    let corner = DVec3::new(0.1, -0.05, 0.07);
    let n = 400;
    let x: Vec<DVec3> = (0..n)
        .map(|_| {
            corner
                + DVec3::new(
                    rng.range(0.0, 6.0),
                    rng.range(0.0, 6.0),
                    rng.range(0.0, 6.0),
                ) * D
        })
        .collect();
    let a: Vec<f64> = (0..n).map(|_| 0.5 * D * rng.range(0.95, 1.05)).collect();
    let zeros = vec![DVec3::ZERO; n];
    let s = gpu.stepper(&at_rest(&x, &a, &zeros, CELL, SKIN)).unwrap();
    let rows = s.neighbours().unwrap();
    let (mut listed, mut close) = (0, 0);
    for i in 0..n {
        assert!(
            rows[i].windows(2).all(|p| p[0] < p[1]),
            "bead {i}: row {:?} not strictly increasing (a bead listed twice?)",
            rows[i]
        );
        let mut want = Vec::new();
        for j in 0..n {
            let r = (x[i] - x[j]).length();
            let reach = a[i] + a[j] + SKIN;
            if j == i {
                continue;
            }
            if (r - reach).abs() < 1e-6 * D {
                close += 1;
                continue;
            }
            if r < reach {
                want.push(j as u32);
            }
        }
        let got: Vec<u32> = rows[i]
            .iter()
            .copied()
            .filter(|&j| {
                ((x[i] - x[j as usize]).length() - (a[i] + a[j as usize] + SKIN)).abs() >= 1e-6 * D
            })
            .collect();
        assert_eq!(got, want, "bead {i}");
        listed += rows[i].len();
    }
    // About nine within reach inside the cube (4π/3 (1.05 d)³ × 400 / 216 d³), fewer by its faces.
    assert!(listed > 5 * n, "{listed} entries: the beads must crowd");
    assert!(close < 10, "{close} pairs at the reach");
    assert_eq!(s.builds().unwrap(), 1);
}

/// 26 beads flying together with friction and spin, colliding, and parting, stepped twice on
/// the device in the same cells: once with a skin of 30 d (every pair listed from the start,
/// the list never rebuilt) and once with a skin of 0.002 d (rebuilt every few steps). A rebuild
/// that lost a pair's tangential stretch, or a pair, would change the motion; carried over, it
/// gives the same bits, the rows being sorted so that each bead sums its contacts in the same
/// order. The rebuilt run repeated gives the same bits too.
#[test]
fn rebuilding_the_list_changes_nothing() {
    if !crate::adapter_or_skip("rebuilding_the_list_changes_nothing") {
        return;
    }
    let gpu = Compute::new().unwrap();
    let mut rng = SplitMix64::new(5);
    let centre = DVec3::new(0.1, -0.05, 0.07);
    // A 3 × 3 × 3 lattice at 1.6 d without its middle, jittered, each bead heading inwards.
    let mut beads = Beads::default();
    for k in 0..27 {
        let dir = DVec3::new((k % 3) as f64, (k / 3 % 3) as f64, (k / 9) as f64) - DVec3::ONE;
        if dir == DVec3::ZERO {
            continue;
        }
        let jitter = DVec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        );
        let x = centre + dir * 1.6 * D + jitter * 0.1 * D;
        let v = -dir.normalize() * 0.8 + jitter * 0.2;
        let spin = DVec3::new(rng.range(-300.0, 300.0), 0.0, rng.range(-300.0, 300.0));
        beads.push(x, v, spin, D, DENSITY);
    }
    let n = beads.len();
    let cm = contact_model(&beads, 0.5, 0.3);
    let co = cm.pair(A, A, beads.mass[0], beads.mass[1]);
    let cell = 32.0 * D;
    let run = |skin: f64| {
        let mut s = gpu
            .stepper(&Input {
                kn: co.kn,
                gn: co.gn,
                cell,
                skin,
                friction: Some((co.kt, co.gt, co.mu)),
                ..beads_of(&beads)
            })
            .unwrap();
        s.steps(1500).unwrap();
        (
            [
                s.positions().unwrap(),
                s.velocities().unwrap(),
                s.spins().unwrap(),
            ],
            s.builds().unwrap(),
        )
    };
    let (kept, kept_builds) = run(30.0 * D);
    let (rebuilt, builds) = run(0.002 * D);
    assert_eq!(kept_builds, 1);
    assert!(builds > 100, "{builds} builds");
    let moved: f64 = (0..n)
        .map(|i| (kept[0][i] - beads.x[i]).length())
        .fold(0.0, f64::max);
    assert!(moved > D, "the beads met and flew apart: {moved:e} m");
    let spun: f64 = (0..n)
        .map(|i| (kept[2][i] - beads.w[i]).length())
        .fold(0.0, f64::max);
    assert!(spun > 10.0, "friction changed the spins: {spun} rad/s");
    let apart = |p: &[Vec<DVec3>; 3], q: &[Vec<DVec3>; 3]| {
        (0..3)
            .flat_map(|k| (0..n).map(move |i| (p[k][i] - q[k][i]).length()))
            .fold(0.0, f64::max)
    };
    assert!(
        kept == rebuilt,
        "rebuilt every few steps against never: apart by up to {:e}",
        apart(&kept, &rebuilt)
    );
    let again = run(0.002 * D).0;
    assert!(
        again == rebuilt,
        "the same run twice: apart by up to {:e}",
        apart(&again, &rebuilt)
    );
}

/// Two beads (each pushed with its position and its velocity and spin, 0.1 m from the origin)
/// stepped `COLLISION_STEPS` steps at the contact's automatic step (e = 0.5, friction `mu`, or
/// none at 0) by the CPU engine in f64 and on the device in f32, the pair listed at both from
/// the start. Returns the CPU world and the device's positions, velocities and spins.
fn collide_on_both(start: [(DVec3, DVec3, DVec3); 2], mu: f64) -> (World, [Vec<DVec3>; 3]) {
    let centre = DVec3::new(0.1, -0.05, 0.07);
    let mut beads = Beads::default();
    for (x, v, w) in start {
        beads.push(centre + x, v, w, D, DENSITY);
    }
    let cm = contact_model(&beads, 0.5, mu);
    let co = cm.pair(A, A, beads.mass[0], beads.mass[1]);
    let input = beads.clone();
    let mut cpu = world(
        beads,
        vec![],
        Effects {
            contact: Some(cm),
            friction: mu > 0.0,
            ..Default::default()
        },
        None,
    );
    for _ in 0..COLLISION_STEPS {
        cpu.step().unwrap();
    }
    let gpu = Compute::new().unwrap();
    let mut s = gpu
        .stepper(&Input {
            kn: co.kn,
            gn: co.gn,
            dt: cpu.dt,
            friction: (mu > 0.0).then_some((co.kt, co.gt, co.mu)),
            ..beads_of(&input)
        })
        .unwrap();
    s.steps(COLLISION_STEPS).unwrap();
    let state = [
        s.positions().unwrap(),
        s.velocities().unwrap(),
        s.spins().unwrap(),
    ];
    (cpu, state)
}

/// Long enough for a contact (t_c ≈ 50 steps) and the parting.
const COLLISION_STEPS: usize = 400;

/// Two beads closing head-on at 1 m/s, 0.1 m from the origin, stepped through their collision
/// by the CPU engine (f64) and on the device (f32) at the same step: the same restitution (the
/// target e = 0.5) and the same final velocities, within what f32 leaves of a step's velocity
/// change, 2^-20 of the closing speed a step over 60 steps (the collision takes about 50).
/// A second half kick of 0.45 instead of 0.5 of the step is off by 8 × 10⁻³ and fails.
#[test]
fn a_head_on_collision_rebounds_as_on_the_cpu() {
    if !crate::adapter_or_skip("a_head_on_collision_rebounds_as_on_the_cpu") {
        return;
    }
    let u = 1.0;
    let gap = DVec3::X * (A + 1.3e-5);
    let (cpu, [x, v, _]) = collide_on_both(
        [
            (-gap, DVec3::X * 0.5 * u, DVec3::ZERO),
            (gap, DVec3::X * -0.5 * u, DVec3::ZERO),
        ],
        0.0,
    );
    assert!(x[1].x - x[0].x > 2.0 * A, "the beads have parted");
    let e_cpu = (cpu.beads.v[1].x - cpu.beads.v[0].x) / u;
    let e_gpu = (v[1].x - v[0].x) / u;
    assert!((e_cpu - 0.5).abs() < 0.005, "CPU e = {e_cpu}");
    let tol = 60.0 * 2f64.powi(-20) * u;
    assert!(
        (e_gpu - e_cpu).abs() <= tol,
        "GPU e = {e_gpu}, CPU e = {e_cpu}: differ by more than {tol:.1e}"
    );
    for k in 0..2 {
        let dv = (v[k] - cpu.beads.v[k]).length();
        assert!(
            dv <= tol,
            "bead {k}: GPU {:?} against CPU {:?}",
            v[k],
            cpu.beads.v[k]
        );
        let dx = (x[k] - cpu.beads.x[k]).length();
        assert!(
            dx <= tol * cpu.time + 4.0 * CELL * 2f64.powi(-23),
            "bead {k}: at {:?} against {:?}",
            x[k],
            cpu.beads.x[k]
        );
    }
}

/// A bead falling from rest for 500 steps of 0.4 ms under gravity alone, on the CPU (f64) and
/// on the device (f32), 0.1 m from the origin: velocity Verlet under a constant force is exact,
/// so both follow z0 − g t²/2. f32 may lose 2^-23 of the speed each step and each drift a few
/// 2^-24 of a cell; a scheme that kicked by g Δt in the drift instead of half in each kick would
/// be off by g Δt t / 2 = 0.4 mm, 30 times the bound.
#[test]
fn a_falling_bead_follows_the_cpu() {
    if !crate::adapter_or_skip("a_falling_bead_follows_the_cpu") {
        return;
    }
    let (g, dt, steps) = (DVec3::new(0.0, 0.0, -9.81), 4e-4, 500);
    let mut beads = Beads::default();
    beads.push(
        DVec3::new(0.1, -0.05, 0.07),
        DVec3::ZERO,
        DVec3::ZERO,
        D,
        DENSITY,
    );
    let input = beads.clone();
    let mut cpu = world(
        beads,
        vec![],
        Effects {
            gravity: Some(g),
            ..Default::default()
        },
        Some(dt),
    );
    for _ in 0..steps {
        cpu.step().unwrap();
    }
    let gpu = Compute::new().unwrap();
    let mut s = gpu
        .stepper(&Input {
            dt,
            gravity: g,
            ..beads_of(&input)
        })
        .unwrap();
    s.steps(steps).unwrap();
    let (v, x) = (s.velocities().unwrap()[0], s.positions().unwrap()[0]);
    let t = cpu.time;
    assert!(
        (cpu.beads.x[0].z - (0.07 - 0.5 * 9.81 * t * t)).abs() < 1e-12,
        "CPU Verlet is exact"
    );
    let k = steps as f64;
    let dv_bound = k * 2f64.powi(-23) * 9.81 * t;
    let dx_bound = k * 4.0 * CELL * 2f64.powi(-24) + 0.5 * k * dt * dv_bound;
    let (dv, dx) = ((v - cpu.beads.v[0]).length(), (x - cpu.beads.x[0]).length());
    assert!(
        dv <= dv_bound,
        "{v:?} against {:?}: {dv:e} m/s",
        cpu.beads.v[0]
    );
    // The speed guard: the falling bead is fastest at the end, at the CPU's speed.
    let fastest = s.take_guards().unwrap().fastest;
    assert!(
        (fastest - cpu.beads.v[0].length()).abs() <= dv_bound,
        "fastest {fastest} m/s against the CPU's {} m/s",
        cpu.beads.v[0].length()
    );
    assert!(
        dx <= dx_bound,
        "{x:?} against {:?}: {dx:e} m",
        cpu.beads.x[0]
    );
}

/// Two beads meeting off their line of motion with friction (μ = 0.3): closing at 1 m/s,
/// sliding past each other at 0.6 m/s, one of them spinning. The CPU (f64) and the device
/// (f32) give the same velocities and spins after the collision, within the same f32 bound
/// as the head-on case (60 × 2^-20 of the relative speed, and of it over the radius for the
/// spins): the tangential spring, its turn into the tangent plane and the Coulomb cap agree.
/// Measured: 10⁻⁷ m/s apart; friction taken by the dashpot alone (the spring left out) is off
/// by 1.6 × 10⁻² m/s and fails.
#[test]
fn an_oblique_collision_with_friction_spins_the_beads_as_on_the_cpu() {
    if !crate::adapter_or_skip("an_oblique_collision_with_friction_spins_the_beads_as_on_the_cpu") {
        return;
    }
    let gap = DVec3::X * (A + 1.3e-5);
    let (v0, v1) = (DVec3::new(0.5, 0.3, 0.0), DVec3::new(-0.5, -0.3, 0.0));
    let (cpu, [_, v, w]) = collide_on_both(
        [
            (-gap, v0, DVec3::new(0.0, 0.0, 200.0)),
            (gap, v1, DVec3::ZERO),
        ],
        0.3,
    );
    let tol = 60.0 * 2f64.powi(-20) * (v0 - v1).length();
    assert!(
        cpu.beads.w[1].length() > 10.0,
        "friction spun the other bead up: {:?}",
        cpu.beads.w[1]
    );
    for k in 0..2 {
        let dv = (v[k] - cpu.beads.v[k]).length();
        let dw = (w[k] - cpu.beads.w[k]).length() * A;
        assert!(
            dv <= tol,
            "bead {k}: GPU v {:?} against CPU {:?}",
            v[k],
            cpu.beads.v[k]
        );
        assert!(
            dw <= tol,
            "bead {k}: GPU ω {:?} against CPU {:?}",
            w[k],
            cpu.beads.w[k]
        );
    }
}

/// Beads pressed into the walls of the full LS1 mill (its shell, end plates, shaft and five
/// perforated disks, the stirrer at 0.3 rad turning at 2500 rpm), each at a random point of
/// the chamber moved along the nearest wall's normal to overlap it by up to 2% of its radius,
/// moving at up to 1 m/s and spinning at up to 500 rad/s, with friction (μ = 0.3): every bead's
/// force and torque on the device agree with `dem::walls` and the CPU contact law (their
/// first step, springs unstretched), and so does the stirrer's torque summed over them.
///
/// The bound: f32 holds a bead's place relative to a wall to a few 2^-23 of the larger of a
/// cell and the chamber's radius (a cylinder's distance is formed from y and z), ε, and the
/// holes' centres, turned five times in f32 from the stirrer's direction, to a few 2^-23 of
/// the pitch radius; ε moves the spring by k_n ε, a dashpot begun within the step by γ_n ε / Δt,
/// and the tangential spring's first stretch (the slip times Δt) and dashpot turn with the
/// normal, by |v| (k_t Δt + γ_t) ε / a; plus 2^-20 of the force for f32's rounding.
#[test]
fn the_walls_push_the_beads_as_on_the_cpu() {
    if !crate::adapter_or_skip("the_walls_push_the_beads_as_on_the_cpu") {
        return;
    }
    use beadmill::dem::walls::{ls1, ls1_dims, Rotation};
    use beadmill::gpu::Walls;
    let walls = ls1(1.0);
    let rot = Rotation::new(0.3, 2500.0 * std::f64::consts::TAU / 60.0);
    let mut rng = SplitMix64::new(3);
    let mut beads = Beads::default();
    while beads.len() < 1000 {
        let rho = ls1_dims::CHAMBER_RADIUS * rng.range(0.0, 1.0).sqrt();
        let phi = rng.range(0.0, std::f64::consts::TAU);
        let p = DVec3::new(
            rng.range(0.0, ls1_dims::LENGTH),
            rho * phi.cos(),
            rho * phi.sin(),
        );
        let near = walls
            .iter()
            .map(|w| w.query(p, rot))
            .min_by(|a, b| a.distance.total_cmp(&b.distance))
            .unwrap();
        if near.distance < 0.0 {
            continue;
        }
        let x = p - near.normal * (near.distance - A * (1.0 - 0.02 * rng.range(0.0, 1.0)));
        let v = DVec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        );
        let w = DVec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        ) * 500.0;
        beads.push(x, v, w, D, DENSITY);
    }
    let n = beads.len();
    let cm = contact_model(&beads, 0.5, 0.3);
    let law = cm.wall(A, beads.mass[0]);
    let gpu = Compute::new().unwrap();
    // No bead–bead contact: these beads are placed without regard to each other.
    let mut s = gpu
        .stepper(&Input {
            kn: 0.0,
            gn: 0.0,
            friction: Some((0.0, 0.0, 0.0)),
            walls: Some(Walls {
                walls: &walls,
                law,
                rotation: rot,
            }),
            ..beads_of(&beads)
        })
        .unwrap();
    let f_gpu = s.forces().unwrap();
    let t_gpu = s.torques().unwrap();
    let sums = s.take_sums().unwrap();
    let eps = 4.0 * 2f64.powi(-23) * (CELL.max(ls1_dims::CHAMBER_RADIUS) + ls1_dims::PITCH_RADIUS);
    let (mut touching, mut torque, mut torque_bound) = (0, 0.0, 0.0);
    for i in 0..n {
        let (x, v, w) = (beads.x[i], beads.v[i], beads.w[i]);
        let (mut f, mut t, mut bound) = (DVec3::ZERO, DVec3::ZERO, 0.0);
        for wall in &walls {
            let q = wall.query(x, rot);
            if q.distance >= A {
                continue;
            }
            let rel = RelativeMotion {
                v: v - q.velocity,
                w_arm: w * A,
            };
            let mut hist = DVec3::ZERO;
            let out = contact::<true>(
                &law,
                q.normal,
                A - q.distance,
                rel,
                rel,
                A,
                0.0,
                DT,
                &mut hist,
            );
            f += out.force;
            t += out.torque_i;
            let speed = (rel.v.length() + rel.w_arm.length()) * (law.kt * DT + law.gt);
            let b = eps * (law.kn + law.gn / DT + speed / A) + 2f64.powi(-20) * out.force.length();
            bound += b;
            touching += 1;
            if wall.rotating {
                let p = x - q.normal * q.distance;
                torque += p.cross(out.force).x;
                torque_bound += b * p.length();
            }
        }
        let (df, dt) = ((f_gpu[i] - f).length(), (t_gpu[i] - t).length());
        assert!(
            df <= bound,
            "bead {i} at {x:?}: GPU force {:?} against CPU {f:?}: off by {df:.3e} N, allowed {bound:.3e} N",
            f_gpu[i]
        );
        assert!(
            dt <= bound * A,
            "bead {i} at {x:?}: GPU torque {:?} against CPU {t:?}: off by {dt:.3e} N m",
            t_gpu[i]
        );
    }
    assert!(touching >= n, "every bead touches a wall: {touching}");
    assert!(
        (sums.stirrer_torque - torque).abs() <= torque_bound,
        "stirrer torque: GPU {} N m against CPU {torque} N m (allowed {torque_bound:.2e})",
        sums.stirrer_torque
    );
    assert_eq!(
        s.take_sums().unwrap(),
        Default::default(),
        "taken, the sums start again"
    );
}

/// A bead thrown obliquely at a plane 0.1 m from the origin with friction (μ = 0.3) and spin,
/// stepped through its impact on the CPU (f64) and on the device (f32): the same velocity and
/// spin after it, within the f32 bound of the bead–bead collisions (60 × 2^-20 of the speed),
/// and the same deepest overlap on the way.
#[test]
fn an_oblique_wall_impact_with_friction_rebounds_as_on_the_cpu() {
    if !crate::adapter_or_skip("an_oblique_wall_impact_with_friction_rebounds_as_on_the_cpu") {
        return;
    }
    use beadmill::dem::walls::{Rotation, Wall};
    use beadmill::gpu::Walls;
    let floor = DVec3::new(0.1, -0.05, 0.07);
    let walls = vec![Wall::plane(floor, DVec3::Z)];
    let mut beads = Beads::default();
    let v0 = DVec3::new(0.6, 0.2, -1.0);
    beads.push(
        floor + DVec3::Z * (A + 1.3e-5),
        v0,
        DVec3::new(0.0, 150.0, 0.0),
        D,
        DENSITY,
    );
    let cm = contact_model(&beads, 0.5, 0.3);
    let law = cm.wall(A, beads.mass[0]);
    let input = beads.clone();
    let mut cpu = world(
        beads,
        walls.clone(),
        Effects {
            contact: Some(cm),
            friction: true,
            ..Default::default()
        },
        None,
    );
    // The deepest overlap the CPU's guard would see, looking at every step.
    let mut deepest = 0.0f64;
    for _ in 0..COLLISION_STEPS {
        cpu.step().unwrap();
        deepest = deepest.max(cpu.max_overlap());
    }
    let gpu = Compute::new().unwrap();
    let mut s = gpu
        .stepper(&Input {
            dt: cpu.dt,
            friction: Some((law.kt, law.gt, law.mu)),
            walls: Some(Walls {
                walls: &walls,
                law,
                rotation: Rotation::default(),
            }),
            ..beads_of(&input)
        })
        .unwrap();
    s.steps(COLLISION_STEPS).unwrap();
    let (v, w) = (s.velocities().unwrap()[0], s.spins().unwrap()[0]);
    let (vc, wc) = (cpu.beads.v[0], cpu.beads.w[0]);
    assert!(vc.z > 0.3, "the CPU bead rebounded: {vc:?}");
    assert!(
        (vc.x - v0.x).abs() > 0.05,
        "friction slowed the slide: {vc:?}"
    );
    let tol = 60.0 * 2f64.powi(-20) * v0.length();
    assert!((v - vc).length() <= tol, "GPU v {v:?} against CPU {vc:?}");
    assert!(
        (w - wc).length() * A <= tol,
        "GPU ω {w:?} against CPU {wc:?}"
    );
    // The device's deepest-overlap guard over the impact, as a fraction of the diameter: the
    // CPU's within the paths' agreement (the depth is the approach speed's integral, agreeing
    // as the speeds do: `tol` of the speed, a part in 10⁴ of the depth) and f32's offsets.
    let on_device = s.take_guards().unwrap().deepest_overlap;
    assert!(
        deepest > 0.001,
        "the bead pressed into the plane: {deepest}"
    );
    assert!(
        (on_device - deepest).abs() <= 1e-4 * deepest + 1e-6,
        "deepest overlap: device {on_device:e} against CPU {deepest:e} of a diameter"
    );
}

/// `ls1-small`, dry (4,000 beads, friction, gravity), settled on the CPU and stepped on the
/// device with the stirrer started at once at 2500 rpm, for two revolutions: the bed is thrown
/// into motion and stirred. As on the CPU (tests/physics/mill.rs), velocity Verlet changes the
/// beads' angular momentum by the trapezoid rule of their torques, so ∫ T_stirrer dt =
/// ∫ (T_chamber − T_gravity) dt + ΔL, closed to 10⁻³ of the stirrer's integral but for the
/// pair forces' lever arms (their overlaps against the chamber's radius). f32 adds to it: each
/// bead's sums are taken every 256 steps (256 × 2⁻²⁴ of each, summed in f64), and the kicks'
/// rounding of the velocities, 2⁻²⁴ of each a step, is unbiased; the bound allows 10⁻³ more.
/// Measured: 1.5 × 10⁻⁴. Gravity's torque with its sign turned is off by 3 × 10⁻³ and fails; the
/// stirrer's, by far more. And the energy: the walls' work equals the change of the bed's
/// mechanical energy and its springs' plus what the dashpots, friction and films dissipated,
/// within the 2% tests/physics/mill.rs allows the CPU's ledger (measured 8 × 10⁻⁴; a pair's
/// energies counted in full at both its beads instead of half at each is off by 24%).
#[test]
fn on_the_device_the_stirrer_torque_balances_the_chamber_gravity_and_the_beds_angular_momentum() {
    if !crate::adapter_or_skip(
        "on_the_device_the_stirrer_torque_balances_the_chamber_gravity_and_the_beds_angular_momentum",
    ) {
        return;
    }
    use beadmill::dem::walls::Rotation;
    let world = crate::common::ls1_small_from_settled(&[]).unwrap();
    let g = world.effects.gravity.expect("the mill has gravity");
    let omega = 2500.0 * std::f64::consts::TAU / 60.0;
    let mut input = Input::of_world(&world).unwrap();
    if let Some(w) = &mut input.walls {
        w.rotation = Rotation::new(world.rotation.angle, omega);
    }
    let (mass, inv_inertia) = (world.beads.mass.clone(), world.beads.inv_inertia.clone());
    let gpu = Compute::new().unwrap();
    let mut s = gpu.stepper(&input).unwrap();
    let dt = world.dt;
    let momentum = |s: &beadmill::gpu::Stepper| {
        let x = s.positions().unwrap();
        crate::common::axial_momentum(
            &x,
            &s.velocities().unwrap(),
            &s.spins().unwrap(),
            &mass,
            &inv_inertia,
        )
    };
    let gravity_now = |s: &beadmill::gpu::Stepper| {
        let x = s.positions().unwrap();
        (0..x.len())
            .map(|i| mass[i] * (x[i].y * g.z - x[i].z * g.y))
            .sum::<f64>()
    };
    // The bed's mechanical energy: kinetic (translation and spin) and gravity's potential.
    let energy = |s: &beadmill::gpu::Stepper| {
        let (x, v, w) = (
            s.positions().unwrap(),
            s.velocities().unwrap(),
            s.spins().unwrap(),
        );
        (0..x.len())
            .map(|i| {
                0.5 * mass[i] * v[i].length_squared() + 0.5 * w[i].length_squared() / inv_inertia[i]
                    - mass[i] * g.dot(x[i])
            })
            .sum::<f64>()
    };
    let first = s.take_sums().unwrap();
    let (l0, g0, e0) = (momentum(&s), gravity_now(&s), energy(&s));
    let steps = (2.0 * 60.0 / 2500.0 / dt).ceil() as usize;
    let mut total = beadmill::gpu::Sums::default();
    let add = |t: &mut beadmill::gpu::Sums, u: beadmill::gpu::Sums| {
        t.stirrer_torque += u.stirrer_torque;
        t.chamber_torque += u.chamber_torque;
        t.gravity_torque += u.gravity_torque;
        t.work += u.work;
        t.dissipated_contact += u.dissipated_contact;
        t.dissipated_friction += u.dissipated_friction;
        t.dissipated_films += u.dissipated_films;
        t.elastic = u.elastic;
    };
    let mut done = 0;
    while done < steps - 1 {
        let k = 256.min(steps - 1 - done);
        s.steps(k).unwrap();
        add(&mut total, s.take_sums().unwrap());
        done += k;
    }
    s.steps(1).unwrap();
    let last = s.take_sums().unwrap();
    add(&mut total, last);
    // The trapezoid rule over the steps 0..=N: the sums hold steps 1..=N.
    let stirrer =
        dt * (0.5 * first.stirrer_torque + total.stirrer_torque - 0.5 * last.stirrer_torque);
    let chamber =
        dt * (0.5 * first.chamber_torque + total.chamber_torque - 0.5 * last.chamber_torque);
    let gravity = dt * (0.5 * g0 + total.gravity_torque - 0.5 * last.gravity_torque);
    let gained = momentum(&s) - l0;
    let residual = stirrer - (chamber - gravity + gained);
    eprintln!(
        "∫T_stirrer {stirrer:.4e}, ∫T_chamber {chamber:.4e}, ∫T_gravity {gravity:.4e}, \
         ΔL {gained:.4e} N m s; residual {:.2e} of the stirrer's",
        residual / stirrer
    );
    assert!(
        stirrer > 0.0,
        "the stirrer drives the beads: {stirrer} N m s"
    );
    assert!(
        residual.abs() < 2e-3 * stirrer,
        "∫T_stirrer {stirrer:.4e} against ∫T_chamber {chamber:.4e} − ∫T_gravity {gravity:.4e} + \
         ΔL {gained:.4e} N m s: off by {:.3e} of the stirrer's",
        residual / stirrer
    );
    assert!(
        s.builds().unwrap() > 10,
        "the list was rebuilt as the bed moved"
    );
    // The energy balance, as `summary.json`'s: the walls' work against the change of the bed's
    // mechanical and elastic energy and what was dissipated, within the 2% that
    // tests/physics/mill.rs allows the CPU's ledger over ten revolutions.
    let gained = energy(&s) - e0 + total.elastic - first.elastic;
    let dissipated = total.dissipated_contact + total.dissipated_friction + total.dissipated_films;
    let err = (gained + dissipated - total.work).abs() / (dissipated + total.work.abs());
    eprintln!(
        "work {:.4e} J, gained {gained:.4e} J, dissipated {dissipated:.4e} J (normal {:.3e}, \
         friction {:.3e}): balance error {err:.2e}",
        total.work, total.dissipated_contact, total.dissipated_friction
    );
    assert!(total.work > 0.0, "the stirrer works on the bed");
    assert!(err <= 0.02, "energy balance error {err}");
}

/// The mean and its standard error of `blocks`.
fn mean_and_error(blocks: &[f64]) -> (f64, f64) {
    let n = blocks.len() as f64;
    let mean = blocks.iter().sum::<f64>() / n;
    let var = blocks.iter().map(|b| (b - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// `ls1-small`, dry, from the same settled bed with the stirrer started at once at 2500 rpm,
/// stepped for two revolutions on the CPU (f64) and on the device (f32): the two diverge bead
/// by bead within milliseconds (the bed is chaotic), so what must agree is the statistics. The
/// stirrer's mean power over the second revolution, from its 8 blocks of 1/8 revolution,
/// agrees within three standard errors of the difference. Measured: 3.70 ± 0.08 W on lavapipe
/// against 3.60 ± 0.11 W on the CPU; without friction at the walls the device draws
/// 0.55 ± 0.06 W and fails.
#[test]
fn the_device_draws_the_cpus_power_from_ls1_small() {
    if !crate::adapter_or_skip("the_device_draws_the_cpus_power_from_ls1_small") {
        return;
    }
    use beadmill::dem::walls::Rotation;
    let mut world = crate::common::ls1_small_from_settled(&[]).unwrap();
    let omega = 2500.0 * std::f64::consts::TAU / 60.0;
    let mut input = Input::of_world(&world).unwrap();
    if let Some(w) = &mut input.walls {
        w.rotation = Rotation::new(world.rotation.angle, omega);
    }
    let gpu = Compute::new().unwrap();
    let mut s = gpu.stepper(&input).unwrap();
    let block = (60.0 / 2500.0 / 8.0 / world.dt).round() as usize;
    let mut device = Vec::new();
    s.take_sums().unwrap();
    for _ in 0..16 {
        s.steps(block).unwrap();
        device.push(s.take_sums().unwrap().stirrer_torque * omega / block as f64);
    }
    world.drive = beadmill::dem::drive::Drive::constant(omega);
    world.rotation = Rotation::new(world.rotation.angle, omega);
    let mut cpu = Vec::new();
    for _ in 0..16 {
        let mut sum = 0.0;
        for _ in 0..block {
            world.step().unwrap();
            sum += world.last.stirrer_torque;
        }
        cpu.push(sum * omega / block as f64);
    }
    let (pg, eg) = mean_and_error(&device[8..]);
    let (pc, ec) = mean_and_error(&cpu[8..]);
    eprintln!("second revolution: device {pg:.2} ± {eg:.2} W, CPU {pc:.2} ± {ec:.2} W");
    assert!(pc > 1.0, "the CPU's stirrer draws power: {pc} W");
    assert!(
        (pg - pc).abs() <= 3.0 * (eg * eg + ec * ec).sqrt(),
        "device {pg:.2} ± {eg:.2} W against CPU {pc:.2} ± {ec:.2} W"
    );
}

/// Profiling times each kernel in a pass of its own and changes nothing: the pressed lattice
/// flying apart (its list rebuilt every few steps) stepped 40 times ends in the same bits
/// whether its last 20 steps were profiled or not. The stages come in the order of the step
/// (no walls here: no walls stage), each a time of its own, and together they fit in the wall
/// time the profiled steps took (a tick read in the wrong unit, or passes counted twice, would
/// not). Skipped where the device has no timestamp queries.
#[test]
fn profiling_the_steps_changes_nothing_and_fits_in_their_time() {
    if !crate::adapter_or_skip("profiling_the_steps_changes_nothing_and_fits_in_their_time") {
        return;
    }
    let gpu = Compute::new().unwrap();
    if !gpu.timestamps {
        eprintln!("skipped: {} has no timestamp queries", gpu.adapter);
        return;
    }
    let (x, v, a) = lattice();
    let mut beads = Beads::default();
    for i in 0..x.len() {
        beads.push(x[i], v[i], DVec3::ZERO, 2.0 * a[i], DENSITY);
    }
    let mut plain = gpu.stepper(&beads_of(&beads)).unwrap();
    plain.steps(40).unwrap();
    let mut profiled = gpu.stepper(&beads_of(&beads)).unwrap();
    profiled.steps(20).unwrap();
    let builds = profiled.builds().unwrap();
    let t = std::time::Instant::now();
    let stages = profiled.profile(20).unwrap().expect("timestamp queries");
    let wall = t.elapsed().as_secs_f64();
    assert!(
        profiled.builds().unwrap() > builds,
        "the list was rebuilt while profiled"
    );
    assert!(profiled.positions().unwrap() == plain.positions().unwrap());
    assert!(profiled.velocities().unwrap() == plain.velocities().unwrap());
    let names: Vec<&str> = stages.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, ["drift", "neighbours", "pairs", "kick"]);
    assert!(
        stages.iter().all(|(_, s)| s.is_finite() && *s > 0.0),
        "{stages:?}"
    );
    let device: f64 = stages.iter().map(|(_, s)| s).sum::<f64>() * 20.0;
    assert!(
        device <= wall,
        "{device:e} s on the device in {wall:e} s of wall time"
    );
}

/// The deepest-overlap guard between beads: the pressed lattice's deepest pair overlap, a
/// fraction of the smaller diameter as `summary.json`'s `max_overlap`, kept by the device from
/// the first forces within what f32's gap allows (measured with the diameter in place of the
/// smaller one's: off by the radii's 1% spread); taken, it starts again from zero, and over 30
/// steps of the lattice flying apart it is at least the deepest of the last step.
#[test]
fn the_device_keeps_the_deepest_overlap_between_beads() {
    if !crate::adapter_or_skip("the_device_keeps_the_deepest_overlap_between_beads") {
        return;
    }
    let (x, v, a) = lattice();
    let mut beads = Beads::default();
    for i in 0..x.len() {
        beads.push(x[i], v[i], DVec3::ZERO, 2.0 * a[i], DENSITY);
    }
    let deepest = |b: &Beads| {
        let mut o = 0.0f64;
        for i in 0..b.len() {
            for j in i + 1..b.len() {
                let sum = b.radius[i] + b.radius[j];
                let d = b.x[i].distance(b.x[j]);
                o = o.max((sum - d) / (2.0 * b.radius[i].min(b.radius[j])));
            }
        }
        o
    };
    // f32's offsets in a cell and the distance from them: a few parts in 10⁷ of the diameter.
    let allow = 1e-5;
    let gpu = Compute::new().unwrap();
    let mut s = gpu.stepper(&beads_of(&beads)).unwrap();
    let (device, cpu) = (s.take_guards().unwrap().deepest_overlap, deepest(&beads));
    assert!(cpu > 0.01, "the lattice is pressed: {cpu}");
    assert!(
        (device - cpu).abs() <= allow,
        "device {device:e} against CPU {cpu:e} of a diameter"
    );
    assert_eq!(s.take_guards().unwrap().deepest_overlap, 0.0);
    // Over 30 steps it keeps the deepest the steps saw: at least that of the last step's
    // forces, at the positions the steps end in.
    s.steps(30).unwrap();
    let mut end = beads.clone();
    end.x = s.positions().unwrap();
    let (over_steps, last) = (s.take_guards().unwrap().deepest_overlap, deepest(&end));
    assert!(last > 0.0, "still pressed: {last}");
    assert!(
        over_steps >= last - allow,
        "deepest over the steps {over_steps:e}, at the last {last:e}"
    );
}

/// `bench --backend gpu --quick` times the dense box on the device, dry and at 1 Pa s with
/// explicit and with implicit films, and reports the adapter, well-formed numbers, the implicit
/// solves' iterations and, where the device has timestamp queries, the stages of the step (no
/// timing asserted).
#[test]
fn bench_on_the_gpu_reports_its_adapter_and_well_formed_numbers() {
    if !crate::adapter_or_skip("bench_on_the_gpu_reports_its_adapter_and_well_formed_numbers") {
        return;
    }
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_beadmill"))
        .args(["bench", "--backend", "gpu", "--quick", "--json"])
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stderr}");
    let r: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert!(!r["adapter"].as_str().unwrap().is_empty());
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    for (k, c) in cases.iter().enumerate() {
        crate::common::assert_positive(c, &crate::common::BENCH_FIGURES);
        // A settled dense box: each bead touches several others.
        assert!(c["neighbour_pairs"].as_u64().unwrap() > 2 * c["beads"].as_u64().unwrap());
        if let Some(stages) = c["stage_seconds_per_step"].as_array() {
            let names: Vec<&str> = stages.iter().map(|s| s[0].as_str().unwrap()).collect();
            let step = ["drift", "walls", "neighbours", "pairs", "kick"];
            // The implicit films' solve comes first.
            assert_eq!(
                names,
                if k == 2 { &["films"][..] } else { &[][..] }
                    .iter()
                    .chain(&step)
                    .copied()
                    .collect::<Vec<_>>()
            );
        }
        // Only the implicit case says how its solves went: a few iterations each.
        let it = c["film_iterations_per_solve"].as_f64();
        assert_eq!(it.is_some(), k == 2, "{c}");
        assert!(it.is_none_or(|it| it > 0.0 && it < 32.0), "{c}");
    }
    // The films' explicit bound sets a smaller step than the contact's, which the implicit
    // films keep.
    let dt = |k: usize| cases[k]["dt"].as_f64().unwrap();
    assert!(dt(1) < dt(0) && dt(2) == dt(0));
}

/// Isolated pairs of beads at gaps from overlapping to beyond the films' reach (−2% to 5.5% of
/// a_i + a_j), and beads alone above a wetted plane at such gaps, all moving at up to 0.5 m/s
/// and spinning at up to 300 rad/s, in a liquid of 1 Pa s, 0.1 m from the origin: every bead's
/// film force and torque on the device agree with `dem::lubrication` in f64 (no contact: the
/// films alone). The bound is what f32 leaves of the gap, the film evaluated in f64 at the gap
/// moved by ε = 4 cell 2⁻²³ either way, plus 2⁻¹⁸ of the force for f32's rounding of the
/// resistance functions and the velocities.
#[test]
fn the_gpu_films_agree_with_the_cpu_law() {
    if !crate::adapter_or_skip("the_gpu_films_agree_with_the_cpu_law") {
        return;
    }
    use beadmill::dem::lubrication::{self, LubricationModel, PairFactors};
    use beadmill::dem::walls::{Rotation, Wall};
    use beadmill::gpu::Walls;
    let mut rng = SplitMix64::new(17);
    let floor = DVec3::new(0.1, -0.05, 0.07);
    let film = LubricationModel {
        walls: true,
        ..LubricationModel::with_viscosity(1.0)
    };
    let mut beads = Beads::default();
    let random_unit = |rng: &mut SplitMix64| {
        DVec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        )
        .normalize()
    };
    let random_motion = |rng: &mut SplitMix64| {
        (
            random_unit(rng) * rng.range(0.0, 0.5),
            random_unit(rng) * rng.range(0.0, 300.0),
        )
    };
    // 100 pairs on a 10 × 10 grid 4 d apart, 10 d above the floor.
    for k in 0..100 {
        let c = floor + DVec3::new((k % 10) as f64, (k / 10) as f64, 2.5) * 4.0 * D;
        let n = random_unit(&mut rng);
        let h = rng.range(-0.02, 0.055) * D;
        for side in [-0.5, 0.5] {
            let (v, w) = random_motion(&mut rng);
            beads.push(c + n * side * (D + h), v, w, D, DENSITY);
        }
    }
    // 100 beads alone above the floor.
    for k in 0..100 {
        let h = rng.range(-0.02, 0.11) * A;
        let x = floor + DVec3::new((k % 10) as f64 * 4.0 * D, (k / 10) as f64 * 4.0 * D, A + h);
        let (v, w) = random_motion(&mut rng);
        beads.push(x, v, w, D, DENSITY);
    }
    let walls = vec![Wall::plane(floor, DVec3::Z)];
    let none = beadmill::dem::contact::PairCoeffs::default();
    let cell = CELL * 1.05;
    let gpu = Compute::new().unwrap();
    let s = gpu
        .stepper(&Input {
            kn: 0.0,
            gn: 0.0,
            cell,
            walls: Some(Walls {
                walls: &walls,
                law: none,
                rotation: Rotation::default(),
            }),
            films: Some(film),
            ..beads_of(&beads)
        })
        .unwrap();
    let (f_gpu, t_gpu) = (s.forces().unwrap(), s.torques().unwrap());
    let eps = 4.0 * cell * 2f64.powi(-23);
    let p = PairFactors::new(A, A);
    let h_in = film.inner_cutoff * D;
    let (mut filmed, mut checked) = (0, 0);
    let mut check = |i: usize, f: DVec3, t: DVec3, spread: (f64, f64)| {
        let (bf, bt) = (
            spread.0 + 2f64.powi(-18) * f.length(),
            spread.1 + 2f64.powi(-18) * t.length(),
        );
        let (df, dt) = ((f_gpu[i] - f).length(), (t_gpu[i] - t).length());
        assert!(
            df <= bf,
            "bead {i}: GPU force {:?} against CPU {f:?}: off by {df:.3e} N, allowed {bf:.3e}",
            f_gpu[i]
        );
        assert!(
            dt <= bt,
            "bead {i}: GPU torque {:?} against CPU {t:?}: off by {dt:.3e} N m, allowed {bt:.3e}",
            t_gpu[i]
        );
        checked += 1;
    };
    for k in 0..100 {
        let (i, j) = (2 * k, 2 * k + 1);
        let d = beads.x[i] - beads.x[j];
        let (r, n) = (d.length(), d.normalize());
        let h = r - D;
        let at = |h: f64| {
            if h >= film.outer_cutoff * D {
                return lubrication::LubOut::default();
            }
            lubrication::pair(
                &p, 1.0, h, h_in, A, A, n, beads.v[i], beads.v[j], beads.w[i], beads.w[j],
            )
        };
        let (o, lo, hi) = (at(h), at(h - eps), at(h + eps));
        if o.force_i != DVec3::ZERO {
            filmed += 1;
        }
        let spread = |g: &dyn Fn(&lubrication::LubOut) -> DVec3| {
            (g(&lo) - g(&o)).length().max((g(&hi) - g(&o)).length())
        };
        let sf = spread(&|m| m.force_i);
        check(i, o.force_i, o.torque_i, (sf, spread(&|m| m.torque_i)));
        check(j, -o.force_i, o.torque_j, (sf, spread(&|m| m.torque_j)));
    }
    for i in 200..300 {
        let h = beads.x[i].z - floor.z - A;
        let at = |h: f64| {
            if h >= film.outer_cutoff * D {
                return lubrication::LubOut::default();
            }
            lubrication::wall(
                1.0,
                h,
                h_in,
                A,
                DVec3::Z,
                beads.v[i],
                DVec3::ZERO,
                beads.w[i],
                1.0,
            )
        };
        let (o, lo, hi) = (at(h), at(h - eps), at(h + eps));
        if o.force_i != DVec3::ZERO {
            filmed += 1;
        }
        let sf = (lo.force_i - o.force_i)
            .length()
            .max((hi.force_i - o.force_i).length());
        let st = (lo.torque_i - o.torque_i)
            .length()
            .max((hi.torque_i - o.torque_i).length());
        check(i, o.force_i, o.torque_i, (sf, st));
    }
    assert_eq!(checked, 300);
    assert!(filmed > 120, "{filmed} films within reach");
}

/// Two beads closing head-on, in a liquid whose squeeze film stops them at `target`.
struct Squeeze {
    beads: Beads,
    film: beadmill::dem::lubrication::LubricationModel,
    target: f64,
    h0: f64,
    u0: f64,
}

/// The beads of the squeeze tests: closing at u0 = 0.05 m/s from a gap h0 of 4% of a_i + a_j,
/// 0.1 m from the origin, the viscosity chosen so that ∫ η X11A dh = m* u0 stops them at 0.5%.
fn squeeze() -> Squeeze {
    use beadmill::dem::lubrication::{LubricationModel, PairFactors};
    let (h0, u0) = (0.04 * D, 0.05);
    let centre = DVec3::new(0.1, -0.05, 0.07);
    let mut beads = Beads::default();
    beads.push(centre, DVec3::X * u0, DVec3::ZERO, D, DENSITY);
    beads.push(
        centre + DVec3::X * (D + h0),
        DVec3::ZERO,
        DVec3::ZERO,
        D,
        DENSITY,
    );
    let m_eff = 0.5 * beads.mass[0];
    let target = 0.005 * D;
    let p = PairFactors::new(A, A);
    let prim = |h: f64| p.xa_sing * A * h.ln() - p.xa_log * (h * (h / A).ln() - h);
    let eta = m_eff * u0 / (prim(h0) - prim(target));
    Squeeze {
        beads,
        film: LubricationModel::with_viscosity(eta),
        target,
        h0,
        u0,
    }
}

/// Two beads closing head-on at 0.05 m/s in a liquid, from a gap of 4% of a_i + a_j, the
/// viscosity chosen so that the squeeze stops them at 0.5% (about 9 µm), stepped on the CPU
/// (f64) and on the device (f32) at the explicit films' own step: both stop at the gap
/// ∫ η X11A dh = m* u0 gives, within 1%, and the device within 10⁻³ of the CPU — f32 holds the
/// gap to 4 cell 2⁻²³ ≈ 10⁻⁹ m, 10⁻⁴ of it. Measured: 9.0018 µm on lavapipe, 8.9990 µm on
/// the CPU. Without the logarithmic term of X11A the device's beads close to 7.34 µm and fail.
#[test]
fn a_squeeze_film_stops_two_beads_at_the_cpus_gap() {
    if !crate::adapter_or_skip("a_squeeze_film_stops_two_beads_at_the_cpus_gap") {
        return;
    }
    let Squeeze {
        beads,
        film,
        target,
        u0,
        ..
    } = squeeze();
    let input = beads.clone();
    let mut cpu = world(
        beads,
        vec![],
        Effects {
            lubrication: Some(film),
            ..Default::default()
        },
        None,
    );
    let dt = cpu.dt;
    let gap = |x: &[DVec3]| x[1].x - x[0].x - D;
    let steps = 4000;
    for _ in 0..steps {
        cpu.step().unwrap();
    }
    let gpu = Compute::new().unwrap();
    let mut s = gpu
        .stepper(&Input {
            kn: 0.0,
            gn: 0.0,
            dt,
            films: Some(film),
            ..beads_of(&input)
        })
        .unwrap();
    s.steps(steps).unwrap();
    let (x, v) = (s.positions().unwrap(), s.velocities().unwrap());
    let (g_cpu, g_gpu) = (gap(&cpu.beads.x), gap(&x));
    let closing = cpu.beads.v[0].x - cpu.beads.v[1].x;
    eprintln!(
        "stopped at {g_cpu:e} m on the CPU, {g_gpu:e} m on the device, {target:e} m by the \
         closed form; closing at {closing:e} and {:e} m/s after {} s",
        v[0].x - v[1].x,
        cpu.time
    );
    stopped_at_the_cpus_gap(closing, u0, (g_cpu, g_gpu), target);
}

/// The squeeze's end: the CPU's pair has stopped (closing below 10⁻³ of u0), within 1% of the
/// closed form's `target` gap, and the device's gap within 10⁻³ of the CPU's.
fn stopped_at_the_cpus_gap(closing: f64, u0: f64, (g_cpu, g_gpu): (f64, f64), target: f64) {
    assert!(
        closing.abs() < 1e-3 * u0,
        "the CPU's beads have stopped: {closing:e} m/s"
    );
    assert!(
        (g_cpu - target).abs() < 0.01 * target,
        "CPU: {g_cpu:e} against {target:e}"
    );
    assert!(
        (g_gpu - g_cpu).abs() < 1e-3 * g_cpu,
        "device {g_gpu:e} against CPU {g_cpu:e}"
    );
}

/// A column of four beads sinking under gravity onto a wetted plane through 1 Pa s, from rest
/// with every gap at 4% of d, stepped 20 ms on the CPU (f64) and on the device (f32) at the
/// explicit films' step: each gap carries the weight above it (the bottom one, against the
/// wall, four beads'), and every gap on the device is within 2 × 10⁻³ of the CPU's: f32 holds a
/// gap of a few µm to 10⁻⁹ m, 2 × 10⁻⁴ of the smallest, and the positions are summed exactly
/// (a cell and a 64-bit fraction of it) over the 55,700 steps; the bound leaves a factor of
/// ten. Measured: 1.1 × 10⁻⁵ at most; with f32 offsets summed step by step the smallest gap
/// was off by 0.9%. The bottom gap also follows the quasi-static closed form
/// ∫_{h}^{h₀} η XA dh = W t (W = 4 m g) but for the column's start from rest: it reaches its
/// sinking speed W/c₀ (c₀ = η XA(h₀)) over the time τ = 4m/c₀, which leaves the gap behind by
/// at most W τ / c₀ (the lag only shrinks as the film stiffens), 1.1 µm here. Measured: 0.40 µm
/// behind, on both engines alike.
#[test]
fn a_column_of_beads_sinks_through_its_films_as_on_the_cpu() {
    if !crate::adapter_or_skip("a_column_of_beads_sinks_through_its_films_as_on_the_cpu") {
        return;
    }
    sink_a_column_onto_a_wetted_floor(None);
}

/// Four beads sinking onto a wetted plane through 1 Pa s from rest, every gap at 4% of d,
/// stepped 20 ms on the CPU and on the device: with the films explicit at their own step
/// (`implicit`: None; the device given the beads, the floor and the films as they are), or
/// all solved implicitly at that many times the explicit films' step (the device given the
/// world). Every gap on the device within 2 × 10⁻³ of the CPU's, and the bottom one within the
/// lag of its start from rest behind the quasi-static ∫_{h}^{h₀} η XA dh = 4 m g t.
fn sink_a_column_onto_a_wetted_floor(implicit_step: Option<f64>) {
    use beadmill::dem::lubrication::{LubricationModel, WallFactors};
    use beadmill::dem::walls::{Rotation, Wall};
    use beadmill::gpu::Walls;
    let floor = DVec3::new(0.1, -0.05, 0.07);
    let g = DVec3::new(0.0, 0.0, -9.81);
    let h0 = 0.04 * D;
    let film = LubricationModel {
        walls: true,
        ..LubricationModel::with_viscosity(1.0)
    };
    let mut beads = Beads::default();
    for k in 0..4 {
        let z = A + h0 + k as f64 * (D + h0);
        beads.push(floor + DVec3::Z * z, DVec3::ZERO, DVec3::ZERO, D, DENSITY);
    }
    let walls = vec![Wall::plane(floor, DVec3::Z)];
    let input = beads.clone();
    let m = beads.mass[0];
    let effects = Effects {
        gravity: Some(g),
        lubrication: Some(film),
        ..Default::default()
    };
    let mut cpu = world(beads, walls.clone(), effects, None);
    if let Some(times) = implicit_step {
        let dt = times * cpu.dt;
        cpu = implicit(cpu, dt, 500);
    }
    let gpu = Compute::new().unwrap();
    let none = beadmill::dem::contact::PairCoeffs::default();
    let mut s = match implicit_step {
        Some(_) => gpu.stepper(&Input::of_world(&cpu).unwrap()),
        None => gpu.stepper(&Input {
            kn: 0.0,
            gn: 0.0,
            dt: cpu.dt,
            gravity: g,
            walls: Some(Walls {
                walls: &walls,
                law: none,
                rotation: Rotation::default(),
            }),
            films: Some(film),
            ..beads_of(&input)
        }),
    }
    .unwrap();
    let steps = (0.02 / cpu.dt).ceil() as usize;
    for _ in 0..steps {
        cpu.step().unwrap();
    }
    s.steps(steps).unwrap();
    let x = s.positions().unwrap();
    let gaps = |x: &[DVec3]| -> Vec<f64> {
        (0..4)
            .map(|k| {
                if k == 0 {
                    x[0].z - floor.z - A
                } else {
                    x[k].z - x[k - 1].z - D
                }
            })
            .collect()
    };
    let (on_cpu, on_gpu) = (gaps(&cpu.beads.x), gaps(&x));
    // The wall film's X: XA = 6πa (a/h + ln(a/h)/5), its primitive, and the gap it leaves.
    let wf = WallFactors::new(A);
    let prim = |h: f64| wf.xa_sing * h.ln() - wf.xa_log * (h * (h / A).ln() - h);
    let load = 4.0 * m * 9.81;
    let quasi_static = sunk_to(
        film.viscosity,
        prim,
        film.inner_cutoff * D,
        h0,
        load * cpu.time,
    );
    eprintln!(
        "gaps after {} s ({steps} steps of {:e} s, implicit films: {}): CPU {on_cpu:?}, device \
         {on_gpu:?}; closed form {quasi_static:e} m",
        cpu.time,
        cpu.dt,
        cpu.lubrication_implicit()
    );
    assert!(on_cpu[0] < 0.5 * h0, "the column has sunk: {on_cpu:?}");
    for k in 0..4 {
        assert!(
            (on_gpu[k] - on_cpu[k]).abs() <= 2e-3 * on_cpu[k],
            "gap {k}: device {:e} m against CPU {:e} m",
            on_gpu[k],
            on_cpu[k]
        );
    }
    let c0 = film.viscosity * wf.xa(h0);
    let lag = load * (4.0 * m / c0) / c0;
    assert!(
        on_gpu[0] >= quasi_static && on_gpu[0] - quasi_static <= lag,
        "the bottom gap: device {:e} m against the closed form {quasi_static:e} m, allowed \
         {lag:e} m behind it",
        on_gpu[0]
    );
}

/// The gap h a film of resistance η X (X's primitive `prim`, in h) has sunk to from h0 under a
/// steady load once ∫_{h}^{h0} η X dh = `impulse` (load × time), by bisection down to h_in.
fn sunk_to(eta: f64, prim: impl Fn(f64) -> f64, h_in: f64, h0: f64, impulse: f64) -> f64 {
    let (mut lo, mut hi) = (h_in, h0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if eta * (prim(h0) - prim(mid)) > impulse {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// `w` with its films solved implicitly, at the step `dt` and with at most `iterations` a
/// solve, as the scene's `numerics` would set them.
fn implicit(mut w: World, dt: f64, iterations: u64) -> World {
    w.numerics.lubrication = beadmill::dem::LubricationIntegrator::Implicit;
    w.numerics.film_max_iterations = iterations;
    let e = w.effects.clone();
    w.set_effects(e);
    assert!(w.lubrication_implicit());
    w.dt = dt;
    w
}

/// The squeeze of [`a_squeeze_film_stops_two_beads_at_the_cpus_gap`] with the films solved
/// implicitly, at a step in which the pair first closes 2% of its starting gap (twice the
/// explicit films' bound at the gap it stops at; the film stiffens eightfold on the way): on
/// the CPU (f64) and on the device (f32) both stop at the gap ∫ η X11A dh = m* u0 gives,
/// within 1% (the swept resistance makes each step's impulse ∫ c dh), the device within 10⁻³
/// of the CPU, having dissipated in the films within 10⁻³ of the CPU, in as many solves, none
/// unconverged, and iterations within 10% of the CPU's. Measured on lavapipe: the gaps 1.8 ×
/// 10⁻⁵ apart, the dissipation 6 × 10⁻⁶, the same 274 iterations in 800 solves.
#[test]
fn implicit_films_stop_two_beads_at_the_cpus_gap_at_a_long_step() {
    if !crate::adapter_or_skip("implicit_films_stop_two_beads_at_the_cpus_gap_at_a_long_step") {
        return;
    }
    let Squeeze {
        beads,
        film,
        target,
        h0,
        u0,
    } = squeeze();
    let effects = Effects {
        lubrication: Some(film),
        ..Default::default()
    };
    let explicit_dt = world(beads.clone(), vec![], effects.clone(), None).dt;
    let dt = 0.02 * h0 / u0;
    let mut cpu = implicit(world(beads, vec![], effects, None), dt, 500);
    let gpu = Compute::new().unwrap();
    let mut s = gpu.stepper(&Input::of_world(&cpu).unwrap()).unwrap();
    s.take_sums().unwrap();
    let steps = 400;
    // (what the ledger holds from the world's first evaluation is not the steps')
    let before = cpu.energy.dissipated_lubrication;
    for _ in 0..steps {
        cpu.step().unwrap();
    }
    s.steps(steps).unwrap();
    let gap = |x: &[DVec3]| x[1].x - x[0].x - D;
    let (x, v) = (s.positions().unwrap(), s.velocities().unwrap());
    let (g_cpu, g_gpu) = (gap(&cpu.beads.x), gap(&x));
    let (d_cpu, d_gpu) = (
        cpu.energy.dissipated_lubrication - before,
        s.take_sums().unwrap().dissipated_films,
    );
    let (st_cpu, st_gpu) = (cpu.film_stats(), s.film_stats().unwrap());
    eprintln!(
        "a step of {dt:e} s ({:.0} explicit bounds): stopped at {g_cpu:e} m on the CPU, {g_gpu:e} \
         m on the device, {target:e} m by the closed form, closing at {:e} m/s; films took \
         {d_cpu:e} and {d_gpu:e} J; iterations {} and {} in {} and {} solves",
        dt / explicit_dt,
        v[0].x - v[1].x,
        st_cpu.iterations,
        st_gpu.iterations,
        st_cpu.solves,
        st_gpu.solves
    );
    assert!(dt > 2.0 * explicit_dt, "{dt:e} against {explicit_dt:e}");
    let closing = cpu.beads.v[0].x - cpu.beads.v[1].x;
    stopped_at_the_cpus_gap(closing, u0, (g_cpu, g_gpu), target);
    assert!(
        (d_gpu - d_cpu).abs() < 1e-3 * d_cpu && d_cpu > 0.0,
        "the films took {d_gpu:e} J on the device, {d_cpu:e} J on the CPU"
    );
    assert_eq!(st_gpu.solves, 2 * steps as u64);
    assert_eq!(st_gpu.solves, st_cpu.solves);
    assert_eq!(st_gpu.unconverged, 0);
    let (ic, ig) = (st_cpu.iterations as f64, st_gpu.iterations as f64);
    assert!((ig - ic).abs() <= 0.1 * ic, "iterations {ig} against {ic}");
}

/// A column of four beads on a dry floor under gravity, the films between them at 1 Pa s solved
/// implicitly at the contact's step (the explicit films' bound is 9 times smaller), 4 ms from
/// rest with the upper gaps at 4% of d: a film carrying a weight. On the CPU (f64) and on the
/// device (f32) every gap agrees within 2 × 10⁻³ (f32 holds a gap of tens of µm to 10⁻⁹ m),
/// each gap carries the beads above it (the lowest three, the top one one: each sinks faster
/// than the one above it), and the lowest, above the bead on the floor, follows the
/// quasi-static closed form ∫_{h}^{h₀} η X11A dh = W t (W = 3 m g) but for the start from
/// rest: the three beads above it fall together until its film holds them, reaching their
/// sinking speed W/c₀ (c₀ = η X11A(h₀)) over τ = 3m/c₀, which leaves the gap at most W τ/c₀
/// behind. Measured on lavapipe: the gaps within 1.2 × 10⁻⁶ of the CPU's.
#[test]
fn implicit_films_carry_a_column_of_beads_as_on_the_cpu() {
    if !crate::adapter_or_skip("implicit_films_carry_a_column_of_beads_as_on_the_cpu") {
        return;
    }
    use beadmill::dem::lubrication::{LubricationModel, PairFactors};
    use beadmill::dem::walls::Wall;
    let floor = DVec3::new(0.1, -0.05, 0.07);
    let g = DVec3::new(0.0, 0.0, -9.81);
    let h0 = 0.04 * D;
    let mut beads = Beads::default();
    for k in 0..4 {
        let z = A + k as f64 * (D + h0);
        beads.push(floor + DVec3::Z * z, DVec3::ZERO, DVec3::ZERO, D, DENSITY);
    }
    let m = beads.mass[0];
    let film = LubricationModel::with_viscosity(1.0);
    let effects = Effects {
        gravity: Some(g),
        contact: Some(contact_model(&beads, 0.5, 0.0)),
        lubrication: Some(film),
        ..Default::default()
    };
    let walls = vec![Wall::plane(floor, DVec3::Z)];
    let explicit = world(beads.clone(), walls.clone(), effects.clone(), None);
    let contact_dt = {
        let mut dry = effects.clone();
        dry.lubrication = None;
        world(beads.clone(), walls.clone(), dry, None).dt
    };
    let mut cpu = implicit(world(beads, walls, effects, None), contact_dt, 500);
    let gpu = Compute::new().unwrap();
    let mut s = gpu.stepper(&Input::of_world(&cpu).unwrap()).unwrap();
    let steps = (0.004 / contact_dt).ceil() as usize;
    for _ in 0..steps {
        cpu.step().unwrap();
    }
    s.steps(steps).unwrap();
    let x = s.positions().unwrap();
    let gaps = |x: &[DVec3]| -> Vec<f64> { (1..4).map(|k| x[k].z - x[k - 1].z - D).collect() };
    let (on_cpu, on_gpu) = (gaps(&cpu.beads.x), gaps(&x));
    let p = PairFactors::new(A, A);
    let prim = |h: f64| p.xa_sing * A * h.ln() - p.xa_log * (h * (h / A).ln() - h);
    let load = 3.0 * m * 9.81;
    let quasi_static = sunk_to(
        film.viscosity,
        prim,
        film.inner_cutoff * D,
        h0,
        load * cpu.time,
    );
    eprintln!(
        "gaps after {} s ({steps} steps of {:e} s, {:.1} times the explicit films' bound): CPU \
         {on_cpu:?}, device {on_gpu:?}; the bottom one by the closed form {quasi_static:e} m",
        cpu.time,
        cpu.dt,
        cpu.dt / explicit.dt
    );
    assert!(
        cpu.dt > 4.0 * explicit.dt,
        "{:e} against {:e}",
        cpu.dt,
        explicit.dt
    );
    for k in 0..3 {
        assert!(
            (on_gpu[k] - on_cpu[k]).abs() <= 2e-3 * on_cpu[k],
            "gap {k}: device {:e} m against CPU {:e} m",
            on_gpu[k],
            on_cpu[k]
        );
    }
    assert!(
        on_gpu[0] < on_gpu[1] && on_gpu[1] < on_gpu[2] && on_gpu[2] < h0,
        "each gap carries the beads above it: {on_gpu:?}"
    );
    let c0 = film.viscosity * p.xa(2.0 * h0 / D);
    let lag = load * (3.0 * m / c0) / c0;
    assert!(
        on_gpu[0] >= quasi_static && on_gpu[0] - quasi_static <= lag,
        "the bottom gap: device {:e} m against the closed form {quasi_static:e} m, allowed \
         {lag:e} m behind it",
        on_gpu[0]
    );
    let st = s.film_stats().unwrap();
    assert_eq!((st.solves, st.unconverged), (2 * steps as u64, 0));
}

/// The column of [`a_column_of_beads_sinks_through_its_films_as_on_the_cpu`] (four beads sinking
/// onto a wetted plane through 1 Pa s, no contact) with every film, the floor's too, solved
/// implicitly at a step ten times the explicit films' bound, 20 ms: every gap within 2 × 10⁻³
/// of the CPU's, and the bottom one, against the wall, within the lag of its start from rest
/// behind the quasi-static ∫ η XA dh = 4 m g t of the wall film (the lag shrinks as the films
/// stiffen; at 10 ms, with the upper films still settling, the bound is not yet reached).
/// Measured on lavapipe: the gaps within 10⁻⁵ of the CPU's, the bottom one 0.4 µm behind the
/// closed form (allowed 1.1). Without the wall's film in the solve the column falls through
/// the floor.
#[test]
fn implicit_films_carry_a_column_on_a_wetted_floor_as_on_the_cpu() {
    if !crate::adapter_or_skip("implicit_films_carry_a_column_on_a_wetted_floor_as_on_the_cpu") {
        return;
    }
    sink_a_column_onto_a_wetted_floor(Some(10.0));
}

/// Two beads at `x` moving at `v`, of radius a and 10⁻⁵ kg, with a contact of stiffness `kn`
/// and nothing else.
fn two<'a>(x: &'a [DVec3; 2], v: &'a [DVec3; 2], kn: f64) -> Input<'a> {
    const RADII: [f64; 2] = [A; 2];
    const MASSES: [f64; 2] = [1e-5; 2];
    const NO_INERTIA: [f64; 2] = [0.0; 2];
    const STILL: [DVec3; 2] = [DVec3::ZERO; 2];
    Input {
        x,
        v,
        w: &STILL,
        radius: &RADII,
        mass: &MASSES,
        inv_inertia: &NO_INERTIA,
        kn,
        gn: 0.0,
        dt: DT,
        cell: CELL,
        skin: SKIN,
        gravity: DVec3::ZERO,
        friction: None,
        walls: None,
        films: None,
        speeds: Vec::new(),
        continued: None,
        resort: true,
        implicit: None,
    }
}

/// The guards: a bead whose centre goes through a wall (thrown at 20 m/s at a plane whose
/// contact is far too soft) stops the device's steps with an error that names the bead and the
/// wall; a contact far too stiff for the step (k_n = 10³⁸ N/m) makes the velocities overflow,
/// which stops them with an error that names the bead; a state that is not finite is refused
/// before anything is put on the device.
#[test]
fn the_device_stops_at_a_bead_in_a_wall_or_a_state_that_is_not_finite() {
    if !crate::adapter_or_skip("the_device_stops_at_a_bead_in_a_wall_or_a_state_that_is_not_finite")
    {
        return;
    }
    use beadmill::dem::walls::{Rotation, Wall};
    use beadmill::gpu::{GpuError, Walls};
    let gpu = Compute::new().unwrap();
    let floor = DVec3::new(0.1, -0.05, 0.07);
    let walls = vec![Wall::plane(floor, DVec3::Z)];
    let soft = beadmill::dem::contact::PairCoeffs {
        kn: 1.0,
        ..Default::default()
    };
    let x = [
        floor + DVec3::Z * 1.5 * A,
        floor + DVec3::new(4.0 * D, 0.0, 1.5 * A),
    ];
    let v = [DVec3::ZERO, DVec3::Z * -20.0];
    let mut thrown = two(&x, &v, KN);
    thrown.walls = Some(Walls {
        walls: &walls,
        law: soft,
        rotation: Rotation::default(),
    });
    match gpu.stepper(&thrown).unwrap().steps(400) {
        Err(GpuError::InWall { bead, wall }) => {
            assert_eq!(bead, 1);
            assert!(wall.contains("plane"), "{wall}");
        }
        other => panic!("expected the bead in the wall, got {other:?}"),
    }
    // Two beads overlapping by a tenth of d, with a contact of 10³⁸ N/m.
    let pressed = [floor, floor + DVec3::X * 0.9 * D];
    let still = [DVec3::ZERO; 2];
    match gpu.stepper(&two(&pressed, &still, 1e38)).unwrap().steps(10) {
        Err(GpuError::NonFinite { bead }) => assert_eq!(bead, 0),
        other => panic!("expected a state that is not finite, got {other:?}"),
    }
    let nan = [DVec3::ZERO, DVec3::X * f64::NAN];
    let e = gpu
        .stepper(&two(&pressed, &nan, KN))
        .err()
        .map(|e| e.to_string());
    assert!(
        e.as_deref().is_some_and(|e| e.contains("not finite")),
        "{e:?}"
    );
}

/// The stirrer's speed changing on the device as on the CPU: `ls1-small` started mid-ramp (100
/// steps into a 1 ms ramp to 2500 rpm, 160 steps), under a schedule stepping from 1000 to 2500
/// rpm at 1 ms, and from its fill not settled, its stirrer standing still at t = 0 where the
/// drive turns it at 2500 rpm from then on (a device that kept the speed of the start never
/// turned it: the beads in its holes went through the disks); 300 steps later the device's
/// stirrer stands at the CPU's angle, each step's increment rounded once to 2⁻⁶⁴ of a turn
/// against the CPU's f64 sum of ω Δt (within 10⁻⁹ rad; measured on the ramp: a table one step
/// late is off by 2.0 × 10⁻³ rad, the speed at the start kept throughout by 0.17 rad), turning
/// at its speed.
#[test]
fn the_stirrer_speeds_up_on_the_device_as_on_the_cpu() {
    if !crate::adapter_or_skip("the_stirrer_speeds_up_on_the_device_as_on_the_cpu") {
        return;
    }
    let gpu = Compute::new().unwrap();
    use beadmill::dem::drive::RAD_PER_S_PER_RPM;
    use beadmill::dem::walls::Rotation;
    use beadmill::dem::Drive;
    let schedule = Drive::schedule(vec![
        (0.0, 1000.0 * RAD_PER_S_PER_RPM),
        (0.001, 2500.0 * RAD_PER_S_PER_RPM),
    ]);
    for (set, ramp, drive, before) in [
        ("a ramp", "stirrer.ramp=0.001", None, 100),
        ("a schedule", "stirrer.ramp=0.001", Some(schedule), 100),
        ("a fill not settled", "stirrer.ramp=0", None, 0),
    ] {
        let mut cpu = crate::common::build("ls1-small", &["beads.settle=0", ramp])
            .unwrap()
            .world;
        if let Some(d) = drive {
            cpu.rotation = Rotation::new(cpu.rotation.angle, d.omega_at(0.0));
            cpu.drive = d;
        }
        for _ in 0..before {
            cpu.step().unwrap();
        }
        if before == 0 {
            assert_eq!(cpu.rotation.omega, 0.0, "{set}: standing still at t = 0");
        }
        let input = Input::of_world(&cpu).unwrap();
        assert!(!input.speeds.is_empty(), "{set}: the speed changes");
        let mut s = gpu.stepper(&input).unwrap();
        let (at_start, _) = s.stirrer().unwrap();
        assert!((at_start - cpu.rotation.angle).abs() < 1e-9, "{set}");
        s.steps(300).unwrap();
        for _ in 0..300 {
            cpu.step().unwrap();
        }
        let (angle, omega) = s.stirrer().unwrap();
        let tau = std::f64::consts::TAU;
        let off =
            (angle - cpu.rotation.angle.rem_euclid(tau) + 0.5 * tau).rem_euclid(tau) - 0.5 * tau;
        assert!(
            off.abs() < 1e-9,
            "{set}: device at {angle} rad, CPU at {} rad",
            cpu.rotation.angle
        );
        assert!(
            (omega - cpu.rotation.omega).abs() <= 1e-6 * cpu.rotation.omega,
            "{set}: device {omega} rad/s against CPU {}",
            cpu.rotation.omega
        );
    }
}

/// Re-sorting the beads on the device changes no bit, and puts near beads near in memory:
/// `ls1-small` (4,000 beads; friction, gravity, the walls with the stirrer at 2500 rpm, films
/// of 0.01 Pa s between the beads and at the walls), its beads handed over in a random order,
/// stepped 600 steps re-sorted at each build of the list and kept in the order given. The two
/// end with the same positions, velocities, spins, springs, sums and guards, bit for bit: a
/// bead's state left behind at a re-sorting (its walls' stretches, its sums), a row summed in
/// the order of the slots or a film's first bead taken by slot instead of id would part them
/// (each changes an f32 rounding, which the stirred bed then grows: a film's first bead by slot
/// leaves positions 1.5 × 10⁻⁷ m apart, the walls' stretches left behind 10⁻³ m). Sorted, half
/// the listed pairs have their two beads within n/20 slots of each other (measured: 9 of 4,000,
/// 58 builds); in the random order the median distance is (1 − 1/√2) n ≈ 0.29 n (measured 1,167),
/// and the test asks for more than n/5. (The medians are printed: `-- --nocapture`.)
#[test]
fn resorting_the_beads_changes_no_bit_and_sorts_them() {
    if !crate::adapter_or_skip("resorting_the_beads_changes_no_bit_and_sorts_them") {
        return;
    }
    use beadmill::dem::lubrication::LubricationModel;
    use beadmill::dem::walls::Rotation;
    let world = crate::common::ls1_small_from_settled(&[]).unwrap();
    let n = world.beads.len();
    let mut rng = SplitMix64::new(11);
    let mut order: Vec<usize> = (0..n).collect();
    for k in (1..n).rev() {
        order.swap(k, (rng.next_u64() % (k as u64 + 1)) as usize);
    }
    fn pick<T: Copy>(order: &[usize], v: &[T]) -> Vec<T> {
        order.iter().map(|&k| v[k]).collect()
    }
    let b = &world.beads;
    let (x, v, w) = (pick(&order, &b.x), pick(&order, &b.v), pick(&order, &b.w));
    let (a, m, ii) = (
        pick(&order, &b.radius),
        pick(&order, &b.mass),
        pick(&order, &b.inv_inertia),
    );
    let film = LubricationModel {
        walls: true,
        ..LubricationModel::with_viscosity(0.01)
    };
    let omega = 2500.0 * std::f64::consts::TAU / 60.0;
    let gpu = Compute::new().unwrap();
    let run = |resort: bool| {
        let mut base = Input::of_world(&world).unwrap();
        if let Some(w) = &mut base.walls {
            w.rotation = Rotation::new(world.rotation.angle, omega);
        }
        let mut s = gpu
            .stepper(&Input {
                x: &x,
                v: &v,
                w: &w,
                radius: &a,
                mass: &m,
                inv_inertia: &ii,
                cell: 2.0 * A * (1.0 + film.outer_cutoff) + base.skin,
                films: Some(film),
                speeds: Vec::new(),
                continued: None,
                resort,
                ..base
            })
            .unwrap();
        s.steps(600).unwrap();
        let state = [
            s.positions().unwrap(),
            s.velocities().unwrap(),
            s.spins().unwrap(),
        ];
        let springs = s.springs().unwrap();
        let sums = s.take_sums().unwrap();
        // (the counts before the guards, which clear them)
        let counts = s.counts().unwrap();
        let guards = s.take_guards().unwrap();
        // The median distance in slots between a listed pair's beads.
        let slots = s.order().unwrap();
        let mut slot_of = vec![0usize; n];
        for (k, &id) in slots.iter().enumerate() {
            slot_of[id] = k;
        }
        let mut apart: Vec<usize> = s
            .neighbours()
            .unwrap()
            .iter()
            .enumerate()
            .flat_map(|(i, row)| row.iter().map(move |&j| (i, j as usize)))
            .filter(|(i, j)| i < j)
            .map(|(i, j)| slot_of[i].abs_diff(slot_of[j]))
            .collect();
        apart.sort_unstable();
        let median = apart[apart.len() / 2];
        (
            state,
            springs,
            sums,
            guards,
            counts,
            s.builds().unwrap(),
            median,
        )
    };
    let sorted = run(true);
    let kept = run(false);
    eprintln!(
        "the median listed pair's beads {} slots apart re-sorted, {} kept ({n} beads, {} builds)",
        sorted.6, kept.6, sorted.5
    );
    assert!(
        sorted.5 > 2,
        "{} builds: the list must be rebuilt",
        sorted.5
    );
    assert_eq!(sorted.5, kept.5, "builds");
    assert!(
        sorted.2.dissipated_films > 0.0 && sorted.4 .1 > 0,
        "films between the beads: {:?}",
        sorted.4
    );
    assert!(sorted.2.work != 0.0, "the stirrer works");
    for (k, what) in ["positions", "velocities", "spins"].iter().enumerate() {
        let off = (0..n)
            .map(|i| (sorted.0[k][i] - kept.0[k][i]).length())
            .fold(0.0, f64::max);
        assert!(sorted.0[k] == kept.0[k], "{what} apart by up to {off:e}");
    }
    assert!(sorted.1 == kept.1, "the springs");
    assert_eq!(sorted.2, kept.2, "the sums");
    assert_eq!(sorted.3, kept.3, "the guards");
    assert_eq!(sorted.4, kept.4, "the contacts and films");
    assert!(
        sorted.6 < n / 20,
        "sorted: the median pair {} slots apart",
        sorted.6
    );
    assert!(
        kept.6 > n / 5,
        "kept: the median pair {} slots apart",
        kept.6
    );
}
