//! The Verlet list: it holds exactly the pairs a brute-force search finds, in any bead order
//! and in the cells' order (the search over contiguous ranges), and tangential history
//! survives rebuilds (a run that rebuilds every step matches, bit for bit, one that almost
//! never rebuilds) and renumberings (each pair keeps its own history, turned when its two
//! beads swap sides).
//!
//! Failure it guards: if `carry_history` were skipped (history zeroed on every rebuild), the
//! frequently rebuilt run would forget its tangential springs and drift away from the other;
//! that was checked by replacing the carried history with zeros.

use crate::common::*;
use beadmill::dem::neighbour::{close_pairs_bruteforce, NeighbourList};
use beadmill::dem::{Beads, Effects, Numerics, Wall, World};
use beadmill::rng::SplitMix64;
use glam::DVec3;

/// Every pair (i < j) within the list's per-pair reach (a_i + a_j)(1 + range) + skin, by brute
/// force.
fn brute_force(x: &[DVec3], r: &[f64], range: f64, skin: f64) -> Vec<(usize, usize)> {
    let mut expect = Vec::new();
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let reach = (r[i] + r[j]) * (1.0 + range) + skin;
            if (x[i] - x[j]).length_squared() < reach * reach {
                expect.push((i, j));
            }
        }
    }
    expect
}

/// The reverse index lists every pair once, under its j.
fn reverse_index_holds_every_pair_once(nl: &NeighbourList) {
    let n = nl.rstart.len() - 1;
    let mut seen = vec![false; nl.pairs()];
    for j in 0..n {
        for &p in &nl.rpair[nl.rstart[j]..nl.rstart[j + 1]] {
            assert_eq!(nl.j[p as usize] as usize, j);
            assert!(!seen[p as usize]);
            seen[p as usize] = true;
        }
    }
    assert!(seen.iter().all(|&s| s));
}

#[test]
fn list_matches_brute_force() {
    let mut rng = SplitMix64::new(4);
    let mut x = Vec::new();
    let mut r = Vec::new();
    for _ in 0..2000 {
        x.push(DVec3::new(
            rng.range(0.0, 0.03),
            rng.range(0.0, 0.03),
            rng.range(0.0, 0.02),
        ));
        r.push(rng.range(0.5e-3, 1.2e-3));
    }
    for (range, skin) in [(0.0, 0.0), (0.05, 1e-4), (0.1, 5e-4)] {
        let mut nl = NeighbourList::new(range, skin);
        nl.build(&x, &r, false);
        let mut listed = Vec::new();
        for i in 0..x.len() {
            for p in nl.start[i]..nl.start[i + 1] {
                listed.push((i, nl.j[p] as usize));
            }
        }
        let expect = brute_force(&x, &r, range, skin);
        assert!(!expect.is_empty());
        assert_eq!(listed, expect, "range {range}, skin {skin}");
        reverse_index_holds_every_pair_once(&nl);
    }
    assert!(!close_pairs_bruteforce(&x, &r, 1.0).is_empty());
}

/// A random cloud: positions in a 30 × 30 × 20 mm box, radii 0.5–1.2 mm (or all 0.9 mm).
fn cloud(n: usize, seed: u64, equal: bool) -> (Vec<DVec3>, Vec<f64>) {
    let mut rng = SplitMix64::new(seed);
    let mut x = Vec::new();
    let mut r = Vec::new();
    for _ in 0..n {
        x.push(DVec3::new(
            rng.range(0.0, 0.03),
            rng.range(0.0, 0.03),
            rng.range(0.0, 0.02),
        ));
        let a = rng.range(0.5e-3, 1.2e-3);
        r.push(if equal { A } else { a });
    }
    (x, r)
}

fn take<T: Copy>(v: &[T], order: &[u32]) -> Vec<T> {
    order.iter().map(|&o| v[o as usize]).collect()
}

#[test]
fn list_of_beads_in_cell_order_matches_brute_force() {
    for equal in [false, true] {
        let (x, r) = cloud(3000, 11, equal);
        for (range, skin) in [(0.0, 0.0), (0.05, 1e-4), (0.1, 5e-4)] {
            let mut nl = NeighbourList::new(range, skin);
            let order = nl.cell_order(&x, &r);
            // A true renumbering: every slot once, and not the identity.
            let mut sorted = order.clone();
            sorted.sort_unstable();
            assert!(sorted.iter().enumerate().all(|(k, &o)| o as usize == k));
            assert!(order.iter().enumerate().any(|(k, &o)| o as usize != k));
            let (xs, rs) = (take(&x, &order), take(&r, &order));
            nl.build_sorted(&xs, &rs, false, &order);
            // Partners ascending within each bead's list, every pair i < j.
            let mut listed = Vec::new();
            for i in 0..xs.len() {
                let js = &nl.j[nl.start[i]..nl.start[i + 1]];
                assert!(js.windows(2).all(|w| w[0] < w[1]), "bead {i}: {js:?}");
                for &j in js {
                    assert!(j as usize > i);
                    let (a, b) = (order[i], order[j as usize]);
                    listed.push((a.min(b) as usize, a.max(b) as usize));
                }
            }
            listed.sort_unstable();
            let expect = brute_force(&x, &r, range, skin);
            assert!(expect.len() > 1000, "{} pairs", expect.len());
            assert_eq!(listed, expect, "range {range}, skin {skin}, equal {equal}");
            reverse_index_holds_every_pair_once(&nl);
        }
    }
}

#[test]
fn history_follows_its_pair_through_a_renumbering() {
    let (x, r) = cloud(2000, 12, false);
    let mut nl = NeighbourList::new(0.0, 2e-4);
    nl.build(&x, &r, true);
    // A distinct history on every listed pair: (i, j, i + j) µm for the pair (i, j), i < j.
    let mut pairs = Vec::new();
    for i in 0..x.len() {
        for p in nl.start[i]..nl.start[i + 1] {
            let j = nl.j[p] as usize;
            let u = DVec3::new(i as f64, j as f64, (i + j) as f64) * 1e-6;
            assert!(nl.set_history(i, j, u));
            pairs.push((i, j, u));
        }
    }
    let order = nl.cell_order(&x, &r);
    let mut new_slot = vec![0usize; x.len()];
    for (k, &o) in order.iter().enumerate() {
        new_slot[o as usize] = k;
    }
    nl.build_sorted(&take(&x, &order), &take(&r, &order), true, &order);
    let mut swapped = 0;
    for (i, j, u) in pairs {
        let (a, b) = (new_slot[i], new_slot[j]);
        // The displacement is bead i's relative to bead j: with the sides swapped it turns.
        let (lo, hi, want) = if a < b { (a, b, u) } else { (b, a, -u) };
        swapped += usize::from(a > b);
        assert_eq!(
            nl.history(lo, hi),
            Some(want),
            "pair ({i}, {j}) → ({a}, {b})"
        );
    }
    assert!(swapped > 100, "{swapped} pairs changed sides");
}

/// A frictional packing compressed by gravity in a box, with the given skin (× diameter).
fn packing(skin: f64) -> World {
    let mut rng = SplitMix64::new(8);
    let mut beads = Beads::default();
    let s = 1.02 * D;
    for k in 0..400 {
        let (i, j, l) = (k % 8, (k / 8) % 8, k / 64);
        let x = DVec3::new(i as f64 + 0.5, j as f64 + 0.5, l as f64 + 0.5) * s;
        let v = DVec3::new(
            rng.range(-0.3, 0.3),
            rng.range(-0.3, 0.3),
            rng.range(-0.3, 0.3),
        );
        beads.push(x, v, DVec3::ZERO, D, DENSITY);
    }
    let effects = Effects {
        gravity: Some(DVec3::new(0.0, 0.0, -9.81)),
        contact: Some(contact_model(&beads, 0.5, 0.4)),
        friction: true,
        ..Default::default()
    };
    let numerics = Numerics {
        skin,
        ..Numerics::default()
    };
    let walls = Wall::boxed(DVec3::ZERO, DVec3::new(8.0 * s, 8.0 * s, 0.1));
    let probe = world(beads.clone(), walls.clone(), effects.clone(), None);
    World::new(beads, walls, effects, numerics, probe.dt)
}

#[test]
fn history_survives_rebuilds() {
    let mut often = packing(1e-4);
    let mut rarely = packing(0.5);
    let mut sticking = 0u64;
    for step in 0..4000 {
        often.step().unwrap();
        rarely.step().unwrap();
        if step % 100 == 0 {
            sticking = sticking.max(often.last.contacts);
        }
    }
    assert!(
        often.neighbour_builds() > 1000,
        "{} builds",
        often.neighbour_builds()
    );
    assert!(rarely.neighbour_builds() < often.neighbour_builds() / 10);
    assert!(
        sticking > 100,
        "the packing must hold contacts ({sticking})"
    );
    // Some contact must carry history.
    let carried = (0..often.beads.len())
        .flat_map(|i| (i + 1..often.beads.len()).map(move |j| (i, j)))
        .filter(|&(i, j)| often.pair_history(i, j).is_some_and(|h| h != DVec3::ZERO))
        .count();
    assert!(carried > 50, "{carried} contacts with tangential history");
    assert_eq!(often.beads.x, rarely.beads.x);
    assert_eq!(often.beads.w, rarely.beads.w);
}

/// A world whose beads another engine stepped takes them with its list as it was built
/// (`World::take_beads_from`); `World::relist` builds it afresh at their positions: the
/// contacts it then finds are those of the world that stepped them, each once. Without the
/// relist the list of the start (beads 2% of a diameter apart, none listed) finds none of
/// the packing's contacts, which this checks too.
#[test]
fn a_world_relisted_finds_the_contacts_of_the_beads_it_took() {
    let contacts = |w: &World| {
        let mut c = Vec::new();
        w.for_each_contact(|i, j| c.push((i, j)));
        c.sort_unstable();
        c
    };
    // A skin of 1e-4 diameters: the list of the start, beads 2% of a diameter apart, holds no
    // pair.
    let mut stepped = packing(1e-4);
    let mut taking = packing(1e-4);
    for _ in 0..3000 {
        stepped.step().unwrap();
    }
    let b = &stepped.beads;
    taking.take_beads_from(
        b.x.clone(),
        b.v.clone(),
        b.w.clone(),
        b.f.clone(),
        b.t.clone(),
    );
    let want = contacts(&stepped);
    assert!(want.len() > 300, "{} contacts in the packing", want.len());
    assert!(contacts(&taking).is_empty(), "the list of the start");
    taking.relist();
    assert_eq!(contacts(&taking), want);
    assert_eq!(
        taking.beads.x, stepped.beads.x,
        "the beads kept in their slots"
    );
}
