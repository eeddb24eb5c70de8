//! The halo of a domain decomposition along the engine's own Morton order
//! (`engine::order::Permutation::morton`), for docs/scaling.md: a uniform periodic cubic
//! lattice (Sedov's uniform medium) of N particles is sorted as the engine sorts it and
//! cut into P equal contiguous pieces of that order; a particle is a ghost of rank r if
//! it lies on another rank within the kernel support of one of r's particles (M4,
//! hfact 1.2: R = 2.4 lattice spacings). Prints, per N and P, the ghosts per rank
//! (largest and mean) as a fraction of the rank's own particles, and the number of
//! ranks each rank exchanges with.
//!
//! `cargo bench --profile dev --bench halo [-- SIDE ... [p=P,P,...]]` (particles per
//! side; the rank counts, by default 2 to 1,024).

use rayon::prelude::*;

use spmhd::engine::order::Permutation;

/// Support radius in lattice spacings: M4's 2h with h = 1.2 dx.
const SUPPORT: f64 = 2.4;
const RANKS: [usize; 10] = [2, 4, 8, 16, 32, 64, 128, 256, 512, 1024];

/// Lattice offsets within the support (strictly inside R).
fn offsets() -> Vec<[i64; 3]> {
    let r = SUPPORT.ceil() as i64;
    let mut out = Vec::new();
    for a in -r..=r {
        for b in -r..=r {
            for c in -r..=r {
                let d2 = (a * a + b * b + c * c) as f64;
                if d2 > 0.0 && d2 < SUPPORT * SUPPORT {
                    out.push([a, b, c]);
                }
            }
        }
    }
    out
}

/// Each particle's place along the engine's Morton order.
fn places(side: usize) -> Vec<u32> {
    let n = side * side * side;
    let x: Vec<[f64; 3]> = (0..n)
        .into_par_iter()
        .map(|i| {
            let (a, b, c) = (i % side, (i / side) % side, i / (side * side));
            [a as f64 + 0.5, b as f64 + 0.5, c as f64 + 0.5]
        })
        .collect();
    let mut perm = Permutation::default();
    perm.morton(&x);
    drop(x);
    // order[j] = the particle at place j; places is its inverse.
    let mut order: Vec<u32> = (0..n as u32).collect();
    perm.apply(&mut order);
    let mut place = vec![0u32; n];
    for (j, &i) in order.iter().enumerate() {
        place[i as usize] = j as u32;
    }
    place
}

struct Halo {
    max_fraction: f64,
    mean_fraction: f64,
    max_partners: usize,
}

fn halo(side: usize, place: &[u32], ranks: usize, offs: &[[i64; 3]]) -> Halo {
    let n = place.len();
    let rank_of = |i: usize| (place[i] as u64 * ranks as u64 / n as u64) as usize;
    let s = side as i64;
    // For each particle, the other ranks that need it: its ghosts, counted per rank.
    let per_rank = (0..n)
        .into_par_iter()
        .fold(
            || {
                (
                    vec![0u64; ranks],
                    vec![std::collections::BTreeSet::new(); ranks],
                )
            },
            |(mut ghosts, mut partners), i| {
                let own = rank_of(i);
                let (a, b, c) = (
                    (i % side) as i64,
                    ((i / side) % side) as i64,
                    (i / (side * side)) as i64,
                );
                let mut needed: [usize; 64] = [usize::MAX; 64];
                let mut k = 0;
                for o in offs {
                    let j = (a + o[0]).rem_euclid(s)
                        + (b + o[1]).rem_euclid(s) * s
                        + (c + o[2]).rem_euclid(s) * s * s;
                    let r = rank_of(j as usize);
                    if r != own && !needed[..k].contains(&r) && k < needed.len() {
                        needed[k] = r;
                        k += 1;
                    }
                }
                for &r in &needed[..k] {
                    ghosts[r] += 1;
                    partners[r].insert(own);
                }
                (ghosts, partners)
            },
        )
        .reduce(
            || {
                (
                    vec![0u64; ranks],
                    vec![std::collections::BTreeSet::new(); ranks],
                )
            },
            |(mut g, mut p), (g2, p2)| {
                for r in 0..ranks {
                    g[r] += g2[r];
                    p[r].extend(p2[r].iter().copied());
                }
                (g, p)
            },
        );
    let own = n as f64 / ranks as f64;
    let (ghosts, partners) = per_rank;
    Halo {
        max_fraction: *ghosts.iter().max().unwrap_or(&0) as f64 / own,
        mean_fraction: ghosts.iter().sum::<u64>() as f64 / n as f64,
        max_partners: partners.iter().map(|p| p.len()).max().unwrap_or(0),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let sides: Vec<usize> = args.iter().filter_map(|a| a.parse().ok()).collect();
    let ranks: Vec<usize> = args
        .iter()
        .find_map(|a| a.strip_prefix("p="))
        .map_or(RANKS.to_vec(), |list| {
            list.split(',').filter_map(|p| p.parse().ok()).collect()
        });
    let sides = if sides.is_empty() {
        vec![46, 100, 215]
    } else {
        sides
    };
    let offs = offsets();
    println!("| N | P | N/P | ghosts/own, mean | ghosts/own, max | partner ranks, max |");
    println!("|---|---|---|---|---|---|");
    for side in sides {
        let place = places(side);
        let n = place.len();
        for &ranks in &ranks {
            if ranks > n / 8 {
                continue;
            }
            let h = halo(side, &place, ranks, &offs);
            println!(
                "| {n} | {ranks} | {} | {:.4} | {:.4} | {} |",
                n / ranks,
                h.mean_fraction,
                h.max_fraction,
                h.max_partners
            );
        }
    }
}
