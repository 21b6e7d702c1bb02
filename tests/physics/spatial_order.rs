//! A world that keeps its beads in spatial order (renumbered into the neighbour cells' order
//! at every list build) moves as one that keeps them in id order, to rounding, and names its
//! beads by the same ids; it continues bit for bit from its own checkpoint, and a checkpoint
//! of the older format (arrays in id order) loads into it.
//!
//! Failures they guard: a bead given another's velocity, spin or tangential history at a
//! renumbering moves beads by micrometres within a step (checked by dropping the sign of the
//! carried histories in `carry_history_renumbered`: 43 µm after 400 steps, against 2e-17 m of
//! rounding).

use crate::common::*;
use beadmill::checkpoint;
use beadmill::dem::{Beads, Effects, Numerics, Wall, World};
use beadmill::rng::SplitMix64;
use glam::DVec3;

/// A frictional bed of `n` beads falling into a box, as a world that keeps its beads in spatial
/// order or not.
fn bed(n: usize, reorder: bool) -> World {
    wet_bed(n, Some(reorder), None, Numerics::default().skin, false)
}

/// The bed, wetted by a liquid of `eta` Pa s when given (films integrated implicitly), with
/// a Verlet skin of `skin` diameters, `spatial_order` as given, its beads numbered layer by
/// layer as a fill numbers them or, with `shuffled`, at random.
fn wet_bed(
    n: usize,
    spatial_order: Option<bool>,
    eta: Option<f64>,
    skin: f64,
    shuffled: bool,
) -> World {
    let mut rng = SplitMix64::new(21);
    let mut beads = Beads::default();
    let s = 1.05 * D;
    let side = 20;
    for k in 0..n {
        let (i, j, l) = (k % side, (k / side) % side, k / (side * side));
        let jitter = DVec3::new(rng.range(-0.02, 0.02), rng.range(-0.02, 0.02), 0.0) * D;
        let x = DVec3::new(i as f64 + 0.5, j as f64 + 0.5, l as f64 + 0.5) * s + jitter;
        let v = DVec3::new(
            rng.range(-0.5, 0.5),
            rng.range(-0.5, 0.5),
            rng.range(-0.5, 0.5),
        );
        beads.push(x, v, DVec3::ZERO, D, DENSITY);
    }
    if shuffled {
        // Fisher–Yates, then the ids renamed in that order: a numbering with no relation to
        // the places.
        let mut order: Vec<u32> = (0..n as u32).collect();
        for k in (1..n).rev() {
            order.swap(k, (rng.next_u64() % (k as u64 + 1)) as usize);
        }
        beads.permute(&order, true, &mut Default::default());
        beads.id = (0..n as u32).collect();
    }
    let effects = Effects {
        gravity: Some(DVec3::new(0.0, 0.0, -9.81)),
        contact: Some(contact_model(&beads, 0.5, 0.4)),
        friction: true,
        lubrication: eta.map(lubrication),
    };
    let walls = Wall::boxed(
        DVec3::ZERO,
        DVec3::new(side as f64 * s, side as f64 * s, 0.1),
    );
    let probe = world(beads.clone(), walls.clone(), effects.clone(), None);
    let numerics = Numerics {
        spatial_order,
        lubrication: beadmill::dem::LubricationIntegrator::Implicit,
        skin,
        ..Numerics::default()
    };
    World::new(beads, walls, effects, numerics, probe.dt)
}

/// Positions by bead id.
fn by_id(w: &World) -> Vec<DVec3> {
    w.slots_by_id().map(|k| w.beads.x[k]).collect()
}

/// Positions, velocities and spins by bead id.
fn state_by_id(w: &World) -> Vec<[DVec3; 3]> {
    w.slots_by_id()
        .map(|k| [w.beads.x[k], w.beads.v[k], w.beads.w[k]])
        .collect()
}

/// The largest distance between the same bead in two worlds, m.
fn worst(a: &World, b: &World) -> f64 {
    by_id(a)
        .iter()
        .zip(by_id(b))
        .map(|(p, q)| p.distance(q))
        .fold(0.0, f64::max)
}

#[test]
fn a_world_in_spatial_order_moves_as_one_in_id_order() {
    let n = 6000;
    let (mut sorted, mut plain) = (bed(n, true), bed(n, false));
    assert!(sorted.reorders() && !plain.reorders());
    for _ in 0..400 {
        sorted.step().unwrap();
        plain.step().unwrap();
    }
    assert!(
        sorted.neighbour_builds() > 5,
        "{} builds",
        sorted.neighbour_builds()
    );
    // Contacts under way, so that histories are carried through the renumberings.
    assert!(
        sorted.last.contacts > n as u64 / 10,
        "{} contacts",
        sorted.last.contacts
    );
    // Renumbered: not in id order any more, and every id once.
    assert!(sorted
        .beads
        .id
        .iter()
        .enumerate()
        .any(|(k, &id)| id as usize != k));
    assert!(plain
        .beads
        .id
        .iter()
        .enumerate()
        .all(|(k, &id)| id as usize == k));
    let mut ids = sorted.beads.id.clone();
    ids.sort_unstable();
    assert!(ids.iter().enumerate().all(|(k, &id)| id as usize == k));
    // Only the order of the floating-point sums differs: positions agree to far below a
    // micrometre (rounding, 1e-16 relative, grown by the bed's chaos over 400 steps), while a
    // wrong renumbering (a bead given another's velocity or history) moves beads by the
    // distance covered in a step, ~ 0.5 m/s × dt ≈ 3 µm.
    let worst = worst(&sorted, &plain);
    // The figure the README quotes (`-- --nocapture` shows it).
    eprintln!("spatial against id order, 400 steps: largest difference {worst:e} m");
    assert!(worst < 1e-9, "largest difference {worst:e} m");
    assert!(sorted.energy.dissipated_friction > 0.0);
    assert!(rel(sorted.energy.dissipated(), plain.energy.dissipated()) < 1e-9);
}

/// With implicit films (their solve's beads renumbered with the rest), a world in spatial
/// order moves as one in id order to rounding, and gives the same bits on one thread and two.
#[test]
fn implicit_films_in_spatial_order_on_any_thread_count() {
    let run = |threads: usize, reorder: bool| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            // A thin skin: the damped beads still renumber every few steps.
            let mut w = wet_bed(5000, Some(reorder), Some(1.0), 0.005, false);
            let mut films = 0;
            for _ in 0..150 {
                w.step().unwrap();
                films = films.max(w.last.lubricated_pairs);
            }
            assert!(w.lubrication_implicit());
            assert!(films > 1000, "{films} films");
            w
        })
    };
    let (one, two, plain) = (run(1, true), run(2, true), run(2, false));
    assert!(
        one.neighbour_builds() > 10,
        "{} builds",
        one.neighbour_builds()
    );
    assert!(
        state_by_id(&one) == state_by_id(&two),
        "one thread and two differ"
    );
    assert_eq!(one.energy, two.energy);
    let worst = worst(&two, &plain);
    assert!(worst < 1e-9, "largest difference {worst:e} m");
    assert!(
        rel(
            two.energy.dissipated_lubrication,
            plain.energy.dissipated_lubrication
        ) < 1e-9
    );
}

#[test]
fn a_world_in_spatial_order_continues_bit_for_bit_from_its_checkpoint() {
    continues_from_its_checkpoint(0.0);
}

/// As above with each bead's skin grown with its speed (`Numerics::skin_steps`): the checkpoint
/// carries the skins of the last build, and the restored list is the saved one, skins
/// included. (Rebuilt from the velocities saved, which are not those of the build, the skins
/// differ; in this slow bed the run still happened to go on alike, so the list is compared
/// itself.)
#[test]
fn skins_grown_with_speed_continue_bit_for_bit_from_a_checkpoint() {
    continues_from_its_checkpoint(8.0);
}

fn continues_from_its_checkpoint(skin_steps: f64) {
    let d = fresh_dir("spatial", &format!("checkpoint-{skin_steps}"));
    // Left to the engine, which renumbers a scrambled numbering from its first rebuild: the
    // checkpoint must carry that choice as well as the slots.
    let scrambled = || {
        let mut w = wet_bed(6000, None, None, Numerics::default().skin, true);
        w.numerics.skin_steps = skin_steps;
        w
    };
    let mut a = scrambled();
    for _ in 0..300 {
        a.step().unwrap();
    }
    let path = d.join("mid.state");
    checkpoint::save(&a, &path).unwrap();
    // The list as built: its positions, its beads' skins, its pairs.
    let list = |w: &World| {
        let s = w.dynamic_state();
        (s.x_build, s.list_skins, w.neighbour_pairs())
    };
    let saved_list = list(&a);
    assert_eq!(saved_list.1.is_empty(), skin_steps == 0.0);
    for _ in 0..300 {
        a.step().unwrap();
    }
    assert!(a.reorders());
    // A fresh world, not renumbering yet, takes the saved slots and choice.
    let mut b = scrambled();
    assert!(!b.reorders());
    assert_ne!(a.beads.id, b.beads.id);
    checkpoint::load(&mut b, &path).unwrap();
    assert!(list(&b) == saved_list, "the saved list, skins included");
    for _ in 0..300 {
        b.step().unwrap();
    }
    assert!(a.neighbour_builds() > 10, "{} builds", a.neighbour_builds());
    assert_eq!(a.beads.id, b.beads.id, "the same slots");
    assert!(
        state_by_id(&a) == state_by_id(&b),
        "the continued run differs"
    );
    assert_eq!(a.energy, b.energy);
    let _ = std::fs::remove_dir_all(&d);
}

/// A checkpoint of format 2 (arrays in id order, no ids) loads into a world in spatial order,
/// which renumbers it, and the run goes on as the saved world's own to rounding. Made from a
/// file of today's format of a world in id order by its layout: what format 2 lacks is the
/// file's end (the ids, a count and one u64 per bead; the renumbering choice, one u64; the
/// list's skins, a count, zero with one skin for all).
#[test]
fn a_format_2_checkpoint_loads_into_a_world_in_spatial_order() {
    let d = fresh_dir("spatial", "format2");
    let mut plain = bed(6000, false);
    for _ in 0..300 {
        plain.step().unwrap();
    }
    let v3 = d.join("v3.state");
    checkpoint::save(&plain, &v3).unwrap();
    let bytes = std::fs::read(&v3).unwrap();
    let n = plain.beads.len();
    let mut v2 = bytes[..bytes.len() - 24 - 8 * n].to_vec();
    v2[8..12].copy_from_slice(&2u32.to_le_bytes());
    let v2_path = d.join("v2.state");
    std::fs::write(&v2_path, v2).unwrap();
    let mut sorted = bed(6000, true);
    checkpoint::load(&mut sorted, &v2_path).unwrap();
    assert!(
        state_by_id(&sorted) == state_by_id(&plain),
        "loaded as saved"
    );
    for _ in 0..300 {
        plain.step().unwrap();
        sorted.step().unwrap();
    }
    assert!(
        plain.last.contacts > 600,
        "{} contacts",
        plain.last.contacts
    );
    let worst = worst(&sorted, &plain);
    assert!(worst < 1e-9, "largest difference {worst:e} m");
    let _ = std::fs::remove_dir_all(&d);
}

/// Left to the engine, spatial order begins only where it pays: a bed numbered as a fill
/// numbers it (layer by layer, as good as the cells' order) is never renumbered, the same bed
/// numbered at random is from its first rebuild on, and both move alike.
#[test]
fn spatial_order_begins_once_the_numbering_is_scrambled() {
    let n = 6000;
    let (mut lattice, mut shuffled) = (
        wet_bed(n, None, None, Numerics::default().skin, false),
        wet_bed(n, None, None, Numerics::default().skin, true),
    );
    assert!(!lattice.reorders() && !shuffled.reorders());
    for _ in 0..400 {
        lattice.step().unwrap();
        shuffled.step().unwrap();
    }
    assert!(
        lattice.neighbour_builds() > 5,
        "{} builds",
        lattice.neighbour_builds()
    );
    assert!(!lattice.reorders(), "a fill's numbering was renumbered");
    assert!(lattice
        .beads
        .id
        .iter()
        .enumerate()
        .all(|(k, &id)| id as usize == k));
    assert!(shuffled.reorders(), "a scrambled numbering was kept");
    // The two beds are the same beads under other names: bead k of the lattice is the
    // shuffled bed's bead whose place it took.
    let worst = lattice
        .beads
        .x
        .iter()
        .map(|p| {
            shuffled
                .beads
                .x
                .iter()
                .map(|q| p.distance(*q))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "largest difference {worst:e} m");
}

/// A list rebuilt every few steps is built over beads in spatial order whatever their
/// numbering (`FREQUENT_BUILDS`): the same lattice bed as above, with a skin its fastest bead
/// crosses in far fewer steps than that, is renumbered from its first rebuild, and the bed with
/// the default skin, whose fastest bead needs more, is not.
#[test]
fn frequent_rebuilds_keep_the_beads_in_spatial_order() {
    use beadmill::dem::world::FREQUENT_BUILDS;
    let n = 6000;
    let probe = wet_bed(n, None, None, Numerics::default().skin, false);
    let v_max = probe.beads.v.iter().map(|v| v.length()).fold(0.0, f64::max);
    // The skin (× d) that the fastest bead's half crossing takes this many steps to cover.
    let skin_for = |steps: f64| 2.0 * v_max * probe.dt * steps / D;
    assert!(
        Numerics::default().skin > skin_for(FREQUENT_BUILDS),
        "the default skin is crossed in fewer than {FREQUENT_BUILDS} steps: pick another bed"
    );
    let mut thin = wet_bed(n, None, None, skin_for(0.25 * FREQUENT_BUILDS), false);
    let mut plain = wet_bed(n, None, None, Numerics::default().skin, false);
    for _ in 0..40 {
        thin.step().unwrap();
        plain.step().unwrap();
    }
    assert!(
        thin.neighbour_builds() > 2,
        "{} builds",
        thin.neighbour_builds()
    );
    assert!(
        thin.reorders(),
        "a list rebuilt every few steps kept the fill's numbering"
    );
    assert!(!plain.reorders(), "a list rebuilt rarely was renumbered");
}
