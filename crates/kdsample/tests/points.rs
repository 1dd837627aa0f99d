//! `kdsample::points`: k nearest, radius, pair and band-count answers equal a brute force's bit for bit
//! (the same reduced distances, ties to the lower index) in any dimension and metric, in periodic boxes
//! too, on grids full of ties, duplicates and points far from the origin.

use kdsample::points::{Metric, PointIndex};
use proptest::prelude::*;

fn brute_nearest(data: &[f64], dim: usize, q: &[f64], k: usize, m: Metric, upper: f64) -> Vec<(f64, u32)> {
    let ub = m.reduce(upper);
    let mut all: Vec<(f64, u32)> =
        data.chunks(dim).enumerate().map(|(i, p)| (m.reduced(q, p), i as u32)).filter(|(d, _)| *d < ub).collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    all.truncate(k);
    all.into_iter().map(|(d, i)| (m.distance(d), i)).collect()
}

fn brute_within(data: &[f64], dim: usize, q: &[f64], r: f64, m: Metric) -> Vec<u32> {
    let rr = m.reduce(r);
    data.chunks(dim).enumerate().filter(|(_, p)| m.reduced(q, p) <= rr).map(|(i, _)| i as u32).collect()
}

fn metric() -> impl Strategy<Value = Metric> {
    prop_oneof![Just(Metric::Manhattan), Just(Metric::Euclidean), Just(Metric::Chebyshev), Just(Metric::Minkowski(3.0))]
}

/// Points on a coarse grid (many equal distances), scaled and moved far from the origin.
fn case() -> impl Strategy<Value = (usize, Vec<f64>, Vec<Vec<f64>>, f64, f64)> {
    (1usize..6, 0usize..120, 1usize..8).prop_flat_map(|(dim, n, nq)| {
        (
            Just(dim),
            proptest::collection::vec(-4i32..5, n * dim),
            proptest::collection::vec(proptest::collection::vec(-5i32..6, dim), nq),
            prop_oneof![Just(1.0), Just(0.03), Just(1e-3)],
            prop_oneof![Just(0.0), Just(1e6), Just(-3.5e7)],
        )
            .prop_map(|(dim, grid, qs, scale, shift)| {
                let f = |v: i32| shift + v as f64 * scale;
                let qs = qs
                    .into_iter()
                    .map(|q| q.into_iter().map(|v| f(v) + scale * 0.25 * (v % 2) as f64).collect())
                    .collect();
                (dim, grid.into_iter().map(f).collect(), qs, scale, shift)
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn nearest_and_within_answer_as_brute_force((dim, data, qs, scale, _shift) in case(), m in metric(), k in 1usize..12, leafsize in 1usize..6, bound in prop_oneof![Just(f64::INFINITY), Just(1.5), Just(3.0)]) {
        let tree = PointIndex::build(&data, dim, leafsize).unwrap();
        prop_assert_eq!(tree.len(), data.len() / dim);
        let mut got = Vec::new();
        let mut ids = Vec::new();
        for q in &qs {
            tree.nearest(q, k, m, bound * scale, &mut got);
            prop_assert_eq!(&got, &brute_nearest(&data, dim, q, k, m, bound * scale));
            tree.within(q, bound.min(2.0) * scale, m, &mut ids);
            prop_assert_eq!(&ids, &brute_within(&data, dim, q, bound.min(2.0) * scale, m));
        }
    }
}

#[test]
fn points_far_from_the_origin_keep_their_float64_distances() {
    // Issue 41's case: float32 storage made these 0, 0, 0.0625.
    let data = [1e6, 0.0, 0.0, 1e6 + 0.03, 0.0, 0.0, 1e6 + 0.07, 0.0, 0.0];
    let tree = PointIndex::build(&data, 3, 16).unwrap();
    let mut got = Vec::new();
    tree.nearest(&[1e6 + 0.03, 0.0, 0.0], 3, Metric::Euclidean, f64::INFINITY, &mut got);
    let ids: Vec<u32> = got.iter().map(|g| g.1).collect();
    assert_eq!(ids, [1, 0, 2]);
    assert_eq!(got[0].0, 0.0);
    assert_eq!(got[1].0, (1e6f64 + 0.03) - 1e6);
    assert_eq!(got[2].0, ((1e6f64 + 0.07) - (1e6 + 0.03)).abs());
}

#[test]
fn bad_point_sets_are_refused_with_a_reason() {
    assert_eq!(
        PointIndex::build(&[1.0, 2.0, 3.0], 2, 8).unwrap_err().to_string(),
        "3 coordinates do not make points of 2 coordinates"
    );
    assert_eq!(
        PointIndex::build(&[1.0, f64::NAN], 1, 8).unwrap_err().to_string(),
        "point 1 has a non-finite coordinate"
    );
    assert!(PointIndex::build(&[1.0], 1, 0).is_err());
    let empty = PointIndex::build(&[], 4, 8).unwrap();
    let mut got = vec![(1.0, 1)];
    empty.nearest(&[0.0; 4], 3, Metric::Euclidean, f64::INFINITY, &mut got);
    assert!(got.is_empty() && empty.is_empty());
}

/// The reduced distance in a periodic box, the query first moved into it, as scipy does.
fn periodic_reduced(m: Metric, q: &[f64], p: &[f64], period: &[f64]) -> f64 {
    let qw: Vec<f64> = q.iter().zip(period).map(|(&x, &l)| if l > 0.0 { x - (x / l).floor() * l } else { x }).collect();
    m.reduced_periodic(&qw, p, period)
}

/// Points on a grid of a periodic box (some coordinates not periodic), queries anywhere around it.
fn periodic_case() -> impl Strategy<Value = (usize, Vec<f64>, Vec<f64>, Vec<Vec<f64>>)> {
    (1usize..5, 0usize..100, 1usize..6).prop_flat_map(|(dim, n, nq)| {
        (
            Just(dim),
            proptest::collection::vec(0i32..8, n * dim),
            proptest::collection::vec(prop_oneof![3 => Just(8.0), 1 => Just(0.0)], dim),
            proptest::collection::vec(proptest::collection::vec(-12i32..20, dim), nq),
        )
            .prop_map(|(dim, grid, period, qs)| {
                let data = grid.into_iter().map(|v| v as f64 * 0.75).collect();
                let period: Vec<f64> = period.into_iter().map(|l| l * 0.75).collect();
                let qs = qs.into_iter().map(|q| q.into_iter().map(|v| v as f64 * 0.375).collect()).collect();
                (dim, data, period, qs)
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn periodic_queries_answer_as_brute_force((dim, data, period, qs) in periodic_case(), m in metric(), k in 1usize..10, leafsize in 1usize..5) {
        let tree = PointIndex::build_periodic(&data, dim, leafsize, &period).unwrap();
        let mut got = Vec::new();
        let mut found = Vec::new();
        for q in &qs {
            let mut all: Vec<(f64, u32)> = data.chunks(dim).enumerate().map(|(i, p)| (periodic_reduced(m, q, p, &period), i as u32)).collect();
            all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let want: Vec<(f64, u32)> = all.iter().take(k).map(|&(d, i)| (m.distance(d), i)).collect();
            tree.nearest(q, k, m, f64::INFINITY, &mut got);
            prop_assert_eq!(&got, &want);
            let rr = m.reduce(1.6);
            let want: Vec<u32> = data.chunks(dim).enumerate().filter(|(_, p)| periodic_reduced(m, q, p, &period) <= rr).map(|(i, _)| i as u32).collect();
            tree.within_with(q, 1.6, m, 0.0, &mut found);
            prop_assert_eq!(found.iter().map(|f| f.0).collect::<Vec<_>>(), want.clone());
            prop_assert_eq!(tree.count_within(q, 1.6, m, 0.0), want.len());
        }
    }

    #[test]
    fn tree_against_tree_queries_answer_as_brute_force((dim, data, qs, scale, _shift) in case(), m in metric(), leafsize in 1usize..5, r in prop_oneof![Just(0.0), Just(1.0), Just(2.5)]) {
        let a = PointIndex::build(&data, dim, leafsize).unwrap();
        let other: Vec<f64> = qs.concat();
        let b = PointIndex::build(&other, dim, leafsize + 1).unwrap();
        let r = r * scale;
        let rr = m.reduce(r);
        let n_a = data.len() / dim;
        let n_b = other.len() / dim;
        let d = |i: usize, j: usize| m.reduced(&data[i * dim..(i + 1) * dim], &other[j * dim..(j + 1) * dim]);
        // query_ball_tree and sparse_distance_matrix
        let want: Vec<Vec<u32>> = (0..n_a).map(|i| (0..n_b).filter(|&j| d(i, j) <= rr).map(|j| j as u32).collect()).collect();
        prop_assert_eq!(a.ball_tree(&b, r, m, 0.0), want.clone());
        let triples: Vec<(u32, u32, f64)> = want.iter().enumerate().flat_map(|(i, v)| v.iter().map(move |&j| (i as u32, j, m.distance(d(i, j as usize))))).collect();
        prop_assert_eq!(a.distances_within(&b, r, m), triples);
        // query_pairs
        let dd = |i: usize, j: usize| m.reduced(&data[i * dim..(i + 1) * dim], &data[j * dim..(j + 1) * dim]);
        let want: Vec<(u32, u32)> = (0..n_a).flat_map(|i| (i + 1..n_a).filter(move |&j| dd(i, j) <= rr).map(move |j| (i as u32, j as u32))).collect();
        let mut got = a.pairs(r, m, 0.0);
        got.sort_unstable();
        prop_assert_eq!(got, want);
        // count_neighbors in bands, weighted
        let radii = [0.0, 0.5 * scale, r, 3.0 * scale];
        let mut radii = radii.to_vec();
        radii.sort_by(f64::total_cmp);
        let wa: Vec<f64> = (0..n_a).map(|i| 1.0 + (i % 3) as f64).collect();
        let wb: Vec<f64> = (0..n_b).map(|j| 0.5 + (j % 2) as f64).collect();
        let mut want = vec![0.0; radii.len()];
        for (i, wi) in wa.iter().enumerate() {
            for (j, wj) in wb.iter().enumerate() {
                let band = radii.iter().map(|&r| m.reduce(r)).position(|r| d(i, j) <= r);
                if let Some(band) = band {
                    want[band] += wi * wj;
                }
            }
        }
        prop_assert_eq!(a.count_bands(&b, &radii, m, Some(&wa), Some(&wb)), want);
        let unweighted: f64 = (0..n_a).map(|i| (0..n_b).filter(|&j| d(i, j) <= rr).count() as f64).sum();
        let got = a.count_bands(&b, &[r], m, None, None);
        prop_assert_eq!(got[0], unweighted);
    }
}

#[test]
fn splits_leave_every_left_point_below_every_right_one() {
    // Many equal values (scipy's test_kdtree_duplicated_inputs): the halves are 1s and 2s, three nodes.
    for dim in 1..8 {
        let mut data = vec![1.0; 1024 * dim];
        data[512 * dim..].iter_mut().for_each(|v| *v = 2.0);
        let tree = PointIndex::build(&data, dim, 1).unwrap();
        assert_eq!(tree.node_count(), 3, "{dim} coordinates");
    }
}

#[test]
fn points_outside_a_periodic_box_are_refused() {
    let data = [0.5, 10.0, 1.5, 11.0];
    assert!(PointIndex::build_periodic(&data, 2, 1, &[1.0, 1.0]).is_err());
    assert!(PointIndex::build_periodic(&data, 2, 1, &[0.0, 2.0]).is_err());
    assert!(PointIndex::build_periodic(&data, 2, 1, &[2.0, 0.0]).is_ok());
    assert_eq!(
        PointIndex::build_periodic(&[-0.5], 1, 1, &[1.0]).unwrap_err().to_string(),
        "point 0's coordinate 0 is outside the periodic box [0, boxsize)"
    );
}

#[test]
fn approximate_nearest_stay_within_their_factor() {
    let data: Vec<f64> = (0..3000).map(|i| ((i * 7919) % 1000) as f64 * 0.001 + (i % 7) as f64).collect();
    let tree = PointIndex::build(&data, 3, 4).unwrap();
    let (mut exact, mut approx) = (Vec::new(), Vec::new());
    let mut s = kdsample::points::Scratch::default();
    for q in data.chunks(3).step_by(37) {
        tree.nearest(q, 6, Metric::Euclidean, f64::INFINITY, &mut exact);
        tree.nearest_with(q, 6, Metric::Euclidean, f64::INFINITY, 0.5, &mut s, &mut approx);
        for (e, a) in exact.iter().zip(&approx) {
            assert!(a.0 <= e.0 * 1.5, "{a:?} against {e:?}");
        }
    }
}

#[test]
fn large_trees_split_on_samples_keep_sides_apart_and_answer_as_brute_force() {
    // 60,000 points (nodes above 16K split at a sample's median), a third of them on a coarse grid.
    let mut state = 7u64;
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let data: Vec<f64> =
        (0..60_000 * 3).map(|i| if i % 9 < 3 { (next() * 8.0).floor() } else { next() * 8.0 } + 1e6).collect();
    let tree = PointIndex::build(&data, 3, 16).unwrap();
    let (perm, sorted) = tree.leaf_order();
    assert_eq!(perm.len(), 60_000);
    let table: Vec<_> = tree.node_table().collect();
    for (n, &(axis, split, a, b, right)) in table.iter().enumerate() {
        let Some(axis) = axis else { continue };
        let (l, r) = (table[n + 1], table[right]);
        assert_eq!((l.2, l.3, r.2, r.3), (a, r.2, r.2, b), "children cover their parent's range");
        assert!((l.2..l.3).all(|j| sorted[j * 3 + axis] < split) && (r.2..r.3).all(|j| sorted[j * 3 + axis] >= split));
    }
    let mut got = Vec::new();
    for q in data.chunks(3).step_by(997) {
        let q: Vec<f64> = q.iter().map(|v| v + 0.01).collect();
        tree.nearest(&q, 5, Metric::Euclidean, f64::INFINITY, &mut got);
        assert_eq!(got, brute_nearest(&data, 3, &q, 5, Metric::Euclidean, f64::INFINITY));
    }
}
