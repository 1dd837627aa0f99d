//! `knn_prof`'s workload on `kdsample::points` (float64, any dimension):
//! `cargo run --release --example points_prof -- [N] [ROUNDS] [LEAFSIZE] [exact]`: N uniform points in
//! the unit cube and N uniform queries (default 1,000,000), the median of ROUNDS rounds (default 5) of
//! the build, k = 1 and k = 8 nearest and every point within 0.02 of 200,000 queries (all cores);
//! `exact` splits every node at its exact median instead of a sample's.

use std::time::Instant;

use kdsample::points::{Metric, PointIndex, Scratch};
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1_000_000);
    let rounds: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let leafsize: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(16);
    // `exact`: every split at the exact median (what the sampled splits of large nodes save).
    let exact = args.get(4).is_some_and(|s| s == "exact");
    let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
    // The same clouds as knn_prof's (its f32 draws, widened).
    let mut cloud = |n: usize| -> Vec<f64> {
        (0..n).flat_map(|_| [rng.random::<f32>(), rng.random::<f32>(), rng.random::<f32>()]).map(f64::from).collect()
    };
    let (points, queries) = (cloud(n), cloud(n));
    let mut times: [Vec<f64>; 4] = Default::default();
    let mut check = 0u64;
    for _ in 0..rounds {
        let t = Instant::now();
        let tree = if exact {
            PointIndex::build_exact_median(&points, 3, leafsize)
        } else {
            PointIndex::build(&points, 3, leafsize)
        }
        .expect("build");
        times[0].push(t.elapsed().as_secs_f64());
        for (slot, k) in [(1, 1), (2, 8)] {
            let t = Instant::now();
            let sum: u64 = queries
                .par_chunks(3 * 1024)
                .map_init(
                    || (Scratch::default(), Vec::new()),
                    |(scratch, out), chunk| {
                        chunk
                            .chunks(3)
                            .map(|q| {
                                tree.nearest_with(q, k, Metric::Euclidean, f64::INFINITY, 0.0, scratch, out);
                                out.iter().map(|&(_, i)| i as u64).sum::<u64>()
                            })
                            .sum::<u64>()
                    },
                )
                .sum();
            times[slot].push(t.elapsed().as_secs_f64());
            check = check.wrapping_add(sum);
        }
        let t = Instant::now();
        let found: usize = queries[..3 * n.min(200_000)]
            .par_chunks(3)
            .map_init(Vec::new, |out, q| {
                tree.within(q, 0.02, Metric::Euclidean, out);
                out.len()
            })
            .sum();
        times[3].push(t.elapsed().as_secs_f64());
        check = check.wrapping_add(found as u64);
    }
    let [b, k1, k8, ball] = times.map(median);
    println!(
        "{n} points, leafsize {leafsize}, {} splits, median of {rounds}: build {b:.3} s, k=1 {k1:.3} s, k=8 {k8:.3} s, ball(0.02) {ball:.3} s (check {check})",
        if exact { "exact median" } else { "sampled" }
    );
}
