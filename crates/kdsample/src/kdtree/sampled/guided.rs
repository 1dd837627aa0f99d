//! The guided build: a sample decides the top of the tree, every primitive is scattered through it a
//! few levels per pass (`scatter.rs`), each of its splits is checked against the full set's counts
//! (`check.rs`) and the nodes where the sample misled are built from all their primitives, and the
//! bottoms (the top's leaves, each a few thousand primitives, contiguous) are built by the reference
//! builder as tasks of their own, largest first. The `fast` preset's full build, and `--sample P
//! --refine` with the user's p.

use std::time::Instant;

use rayon::prelude::*;

use super::check::{GUIDED_SLACK, TRUST_MIN_PRIMS, best_of_bins, trusted_within};
use super::scatter::{self, Group, MAX_GROUP_LEVELS, Route, Tally};
use crate::geometry::Aabb;
use crate::kdtree::build::items::{Item, Node, all_items};
use crate::kdtree::build::levels::{self, Mode};
use crate::kdtree::build::prims::Primitives;
use crate::kdtree::build::sah::{Builder, Output, is_bad_refine, split_cost};
use crate::kdtree::build::{BuildStages, BuiltTree, build_staged_in, exact};
use crate::kdtree::node::{KdNode, MAX_NODES, mark_empty_children};
use crate::kdtree::params::{BuildParams, BuilderKind, MAX_SUPPORTED_DEPTH};

/// Levels of the top that one scatter pass routes through: 8 took 0.10 s on the dragon where 4 took
/// 0.18 s and 6 0.11-0.15 s (the sampled top is some 20 levels deep; docs/BUILD.md).
pub const LEVELS_PER_PASS: usize = 8;
const _: () = assert!(LEVELS_PER_PASS <= MAX_GROUP_LEVELS, "a walk's stack holds MAX_GROUP_LEVELS straddlers");

/// The seed of the full build's sample (the tree is the same on every run).
pub const GUIDED_SEED: u64 = 0x6b64_7361;

/// What the guided build did, for statistics and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GuidedInfo {
    /// Sampled primitives the top was decided on.
    pub sample_size: usize,
    /// Nodes of the sample's top.
    pub top_nodes: usize,
    /// Scatter passes (one per group of levels, each counting then writing).
    pub passes: usize,
    /// Top splits moved to the full set's extreme (the sample's empty-space cuts), and those left out
    /// (the full set fills the cell).
    pub moved: usize,
    pub collapsed: usize,
    /// Top nodes whose split failed the check, built from all their primitives.
    pub cut: usize,
    /// Subtrees built by the reference builder (the top's leaves and the cut nodes).
    pub bottoms: usize,
}

/// A sample's primitives: `idx` into `prims`.
struct Subset<'a, P> {
    prims: &'a P,
    idx: &'a [u32],
}

impl<P: Primitives> Primitives for Subset<'_, P> {
    fn len(&self) -> usize {
        self.idx.len()
    }
    fn bounds(&self, i: u32) -> Aabb {
        self.prims.bounds(self.idx[i as usize])
    }
    fn clip(&self, i: u32, cell: &Aabb) -> Option<Aabb> {
        self.prims.clip(self.idx[i as usize], cell)
    }
}

/// The reference builder that builds a guided tree's bottoms (and its whole tree when it is small).
pub fn bottom_builder(kind: BuilderKind) -> BuilderKind {
    match kind {
        BuilderKind::Guided { .. } | BuilderKind::Sorted { .. } => BuilderKind::PRUNED,
        k => k,
    }
}

/// The parameters and depth limit of the top built on a sample of `sample_n` out of `n` whose leaves
/// should expect `leaf_full` primitives each with at least `min_sample` sampled: the traversal cost
/// scaled by the sampled fraction, so each sampled primitive stands for n / sample_n and the splits are
/// those for the expected full counts.
pub fn top_params(params: &BuildParams, sample_n: usize, n: usize, leaf_full: u32, min_sample: u32) -> BuildParams {
    let frac = sample_n as f64 / n.max(1) as f64;
    let leaf = ((leaf_full as f64 * frac).ceil() as u32).max(min_sample).max(params.leaf_size);
    BuildParams {
        trav_cost: params.trav_cost * frac as f32,
        leaf_size: leaf,
        builder: bottom_builder(params.builder),
        ..*params
    }
}

/// The guided full build ([`BuilderKind::Guided`]): a stratified sample of `samples` per `leaf`
/// primitives decides the top down to nodes expected to hold `leaf`.
pub fn build<P: Primitives>(prims: &P, params: &BuildParams, max_depth: u32) -> (BuiltTree, BuildStages, GuidedInfo) {
    let t0 = Instant::now();
    let BuilderKind::Guided { leaf, samples } = params.builder else {
        panic!("guided::build takes the guided builder's parameters")
    };
    let n = prims.len();
    let k = (n as u64 * samples as u64).div_ceil(leaf.max(1) as u64) as usize;
    // Small sets: the top would be one leaf; the reference builder builds them whole.
    let idx = if n as u64 >= 4 * leaf as u64 { super::stratified_indices(n, k, GUIDED_SEED) } else { Vec::new() };
    let top = top_params(params, idx.len(), n, leaf, samples);
    build_from_sample(prims, params, max_depth, &idx, &top, max_depth, t0)
}

/// The guided build with the top built by `top` (depth limit `top_depth`) on the primitives `sample`
/// (indices into `prims`); the bottoms by [`bottom_builder`] of `params.builder`, with `params`' costs
/// and rules and the depth limit `max_depth`. `t0` is when the caller started (drawing the sample).
pub fn build_from_sample<P: Primitives>(
    prims: &P,
    params: &BuildParams,
    max_depth: u32,
    sample: &[u32],
    top: &BuildParams,
    top_depth: u32,
    t0: Instant,
) -> (BuiltTree, BuildStages, GuidedInfo) {
    let max_depth = max_depth.min(MAX_SUPPORTED_DEPTH);
    let n = prims.len();
    assert!(n < (1 << 30), "at most 2^30 primitives are supported");
    let (items, bounds) = all_items(prims);
    let top_nodes = if sample.is_empty() {
        vec![KdNode::leaf(0, 0)]
    } else {
        build_staged_in(&Subset { prims, idx: sample }, top, top_depth.min(max_depth), None).0.nodes
    };
    let mut run = Run::new(prims, params, max_depth, top_nodes, bounds);
    let mut stages = BuildStages { top_seconds: t0.elapsed().as_secs_f64(), ..BuildStages::default() };
    let jobs = run.scatter(items, &mut stages);
    let t_bottom = Instant::now();
    let bottoms = jobs.len();
    let mut out = run.bottoms(jobs);
    assert!(out.nodes.len() <= MAX_NODES, "tree exceeds {MAX_NODES} nodes");
    mark_empty_children(&mut out.nodes);
    stages.bottom_seconds = t_bottom.elapsed().as_secs_f64();
    let info = GuidedInfo {
        sample_size: sample.len(),
        top_nodes: run.top.len(),
        passes: run.passes,
        moved: run.moved.iter().filter(|&&m| m).count(),
        cut: run.fate.iter().filter(|f| matches!(f, Fate::Cut)).count(),
        collapsed: run.fate.iter().filter(|f| matches!(f, Fate::Collapsed)).count(),
        bottoms,
    };
    let tree = BuiltTree { nodes: out.nodes, prim_indices: out.prim_indices, bounds, max_depth_limit: max_depth };
    (tree, stages, info)
}

/// What became of a node of the top.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Fate {
    /// Not reached yet.
    Open,
    /// Its split passed the check.
    Kept,
    /// Its split failed: built from all its primitives.
    Cut,
    /// A sampled empty-space cut with no empty space in the full set: left out, its other child in its
    /// place.
    Collapsed,
}

/// A subtree the reference builder builds: a top leaf or a cut node, with its primitives.
struct Job {
    node: usize,
    items: Vec<Item>,
}

/// The state of one guided build over the sample's top.
struct Run<'a, P: Primitives> {
    prims: &'a P,
    params: BuildParams,
    max_depth: u32,
    top: Vec<KdNode>,
    /// The sample's empty children (below, above) of every inner node: candidates to move.
    sample_empty: Vec<(bool, bool)>,
    cells: Vec<Aabb>,
    depth: Vec<u32>,
    /// Bad refines on the path above each node (with the full counts).
    bad: Vec<u32>,
    fate: Vec<Fate>,
    moved: Vec<bool>,
    passes: usize,
}

impl<'a, P: Primitives> Run<'a, P> {
    fn new(prims: &'a P, params: &BuildParams, max_depth: u32, top: Vec<KdNode>, bounds: Aabb) -> Self {
        let t = top.len();
        let mut depth = vec![0u32; t];
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            let nd = top[i];
            if !nd.is_leaf() {
                let ai = nd.above_child() as usize;
                (depth[i + 1], depth[ai]) = (depth[i] + 1, depth[i] + 1);
                stack.extend([ai, i + 1]);
            }
        }
        let sample_empty =
            top.iter().map(|n| if n.is_leaf() { (false, false) } else { (n.below_empty(), n.above_empty()) }).collect();
        let mut run = Run {
            prims,
            params: *params,
            max_depth,
            top,
            sample_empty,
            cells: vec![bounds; t],
            depth,
            bad: vec![0; t],
            fate: vec![Fate::Open; t],
            moved: vec![false; t],
            passes: 0,
        };
        run.fill_cells(0);
        run
    }

    /// The cells of the nodes below top node `t` from its own. Below an undecided sampled empty-space
    /// cut, the other child keeps the whole cell: the scatter sends it every item unclipped (the cut moves
    /// to the full set's extreme, or goes, once counted), and clipping to the larger cell is exact.
    fn fill_cells(&mut self, t: usize) {
        let mut stack = vec![t];
        while let Some(i) = stack.pop() {
            let nd = self.top[i];
            if nd.is_leaf() {
                continue;
            }
            let ai = nd.above_child() as usize;
            let cell = self.cells[i];
            let (mut b, mut a) = cell.split(nd.axis(), nd.split());
            match (self.fate[i], self.sample_empty[i]) {
                (Fate::Open, (true, _)) | (Fate::Collapsed, (true, _)) => a = cell,
                (Fate::Open, (_, true)) | (Fate::Collapsed, (_, true)) => b = cell,
                _ => {}
            }
            (self.cells[i + 1], self.cells[ai]) = (b, a);
            stack.extend([ai, i + 1]);
        }
    }

    /// The group of up to [`LEVELS_PER_PASS`] levels from top node `root` (its inner nodes route, its
    /// leaves and the nodes at the group's depth are outputs), and each group node's top node.
    fn group(&self, root: usize) -> (Group, Vec<usize>) {
        let levels = LEVELS_PER_PASS as u32;
        let (mut nodes, mut top, mut parent) = (Vec::new(), vec![root], vec![0u16]);
        let mut outs = 0u16;
        let mut i = 0;
        while i < top.len() {
            let t = top[i];
            let nd = self.top[t];
            let route = if nd.is_leaf() || self.depth[t] >= self.depth[root] + levels {
                outs += 1;
                Route::Out(outs - 1)
            } else {
                let (b, a) = (top.len() as u16, top.len() as u16 + 1);
                top.extend([t + 1, nd.above_child() as usize]);
                parent.extend([i as u16, i as u16]);
                // A sampled empty-space cut sends everything to its other child, unclipped (a plane at
                // -inf or +inf); the check then moves it to the full set's extreme.
                let pos = match self.sample_empty[t] {
                    (true, _) => f32::NEG_INFINITY,
                    (_, true) => f32::INFINITY,
                    _ => nd.split(),
                };
                Route::Split { axis: nd.axis(), pos, planar_below: nd.planar_below(), below: b, above: a }
            };
            nodes.push((route, self.cells[t]));
            i += 1;
        }
        // The union of the items is kept where a sampled empty-space cut may move to it.
        let track = top.iter().map(|&t| self.sample_empty[t] != (false, false)).collect();
        (Group { nodes, outs: outs as usize, track, parent }, top)
    }

    /// Scatters `items` (every primitive, in the root cell) through the top, group by group, checking
    /// every split; returns the subtrees left to build, each with its primitives.
    fn scatter(&mut self, items: Vec<Item>, stages: &mut BuildStages) -> Vec<Job> {
        let mut jobs = Vec::new();
        let n = items.len();
        let (mut buf, mut roots) = (items, vec![(0usize, 0..n)]);
        while !roots.is_empty() {
            let t = Instant::now();
            let (mut groups, tops): (Vec<Group>, Vec<Vec<usize>>) = roots.iter().map(|(r, _)| self.group(*r)).unzip();
            let ranges: Vec<_> = roots.iter().map(|(_, r)| r.clone()).collect();
            let chunks = scatter::chunks(&ranges);
            let mut by_group: Vec<Vec<usize>> = vec![Vec::new(); groups.len()];
            for (i, c) in chunks.iter().enumerate() {
                by_group[c.group].push(i);
            }
            let tallies = scatter::count_chunks(&groups, self.prims, &buf, &chunks);
            self.passes += 1;
            stages.scatter_seconds += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let sums: Vec<Tally> =
                by_group.iter().zip(&tops).map(|(cs, top)| sum_tallies(&tallies, cs, top.len())).collect();
            for ((group, top), sum) in groups.iter_mut().zip(&tops).zip(&sums) {
                self.check(group, top, sum);
            }
            stages.check_seconds += t.elapsed().as_secs_f64();
            let t = Instant::now();
            // Outputs: the top's leaves and cut nodes become jobs, the other nodes roots of the next pass
            // (their lengths, in output order).
            let (mut next_roots, mut round_jobs, mut outputs) = (Vec::new(), Vec::new(), Vec::new());
            let mut next_len = 0usize;
            for ((group, top), sum) in groups.iter().zip(&tops).zip(&sums) {
                let mut slots = Vec::new();
                for &l in &scatter::out_nodes(group) {
                    let tn = top[l];
                    let count = sum.count[l] as usize;
                    if !self.top[tn].is_leaf() && self.fate[tn] != Fate::Cut {
                        next_roots.push((tn, next_len..next_len + count));
                        next_len += count;
                        slots.push(Some(count));
                    } else {
                        round_jobs.push(Job { node: tn, items: vec![Item::ZERO; count] });
                        slots.push(None);
                    }
                }
                outputs.push(slots);
            }
            let mut next = vec![Item::ZERO; next_len];
            {
                let mut rest: &mut [Item] = &mut next;
                let mut job_bufs = round_jobs.iter_mut();
                let mut dest: Vec<Vec<&mut [Item]>> = Vec::with_capacity(outputs.len());
                for slots in &outputs {
                    let mut d = Vec::with_capacity(slots.len());
                    for s in slots {
                        match *s {
                            Some(len) => {
                                let (mine, tail) = std::mem::take(&mut rest).split_at_mut(len);
                                rest = tail;
                                d.push(mine);
                            }
                            None => d.push(job_bufs.next().expect("one job per other output").items.as_mut_slice()),
                        }
                    }
                    dest.push(d);
                }
                scatter::write_chunks(&groups, self.prims, &buf, &chunks, &tallies, dest);
            }
            drop(buf);
            buf = next;
            jobs.extend(round_jobs);
            roots = next_roots;
            stages.scatter_seconds += t.elapsed().as_secs_f64();
        }
        jobs
    }

    /// Checks the group's splits top-down with the full counts `sum`: moves a sampled empty-space cut
    /// to the full set's extreme (or drops it where the full set reaches the cell's face), cuts a split
    /// the stopping rules refuse or the full set's bins refute (built from all its primitives), keeps the
    /// rest.
    fn check(&mut self, group: &mut Group, top: &[usize], sum: &Tally) {
        for (l, &t) in top.iter().enumerate() {
            // Nodes below a cut are `Gone`; outputs are not checked here.
            let Route::Split { axis, mut pos, below, above, .. } = group.nodes[l].0 else { continue };
            // The node's cell, and the larger one its items were binned in where a sampled empty-space
            // cut above it in this pass has since moved.
            let (cell, frame) = (self.cells[t], group.nodes[l].1);
            let (cnt, nl, nr) =
                (sum.count[l] as usize, sum.count[below as usize] as usize, sum.count[above as usize] as usize);
            let (be, ae) = self.sample_empty[t];
            if (be || ae) && cnt > 0 {
                // Every item went to the other child: the cut belongs at their extreme.
                let p = if be { sum.lo[l][axis] } else { sum.hi[l][axis] };
                if !(p > cell.lo[axis] && p < cell.hi[axis]) {
                    // The items reach the face: no empty space to cut; the node goes, its child stays.
                    self.collapse(t);
                    continue;
                }
                let nd = self.top[t];
                self.top[t] = KdNode::inner(axis, p, nd.above_child(), ae);
                self.moved[t] = true;
                pos = p;
            }
            let params = &self.params;
            let (depth, bad) = (self.depth[t], self.bad[t]);
            let cost = split_cost(params, &cell, axis, pos, nl, nr);
            let after = bad + is_bad_refine(params, cost, cnt) as u32;
            let splits = cnt > params.leaf_size as usize && depth < self.max_depth && bad < params.max_bad_refines;
            let refuted = cnt >= TRUST_MIN_PRIMS
                && !trusted_within(
                    cost,
                    best_of_bins(
                        params,
                        &frame,
                        &cell,
                        cnt,
                        &sum.bins[l],
                        sum.binned[l],
                        &sum.binned_extent(l, &frame).intersect(cell),
                    ),
                    GUIDED_SLACK,
                );
            if (be || ae) && splits && (after >= params.max_bad_refines || refuted) {
                // A sliver of empty space the full set's own splits beat: dropped, so that the sample's
                // split below is checked in this cell instead of everything below built again.
                self.collapse(t);
            } else if !splits || after >= params.max_bad_refines || refuted {
                self.fate[t] = Fate::Cut;
                cut_below(group, l);
            } else {
                self.fate[t] = Fate::Kept;
                let nd = self.top[t];
                self.bad[t + 1] = after;
                self.bad[nd.above_child() as usize] = after;
                if self.moved[t] {
                    // The cells below now follow the moved plane (the next passes clip to them).
                    self.fill_cells(t);
                }
            }
        }
    }

    /// The child of sampled empty-space cut `t` that the sample did not see empty.
    fn kept_child(&self, t: usize) -> usize {
        if self.sample_empty[t].0 { self.top[t].above_child() as usize } else { t + 1 }
    }

    /// Leaves out the sampled empty-space cut at top node `t`: its other child takes its place (cell,
    /// bad refines), one level up with everything below it.
    fn collapse(&mut self, t: usize) {
        self.fate[t] = Fate::Collapsed;
        let nd = self.top[t];
        self.bad[t + 1] = self.bad[t];
        self.bad[nd.above_child() as usize] = self.bad[t];
        let mut stack = vec![self.kept_child(t)];
        while let Some(i) = stack.pop() {
            self.depth[i] -= 1;
            let c = self.top[i];
            if !c.is_leaf() {
                stack.extend([i + 1, c.above_child() as usize]);
            }
        }
    }

    /// Builds every job's subtree (largest first, one task each) and splices them into the top.
    fn bottoms(&self, mut jobs: Vec<Job>) -> Output {
        jobs.sort_by_key(|j| std::cmp::Reverse(j.items.len()));
        let kind = bottom_builder(self.params.builder);
        let params = BuildParams { builder: kind, ..self.params };
        let b = Builder { prims: self.prims, params, max_depth: self.max_depth };
        let built: Vec<(usize, Output)> = jobs
            .into_par_iter()
            .with_max_len(1)
            .map(|j| {
                // The items' own union (the reference builders bin over it), in cache.
                let extent = j.items.iter().fold(Aabb::EMPTY, |a, it| a.union(it.bounds()));
                let node = Node {
                    cell: self.cells[j.node],
                    items: j.items,
                    extent,
                    depth: self.depth[j.node],
                    bad_refines: self.bad[j.node],
                };
                (j.node, bottom(&b, kind, node))
            })
            .collect();
        let mut subtrees: Vec<Option<Output>> = (0..self.top.len()).map(|_| None).collect();
        for (t, o) in built {
            subtrees[t] = Some(o);
        }
        let mut out = Output::default();
        self.emit(0, &mut subtrees, &mut out);
        out
    }

    /// Appends top node `t`'s subtree depth-first: a job's subtree, or a kept split and its children.
    fn emit(&self, t: usize, subtrees: &mut [Option<Output>], out: &mut Output) {
        if let Some(sub) = subtrees[t].take() {
            out.append(sub);
            return;
        }
        if self.fate[t] == Fate::Collapsed {
            return self.emit(self.kept_child(t), subtrees, out);
        }
        let nd = self.top[t];
        debug_assert!(!nd.is_leaf() && self.fate[t] == Fate::Kept, "top node {t} neither kept nor built");
        let here = out.nodes.len();
        out.nodes.push(KdNode::leaf(0, 0));
        self.emit(t + 1, subtrees, out);
        let above = out.nodes.len() as u32;
        self.emit(nd.above_child() as usize, subtrees, out);
        out.nodes[here] = KdNode::inner(nd.axis(), nd.split(), above, nd.planar_below());
    }
}

/// A group's counts summed over its chunks (`chunks`: their indices in `tallies`).
fn sum_tallies(tallies: &[Tally], chunks: &[usize], nodes: usize) -> Tally {
    let mut sum = Tally::new(nodes);
    for &c in chunks {
        sum.merge(&tallies[c]);
    }
    sum
}

/// Makes local node `l` an output and drops the nodes below it from the group.
fn cut_below(group: &mut Group, l: usize) {
    let mut stack = vec![l];
    while let Some(i) = stack.pop() {
        if let Route::Split { below, above, .. } = group.nodes[i].0 {
            stack.extend([below as usize, above as usize]);
        }
        group.nodes[i].0 = Route::Gone;
    }
    group.nodes[l].0 = Route::Out(0);
    // Outputs are numbered in node order, reachable ones only.
    let mut reach = vec![false; group.nodes.len()];
    reach[0] = true;
    let mut slot = 0u16;
    for i in 0..group.nodes.len() {
        if !reach[i] {
            continue;
        }
        match &mut group.nodes[i].0 {
            Route::Split { below, above, .. } => {
                reach[*below as usize] = true;
                reach[*above as usize] = true;
            }
            Route::Out(s) => {
                *s = slot;
                slot += 1;
            }
            Route::Gone => {}
        }
    }
    group.outs = slot as usize;
}

/// Builds one bottom with the reference builder `kind`.
fn bottom<P: Primitives>(b: &Builder<'_, P>, kind: BuilderKind, node: Node) -> Output {
    match Mode::of(kind) {
        Some(mode) => levels::run(b, mode, node, Instant::now()).0,
        None => {
            // The exact builder ([`bottom_builder`] never gives the sorted one).
            let items: Vec<(u32, Aabb)> = node.items.iter().map(|it| (it.prim, it.bounds())).collect();
            let mut out = Output::default();
            b.build_node(exact::Work::new(node.cell, &items, node.depth, node.bad_refines), &mut out);
            out
        }
    }
}
