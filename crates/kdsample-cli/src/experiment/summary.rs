//! summary.csv: the rows grouped by scene x kind x mode x percent, aggregated over seeds (median, min,
//! max), with ratios to the full build; its columns and its writer.

use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::format::ray_count;
use super::{Row, write_atomic};

/// The columns aggregated over seeds in summary.csv.
pub const METRICS: [&str; 15] = [
    "nodes",
    "inner_nodes",
    "leaves",
    "leaves_one_prim",
    "empty_leaves",
    "max_depth",
    "prim_refs",
    "sah_cost",
    "memory_bytes",
    "sample_seconds",
    "build_seconds",
    "refill_seconds",
    "cost_seconds",
    "total_seconds",
    "ray_seconds",
];

/// The per-ray-type columns of a row and of summary.csv: `{type}_{column}` for each of
/// [`RAY_TYPES`](super::trace::RAY_TYPES) (primary, shadow, bounce), in this order. A new ray type is one
/// [`RayType`](super::trace::RayType) and its row fields ([`Row::ray_columns`]); these names follow.
pub const RAY_COLUMNS: [&str; 7] =
    ["rays", "hit_fraction", "mrays_1t", "mrays", "nodes_per_ray", "tests_per_ray", "measured_cost"];

/// The ray columns over all types, after the per-type ones.
pub const ALL_RAYS_COLUMNS: [&str; 4] = ["measured_cost", "trace_seconds_1t", "trace_seconds", "seconds_per_ray"];

/// The ray columns aggregated over seeds in summary.csv (after the columns above and the ratios):
/// [`RAY_COLUMNS`] per ray type, then [`ALL_RAYS_COLUMNS`].
pub fn trace_metrics() -> Vec<String> {
    super::trace::RAY_TYPES
        .iter()
        .flat_map(|t| RAY_COLUMNS.iter().map(move |c| format!("{}_{c}", t.name())))
        .chain(ALL_RAYS_COLUMNS.iter().map(|c| c.to_string()))
        .collect()
}

/// The refine stage's columns aggregated over seeds in summary.csv (after everything above and the mode).
pub const REFINE_METRICS: [&str; 2] = ["refine_seconds", "refined_leaves"];

/// The SAH under each named cost model (`kdsample::kdtree::stats::COST_MODELS`), aggregated over seeds in
/// summary.csv (after everything above): `sah_{model}`.
pub const MODEL_METRICS: [&str; 4] = ["sah_pbrt_v3", "sah_pbrt_v4", "sah_mitsuba", "sah_calibrated"];

/// How each tree's all-threads trace time was measured (`Row::trace_samples`, `Row::trace_spread`),
/// aggregated over seeds in summary.csv (after everything above): the noise behind the verdict.
pub const NOISE_METRICS: [&str; 2] = ["trace_samples", "trace_spread"];

/// The summary and row column of the SAH under the cost model named `model` (`pbrt_v3`, ...).
pub fn model_metric(model: &str) -> String {
    format!("sah_{model}")
}

pub(super) fn metric(r: &Row, name: &str) -> Option<f64> {
    for t in super::trace::RAY_TYPES {
        if let Some(col) = name.strip_prefix(t.name()).and_then(|c| c.strip_prefix('_'))
            && let Some(k) = RAY_COLUMNS.iter().position(|c| *c == col)
        {
            return r.ray_columns(t)[k];
        }
    }
    Some(match name {
        "refine_seconds" => r.refine_seconds,
        "refined_leaves" => r.refined_leaves as f64,
        "sah_pbrt_v3" => r.sah_pbrt_v3?,
        "sah_pbrt_v4" => r.sah_pbrt_v4?,
        "sah_mitsuba" => r.sah_mitsuba?,
        "sah_calibrated" => r.sah_calibrated?,
        "nodes" => r.nodes as f64,
        "inner_nodes" => r.inner_nodes as f64,
        "leaves" => r.leaves as f64,
        "leaves_one_prim" => r.leaves_one_prim as f64,
        "empty_leaves" => r.empty_leaves as f64,
        "max_depth" => r.max_depth as f64,
        "prim_refs" => r.prim_refs as f64,
        "sah_cost" => r.sah_cost,
        "memory_bytes" => r.memory_bytes as f64,
        "sample_seconds" => r.sample_seconds,
        "build_seconds" => r.build_seconds,
        "refill_seconds" => r.refill_seconds,
        "cost_seconds" => r.cost_seconds,
        "total_seconds" => r.total_seconds,
        "ray_seconds" => r.ray_seconds?,
        "measured_cost" => r.measured_cost?,
        "trace_seconds_1t" => r.trace_seconds_1t?,
        "trace_seconds" => r.trace_seconds?,
        "seconds_per_ray" => r.seconds_per_ray?,
        "trace_samples" => r.trace_samples? as f64,
        "trace_spread" => r.trace_spread?,
        _ => return None,
    })
}

/// Where sampling at p beats the full build, for R rays: it does when
/// `T(p) + R t(p) < T(100) + R t(100)`, T the median total build time and t the measured seconds per ray.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", content = "rays", rename_all = "lowercase")]
pub enum BreakEven {
    /// Faster build, slower rays: sampling wins below this many rays.
    Below(f64),
    /// Faster build and rays no slower: sampling wins at any ray count.
    Always,
    /// Build no faster, rays no faster: the full build always wins (or ties).
    Never,
    /// Slower build but faster rays: sampling wins only above this many rays.
    Above(f64),
}

impl BreakEven {
    /// From the build-time saving `T(100) - T(p)` and the per-ray slowdown `t(p) - t(100)`.
    pub fn new(saving: f64, slowdown: f64) -> BreakEven {
        match (saving > 0.0, slowdown > 0.0) {
            (true, true) => BreakEven::Below(saving / slowdown),
            (true, false) => BreakEven::Always,
            (false, _) if slowdown >= 0.0 => BreakEven::Never,
            (false, _) => BreakEven::Above(saving / slowdown),
        }
    }

    /// The ray count, where there is one.
    pub fn rays(self) -> Option<f64> {
        match self {
            BreakEven::Below(n) | BreakEven::Above(n) => Some(n),
            _ => None,
        }
    }

    /// A word for the CSV: below, above, always or never.
    pub fn kind(self) -> &'static str {
        match self {
            BreakEven::Below(_) => "below",
            BreakEven::Above(_) => "above",
            BreakEven::Always => "always",
            BreakEven::Never => "never",
        }
    }

    /// The report's cell: the ray count, "always" or "never" ("above N" when only many rays pay).
    pub fn text(self) -> String {
        match self {
            BreakEven::Below(n) => ray_count(n),
            BreakEven::Above(n) => format!("above {}", ray_count(n)),
            BreakEven::Always => "always".into(),
            BreakEven::Never => "never".into(),
        }
    }
}

/// Median, min and max over the seeds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Agg {
    pub median: f64,
    pub min: f64,
    pub max: f64,
}

pub(super) fn agg(v: &[f64]) -> Option<Agg> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    let median = if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) };
    Some(Agg { median, min: s[0], max: s[n - 1] })
}

/// One line of summary.csv: a scene x kind x mode x percent over its seeds, with ratios to the full build
/// (the scene and kind's 100% line, refill mode's when there is one: both modes build the same tree there).
#[derive(Clone, Debug, Serialize)]
pub struct SummaryRow {
    pub scene: String,
    pub kind: String,
    pub preset: String,
    /// The builder of the line's trees (`Row::builder`).
    pub builder: String,
    pub mode: String,
    pub percent: f64,
    pub seeds: usize,
    pub primitives: usize,
    pub sample_size: usize,
    pub max_depth_limit: u32,
    pub metrics: Vec<(String, Option<Agg>)>,
    /// Median SAH cost / median SAH cost at 100% (None without a 100% line).
    pub sah_ratio: Option<f64>,
    pub build_ratio: Option<f64>,
    pub total_ratio: Option<f64>,
    /// The [`trace_metrics`] over the seeds (all `None` for points and untraced rows).
    pub trace_metrics: Vec<(String, Option<Agg>)>,
    /// Median measured cost per ray / the 100% line's.
    pub measured_ratio: Option<f64>,
    /// Median measured seconds per ray / the 100% line's.
    pub seconds_per_ray_ratio: Option<f64>,
    /// Ray count below which this percent beats the full build (None at 100% or without measurements).
    pub break_even: Option<BreakEven>,
    /// The [`REFINE_METRICS`] over the seeds.
    pub refine_metrics: Vec<(String, Option<Agg>)>,
    /// The [`MODEL_METRICS`] over the seeds (None for rows written before they existed).
    pub model_metrics: Vec<(String, Option<Agg>)>,
    /// The [`NOISE_METRICS`] over the seeds (None untraced and for rows written before they existed).
    pub noise_metrics: Vec<(String, Option<Agg>)>,
}

impl SummaryRow {
    pub fn med(&self, name: &str) -> Option<f64> {
        self.agg(name).map(|a| a.median)
    }

    /// Median, min and max over the seeds of the named column.
    pub fn agg(&self, name: &str) -> Option<Agg> {
        self.metrics
            .iter()
            .chain(&self.trace_metrics)
            .chain(&self.refine_metrics)
            .chain(&self.model_metrics)
            .chain(&self.noise_metrics)
            .find(|(n, _)| n == name)?
            .1
    }

    /// Median measured nanoseconds per ray of one type (`primary`, `shadow`, `bounce`; all threads).
    pub fn ns_per_ray(&self, ray_type: &str) -> Option<f64> {
        let m = self.med(&format!("{ray_type}_mrays"))?;
        (m > 0.0).then(|| 1e3 / m)
    }
}

/// The full build of a scene and kind: its 100% line, refill mode's when present (the thesis's
/// baseline), else any mode's (at 100% every mode is the full build).
pub fn full_line<'a>(summary: &'a [SummaryRow], scene: &str, kind: &str) -> Option<&'a SummaryRow> {
    let full = |s: &&SummaryRow| s.scene == scene && s.kind == kind && s.percent == 100.0 && s.mode != super::FULL_MODE;
    summary.iter().filter(full).find(|s| s.mode == "refill").or_else(|| summary.iter().find(full))
}

/// The modes present in the summary, in its order.
pub fn modes(summary: &[SummaryRow]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for s in summary {
        if !v.contains(&s.mode) {
            v.push(s.mode.clone());
        }
    }
    v
}

/// Groups rows (in plan order) by scene x kind x mode x percent.
pub fn summarize(rows: &[Row]) -> Vec<SummaryRow> {
    let mut out: Vec<SummaryRow> = Vec::new();
    let mut i = 0;
    while i < rows.len() {
        let r0 = &rows[i];
        let j = i + rows[i..]
            .iter()
            .take_while(|r| {
                r.scene == r0.scene
                    && r.kind == r0.kind
                    && r.builder == r0.builder
                    && r.mode == r0.mode
                    && r.percent == r0.percent
            })
            .count();
        let g = &rows[i..j];
        let metrics = METRICS
            .iter()
            .map(|m| (m.to_string(), agg(&g.iter().filter_map(|r| metric(r, m)).collect::<Vec<_>>())))
            .collect();
        let trace_metrics = trace_metrics()
            .iter()
            .map(|m| (m.to_string(), agg(&g.iter().filter_map(|r| metric(r, m)).collect::<Vec<_>>())))
            .collect();
        let refine_metrics = REFINE_METRICS
            .iter()
            .map(|m| (m.to_string(), agg(&g.iter().filter_map(|r| metric(r, m)).collect::<Vec<_>>())))
            .collect();
        let model_metrics = MODEL_METRICS
            .iter()
            .map(|m| (m.to_string(), agg(&g.iter().filter_map(|r| metric(r, m)).collect::<Vec<_>>())))
            .collect();
        let noise_metrics = NOISE_METRICS
            .iter()
            .map(|m| (m.to_string(), agg(&g.iter().filter_map(|r| metric(r, m)).collect::<Vec<_>>())))
            .collect();
        out.push(SummaryRow {
            scene: r0.scene.clone(),
            kind: r0.kind.clone(),
            preset: r0.preset.clone(),
            builder: r0.builder.clone(),
            mode: r0.mode.clone(),
            percent: r0.percent,
            seeds: g.len(),
            primitives: r0.primitives,
            sample_size: r0.sample_size,
            max_depth_limit: g.iter().map(|r| r.max_depth_limit).max().unwrap_or(0),
            metrics,
            sah_ratio: None,
            build_ratio: None,
            total_ratio: None,
            trace_metrics,
            measured_ratio: None,
            seconds_per_ray_ratio: None,
            break_even: None,
            refine_metrics,
            model_metrics,
            noise_metrics,
        });
        i = j;
    }
    let base: Vec<Option<(f64, f64, f64)>> = out
        .iter()
        .map(|s| {
            let b = full_line(&out, &s.scene, &s.kind)?;
            Some((b.med("sah_cost")?, b.med("build_seconds")?, b.med("total_seconds")?))
        })
        .collect();
    let traced: Vec<Option<(f64, f64, f64)>> = out
        .iter()
        .map(|s| {
            let b = full_line(&out, &s.scene, &s.kind)?;
            Some((b.med("measured_cost")?, b.med("seconds_per_ray")?, b.med("total_seconds")?))
        })
        .collect();
    for ((s, b), t) in out.iter_mut().zip(base).zip(traced) {
        if let Some((c, bt, tt)) = b {
            s.sah_ratio = s.med("sah_cost").map(|v| v / c);
            s.build_ratio = s.med("build_seconds").map(|v| v / bt);
            s.total_ratio = s.med("total_seconds").map(|v| v / tt);
        }
        if let Some((mc, spr, tt)) = t {
            s.measured_ratio = s.med("measured_cost").map(|v| v / mc);
            s.seconds_per_ray_ratio = s.med("seconds_per_ray").map(|v| v / spr);
            if s.percent < 100.0
                && let (Some(t), Some(r)) = (s.med("total_seconds"), s.med("seconds_per_ray"))
            {
                s.break_even = Some(BreakEven::new(tt - t, r - spr));
            }
        }
    }
    out
}

pub(super) fn write_summary_csv(path: &Path, summary: &[SummaryRow]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut head: Vec<String> =
        ["scene", "kind", "preset", "percent", "seeds", "primitives", "sample_size", "max_depth_limit"]
            .map(String::from)
            .to_vec();
    for m in METRICS {
        for a in ["median", "min", "max"] {
            head.push(format!("{m}_{a}"));
        }
    }
    head.extend(["sah_ratio", "build_ratio", "total_ratio"].map(String::from));
    for m in trace_metrics() {
        for a in ["median", "min", "max"] {
            head.push(format!("{m}_{a}"));
        }
    }
    head.extend(["measured_ratio", "seconds_per_ray_ratio", "break_even", "break_even_rays"].map(String::from));
    // Added with the modes: at the end, so the columns before keep their positions.
    head.push("mode".into());
    for m in REFINE_METRICS {
        for a in ["median", "min", "max"] {
            head.push(format!("{m}_{a}"));
        }
    }
    // Added with the cost models: at the end again.
    for m in MODEL_METRICS {
        for a in ["median", "min", "max"] {
            head.push(format!("{m}_{a}"));
        }
    }
    // Added with `--full-builders`.
    head.push("builder".into());
    // Added with the timing noise.
    for m in NOISE_METRICS {
        for a in ["median", "min", "max"] {
            head.push(format!("{m}_{a}"));
        }
    }
    w.write_record(&head)?;
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    for s in summary {
        let mut rec = vec![
            s.scene.clone(),
            s.kind.clone(),
            s.preset.clone(),
            s.percent.to_string(),
            s.seeds.to_string(),
            s.primitives.to_string(),
            s.sample_size.to_string(),
            s.max_depth_limit.to_string(),
        ];
        for (_, a) in &s.metrics {
            rec.push(opt(a.map(|a| a.median)));
            rec.push(opt(a.map(|a| a.min)));
            rec.push(opt(a.map(|a| a.max)));
        }
        rec.extend([opt(s.sah_ratio), opt(s.build_ratio), opt(s.total_ratio)]);
        for (_, a) in &s.trace_metrics {
            rec.push(opt(a.map(|a| a.median)));
            rec.push(opt(a.map(|a| a.min)));
            rec.push(opt(a.map(|a| a.max)));
        }
        rec.extend([
            opt(s.measured_ratio),
            opt(s.seconds_per_ray_ratio),
            s.break_even.map_or(String::new(), |b| b.kind().to_string()),
            opt(s.break_even.and_then(BreakEven::rays)),
        ]);
        rec.push(s.mode.clone());
        for (_, a) in s.refine_metrics.iter().chain(&s.model_metrics) {
            rec.push(opt(a.map(|a| a.median)));
            rec.push(opt(a.map(|a| a.min)));
            rec.push(opt(a.map(|a| a.max)));
        }
        rec.push(s.builder.clone());
        for (_, a) in &s.noise_metrics {
            rec.push(opt(a.map(|a| a.median)));
            rec.push(opt(a.map(|a| a.min)));
            rec.push(opt(a.map(|a| a.max)));
        }
        w.write_record(&rec)?;
    }
    write_atomic(path, &w.into_inner().context("flushing CSV")?)
}

pub(super) fn summary_json(s: &SummaryRow) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    m.insert("scene".into(), json!(s.scene));
    m.insert("kind".into(), json!(s.kind));
    m.insert("preset".into(), json!(s.preset));
    m.insert("builder".into(), json!(s.builder));
    m.insert("mode".into(), json!(s.mode));
    m.insert("percent".into(), json!(s.percent));
    m.insert("seeds".into(), json!(s.seeds));
    m.insert("primitives".into(), json!(s.primitives));
    m.insert("sample_size".into(), json!(s.sample_size));
    m.insert("max_depth_limit".into(), json!(s.max_depth_limit));
    for (name, a) in &s.metrics {
        m.insert(name.clone(), json!(a));
    }
    m.insert("sah_ratio".into(), json!(s.sah_ratio));
    m.insert("build_ratio".into(), json!(s.build_ratio));
    m.insert("total_ratio".into(), json!(s.total_ratio));
    for (name, a) in &s.trace_metrics {
        m.insert(name.clone(), json!(a));
    }
    m.insert("measured_ratio".into(), json!(s.measured_ratio));
    m.insert("seconds_per_ray_ratio".into(), json!(s.seconds_per_ray_ratio));
    m.insert("break_even".into(), json!(s.break_even));
    for (name, a) in s.refine_metrics.iter().chain(&s.model_metrics).chain(&s.noise_metrics) {
        m.insert(name.clone(), json!(a));
    }
    serde_json::Value::Object(m)
}

/// (scene, kind) pairs in summary order.
pub fn groups(summary: &[SummaryRow]) -> Vec<(String, String)> {
    let mut g: Vec<(String, String)> = Vec::new();
    for s in summary {
        if !g.iter().any(|(a, b)| *a == s.scene && *b == s.kind) {
            g.push((s.scene.clone(), s.kind.clone()));
        }
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_columns_generated_from_the_ray_types_keep_summary_csv_names_and_order() {
        let names: Vec<String> = trace_metrics();
        let want = "primary_rays primary_hit_fraction primary_mrays_1t primary_mrays primary_nodes_per_ray \
             primary_tests_per_ray primary_measured_cost shadow_rays shadow_hit_fraction shadow_mrays_1t \
             shadow_mrays shadow_nodes_per_ray shadow_tests_per_ray shadow_measured_cost bounce_rays \
             bounce_hit_fraction bounce_mrays_1t bounce_mrays bounce_nodes_per_ray bounce_tests_per_ray \
             bounce_measured_cost measured_cost trace_seconds_1t trace_seconds seconds_per_ray";
        assert_eq!(names, want.split_whitespace().collect::<Vec<_>>());
    }
}
