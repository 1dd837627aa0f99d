//! `kdsample calibrate`: what a node visit and a triangle test cost in *our* kernel on *this* machine.
//!
//! Builds trees of several shapes (shallow with fat leaves to deep with thin ones) per scene, traces the
//! standard view's primary (closest hit) and shadow (any hit) rays on one thread, and fits
//! `seconds_per_ray = a * nodes_per_ray + b * tests_per_ray` (and `+ c`) by least squares over the
//! (tree, ray type) samples. `b / a` is the trav:isect ratio a SAH should use for this kernel.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use glam::Vec3;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use crate::bench::median;
use crate::experiment::trace::{RayType, TraceRays, count};
use crate::render::StandardView;
use kdsample::Accelerator;
use kdsample::geometry::{Aabb, Ray};
use kdsample::kdtree::traverse::NoCounters;
use kdsample::kdtree::{BuildParams, KdTree, MaxDepth, TriangleAccel, Triangles};
use kdsample::scene::Scene;

/// The ray types the fit uses: the standard view's primary rays and one shadow ray per hit.
pub const CALIBRATION_RAYS: [RayType; 2] = [RayType::Primary, RayType::Shadow];

/// A least-squares fit `y = sum_j coeffs[j] * x[j]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    pub coeffs: Vec<f64>,
    /// `1 - SS_res / SS_tot` with `SS_tot` about the mean of `y` (so fits with and without an
    /// intercept are scored alike); 1 for an exact fit.
    pub r_squared: f64,
}

/// Least squares over rows `x` (each with the same number of regressors) and targets `y`, by the normal
/// equations with the columns scaled to unit norm. `None` when there are fewer rows than unknowns or the
/// regressors are linearly dependent.
pub fn least_squares(x: &[Vec<f64>], y: &[f64]) -> Option<Fit> {
    let k = x.first()?.len();
    if k == 0 || x.len() < k || x.len() != y.len() || x.iter().any(|r| r.len() != k) {
        return None;
    }
    let scale: Vec<f64> = (0..k).map(|j| x.iter().map(|r| r[j] * r[j]).sum::<f64>().sqrt()).collect();
    if scale.iter().any(|&s| !(s > 0.0 && s.is_finite())) {
        return None;
    }
    // Augmented normal matrix [X^T X | X^T y] of the scaled columns.
    let mut m = vec![vec![0.0; k + 1]; k];
    for (r, &yi) in x.iter().zip(y) {
        for i in 0..k {
            let xi = r[i] / scale[i];
            for j in 0..k {
                m[i][j] += xi * r[j] / scale[j];
            }
            m[i][k] += xi * yi;
        }
    }
    for c in 0..k {
        let p = (c..k).max_by(|&a, &b| m[a][c].abs().total_cmp(&m[b][c].abs()))?;
        if m[p][c].abs() < 1e-12 {
            return None;
        }
        m.swap(c, p);
        let pivot = m[c].clone();
        for (r, row) in m.iter_mut().enumerate() {
            if r != c {
                let f = row[c] / pivot[c];
                for (x, p) in row[c..].iter_mut().zip(&pivot[c..]) {
                    *x -= f * p;
                }
            }
        }
    }
    let coeffs: Vec<f64> = (0..k).map(|i| m[i][k] / m[i][i] / scale[i]).collect();
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let (mut ss_res, mut ss_tot) = (0.0, 0.0);
    for (r, &yi) in x.iter().zip(y) {
        let pred: f64 = r.iter().zip(&coeffs).map(|(a, b)| a * b).sum();
        ss_res += (yi - pred) * (yi - pred);
        ss_tot += (yi - mean) * (yi - mean);
    }
    let r_squared = if ss_tot > 0.0 {
        1.0 - ss_res / ss_tot
    } else if ss_res == 0.0 {
        1.0
    } else {
        0.0
    };
    Some(Fit { coeffs, r_squared })
}

/// One tree shape of the calibration: a label and how to build it for `n` primitives.
#[derive(Clone, Debug)]
pub struct Shape {
    pub label: String,
    pub params: BuildParams,
}

/// The tree shapes traced per scene, from very shallow with fat leaves to very deep with thin ones:
/// pbrt's costs cut at fixed depths below log2 N, pbrt's own tree and a deeper one, trees stopped by
/// the SAH itself (leaf as soon as no split beats it) under a range of intersection costs, and larger
/// leaves. Spread so that nodes and tests per ray vary independently.
pub fn shapes(n: usize) -> Vec<Shape> {
    let log2 = (n.max(2) as f64).log2().round() as i64;
    let pbrt = BuildParams::pbrt();
    let mut out = Vec::new();
    for off in [-6, -3] {
        let d = (log2 + off).clamp(1, 60) as u32;
        out.push(Shape { label: format!("depth {d}"), params: BuildParams { max_depth: MaxDepth::Fixed(d), ..pbrt } });
    }
    out.push(Shape { label: "pbrt".into(), params: pbrt });
    out.push(Shape {
        label: "isect 1280 depth 50".into(),
        params: BuildParams { isect_cost: 1280.0, max_depth: MaxDepth::Fixed(50), ..pbrt },
    });
    for isect in [0.25f32, 1.0, 4.0, 16.0] {
        out.push(Shape {
            label: format!("sah-stop isect {isect}"),
            params: BuildParams { isect_cost: isect, max_bad_refines: 1, ..pbrt },
        });
    }
    out.push(Shape { label: "leaf 8 isect 10".into(), params: BuildParams { isect_cost: 10.0, leaf_size: 8, ..pbrt } });
    out.push(Shape { label: "thesis (leaf 32)".into(), params: BuildParams::thesis() });
    out
}

/// Tree facts printed beside a sample.
#[derive(Clone, Debug, Serialize)]
pub struct TreeFacts {
    pub nodes: usize,
    pub leaves: usize,
    pub max_depth: u32,
    /// Primitive references per non-empty leaf.
    pub prims_per_leaf: f64,
    pub build_seconds: f64,
}

/// One (scene, tree, ray type) measurement. Field names are a stable interface.
#[derive(Clone, Debug, Serialize)]
pub struct Sample {
    pub scene: String,
    pub tree: String,
    /// `primary` or `shadow`.
    pub ray_type: &'static str,
    pub rays: usize,
    pub nodes_per_ray: f64,
    pub tests_per_ray: f64,
    /// Median over the runs of the tracing thread's CPU seconds, divided by the rays.
    pub seconds_per_ray: f64,
    /// What the no-intercept fit predicts for this sample.
    pub predicted_seconds_per_ray: f64,
    pub params: BuildParams,
    pub tree_facts: TreeFacts,
}

/// The fit with an intercept: a fixed cost per ray (ray setup, the root box) besides nodes and tests.
#[derive(Clone, Debug, Serialize)]
pub struct InterceptFit {
    pub seconds_per_node: f64,
    pub seconds_per_test: f64,
    pub seconds_per_ray_fixed: f64,
    pub r_squared: f64,
    pub trav_isect_ratio: f64,
}

/// What `kdsample calibrate --json` prints. Field names are a stable interface.
#[derive(Clone, Debug, Serialize)]
pub struct Calibration {
    /// Seconds per node visit, from `seconds_per_ray = a * nodes + b * tests` (the SAH's own form).
    pub seconds_per_node: f64,
    /// Seconds per triangle test, same fit.
    pub seconds_per_test: f64,
    /// R^2 of that fit.
    pub r_squared: f64,
    /// `seconds_per_test / seconds_per_node`: the intersection cost to use with traversal cost 1.
    pub trav_isect_ratio: f64,
    /// The per-ray constant of the fit with an intercept (its other figures in `with_intercept`).
    pub seconds_per_ray_fixed: f64,
    pub with_intercept: InterceptFit,
    pub scenes: Vec<String>,
    /// Side of the square view traced (the standard view's camera at N x N pixels).
    pub view: u32,
    /// Timed one-thread runs per sample (the median counts).
    pub runs: usize,
    /// What the seconds are: `thread_cpu` (the tracing thread's CPU time) or `wall`.
    pub clock: &'static str,
    /// Threads used for the builds (tracing is timed on one).
    pub build_threads: usize,
    pub samples: Vec<Sample>,
}

/// Settings of a calibration run.
#[derive(Clone, Debug)]
pub struct Options {
    pub view: u32,
    pub runs: usize,
    pub quiet: bool,
}

/// Seconds of CPU time the calling thread has used (wall time off Unix): what a pass on one thread costs,
/// whether or not other processes of a shared machine took the core meanwhile.
pub fn thread_seconds() -> f64 {
    #[cfg(unix)]
    if let Some(s) = cpu_clock(libc::CLOCK_THREAD_CPUTIME_ID) {
        return s;
    }
    wall_seconds()
}

/// Seconds of CPU time all threads of this process have used (wall time off Unix): the work of a
/// parallel build, whatever else runs on the machine.
pub fn process_seconds() -> f64 {
    #[cfg(unix)]
    if let Some(s) = cpu_clock(libc::CLOCK_PROCESS_CPUTIME_ID) {
        return s;
    }
    wall_seconds()
}

#[cfg(unix)]
fn cpu_clock(clock: libc::clockid_t) -> Option<f64> {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer; an unsupported clock returns -1.
    let ok = unsafe { libc::clock_gettime(clock, &mut ts) } == 0;
    ok.then_some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
}

/// Seconds since the first call (monotonic wall clock).
fn wall_seconds() -> f64 {
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_secs_f64()
}

/// One-thread CPU seconds ([`thread_seconds`]) of each of `runs` passes of ray type `t` over `rays` (after a counted pass,
/// which also warms the caches), with the counted nodes and tests.
#[derive(Clone, Debug)]
pub struct Timing {
    pub seconds: Vec<f64>,
    pub nodes: u64,
    pub tests: u64,
}

impl Timing {
    pub fn median(&self) -> f64 {
        median(&self.seconds)
    }

    /// The fastest run: what a busy machine disturbs least.
    pub fn min(&self) -> f64 {
        self.seconds.iter().copied().fold(f64::INFINITY, f64::min)
    }
}

/// Times ray type `t` over `rays` through `accel` on the calling thread (see [`Timing`]).
pub fn time_rays<A: Accelerator>(accel: &A, t: RayType, rays: &[Ray], runs: usize) -> Timing {
    let (c, _) = count(accel, t, rays);
    let seconds = (0..runs.max(1))
        .map(|_| {
            let t0 = thread_seconds();
            let n = rays.iter().filter(|r| t.query(accel, r, &mut NoCounters)).count();
            std::hint::black_box(n);
            thread_seconds() - t0
        })
        .collect();
    Timing { seconds, nodes: c.nodes, tests: c.tests }
}

/// The standard view's rays at `size` x `size` pixels for triangles `tris`, placed by `accel`.
pub fn view_rays<A: Accelerator>(accel: &A, tris: &[[Vec3; 3]], size: u32) -> TraceRays {
    let view = StandardView::new(&Aabb::from_points(tris.iter().flatten())).with_size(size, size);
    TraceRays::new(accel, tris, &view)
}

/// Calibrates over `scenes` (file paths or built-ins): every shape of [`shapes`] per scene.
pub fn run(scenes: &[String], opts: &Options) -> Result<Calibration> {
    if opts.view == 0 || opts.view > 4096 {
        bail!("--view {}: expected 1..4096 pixels per side", opts.view);
    }
    if opts.runs == 0 {
        bail!("--runs must be at least 1");
    }
    let loaded: Vec<Scene> =
        scenes.iter().map(|s| Scene::load(s).with_context(|| format!("loading scene {s}"))).collect::<Result<_>>()?;
    let total: usize = loaded.iter().map(|s| shapes(s.triangles.len()).len()).sum();
    let bar = if opts.quiet { ProgressBar::hidden() } else { ProgressBar::new(total as u64) };
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let mut samples = Vec::new();
    for scene in &loaded {
        bar.set_prefix(scene.name.clone());
        let tris = scene.triangle_soup();
        if tris.is_empty() {
            bail!("{}: no triangles to trace", scene.name);
        }
        let mut rays: Option<TraceRays> = None;
        for shape in shapes(tris.len()) {
            bar.set_message(format!("building {}", shape.label));
            let tree = KdTree::build(&Triangles(&tris), &shape.params);
            let stats = tree.stats(tris.len(), 0);
            let accel = TriangleAccel::new(tree, &tris);
            // Every exact tree places the same secondary rays: make them once per scene.
            let rays = rays.get_or_insert_with(|| view_rays(&accel, &tris, opts.view));
            let facts = TreeFacts {
                nodes: stats.nodes,
                leaves: stats.leaves,
                max_depth: stats.max_depth,
                prims_per_leaf: stats.prim_refs as f64 / (stats.leaves - stats.empty_leaves).max(1) as f64,
                build_seconds: stats.build_seconds,
            };
            bar.set_message(format!("tracing {}", shape.label));
            for t in CALIBRATION_RAYS {
                let rs = rays.of(t);
                if rs.is_empty() {
                    continue;
                }
                let tm = time_rays(&accel, t, rs, opts.runs);
                let (secs, nodes, tests) = (tm.median(), tm.nodes, tm.tests);
                let n = rs.len() as f64;
                samples.push(Sample {
                    scene: scene.name.clone(),
                    tree: shape.label.clone(),
                    ray_type: t.name(),
                    rays: rs.len(),
                    nodes_per_ray: nodes as f64 / n,
                    tests_per_ray: tests as f64 / n,
                    seconds_per_ray: secs / n,
                    predicted_seconds_per_ray: 0.0,
                    params: shape.params,
                    tree_facts: facts.clone(),
                });
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    fit_samples(samples, scenes.to_vec(), opts)
}

/// Fits both models to `samples` and fills in each sample's prediction.
pub fn fit_samples(mut samples: Vec<Sample>, scenes: Vec<String>, opts: &Options) -> Result<Calibration> {
    let y: Vec<f64> = samples.iter().map(|s| s.seconds_per_ray).collect();
    let x2: Vec<Vec<f64>> = samples.iter().map(|s| vec![s.nodes_per_ray, s.tests_per_ray]).collect();
    let x3: Vec<Vec<f64>> = samples.iter().map(|s| vec![s.nodes_per_ray, s.tests_per_ray, 1.0]).collect();
    let hint = "the trees' nodes and tests per ray must vary independently; try a larger scene or view";
    let f2 = least_squares(&x2, &y).with_context(|| format!("cannot fit {} samples: {hint}", samples.len()))?;
    let f3 = least_squares(&x3, &y).with_context(|| format!("cannot fit {} samples: {hint}", samples.len()))?;
    for s in &mut samples {
        s.predicted_seconds_per_ray = f2.coeffs[0] * s.nodes_per_ray + f2.coeffs[1] * s.tests_per_ray;
    }
    let ratio = |a: f64, b: f64| if a != 0.0 { b / a } else { f64::NAN };
    Ok(Calibration {
        seconds_per_node: f2.coeffs[0],
        seconds_per_test: f2.coeffs[1],
        r_squared: f2.r_squared,
        trav_isect_ratio: ratio(f2.coeffs[0], f2.coeffs[1]),
        seconds_per_ray_fixed: f3.coeffs[2],
        with_intercept: InterceptFit {
            seconds_per_node: f3.coeffs[0],
            seconds_per_test: f3.coeffs[1],
            seconds_per_ray_fixed: f3.coeffs[2],
            r_squared: f3.r_squared,
            trav_isect_ratio: ratio(f3.coeffs[0], f3.coeffs[1]),
        },
        scenes,
        view: opts.view,
        runs: opts.runs,
        clock: if cfg!(unix) { "thread_cpu" } else { "wall" },
        build_threads: rayon::current_num_threads(),
        samples,
    })
}

impl Calibration {
    /// The human-readable report: one line per sample, then both fits.
    pub fn render(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "calibration: standard view at {0}x{0}, one thread ({3} time), median of {1} runs; builds on {2} threads",
            self.view, self.runs, self.build_threads, self.clock
        );
        let _ = writeln!(
            s,
            "  {:<26} {:<21} {:<7} {:>7} {:>6} {:>7} {:>8} {:>9} {:>9} {:>9}",
            "scene", "tree", "rays", "nodes", "depth", "per leaf", "nodes/ray", "tests/ray", "ns/ray", "fit ns"
        );
        for x in &self.samples {
            let name: String = x.scene.chars().rev().take(26).collect::<Vec<_>>().into_iter().rev().collect();
            let _ = writeln!(
                s,
                "  {:<26} {:<21} {:<7} {:>7} {:>6} {:>8.2} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
                name,
                x.tree,
                x.ray_type,
                x.tree_facts.nodes,
                x.tree_facts.max_depth,
                x.tree_facts.prims_per_leaf,
                x.nodes_per_ray,
                x.tests_per_ray,
                x.seconds_per_ray * 1e9,
                x.predicted_seconds_per_ray * 1e9
            );
        }
        let _ = writeln!(
            s,
            "fit seconds/ray = a nodes + b tests ({} samples): a = {:.3} ns per node visit, b = {:.3} ns per \
             triangle test, R^2 = {:.4}",
            self.samples.len(),
            self.seconds_per_node * 1e9,
            self.seconds_per_test * 1e9,
            self.r_squared
        );
        let w = &self.with_intercept;
        let _ = writeln!(
            s,
            "with an intercept: a = {:.3} ns, b = {:.3} ns, c = {:.1} ns per ray, R^2 = {:.4} (trav:isect 1:{:.2})",
            w.seconds_per_node * 1e9,
            w.seconds_per_test * 1e9,
            w.seconds_per_ray_fixed * 1e9,
            w.r_squared,
            w.trav_isect_ratio
        );
        let _ = writeln!(
            s,
            "trav:isect ratio for this machine and kernel: 1:{:.2} (a triangle test costs {:.2} node visits)",
            self.trav_isect_ratio, self.trav_isect_ratio
        );
        if !(self.seconds_per_node > 0.0 && self.seconds_per_test > 0.0) {
            let _ = writeln!(s, "warning: a coefficient is not positive; the samples are too noisy or too alike");
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_linear_data_recovers_its_coefficients_with_r_squared_one() {
        let x: Vec<Vec<f64>> = (0..12).map(|i| vec![10.0 + 3.0 * i as f64, 1.0 + (i * i % 7) as f64, 1.0]).collect();
        let y: Vec<f64> = x.iter().map(|r| 2.5e-9 * r[0] + 7.0e-9 * r[1] + 4.0e-8).collect();
        let f = least_squares(&x, &y).unwrap();
        for (got, want) in f.coeffs.iter().zip([2.5e-9, 7.0e-9, 4.0e-8]) {
            assert!((got - want).abs() <= 1e-12 * want, "{got} vs {want}");
        }
        assert!((f.r_squared - 1.0).abs() < 1e-12, "{}", f.r_squared);
    }

    #[test]
    fn noisy_data_gives_r_squared_below_one() {
        let x: Vec<Vec<f64>> = (0..20).map(|i| vec![i as f64 + 1.0, ((i * 5) % 11) as f64 + 1.0]).collect();
        let y: Vec<f64> =
            x.iter().enumerate().map(|(i, r)| 2.0 * r[0] + 3.0 * r[1] + if i % 2 == 0 { 1.0 } else { -1.0 }).collect();
        let f = least_squares(&x, &y).unwrap();
        assert!(f.r_squared < 1.0 && f.r_squared > 0.9, "{}", f.r_squared);
        assert!((f.coeffs[0] - 2.0).abs() < 0.2 && (f.coeffs[1] - 3.0).abs() < 0.2, "{:?}", f.coeffs);
    }

    #[test]
    fn dependent_or_too_few_regressors_do_not_fit() {
        let x = vec![vec![1.0, 2.0], vec![2.0, 4.0], vec![3.0, 6.0]];
        assert!(least_squares(&x, &[1.0, 2.0, 3.0]).is_none());
        assert!(least_squares(&[vec![1.0, 2.0]], &[1.0]).is_none());
        assert!(least_squares(&[], &[]).is_none());
    }

    #[test]
    fn shapes_span_shallow_to_deep() {
        let s = shapes(1 << 17);
        assert!(s.len() >= 8 && s.len() <= 12, "{}", s.len());
        let depths: Vec<u32> = s.iter().map(|x| x.params.max_depth_for(1 << 17)).collect();
        assert!(depths.iter().min() < Some(&12) && depths.iter().max() >= Some(&50), "{depths:?}");
        assert!(s.iter().all(|x| x.params.validate().is_ok()));
    }
}
