//! Times a point tree's build and queries as `python/bench.py` does against scipy's cKDTree:
//! `cargo run --release --example knn_prof -- [N] [ROUNDS]` (N uniform points in the unit cube and N
//! uniform queries, default 1,000,000; the median of ROUNDS rounds, default 5): the build, k = 1 and
//! k = 8 nearest, and every point within 0.02 of 200,000 queries, on all cores.

use std::time::Instant;

use glam::Vec3;
use kdsample::neighbours::PointTree;
use kdsample::{BuildParams, Preset};
use rand::{RngExt, SeedableRng};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1_000_000);
    let rounds: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(0);
    let mut cloud =
        |n: usize| -> Vec<Vec3> { (0..n).map(|_| Vec3::new(rng.random(), rng.random(), rng.random())).collect() };
    let (points, queries) = (cloud(n), cloud(n));
    // Python's default for a point tree: `fast` without the empty-space bonus.
    let params = BuildParams { empty_bonus: 0.0, ..BuildParams::preset(Preset::Fast) };
    let mut times: [Vec<f64>; 4] = Default::default();
    let mut check = 0u64;
    for _ in 0..rounds {
        let t = Instant::now();
        let tree = PointTree::build(&points, &params, None).expect("build");
        times[0].push(t.elapsed().as_secs_f64());
        for (slot, k) in [(1, 1), (2, 8)] {
            let t = Instant::now();
            let (_, idx) = tree.query(&queries, k);
            times[slot].push(t.elapsed().as_secs_f64());
            check = check.wrapping_add(idx.iter().map(|&i| i as u64).sum::<u64>());
        }
        let t = Instant::now();
        let (splits, _) = tree.query_ball_point(&queries[..n.min(200_000)], 0.02);
        times[3].push(t.elapsed().as_secs_f64());
        check = check.wrapping_add(*splits.last().unwrap() as u64);
    }
    let [b, k1, k8, ball] = times.map(median);
    println!(
        "{n} points, median of {rounds}: build {b:.3} s, k=1 {k1:.3} s, k=8 {k8:.3} s, ball(0.02) {ball:.3} s (check {check})"
    );
}
