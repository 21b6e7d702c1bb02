//! The Verlet list: it holds exactly the pairs a brute-force search finds, in any bead order
//! and in the cells' order (the search over contiguous ranges), with one skin or a skin per
//! bead, and tangential history survives rebuilds (a run that rebuilds every step matches, bit
//! for bit, one that almost never rebuilds) and renumberings (each pair keeps its own history,
//! turned when its two beads swap sides). Skins grown with the beads' speeds rebuild less
//! often and move the beads bit for bit as one skin does.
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
    brute_force_per_bead(x, r, range, &vec![skin; x.len()])
}

/// The same with a skin per bead: reach (a_i + a_j)(1 + range) + (s_i + s_j) / 2.
fn brute_force_per_bead(x: &[DVec3], r: &[f64], range: f64, s: &[f64]) -> Vec<(usize, usize)> {
    let mut expect = Vec::new();
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let reach = (r[i] + r[j]) * (1.0 + range) + 0.5 * (s[i] + s[j]);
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

/// A random cloud: positions in a 30 × 30 × 20 mm box, radii 0.5–1.2 mm (or all 0.9 mm). Its
/// cells are more than one slab of the cells' order long in x, so the search in that order
/// crosses from slab to slab.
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

/// A skin per bead, as speeds give them (most thin, a few up to a diameter): both searches
/// list exactly the pairs within each pair's own reach (in the cells' order, with the widest
/// beads' pairs found by their own search beyond the common cells). Reading only one bead's skin, or the
/// full sum for the half, lists other pairs.
#[test]
fn a_skin_per_bead_lists_each_pair_within_its_own_reach() {
    for equal in [false, true] {
        let (x, r) = cloud(3000, 17, equal);
        let mut rng = SplitMix64::new(5);
        let skins: Vec<f64> = (0..x.len())
            .map(|k| {
                if k % 50 == 0 {
                    rng.range(0.5, 1.0) * D
                } else {
                    rng.range(0.0, 0.1) * D
                }
            })
            .collect();
        let range = 0.05;
        let expect = brute_force_per_bead(&x, &r, range, &skins);
        assert!(expect.len() > 1000, "{} pairs", expect.len());
        // Not what one skin would list, either the thinnest or the widest.
        for one in [0.0, D] {
            assert_ne!(expect, brute_force(&x, &r, range, one));
        }

        let mut nl = NeighbourList::new(range, 0.05 * D);
        nl.skins = skins.clone();
        nl.build(&x, &r, false);
        let mut listed = Vec::new();
        for i in 0..x.len() {
            for p in nl.start[i]..nl.start[i + 1] {
                listed.push((i, nl.j[p] as usize));
            }
        }
        assert_eq!(listed, expect, "any order, equal {equal}");
        let h2 = nl.half_skins_squared();
        assert!((0..x.len()).all(|k| h2[k] == 0.25 * skins[k] * skins[k]));

        let mut nl = NeighbourList::new(range, 0.05 * D);
        nl.skins = skins.clone();
        let order = nl.cell_order(&x, &r);
        let (xs, rs) = (take(&x, &order), take(&r, &order));
        nl.skins = take(&skins, &order);
        nl.build_sorted(&xs, &rs, false, &order);
        let mut listed = Vec::new();
        for i in 0..xs.len() {
            for &j in &nl.j[nl.start[i]..nl.start[i + 1]] {
                let (a, b) = (order[i], order[j as usize]);
                listed.push((a.min(b) as usize, a.max(b) as usize));
            }
        }
        listed.sort_unstable();
        assert_eq!(listed, expect, "cells' order, equal {equal}");
        reverse_index_holds_every_pair_once(&nl);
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

/// Most beads settling, one layer flung upwards at 2 m/s: with one thin skin those few set how
/// often the list is rebuilt (half of 0.05 d crossed in under 4 steps); grown with each bead's
/// speed over 8 steps (`Numerics::skin_steps`), their skins take about 3 times longer to cross
/// (0.045 + 8 × 0.012 mm against 0.045 mm at 0.012 mm a step), while the settling beads keep
/// thin skins. Which pairs are listed changes, never a force: the two runs move every bead bit
/// for bit alike, friction histories included.
#[test]
fn skins_grown_with_speed_rebuild_less_and_move_the_beads_alike() {
    let flung = |skin_steps: f64| {
        let mut w = packing(0.05);
        let n = w.beads.len();
        for k in n - 16..n {
            w.beads.v[k] = DVec3::new(0.0, 0.0, 2.0);
        }
        w.numerics.skin_steps = skin_steps;
        w
    };
    let mut one = flung(0.0);
    let mut grown = flung(8.0);
    for _ in 0..1500 {
        one.step().unwrap();
        grown.step().unwrap();
    }
    let (a, b) = (one.neighbour_builds(), grown.neighbour_builds());
    assert!(a > 300, "{a} builds with one skin");
    assert!(2 * b < a, "{b} builds with grown skins against {a}");
    assert!(one.last.contacts > 100, "{} contacts", one.last.contacts);
    assert_eq!(one.beads.x, grown.beads.x);
    assert_eq!(one.beads.v, grown.beads.v);
    assert_eq!(one.beads.w, grown.beads.w);
    assert_eq!(one.energy, grown.energy);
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
