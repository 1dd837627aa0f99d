//! Scattering items through a few levels of a decided top at once: a counting pass, then a writing pass
//! into counted output ranges, both parallel over chunks; straddlers clipped at every plane they cross
//! (perfect splits, by the builders' side rule) and written to every side. No per-node vectors and no
//! copy per level: one read per pass, one write per item and output.

use glam::{Vec3, Vec3A};
use rayon::prelude::*;

use super::check::{CheckBins, TRUST_BINS, check_scales};
use crate::geometry::Aabb;
use crate::kdtree::build::items::Item;
use crate::kdtree::build::prims::Primitives;

/// Items per chunk of the parallel passes.
pub(crate) const SCATTER_CHUNK: usize = 16 * 1024;

/// Most levels one group (one pass) spans.
pub(crate) const MAX_GROUP_LEVELS: usize = 12;

/// A node of a group: a plane that routes items to two other nodes of the group, or an output.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Route {
    Split {
        axis: usize,
        pos: f32,
        planar_below: bool,
        below: u16,
        above: u16,
    },
    /// Items reaching this node are written to output `slot`.
    Out(u16),
    /// Below an output (cut off by the check): never reached.
    Gone,
}

/// A few levels of a tree as the scatter walks them: node 0 is the group's root; every node's cell.
#[derive(Clone, Debug, Default)]
pub(crate) struct Group {
    pub nodes: Vec<(Route, Aabb)>,
    /// Number of outputs (`Route::Out` slots are 0..outs).
    pub outs: usize,
    /// The nodes whose items' union the counting pass keeps (the others' would only cost time).
    pub track: Vec<bool>,
    /// Each node's parent (the root's: itself); nodes come after their parents.
    pub parent: Vec<u16>,
}

impl Group {
    /// The output slot each node's items end in: its own, or (below a node made an output after the
    /// counting pass) that of the output above it.
    fn slots(&self) -> Vec<u16> {
        let mut v = vec![SPLIT; self.nodes.len()];
        for (i, (r, _)) in self.nodes.iter().enumerate() {
            v[i] = match r {
                Route::Out(s) => *s,
                Route::Gone => v[self.parent[i] as usize],
                Route::Split { .. } => SPLIT,
            };
        }
        v
    }
}

/// What a counting pass saw at every node of a group: items reaching it, their boxes' union (at the
/// tracked nodes), and (for split nodes) their min-max bins over the node's cell for the check.
#[derive(Clone, Debug)]
pub(crate) struct Tally {
    pub count: Vec<u32>,
    pub lo: Vec<Vec3>,
    pub hi: Vec<Vec3>,
    pub bins: Vec<CheckBins>,
    /// Items binned at each node: one in [`BIN_EVERY`] of the chunk's items (and all their clipped
    /// copies), the check's estimate of the full set's best split.
    pub binned: Vec<u32>,
    /// Per item of the chunk, the output node it alone reaches, or [`SPLIT`] where it straddled a plane:
    /// the writing pass copies those items without walking them again.
    pub dest: Vec<u16>,
}

/// An item of the chunk that reaches several outputs (see [`Tally::dest`]).
pub(crate) const SPLIT: u16 = u16::MAX;

/// One item in this many is binned for the check (the counts, which price the sampled split, are all).
pub(crate) const BIN_EVERY: usize = 4;

impl Tally {
    /// Zero counts for `nodes` nodes.
    pub fn new(nodes: usize) -> Tally {
        Tally {
            count: vec![0; nodes],
            lo: vec![Vec3::INFINITY; nodes],
            hi: vec![Vec3::NEG_INFINITY; nodes],
            bins: vec![[0; 6 * TRUST_BINS]; nodes],
            binned: vec![0; nodes],
            dest: Vec::new(),
        }
    }

    /// Adds `o`'s counts to this one's.
    pub fn merge(&mut self, o: &Tally) {
        self.count.iter_mut().zip(&o.count).for_each(|(a, b)| *a += b);
        self.lo.iter_mut().zip(&o.lo).for_each(|(a, b)| *a = a.min(*b));
        self.hi.iter_mut().zip(&o.hi).for_each(|(a, b)| *a = a.max(*b));
        self.binned.iter_mut().zip(&o.binned).for_each(|(a, b)| *a += b);
        for (a, b) in self.bins.iter_mut().zip(&o.bins) {
            a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        }
    }

    /// A box holding every box that reached split node `i` of cell `cell`, from its bins: from the
    /// lower edge of the first bin where one starts to the upper edge of the last where one ends.
    pub fn binned_extent(&self, i: usize, cell: &Aabb) -> Aabb {
        let (bins, s) = (&self.bins[i], check_scales(cell));
        let mut b = *cell;
        for k in 0..3 {
            if s[k] == 0.0 {
                continue;
            }
            let starts = &bins[2 * k * TRUST_BINS..(2 * k + 1) * TRUST_BINS];
            let ends = &bins[(2 * k + 1) * TRUST_BINS..(2 * k + 2) * TRUST_BINS];
            if let (Some(first), Some(last)) = (starts.iter().position(|&c| c > 0), ends.iter().rposition(|&c| c > 0)) {
                // The cell's own faces where the first or last bin is reached (an edge computed there
                // could round inside the cell and price a cut of nothing as an empty-space cut).
                if first > 0 {
                    b.lo[k] = (cell.lo[k] + first as f32 / s[k]).max(cell.lo[k]);
                }
                if last + 1 < TRUST_BINS {
                    b.hi[k] = (cell.lo[k] + (last + 1) as f32 / s[k]).min(cell.hi[k]);
                }
            }
        }
        b
    }
}

/// The pending other sides of a walk's straddlers (one per level at most).
type Stack = [(u16, Item); MAX_GROUP_LEVELS + 1];

/// A group node as the walk reads it, in 12 bytes: the plane, its axis, the planar side, and the two
/// children (`split` false: an output, where the walk stops).
#[derive(Clone, Copy, Debug, Default)]
struct Step {
    pos: f32,
    axis: u8,
    split: bool,
    planar_below: bool,
    below: u16,
    above: u16,
}

fn steps(group: &Group) -> Vec<Step> {
    group
        .nodes
        .iter()
        .map(|(r, _)| match *r {
            Route::Split { axis, pos, planar_below, below, above } => {
                Step { pos, axis: axis as u8, split: true, planar_below, below, above }
            }
            _ => Step::default(),
        })
        .collect()
}

/// Walks `item` through `group` (its `steps`), calling `visit(node, item)` at every node it reaches with
/// its box clipped there; a straddler goes both ways, clipped to each child's cell. `stack` is scratch.
/// Returns whether the item straddled a plane (reached several outputs).
#[inline]
fn route<P: Primitives>(
    group: &Group,
    steps: &[Step],
    prims: &P,
    item: Item,
    stack: &mut Stack,
    mut visit: impl FnMut(usize, &Item),
) -> bool {
    stack[0] = (0, item);
    let mut sp = 1;
    let mut straddled = false;
    while sp > 0 {
        sp -= 1;
        let (mut g, mut it) = stack[sp];
        loop {
            visit(g as usize, &it);
            let s = steps[g as usize];
            if !s.split {
                break;
            }
            let k = s.axis as usize;
            let (lo, hi) = (it.lo.to_array()[k], it.hi.to_array()[k]);
            let (pos, flat, pb) = (s.pos, lo == hi, s.planar_below);
            // The builders' side rule (end at the plane: below; start at it: above; lying in it: by
            // the flag), without branches: which side is data, the walk's next node a select.
            let below_only = (hi < pos) | ((hi == pos) & (!flat | pb));
            let above_only = (lo > pos) | ((lo == pos) & (!flat | !pb));
            if below_only | above_only {
                let mask = 0u16.wrapping_sub(below_only as u16);
                g = s.above ^ ((s.below ^ s.above) & mask);
            } else {
                let clip = |cell: &Aabb| {
                    let b = prims.clip(it.prim, cell).unwrap_or_else(|| prims.bounds(it.prim).intersect(*cell));
                    Item { lo: b.lo, hi: b.hi, prim: it.prim }
                };
                straddled = true;
                let up = clip(&group.nodes[s.above as usize].1);
                stack[sp] = (s.above, up);
                sp += 1;
                it = clip(&group.nodes[s.below as usize].1);
                g = s.below;
            }
        }
    }
    straddled
}

/// 2^23: adding it to a float in [0, 2^22] leaves that float rounded to an integer in the mantissa.
const ROUNDER: f32 = 8_388_608.0;
const MANTISSA: u32 = (1 << 23) - 1;

/// Counts `items` through `group`: at every node the items reaching it, their union at the tracked
/// nodes, and the split nodes' check bins.
pub(crate) fn count<P: Primitives>(group: &Group, prims: &P, items: &[Item]) -> Tally {
    let mut t = Tally::new(group.nodes.len());
    // Per node: the cell's low corner and the bins' scale, three lanes at once; the bin is the position
    // in bins less a half, rounded through the mantissa (the floor of `check_bin`, but at exact ties),
    // without the checks of a saturating float-to-int cast. Output nodes get no bins.
    let frames: Vec<(Vec3A, Vec3A, bool, bool)> = group
        .nodes
        .iter()
        .zip(&group.track)
        .map(|((r, c), &track)| {
            let bin = matches!(r, Route::Split { .. });
            (Vec3A::from(c.lo), Vec3A::from(check_scales(c)), bin, track)
        })
        .collect();
    let top = Vec3A::splat((TRUST_BINS - 1) as f32);
    let lanes = |v: Vec3A, lo: Vec3A, scale: Vec3A| {
        let x = ((v - lo) * scale - Vec3A::splat(0.5)).max(Vec3A::ZERO).min(top) + Vec3A::splat(ROUNDER);
        x.to_array().map(|f| (f.to_bits() & MANTISSA) as usize)
    };
    let mut stack: Stack = [(0, Item::ZERO); MAX_GROUP_LEVELS + 1];
    let steps = steps(group);
    t.dest.reserve_exact(items.len());
    for (i, &item) in items.iter().enumerate() {
        let sampled = i % BIN_EVERY == 0;
        let mut last = SPLIT;
        let straddled = route(group, &steps, prims, item, &mut stack, |g, it| {
            last = g as u16;
            t.count[g] += 1;
            let (lo, scale, bin, track) = frames[g];
            let bin = bin && sampled;
            if track {
                t.lo[g] = t.lo[g].min(it.lo);
                t.hi[g] = t.hi[g].max(it.hi);
            }
            if bin {
                let (bl, bh) = (lanes(Vec3A::from(it.lo), lo, scale), lanes(Vec3A::from(it.hi), lo, scale));
                t.binned[g] += 1;
                let bins = &mut t.bins[g];
                for k in 0..3 {
                    bins[2 * k * TRUST_BINS + bl[k]] += 1;
                    bins[(2 * k + 1) * TRUST_BINS + bh[k]] += 1;
                }
            }
        });
        t.dest.push(if straddled { SPLIT } else { last });
    }
    t
}

/// Writes `items` through `group` into `outs` (one slice per output slot, each exactly as long as the
/// items this chunk sends there, as a counting pass found); `dest` is that pass's [`Tally::dest`].
pub(crate) fn write<P: Primitives>(group: &Group, prims: &P, items: &[Item], dest: &[u16], outs: &mut [&mut [Item]]) {
    let mut at = vec![0usize; outs.len()];
    let mut stack: Stack = [(0, Item::ZERO); MAX_GROUP_LEVELS + 1];
    let steps = steps(group);
    let slots = group.slots();
    for (&item, &d) in items.iter().zip(dest) {
        if d != SPLIT {
            let d = slots[d as usize] as usize;
            outs[d][at[d]] = item;
            at[d] += 1;
            continue;
        }
        route(group, &steps, prims, item, &mut stack, |g, it| {
            if let Route::Out(s) = group.nodes[g].0 {
                let s = s as usize;
                outs[s][at[s]] = *it;
                at[s] += 1;
            }
        });
    }
    debug_assert!(at.iter().zip(outs.iter()).all(|(&a, o)| a == o.len()), "a chunk's outputs were miscounted");
}

/// One chunk of a pass: which group, and which items of the pass's buffer.
#[derive(Clone, Debug)]
pub(crate) struct Chunk {
    pub group: usize,
    pub range: std::ops::Range<usize>,
}

/// Cuts each group's item range into chunks of [`SCATTER_CHUNK`].
pub(crate) fn chunks(ranges: &[std::ops::Range<usize>]) -> Vec<Chunk> {
    let mut out = Vec::new();
    for (group, r) in ranges.iter().enumerate() {
        let mut s = r.start;
        while s < r.end {
            let e = (s + SCATTER_CHUNK).min(r.end);
            out.push(Chunk { group, range: s..e });
            s = e;
        }
    }
    out
}

/// The counting pass over every chunk, in parallel: each chunk's tally.
pub(crate) fn count_chunks<P: Primitives>(groups: &[Group], prims: &P, items: &[Item], chunks: &[Chunk]) -> Vec<Tally> {
    chunks.par_iter().with_max_len(1).map(|c| count(&groups[c.group], prims, &items[c.range.clone()])).collect()
}

/// The writing pass: `dest[g][slot]` is the output of group `g`'s slot (as long as all its chunks'
/// counts), cut into each chunk's part in chunk order, then every chunk written in parallel.
pub(crate) fn write_chunks<P: Primitives>(
    groups: &[Group],
    prims: &P,
    items: &[Item],
    chunks: &[Chunk],
    tallies: &[Tally],
    dest: Vec<Vec<&mut [Item]>>,
) {
    // Each chunk's slice of each of its group's outputs, in chunk order.
    let mut per_chunk: Vec<Vec<&mut [Item]>> = chunks.iter().map(|_| Vec::new()).collect();
    let mut by_group: Vec<Vec<usize>> = vec![Vec::new(); groups.len()];
    for (i, c) in chunks.iter().enumerate() {
        by_group[c.group].push(i);
    }
    for (g, slots) in dest.into_iter().enumerate() {
        let out_nodes: Vec<usize> = out_nodes(&groups[g]);
        for (slot, mut rest) in slots.into_iter().enumerate() {
            let node = out_nodes[slot];
            for &ci in &by_group[g] {
                let n = tallies[ci].count[node] as usize;
                let (mine, tail) = std::mem::take(&mut rest).split_at_mut(n);
                per_chunk[ci].push(mine);
                rest = tail;
            }
            debug_assert!(rest.is_empty(), "an output is longer than its chunks' counts");
        }
    }
    chunks.par_iter().zip(tallies).zip(per_chunk.into_par_iter()).with_max_len(1).for_each(|((c, t), mut outs)| {
        write(&groups[c.group], prims, &items[c.range.clone()], &t.dest, &mut outs);
    });
}

/// The node of each output slot of `group`, by slot.
pub(crate) fn out_nodes(group: &Group) -> Vec<usize> {
    let mut v = vec![0; group.outs];
    for (i, (r, _)) in group.nodes.iter().enumerate() {
        if let Route::Out(s) = r {
            v[*s as usize] = i;
        }
    }
    v
}
