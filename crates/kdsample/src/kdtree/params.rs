//! Build parameters of the SAH k-d tree and the two named presets.

use serde::{Deserialize, Serialize};

/// Deepest tree the traversal stack supports; `max_depth` is clamped to this.
pub const MAX_SUPPORTED_DEPTH: u32 = 62;

/// How deep the builder may go.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaxDepth {
    /// A fixed number of levels below the root.
    Fixed(u32),
    /// pbrt-v3's rule: `round(8 + 1.3 * floor(log2 N))` for N primitives.
    Pbrt,
}

/// How the builder finds a node's split plane.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BuilderKind {
    /// The exact Wald-Havran event sweep at every node (every primitive boundary is a candidate).
    #[default]
    Exact,
    /// Min-max binning (`bins` candidate planes per axis, minus one) for nodes above `threshold`
    /// primitives, breadth-first and parallel over primitives; the exact sweep below `threshold`.
    Binned { bins: u32, threshold: u32 },
    /// The exact builder's splits (the same tree), found in linear time per node: min-max bins of at
    /// most `bins` per axis bound each bin's cost, and only the bins that may hold the optimum are
    /// swept exactly (`kdtree/pruned.rs`); breadth-first and parallel over primitives from the root.
    Pruned { bins: u32 },
    /// The thesis's own builder (section 4.3.1, `kdtree/sorted.rs`): the points (a primitive's box
    /// centre) sorted per axis, splits at an index (no child empty), (1 - eb) on every split's cost.
    Sorted { axes: SortedAxes, stop: SortedStop },
    /// The sample decides the top (`kdtree/sampled/guided.rs`): the pruned builder on a sample of
    /// `samples` per `leaf` primitives chooses the splits down to nodes expected to hold `leaf`; every
    /// primitive is scattered through them a few levels per pass, each split checked against the full
    /// set's counts (rebuilt from them where the sample misled), and the bottoms, in cache, by the
    /// pruned builder: a full-quality tree, the `fast` preset's since issue 38.
    Guided { leaf: u32, samples: u32 },
}

/// Which axes the sorted builder searches at a node (the thesis: "for each axis", then "repeated 2
/// more times" when no split is found, which admits both readings).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SortedAxes {
    /// The cell's longest axis; the two others in turn when it has no suitable split (pbrt-v3's retries).
    Longest,
    /// The cheapest split over all three axes.
    All,
}

/// Which splits the sorted builder finds suitable (the thesis leaves "suitable" undefined).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SortedStop {
    /// Any plane strictly inside the cell: the tree stops only at the leaf size or the depth limit.
    Inside,
    /// A plane strictly inside the cell whose cost is below a leaf's (`isect * n`).
    Cheaper,
}

impl SortedAxes {
    fn name(self) -> &'static str {
        match self {
            SortedAxes::Longest => "longest",
            SortedAxes::All => "all",
        }
    }
}

impl SortedStop {
    fn name(self) -> &'static str {
        match self {
            SortedStop::Inside => "inside",
            SortedStop::Cheaper => "cheaper",
        }
    }
}

impl BuilderKind {
    /// The binned builder's default setting, chosen by `crates/kdsample-cli/examples/builder_sweep.rs`
    /// (docs/BUILD.md): 64 bins down to 2048 primitives, SAH 0.99-1.01x of the exact builder's on the
    /// dragon, mansion and Iceland at 0.62-0.75x its build time.
    pub const BINNED: BuilderKind = BuilderKind::Binned { bins: 64, threshold: 2048 };
    /// The pruned builder's default: at most 64 bins per axis (a node takes one per 16 primitives); 64,
    /// 256 and 1024 measured the same on the dragon (docs/BUILD.md).
    pub const PRUNED: BuilderKind = BuilderKind::Pruned { bins: 64 };
    /// Most bins per axis the binned builder takes.
    pub const MAX_BINS: u32 = 1024;
    /// The thesis's builder as the `thesis` preset reads it (see [`Preset::Thesis`]).
    /// The guided builder's default: top leaves expected to hold 8192 primitives, decided on 256 samples
    /// each (a 3.1% sample), chosen by `crates/kdsample/examples/build_prof.rs` (docs/BUILD.md).
    pub const GUIDED: BuilderKind = BuilderKind::Guided { leaf: 8192, samples: 256 };
    pub const SORTED: BuilderKind = BuilderKind::Sorted { axes: SortedAxes::Longest, stop: SortedStop::Inside };

    /// Whether this is the thesis's sorted builder (no bad refines, no SAH-sweep split check).
    pub fn is_sorted(&self) -> bool {
        matches!(self, BuilderKind::Sorted { .. })
    }

    /// `exact`, `binned:BINS:THRESHOLD`, `pruned:BINS`, `guided:LEAF:SAMPLES` or `sorted:AXES:STOP`
    /// (the syntax [`Self::parse`] reads).
    pub fn name(&self) -> String {
        match self {
            BuilderKind::Exact => "exact".into(),
            BuilderKind::Binned { bins, threshold } => format!("binned:{bins}:{threshold}"),
            BuilderKind::Pruned { bins } => format!("pruned:{bins}"),
            BuilderKind::Sorted { axes, stop } => format!("sorted:{}:{}", axes.name(), stop.name()),
            BuilderKind::Guided { leaf, samples } => format!("guided:{leaf}:{samples}"),
        }
    }

    /// Parses `exact`, `binned` (the default bins and threshold), `binned:BINS:THRESHOLD`, `pruned`,
    /// `pruned:BINS`, `guided` ([`Self::GUIDED`]), `guided:LEAF:SAMPLES`, `sorted` ([`Self::SORTED`]) or
    /// `sorted:longest|all:inside|cheaper`.
    pub fn parse(s: &str) -> Result<BuilderKind, String> {
        let parts: Vec<&str> = s.split(':').collect();
        let num = |t: &str| t.parse::<u32>().map_err(|_| format!("builder {s}: '{t}' is not a count"));
        let b = match parts.as_slice() {
            ["exact"] => BuilderKind::Exact,
            ["binned"] => BuilderKind::BINNED,
            ["binned", b, t] => BuilderKind::Binned { bins: num(b)?, threshold: num(t)? },
            ["pruned"] => BuilderKind::PRUNED,
            ["pruned", b] => BuilderKind::Pruned { bins: num(b)? },
            ["sorted"] => BuilderKind::SORTED,
            ["guided"] => BuilderKind::GUIDED,
            ["guided", l, n] => BuilderKind::Guided { leaf: num(l)?, samples: num(n)? },
            ["sorted", a, t] => {
                let axes = match *a {
                    "longest" => SortedAxes::Longest,
                    "all" => SortedAxes::All,
                    _ => return Err(format!("builder {s}: axes '{a}' is not longest or all")),
                };
                let stop = match *t {
                    "inside" => SortedStop::Inside,
                    "cheaper" => SortedStop::Cheaper,
                    _ => return Err(format!("builder {s}: stop '{t}' is not inside or cheaper")),
                };
                BuilderKind::Sorted { axes, stop }
            }
            _ => {
                return Err(format!(
                    "builder {s}: expected exact, binned, binned:BINS:THRESHOLD, pruned, pruned:BINS, guided, \
                     guided:LEAF:SAMPLES, sorted or sorted:longest|all:inside|cheaper"
                ));
            }
        };
        b.validate()?;
        Ok(b)
    }

    /// Checks the bin count; returns a message naming the bad value.
    pub fn validate(&self) -> Result<(), String> {
        if let BuilderKind::Binned { bins, .. } | BuilderKind::Pruned { bins } = *self
            && !(2..=Self::MAX_BINS).contains(&bins)
        {
            return Err(format!("bins must be in 2..={}, got {bins}", Self::MAX_BINS));
        }
        if let BuilderKind::Guided { leaf, samples } = *self
            && !(samples >= 1 && leaf >= samples)
        {
            return Err(format!("guided builder: need 1 <= samples <= leaf, got leaf {leaf}, samples {samples}"));
        }
        Ok(())
    }
}

/// Settings of the SAH k-d tree builder, each as in pbrt-v3's `KdTreeAccel` constructor, and the
/// split search.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BuildParams {
    /// Estimated cost of one traversal step.
    pub trav_cost: f32,
    /// Estimated cost of one primitive intersection.
    pub isect_cost: f32,
    /// Fraction of the cost saved when one side of a split is empty (0..1).
    pub empty_bonus: f32,
    /// Depth limit: a node at this depth becomes a leaf.
    pub max_depth: MaxDepth,
    /// A node with at most this many primitives becomes a leaf.
    pub leaf_size: u32,
    /// A leaf is made once this many splits on the path from the root cost more than a leaf
    /// (pbrt's `badRefines == 3`). 1 means: leaf as soon as no split beats a leaf.
    pub max_bad_refines: u32,
    /// How splits are found (results written before this field existed read as `exact`).
    #[serde(default)]
    pub builder: BuilderKind,
}

/// Named parameter sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// pbrt-v3's KdTreeAccel: isect 80, trav 1, empty bonus 0.5, leaf at 1, depth 8 + 1.3 log2 N.
    Pbrt,
    /// The thesis's own builder (section 4.3.1): sorted points, index splits, leaf at 1..32, depth 50.
    //
    // [`BuilderKind::SORTED`]: points sorted per axis, splits at an index (no child empty), (1 - eb) on
    // every split, leaf at 1..=32 points or depth 50, two retries on the other axes; costs fitted to its
    // BMW (docs/THESIS.md).
    Thesis,
    /// pbrt's builder with the thesis's depth 50 and leaf 32 (`thesis` until 2026-12-17).
    //
    // The Wald-Havran sweep, the empty bonus only for an empty side, leaf as soon as no split on any
    // axis beats a leaf; isect 1, trav 1, empty bonus 0.5.
    #[cfg_attr(feature = "clap", value(name = "thesis-pbrt"))]
    #[serde(rename = "thesis-pbrt")]
    ThesisPbrt,
    /// The thesis's builder with the bounds that reproduce its node counts: leaf at 1, depth 19.
    //
    // Not what its text says (leaf at 1..32, depth 50), but the variant of `thesis` whose trees match
    // its Figures 5-8 on the BMW (nodes within 15% at 100, 50, 10 and 1%, floor(log2 nodes) + 1 equal to
    // its levels at 9 of 11 percents; docs/THESIS.md); costs fitted there.
    #[cfg_attr(feature = "clap", value(name = "thesis-fit"))]
    #[serde(rename = "thesis-fit")]
    ThesisFit,
    /// Tuned to our kernel: isect 0.25, trav 1, leaf at 16, the guided builder; the fastest rays.
    //
    // `kdsample calibrate` measured a node visit at about 4.6x a triangle test (4-wide SIMD leaf test,
    // so a leaf of a few triangles costs about one), hence a low isect cost and fat leaves;
    // `crates/kdsample-cli/examples/preset_sweep.rs` then picked the setting among isect {0.25, 1, 4} x
    // leaf {4..32} x bad refines {1, 3} with the least primary + shadow time per ray on dragon, mansion,
    // mountain and Iceland (one run, 2026-12-14, A/B against `pbrt`): 0.65-0.97x the `pbrt` preset's
    // time per ray (geometric mean 0.75x), build work 0.94x (limit 1.2x); empty bonus 0.5, pbrt's depth
    // rule, leaf as soon as no split beats a leaf. Since 2026-12-17 it builds with the pruned builder
    // ([`BuilderKind::PRUNED`]: the exact builder's tree in about half its time), and since issue 38
    // with the guided builder ([`BuilderKind::GUIDED`]: a 3% sample decides the top, the pruned builder
    // the bottoms; docs/BUILD.md); `pbrt` and `thesis-pbrt` keep the Wald-Havran sweep, as references.
    Fast,
}

impl Preset {
    /// Every preset, in the order `--help` lists them.
    pub const ALL: [Preset; 5] = [Preset::Pbrt, Preset::Thesis, Preset::ThesisPbrt, Preset::ThesisFit, Preset::Fast];

    pub fn name(self) -> &'static str {
        match self {
            Preset::Pbrt => "pbrt",
            Preset::Thesis => "thesis",
            Preset::ThesisPbrt => "thesis-pbrt",
            Preset::ThesisFit => "thesis-fit",
            Preset::Fast => "fast",
        }
    }

    /// The preset named `name` ([`Self::name`]), if any.
    pub fn from_name(name: &str) -> Option<Preset> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }
}

impl BuildParams {
    pub fn preset(p: Preset) -> Self {
        match p {
            Preset::Pbrt => BuildParams {
                trav_cost: 1.0,
                isect_cost: 80.0,
                empty_bonus: 0.5,
                max_depth: MaxDepth::Pbrt,
                leaf_size: 1,
                max_bad_refines: 3,
                builder: BuilderKind::Exact,
            },
            // See docs/THESIS.md for how the costs were fitted.
            Preset::Thesis => BuildParams {
                trav_cost: 4.1,
                isect_cost: 0.038,
                empty_bonus: 0.5,
                max_depth: MaxDepth::Fixed(50),
                leaf_size: 32,
                max_bad_refines: 1,
                builder: BuilderKind::SORTED,
            },
            // See docs/THESIS.md: the best-fitting variant and its least-squares costs.
            Preset::ThesisFit => BuildParams {
                trav_cost: 3.0,
                isect_cost: 0.099,
                max_depth: MaxDepth::Fixed(19),
                leaf_size: 1,
                ..BuildParams::preset(Preset::Thesis)
            },
            // The `thesis` preset until 2026-12-17 (isect 1 since 2026-12-14, before: pbrt's 80).
            Preset::ThesisPbrt => BuildParams {
                isect_cost: 1.0,
                max_depth: MaxDepth::Fixed(50),
                leaf_size: 32,
                max_bad_refines: 1,
                ..BuildParams::preset(Preset::Pbrt)
            },
            // See `Preset::Fast` for how these were chosen.
            Preset::Fast => BuildParams {
                trav_cost: 1.0,
                isect_cost: 0.25,
                empty_bonus: 0.5,
                max_depth: MaxDepth::Pbrt,
                leaf_size: 16,
                max_bad_refines: 1,
                builder: BuilderKind::GUIDED,
            },
        }
    }

    /// pbrt-v3's KdTreeAccel ([`Preset::Pbrt`]), the default.
    pub fn pbrt() -> Self {
        Self::preset(Preset::Pbrt)
    }

    /// The thesis's builder ([`Preset::Thesis`]).
    pub fn thesis() -> Self {
        Self::preset(Preset::Thesis)
    }

    /// Tuned to our traversal kernel ([`Preset::Fast`]): the fastest rays.
    pub fn fast() -> Self {
        Self::preset(Preset::Fast)
    }

    /// The depth limit for a build over `n` primitives, clamped to what traversal supports.
    pub fn max_depth_for(&self, n: usize) -> u32 {
        let d = match self.max_depth {
            MaxDepth::Fixed(d) => d,
            MaxDepth::Pbrt => {
                let log2 = if n == 0 { 0 } else { usize::BITS - 1 - n.leading_zeros() };
                (8.0 + 1.3 * log2 as f32).round() as u32
            }
        };
        d.min(MAX_SUPPORTED_DEPTH)
    }

    /// Checks that the costs make sense; returns a message naming the bad field.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.trav_cost.is_finite() && self.trav_cost >= 0.0) {
            return Err(format!("traversal cost must be finite and >= 0, got {}", self.trav_cost));
        }
        if !(self.isect_cost.is_finite() && self.isect_cost > 0.0) {
            return Err(format!("intersection cost must be finite and > 0, got {}", self.isect_cost));
        }
        if !(0.0..=1.0).contains(&self.empty_bonus) {
            return Err(format!("empty bonus must be in [0, 1], got {}", self.empty_bonus));
        }
        if self.max_bad_refines == 0 {
            return Err("bad refines must be >= 1".into());
        }
        self.builder.validate()?;
        if let MaxDepth::Fixed(d) = self.max_depth
            && d > MAX_SUPPORTED_DEPTH
        {
            return Err(format!("max depth must be <= {MAX_SUPPORTED_DEPTH}, got {d}"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pbrt_depth_rule_matches_pbrt_v3() {
        // pbrt-v3: maxDepth = std::round(8 + 1.3f * Log2Int(int64_t(p.size())))
        assert_eq!(BuildParams::pbrt().max_depth_for(871_414), 33);
        assert_eq!(BuildParams::pbrt().max_depth_for(1), 8);
        assert_eq!(BuildParams::pbrt().max_depth_for(1024), 21);
        assert_eq!(BuildParams::thesis().max_depth_for(10), 50);
    }

    #[test]
    fn presets_validate() {
        assert!(BuildParams::pbrt().validate().is_ok());
        assert!(BuildParams::thesis().validate().is_ok());
        let bad = BuildParams { empty_bonus: 1.5, ..BuildParams::pbrt() };
        assert!(bad.validate().unwrap_err().contains("empty bonus"));
    }
}
