//! The thesis's experiment as one command: sampled builds over scenes x kinds x modes (refill, refine) x
//! percents x seeds, written as CSV/JSON rows (atomically, after every row, so Ctrl-C loses nothing), then
//! a report with plots.

pub mod analysis;
pub mod context;
pub mod format;
pub mod full_build;
pub mod markdown;
pub mod plot;
pub mod report;
pub mod report_data;
pub mod summary;
pub mod trace;
// Shards, merge and kill-safe runs (issue 14).
pub mod lock;
pub mod shard;

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use crate::progress::Progress;
use anyhow::{Context, Result, bail};
use full_build::FullBuild;
use serde::{Deserialize, Serialize};
use shard::Shard;

use kdsample::kdtree::{BuildParams, KdTree, Preset, TriangleAccel};
use kdsample::sample::{DepthFrom, Mode, PrimSet, SampleSpec};
use kdsample::scene::{PrimKind, Scene, builtin, detect_format, open_scene};
use trace::TraceRays;

/// The thesis's 11 percentages.
pub const THESIS_PERCENTS: [f64; 11] = [100.0, 50.0, 40.0, 30.0, 20.0, 10.0, 5.0, 4.0, 3.0, 2.0, 1.0];

/// Default scenes: four built-ins of graded size and different character, sized so the default run
/// (11 percents x 3 seeds x 2 kinds) takes a few minutes on a 2-core machine.
pub use crate::output::{tmp_path, write_atomic};

pub const DEFAULT_SCENES: [&str; 4] =
    ["builtin:mountain:9", "builtin:sphereflake:3", "builtin:tetra:9", "builtin:city:60"];

/// `--quick` scenes: small versions of the same four (the run: 92 s on two cores, 2026-12-23).
pub const QUICK_SCENES: [&str; 4] =
    ["builtin:mountain:7", "builtin:sphereflake:2", "builtin:tetra:6", "builtin:city:8"];

/// `--quick` percentages.
pub const QUICK_PERCENTS: [f64; 6] = [100.0, 50.0, 20.0, 10.0, 5.0, 1.0];

/// Default side of the standard view (pixels) whose rays are traced through every triangle tree.
pub const RAY_VIEW_SIZE: u32 = 192;

/// Largest `--ray-view` side accepted (4096^2 primary rays per tree is already far beyond a sweep's budget).
pub const MAX_RAY_VIEW: u32 = 4096;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum KindSel {
    Points,
    Triangles,
    /// Points and triangles.
    Both,
    /// Three points per triangle, duplicates kept (the thesis's point set).
    Corners,
}

impl KindSel {
    fn kinds(self) -> Vec<PrimKind> {
        match self {
            KindSel::Points => vec![PrimKind::Points],
            KindSel::Triangles => vec![PrimKind::Triangles],
            KindSel::Both => vec![PrimKind::Points, PrimKind::Triangles],
            KindSel::Corners => vec![PrimKind::Corners],
        }
    }
}

/// Flags of `kdsample experiment`.
#[derive(clap::Args, Clone, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    pub command: Option<ExperimentCommand>,
    #[allow(rustdoc::broken_intra_doc_links)] // `[:SIZE]` is help text, not a link
    /// Mesh files or builtin:NAME[:SIZE] (default: four built-in scenes of graded size).
    pub scenes: Vec<String>,
    /// Primitive kinds (default: triangles when every scene is a file, else both).
    #[arg(long, value_enum)]
    pub kind: Option<KindSel>,
    /// What follows the refill: refill (the thesis's method) or refine; each row runs once per mode.
    #[arg(long, value_enum, value_delimiter = ',', num_args = 1.., default_values = ["refill", "refine"])]
    pub modes: Vec<Mode>,
    /// Full builds to weigh too: exact, pruned, binned, embree-medium, embree-high or none (default: see --help).
    ///
    /// Default: pruned, and embree-medium,embree-high when kdsample is built with `--features embree`.
    #[arg(long, value_name = "B", value_delimiter = ',', num_args = 1..)]
    pub full_builders: Vec<String>,
    /// Sample percentages, each in (0, 100] (default: the thesis's 11).
    #[arg(long, value_delimiter = ',', num_args = 1..)]
    pub percents: Vec<f64>,
    /// Seeds per percentage (seeds 1..=K).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Preset for every kind (default: thesis for points; for triangles fast on files alone, else pbrt).
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
    /// Primitive count for count-dependent depth rules.
    #[arg(long, value_enum, default_value_t = DepthFrom::Sample)]
    pub depth_from: DepthFrom,
    /// Output directory.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Keep the rows already in OUT/results.csv and run only the missing ones.
    #[arg(long)]
    pub resume: bool,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Small scenes and 6 percentages: about 1 1/2 min on two cores.
    #[arg(long)]
    pub quick: bool,
    /// Rays to trace with the tree, for recommendation (b) (default: one 1024x1024 image plus shadow rays).
    #[arg(long, default_value_t = DEFAULT_RAY_BUDGET)]
    pub ray_budget: f64,
    /// Side in pixels of the standard view traced through every triangle tree (0: no tracing).
    #[arg(long, default_value_t = RAY_VIEW_SIZE)]
    pub ray_view: u32,
    /// The traced view: auto (the scene's camera, else the standard view), standard, camera, or ten numbers.
    #[arg(long, default_value = "auto", value_name = "VIEW")]
    pub view: crate::render::view::ViewChoice,
    /// Up axis of the standard view (asks for the standard view even when a scene has a camera).
    #[arg(long, value_enum)]
    pub up: Option<crate::render::view::Up>,
    /// Build-only sweep: trace no rays and draw no heatmaps (as --ray-view 0); SAH costs only.
    #[arg(long)]
    pub no_trace: bool,
    /// Least tracing per tree in seconds, until its median is known to 2% (0: two passes; default: 0.2).
    ///
    /// The default is $KDSAMPLE_MIN_TRACE_SECONDS where set (scripted runs that check outputs, not times).
    #[arg(long, value_name = "S")]
    pub min_trace_seconds: Option<f64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run only shard K of N of the rows (then `kdsample experiment merge OUT DIR...`).
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,
    /// Print how the rows would be dealt to N shards (rows and expected cost per shard); run nothing.
    #[arg(long, value_name = "N", conflicts_with_all = ["shard", "resume"])]
    pub plan: Option<usize>,
}

/// Subcommands of `kdsample experiment`.
#[derive(clap::Subcommand, Clone, Debug)]
pub enum ExperimentCommand {
    /// Merge the output folders of one run's shards (`--shard K/N`) into OUT: the files of a single run.
    Merge {
        /// Output folder of the merged run.
        out: PathBuf,
        /// The shards' output folders.
        #[arg(required = true, num_args = 1..)]
        shards: Vec<PathBuf>,
        /// No notes beyond errors.
        #[arg(long)]
        quiet: bool,
    },
}

/// One finished sampled build: a row of results.csv (column names are a stable interface).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub scene: String,
    pub kind: String,
    pub preset: String,
    pub percent: f64,
    pub seed: u64,
    pub depth_from: String,
    pub primitives: usize,
    pub sample_size: usize,
    pub nodes: usize,
    pub inner_nodes: usize,
    pub leaves: usize,
    pub leaves_one_prim: usize,
    pub empty_leaves: usize,
    pub max_depth: u32,
    pub max_depth_limit: u32,
    pub prim_refs: usize,
    pub sah_cost: f64,
    pub memory_bytes: usize,
    pub sample_seconds: f64,
    pub build_seconds: f64,
    pub refill_seconds: f64,
    pub cost_seconds: f64,
    pub total_seconds: f64,
    /// Measured mean seconds per ray (all threads) of the standard view's primary and shadow rays; empty for
    /// points.
    pub ray_seconds: Option<f64>,
    /// Primary rays of the standard view: count, hit fraction, Mrays/s (1 thread, all), nodes and tests per ray,
    /// measured cost `trav * nodes + isect * tests` per ray. Empty for points and untraced rows.
    #[serde(default)]
    pub primary_rays: Option<usize>,
    #[serde(default)]
    pub primary_hit_fraction: Option<f64>,
    #[serde(default)]
    pub primary_mrays_1t: Option<f64>,
    #[serde(default)]
    pub primary_mrays: Option<f64>,
    #[serde(default)]
    pub primary_nodes_per_ray: Option<f64>,
    #[serde(default)]
    pub primary_tests_per_ray: Option<f64>,
    #[serde(default)]
    pub primary_measured_cost: Option<f64>,
    /// Shadow rays, one per primary hit (a hit is a blocked ray): the same seven columns.
    #[serde(default)]
    pub shadow_rays: Option<usize>,
    #[serde(default)]
    pub shadow_hit_fraction: Option<f64>,
    #[serde(default)]
    pub shadow_mrays_1t: Option<f64>,
    #[serde(default)]
    pub shadow_mrays: Option<f64>,
    #[serde(default)]
    pub shadow_nodes_per_ray: Option<f64>,
    #[serde(default)]
    pub shadow_tests_per_ray: Option<f64>,
    #[serde(default)]
    pub shadow_measured_cost: Option<f64>,
    /// Cosine-weighted diffuse bounce rays, one per primary hit: the same seven columns.
    #[serde(default)]
    pub bounce_rays: Option<usize>,
    #[serde(default)]
    pub bounce_hit_fraction: Option<f64>,
    #[serde(default)]
    pub bounce_mrays_1t: Option<f64>,
    #[serde(default)]
    pub bounce_mrays: Option<f64>,
    #[serde(default)]
    pub bounce_nodes_per_ray: Option<f64>,
    #[serde(default)]
    pub bounce_tests_per_ray: Option<f64>,
    #[serde(default)]
    pub bounce_measured_cost: Option<f64>,
    /// Measured cost per ray over all three types' rays together.
    #[serde(default)]
    pub measured_cost: Option<f64>,
    /// Wall seconds to trace all three types' rays once, on 1 thread and on all threads.
    #[serde(default)]
    pub trace_seconds_1t: Option<f64>,
    #[serde(default)]
    pub trace_seconds: Option<f64>,
    /// Measured mean seconds per ray (all threads) over all three types: the recommendation's t_ray.
    #[serde(default)]
    pub seconds_per_ray: Option<f64>,
    /// The pipeline's mode, `refill` or `refine` (a results.csv written before modes existed reads as
    /// `refill`, the only method it could hold).
    #[serde(default = "refill_name")]
    pub mode: String,
    /// Building on the refilled leaves, and how many leaves were built on (0 in refill mode and at 100%).
    #[serde(default)]
    pub refine_seconds: f64,
    #[serde(default)]
    pub refined_leaves: usize,
    /// The refine mode's top rule (`TopRule::name`), empty in refill mode.
    #[serde(default)]
    pub top_rule: String,
    /// Peak resident memory of the process during this row's sampled build (bytes, from the OS: VmHWM,
    /// reset before the build through /proc/self/clear_refs where allowed, else the process's peak so
    /// far; see results.json's `context.peak_rss`). Memory the allocator kept from earlier rows counts
    /// too: it bounds the row's need rather than isolating it. Empty where the OS does not say.
    #[serde(default)]
    pub peak_rss_bytes: Option<u64>,
    /// The tree's SAH cost under the named cost models of `kdsample::kdtree::stats::COST_MODELS` (the same
    /// numbers as `build --json`'s `sah_costs`): pbrt-v3 1:80, pbrt-v4 1:5, Mitsuba 15:20 and the calibrated
    /// kernel's ns per node and per test. Empty in rows written before these columns existed.
    #[serde(default)]
    pub sah_pbrt_v3: Option<f64>,
    #[serde(default)]
    pub sah_pbrt_v4: Option<f64>,
    #[serde(default)]
    pub sah_mitsuba: Option<f64>,
    #[serde(default)]
    pub sah_calibrated: Option<f64>,
    /// The split search that built the tree (`BuilderKind::name`: exact, pruned:64, binned:64:2048). A
    /// row written before this column existed reads as its preset's builder.
    #[serde(default)]
    pub builder: String,
    /// How the all-threads trace time was measured ([`trace::TimingPolicy`]): timing samples (each every
    /// ray type once) and their relative spread, the noise of `seconds_per_ray`. Empty untraced.
    #[serde(default)]
    pub trace_samples: Option<usize>,
    #[serde(default)]
    pub trace_spread: Option<f64>,
    /// This tree's all-threads time over the scene's reference tree's (its first traced tree), sample by
    /// sample in turn ([`trace::Reference`]); the times above are this ratio times the reference's first
    /// measurement. Empty for the reference itself and untraced rows.
    #[serde(default)]
    pub trace_reference_ratio: Option<f64>,
}

/// The mode of a full build by one of `--full-builders` (an alternative to sampling in the verdict).
pub const FULL_MODE: &str = "full";

/// The builder of a preset by the preset's name in results.csv (None for an unknown name).
pub fn preset_builder_name(preset: &str) -> Option<String> {
    Preset::from_name(preset).map(|p| BuildParams::preset(p).builder.name())
}

/// The mode of a row written before the `mode` column existed.
fn refill_name() -> String {
    Mode::Refill.name().into()
}

/// A mode by its name in results.csv.
pub fn mode_named(name: &str) -> Option<Mode> {
    [Mode::Refill, Mode::Refine].into_iter().find(|m| m.name() == name)
}

impl Row {
    /// One ray type's columns, in the order of [`summary::RAY_COLUMNS`] (the one place that maps ray
    /// types to this row's fields; summary.csv and the report go through it).
    pub fn ray_columns(&self, t: trace::RayType) -> [Option<f64>; 7] {
        let c = |rays: Option<usize>, hf, m1, m, n, te, mc| [rays.map(|x| x as f64), hf, m1, m, n, te, mc];
        match t {
            trace::RayType::Primary => c(
                self.primary_rays,
                self.primary_hit_fraction,
                self.primary_mrays_1t,
                self.primary_mrays,
                self.primary_nodes_per_ray,
                self.primary_tests_per_ray,
                self.primary_measured_cost,
            ),
            trace::RayType::Shadow => c(
                self.shadow_rays,
                self.shadow_hit_fraction,
                self.shadow_mrays_1t,
                self.shadow_mrays,
                self.shadow_nodes_per_ray,
                self.shadow_tests_per_ray,
                self.shadow_measured_cost,
            ),
            trace::RayType::Bounce => c(
                self.bounce_rays,
                self.bounce_hit_fraction,
                self.bounce_mrays_1t,
                self.bounce_mrays,
                self.bounce_nodes_per_ray,
                self.bounce_tests_per_ray,
                self.bounce_measured_cost,
            ),
        }
    }

    fn key(&self) -> RowKey {
        (
            self.scene.clone(),
            self.kind.clone(),
            self.preset.clone(),
            self.builder.clone(),
            self.mode.clone(),
            self.percent.to_bits(),
            self.seed,
        )
    }

    /// Whether the row has everything `plan` measures (a resumed row without rays is run again).
    fn complete_for(&self, plan: &Plan) -> bool {
        self.kind != PrimKind::Triangles.to_string() || !plan.trace() || self.seconds_per_ray.is_some()
    }

    /// Empties the node and test counts and the costs made of them (an Embree row: Embree counts nothing).
    #[cfg_attr(not(feature = "embree"), allow(dead_code))]
    fn clear_counts(&mut self) {
        for t in [&mut self.primary_nodes_per_ray, &mut self.primary_tests_per_ray, &mut self.primary_measured_cost] {
            *t = None;
        }
        for t in [&mut self.shadow_nodes_per_ray, &mut self.shadow_tests_per_ray, &mut self.shadow_measured_cost] {
            *t = None;
        }
        for t in [&mut self.bounce_nodes_per_ray, &mut self.bounce_tests_per_ray, &mut self.bounce_measured_cost] {
            *t = None;
        }
        self.measured_cost = None;
    }

    /// Fills the ray columns from a measurement with the tree's costs `trav` and `isect`.
    fn set_trace(&mut self, (m, timing): &trace::Measure, trav: f64, isect: f64) {
        let [p, s, b] = m;
        self.trace_samples = Some(timing.samples);
        self.trace_spread = Some(timing.spread);
        self.trace_reference_ratio = timing.reference_ratio;
        self.primary_rays = Some(p.rays);
        self.primary_hit_fraction = Some(p.hit_fraction());
        self.primary_mrays_1t = Some(p.mrays(p.seconds_1t));
        self.primary_mrays = Some(p.mrays(p.seconds));
        self.primary_nodes_per_ray = Some(p.nodes_per_ray());
        self.primary_tests_per_ray = Some(p.tests_per_ray());
        self.primary_measured_cost = Some(p.measured_cost(trav, isect));
        self.shadow_rays = Some(s.rays);
        self.shadow_hit_fraction = Some(s.hit_fraction());
        self.shadow_mrays_1t = Some(s.mrays(s.seconds_1t));
        self.shadow_mrays = Some(s.mrays(s.seconds));
        self.shadow_nodes_per_ray = Some(s.nodes_per_ray());
        self.shadow_tests_per_ray = Some(s.tests_per_ray());
        self.shadow_measured_cost = Some(s.measured_cost(trav, isect));
        self.bounce_rays = Some(b.rays);
        self.bounce_hit_fraction = Some(b.hit_fraction());
        self.bounce_mrays_1t = Some(b.mrays(b.seconds_1t));
        self.bounce_mrays = Some(b.mrays(b.seconds));
        self.bounce_nodes_per_ray = Some(b.nodes_per_ray());
        self.bounce_tests_per_ray = Some(b.tests_per_ray());
        self.bounce_measured_cost = Some(b.measured_cost(trav, isect));
        let all = trace::TypeMeasure {
            rays: p.rays + s.rays + b.rays,
            hits: p.hits + s.hits + b.hits,
            seconds_1t: p.seconds_1t + s.seconds_1t + b.seconds_1t,
            seconds: p.seconds + s.seconds + b.seconds,
            counters: {
                let mut c = p.counters;
                c += s.counters;
                c += b.counters;
                c
            },
        };
        self.measured_cost = Some(all.measured_cost(trav, isect));
        self.trace_seconds_1t = Some(all.seconds_1t);
        self.trace_seconds = Some(all.seconds);
        let per = |secs: f64, n: usize| if n == 0 { None } else { Some(secs / n as f64) };
        self.seconds_per_ray = per(all.seconds, all.rays);
        self.ray_seconds = per(p.seconds + s.seconds, p.rays + s.rays);
    }
}

/// scene, kind, preset, builder, mode, percent's bits, seed.
type RowKey = (String, String, String, String, String, u64, u64);

/// One build of a scene's plan: a sampled build in a mode, or (`builder` set) a full build by another
/// builder than the preset's, or Embree's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Job {
    pub kind: PrimKind,
    pub mode: Mode,
    pub percent: f64,
    pub seed: u64,
    pub builder: Option<FullBuild>,
}

impl Job {
    /// The mode's name in results.csv: the sample mode's, or [`FULL_MODE`].
    pub fn mode_name(&self) -> &'static str {
        if self.builder.is_some() { FULL_MODE } else { self.mode.name() }
    }
}

/// The resolved run: scenes, kinds, modes, percents, seeds, presets and where to write.
#[derive(Clone, Debug, Serialize)]
pub struct Plan {
    pub scenes: Vec<String>,
    pub kinds: Vec<PrimKind>,
    pub modes: Vec<Mode>,
    /// The extra full builds ([`Job::builder`]), before removing each kind's own builder.
    pub full_builders: Vec<FullBuild>,
    pub percents: Vec<f64>,
    pub seeds: u64,
    pub points_preset: Preset,
    pub triangles_preset: Preset,
    pub depth_from: DepthFrom,
    pub ray_budget: f64,
    pub ray_view: u32,
    /// `--view` and `--up`: each scene's traced view.
    pub view: crate::render::view::ViewSpec,
    pub no_trace: bool,
    pub out: PathBuf,
    pub resume: bool,
    pub quiet: bool,
    pub quick: bool,
    /// This invocation's shard of the rows (None: all of them).
    pub shard: Option<Shard>,
    /// How long each tree's rays are timed.
    pub timing: trace::TimingPolicy,
}

/// The least tracing per tree: `--min-trace-seconds`, else `$KDSAMPLE_MIN_TRACE_SECONDS` (for scripted
/// runs that check outputs, not times: 0 takes two passes), else 0.2 s; in 0..=60.
fn min_trace_seconds(flag: Option<f64>) -> Result<f64> {
    const VAR: &str = "KDSAMPLE_MIN_TRACE_SECONDS";
    let (s, from) = match (flag, std::env::var(VAR)) {
        (Some(s), _) => (s, "--min-trace-seconds".to_string()),
        (None, Ok(v)) => {
            (v.trim().parse().map_err(|_| anyhow::anyhow!("{VAR}={v:?} is not a number"))?, VAR.to_string())
        }
        (None, Err(_)) => (trace::TimingPolicy::DEFAULT.min_seconds, String::new()),
    };
    if !(s.is_finite() && (0.0..=60.0).contains(&s)) {
        bail!("{from} must be in 0..=60, got {s}");
    }
    Ok(s)
}

/// Whether every scene is a user's file: then `--kind` defaults to triangles (a user's rays hit its
/// surface; nobody asked about its vertices) and the triangles' preset to `fast` (the saving is measured
/// against the fastest full build we have). A run that names a built-in keeps the thesis's two kinds
/// and presets, whose tables it sets beside the thesis's.
fn files_only(scenes: &[String]) -> bool {
    scenes.iter().all(|s| !s.starts_with("builtin:"))
}

impl Plan {
    /// Validates the flags and every scene spec (existence, format, built-in name and size) before any work.
    pub fn from_args(a: &ExperimentArgs) -> Result<Plan> {
        let scenes: Vec<String> = if !a.scenes.is_empty() {
            a.scenes.clone()
        } else if a.quick {
            QUICK_SCENES.iter().map(|s| s.to_string()).collect()
        } else {
            DEFAULT_SCENES.iter().map(|s| s.to_string()).collect()
        };
        for s in &scenes {
            check_scene_spec(s)?;
        }
        let mut seen = HashSet::new();
        if let Some(dup) = scenes.iter().find(|s| !seen.insert(s.as_str())) {
            bail!("scene {dup} is given twice");
        }
        let percents: Vec<f64> = if !a.percents.is_empty() {
            a.percents.clone()
        } else if a.quick {
            QUICK_PERCENTS.to_vec()
        } else {
            THESIS_PERCENTS.to_vec()
        };
        for &p in &percents {
            if !(p.is_finite() && p > 0.0 && p <= 100.0) {
                bail!("--percents: {p} is not in (0, 100]");
            }
        }
        let mut seen = HashSet::new();
        if let Some(dup) = percents.iter().find(|p| !seen.insert(p.to_bits())) {
            bail!("--percents: {dup} is given twice");
        }
        let modes = if a.modes.is_empty() { vec![Mode::Refill, Mode::Refine] } else { a.modes.clone() };
        let mut seen = HashSet::new();
        if let Some(dup) = modes.iter().find(|m| !seen.insert(**m)) {
            bail!("--modes: {} is given twice", dup.name());
        }
        let mut full_builders: Vec<FullBuild> = Vec::new();
        for b in &a.full_builders {
            if b == "none" {
                continue;
            }
            let b = FullBuild::parse(b).map_err(|e| anyhow::anyhow!("--full-builders: {e}"))?;
            if full_builders.contains(&b) {
                bail!("--full-builders: {} is given twice", b.name());
            }
            full_builders.push(b);
        }
        if a.full_builders.is_empty() {
            full_builders = FullBuild::defaults();
        }
        if a.seeds == 0 {
            bail!("--seeds must be at least 1");
        }
        if a.ray_view > MAX_RAY_VIEW {
            bail!("--ray-view: {} is more than {MAX_RAY_VIEW} pixels a side", a.ray_view);
        }
        let min_trace_seconds = min_trace_seconds(a.min_trace_seconds)?;
        if !(a.ray_budget.is_finite() && a.ray_budget >= 0.0) {
            bail!("--ray-budget must be a finite number >= 0, got {}", a.ray_budget);
        }
        let files = files_only(&scenes);
        let kinds = a.kind.unwrap_or(if files { KindSel::Triangles } else { KindSel::Both }).kinds();
        Ok(Plan {
            scenes,
            kinds,
            modes,
            full_builders,
            percents,
            seeds: a.seeds,
            points_preset: a.preset.unwrap_or(Preset::Thesis),
            triangles_preset: a.preset.unwrap_or(if files { Preset::Fast } else { Preset::Pbrt }),
            depth_from: a.depth_from,
            ray_budget: a.ray_budget,
            ray_view: a.ray_view,
            view: crate::render::view::ViewSpec { choice: a.view.clone(), up: a.up },
            no_trace: a.no_trace,
            out: a.out.clone(),
            resume: a.resume,
            quiet: a.quiet,
            quick: a.quick,
            shard: a.shard,
            timing: trace::TimingPolicy {
                min_seconds: min_trace_seconds,
                max_seconds: trace::TimingPolicy::DEFAULT.max_seconds.max(min_trace_seconds),
            },
        })
    }

    /// Whether triangle trees get rays traced through them (and heatmaps drawn).
    pub fn trace(&self) -> bool {
        !self.no_trace && self.ray_view > 0
    }

    pub fn preset(&self, kind: PrimKind) -> Preset {
        match kind {
            PrimKind::Points | PrimKind::Corners => self.points_preset,
            PrimKind::Triangles => self.triangles_preset,
        }
    }

    /// The full builds a kind gets besides its preset's own: Embree's for traced triangles only (its
    /// rays are what it is weighed by).
    pub fn extra_builders(&self, kind: PrimKind) -> Vec<FullBuild> {
        let own = FullBuild::Kd(BuildParams::preset(self.preset(kind)).builder);
        let embree_ok = kind == PrimKind::Triangles && self.trace();
        self.full_builders.iter().copied().filter(|b| *b != own && (embree_ok || !b.is_embree())).collect()
    }

    /// The builder name of a job's row.
    fn builder_name(&self, j: &Job) -> String {
        j.builder.unwrap_or(FullBuild::Kd(BuildParams::preset(self.preset(j.kind)).builder)).name()
    }

    /// Every build of one scene in output order: per kind, modes x percents x seeds, then the extra full
    /// builds x seeds.
    pub fn jobs(&self) -> Vec<Job> {
        let mut out = Vec::new();
        for &kind in &self.kinds {
            for &mode in &self.modes {
                for &percent in &self.percents {
                    for seed in 1..=self.seeds {
                        out.push(Job { kind, mode, percent, seed, builder: None });
                    }
                }
            }
            for b in self.extra_builders(kind) {
                for seed in 1..=self.seeds {
                    out.push(Job { kind, mode: Mode::Refill, percent: 100.0, seed, builder: Some(b) });
                }
            }
        }
        out
    }

    /// The results.csv key of a job's row on `scene`.
    pub fn key(&self, scene: &str, j: &Job) -> RowKey {
        (
            scene.to_string(),
            j.kind.to_string(),
            self.preset(j.kind).name().into(),
            self.builder_name(j),
            j.mode_name().into(),
            j.percent.to_bits(),
            j.seed,
        )
    }

    /// Number of rows a complete run has.
    pub fn row_count(&self) -> usize {
        self.scenes.len() * self.jobs().len()
    }

    /// The mode whose trees get heatmaps and whose rows fill the thesis's tables: refill when the plan
    /// runs it, else the first mode.
    pub fn thesis_mode(&self) -> Mode {
        if self.modes.contains(&Mode::Refill) { Mode::Refill } else { self.modes[0] }
    }

    /// Position of a row in the deterministic output order (scene, kind, mode, percent, seed), if the plan
    /// contains it.
    fn order(&self, r: &Row) -> Option<(usize, usize, usize, usize, u64)> {
        let s = self.scenes.iter().position(|x| *x == r.scene)?;
        let k = self.kinds.iter().position(|k| k.to_string() == r.kind && self.preset(*k).name() == r.preset)?;
        let kind = self.kinds[k];
        let (m, p) = if r.mode == FULL_MODE {
            let b = self.extra_builders(kind).iter().position(|b| b.name() == r.builder)?;
            (r.percent == 100.0).then_some((self.modes.len() + b, 0))?
        } else {
            if r.builder != BuildParams::preset(self.preset(kind)).builder.name() {
                return None;
            }
            let m = self.modes.iter().position(|m| m.name() == r.mode)?;
            (m, self.percents.iter().position(|p| p.to_bits() == r.percent.to_bits())?)
        };
        (1..=self.seeds).contains(&r.seed).then_some((s, k, m, p, r.seed))
    }
}

/// Checks a scene spec without loading it: a built-in's name and size, or a file that exists with a
/// known format.
pub fn check_scene_spec(spec: &str) -> Result<()> {
    if let Some(rest) = spec.strip_prefix("builtin:") {
        let (name, size) = rest.split_once(':').map_or((rest, None), |(n, s)| (n, Some(s)));
        let info = builtin::info(name).with_context(|| format!("scene {spec}: no built-in scene called {name:?}"))?;
        let size = match size {
            None => info.default_size,
            Some(t) => t.parse::<u32>().with_context(|| format!("scene {spec}: size {t:?} is not a whole number"))?,
        };
        if builtin::triangle_count(name, size).is_none() {
            bail!("scene {spec}: size {size} out of range {}..={}", info.min_size, info.max_size);
        }
        return Ok(());
    }
    let path = Path::new(spec);
    if !path.is_file() {
        bail!("scene {spec}: no such file");
    }
    if detect_format(path).is_none() && open_scene(path).is_err() {
        bail!(
            "scene {spec}: unknown format (expected {}, optionally .gz, or builtin:NAME[:SIZE])",
            kdsample::scene::EXTENSIONS.join(", ")
        );
    }
    Ok(())
}

/// Reads results.csv rows.
pub fn read_rows(path: &Path) -> Result<Vec<Row>> {
    let mut rd = csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let mut rows = Vec::new();
    for (i, r) in rd.deserialize().enumerate() {
        let mut r: Row = r.with_context(|| format!("{}: row {}", path.display(), i + 2))?;
        if r.builder.is_empty() {
            r.builder = preset_builder_name(&r.preset).unwrap_or_default();
        }
        rows.push(r);
    }
    Ok(rows)
}

/// Writes results.csv atomically (no rows: the header alone).
pub fn write_rows(path: &Path, rows: &[Row]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    let mut bytes = w.into_inner().context("flushing CSV")?;
    if rows.is_empty() {
        let mut h = csv::Writer::from_writer(Vec::new());
        h.serialize(Row::default())?;
        let all = h.into_inner().context("flushing CSV")?;
        bytes = all[..all.iter().position(|&b| b == b'\n').map_or(all.len(), |i| i + 1)].to_vec();
    }
    write_atomic(path, &bytes)
}

/// The scene's rays and the reference tree its later trees are timed against, both from its first
/// traced tree ([`first_traced`]).
type Traced = (TraceRays, trace::Reference);

/// Runs one sampled build and makes its row; traces the scene's rays through a triangle tree when the
/// plan traces (the first traced tree makes them and becomes the reference: `traced`). Returns the tree
/// too, for heatmaps.
fn run_row(
    scene: &Scene,
    set: &PrimSet,
    kind: PrimKind,
    plan: &Plan,
    job: &Job,
    traced: &mut Option<Traced>,
) -> Result<(Row, KdTree)> {
    let Job { mode, percent, seed, .. } = *job;
    let preset = plan.preset(kind);
    let mut params = BuildParams::preset(preset);
    if let Some(FullBuild::Kd(b)) = job.builder {
        params.builder = b;
    }
    let spec = SampleSpec { depth_from: plan.depth_from, mode, ..SampleSpec::new(percent, seed) };
    crate::memory::reset_peak_rss();
    let b = set.sampled(&params, &spec, scene.degenerate_skipped)?;
    let peak_rss_bytes = crate::memory::peak_rss_bytes();
    let (s, i) = (&b.stats, &b.info);
    let mut row = Row {
        scene: scene.name.clone(),
        kind: kind.to_string(),
        preset: preset.name().into(),
        percent,
        seed,
        depth_from: plan.depth_from.name().into(),
        primitives: s.primitives,
        sample_size: i.sample_size,
        nodes: s.nodes,
        inner_nodes: s.inner_nodes,
        leaves: s.leaves,
        leaves_one_prim: s.leaves_one_prim,
        empty_leaves: s.empty_leaves,
        max_depth: s.max_depth,
        max_depth_limit: b.tree.max_depth_limit(),
        prim_refs: s.prim_refs,
        sah_cost: s.sah_cost,
        memory_bytes: s.memory_bytes,
        sample_seconds: i.sample_seconds,
        // The experiment's rows keep the stages apart: the sample's build here, the whole in total_seconds.
        build_seconds: i.sample_build_seconds,
        refill_seconds: i.refill_seconds,
        cost_seconds: i.cost_seconds,
        total_seconds: i.total_seconds,
        mode: job.mode_name().into(),
        builder: params.builder.name(),
        refine_seconds: i.refine_seconds,
        refined_leaves: i.refined_leaves,
        top_rule: i.top_rule.clone(),
        peak_rss_bytes,
        sah_pbrt_v3: Some(s.sah_costs.pbrt_v3),
        sah_pbrt_v4: Some(s.sah_costs.pbrt_v4),
        sah_mitsuba: Some(s.sah_costs.mitsuba),
        sah_calibrated: Some(s.sah_costs.calibrated),
        ..Row::default()
    };
    let mut tree = b.tree;
    if let PrimSet::Triangles(tris) = set
        && plan.trace()
    {
        let accel = TriangleAccel::new(tree, tris);
        let m = match traced {
            Some((rays, reference)) => {
                let m = trace::measure(&accel, rays, &plan.timing, Some(reference));
                tree = accel.into_tree();
                m
            }
            None => {
                tree = accel.tree().clone();
                let (m, t) = first_traced(scene, accel, tris, plan)?;
                *traced = Some(t);
                m
            }
        };
        row.set_trace(&m, params.trav_cost as f64, params.isect_cost as f64);
    }
    Ok((row, tree))
}

/// The scene's first traced tree `accel`: its primary hits place the scene's rays (its view's primary
/// rays, and the secondary rays from their hits), it is measured alone, and it becomes the reference.
fn first_traced(
    scene: &Scene,
    accel: TriangleAccel,
    tris: &[[glam::Vec3; 3]],
    plan: &Plan,
) -> Result<(trace::Measure, Traced)> {
    let (view, _) = trace::scene_view(scene.camera.as_ref(), &scene.bounds, &plan.view, plan.ray_view)
        .with_context(|| format!("scene {}", scene.name))?;
    let rays = TraceRays::new(&accel, tris, &view);
    let m = trace::measure(&accel, &rays, &plan.timing, None);
    let reference = trace::Reference::new(accel, &rays, &m.0);
    Ok((m, (rays, reference)))
}

/// Makes the scene's rays and reference tree from the preset's full build when no k-d row of this
/// invocation has made them yet (a resumed run whose Embree rows are all that is left), so Embree traces
/// the k-d trees' rays, timed against a k-d tree.
fn ensure_traced(scene: &Scene, set: &PrimSet, plan: &Plan, traced: &mut Option<Traced>) -> Result<()> {
    if let (None, PrimSet::Triangles(tris), true) = (&traced, set, plan.trace()) {
        let spec = SampleSpec { depth_from: plan.depth_from, ..SampleSpec::new(100.0, 1) };
        let tree = set.sampled(&BuildParams::preset(plan.preset(PrimKind::Triangles)), &spec, 0)?.tree;
        *traced = Some(first_traced(scene, TriangleAccel::new(tree, tris), tris, plan)?.1);
    }
    Ok(())
}

/// One job's row (and, for a k-d job, its tree): Embree's build by [`full_build::embree_row`], else
/// [`run_row`].
fn job_row(
    scene: &Scene,
    set: &PrimSet,
    plan: &Plan,
    job: &Job,
    traced: &mut Option<Traced>,
) -> Result<(Row, Option<KdTree>)> {
    if let Some(FullBuild::Embree(q)) = job.builder {
        ensure_traced(scene, set, plan, traced)?;
        return Ok((full_build::embree_row(scene, plan, job, q, traced.as_ref())?, None));
    }
    let (row, tree) = run_row(scene, set, job.kind, plan, job, traced)?;
    Ok((row, Some(tree)))
}

/// The percents whose seed-1 triangle trees get heatmaps: the largest (normally 100) and the smallest.
pub fn heatmap_percents(plan: &Plan) -> Vec<f64> {
    if !plan.trace() || !plan.kinds.contains(&PrimKind::Triangles) || plan.percents.is_empty() {
        return Vec::new();
    }
    let hi = plan.percents.iter().copied().fold(f64::MIN, f64::max);
    let lo = plan.percents.iter().copied().fold(f64::MAX, f64::min);
    if hi == lo { vec![hi] } else { vec![hi, lo] }
}

/// Draws a scene's heatmaps from the trees kept during its rows, building seed-1 trees that were not.
fn scene_heatmaps(scene: &Scene, plan: &Plan, set: Option<&PrimSet>, mut kept: Vec<(f64, KdTree)>) -> Result<()> {
    let own;
    let tris = match set {
        Some(PrimSet::Triangles(t)) => t,
        _ => {
            own = scene.triangle_soup();
            &own
        }
    };
    let params = BuildParams::preset(plan.preset(PrimKind::Triangles));
    let mut accels = Vec::new();
    for p in heatmap_percents(plan) {
        let tree = match kept.iter().position(|(q, _)| *q == p) {
            Some(i) => kept.swap_remove(i).1,
            None => {
                let spec =
                    SampleSpec { depth_from: plan.depth_from, mode: plan.thesis_mode(), ..SampleSpec::new(p, 1) };
                kdsample::sample::sampled_triangles(tris, &params, &spec)?.tree
            }
        };
        accels.push((p, TriangleAccel::new(tree, tris)));
    }
    let trees: Vec<(f64, u64, &TriangleAccel)> = accels.iter().map(|(p, a)| (*p, 1, a)).collect();
    let base = format!("{}_triangles", context::slug(&scene.name));
    let (view, _) = trace::scene_view(scene.camera.as_ref(), &scene.bounds, &plan.view, plan.ray_view)?;
    trace::write_heatmaps(&plan.out, &scene.name, &base, tris, &view, &trees)?;
    Ok(())
}
/// How a run ended: every row of the plan (or shard) done, or stopped by Ctrl-C after `done` of `total`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunEnd {
    Complete,
    Interrupted { done: usize, total: usize },
}

/// Runs the plan: loads each scene once, runs the missing rows in order, rewrites results.csv after each,
/// and draws each traced scene's heatmaps into OUT/plots.
pub fn run_rows(plan: &Plan) -> Result<Vec<Row>> {
    Ok(run_rows_until(plan)?.0)
}

/// The scene specs whose triangle heatmaps a complete run draws.
pub fn heatmap_scenes(plan: &Plan) -> Vec<String> {
    if heatmap_percents(plan).is_empty() { Vec::new() } else { plan.scenes.clone() }
}

/// The row whose shard draws a scene's heatmaps: seed 1 of the largest heatmap percent, triangles, the
/// thesis mode.
fn heatmap_key(plan: &Plan, scene: &str) -> Option<RowKey> {
    let percent = *heatmap_percents(plan).first()?;
    let job = Job { kind: PrimKind::Triangles, mode: plan.thesis_mode(), percent, seed: 1, builder: None };
    Some(plan.key(scene, &job))
}

/// With `--resume`, the rows of OUT/results.csv that this plan (and shard) still wants, each once and
/// complete; none otherwise.
fn resumed_rows(plan: &Plan, csv_path: &Path, mine: &HashMap<RowKey, f64>) -> Result<Vec<Row>> {
    let mut rows: Vec<Row> = Vec::new();
    if plan.resume && csv_path.exists() {
        let old = read_rows(csv_path)?;
        let n = old.len();
        rows = old.into_iter().filter(|r| plan.order(r).is_some() && mine.contains_key(&r.key())).collect();
        let mut seen = HashSet::new();
        rows.retain(|r| seen.insert(r.key()));
        let kept = rows.len();
        rows.retain(|r| r.complete_for(plan));
        if !plan.quiet {
            eprintln!(
                "resuming: {} of {} rows done ({} rows not in this plan dropped, {} without rays run again)",
                rows.len(),
                mine.len(),
                n - kept,
                kept - rows.len()
            );
        }
    }
    Ok(rows)
}

/// Whether `job`'s tree is one the scene's heatmaps are drawn from: seed 1 of a heatmap percent, the
/// thesis mode's triangles by the preset's builder.
fn draws_heatmap(plan: &Plan, job: &Job, heat: &[f64]) -> bool {
    job.builder.is_none()
        && job.kind == PrimKind::Triangles
        && job.mode == plan.thesis_mode()
        && job.seed == 1
        && heat.contains(&job.percent)
}

/// As [`run_rows`], and says whether the run was stopped early by Ctrl-C ([`lock::catch_interrupts`]):
/// the rows finished before it are written, and the rest are left for `--resume`.
pub fn run_rows_until(plan: &Plan) -> Result<(Vec<Row>, RunEnd)> {
    std::fs::create_dir_all(&plan.out).with_context(|| format!("creating {}", plan.out.display()))?;
    let csv_path = plan.out.join("results.csv");
    let mine_costs = shard::my_rows(plan);
    let mine: HashMap<RowKey, f64> = mine_costs.iter().cloned().collect();
    let mut rows = resumed_rows(plan, &csv_path, &mine)?;
    let done: HashSet<RowKey> = rows.iter().map(Row::key).collect();
    let heat = heatmap_percents(plan);
    let cost_todo: f64 = mine_costs.iter().filter(|(k, _)| !done.contains(k)).map(|(_, c)| c).sum();
    let what = match plan.shard {
        Some(s) => format!("experiment shard {s}"),
        None => "experiment".to_string(),
    };
    let mode = if plan.quiet { crate::progress::Mode::Quiet } else { crate::progress::Mode::detect() };
    let bar = Progress::weighted(&what, mine.len() as u64, "rows", mode, done.len() as u64, cost_todo);
    for scene_spec in &plan.scenes {
        if lock::interrupted() {
            break;
        }
        let todo: Vec<Job> = plan
            .jobs()
            .into_iter()
            .filter(|j| {
                let key = plan.key(scene_spec, j);
                mine.contains_key(&key) && !done.contains(&key)
            })
            .collect();
        let base = format!("{}_triangles", context::slug(scene_spec));
        // In a shard, the shard with the heatmap row draws the scene's heatmaps.
        let owns_heat = heatmap_key(plan, scene_spec).is_some_and(|k| mine.contains_key(&k));
        let need_heat = !heat.is_empty()
            && owns_heat
            && (todo.iter().any(|j| j.kind == PrimKind::Triangles) || trace::read_heatmaps(&plan.out, &base).is_none());
        if todo.is_empty() && !need_heat {
            continue;
        }
        bar.set_message(format!("{scene_spec}: loading"));
        let scene = load_scene(plan, scene_spec)?;
        let need_heat = need_heat && !scene.is_point_cloud();
        for note in &scene.notes {
            bar.println(format!("{scene_spec}: {note}"));
        }
        let mut current: Option<(PrimKind, PrimSet)> = None;
        let mut traced: Option<Traced> = None;
        let mut kept: Vec<(f64, KdTree)> = Vec::new();
        let mut stopped = false;
        for job in todo {
            let Job { kind, mode, percent, seed, .. } = job;
            if lock::interrupted() {
                stopped = true;
                break;
            }
            if current.as_ref().is_none_or(|(k, _)| *k != kind) {
                current = Some((kind, PrimSet::from_scene(&scene, kind)));
            }
            let set = &current.as_ref().expect("set just made").1;
            let what = match job.builder {
                Some(b) => format!("full build by {}", b.name()),
                None => format!("{} {percent}%", mode.name()),
            };
            bar.set_message(format!("{scene_spec} {kind} {what} seed {seed}"));
            let (row, tree) = job_row(&scene, set, plan, &job, &mut traced)?;
            if let Some(tree) = tree.filter(|_| need_heat && draws_heatmap(plan, &job, &heat)) {
                kept.push((percent, tree));
            }
            let cost = mine.get(&row.key()).copied().unwrap_or(0.0);
            rows.push(row);
            rows.sort_by_key(|r| plan.order(r));
            write_rows(&csv_path, &rows)?;
            bar.inc_cost(1, cost);
        }
        if need_heat && !stopped && !lock::interrupted() {
            bar.set_message(format!("{scene_spec}: heatmaps"));
            let set = current.as_ref().map(|c| &c.1);
            scene_heatmaps(&scene, plan, set, kept).with_context(|| format!("heatmaps of {scene_spec}"))?;
        }
    }
    bar.finish();
    rows.sort_by_key(|r| plan.order(r));
    if rows.is_empty() && !csv_path.exists() {
        // A shard with no rows (more shards than rows) still writes results.csv: the header alone.
        write_rows(&csv_path, &[])?;
    }
    let end = if lock::interrupted() && rows.len() < mine.len() {
        RunEnd::Interrupted { done: rows.len(), total: mine.len() }
    } else {
        RunEnd::Complete
    };
    Ok((rows, end))
}

/// Loads a scene for the plan's rows (a point cloud will do when no triangle rows are asked for), after
/// checking that a built-in fits; a view the scene cannot give (`--view camera` without a camera) fails
/// here, before its first build.
fn load_scene(plan: &Plan, spec: &str) -> Result<Scene> {
    let triangles = plan.kinds.contains(&PrimKind::Triangles);
    let load_kind = if triangles { PrimKind::Triangles } else { plan.kinds[0] };
    if let Some(tris) = builtin_triangles(spec) {
        check_scene_fits(plan, spec, tris, crate::memory::rss_bytes().unwrap_or(0))?;
    }
    let scene = Scene::load_as(spec, load_kind).with_context(|| format!("loading scene {spec}"))?;
    if plan.trace() && triangles {
        trace::scene_view(scene.camera.as_ref(), &scene.bounds, &plan.view, plan.ray_view)
            .with_context(|| format!("scene {spec}"))?;
    }
    Ok(scene)
}

/// Fails early when a built-in scene of `tris` triangles would not fit for one of the plan's kinds.
/// The kind with the largest estimate counts.
fn check_scene_fits(plan: &Plan, spec: &str, tris: u64, held: u64) -> Result<()> {
    let prims = |k: PrimKind| match k {
        PrimKind::Triangles => tris,
        PrimKind::Points => tris / 2,
        PrimKind::Corners => 3 * tris,
    };
    let need = |k: &PrimKind| crate::memory::build_estimate(*k, prims(*k));
    match plan.kinds.iter().max_by(|a, b| need(a).total_cmp(&need(b))) {
        Some(&k) => crate::memory::check_fits(spec, k, prims(k), held),
        None => Ok(()),
    }
}

/// The triangle count of a built-in scene spec (None for files).
fn builtin_triangles(spec: &str) -> Option<u64> {
    spec.starts_with("builtin:").then(|| shard::expected_primitives(spec) as u64)
}

/// `--ray-budget`'s default: one 1024x1024 image's primary rays and as many shadow rays.
pub const DEFAULT_RAY_BUDGET: f64 = 2.0 * 1024.0 * 1024.0;

/// The lines `experiment` ends with: files written, the verdict, the report's path.
pub fn print_written(plan: &Plan, out: &report::Outputs) {
    let in_plots = |f: &&String| std::path::Path::new(f).parent().and_then(|d| d.file_name()) == Some("plots".as_ref());
    let plots = out.written.iter().filter(in_plots).count();
    eprintln!(
        "wrote {} files to {} (report.md, results.csv, summary.csv, results.json, {plots} plots)",
        out.written.len(),
        plan.out.display()
    );
    for line in &out.verdict {
        eprintln!("{line}");
    }
    if !out.verdict.is_empty() {
        eprintln!(
            "(the ray count is --ray-budget, the rays you will trace with the tree: {:.0} by default, one \
             1024x1024 image and its shadow rays)",
            DEFAULT_RAY_BUDGET
        );
    }
    eprintln!("read {}", plan.out.join("report.md").display());
}

/// The command line that resumes this run: the arguments as given, with `--resume` added.
fn resume_command() -> String {
    let mut args: Vec<String> = std::env::args().collect();
    if !args.iter().any(|a| a == "--resume") {
        args.push("--resume".into());
    }
    args.iter()
        .map(|a| {
            if a.chars().all(|c| c.is_ascii_alphanumeric() || "-_./:,=%".contains(c)) {
                a.clone()
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// `kdsample experiment`: run, then write summary, JSON, plots and report.
pub fn run_cli(args: &ExperimentArgs) -> Result<ExitCode> {
    if let Some(ExperimentCommand::Merge { out, shards, quiet }) = &args.command {
        return shard::merge_cli(out, shards, *quiet);
    }
    let plan = Plan::from_args(args)?;
    if let Some(n) = args.plan {
        if n == 0 {
            bail!("--plan: the shard count N must be at least 1");
        }
        print!("{}", shard::plan_table(&plan, n));
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(t) = args.threads {
        if t == 0 {
            bail!("--threads must be at least 1");
        }
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global().context("setting up threads")?;
    }
    for spec in &plan.scenes {
        if let Some(tris) = builtin_triangles(spec) {
            check_scene_fits(&plan, spec, tris, 0)?;
        }
    }
    // The lock is also the output folder's write check, before any work.
    let _lock = lock::OutputLock::acquire(&plan.out)?;
    lock::catch_interrupts();
    let t0 = Instant::now();
    // A resumed run keeps the time its earlier invocations took.
    let before = if plan.resume { context::previous_wall_seconds(&plan.out) } else { 0.0 };
    let (rows, end) = run_rows_until(&plan)?;
    if let RunEnd::Interrupted { done, total } = end {
        eprintln!(
            "kdsample: interrupted: {done} of {total} rows are in {}; to finish the run:\n  {}",
            plan.out.join("results.csv").display(),
            resume_command()
        );
        return Ok(ExitCode::from(130));
    }
    let out = report::write_outputs(&plan, &rows, t0.elapsed().as_secs_f64(), before)?;
    shard::annotate_results_json(&plan, serde_json::Map::new())?;
    if !plan.quiet {
        print_written(&plan, &out);
    }
    Ok(ExitCode::SUCCESS)
}
