//! Building from a sample: the sample's top decided, every primitive scattered through it
//! (`scatter`), its splits checked against the full set (`check`), the bottoms built (`guided`); and
//! the thesis's refill of a sample's tree (`refill`), with the older refine of its leaves (`refine`).

pub mod check;
pub mod guided;
pub mod refill;
pub mod refine;
pub(crate) mod scatter;

use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

/// Number of primitives a p% sample of `n` takes: ceil(p/100 * n), at least 1 and at most n.
pub fn sample_size(n: usize, percent: f64) -> usize {
    if percent >= 100.0 {
        return n;
    }
    let k = (percent * n as f64 / 100.0).ceil() as usize;
    k.clamp(n.min(1), n)
}

/// The sample's indices into `0..n`, ascending: the first `sample_size` of a seeded PCG shuffle (a partial
/// Fisher-Yates, which draws the same distribution); the identity at 100%, so p = 100 is the full build.
pub fn sample_indices(n: usize, percent: f64, seed: u64) -> Vec<u32> {
    let k = sample_size(n, percent);
    let mut idx: Vec<u32> = (0..n as u32).collect();
    if k == n {
        return idx;
    }
    let mut rng = Pcg64::seed_from_u64(seed);
    let (chosen, _) = idx.partial_shuffle(&mut rng, k);
    let mut out = chosen.to_vec();
    out.sort_unstable();
    out
}

/// `k` of `0..n`, ascending, one drawn uniformly from each of `k` equal blocks of indices (a seeded
/// PCG): the guided build's sample, drawn without the shuffle's array of all `n` indices.
pub fn stratified_indices(n: usize, k: usize, seed: u64) -> Vec<u32> {
    let k = k.clamp(n.min(1), n);
    if k == n {
        return (0..n as u32).collect();
    }
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..k)
        .map(|i| {
            let (a, b) = (i * n / k, (i + 1) * n / k);
            rng.random_range(a..b) as u32
        })
        .collect()
}
