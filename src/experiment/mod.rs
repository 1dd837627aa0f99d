//! The thesis's experiment as one command: sampled builds over scenes x kinds x percents x seeds, written
//! as CSV/JSON rows (atomically, after every row, so Ctrl-C loses nothing), then a report with plots.

pub mod plot;
pub mod report;

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::kdtree::traverse::NoCounters;
use crate::kdtree::{BuildParams, Preset, TriangleAccel};
use crate::render::view::StandardView;
use crate::sample::{DepthFrom, PrimSet, SampleSpec};
use crate::scene::{PrimKind, Scene, builtin, detect_format};

/// The thesis's 11 percentages.
pub const THESIS_PERCENTS: [f64; 11] = [100.0, 50.0, 40.0, 30.0, 20.0, 10.0, 5.0, 4.0, 3.0, 2.0, 1.0];

/// Default scenes: four built-ins of graded size and different character, sized so the default run
/// (11 percents x 3 seeds x 2 kinds) takes a few minutes on a 2-core machine.
pub const DEFAULT_SCENES: [&str; 4] =
    ["builtin:mountain:9", "builtin:sphereflake:3", "builtin:tetra:9", "builtin:city:60"];

/// `--quick` scenes: small versions of the same four, well under a minute in all.
pub const QUICK_SCENES: [&str; 4] =
    ["builtin:mountain:7", "builtin:sphereflake:2", "builtin:tetra:6", "builtin:city:8"];

/// `--quick` percentages.
pub const QUICK_PERCENTS: [f64; 6] = [100.0, 50.0, 20.0, 10.0, 5.0, 1.0];

/// Default side of the standard view (pixels) whose rays measure each triangle tree's time per ray.
pub const RAY_VIEW_SIZE: u32 = 192;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum KindSel {
    Points,
    Triangles,
    Both,
}

impl KindSel {
    fn kinds(self) -> Vec<PrimKind> {
        match self {
            KindSel::Points => vec![PrimKind::Points],
            KindSel::Triangles => vec![PrimKind::Triangles],
            KindSel::Both => vec![PrimKind::Points, PrimKind::Triangles],
        }
    }
}

/// Flags of `kdsample experiment`.
#[derive(clap::Args, Clone, Debug)]
pub struct ExperimentArgs {
    /// Mesh files or builtin:NAME[:SIZE] (default: four built-in scenes of graded size).
    pub scenes: Vec<String>,
    /// Primitive kinds to run.
    #[arg(long, value_enum, default_value_t = KindSel::Both)]
    pub kind: KindSel,
    /// Sample percentages, each in (0, 100] (default: the thesis's 11).
    #[arg(long, value_delimiter = ',', num_args = 1..)]
    pub percents: Vec<f64>,
    /// Seeds per percentage (seeds 1..=K).
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Parameter preset for both kinds (default: thesis for points, pbrt for triangles).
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
    /// Small scenes and 6 percentages: finishes in well under a minute.
    #[arg(long)]
    pub quick: bool,
    /// Rays to trace with the tree, for recommendation (b) (default: one 1024x1024 image plus shadow rays).
    #[arg(long, default_value_t = 2.0 * 1024.0 * 1024.0)]
    pub ray_budget: f64,
    /// Side in pixels of the standard view traced to measure each triangle tree's time per ray (0: none).
    #[arg(long, default_value_t = RAY_VIEW_SIZE)]
    pub ray_view: u32,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// One finished sampled build: a row of results.csv (column names are a stable interface).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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
    /// Measured mean seconds per ray (all threads) over a reduced standard view; empty for points.
    pub ray_seconds: Option<f64>,
}

impl Row {
    fn key(&self) -> RowKey {
        (self.scene.clone(), self.kind.clone(), self.preset.clone(), self.percent.to_bits(), self.seed)
    }
}

type RowKey = (String, String, String, u64, u64);

/// The resolved run: scenes, kinds, percents, seeds, presets and where to write.
#[derive(Clone, Debug, Serialize)]
pub struct Plan {
    pub scenes: Vec<String>,
    pub kinds: Vec<PrimKind>,
    pub percents: Vec<f64>,
    pub seeds: u64,
    pub points_preset: Preset,
    pub triangles_preset: Preset,
    pub depth_from: DepthFrom,
    pub ray_budget: f64,
    pub ray_view: u32,
    pub out: PathBuf,
    pub resume: bool,
    pub quiet: bool,
    pub quick: bool,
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
        if a.seeds == 0 {
            bail!("--seeds must be at least 1");
        }
        if !(a.ray_budget.is_finite() && a.ray_budget >= 0.0) {
            bail!("--ray-budget must be a finite number >= 0, got {}", a.ray_budget);
        }
        Ok(Plan {
            scenes,
            kinds: a.kind.kinds(),
            percents,
            seeds: a.seeds,
            points_preset: a.preset.unwrap_or(Preset::Thesis),
            triangles_preset: a.preset.unwrap_or(Preset::Pbrt),
            depth_from: a.depth_from,
            ray_budget: a.ray_budget,
            ray_view: a.ray_view,
            out: a.out.clone(),
            resume: a.resume,
            quiet: a.quiet,
            quick: a.quick,
        })
    }

    pub fn preset(&self, kind: PrimKind) -> Preset {
        match kind {
            PrimKind::Points => self.points_preset,
            PrimKind::Triangles => self.triangles_preset,
        }
    }

    /// Number of rows a complete run has.
    pub fn row_count(&self) -> usize {
        self.scenes.len() * self.kinds.len() * self.percents.len() * self.seeds as usize
    }

    /// Position of a row in the deterministic output order, if the plan contains it.
    fn order(&self, r: &Row) -> Option<(usize, usize, usize, u64)> {
        let s = self.scenes.iter().position(|x| *x == r.scene)?;
        let k = self.kinds.iter().position(|k| k.to_string() == r.kind && self.preset(*k).name() == r.preset)?;
        let p = self.percents.iter().position(|p| p.to_bits() == r.percent.to_bits())?;
        (1..=self.seeds).contains(&r.seed).then_some((s, k, p, r.seed))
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
    if detect_format(path).is_none() {
        bail!("scene {spec}: unknown format (expected .obj, .ply, optionally .gz, or builtin:NAME[:SIZE])");
    }
    Ok(())
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = tmp_path(path);
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

/// `dir/.name.tmp.ext`: a temporary name that keeps the extension (plotters picks formats by it).
pub fn tmp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = match name.rsplit_once('.') {
        Some((stem, ext)) => format!(".{stem}.tmp.{ext}"),
        None => format!(".{name}.tmp"),
    };
    path.with_file_name(tmp)
}

/// Reads results.csv rows.
pub fn read_rows(path: &Path) -> Result<Vec<Row>> {
    let mut rd = csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let mut rows = Vec::new();
    for (i, r) in rd.deserialize().enumerate() {
        rows.push(r.with_context(|| format!("{}: row {}", path.display(), i + 2))?);
    }
    Ok(rows)
}

/// Writes results.csv atomically.
pub fn write_rows(path: &Path, rows: &[Row]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    write_atomic(path, &w.into_inner().context("flushing CSV")?)
}

/// Mean seconds per ray (all threads) of a reduced standard view's primary and shadow rays; the faster of
/// two runs, so a busy machine disturbs it less.
fn measure_ray_seconds(accel: &TriangleAccel, tris: &[[glam::Vec3; 3]], size: u32) -> f64 {
    (0..2).map(|_| trace_view_once(accel, tris, size)).fold(f64::INFINITY, f64::min)
}

fn trace_view_once(accel: &TriangleAccel, tris: &[[glam::Vec3; 3]], size: u32) -> f64 {
    let view = StandardView::new(&accel.tree.bounds).with_size(size, size);
    let primary = view.primary_rays();
    let t0 = Instant::now();
    let shadow: Vec<_> = primary
        .par_iter()
        .filter_map(|r| {
            let h = accel.closest_hit(r, &mut NoCounters)?;
            let [a, b, c] = tris[h.prim as usize];
            let n = (b - a).cross(c - a).normalize_or_zero();
            Some(view.shadow_ray(r, h.t, n))
        })
        .collect();
    let occluded = shadow.par_iter().filter(|r| accel.any_hit(r, &mut NoCounters)).count();
    std::hint::black_box(occluded);
    t0.elapsed().as_secs_f64() / (primary.len() + shadow.len()) as f64
}

/// Runs one sampled build and makes its row.
fn run_row(scene: &Scene, set: &PrimSet, kind: PrimKind, plan: &Plan, percent: f64, seed: u64) -> Result<Row> {
    let preset = plan.preset(kind);
    let params = BuildParams::preset(preset);
    let spec = SampleSpec { percent, seed, depth_from: plan.depth_from };
    let b = set.sampled(&params, &spec, scene.degenerate_skipped)?;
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
        max_depth_limit: b.tree.max_depth_limit,
        prim_refs: s.prim_refs,
        sah_cost: s.sah_cost,
        memory_bytes: s.memory_bytes,
        sample_seconds: i.sample_seconds,
        build_seconds: s.build_seconds,
        refill_seconds: i.refill_seconds,
        cost_seconds: i.cost_seconds,
        total_seconds: i.total_seconds,
        ray_seconds: None,
    };
    if let PrimSet::Triangles(tris) = set
        && plan.ray_view > 0
    {
        let accel = TriangleAccel::new(b.tree, tris);
        row.ray_seconds = Some(measure_ray_seconds(&accel, tris, plan.ray_view));
    }
    Ok(row)
}

/// Runs the plan: loads each scene once, runs the missing rows in order, rewrites results.csv after each.
pub fn run_rows(plan: &Plan) -> Result<Vec<Row>> {
    std::fs::create_dir_all(&plan.out).with_context(|| format!("creating {}", plan.out.display()))?;
    let csv_path = plan.out.join("results.csv");
    let mut rows: Vec<Row> = Vec::new();
    if plan.resume && csv_path.exists() {
        let old = read_rows(&csv_path)?;
        let n = old.len();
        rows = old.into_iter().filter(|r| plan.order(r).is_some()).collect();
        let mut seen = HashSet::new();
        rows.retain(|r| seen.insert(r.key()));
        if !plan.quiet {
            eprintln!(
                "resuming: {} of {} rows done ({} rows not in this plan dropped)",
                rows.len(),
                plan.row_count(),
                n - rows.len()
            );
        }
    }
    let done: HashSet<RowKey> = rows.iter().map(Row::key).collect();
    let style = ProgressStyle::with_template("{prefix:>28} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
        .expect("valid template")
        .progress_chars("=> ");
    for scene_spec in &plan.scenes {
        let todo: Vec<(PrimKind, f64, u64)> = plan
            .kinds
            .iter()
            .flat_map(|&k| plan.percents.iter().flat_map(move |&p| (1..=plan.seeds).map(move |s| (k, p, s))))
            .filter(|&(k, p, s)| {
                !done.contains(&(scene_spec.clone(), k.to_string(), plan.preset(k).name().into(), p.to_bits(), s))
            })
            .collect();
        if todo.is_empty() {
            continue;
        }
        let bar = if plan.quiet { ProgressBar::hidden() } else { ProgressBar::new(todo.len() as u64) };
        bar.set_style(style.clone());
        bar.set_prefix(scene_spec.clone());
        bar.set_message("loading");
        let scene = Scene::load(scene_spec).with_context(|| format!("loading scene {scene_spec}"))?;
        let mut current: Option<(PrimKind, PrimSet)> = None;
        for (kind, percent, seed) in todo {
            if current.as_ref().is_none_or(|(k, _)| *k != kind) {
                current = Some((kind, PrimSet::from_scene(&scene, kind)));
            }
            let set = &current.as_ref().expect("set just made").1;
            bar.set_message(format!("{kind} {percent}% seed {seed}"));
            let row = run_row(&scene, set, kind, plan, percent, seed)?;
            rows.push(row);
            rows.sort_by_key(|r| plan.order(r));
            write_rows(&csv_path, &rows)?;
            bar.inc(1);
        }
        bar.finish_with_message("done");
    }
    rows.sort_by_key(|r| plan.order(r));
    Ok(rows)
}

/// `kdsample experiment`: run, then write summary, JSON, plots and report.
pub fn run_cli(args: &ExperimentArgs) -> Result<ExitCode> {
    let plan = Plan::from_args(args)?;
    if let Some(t) = args.threads {
        if t == 0 {
            bail!("--threads must be at least 1");
        }
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global().context("setting up threads")?;
    }
    let t0 = Instant::now();
    let rows = run_rows(&plan)?;
    let out = report::write_outputs(&plan, &rows, t0.elapsed().as_secs_f64())?;
    if !plan.quiet {
        for line in out {
            eprintln!("wrote {line}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
