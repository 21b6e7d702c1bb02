//! The Verlet list: it holds exactly the pairs a brute-force search finds, and tangential
//! history survives rebuilds (a run that rebuilds every step matches, bit for bit, one that
//! almost never rebuilds).
//!
//! Failure it guards: if `carry_history` were skipped (history zeroed on every rebuild), the
//! frequently rebuilt run would forget its tangential springs and drift away from the other;
//! that was checked by replacing the carried history with zeros.

use crate::common::*;
use beadmill::dem::neighbour::{close_pairs_bruteforce, NeighbourList};
use beadmill::dem::{Beads, Effects, Numerics, Wall, World};
use beadmill::rng::SplitMix64;
use glam::DVec3;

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
        // Brute force with the same per-pair reach: (a_i + a_j)(1 + range) + skin.
        let mut expect = Vec::new();
        for i in 0..x.len() {
            for j in i + 1..x.len() {
                let reach = (r[i] + r[j]) * (1.0 + range) + skin;
                if (x[i] - x[j]).length_squared() < reach * reach {
                    expect.push((i, j));
                }
            }
        }
        assert!(!expect.is_empty());
        assert_eq!(listed, expect, "range {range}, skin {skin}");
        // Reverse index: every pair once, under its j.
        let mut seen = vec![false; nl.pairs()];
        for j in 0..x.len() {
            for &p in &nl.rpair[nl.rstart[j]..nl.rstart[j + 1]] {
                assert_eq!(nl.j[p as usize] as usize, j);
                assert!(!seen[p as usize]);
                seen[p as usize] = true;
            }
        }
        assert!(seen.iter().all(|&s| s));
    }
    assert!(!close_pairs_bruteforce(&x, &r, 1.0).is_empty());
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
