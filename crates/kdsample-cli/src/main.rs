//! The `kdsample` command line: raw arguments (clap) validated into library calls.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use kdsample::kdtree::{BuildParams, BuilderKind, MaxDepth, Preset, TreeStats, TriangleAccel};
use kdsample::sample::{DepthFrom, Mode, PrimSet, SampleInfo, SampleSpec, TopRule};
use kdsample::scene::{PrimKind, Scene, SceneError, builtin};
use kdsample::verify;
use kdsample_cli::progress::Progress;
use kdsample_cli::render::shade::{ImageFormat, Legend, RenderOptions, Shade, render_with, write_image};
use kdsample_cli::render::view::{Up, ViewChoice, ViewSpec, scene_view};
use kdsample_cli::{bench, experiment};
use serde::Serialize;

/// `println!` for results on stdout, through [`write_out`]: a closed pipe ends the program quietly.
macro_rules! outln {
    () => { write_out(format_args!("\n")) };
    ($($arg:tt)*) => { write_out(format_args!("{}\n", format_args!($($arg)*))) };
}

/// `print!` for results on stdout, through [`write_out`].
macro_rules! out {
    ($($arg:tt)*) => { write_out(format_args!($($arg)*)) };
}

/// Writes to stdout. When the reader has gone (`kdsample scenes | head -1`), the program ends at once
/// with status 0, as a C tool killed by SIGPIPE would end its pipeline quietly, where `println!` panics;
/// any other write error ends it with status 2 and one line saying so.
fn write_out(args: std::fmt::Arguments<'_>) {
    use std::io::Write;
    if let Err(e) = std::io::stdout().lock().write_fmt(args) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("kdsample: error: writing the output: {e}");
        std::process::exit(2);
    }
}

#[derive(Parser)]
#[command(name = "kdsample", version, about = "Exact SAH k-d trees for ray tracing, with sampled construction")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the built-in procedural scenes (or, with --formats, the file formats read).
    #[command(after_help = "Example: kdsample scenes --formats")]
    Scenes {
        /// List the scene file formats instead.
        #[arg(long)]
        formats: bool,
    },
    /// Build a tree and print its statistics.
    #[command(after_help = "Example: kdsample build mesh.ply --preset fast --sample 10 --refine --json\n\
        Flags and presets explained: the guide, docs/GUIDE.md at https://github.com/kdsample/kdsample")]
    Build {
        #[command(flatten)]
        tree: TreeArgs,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        sample: SampleArgs,
        /// Seed of the sample's shuffle (with --sample).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// No progress bar or progress lines (results and errors still print).
        #[arg(long)]
        quiet: bool,
    },
    /// Trace random rays through the tree and by brute force; exit 1 on any mismatch.
    #[command(after_help = "Example: kdsample verify mesh.ply --preset fast --sample 10 --refine --rays 20000")]
    Verify {
        #[command(flatten)]
        tree: TreeArgs,
        /// Number of rays.
        #[arg(long, default_value_t = 10_000)]
        rays: usize,
        /// Seed of the ray generator (and of the sample's shuffle unless --sample-seed is given).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[command(flatten)]
        sample: SampleArgs,
        /// Seed of the sample's shuffle (with --sample; default: --seed).
        #[arg(long)]
        sample_seed: Option<u64>,
        /// No progress bar or progress lines (results and errors still print).
        #[arg(long)]
        quiet: bool,
    },
    /// Run the thesis's experiment: sampled builds over percents, seeds and scenes, with report and plots.
    #[command(after_help = "Example: kdsample experiment mesh.ply --quick --out results-mesh\n\
        Reading the report: docs/EXPERIMENT.md, shards and merging: docs/SCALING.md,\n\
        both at https://github.com/kdsample/kdsample")]
    Experiment(experiment::ExperimentArgs),
    /// Render a view to PNG or JPEG: diffuse with shadows, normals, or a traversal-cost heatmap.
    #[command(after_help = "Example: kdsample render mesh.ply -o view.png --shade heatmap --heat-log")]
    Render {
        #[command(flatten)]
        tree: TreeArgs,
        /// Output image: .png, .jpg or .jpeg (the extension picks the format).
        #[arg(short = 'o', long = "out")]
        out: std::path::PathBuf,
        /// Image size as WxH.
        #[arg(long, default_value = "1024x1024")]
        size: String,
        #[command(flatten)]
        sample: SampleArgs,
        /// Seed of the sample's shuffle (with --sample) and of the bounce directions.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// auto (the scene's camera, else the standard view), standard, camera, or ten numbers eye,target,up,fov.
        #[arg(long, default_value = "auto", value_name = "VIEW")]
        view: ViewChoice,
        /// Up axis of the standard view (asks for the standard view even when the scene has a camera).
        #[arg(long, value_enum)]
        up: Option<Up>,
        /// What a pixel shows.
        #[arg(long, value_enum, default_value_t = Shade::Diffuse)]
        shade: Shade,
        /// Point light position x,y,z (default: the standard view's light).
        #[arg(long)]
        light: Option<String>,
        /// Diffuse bounce rays per hit: 0 or 1.
        #[arg(long, default_value_t = 0)]
        bounces: u32,
        /// Count at the top of the heatmap's colour scale (default: the image's largest).
        #[arg(long)]
        heat_max: Option<u64>,
        /// Heatmap colours on a log(1 + count) scale.
        #[arg(long)]
        heat_log: bool,
        /// Where the heatmap's legend goes: inside keeps the requested size.
        #[arg(long, value_enum, default_value_t = Legend::Inside)]
        legend: Legend,
        /// Print nothing but errors.
        #[arg(long)]
        quiet: bool,
    },
    /// Fit this machine's seconds per node visit and per triangle test (one thread, standard-view rays).
    #[command(after_help = "Example: kdsample calibrate builtin:mountain:8 --view 256 --json")]
    Calibrate {
        #[allow(rustdoc::broken_intra_doc_links)] // `[:SIZE]` is help text, not a link
        /// Mesh files or builtin:NAME[:SIZE] (default: two built-ins and the small dragon if present).
        scenes: Vec<String>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Trace the standard view at N x N pixels.
        #[arg(long, value_name = "N", default_value_t = 512)]
        view: u32,
        /// Timed one-thread runs per tree and ray type (the median counts).
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Worker threads for the builds (default: all cores; tracing is timed on one).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Median build time and trace throughput on the standard view.
    #[command(
        after_help = "Example: kdsample bench mesh.ply --preset fast,pbrt --repeat 5 (add --peers embree with the embree feature)"
    )]
    Bench {
        #[command(flatten)]
        tree: TreeArgs,
        /// Rounds to take medians of; each round runs every row (presets, builders, peers) in turn.
        #[arg(long, default_value_t = 5)]
        repeat: usize,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
        /// Peers on the same rays: embree, embree-medium, embree-high (feature embree), pbrt3-kd, packets.
        #[arg(long, value_name = "LIST")]
        peers: Option<String>,
        #[command(flatten)]
        sample: SampleArgs,
        /// Seed of the sample's shuffle (with --sample).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// No progress bar or progress lines (results and errors still print).
        #[arg(long)]
        quiet: bool,
    },
}

/// The scene and the builder's settings, shared by every command that builds a tree.
#[derive(Args, Clone)]
struct TreeArgs {
    #[allow(rustdoc::broken_intra_doc_links)] // `[:SIZE]` is help text, not a link
    /// A mesh, point cloud or pbrt file, optionally .gz (`kdsample scenes --formats`), or builtin:NAME[:SIZE].
    scene: String,
    /// Primitives to build over.
    #[arg(long, value_enum, default_value_t = KindArg::Triangles)]
    kind: KindArg,
    /// Parameter preset; the flags below override single fields. bench takes a comma list (fast,pbrt).
    /// [default: fast; pbrt for points and corners]
    #[arg(long, value_enum, value_delimiter = ',')]
    preset: Vec<Preset>,
    /// Cost of one primitive test in the SAH (overrides the preset's; pbrt 80, fast 0.25).
    #[arg(long)]
    isect_cost: Option<f32>,
    /// Cost of one node traversal step in the SAH (overrides the preset's; 1 in every preset).
    #[arg(long)]
    trav_cost: Option<f32>,
    /// SAH discount, in [0, 1], for a split with one empty child (overrides the preset's 0.5).
    #[arg(long)]
    empty_bonus: Option<f32>,
    /// Fixed depth limit (default: the preset's rule).
    #[arg(long)]
    max_depth: Option<u32>,
    /// Make a leaf at or below this many primitives.
    #[arg(long)]
    leaf_size: Option<u32>,
    /// Make a leaf after this many splits that cost more than a leaf.
    #[arg(long)]
    bad_refines: Option<u32>,
    /// Builder: guided[:LEAF:N], exact, pruned[:BINS], binned[:BINS:T], sorted[:AXES:STOP] (bench: a list).
    #[arg(long, value_name = "BUILDER", value_delimiter = ',')]
    builder: Vec<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

/// Sampled construction flags of `build` and `verify`.
#[derive(Args, Clone)]
struct SampleArgs {
    /// Build on a random P% of the primitives, then refill the leaves with all of them.
    #[arg(long, value_name = "P")]
    sample: Option<f64>,
    /// Primitive count for count-dependent depth rules: the sample's or the full set's.
    #[arg(long, value_enum, default_value_t = DepthFrom::Sample)]
    depth_from: DepthFrom,
    /// With --sample: build on every refilled leaf the full set's rules would still split.
    #[arg(long)]
    refine: bool,
    /// Where the sample's tree ends and refining starts: sample, expected:LEAF_FULL:MIN_SAMPLE or levels:K.
    #[arg(long, value_name = "RULE", default_value_t = TopRule::DEFAULT.name())]
    refine_top: String,
}

impl SampleArgs {
    /// The sampled pipeline's settings, or `None` without `--sample`; errors name the bad flag.
    fn spec(&self, seed: u64) -> Result<Option<SampleSpec>> {
        if self.refine && self.sample.is_none() {
            bail!("--refine refines a sampled build: give --sample P too");
        }
        let Some(percent) = self.sample else { return Ok(None) };
        let top = TopRule::parse(&self.refine_top).context("--refine-top")?;
        let mode = if self.refine { Mode::Refine } else { Mode::Refill };
        let spec = SampleSpec { depth_from: self.depth_from, mode, top, ..SampleSpec::new(percent, seed) };
        spec.validate()?;
        Ok(Some(spec))
    }
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum KindArg {
    Triangles,
    /// Distinct vertex positions.
    Points,
    /// Three points per triangle, duplicates kept (the thesis's point set).
    Corners,
}

impl TreeArgs {
    /// The presets named, repeats dropped, in order.
    fn presets(&self) -> Vec<Preset> {
        if self.preset.is_empty() {
            // The fastest rays for triangles (README's advice); pbrt's for point trees, as before.
            return vec![if self.kind().is_points() { Preset::Pbrt } else { Preset::Fast }];
        }
        let mut v: Vec<Preset> = Vec::new();
        for &p in &self.preset {
            if !v.contains(&p) {
                v.push(p);
            }
        }
        v
    }

    /// The one preset of a command that builds one tree.
    fn single_preset(&self) -> Result<Preset> {
        match self.presets()[..] {
            [p] => Ok(p),
            _ => bail!(
                "--preset {}: this command builds one tree and takes one preset (only bench takes a list)",
                self.preset.iter().map(|p| p.name()).collect::<Vec<_>>().join(",")
            ),
        }
    }

    fn params(&self) -> Result<BuildParams> {
        self.params_for(self.single_preset()?)
    }

    /// The builders named by `--builder`, repeats dropped, in order; `[None]` (the preset's) without it.
    fn builders(&self) -> Result<Vec<Option<BuilderKind>>> {
        let mut v = Vec::new();
        for s in &self.builder {
            let b = Some(BuilderKind::parse(s).map_err(anyhow::Error::msg).context("--builder")?);
            if !v.contains(&b) {
                v.push(b);
            }
        }
        if v.is_empty() {
            v.push(None);
        }
        Ok(v)
    }

    /// Preset `preset` with the single-field flags applied, validated (a command that builds one tree
    /// takes one builder).
    fn params_for(&self, preset: Preset) -> Result<BuildParams> {
        match self.builders()?[..] {
            [b] => self.params_with(preset, b),
            _ => bail!(
                "--builder {}: this command builds one tree and takes one builder (only bench takes a list)",
                self.builder.join(",")
            ),
        }
    }

    /// Preset `preset` with the single-field flags and builder `builder` (or the preset's) applied.
    fn params_with(&self, preset: Preset, builder: Option<BuilderKind>) -> Result<BuildParams> {
        let mut p = BuildParams::preset(preset);
        if let Some(b) = builder {
            p.builder = b;
        }
        if let Some(v) = self.isect_cost {
            p.isect_cost = v;
        }
        if let Some(v) = self.trav_cost {
            p.trav_cost = v;
        }
        if let Some(v) = self.empty_bonus {
            p.empty_bonus = v;
        }
        if let Some(v) = self.max_depth {
            p.max_depth = MaxDepth::Fixed(v);
        }
        if let Some(v) = self.leaf_size {
            p.leaf_size = v;
        }
        if let Some(v) = self.bad_refines {
            p.max_bad_refines = v;
        }
        p.validate().map_err(anyhow::Error::msg)?;
        Ok(p)
    }

    fn kind(&self) -> PrimKind {
        match self.kind {
            KindArg::Triangles => PrimKind::Triangles,
            KindArg::Points => PrimKind::Points,
            KindArg::Corners => PrimKind::Corners,
        }
    }

    /// [`Self::load`] for a command that traces rays at triangles: a point cloud gets a hint that leads
    /// to what works on it.
    fn load_for_rays(&self, command: &str) -> Result<(Scene, BuildParams, f64)> {
        let params = self.params()?;
        let (scene, seconds) = self.load_scene_for_rays(command)?;
        Ok((scene, params, seconds))
    }

    /// [`Self::load_scene`] with [`Self::load_for_rays`]'s hint.
    fn load_scene_for_rays(&self, command: &str) -> Result<(Scene, f64)> {
        if self.kind().is_points() {
            return Err(rays_need_triangles(command, &self.scene));
        }
        self.load_scene().map_err(|e| match e.downcast_ref::<SceneError>() {
            Some(SceneError::PointCloud { .. }) => rays_need_triangles(command, &self.scene),
            _ => e,
        })
    }

    /// Sets up the thread pool, validates the flags and loads the scene.
    fn load(&self) -> Result<(Scene, BuildParams, f64)> {
        let params = self.params()?;
        let (scene, seconds) = self.load_scene()?;
        Ok((scene, params, seconds))
    }

    /// Sets up the thread pool and loads the scene.
    fn load_scene(&self) -> Result<(Scene, f64)> {
        if let Some(t) = self.threads {
            if t == 0 {
                bail!("--threads must be at least 1");
            }
            rayon::ThreadPoolBuilder::new().num_threads(t).build_global().context("setting up threads")?;
        }
        let t0 = Instant::now();
        let scene = Scene::load_as(&self.scene, self.kind())?;
        let seconds = t0.elapsed().as_secs_f64();
        for note in &scene.notes {
            eprintln!("kdsample: {}: {note}", scene.name);
        }
        Ok((scene, seconds))
    }
}

/// What `render` and `bench` say of a point cloud: they trace rays at triangles; what works instead.
fn rays_need_triangles(command: &str, scene: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "{scene}: {command} traces rays at triangles, and this is a point cloud (or --kind points was given); \
         its point tree: `kdsample build {scene} --kind points` (and `verify`); rays at its points as spheres: \
         Python's `kdsample.KdTree(points, radius=R)` (docs/PYTHON.md at https://github.com/kdsample/kdsample)"
    )
}

/// `kdsample build --json`: the statistics at top level, plus what was built.
#[derive(Serialize)]
struct BuildOutput<'a> {
    #[serde(flatten)]
    stats: &'a TreeStats,
    scene: &'a str,
    kind: PrimKind,
    preset: &'static str,
    params: BuildParams,
    max_depth_limit: u32,
    load_seconds: f64,
    threads: usize,
    #[serde(flatten)]
    sample: Option<SampleInfo>,
    /// Peak resident memory of the process up to the end of the build (bytes, from the OS: VmHWM or
    /// ru_maxrss); it includes the loaded scene.
    peak_rss_bytes: Option<u64>,
    /// The split search (`guided:LEAF:SAMPLES`, `exact`, `pruned:BINS`, `binned:BINS:THRESHOLD` or
    /// `sorted:AXES:STOP`, as `--builder` reads it).
    builder: String,
    /// Wall seconds of the build's stages: the top levels decided breadth-first (binned, or pruned nodes
    /// above 32K primitives), the subtrees built depth-first below them (for a sampled build: the
    /// sample's), the refill and the refine (0 where a stage did not run).
    stage_seconds: StageSeconds,
    /// Mean number of busy threads over the whole build (process CPU seconds over wall seconds,
    /// statistics included); null where the OS does not tell.
    busy_threads: Option<f64>,
}

/// `stage_seconds` of `kdsample build --json`.
#[derive(Serialize)]
struct StageSeconds {
    top: f64,
    bottom: f64,
    refill: f64,
    refine: f64,
    /// The guided build's scatter passes and split checks (0 for the other builders).
    scatter: f64,
    check: f64,
    /// Drawing the sample and the statistics' bottom-up costing (0 without `--sample`).
    sample: f64,
    cost: f64,
}

fn cmd_formats() {
    outln!("{:<10} {:<22} notes", "format", "files");
    for (name, files, notes) in kdsample::scene::FORMATS {
        outln!("{name:<10} {files:<22} {notes}");
    }
    outln!("\nthe format is taken from the extension, or from the content where the extension is missing or wrong;");
    outln!("files without faces are point clouds: build and verify them with --kind points");
}

fn cmd_scenes() {
    outln!("{:<12} {:>6} {:>12}  {:<10}  description", "name", "size", "triangles", "sizes");
    for b in builtin::list() {
        let tris = builtin::triangle_count(b.name, b.default_size).unwrap_or(0);
        outln!(
            "{:<12} {:>6} {:>12}  {:<10}  {}",
            b.name,
            b.default_size,
            tris,
            format!("{}..{}", b.min_size, b.max_size),
            b.description
        );
    }
    outln!("\nuse as builtin:NAME or builtin:NAME:SIZE; triangles per size:");
    for b in builtin::list() {
        // Every size for short ranges; for long ones, the ends, the default and powers of two.
        let sizes: Vec<u32> = (b.min_size..=b.max_size)
            .filter(|&s| {
                b.max_size - b.min_size <= 12
                    || s == b.min_size
                    || s == b.max_size
                    || s == b.default_size
                    || s.is_power_of_two()
            })
            .collect();
        let counts: Vec<String> =
            sizes.iter().map(|&s| format!("{s}: {}", builtin::triangle_count(b.name, s).unwrap_or(0))).collect();
        outln!("  {:<12} {}", b.name, counts.join(", "));
    }
}

/// Fails early when the build would not fit in memory: before loading a built-in (its triangle count is
/// known), after loading a file (its primitive count is then known, and what the process holds counts).
fn check_memory(spec: &str, kind: PrimKind, scene: Option<&Scene>) -> Result<()> {
    match scene {
        None => match spec.strip_prefix("builtin:") {
            Some(rest) => {
                let (name, size) = rest.split_once(':').map_or((rest, None), |(n, s)| (n, s.parse().ok()));
                let size = size.or_else(|| builtin::info(name).map(|i| i.default_size));
                match size.and_then(|s| builtin::triangle_count(name, s)) {
                    Some(t) => {
                        let prims = match kind {
                            PrimKind::Triangles => t,
                            PrimKind::Points => t / 2,
                            PrimKind::Corners => 3 * t,
                        };
                        kdsample_cli::memory::check_fits(spec, kind, prims, 0)
                    }
                    None => Ok(()),
                }
            }
            None => Ok(()),
        },
        Some(sc) => {
            let prims = match kind {
                PrimKind::Triangles => sc.triangles.len(),
                PrimKind::Points => sc.positions.len(),
                PrimKind::Corners => 3 * sc.triangles.len().max(sc.positions.len() / 3),
            };
            let held = kdsample_cli::memory::rss_bytes().unwrap_or(0);
            kdsample_cli::memory::check_fits(&sc.name, kind, prims as u64, held)
        }
    }
}

fn cmd_build(args: &TreeArgs, json: bool, sample: Option<SampleSpec>, quiet: bool) -> Result<ExitCode> {
    if let Some(spec) = &sample {
        spec.validate()?;
    }
    let kind = args.kind();
    check_memory(&args.scene, kind, None)?;
    let progress = Progress::new("build: load, build", 2, "stages", quiet);
    let (scene, params, load_seconds) = args.load()?;
    progress.inc(1);
    check_memory(&args.scene, kind, Some(&scene))?;
    let set = PrimSet::from_scene(&scene, kind);
    // The tree is built from `set`: the mesh's own arrays go before the build (16 bytes per triangle and
    // the vertices, which count in `peak_rss_bytes`).
    let (scene_name, degenerate_skipped) = (scene.name.clone(), scene.degenerate_skipped);
    drop(scene);
    let (built, busy_threads) =
        kdsample_cli::memory::busy_threads(|| set.tree(&params, sample.as_ref(), degenerate_skipped));
    let (tree, stats, sample) = built?;
    let peak_rss_bytes = kdsample_cli::memory::peak_rss_bytes();
    let st = tree.build_stages();
    let stage_seconds = StageSeconds {
        top: st.top_seconds,
        bottom: st.bottom_seconds,
        refill: sample.as_ref().map_or(0.0, |s| s.refill_seconds),
        refine: sample.as_ref().map_or(0.0, |s| s.refine_seconds),
        scatter: st.scatter_seconds,
        check: st.check_seconds,
        sample: sample.as_ref().map_or(0.0, |s| s.sample_seconds),
        cost: sample.as_ref().map_or(0.0, |s| s.cost_seconds),
    };
    progress.inc(1);
    progress.finish();
    if json {
        let out = BuildOutput {
            stats: &stats,
            scene: &scene_name,
            kind,
            preset: args.single_preset()?.name(),
            params,
            max_depth_limit: tree.max_depth_limit(),
            load_seconds,
            threads: rayon::current_num_threads(),
            sample,
            peak_rss_bytes,
            builder: params.builder.name(),
            stage_seconds,
            busy_threads,
        };
        outln!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        outln!("{} ({kind}, preset {}), loaded in {load_seconds:.2} s", scene_name, args.single_preset()?.name());
        outln!("  primitives       {:>12}   degenerate skipped {}", stats.primitives, stats.degenerate_skipped);
        outln!("  nodes            {:>12}   inner {}, leaves {}", stats.nodes, stats.inner_nodes, stats.leaves);
        outln!("  leaves 1 prim    {:>12}   empty leaves {}", stats.leaves_one_prim, stats.empty_leaves);
        outln!("  max depth        {:>12}   (limit {})", stats.max_depth, tree.max_depth_limit());
        outln!(
            "  primitive refs   {:>12}   ({:.2} per primitive)",
            stats.prim_refs,
            stats.prim_refs as f64 / stats.primitives as f64
        );
        outln!("  SAH cost         {:>12.3}", stats.sah_cost);
        let c = &stats.sah_costs;
        outln!(
            "  SAH under models {:>12}   pbrt-v3 {:.1}, pbrt-v4 {:.1}, Mitsuba {:.1}, calibrated {:.1} ns",
            "",
            c.pbrt_v3,
            c.pbrt_v4,
            c.mitsuba,
            c.calibrated
        );
        outln!("  memory           {:>12}   bytes", stats.memory_bytes);
        // A sampled build's time is the whole construction's; its stages follow on the `stages` line.
        let stages = match &sample {
            Some(_) => "whole construction, stages below".to_string(),
            None if st.scatter_seconds > 0.0 => format!(
                "top {:.3} s, scatter {:.3} s, check {:.3} s, bottom {:.3} s",
                stage_seconds.top, st.scatter_seconds, st.check_seconds, stage_seconds.bottom
            ),
            None => format!("top {:.3} s, bottom {:.3} s", stage_seconds.top, stage_seconds.bottom),
        };
        outln!(
            "  build            {:>12.3}   s, {} threads ({:.2} busy), builder {} ({stages})",
            stats.build_seconds,
            rayon::current_num_threads(),
            busy_threads.unwrap_or(f64::NAN),
            params.builder.name(),
        );
        if let Some(s) = &sample {
            outln!("{}", kdsample::sample::describe(s));
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn cmd_verify(args: &TreeArgs, n: usize, seed: u64, sample: Option<SampleSpec>, quiet: bool) -> Result<ExitCode> {
    if let Some(spec) = &sample {
        spec.validate()?;
    }
    let progress = Progress::new("verify: load, build", 2, "stages", quiet);
    let (scene, params, _) = args.load()?;
    progress.inc(1);
    let set = PrimSet::from_scene(&scene, args.kind());
    let (tree, _, _) = set.tree(&params, sample.as_ref(), 0)?;
    progress.finish();
    let tris = match &set {
        PrimSet::Points(pts) => {
            // Points have no surface to hit: check point location instead.
            let bad = verify::verify_points(&tree, pts);
            for &i in bad.iter().take(10) {
                outln!("mismatch: point {i} at {:?} is not in exactly one leaf that contains it", pts[i].to_array());
            }
            outln!("verified {} points, {} mismatches", pts.len(), bad.len());
            return Ok(if bad.is_empty() { ExitCode::SUCCESS } else { ExitCode::from(1) });
        }
        PrimSet::Triangles(tris) => tris,
    };
    let accel = TriangleAccel::new(tree, tris);
    let rays = verify::make_rays(tris, &scene.bounds, n, seed);
    let progress = Progress::new("verify: rays", rays.len() as u64, "rays", quiet);
    let mismatches = verify::verify_with(&accel, tris, &rays, &progress.tick());
    progress.finish();
    for m in mismatches.iter().take(10) {
        outln!("mismatch: {}", serde_json::to_string(m)?);
    }
    outln!("verified {} rays, {} mismatches", rays.len(), mismatches.len());
    Ok(if mismatches.is_empty() { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// `kdsample bench --json` with several presets: one report (or peer table) per preset.
#[derive(Serialize)]
struct MultiBench<'a, T: Serialize> {
    scene: &'a str,
    triangles: usize,
    presets: Vec<T>,
}

fn cmd_bench(
    args: &TreeArgs,
    repeat: usize,
    json: bool,
    peers: Option<&str>,
    sample: Option<SampleSpec>,
    quiet: bool,
) -> Result<ExitCode> {
    let repeat = repeat.max(1);
    let peers = peers.map(kdsample_cli::peers::parse_list).transpose()?;
    // One row per preset and builder: (label, parameters).
    let builders = args.builders()?;
    let mut rows: Vec<(String, BuildParams)> = Vec::new();
    for &preset in &args.presets() {
        for &b in &builders {
            let p = args.params_with(preset, b)?;
            let label = if builders.len() > 1 {
                format!("{} {}", preset.name(), p.builder.name())
            } else {
                preset.name().into()
            };
            rows.push((label, p));
        }
    }
    let params: Vec<BuildParams> = rows.iter().map(|r| r.1).collect();

    // Interleaved rounds: every row (kdsample's presets and builders, then the peers) once per round,
    // in turn, so that a slow spell of the machine hits every row alike; medians over the rounds, and
    // the per-round ratios' spread.
    let progress = Progress::new(&format!("bench: load + {repeat} rounds"), 1 + repeat as u64, "steps", quiet);
    let (scene, _) = args.load_scene_for_rays("bench")?;
    progress.inc(1);
    let tris = scene.triangle_soup();
    let multi = rows.len() > 1;
    let mut report_rounds: Vec<Vec<bench::BenchReport>> = Vec::new();
    let mut table_rounds: Vec<Vec<bench::PeerTable>> = Vec::new();
    for _ in 0..repeat {
        let mut reports = Vec::new();
        for (label, p) in &rows {
            let mut r = bench::run(&scene.name, &tris, p, 1, sample.as_ref())?;
            if multi {
                r.preset = Some(label.clone());
            }
            reports.push(r);
        }
        if let Some(list) = &peers {
            let pairs: Vec<(&BuildParams, &bench::BenchReport)> = params.iter().zip(&reports).collect();
            let rows = kdsample_cli::peers::run_presets(&scene, &tris, &pairs, 1, list, sample.as_ref())?;
            table_rounds
                .push(reports.iter().zip(rows).map(|(r, rows)| bench::PeerTable::new(r.clone(), rows)).collect());
        }
        report_rounds.push(reports);
        progress.inc(1);
    }
    let reports = bench::merge_row_rounds(&report_rounds);
    let tables = peers.as_ref().map(|_| {
        (0..rows.len())
            .map(|i| bench::PeerTable::from_rounds(table_rounds.iter().map(|t| t[i].clone()).collect()))
            .collect::<Vec<_>>()
    });
    progress.finish();
    if json {
        let text = match (&tables, multi) {
            (Some(t), false) => serde_json::to_string_pretty(&t[0])?,
            (None, false) => serde_json::to_string_pretty(&reports[0])?,
            (Some(t), true) => serde_json::to_string_pretty(&MultiBench {
                scene: &scene.name,
                triangles: tris.len(),
                presets: t.clone(),
            })?,
            (None, true) => serde_json::to_string_pretty(&MultiBench {
                scene: &scene.name,
                triangles: tris.len(),
                presets: reports.clone(),
            })?,
        };
        outln!("{text}");
        return Ok(ExitCode::SUCCESS);
    }
    for r in &reports {
        let which = r.preset.as_ref().map_or(String::new(), |p| format!(", preset {p}"));
        outln!("{}: {} triangles, {} threads, median of {}{which}", r.scene, r.triangles, r.threads, r.repeat);
        outln!("  build            {:>8.3} s   ({} nodes, SAH {:.2})", r.build_seconds, r.nodes, r.sah_cost);
        if let Some(s) = &r.sample {
            outln!("{}", kdsample::sample::describe(s));
        }
        outln!(
            "  primary rays     {:>8.2} Mrays/s 1 thread, {:.2} all threads (hit fraction {:.3})",
            r.primary_mrays_1t,
            r.primary_mrays,
            r.hit_fraction
        );
        outln!(
            "  shadow rays      {:>8.2} Mrays/s 1 thread, {:.2} all threads ({} rays)",
            r.shadow_mrays_1t,
            r.shadow_mrays,
            r.shadow_rays
        );
        outln!(
            "  bounce rays      {:>8.2} Mrays/s 1 thread, {:.2} all threads ({} rays, hit fraction {:.3})",
            r.bounce_mrays_1t,
            r.bounce_mrays,
            r.bounce_rays,
            r.bounce_hit_fraction
        );
        outln!(
            "  per ray          {:>8.1} nodes, {:.1} triangle tests (primary {:.1} / {:.1}, shadow {:.1} / {:.1})",
            r.nodes_per_ray,
            r.tests_per_ray,
            r.primary_nodes_per_ray,
            r.primary_tests_per_ray,
            r.shadow_nodes_per_ray,
            r.shadow_tests_per_ray
        );
        outln!(
            "  per bounce ray   {:>8.1} nodes, {:.1} triangle tests",
            r.bounce_nodes_per_ray,
            r.bounce_tests_per_ray
        );
    }
    if multi && tables.is_none() {
        out!("{}", bench::render_presets(&reports));
    }
    if let Some(t) = &tables {
        out!("{}", bench::render_tables(t));
    }
    Ok(ExitCode::SUCCESS)
}

/// The default scenes of `kdsample calibrate`: two mid-size built-ins, and the decimated dragon when the
/// shared scenes are at hand.
fn default_calibration_scenes() -> Vec<String> {
    let mut v = vec!["builtin:mountain:8".to_string(), "builtin:gears:8".to_string()];
    let dir = std::env::var_os("KDSAMPLE_SCENES").map_or_else(|| "../shared/scenes".into(), std::path::PathBuf::from);
    let dragon = dir.join("dragon_vrip_res4.ply.gz");
    if dragon.is_file() {
        v.push(dragon.to_string_lossy().into_owned());
    }
    v
}

fn cmd_calibrate(
    scenes: &[String],
    json: bool,
    opts: &kdsample_cli::calibrate::Options,
    threads: Option<usize>,
) -> Result<ExitCode> {
    if let Some(t) = threads {
        if t == 0 {
            bail!("--threads must be at least 1");
        }
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global().context("setting up threads")?;
    }
    let scenes = if scenes.is_empty() { default_calibration_scenes() } else { scenes.to_vec() };
    let c = kdsample_cli::calibrate::run(&scenes, opts)?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&c)?);
    } else {
        out!("{}", c.render());
    }
    Ok(ExitCode::SUCCESS)
}

/// Parses `n` comma-separated finite numbers given to flag `flag`.
fn parse_numbers(flag: &str, text: &str, n: usize) -> Result<Vec<f32>> {
    let v: Vec<f32> = text
        .split(',')
        .map(|t| t.trim().parse::<f32>().ok().filter(|x| x.is_finite()))
        .collect::<Option<Vec<f32>>>()
        .with_context(|| format!("{flag} {text}: expected {n} comma-separated numbers"))?;
    if v.len() != n {
        bail!("{flag} {text}: expected {n} comma-separated numbers, got {}", v.len());
    }
    Ok(v)
}

struct RenderArgs<'a> {
    out: &'a std::path::Path,
    size: &'a str,
    sample: Option<SampleSpec>,
    seed: u64,
    view: ViewSpec,
    shade: Shade,
    light: Option<&'a str>,
    bounces: u32,
    heat_max: Option<u64>,
    heat_log: bool,
    legend: Legend,
    quiet: bool,
}

fn cmd_render(args: &TreeArgs, r: RenderArgs) -> Result<ExitCode> {
    let parse = || -> Option<(u32, u32)> {
        let (w, h) = r.size.split_once('x')?;
        Some((w.parse().ok()?, h.parse().ok()?))
    };
    let (w, h) = parse()
        .filter(|&(w, h)| (1..=16384).contains(&w) && (1..=16384).contains(&h))
        .with_context(|| format!("--size {}: expected WxH with 1..16384 pixels per side, e.g. 800x600", r.size))?;
    if r.bounces > 1 {
        bail!("--bounces {}: only 0 or 1 is supported", r.bounces);
    }
    // Where and how the image goes is checked before any work.
    ImageFormat::of(r.out)?;
    kdsample_cli::output::check_folder(r.out)?;
    if let Some(spec) = &r.sample {
        spec.validate()?;
    }
    let light = r.light.map(|l| parse_numbers("--light", l, 3)).transpose()?;
    let progress = Progress::new("render: load, build", 2, "stages", r.quiet);
    let (scene, params, _) = args.load_for_rays("render")?;
    progress.inc(1);
    let set = PrimSet::from_scene(&scene, PrimKind::Triangles);
    let (tree, _, _) = set.tree(&params, r.sample.as_ref(), 0)?;
    progress.finish();
    let PrimSet::Triangles(tris) = set else { unreachable!("a triangle set") };
    let accel = TriangleAccel::new(tree, &tris);
    let (mut view, view_name) =
        scene_view(scene.camera.as_ref(), &scene.bounds, &r.view).with_context(|| scene.name.clone())?;
    if let Some(l) = light {
        view = view.with_light(glam::Vec3::new(l[0], l[1], l[2]));
    }
    // A scene camera's fov spans the image's shorter axis (pbrt's meaning); other views' the vertical.
    let from_scene = scene.camera.as_ref().is_some_and(|c| c.source == view_name);
    let view = if from_scene { view.with_size_shorter_axis(w, h) } else { view.with_size(w, h) };
    let opts = RenderOptions {
        shade: r.shade,
        bounces: r.bounces,
        seed: r.seed,
        heat_scale: r.heat_max,
        heat_log: r.heat_log,
        legend: r.legend,
    };
    let progress = Progress::new("render: rows", u64::from(h), "rows", r.quiet);
    let img = render_with(&accel, &tris, &view, &opts, &progress.tick());
    progress.finish();
    write_image(r.out, img.width, img.height, &img.rgb)?;
    if !r.quiet {
        let extra = if r.shade == Shade::Heatmap {
            format!(", heatmap scale 0..{}, largest pixel {}", img.heat_scale, img.heat_max)
        } else {
            String::new()
        };
        outln!("wrote {} ({}x{}{extra}; view: {view_name})", r.out.display(), img.width, img.height);
    }
    Ok(ExitCode::SUCCESS)
}

fn run() -> Result<ExitCode> {
    let cli = Cli::parse();
    match &cli.command {
        Command::Scenes { formats } => {
            if *formats {
                cmd_formats();
            } else {
                cmd_scenes();
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Build { tree, json, sample, seed, quiet } => cmd_build(tree, *json, sample.spec(*seed)?, *quiet),
        Command::Verify { tree, rays, seed, sample, sample_seed, quiet } => {
            cmd_verify(tree, *rays, *seed, sample.spec(sample_seed.unwrap_or(*seed))?, *quiet)
        }
        Command::Experiment(args) => experiment::run_cli(args),
        Command::Calibrate { scenes, json, view, runs, threads, quiet } => cmd_calibrate(
            scenes,
            *json,
            &kdsample_cli::calibrate::Options { view: *view, runs: *runs, quiet: *quiet },
            *threads,
        ),
        Command::Bench { tree, repeat, json, peers, sample, seed, quiet } => {
            cmd_bench(tree, *repeat, *json, peers.as_deref(), sample.spec(*seed)?, *quiet)
        }
        Command::Render {
            tree,
            out,
            size,
            sample,
            seed,
            view,
            up,
            shade,
            light,
            bounces,
            heat_max,
            heat_log,
            legend,
            quiet,
        } => cmd_render(
            tree,
            RenderArgs {
                out,
                size,
                sample: sample.spec(*seed)?,
                seed: *seed,
                view: ViewSpec { choice: view.clone(), up: *up },
                shade: *shade,
                light: light.as_deref(),
                bounces: *bounces,
                heat_max: *heat_max,
                heat_log: *heat_log,
                legend: *legend,
                quiet: *quiet,
            },
        ),
    }
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("kdsample: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
