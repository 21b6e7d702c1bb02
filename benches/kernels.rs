//! Micro-benchmarks of the pair kernels and the neighbour search: the work a step does per
//! contact, per lubricated pair and per bead, apart from the rest of the step. Run with
//! `cargo bench --bench kernels`; the whole-step figures (particle-steps/s on the fixed suite of
//! scenes) come from `beadmill bench`.

use beadmill::dem::contact::{
    contact, ContactBatch, ContactMaterial, ContactModel, RelativeMotion, Stiffness, BATCH,
};
use beadmill::dem::lubrication::{self, LubricationModel, PairFactors};
use beadmill::dem::neighbour::NeighbourList;
use beadmill::dem::pipeline::{Contact, Solid};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use glam::DVec3;
use std::hint::black_box;

/// Zirconium-silicate beads of 1.8 mm (spec: parameters).
const A: f64 = 0.9e-3;
const DENSITY: f64 = 3800.0;

fn mass() -> f64 {
    DENSITY * 4.0 / 3.0 * std::f64::consts::PI * A * A * A
}

fn kernels(c: &mut Criterion) {
    let model = ContactModel::new(
        ContactMaterial {
            stiffness: Stiffness::Hooke {
                youngs_modulus: 5e6,
                poisson: 0.45,
                characteristic_velocity: 1.0,
            },
            kt_ratio: 2.0 / 7.0,
            gamma_t_ratio: 1.0,
            restitution: 0.9,
            friction: 0.3,
        },
        Some((A, mass())),
    );
    let coeffs = model.pair(A, A, mass(), mass());
    let n = DVec3::new(0.6, 0.8, 0.0);
    let motion = RelativeMotion {
        v: DVec3::new(-0.3, 0.1, 0.05),
        w_arm: DVec3::new(0.0, 1e-3, -2e-3),
    };
    let dt = 6e-6;
    let mut g = c.benchmark_group("pair kernels");
    g.throughput(Throughput::Elements(1));
    g.bench_function("contact, frictionless", |b| {
        let mut hist = DVec3::ZERO;
        b.iter(|| {
            contact::<false>(
                &coeffs,
                black_box(n),
                black_box(1e-6),
                motion,
                motion,
                A,
                A,
                dt,
                &mut hist,
            )
        })
    });
    g.bench_function("contact, Coulomb friction", |b| {
        let mut hist = DVec3::new(0.0, 0.0, 1e-7);
        b.iter(|| {
            contact::<true>(
                &coeffs,
                black_box(n),
                black_box(1e-6),
                motion,
                motion,
                A,
                A,
                dt,
                &mut hist,
            )
        })
    });
    // The pair stage's way: contacts side by side in a batch, the law run over the batch.
    let mut batch = ContactBatch {
        len: BATCH,
        ..Default::default()
    };
    for q in 0..BATCH {
        let nq = DVec3::new(0.6, 0.8, 0.01 * q as f64).normalize();
        batch.d.set(q, nq * (2.0 * A - 1e-6));
        batch.r[q] = 2.0 * A - 1e-6;
        batch.delta[q] = 1e-6;
        (batch.ai[q], batch.aj[q], batch.mi[q], batch.mj[q]) = (A, A, mass(), mass());
        batch.v.set(q, motion.v);
        batch.w_arm.set(q, motion.w_arm);
        batch.v_half.set(q, motion.v);
        batch.w_arm_half.set(q, motion.w_arm);
        batch.hist.set(q, DVec3::new(0.0, 0.0, 1e-7));
    }
    let law = Contact::<true>(model);
    g.throughput(Throughput::Elements(BATCH as u64));
    g.bench_function(
        format!("contact, Coulomb friction, in batches of {BATCH} (per contact)"),
        |b| b.iter(|| law.touch_batch(black_box(&mut batch), dt)),
    );
    g.throughput(Throughput::Elements(1));
    let factors = PairFactors::new(A, A);
    g.bench_function("lubrication pair (squeeze + shear + rotation)", |b| {
        b.iter(|| {
            lubrication::pair(
                &factors,
                black_box(1.0),
                black_box(2e-5),
                1.8e-6,
                A,
                A,
                n,
                motion.v,
                DVec3::ZERO,
                DVec3::new(10.0, 0.0, 0.0),
                DVec3::ZERO,
            )
        })
    });
    g.bench_function("lubrication wall", |b| {
        b.iter(|| {
            lubrication::wall(
                black_box(1.0),
                black_box(2e-5),
                0.9e-6,
                A,
                n,
                motion.v,
                DVec3::ZERO,
                DVec3::new(10.0, 0.0, 0.0),
                1.0,
            )
        })
    });
    let lm = LubricationModel::with_viscosity(1.0);
    let (h_in, h_out) = (lm.inner_cutoff * 2.0 * A, lm.outer_cutoff * 2.0 * A);
    g.bench_function("implicit film: swept squeeze exponent", |b| {
        b.iter(|| {
            let h0 = black_box(2e-5);
            let swept = lubrication::xa_swept(&factors, 2.0 * A, h_in, h_out, h0);
            lubrication::swept_exponent(
                black_box(-0.3),
                h0,
                dt,
                0.5 * mass(),
                lm.viscosity * factors.xa(2.0 * h0 / (2.0 * A)),
                beadmill::dem::films::drift_factor,
                |h1| lm.viscosity * swept(h1),
            )
        })
    });
    g.finish();
}

/// A cubic lattice of `side`³ beads with gaps of 2% of a diameter, jittered.
fn packing(side: usize) -> (Vec<DVec3>, Vec<f64>) {
    let mut rng = beadmill::rng::SplitMix64::new(7);
    let pitch = 2.04 * A;
    let mut x = Vec::new();
    for i in 0..side {
        for j in 0..side {
            for k in 0..side {
                let jitter = DVec3::new(rng.uniform(), rng.uniform(), rng.uniform()) - 0.5;
                x.push(DVec3::new(i as f64, j as f64, k as f64) * pitch + jitter * 0.01 * A);
            }
        }
    }
    let r = vec![A; x.len()];
    (x, r)
}

fn neighbours(c: &mut Criterion) {
    let mut g = c.benchmark_group("neighbour list");
    for side in [16usize, 32] {
        let (x, r) = packing(side);
        g.throughput(Throughput::Elements(x.len() as u64));
        g.bench_function(format!("build, {} beads (per bead)", x.len()), |b| {
            b.iter_batched_ref(
                || NeighbourList::new(0.05, 0.1 * A),
                |list| list.build(black_box(&x), &r, true),
                BatchSize::LargeInput,
            )
        });
        // The same beads stored in the cells' order (as a world in spatial order keeps them),
        // rebuilt over a list of the same beads (so that the histories are carried).
        let order = NeighbourList::new(0.05, 0.1 * A).cell_order(&x, &r);
        let xs: Vec<DVec3> = order.iter().map(|&o| x[o as usize]).collect();
        let same: Vec<u32> = (0..x.len() as u32).collect();
        g.bench_function(
            format!("build, beads in cell order, {} beads (per bead)", x.len()),
            |b| {
                b.iter_batched_ref(
                    || {
                        let mut list = NeighbourList::new(0.05, 0.1 * A);
                        list.build_sorted(&xs, &r, true, &same);
                        list
                    },
                    |list| list.build_sorted(black_box(&xs), &r, true, &same),
                    BatchSize::LargeInput,
                )
            },
        );
        // As a stirred mill's grown skins spread them (`numerics.skin_steps`): most thin, one
        // bead in fifty at the cap of half a diameter. The cells are as wide as the widest
        // reach, so the beads are put in the order of those cells.
        let skins: Vec<f64> = (0..x.len())
            .map(|k| if k % 50 == 0 { A } else { 0.1 * A })
            .collect();
        let mut probe = NeighbourList::new(0.05, 0.1 * A);
        probe.skins = skins.clone();
        let order = probe.cell_order(&x, &r);
        let xs: Vec<DVec3> = order.iter().map(|&o| x[o as usize]).collect();
        let skins: Vec<f64> = order.iter().map(|&o| skins[o as usize]).collect();
        let with_skins = || {
            let mut list = NeighbourList::new(0.05, 0.1 * A);
            list.skins = skins.clone();
            list
        };
        g.bench_function(
            format!(
                "build, beads in cell order, a skin per bead, {} beads (per bead)",
                xs.len()
            ),
            |b| {
                b.iter_batched_ref(
                    || {
                        let mut list = with_skins();
                        list.build_sorted(&xs, &r, true, &same);
                        list
                    },
                    |list| list.build_sorted(black_box(&xs), &r, true, &same),
                    BatchSize::LargeInput,
                )
            },
        );
    }
    g.finish();
}

criterion_group!(benches, kernels, neighbours);
criterion_main!(benches);
