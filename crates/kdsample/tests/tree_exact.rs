//! Property tests: every tree, whatever its parameters, answers ray queries exactly as brute force
//! does, and its structure satisfies the builder's invariants.

use glam::Vec3;
use kdsample::geometry::{Aabb, Ray, clip_triangle_bounds};
use kdsample::kdtree::node::mark_empty_children;
use kdsample::kdtree::query::{BruteForce, brute_any_hit, brute_closest_hit};
use kdsample::kdtree::sampled::guided;
use kdsample::kdtree::stats::child_fractions;
use kdsample::kdtree::traverse::NoCounters;
use kdsample::kdtree::{
    BuildParams, BuilderKind, KdNode, KdTree, MaxDepth, NodePlace, Points, SortedAxes, SortedStop, TriangleAccel,
    Triangles, build_in_cell,
};
use kdsample::sample::{SampleSpec, TopRule, sampled_points, sampled_triangles};
use kdsample::verify::hits_agree;
use proptest::prelude::*;
use soups::{ray_for, soup, vec3};

mod soups;
use proptest::test_runner::TestCaseError;

fn params() -> impl Strategy<Value = BuildParams> {
    (0usize..2, 1u32..8, 0u32..40, 1u32..4, prop_oneof![Just(0.0f32), Just(0.5), Just(0.9)], builder()).prop_map(
        |(preset, leaf, depth, bad, eb, builder)| {
            let base = if preset == 0 { BuildParams::pbrt() } else { BuildParams::thesis() };
            BuildParams {
                leaf_size: leaf,
                max_depth: if depth == 0 { base.max_depth } else { MaxDepth::Fixed(depth) },
                max_bad_refines: bad,
                empty_bonus: eb,
                builder,
                ..base
            }
        },
    )
}

/// The exact builder, the binned one with a threshold small enough that soups of a few dozen
/// triangles are binned for several levels (and few bins, so that bin boundaries meet grid planes),
/// the pruned one, the guided one with top leaves of a few primitives (so soups of a few dozen are
/// scattered through a sampled top, down to a sample of one), or the thesis's sorted builder in any
/// of its readings.
fn builder() -> impl Strategy<Value = BuilderKind> {
    prop_oneof![
        Just(BuilderKind::Exact),
        (1u32..16, 1u32..8).prop_map(|(leaf, samples)| BuilderKind::Guided { leaf: leaf.max(samples), samples }),
        (2u32..9, 0u32..24).prop_map(|(bins, threshold)| BuilderKind::Binned { bins, threshold }),
        (2u32..9).prop_map(|bins| BuilderKind::Pruned { bins }),
        (any::<bool>(), any::<bool>()).prop_map(|(all, cheaper)| BuilderKind::Sorted {
            axes: if all { SortedAxes::All } else { SortedAxes::Longest },
            stop: if cheaper { SortedStop::Cheaper } else { SortedStop::Inside },
        }),
    ]
}

/// `tris` with every triangle repeated `copies` times and, for `flat` < 3, all of them moved into the
/// plane `flat` = 0.5; triangles that became degenerate dropped.
fn flat_duplicated(tris: &[[Vec3; 3]], flat: usize, copies: usize) -> Vec<[Vec3; 3]> {
    let mut tris: Vec<[Vec3; 3]> = tris.iter().flat_map(|t| std::iter::repeat_n(*t, copies)).collect();
    if flat < 3 {
        tris.iter_mut().for_each(|t| t.iter_mut().for_each(|v| v[flat] = 0.5));
    }
    tris.retain(|t| !kdsample::geometry::is_degenerate(t[0], t[1], t[2]));
    tris
}

/// Whether `a` and `b` have the same inner nodes and leaves whose triangles differ only by ones that do
/// not reach into the leaf's cell (none of the triangle lies deeper than a rounding margin inside it).
fn same_up_to_touching(a: &KdTree, b: &KdTree, tris: &[[Vec3; 3]]) -> Result<(), TestCaseError> {
    prop_assert_eq!(a.nodes().len(), b.nodes().len(), "node counts");
    let leaf = |t: &KdTree, n: &kdsample::kdtree::KdNode| -> Vec<u32> {
        let o = n.prim_offset() as usize;
        let mut v = t.prim_indices()[o..o + n.prim_count() as usize].to_vec();
        v.sort_unstable();
        v
    };
    let mut stack = vec![(0usize, a.bounds())];
    while let Some((i, cell)) = stack.pop() {
        let (x, y) = (a.nodes()[i], b.nodes()[i]);
        prop_assert_eq!(x.is_leaf(), y.is_leaf(), "node {}", i);
        if !x.is_leaf() {
            // The empty-child marks follow the leaves, which may differ as above.
            let plane = |n: kdsample::kdtree::KdNode| (n.axis(), n.split(), n.above_child(), n.planar_below());
            prop_assert_eq!(plane(x), plane(y), "inner node {}", i);
            let (lo, hi) = cell.split(x.axis(), x.split());
            stack.extend([(i + 1, lo), (x.above_child() as usize, hi)]);
            continue;
        }
        let (la, lb) = (leaf(a, &x), leaf(b, &y));
        let margin = (cell.lo.abs().max(cell.hi.abs())) * 1e-5;
        let inner = kdsample::Aabb::new(cell.lo + margin, cell.hi - margin);
        for &t in la.iter().filter(|t| !lb.contains(t)).chain(lb.iter().filter(|t| !la.contains(t))) {
            let reaches = kdsample::geometry::clip_triangle_bounds(&tris[t as usize], &inner).is_some();
            prop_assert!(!reaches, "leaf {} of cell {:?}: triangle {} reaches inside, in one tree only", i, cell, t);
        }
    }
    Ok(())
}

/// Whether two trees have the same nodes, leaves and primitive lists.
fn same_tree(a: &KdTree, b: &KdTree) -> Result<(), TestCaseError> {
    prop_assert_eq!(a.nodes().len(), b.nodes().len(), "node counts");
    for (i, (x, y)) in a.nodes().iter().zip(b.nodes()).enumerate() {
        prop_assert_eq!(x, y, "node {}", i);
    }
    prop_assert_eq!(a.prim_indices(), b.prim_indices());
    Ok(())
}

proptest! {
    // PROPTEST_CASES raises the count for a long run.
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(96)
    ))]

    #[test]
    fn tree_hits_equal_brute_force_hits(
        tris in soup(60),
        p in params(),
        rays in prop::collection::vec((0u8..6, 0usize..1000, 0usize..3, vec3(), vec3(),
            prop_oneof![Just(f32::INFINITY), 0.0f32..3.0]), 1..40),
    ) {
        let accel = TriangleAccel::new(KdTree::build(&Triangles(&tris), &p), &tris);
        let packed = BruteForce::new(&tris);
        let mut all = Vec::new();
        for (kind, i, j, o, d, t_max) in rays {
            let ray = ray_for(&tris, kind, i, j, o * 2.0, d, t_max);
            let a = accel.closest_hit(&ray, &mut NoCounters);
            let b = brute_closest_hit(&tris, &ray);
            prop_assert_eq!(packed.closest_hit(&ray), b, "packed brute force differs from scalar");
            prop_assert_eq!(packed.any_hit(&ray), brute_any_hit(&tris, &ray));
            prop_assert_eq!(packed.any_hit(&ray), b.is_some(), "brute any hit is its closest hit's existence");
            all.push((ray, b));
            prop_assert!(hits_agree(a, b), "closest: tree {:?} brute {:?} ray {:?}", a, b, ray);
            prop_assert_eq!(accel.any_hit(&ray, &mut NoCounters), brute_any_hit(&tris, &ray), "any: ray {:?}", ray);
        }
        // Blocked brute force (verify's): the same answers for every block size.
        let (rays, want): (Vec<_>, Vec<_>) = all.into_iter().unzip();
        for block in [1, 2, 3, 2048] {
            prop_assert_eq!(&packed.closest_hits_in_blocks(&rays, block), &want, "block {}", block);
        }
    }

    #[test]
    fn binned_and_guided_trees_of_flat_duplicated_soups_hit_as_brute_force_does(
        tris in soup(40),
        flat in 0usize..4,
        copies in 1usize..4,
        p in params(),
        builder in prop_oneof![
            (2u32..6).prop_map(|bins| BuilderKind::Binned { bins, threshold: 0 }),
            (1u32..12, 1u32..6).prop_map(|(leaf, samples)| BuilderKind::Guided { leaf: leaf.max(samples), samples }),
        ],
        rays in prop::collection::vec((0u8..6, 0usize..1000, 0usize..3, vec3(), vec3()), 1..30),
    ) {
        // Zero-extent cells, planar boxes on the split planes, and identical boxes; for the guided
        // builder, scattered through a sampled top (down to a sample of one).
        let tris = flat_duplicated(&tris, flat, copies);
        prop_assume!(!tris.is_empty());
        let p = BuildParams { builder, ..p };
        let tree = KdTree::build(&Triangles(&tris), &p);
        check_leaf_membership(&tree, &tris)?;
        let accel = TriangleAccel::new(tree, &tris);
        for (kind, i, j, o, d) in rays {
            let ray = ray_for(&tris, kind, i, j, o * 2.0, d, f32::INFINITY);
            let got = accel.closest_hit(&ray, &mut NoCounters);
            let want = brute_closest_hit(&tris, &ray);
            prop_assert!(hits_agree(got, want), "{:?}: {:?} vs {:?}", ray, got, want);
            prop_assert_eq!(accel.any_hit(&ray, &mut NoCounters), want.is_some());
        }
    }

    #[test]
    fn pruned_builder_and_binned_bottom_build_the_exact_builders_tree(
        tris in soup(60),
        flat in 0usize..5,
        copies in 1usize..3,
        p in params(),
        bins in 2u32..9,
    ) {
        // Some soups flat or duplicated, as in the binned test.
        let tris = flat_duplicated(&tris, flat, copies);
        prop_assume!(!tris.is_empty());
        let exact = KdTree::build(&Triangles(&tris), &BuildParams { builder: BuilderKind::Exact, ..p });
        for builder in [BuilderKind::Pruned { bins }, BuilderKind::Binned { bins, threshold: u32::MAX }] {
            let other = KdTree::build(&Triangles(&tris), &BuildParams { builder, ..p });
            same_tree(&exact, &other)?;
        }
    }

    #[test]
    fn pruned_builder_builds_the_exact_builders_point_tree(
        pts in prop::collection::vec(vec3(), 1..80),
        p in params(),
        bins in 2u32..9,
    ) {
        let exact = KdTree::build(&Points(&pts), &BuildParams { builder: BuilderKind::Exact, ..p });
        let pruned = KdTree::build(&Points(&pts), &BuildParams { builder: BuilderKind::Pruned { bins }, ..p });
        same_tree(&exact, &pruned)?;
    }

    #[test]
    fn node_counts_and_references_are_consistent(tris in soup(60), p in params()) {
        let tree = KdTree::build(&Triangles(&tris), &p);
        let s = tree.stats(tris.len(), 0);
        prop_assert_eq!(s.nodes, s.inner_nodes + s.leaves);
        prop_assert_eq!(s.leaves, s.inner_nodes + 1);
        prop_assert_eq!(s.prim_refs, tree.prim_indices().len());
        prop_assert!(s.max_depth <= tree.max_depth_limit());
        // Every primitive is referenced at least once, and every index is in range.
        let mut seen = vec![false; tris.len()];
        for &i in tree.prim_indices() { seen[i as usize] = true; }
        prop_assert!(seen.iter().all(|&x| x));
    }

    #[test]
    fn every_triangle_is_in_every_leaf_whose_interior_it_enters(tris in soup(60), p in params()) {
        let tree = KdTree::build(&Triangles(&tris), &p);
        check_leaf_membership(&tree, &tris)?;
    }

    #[test]
    fn guided_trees_from_any_sample_hit_as_brute_force_does(
        tris in soup(60),
        p in params(),
        picks in prop::collection::vec(0usize..1000, 1..8),
        levels in 0u32..6,
        rays in prop::collection::vec((0u8..6, 0usize..1000, 0usize..3, vec3(), vec3()), 1..30),
    ) {
        // A top from an arbitrary sample (one primitive, duplicates, a corner of the scene), cut at any
        // depth: whatever it decides, the scatter and the check keep the tree exact.
        let mut sample: Vec<u32> = picks.iter().map(|&i| (i % tris.len()) as u32).collect();
        sample.sort_unstable();
        let p = BuildParams { builder: BuilderKind::PRUNED, ..p };
        let top = BuildParams { leaf_size: 1, ..p };
        let max_depth = p.max_depth_for(tris.len());
        let t0 = std::time::Instant::now();
        let (built, _, _) = guided::build_from_sample(&Triangles(&tris), &p, max_depth, &sample, &top, levels, t0);
        let tree = KdTree::from_parts(built.nodes, built.prim_indices, built.bounds, p, max_depth, 0.0).unwrap();
        check_leaf_membership(&tree, &tris)?;
        let accel = TriangleAccel::new(tree, &tris);
        for (kind, i, j, o, d) in rays {
            let ray = ray_for(&tris, kind, i, j, o * 2.0, d, f32::INFINITY);
            let (got, want) = (accel.closest_hit(&ray, &mut NoCounters), brute_closest_hit(&tris, &ray));
            prop_assert!(hits_agree(got, want), "{:?}: {:?} vs {:?}", ray, got, want);
            prop_assert_eq!(accel.any_hit(&ray, &mut NoCounters), brute_any_hit(&tris, &ray));
        }
    }

    #[test]
    fn refined_sampled_tree_hits_equal_brute_force_hits(
        tris in soup(60),
        p in params(),
        (percent, seed, top) in sample_strategy(),
        rays in prop::collection::vec((0u8..6, 0usize..1000, 0usize..3, vec3(), vec3(),
            prop_oneof![Just(f32::INFINITY), 0.0f32..3.0]), 1..40),
    ) {
        let spec = SampleSpec { top, ..SampleSpec::new(percent, seed).refined() };
        let b = sampled_triangles(&tris, &p, &spec).unwrap();
        prop_assert_eq!(b.info.refine, true);
        let accel = TriangleAccel::new(b.tree, &tris);
        for (kind, i, j, o, d, t_max) in rays {
            let ray = ray_for(&tris, kind, i, j, o * 2.0, d, t_max);
            let (a, want) = (accel.closest_hit(&ray, &mut NoCounters), brute_closest_hit(&tris, &ray));
            prop_assert!(hits_agree(a, want), "closest: tree {:?} brute {:?} ray {:?} at {}%", a, want, ray, percent);
            prop_assert_eq!(accel.any_hit(&ray, &mut NoCounters), brute_any_hit(&tris, &ray), "any: ray {:?}", ray);
        }
    }

    #[test]
    fn refined_trees_keep_the_builder_invariants(tris in soup(60), p in params(), (percent, seed, top) in sample_strategy()) {
        let spec = SampleSpec { top, ..SampleSpec::new(percent, seed).refined() };
        let b = sampled_triangles(&tris, &p, &spec).unwrap();
        let (tree, s) = (&b.tree, &b.stats);
        prop_assert_eq!(s.nodes, s.inner_nodes + s.leaves);
        prop_assert_eq!(s.leaves, s.inner_nodes + 1);
        prop_assert_eq!(s.prim_refs, tree.prim_indices().len());
        prop_assert!(s.max_depth <= tree.max_depth_limit());
        prop_assert_eq!(tree.max_depth_limit(), p.max_depth_for(tris.len()));
        check_leaf_membership(tree, &tris)?;
        // Empty-child bits agree with the leaves (refine splices subtrees, then marks them).
        for (i, n) in tree.nodes().iter().enumerate().filter(|(_, n)| !n.is_leaf()) {
            let empty = |k: usize| tree.nodes()[k].is_leaf() && tree.nodes()[k].prim_count() == 0;
            prop_assert_eq!(n.below_empty(), empty(i + 1));
            prop_assert_eq!(n.above_empty(), empty(n.above_child() as usize));
        }
    }

    #[test]
    fn refining_a_leaf_equals_building_its_primitives_alone_in_its_cell(
        tris in soup(60),
        p in params(),
        levels in 0u32..6,
        take in 1usize..4,
    ) {
        // A top built on every `take`-th triangle, cut at `levels`, refilled with all of them.
        let subset: Vec<[Vec3; 3]> = tris.iter().step_by(take).copied().collect();
        let mut top = KdTree::build_with_max_depth(&Triangles(&subset), &p, levels);
        let filled = top.refill_tightening(&Triangles(&tris));
        let max_depth = p.max_depth_for(tris.len());
        let places = top.refine_places(&p, &filled.counts, max_depth);
        let whole: Vec<usize> = places.iter().filter(|r| r.whole).map(|r| r.place.node).collect();
        let mut refined = top.clone();
        refined.refine(&Triangles(&tris), &p, max_depth, &filled);
        // Walk both trees together: each top node sits where its subtree starts in the refined tree
        // (down to the nodes built whole, whose sampled subtrees are gone).
        let mut at = vec![0usize; top.nodes().len()];
        let mut stack = vec![(0usize, 0usize)];
        while let Some((t, r)) = stack.pop() {
            at[t] = r;
            let n = top.nodes()[t];
            if !n.is_leaf() && !whole.contains(&t) {
                stack.push((t + 1, r + 1));
                stack.push((n.above_child() as usize, refined.nodes()[r].above_child() as usize));
            }
        }
        for rp in places {
            let l = rp.place;
            // A leaf's primitives with their boxes as the refill clipped them (at the last split that
            // straddled them, as the builder clips), each inside the cell; a node built whole: its
            // leaves' distinct primitives clipped to its cell.
            let items: Vec<(u32, Aabb)> = if rp.whole {
                top.subtree_items(&Triangles(&tris), l.node, &l.cell)
            } else {
                top.leaf_items(&filled.boxes, &l)
            };
            for &(_, b) in &items {
                prop_assert!(b.lo.cmpge(l.cell.lo).all() && b.hi.cmple(l.cell.hi).all(), "{:?} outside {:?}", b, l.cell);
            }
            let place = NodePlace { depth: l.depth, max_depth, bad_refines: l.bad_refines };
            let mut sub = build_in_cell(&Triangles(&tris), &p, l.cell, &items, place);
            mark_empty_children(&mut sub.nodes);
            let r = at[l.node];
            let base = refined.nodes()[r..].iter().find(|n| n.is_leaf()).map(|n| n.prim_offset()).unwrap();
            let want: Vec<KdNode> = sub.nodes.iter().map(|n| n.shifted(r as u32, base)).collect();
            prop_assert_eq!(&refined.nodes()[r..r + want.len()], &want[..], "node {} at depth {}", l.node, l.depth);
            let refs = sub.prim_indices.len();
            prop_assert_eq!(&refined.prim_indices()[base as usize..base as usize + refs], &sub.prim_indices[..]);
        }
    }

    #[test]
    fn refining_a_cut_full_build_reproduces_it(tris in soup(60), p in params(), levels in 0u32..6) {
        let p = BuildParams { builder: BuilderKind::Exact, ..p };
        // The builder's own top has no split it would refuse, so nothing is built whole and the
        // refined tree is the full build. Exact builder only: a binned split whose bin counts were off
        // by a rounding at the boundary can leave an empty child, which the refill moves to the extreme.
        let max_depth = p.max_depth_for(tris.len());
        let full = KdTree::build_with_max_depth(&Triangles(&tris), &p, max_depth);
        let mut top = KdTree::build_with_max_depth(&Triangles(&tris), &p, levels.min(max_depth));
        let filled = top.refill_tightening(&Triangles(&tris));
        prop_assert!(top.refine_places(&p, &filled.counts, max_depth).iter().all(|r| !r.whole));
        top.refine(&Triangles(&tris), &p, max_depth, &filled);
        prop_assert_eq!(top.nodes(), full.nodes());
        prop_assert_eq!(top.prim_indices(), full.prim_indices());
    }

    #[test]
    fn refined_point_trees_hold_every_point_in_exactly_one_leaf(
        pts in prop::collection::hash_set((-4i32..=4, -4i32..=4, -4i32..=4), 1..200),
        leaf in 1u32..40,
        (percent, seed, top) in sample_strategy(),
        builder in builder(),
    ) {
        let pts: Vec<Vec3> = pts.into_iter().map(|(x, y, z)| Vec3::new(x as f32, y as f32, z as f32)).collect();
        let params = BuildParams { leaf_size: leaf, builder, ..BuildParams::thesis() };
        let spec = SampleSpec { top, ..SampleSpec::new(percent, seed).refined() };
        let b = sampled_points(&pts, &params, &spec).unwrap();
        prop_assert_eq!(kdsample::verify::verify_points(&b.tree, &pts), Vec::<usize>::new());
        prop_assert_eq!(b.stats.prim_refs, pts.len());
    }

    #[test]
    fn sah_cost_equals_area_weighted_sum_over_nodes(tris in soup(60), p in params()) {
        let tree = KdTree::build(&Triangles(&tris), &p);
        let s = tree.stats(tris.len(), 0);
        // Closed form: C = sum over inner nodes of trav * P(node) + over leaves of isect * n * P(leaf),
        // P = product of the child fractions on the path (SA_node / SA_root when areas are positive).
        let mut total = 0.0f64;
        let mut stack = vec![(0usize, tree.bounds(), 1.0f64)];
        while let Some((i, cell, prob)) = stack.pop() {
            let n = tree.nodes()[i];
            if n.is_leaf() {
                total += prob * p.isect_cost as f64 * n.prim_count() as f64;
            } else {
                total += prob * p.trav_cost as f64;
                let (b, a) = cell.split(n.axis(), n.split());
                let (pb, pa) = child_fractions(&cell, &b, &a, n.axis());
                stack.push((i + 1, b, prob * pb));
                stack.push((n.above_child() as usize, a, prob * pa));
            }
        }
        prop_assert!((total - s.sah_cost).abs() <= 1e-9 * s.sah_cost.abs().max(1.0), "{} vs {}", total, s.sah_cost);
    }

    #[test]
    fn refilling_with_the_build_primitives_reproduces_the_leaves(tris in soup(60), p in params()) {
        let tree = KdTree::build(&Triangles(&tris), &p);
        let mut refilled = tree.clone();
        refilled.refill(&Triangles(&tris));
        if !matches!(p.builder, BuilderKind::Guided { .. }) {
            prop_assert_eq!(&refilled.nodes(), &tree.nodes());
            prop_assert_eq!(&refilled.prim_indices(), &tree.prim_indices());
        } else {
            // The guided build routes the items below a moved empty-space cut in the larger cell it
            // counted them in; clipping a triangle to it can round its box an ulp from the moved cell's,
            // so a leaf may gain or lose a triangle that only touches its cell. Every other placement
            // is the refill's, and the split planes are the same.
            same_up_to_touching(&tree, &refilled, &tris)?;
        }
    }

    #[test]
    fn every_point_lies_in_exactly_one_leaf_that_holds_it(
        pts in prop::collection::hash_set((-4i32..=4, -4i32..=4, -4i32..=4), 1..200),
        leaf in 1u32..40,
        builder in builder(),
    ) {
        let pts: Vec<Vec3> = pts.into_iter().map(|(x, y, z)| Vec3::new(x as f32, y as f32, z as f32)).collect();
        let tree = KdTree::build(&Points(&pts), &BuildParams { leaf_size: leaf, builder, ..BuildParams::thesis() });
        prop_assert_eq!(kdsample::verify::verify_points(&tree, &pts), Vec::<usize>::new());
        let mut refilled = tree.clone();
        refilled.refill(&Points(&pts));
        prop_assert_eq!(&refilled.prim_indices(), &tree.prim_indices());
    }
}

/// A sampled build's percent, seed and top rule.
fn sample_strategy() -> impl Strategy<Value = (f64, u64, TopRule)> {
    let top = prop_oneof![
        Just(TopRule::DEFAULT),
        Just(TopRule::Sample),
        (0u32..8).prop_map(TopRule::Levels),
        (1u32..64, 1u32..16).prop_map(|(leaf_full, min_sample)| TopRule::Expected { leaf_full, min_sample }),
    ];
    (prop_oneof![Just(100.0), 1.0f64..100.0], 0u64..1000, top)
}

/// Every triangle is in every leaf whose interior (shrunk by a relative margin: touching the boundary
/// does not oblige a leaf) it meets.
fn check_leaf_membership(tree: &KdTree, tris: &[[Vec3; 3]]) -> Result<(), TestCaseError> {
    for (node, cell) in tree.leaf_cells() {
        let e = cell.extent();
        if e.min_element() <= 0.0 {
            continue;
        }
        let m = e * 1e-4;
        let next_up = |v: Vec3| Vec3::from_array(v.to_array().map(f32::next_up));
        let next_down = |v: Vec3| Vec3::from_array(v.to_array().map(f32::next_down));
        let interior = Aabb::new((cell.lo + m).max(next_up(cell.lo)), (cell.hi - m).min(next_down(cell.hi)));
        if interior.is_empty() {
            continue;
        }
        let prims = tree.leaf_prims(&tree.nodes()[node]);
        for (i, t) in tris.iter().enumerate() {
            if clip_triangle_bounds(t, &interior).is_some() && triangle_meets_box(t, &interior) {
                prop_assert!(prims.contains(&(i as u32)), "triangle {} missing from leaf {} {:?}", i, node, cell);
            }
        }
    }
    Ok(())
}

/// Exact-enough triangle/box overlap by the separating axis theorem (Akenine-Moller), in f64.
fn triangle_meets_box(t: &[Vec3; 3], b: &Aabb) -> bool {
    let c = b.center().as_dvec3();
    let h = (b.extent() * 0.5).as_dvec3();
    let v = [t[0].as_dvec3() - c, t[1].as_dvec3() - c, t[2].as_dvec3() - c];
    let e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    let axes = [glam::DVec3::X, glam::DVec3::Y, glam::DVec3::Z];
    let separated = |a: glam::DVec3| {
        if a.length_squared() == 0.0 {
            return false;
        }
        let p: Vec<f64> = v.iter().map(|x| x.dot(a)).collect();
        let r = h.x * a.x.abs() + h.y * a.y.abs() + h.z * a.z.abs();
        p.iter().cloned().fold(f64::INFINITY, f64::min) > r || p.iter().cloned().fold(f64::NEG_INFINITY, f64::max) < -r
    };
    for a in axes {
        if separated(a) {
            return false;
        }
    }
    if separated(e[0].cross(e[1])) {
        return false;
    }
    for ax in axes {
        for ed in e {
            if separated(ax.cross(ed)) {
                return false;
            }
        }
    }
    true
}

#[test]
fn point_verification_flags_a_point_moved_to_the_wrong_leaf() {
    let pts: Vec<Vec3> = (0..64).map(|i| Vec3::new((i % 4) as f32, ((i / 4) % 4) as f32, (i / 16) as f32)).collect();
    let tree = KdTree::build(&Points(&pts), &BuildParams { leaf_size: 2, ..BuildParams::thesis() });
    assert!(kdsample::verify::verify_points(&tree, &pts).is_empty());
    // Swap the first and last references: the two points now sit in leaves whose cells miss them.
    let mut idx = tree.prim_indices().to_vec();
    let n = idx.len();
    idx.swap(0, n - 1);
    let (nodes, b, p, d) = (tree.nodes().to_vec(), tree.bounds(), *tree.params(), tree.max_depth_limit());
    let tree = KdTree::from_parts(nodes, idx, b, p, d, 0.0).unwrap();
    let bad = kdsample::verify::verify_points(&tree, &pts);
    assert_eq!(bad.len(), 2, "{bad:?}");
}

#[test]
fn verification_against_shared_brute_answers_checks_every_query_and_flags_a_wrong_answer() {
    let tris = clustered_soup(3000, 11);
    let bounds = Aabb::from_points(tris.iter().flatten());
    let rays = kdsample::verify::make_rays(&tris, &bounds, 1500, 3);
    let answers = kdsample::verify::brute_answers(&tris, &rays);
    let accel = TriangleAccel::new(KdTree::build(&Triangles(&tris), &BuildParams::pbrt()), &tris);
    assert!(kdsample::verify::verify_against(&accel, &bounds, &rays, &answers).is_empty());
    assert!(kdsample::verify::verify(&accel, &tris, &rays).is_empty());
    // A hit taken away from the answers: closest, any, the packet's any hit and (for a ray from a
    // surface) both started queries disagree with it, all at that ray's index (the packet's closest
    // hit is checked against the single walk's, which still agrees).
    let i = answers.iter().position(|a| a.is_some()).expect("some ray hits");
    let mut wrong = answers.clone();
    wrong[i] = None;
    let bad = kdsample::verify::verify_against(&accel, &bounds, &rays, &wrong);
    assert!(bad.len() >= 3 && bad.iter().all(|m| m.index == i), "{bad:?}");
    let queries: Vec<&str> = bad.iter().map(|m| m.query).collect();
    for q in ["closest", "any", "any_packet"] {
        assert!(queries.contains(&q), "{q} not checked: {queries:?}");
    }
}

/// `n` small triangles in clusters on a grid (shared coordinates, many ties), seeded; the box is
/// about 37 x 14.5 x 2.
fn clustered_soup(n: usize, seed: u64) -> Vec<[Vec3; 3]> {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let c = Vec3::new((i % 37) as f32, ((i / 37) % 29) as f32 * 0.5, rng.random_range(0..8) as f32 * 0.25);
            let mut j =
                || Vec3::new(rng.random_range(0.0..0.3), rng.random_range(0.0..0.3), rng.random_range(0.0..0.3));
            [c, c + j(), c + j() + Vec3::X * 0.1]
        })
        .filter(|t| !kdsample::geometry::is_degenerate(t[0], t[1], t[2]))
        .collect()
}

/// Above 32K primitives the pruned builder decides the upper levels breadth-first with parallel
/// passes: the tree is still the exact builder's.
#[test]
fn pruned_builder_builds_the_exact_builders_tree_from_parallel_upper_levels() {
    let tris = clustered_soup(80_000, 7);
    for preset in [BuildParams::fast(), BuildParams::pbrt()] {
        let exact = KdTree::build(&Triangles(&tris), &BuildParams { builder: BuilderKind::Exact, ..preset });
        let pruned = KdTree::build(&Triangles(&tris), &BuildParams { builder: BuilderKind::PRUNED, ..preset });
        same_tree(&exact, &pruned).unwrap();
    }
}

/// The builder's own splits pass refine's check against the full set's binned best (an upper bound
/// on the optimum they reach), so a cut full build refines back to itself with nothing rebuilt whole.
#[test]
fn the_builders_own_splits_pass_the_refine_trust_check() {
    let tris = clustered_soup(20_000, 3);
    for p in [BuildParams::fast(), BuildParams::pbrt()] {
        let max_depth = p.max_depth_for(tris.len());
        let full = KdTree::build(&Triangles(&tris), &p);
        let mut top = KdTree::build_with_max_depth(&Triangles(&tris), &p, 5);
        let before = top.nodes().to_vec();
        let filled = top.refill_for_refine(&Triangles(&tris), max_depth);
        let checked = top.nodes().iter().enumerate().filter(|(i, n)| !n.is_leaf() && filled.counts[*i] >= 1024).count();
        assert!(checked >= 10, "{checked} nodes checked");
        let shape =
            |n: &[KdNode]| n.iter().map(|n| (n.is_leaf(), n.is_leaf() || n.above_child() > 0)).collect::<Vec<_>>();
        assert_eq!(shape(top.nodes()), shape(&before), "the builder's own split failed the check");
        top.refine(&Triangles(&tris), &p, max_depth, &filled);
        same_tree(&top, &full).unwrap();
    }
}

/// A top built on a biased sample (one end of the scene) splits where the full set would not: the
/// refill's check finds those splits and refining rebuilds them whole, so the tree's SAH stays near the
/// full build's; without the check it does not.
#[test]
fn sampled_splits_the_full_set_refutes_are_rebuilt_whole() {
    let tris = clustered_soup(20_000, 5);
    let p = BuildParams::pbrt();
    let n = tris.len();
    let max_depth = p.max_depth_for(n);
    let full = KdTree::build(&Triangles(&tris), &p).stats(n, 0).sah_cost;
    let biased: Vec<[Vec3; 3]> = tris.iter().filter(|t| t[0].x < 5.0).copied().collect();
    let top = KdTree::build_with_max_depth(&Triangles(&biased), &p, 4);
    let (mut refined, mut unchecked) = (top.clone(), top.clone());
    let filled = refined.refill_for_refine(&Triangles(&tris), max_depth);
    assert!(refined.nodes().len() < top.nodes().len(), "no split refuted");
    check_leaf_membership(&refined, &tris).unwrap();
    refined.refine(&Triangles(&tris), &p, max_depth, &filled);
    let checked_sah = refined.stats(n, 0).sah_cost;
    let blind = unchecked.refill_tightening(&Triangles(&tris));
    unchecked.refine(&Triangles(&tris), &p, max_depth, &blind);
    let blind_sah = unchecked.stats(n, 0).sah_cost;
    assert!(checked_sah <= 1.05 * full, "checked: SAH {checked_sah} against the full build's {full}");
    assert!(blind_sah > 1.05 * full, "unchecked: SAH {blind_sah} against {full}: the case tests nothing");
    check_leaf_membership(&refined, &tris).unwrap();
    let accel = TriangleAccel::new(refined, &tris);
    for (i, t) in tris.iter().enumerate().step_by(40) {
        let o = Vec3::new(-3.0 + (i % 7) as f32, 20.0, 5.0 - (i % 5) as f32);
        let ray = Ray::new(o, (t[0] + t[1] + t[2]) / 3.0 - o);
        assert!(hits_agree(accel.closest_hit(&ray, &mut NoCounters), brute_closest_hit(&tris, &ray)), "{ray:?}");
    }
}

/// Sampled refined trees over soups large enough for the refill's check (nodes of 1,024+ primitives),
/// so that nodes are cut and rebuilt: rays of every kind (along edges, through vertices, axis-parallel,
/// grazing, from inside) hit as brute force does, and every triangle is in every leaf it enters.
#[test]
fn refined_trees_with_checked_splits_hit_as_brute_force_does() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
    for case in 0..6u64 {
        let tris = clustered_soup(3000 + 500 * case as usize, 20 + case);
        let p = [BuildParams::pbrt(), BuildParams::fast(), BuildParams::thesis()][case as usize % 3];
        let p = BuildParams { builder: [BuilderKind::Exact, BuilderKind::PRUNED][case as usize % 2], ..p };
        let percent = [1.0, 5.0, 20.0][case as usize % 3];
        let spec = SampleSpec::new(percent, case + 1).refined();
        let b = sampled_triangles(&tris, &p, &spec).unwrap();
        check_leaf_membership(&b.tree, &tris).unwrap();
        let accel = TriangleAccel::new(b.tree, &tris);
        fn v(rng: &mut rand_pcg::Pcg64) -> Vec3 {
            Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
        }
        for r in 0..300 {
            let (i, j) = (rng.random_range(0..tris.len()), rng.random_range(0..3));
            let (o, d) = (v(&mut rng) * 20.0, v(&mut rng));
            let ray = ray_for(&tris, (r % 6) as u8, i, j, o, d, f32::INFINITY);
            let (a, want) = (accel.closest_hit(&ray, &mut NoCounters), brute_closest_hit(&tris, &ray));
            assert!(hits_agree(a, want), "case {case}: tree {a:?} brute {want:?} ray {ray:?}");
            assert_eq!(accel.any_hit(&ray, &mut NoCounters), want.is_some(), "case {case}: {ray:?}");
        }
    }
}

/// The guided build on a clustered soup large enough for several scatter passes and the check: the
/// same hits as brute force for rays of every kind and an SAH within 2% of the exact builder's under
/// both presets (leaf membership is checked on the smaller soups: it costs leaves x triangles).
#[test]
fn guided_trees_of_a_large_soup_are_exact_and_near_the_exact_builders_sah() {
    use rand::{RngExt, SeedableRng};
    let tris = clustered_soup(60_000, 9);
    let n = tris.len();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
    for preset in [BuildParams::fast(), BuildParams::pbrt()] {
        let exact = KdTree::build(&Triangles(&tris), &BuildParams { builder: BuilderKind::Exact, ..preset });
        let p = BuildParams { builder: BuilderKind::Guided { leaf: 1024, samples: 64 }, ..preset };
        let (_, _, info) = guided::build(&Triangles(&tris), &p, p.max_depth_for(n));
        assert!(info.passes >= 2 && info.bottoms >= 20, "{info:?}");
        let tree = KdTree::build(&Triangles(&tris), &p);
        let (sah, want) = (tree.stats(n, 0).sah_cost, exact.stats(n, 0).sah_cost);
        assert!(
            sah <= 1.02 * want,
            "guided SAH {sah} against the exact builder's {want} ({:?}, {info:?})",
            preset.isect_cost
        );
        let accel = TriangleAccel::new(tree, &tris);
        for r in 0..400 {
            let (i, j) = (rng.random_range(0..n), rng.random_range(0..3));
            let v = |rng: &mut rand_pcg::Pcg64| {
                Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
            };
            let (o, d) = (v(&mut rng) * 40.0, v(&mut rng));
            let ray = ray_for(&tris, (r % 6) as u8, i, j, o, d, f32::INFINITY);
            let (a, want) = (accel.closest_hit(&ray, &mut NoCounters), brute_closest_hit(&tris, &ray));
            assert!(hits_agree(a, want), "tree {a:?} brute {want:?} ray {ray:?}");
        }
    }
}

/// A top built on a biased sample (one end of the scene) splits where the full set would not: the
/// guided build's check cuts those splits and builds the nodes from all their primitives, so the SAH
/// stays near the full build's, and the tree is exact.
#[test]
fn guided_splits_the_full_set_refutes_are_built_from_all_primitives() {
    let tris = clustered_soup(20_000, 5);
    let p = BuildParams::pbrt();
    let n = tris.len();
    let full = KdTree::build(&Triangles(&tris), &p).stats(n, 0).sah_cost;
    let sample: Vec<u32> = (0..n as u32).filter(|&i| tris[i as usize][0].x < 5.0).collect();
    let max_depth = p.max_depth_for(n);
    let top = BuildParams { leaf_size: 64, ..p };
    let (built, _, info) =
        guided::build_from_sample(&Triangles(&tris), &p, max_depth, &sample, &top, 4, std::time::Instant::now());
    assert!(info.cut > 0, "no split refuted: {info:?}");
    let tree = KdTree::from_parts(built.nodes, built.prim_indices, built.bounds, p, max_depth, 0.0).unwrap();
    let sah = tree.stats(n, 0).sah_cost;
    assert!(sah <= 1.05 * full, "checked: SAH {sah} against the full build's {full}");
    check_leaf_membership(&tree, &tris).unwrap();
    let accel = TriangleAccel::new(tree, &tris);
    for (i, t) in tris.iter().enumerate().step_by(40) {
        let o = Vec3::new(-3.0 + (i % 7) as f32, 20.0, 5.0 - (i % 5) as f32);
        let ray = Ray::new(o, (t[0] + t[1] + t[2]) / 3.0 - o);
        assert!(hits_agree(accel.closest_hit(&ray, &mut NoCounters), brute_closest_hit(&tris, &ray)), "{ray:?}");
    }
}
