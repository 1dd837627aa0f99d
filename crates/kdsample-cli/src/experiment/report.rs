//! The experiment's outputs besides results.csv: summary over seeds, recommendations, results.json, and
//! report.md with the thesis's tables regenerated and set beside the thesis's own figures, and the two
//! modes (refill, refine) side by side.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::trace::{Heatmaps, read_heatmaps};
use super::{Plan, Row, write_atomic};
use kdsample::kdtree::BuildParams;
use kdsample::scene::PrimKind;

/// The thesis's figures (its Figures 2-8), kept in the project as data.
pub const THESIS_JSON: &str = include_str!("../../data/thesis.json");

/// Seconds per SAH unit when no triangle ray measurement of the scene exists (a nominal 1 ns).
pub const NOMINAL_SECONDS_PER_SAH: f64 = 1e-9;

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

/// The ray columns aggregated over seeds in summary.csv (after the columns above and the ratios).
pub const TRACE_METRICS: [&str; 25] = [
    "primary_rays",
    "primary_hit_fraction",
    "primary_mrays_1t",
    "primary_mrays",
    "primary_nodes_per_ray",
    "primary_tests_per_ray",
    "primary_measured_cost",
    "shadow_rays",
    "shadow_hit_fraction",
    "shadow_mrays_1t",
    "shadow_mrays",
    "shadow_nodes_per_ray",
    "shadow_tests_per_ray",
    "shadow_measured_cost",
    "bounce_rays",
    "bounce_hit_fraction",
    "bounce_mrays_1t",
    "bounce_mrays",
    "bounce_nodes_per_ray",
    "bounce_tests_per_ray",
    "bounce_measured_cost",
    "measured_cost",
    "trace_seconds_1t",
    "trace_seconds",
    "seconds_per_ray",
];

/// The refine stage's columns aggregated over seeds in summary.csv (after everything above and the mode).
pub const REFINE_METRICS: [&str; 2] = ["refine_seconds", "refined_leaves"];

fn metric(r: &Row, name: &str) -> Option<f64> {
    Some(match name {
        "refine_seconds" => r.refine_seconds,
        "refined_leaves" => r.refined_leaves as f64,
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
        "primary_rays" => r.primary_rays? as f64,
        "primary_hit_fraction" => r.primary_hit_fraction?,
        "primary_mrays_1t" => r.primary_mrays_1t?,
        "primary_mrays" => r.primary_mrays?,
        "primary_nodes_per_ray" => r.primary_nodes_per_ray?,
        "primary_tests_per_ray" => r.primary_tests_per_ray?,
        "primary_measured_cost" => r.primary_measured_cost?,
        "shadow_rays" => r.shadow_rays? as f64,
        "shadow_hit_fraction" => r.shadow_hit_fraction?,
        "shadow_mrays_1t" => r.shadow_mrays_1t?,
        "shadow_mrays" => r.shadow_mrays?,
        "shadow_nodes_per_ray" => r.shadow_nodes_per_ray?,
        "shadow_tests_per_ray" => r.shadow_tests_per_ray?,
        "shadow_measured_cost" => r.shadow_measured_cost?,
        "bounce_rays" => r.bounce_rays? as f64,
        "bounce_hit_fraction" => r.bounce_hit_fraction?,
        "bounce_mrays_1t" => r.bounce_mrays_1t?,
        "bounce_mrays" => r.bounce_mrays?,
        "bounce_nodes_per_ray" => r.bounce_nodes_per_ray?,
        "bounce_tests_per_ray" => r.bounce_tests_per_ray?,
        "bounce_measured_cost" => r.bounce_measured_cost?,
        "measured_cost" => r.measured_cost?,
        "trace_seconds_1t" => r.trace_seconds_1t?,
        "trace_seconds" => r.trace_seconds?,
        "seconds_per_ray" => r.seconds_per_ray?,
        _ => return None,
    })
}

/// Median, min and max over the seeds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Agg {
    pub median: f64,
    pub min: f64,
    pub max: f64,
}

fn agg(v: &[f64]) -> Option<Agg> {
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
    /// The [`TRACE_METRICS`] over the seeds (all `None` for points and untraced rows).
    pub trace_metrics: Vec<(String, Option<Agg>)>,
    /// Median measured cost per ray / the 100% line's.
    pub measured_ratio: Option<f64>,
    /// Median measured seconds per ray / the 100% line's.
    pub seconds_per_ray_ratio: Option<f64>,
    /// Ray count below which this percent beats the full build (None at 100% or without measurements).
    pub break_even: Option<BreakEven>,
    /// The [`REFINE_METRICS`] over the seeds.
    pub refine_metrics: Vec<(String, Option<Agg>)>,
}

impl SummaryRow {
    pub fn med(&self, name: &str) -> Option<f64> {
        self.metrics
            .iter()
            .chain(&self.trace_metrics)
            .chain(&self.refine_metrics)
            .find(|(n, _)| n == name)
            .and_then(|(_, a)| a.map(|a| a.median))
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
    let full = |s: &&SummaryRow| s.scene == scene && s.kind == kind && s.percent == 100.0;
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

/// A ray count for people: 950, 12.3k, 4.56M, 1.23G.
pub fn ray_count(n: f64) -> String {
    let a = n.abs();
    if a >= 1e9 {
        format!("{:.2}G", n / 1e9)
    } else if a >= 1e6 {
        format!("{:.2}M", n / 1e6)
    } else if a >= 1e4 {
        format!("{:.1}k", n / 1e3)
    } else {
        format!("{n:.0}")
    }
}

/// Pearson's correlation coefficient of paired samples (None for fewer than 3 pairs or no spread).
pub fn pearson(pairs: &[(f64, f64)]) -> Option<f64> {
    let n = pairs.len();
    if n < 3 {
        return None;
    }
    let (mx, my) = pairs.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (mx, my) = (mx / n as f64, my / n as f64);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for &(x, y) in pairs {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx) * (x - mx);
        syy += (y - my) * (y - my);
    }
    (sxx > 0.0 && syy > 0.0).then(|| sxy / (sxx * syy).sqrt())
}

/// How well the SAH cost predicts measured ray cost across a scene's percents (medians per percent).
#[derive(Clone, Debug, Serialize)]
pub struct Correlation {
    pub scene: String,
    pub kind: String,
    pub mode: String,
    /// Percents with both numbers.
    pub percents: usize,
    /// Pearson r of SAH cost with the measured cost per ray over all rays, and per ray type.
    pub sah_vs_measured: Option<f64>,
    pub sah_vs_primary: Option<f64>,
    pub sah_vs_shadow: Option<f64>,
    pub sah_vs_bounce: Option<f64>,
    /// Pearson r of SAH cost with the measured seconds per ray (all threads).
    pub sah_vs_seconds_per_ray: Option<f64>,
    /// Pearson r of the measured cost with the measured seconds per ray.
    pub measured_vs_seconds_per_ray: Option<f64>,
}

/// Correlations for every scene x kind x mode with measured rays.
pub fn correlations(summary: &[SummaryRow]) -> Vec<Correlation> {
    groups(summary)
        .into_iter()
        .flat_map(|(scene, kind)| modes(summary).into_iter().map(move |m| (scene.clone(), kind.clone(), m)))
        .filter_map(|(scene, kind, mode)| {
            let g: Vec<&SummaryRow> =
                summary.iter().filter(|s| s.scene == scene && s.kind == kind && s.mode == mode).collect();
            let pairs = |x: &str, y: &str| -> Vec<(f64, f64)> {
                g.iter().filter_map(|s| Some((s.med(x)?, s.med(y)?))).collect()
            };
            let n = pairs("sah_cost", "measured_cost").len();
            (n > 0).then(|| Correlation {
                percents: n,
                sah_vs_measured: pearson(&pairs("sah_cost", "measured_cost")),
                sah_vs_primary: pearson(&pairs("sah_cost", "primary_measured_cost")),
                sah_vs_shadow: pearson(&pairs("sah_cost", "shadow_measured_cost")),
                sah_vs_bounce: pearson(&pairs("sah_cost", "bounce_measured_cost")),
                sah_vs_seconds_per_ray: pearson(&pairs("sah_cost", "seconds_per_ray")),
                measured_vs_seconds_per_ray: pearson(&pairs("measured_cost", "seconds_per_ray")),
                scene,
                kind,
                mode,
            })
        })
        .collect()
}

/// Groups rows (in plan order) by scene x kind x mode x percent.
pub fn summarize(rows: &[Row]) -> Vec<SummaryRow> {
    let mut out: Vec<SummaryRow> = Vec::new();
    let mut i = 0;
    while i < rows.len() {
        let r0 = &rows[i];
        let j = i + rows[i..]
            .iter()
            .take_while(|r| r.scene == r0.scene && r.kind == r0.kind && r.mode == r0.mode && r.percent == r0.percent)
            .count();
        let g = &rows[i..j];
        let metrics = METRICS
            .iter()
            .map(|m| (m.to_string(), agg(&g.iter().filter_map(|r| metric(r, m)).collect::<Vec<_>>())))
            .collect();
        let trace_metrics = TRACE_METRICS
            .iter()
            .map(|m| (m.to_string(), agg(&g.iter().filter_map(|r| metric(r, m)).collect::<Vec<_>>())))
            .collect();
        let refine_metrics = REFINE_METRICS
            .iter()
            .map(|m| (m.to_string(), agg(&g.iter().filter_map(|r| metric(r, m)).collect::<Vec<_>>())))
            .collect();
        out.push(SummaryRow {
            scene: r0.scene.clone(),
            kind: r0.kind.clone(),
            preset: r0.preset.clone(),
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

/// The recommended mode and percent for a scene and kind by both criteria, chosen over every (mode,
/// percent) pair of the run.
#[derive(Clone, Debug, Serialize)]
pub struct Recommendation {
    pub scene: String,
    pub kind: String,
    /// (a) The knee: the pair with p < 100 with the largest time saving per unit of SAH-cost increase.
    pub knee_percent: Option<f64>,
    pub knee_mode: Option<String>,
    /// (1 - T(p)/T(100)) / (C(p)/C(100) - 1) at the knee (infinite when the cost did not rise).
    pub knee_score: Option<f64>,
    /// (b) The pair minimising T + R * t_ray.
    pub budget_percent: Option<f64>,
    pub budget_mode: Option<String>,
    /// T + R * t_ray of that pair, in seconds.
    pub budget_seconds: Option<f64>,
    /// T + R * t_ray of the full build, in seconds.
    pub full_budget_seconds: Option<f64>,
    /// The chosen pair's T and t_ray as ratios to the full build's.
    pub budget_time_ratio: Option<f64>,
    pub budget_ray_ratio: Option<f64>,
    /// The ray counts R between which the chosen pair has the least T + R * t_ray of all pairs
    /// (`best_to_rays` None: no upper end).
    pub best_from_rays: Option<f64>,
    pub best_to_rays: Option<f64>,
    pub ray_budget: f64,
    /// Where t_ray came from: "measured" (traced rays: mean seconds per primary, shadow and bounce ray, all
    /// threads), "scaled" (SAH x the scene's measured seconds per SAH unit on triangles) or "nominal" (SAH x 1 ns).
    pub ray_cost_source: String,
    /// The choice (b) in one plain sentence.
    pub sentence: String,
}

/// The ray counts R >= 0 over which line `c` of `lines` (T, t) has the least `T + R t` (inclusive; the
/// upper end None when unbounded), or None when it never does.
pub fn best_range(lines: &[(f64, f64)], c: usize) -> Option<(f64, Option<f64>)> {
    let (tc, rc) = lines[c];
    let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
    for (j, &(tj, rj)) in lines.iter().enumerate() {
        if j == c {
            continue;
        }
        let (dr, dt) = (rc - rj, tj - tc);
        if dr > 0.0 {
            hi = hi.min(dt / dr);
        } else if dr < 0.0 {
            lo = lo.max(dt / dr);
        } else if dt < 0.0 {
            return None;
        }
    }
    (lo <= hi).then_some((lo, hi.is_finite().then_some(hi)))
}

/// "0..1.2M rays", "from 3.4M rays up" or "any ray count".
fn range_text(from: f64, to: Option<f64>) -> String {
    match (from > 0.0, to) {
        (false, None) => "any ray count".into(),
        (false, Some(t)) => format!("0..{} rays", ray_count(t)),
        (true, None) => format!("{} rays and more", ray_count(from)),
        (true, Some(t)) => format!("{}..{} rays", ray_count(from), ray_count(t)),
    }
}

/// Both recommendations for every scene x kind in the summary.
pub fn recommend(summary: &[SummaryRow], ray_budget: f64) -> Vec<Recommendation> {
    let mut out = Vec::new();
    for (scene, kind) in groups(summary) {
        let g: Vec<&SummaryRow> = summary.iter().filter(|s| s.scene == scene && s.kind == kind).collect();
        // (a) knee
        let mut knee: Option<(f64, f64, &SummaryRow)> = None; // (score, saving, line)
        for s in g.iter().filter(|s| s.percent < 100.0) {
            let (Some(cr), Some(tr)) = (s.sah_ratio, s.total_ratio) else { continue };
            let saving = 1.0 - tr;
            let rise = cr - 1.0;
            let score = if rise > 1e-12 {
                saving / rise
            } else if saving > 0.0 {
                f64::INFINITY
            } else {
                continue;
            };
            let better = match knee {
                None => true,
                Some((bs, bsave, _)) => score > bs || (score == bs && saving > bsave),
            };
            if better {
                knee = Some((score, saving, s));
            }
        }
        // (b) build time + R x cost per ray
        let tri_unit =
            full_line(summary, &scene, "triangles").and_then(|s| Some(s.med("seconds_per_ray")? / s.med("sah_cost")?));
        let source = if kind == "triangles" && g.iter().all(|s| s.med("seconds_per_ray").is_some()) {
            "measured"
        } else if tri_unit.is_some() {
            "scaled"
        } else {
            "nominal"
        };
        let per_ray = |s: &SummaryRow| -> Option<f64> {
            let c = s.med("sah_cost")?;
            Some(match source {
                "measured" => s.med("seconds_per_ray")?,
                "scaled" => c * tri_unit.unwrap_or(NOMINAL_SECONDS_PER_SAH),
                _ => c * NOMINAL_SECONDS_PER_SAH,
            })
        };
        // (line, T, t_ray) of every pair with both numbers; the full build once, as its baseline line (the
        // other modes' 100% lines build the same tree and differ from it only by timing noise).
        let full_ref = full_line(summary, &scene, &kind);
        let cands: Vec<(&SummaryRow, f64, f64)> = g
            .iter()
            .filter(|s| s.percent < 100.0 || full_ref.is_some_and(|f| std::ptr::eq(f, **s)))
            .filter_map(|s| Some((*s, s.med("total_seconds")?, per_ray(s)?)))
            .collect();
        let best = (0..cands.len()).fold(None, |b: Option<usize>, i| {
            let v = |i: usize| cands[i].1 + ray_budget * cands[i].2;
            if b.is_none_or(|b| v(i) < v(b)) { Some(i) } else { b }
        });
        let full = full_ref.and_then(|s| Some((s.med("total_seconds")?, per_ray(s)?)));
        let lines: Vec<(f64, f64)> = cands.iter().map(|c| (c.1, c.2)).collect();
        let range = best.and_then(|b| best_range(&lines, b));
        let b = best.map(|i| cands[i]);
        let time_ratio = b.zip(full).map(|(b, f)| b.1 / f.0);
        let ray_ratio = b.zip(full).map(|(b, f)| b.2 / f.1);
        let sentence = match b {
            None => format!("{scene} ({kind}): no pair with both a build time and a ray cost."),
            Some((s, t, r)) => {
                let what = if s.percent == 100.0 {
                    "the full build (100%)".to_string()
                } else {
                    format!("{} at {}%", s.mode, s.percent)
                };
                let rays = if source == "measured" { "rays" } else { "rays (estimated from the SAH cost)" };
                let ratios = match (time_ratio, ray_ratio) {
                    (Some(tr), Some(rr)) if s.percent < 100.0 => {
                        format!(" — {tr:.2}x the full build's time, {rays} x{rr:.2}")
                    }
                    _ => String::new(),
                };
                let range = range.map_or(String::new(), |(lo, hi)| format!("; best for {}", range_text(lo, hi)));
                let vs = match full {
                    Some((ft, fr)) if s.percent < 100.0 => format!(
                        " (at {} rays: {:.3} s against the full build's {:.3} s)",
                        ray_count(ray_budget),
                        t + ray_budget * r,
                        ft + ray_budget * fr
                    ),
                    _ => format!(
                        " (at {} rays: {:.3} s; no sampled pair beats it)",
                        ray_count(ray_budget),
                        t + ray_budget * r
                    ),
                };
                format!("{scene} ({kind}): {what}{ratios}{range}{vs}.")
            }
        };
        out.push(Recommendation {
            scene,
            kind,
            knee_percent: knee.map(|k| k.2.percent),
            knee_mode: knee.map(|k| k.2.mode.clone()),
            knee_score: knee.map(|k| k.0),
            budget_percent: b.map(|b| b.0.percent),
            budget_mode: b.map(|b| b.0.mode.clone()),
            budget_seconds: b.map(|b| b.1 + ray_budget * b.2),
            full_budget_seconds: full.map(|f| f.0 + ray_budget * f.1),
            budget_time_ratio: time_ratio,
            budget_ray_ratio: ray_ratio,
            best_from_rays: range.map(|r| r.0),
            best_to_rays: range.and_then(|r| r.1),
            ray_budget,
            ray_cost_source: source.into(),
            sentence,
        });
    }
    out
}

/// The run's context for results.json and report.md.
pub fn context(plan: &Plan, wall_seconds: f64, wall_seconds_before: f64) -> serde_json::Value {
    json!({
        "version": env!("CARGO_PKG_VERSION"),
        "parameters": {
            "scenes": plan.scenes,
            "kinds": plan.kinds,
            "modes": plan.modes.iter().map(|m| m.name()).collect::<Vec<_>>(),
            "refine_top_rule": kdsample::sample::TopRule::DEFAULT.name(),
            "percents": plan.percents,
            "seeds": plan.seeds,
            "points_preset": plan.points_preset.name(),
            "triangles_preset": plan.triangles_preset.name(),
            "points_params": BuildParams::preset(plan.points_preset),
            "triangles_params": BuildParams::preset(plan.triangles_preset),
            "depth_from": plan.depth_from.name(),
            "ray_budget": plan.ray_budget,
            "ray_view_size": plan.ray_view,
            "trace": plan.trace(),
            "bounce_seed": super::trace::BOUNCE_SEED,
            "timing_runs": super::trace::TIMING_RUNS,
            "quick": plan.quick,
            "resume": plan.resume,
        },
        "threads": rayon::current_num_threads(),
        "cpu_model": cpu_model(),
        "load_average": load_average(),
        "date": utc_now(),
        "wall_seconds": wall_seconds,
        "wall_seconds_total": wall_seconds_before + wall_seconds,
    })
}

/// The 1-minute load average from /proc/loadavg when the run ended (None elsewhere): how busy the machine was.
pub fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg").ok()?.split_whitespace().next()?.parse().ok()
}

/// The CPU's model name from /proc/cpuinfo ("unknown" elsewhere).
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// The current UTC time as ISO 8601, from the system clock (civil-from-days, no date crate).
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem / 60 % 60, rem % 60)
}

fn write_summary_csv(path: &Path, summary: &[SummaryRow]) -> Result<()> {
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
    for m in TRACE_METRICS {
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
        for (_, a) in &s.refine_metrics {
            rec.push(opt(a.map(|a| a.median)));
            rec.push(opt(a.map(|a| a.min)));
            rec.push(opt(a.map(|a| a.max)));
        }
        w.write_record(&rec)?;
    }
    write_atomic(path, &w.into_inner().context("flushing CSV")?)
}

fn summary_json(s: &SummaryRow) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    m.insert("scene".into(), json!(s.scene));
    m.insert("kind".into(), json!(s.kind));
    m.insert("preset".into(), json!(s.preset));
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
    for (name, a) in &s.refine_metrics {
        m.insert(name.clone(), json!(a));
    }
    serde_json::Value::Object(m)
}

/// A file-name-safe form of a scene spec.
pub fn slug(scene: &str) -> String {
    let base = if scene.starts_with("builtin:") {
        scene.to_string()
    } else {
        Path::new(scene).file_name().map_or(scene.to_string(), |n| n.to_string_lossy().into_owned())
    };
    base.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect()
}

/// The wall time of the run so far in OUT/results.json (all its invocations), 0 when there is none.
pub fn previous_wall_seconds(out: &Path) -> f64 {
    let Ok(text) = std::fs::read_to_string(out.join("results.json")) else { return 0.0 };
    let Ok(doc) = serde_json::from_str::<serde_json::Value>(&text) else { return 0.0 };
    let c = &doc["context"];
    c["wall_seconds_total"].as_f64().or_else(|| c["wall_seconds"].as_f64()).unwrap_or(0.0)
}

/// What `write_outputs` wrote, and the verdict in a few lines for the terminal.
pub struct Outputs {
    pub written: Vec<String>,
    pub verdict: Vec<String>,
}

/// One line per scene and kind: the recommended mode and percent for the ray budget and what it saves.
pub fn verdict_lines(recs: &[Recommendation]) -> Vec<String> {
    recs.iter()
        .map(|r| {
            let head = format!("{} ({})", r.scene, r.kind);
            match (r.budget_percent, r.budget_seconds, r.full_budget_seconds) {
                (Some(p), Some(t), Some(full)) => {
                    let mode = r.budget_mode.as_deref().unwrap_or("refill");
                    let what = if p >= 100.0 { "the full build".to_string() } else { format!("{mode} at {p}%") };
                    let saving = if full > 0.0 { 100.0 * (1.0 - t / full) } else { 0.0 };
                    let source = match r.ray_cost_source.as_str() {
                        "measured" => String::new(),
                        s => format!("; ray time {s} from the SAH, not traced"),
                    };
                    format!(
                        "{head}: for {:.0} rays use {what}: {t:.2} s build + trace against {full:.2} s at 100% \
                         ({saving:.0}% less{source})",
                        r.ray_budget
                    )
                }
                _ => format!("{head}: no recommendation (no full build in the plan)"),
            }
        })
        .collect()
}

/// One sentence on the thesis's choice of 50%: its SAH rose 3.5-21% there; ours at 50% in the refill
/// mode (the thesis's method), per scene and kind, from the summary.
fn thesis_agreement(summary: &[SummaryRow]) -> String {
    let ours: Vec<String> = summary
        .iter()
        .filter(|r| r.percent == 50.0 && r.mode == "refill")
        .filter_map(|r| Some(format!("{} {} x{:.2}", r.scene, r.kind, r.sah_ratio?)))
        .collect();
    let ours = if ours.is_empty() { "no 50% refill rows in this run".to_string() } else { ours.join(", ") };
    format!(
        "The thesis chose 50% for its scenes, where its SAH cost rose to x1.035-x1.21 of the full build's \
         (its Figure 3); the refill mode's SAH at 50% here, as a ratio to 100%: {ours}. The tables \
         \"Ratios to 100%\" below set every percent beside the thesis's."
    )
}

/// Writes summary.csv, results.json, plots/ and report.md; returns the paths written and the verdict.
pub fn write_outputs(plan: &Plan, rows: &[Row], wall_seconds: f64, wall_seconds_before: f64) -> Result<Outputs> {
    let out = &plan.out;
    let summary = summarize(rows);
    let recs = recommend(&summary, plan.ray_budget);
    let corr = correlations(&summary);
    let heat: Vec<Heatmaps> = if plan.trace() {
        groups(&summary)
            .iter()
            .filter(|(_, k)| k == "triangles")
            .filter_map(|(s, k)| read_heatmaps(out, &format!("{}_{k}", slug(s))))
            .collect()
    } else {
        Vec::new()
    };
    let ctx = context(plan, wall_seconds, wall_seconds_before);
    let mut written = vec![out.join("results.csv").display().to_string()];
    let p = out.join("summary.csv");
    write_summary_csv(&p, &summary)?;
    written.push(p.display().to_string());
    let doc = json!({
        "context": ctx,
        "rows": rows,
        "summary": summary.iter().map(summary_json).collect::<Vec<_>>(),
        "recommendations": recs,
        "correlations": corr,
        "heatmaps": heat,
    });
    let p = out.join("results.json");
    write_atomic(&p, serde_json::to_string_pretty(&doc)?.as_bytes())?;
    written.push(p.display().to_string());
    let plots = super::plot::write_plots(&out.join("plots"), &summary);
    let (plot_files, plot_error) = match plots {
        Ok(files) => (files, None),
        Err(e) => (Vec::new(), Some(format!("{e:#}"))),
    };
    if let Some(e) = &plot_error
        && !plan.quiet
    {
        eprintln!("kdsample: warning: plots not written: {e}");
    }
    written.extend(plot_files.iter().map(|f| out.join(f).display().to_string()));
    written.extend(heat.iter().flat_map(|h| h.images.iter().map(|i| out.join(&i.file).display().to_string())));
    let md = markdown(
        plan,
        &ctx,
        &summary,
        &recs,
        &Extras { corr: &corr, heat: &heat, plots: &plot_files },
        plot_error.as_deref(),
    )?;
    let p = out.join("report.md");
    write_atomic(&p, md.as_bytes())?;
    written.push(p.display().to_string());
    Ok(Outputs { written, verdict: verdict_lines(&recs) })
}

/// The thesis's data file, parsed.
#[derive(Deserialize)]
pub struct Thesis {
    pub source: String,
    pub note: String,
    pub scenes: Vec<ThesisScene>,
    pub percents: Vec<f64>,
    pub sah_cost: std::collections::BTreeMap<String, Vec<f64>>,
    pub build_seconds: std::collections::BTreeMap<String, Vec<f64>>,
    /// Figures 5-8: total nodes and levels per percent (absent from older copies of the file).
    #[serde(default)]
    pub nodes: std::collections::BTreeMap<String, Vec<f64>>,
    #[serde(default)]
    pub levels: std::collections::BTreeMap<String, Vec<f64>>,
}

#[derive(Deserialize)]
pub struct ThesisScene {
    pub name: String,
    pub primitives: u64,
    pub max_levels_allowed: u32,
}

pub fn thesis() -> Result<Thesis> {
    serde_json::from_str(THESIS_JSON).context("parsing data/thesis.json")
}

/// `12.3 s`, or `40.0 s in all (12.3 s in this invocation, resumed)` after a resume.
fn wall_time_text(ctx: &serde_json::Value) -> String {
    let now = ctx["wall_seconds"].as_f64().unwrap_or(0.0);
    let total = ctx["wall_seconds_total"].as_f64().unwrap_or(now);
    if total > now + 0.05 {
        format!("{total:.1} s in all ({now:.1} s in this invocation, resumed)")
    } else {
        format!("{now:.1} s")
    }
}

fn f(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// What report.md shows besides the summary: correlations, heatmaps and plot files.
struct Extras<'a> {
    corr: &'a [Correlation],
    heat: &'a [Heatmaps],
    plots: &'a [String],
}

/// report.md: context, the thesis's Figures 2-8 regenerated, ratios beside the thesis's, measured rays,
/// recommendations, plots.
fn markdown(
    plan: &Plan,
    ctx: &serde_json::Value,
    summary: &[SummaryRow],
    recs: &[Recommendation],
    ex: &Extras,
    plot_error: Option<&str>,
) -> Result<String> {
    let plots = ex.plots;
    let th = thesis()?;
    let mut md = String::new();
    let w = &mut md;
    writeln!(w, "# Sampled construction of SAH k-d trees: the thesis's experiment\n")?;
    writeln!(
        w,
        "kdsample {} on {} ({} threads), {}; wall time {}; load average {} at the end.\n",
        ctx["version"].as_str().unwrap_or(""),
        ctx["cpu_model"].as_str().unwrap_or(""),
        ctx["threads"],
        ctx["date"].as_str().unwrap_or(""),
        wall_time_text(ctx),
        f(ctx["load_average"].as_f64(), 2)
    )?;
    writeln!(w, "## Verdict\n")?;
    writeln!(w, "For a budget of {:.0} rays per tree (`--ray-budget`):\n", plan.ray_budget)?;
    for line in verdict_lines(recs) {
        writeln!(w, "- {line}")?;
    }
    writeln!(w, "\n{}\n", thesis_agreement(summary))?;
    writeln!(
        w,
        "Method: for each scene, kind, percent p and seed: shuffle the primitives with a seeded PCG generator \
         (points: the distinct vertices; corners: three per triangle, duplicates kept), take the first ceil(p% x N), build the SAH tree on them, empty its leaves, \
         refill them with all N primitives and compute the SAH cost bottom-up (leaf `isect x n`, inner \
         `trav + SA_L/SA x C(L) + SA_R/SA x C(R)`). Presets: points `{}`, triangles `{}`; depth rule from the {} \
         count; {} seeds (1..={}); tables show medians over the seeds. Times are wall seconds with all threads: \
         *build* is the builder's own time, *total* adds sampling, refilling and costing.\n",
        plan.points_preset.name(),
        plan.triangles_preset.name(),
        plan.depth_from.name(),
        plan.seeds,
        plan.seeds
    )?;
    if plan.scenes.iter().all(|s| super::DEFAULT_SCENES.contains(&s.as_str()))
        || plan.scenes.iter().all(|s| super::QUICK_SCENES.contains(&s.as_str()))
    {
        writeln!(
            w,
            "Scenes: the {} built-in set, four procedural scenes of different character, at sizes chosen so that \
             the whole run takes a few minutes on a 2-core machine (the thesis's scenes had 0.43M to 5.5M points; \
             larger sizes are available, see `kdsample scenes`).\n",
            if plan.quick { "`--quick`" } else { "default" }
        )?;
    }
    let all = summary;
    let all_modes = modes(all);
    let thesis_mode = plan.thesis_mode().name();
    if all_modes.iter().any(|m| m != "refill") {
        writeln!(
            w,
            "Modes: **refill** is the method above, the thesis's; **refine** then builds, exactly and with the same \
             builder, on every refilled leaf that the preset's stopping rules, applied to its full primitive count \
             and the full set's depth budget, would still split (the tree on the sample is sized by the top rule \
             `{}`), so the leaves are the full build's kind again. At 100% both modes are the full build. The \
             thesis's tables below show the **{thesis_mode}** mode; section *Refill and refine side by side* \
             compares the modes, and the recommendation chooses mode and percent together. Ratios (*x*) are to \
             the full build, the {thesis_mode} mode's 100% line.\n",
            kdsample::sample::TopRule::DEFAULT.name()
        )?;
    }
    let thesis_lines: Vec<SummaryRow> = all.iter().filter(|s| s.mode == thesis_mode).cloned().collect();
    let summary = &thesis_lines[..];
    let groups = groups(summary);
    for kind in [PrimKind::Points, PrimKind::Corners, PrimKind::Triangles] {
        let kname = kind.to_string();
        let scenes: Vec<&str> = groups.iter().filter(|(_, k)| *k == kname).map(|(s, _)| s.as_str()).collect();
        if scenes.is_empty() {
            continue;
        }
        let get = |scene: &str, p: f64| summary.iter().find(|s| s.scene == scene && s.kind == kname && s.percent == p);
        let percents: Vec<f64> = {
            let mut v: Vec<f64> = Vec::new();
            for s in summary.iter().filter(|s| s.kind == kname) {
                if !v.contains(&s.percent) {
                    v.push(s.percent);
                }
            }
            v
        };
        writeln!(w, "## {kname}\n")?;
        // Figure 2
        writeln!(w, "### Tree levels and primitive numbers (thesis Figure 2)\n")?;
        writeln!(w, "| | {} |", scenes.join(" | "))?;
        writeln!(w, "|---|{}", "---|".repeat(scenes.len()))?;
        let row = |name: &str, val: &dyn Fn(&SummaryRow) -> String| -> String {
            let cells: Vec<String> =
                scenes.iter().map(|s| get(s, 100.0).or_else(|| get(s, percents[0])).map_or("-".into(), val)).collect();
            format!("| {name} | {} |", cells.join(" | "))
        };
        writeln!(w, "{}", row("max tree levels allowed", &|s| s.max_depth_limit.to_string()))?;
        writeln!(w, "{}", row("levels reached (full build)", &|s| f(s.med("max_depth"), 0)))?;
        writeln!(w, "{}", row("primitives", &|s| s.primitives.to_string()))?;
        writeln!(w)?;
        // Figures 3 and 4
        let mut tables = vec![
            ("SAH cost per percent (thesis Figure 3)".to_string(), "sah_cost", 3, 1.0),
            ("Build time per percent, builder only, seconds (thesis Figure 4)".to_string(), "build_seconds", 3, 1.0),
            ("Refill time per percent, seconds".to_string(), "refill_seconds", 3, 1.0),
            ("Total time per percent: sample + build + refill + cost, seconds".to_string(), "total_seconds", 3, 1.0),
        ];
        if kind == PrimKind::Triangles {
            tables.push((
                format!(
                    "Measured time per ray, ns (standard view at {0}x{0}, primary + one shadow ray per hit, all \
                     threads, faster of two runs)",
                    plan.ray_view
                ),
                "ray_seconds",
                0,
                1e9,
            ));
        }
        for (title, m, digits, scale) in tables {
            writeln!(w, "### {title}\n")?;
            writeln!(w, "| percent | {} |", scenes.join(" | "))?;
            writeln!(w, "|---|{}", "---|".repeat(scenes.len()))?;
            for &p in &percents {
                let cells: Vec<String> =
                    scenes.iter().map(|s| f(get(s, p).and_then(|r| r.med(m)).map(|v| v * scale), digits)).collect();
                writeln!(w, "| {p} | {} |", cells.join(" | "))?;
            }
            writeln!(w)?;
        }
        // Figures 5-8
        for s in &scenes {
            writeln!(w, "### Nodes and levels per percent: {s} (thesis Figures 5-8)\n")?;
            writeln!(
                w,
                "| percent | sample | nodes | inner nodes | leaves | leaves with 1 primitive | empty leaves | levels | \
                 primitive refs |"
            )?;
            writeln!(w, "|---|---|---|---|---|---|---|---|---|")?;
            for &p in &percents {
                let Some(r) = get(s, p) else { continue };
                writeln!(
                    w,
                    "| {p} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    r.sample_size,
                    f(r.med("nodes"), 0),
                    f(r.med("inner_nodes"), 0),
                    f(r.med("leaves"), 0),
                    f(r.med("leaves_one_prim"), 0),
                    f(r.med("empty_leaves"), 0),
                    f(r.med("max_depth"), 0),
                    f(r.med("prim_refs"), 0)
                )?;
            }
            writeln!(w)?;
        }
        // Ratios beside the thesis's
        writeln!(w, "### Ratios to 100%: SAH cost x, build time x (ours: total time), beside the thesis's\n")?;
        writeln!(
            w,
            "Ours are {kname}; the thesis's columns are **the thesis's own figures** (points, its machine; from \
             `data/thesis.json`).\n"
        )?;
        let mut head: Vec<String> = scenes.iter().map(|s| format!("{s} SAH x | {s} time x")).collect();
        head.extend(th.scenes.iter().map(|t| format!("thesis {0} SAH x | thesis {0} time x", t.name)));
        writeln!(w, "| percent | {} |", head.join(" | "))?;
        writeln!(w, "|---|{}", "---|---|".repeat(scenes.len() + th.scenes.len()))?;
        for &p in &percents {
            let mut cells: Vec<String> = scenes
                .iter()
                .map(|s| {
                    let r = get(s, p);
                    format!("{} | {}", f(r.and_then(|r| r.sah_ratio), 3), f(r.and_then(|r| r.total_ratio), 3))
                })
                .collect();
            let ti = th.percents.iter().position(|&q| q == p);
            for t in &th.scenes {
                let ratio = |m: &std::collections::BTreeMap<String, Vec<f64>>| {
                    let v = m.get(&t.name)?;
                    Some(v[ti?] / v[th.percents.iter().position(|&q| q == 100.0)?])
                };
                cells.push(format!("{} | {}", f(ratio(&th.sah_cost), 3), f(ratio(&th.build_seconds), 3)));
            }
            writeln!(w, "| {p} | {} |", cells.join(" | "))?;
        }
        writeln!(w)?;
    }
    super::thesis_table::section(w, &th, all, thesis_mode)?;
    measured_section(w, plan, all, ex)?;
    if all_modes.len() > 1 {
        side_by_side(w, all, &all_modes)?;
    }
    // Recommendations
    writeln!(w, "## Recommendations\n")?;
    writeln!(
        w,
        "With T(p) the median total time (sample + build + refill + refine + cost) and C(p) the median SAH cost \
         at p%, both chosen over every mode and percent of the run:\n\n\
         - **(a) knee** (the thesis's criterion made explicit): among p < 100, the mode and p maximising \
         `(1 - T(p)/T(100)) / (C(p)/C(100) - 1)`, the build-time saving per unit of relative SAH-cost increase; \
         a p whose cost did not rise at all while time fell scores infinity (ties: larger saving).\n\
         - **(b) ray budget**: the mode and p minimising `T(p) + R x t_ray(p)` for R = {} rays. For triangles t_ray is \
         measured: the mean seconds per ray (all threads) over the standard view's primary rays at {}x{} pixels, \
         one shadow ray and one diffuse bounce ray per hit, traced through that very tree (section *Real rays*). \
         For points (no surface, no rays) t_ray = C(p) x the scene's measured seconds per SAH unit on its 100% \
         triangle tree (\"scaled\"), or C(p) x 1 ns without one (\"nominal\", e.g. with `--no-trace`).\n",
        plan.ray_budget, plan.ray_view, plan.ray_view
    )?;
    writeln!(
        w,
        "| scene | kind | (a) knee mode | (a) knee percent | knee score | (b) budget mode | (b) budget percent | \
         T + R x t_ray (s) | full build's T + R x t_ray (s) | t_ray from |"
    )?;
    writeln!(w, "|---|---|---|---|---|---|---|---|---|---|")?;
    for r in recs {
        writeln!(
            w,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.scene,
            r.kind,
            r.knee_mode.as_deref().unwrap_or("-"),
            r.knee_percent.map_or("-".into(), |p| p.to_string()),
            f(r.knee_score, 2),
            r.budget_mode.as_deref().unwrap_or("-"),
            r.budget_percent.map_or("-".into(), |p| p.to_string()),
            f(r.budget_seconds, 3),
            f(r.full_budget_seconds, 3),
            r.ray_cost_source
        )?;
    }
    writeln!(
        w,
        "\n(b) in words, with the ray counts over which the chosen mode and percent stay the best of all pairs \
         (the lower envelope of the lines `T + R x t_ray`):\n"
    )?;
    for r in recs {
        writeln!(w, "- {}", r.sentence)?;
    }
    writeln!(w, "\nThe thesis concluded that 50% is the best trade-off for its scenes.\n")?;
    // Plots
    writeln!(w, "## Plots (thesis Figures 9-12 and more)\n")?;
    if let Some(e) = plot_error {
        writeln!(w, "Plots could not be drawn: {e}\n")?;
    }
    for p in plots.iter().filter(|p| p.ends_with(".svg") && !is_ray_plot(p)) {
        writeln!(w, "![{p}]({p})\n")?;
    }
    writeln!(w, "PNG versions of every plot are beside the SVGs in `plots/`.\n")?;
    writeln!(w, "---\nThesis data: {}. {}", th.source, th.note)?;
    Ok(md)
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

/// Whether a plot file belongs to the measured-rays section (drawn there, not in the general list).
fn is_ray_plot(p: &str) -> bool {
    p.contains("_measured_vs_sah") || p.contains("_trace_vs_build")
}

/// The section on real rays: per scene, SAH beside measured cost, speed, build time and break-even rays;
/// correlations; heatmaps; the two ray plots.
fn measured_section(w: &mut String, plan: &Plan, summary: &[SummaryRow], ex: &Extras) -> Result<()> {
    let scenes: Vec<String> = groups(summary)
        .into_iter()
        .filter(|(_, k)| k == "triangles")
        .filter(|(s, k)| summary.iter().any(|r| r.scene == *s && r.kind == *k && r.med("measured_cost").is_some()))
        .map(|(s, _)| s)
        .collect();
    writeln!(w, "## Real rays through every triangle tree: measured cost beside the SAH estimate\n")?;
    if scenes.is_empty() {
        writeln!(
            w,
            "No rays were traced in this run (`--no-trace` or `--ray-view 0`): the tables above give SAH costs \
             only. Points have no surface, so points trees are never traced.\n"
        )?;
        return Ok(());
    }
    let params = BuildParams::preset(plan.triangles_preset);
    let all_modes = modes(summary);
    let multi = all_modes.len() > 1;
    writeln!(
        w,
        "For every triangles tree (every scene x percent x seed) the standard view's primary rays at {v}x{v} \
         pixels are traced, then one shadow ray per primary hit toward the point light and one cosine-weighted \
         diffuse bounce ray per primary hit (directions from a fixed seed, so every tree of a scene traces the very \
         same rays; sampling changes speed, never hits). Each ray type is traced three times: once with counters \
         (nodes visited, triangles tested, hits), then uncounted on 1 thread and on all threads, the faster of {runs} \
         runs each, so counting does not distort the timing. The **measured cost** per ray is \
         `trav x nodes + isect x tests` with the preset's own costs (trav {trav}, isect {isect}), the quantity the \
         SAH cost estimates; the SAH assumes a ray that crosses the whole tree, real rays stop at their first hit. \
         Tables show medians over the seeds; *x* columns are ratios to 100%; *T(p)* is the total build time (sample \
         + build + refill + cost), *trace s* the all-threads time for all the tree's rays, *ns/ray* their mean. \
         Points have no surface: points trees keep the SAH cost only.\n",
        v = plan.ray_view,
        runs = super::trace::TIMING_RUNS,
        trav = params.trav_cost,
        isect = params.isect_cost,
    )?;
    writeln!(
        w,
        "**Break-even ray count**: below it, sampling at p beats the full build, i.e. \
         `T(p) + R t(p) < T(100) + R t(100)` for R rays, at R < (T(100) - T(p)) / (t(p) - t(100)) with t the \
         measured seconds per ray; *always* when the sampled tree's rays are no slower, *never* when its build is no \
         faster (*above N*: slower build but faster rays, so only more than N rays pay). Times per ray are wall \
         times on a possibly shared machine (see the load average above): differences of a few percent between \
         percents are within their noise, which can turn a large break-even count into *always*; the counts \
         (nodes, tests, measured cost) are exact and repeatable.\n"
    )?;
    for scene in &scenes {
        let g: Vec<&SummaryRow> = summary.iter().filter(|s| s.scene == *scene && s.kind == "triangles").collect();
        writeln!(w, "### {scene}\n")?;
        if let Some(s) = g.iter().find(|s| s.med("primary_rays").is_some()) {
            let n = |t: &str| s.med(&format!("{t}_rays")).unwrap_or(0.0);
            let hf = |t: &str| 100.0 * s.med(&format!("{t}_hit_fraction")).unwrap_or(0.0);
            let per_tree = n("primary") + n("shadow") + n("bounce");
            let trees: usize = g.iter().filter(|s| s.med("primary_rays").is_some()).map(|s| s.seeds).sum();
            writeln!(
                w,
                "Rays per tree: {:.0} primary ({:.1}% hit), {:.0} shadow ({:.1}% blocked), {:.0} bounce ({:.1}% hit) = \
                 {:.0} rays; {} rays through the {trees} trees of this scene, each traced once counted and {} times \
                 timed.\n",
                n("primary"),
                hf("primary"),
                n("shadow"),
                hf("shadow"),
                n("bounce"),
                hf("bounce"),
                per_tree,
                ray_count(per_tree * trees as f64),
                2 * super::trace::TIMING_RUNS
            )?;
        }
        // With several modes, a first column names each line's mode (lines in plan order: mode, percent).
        let (mode_head, mode_sep) = if multi { ("| mode ", "|---") } else { ("", "") };
        let mode_cell = |s: &SummaryRow| if multi { format!("| {} ", s.mode) } else { String::new() };
        writeln!(
            w,
            "{mode_head}| percent | SAH cost | SAH x | measured cost/ray | measured x | primary | shadow | bounce | \
             Mrays/s 1 thread | Mrays/s all threads | T(p) s | trace s | ns/ray | ns/ray x | break-even rays |"
        )?;
        writeln!(w, "{mode_sep}|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")?;
        for s in &g {
            let rays: Option<f64> =
                ["primary", "shadow", "bounce"].iter().map(|t| s.med(&format!("{t}_rays"))).sum::<Option<f64>>();
            let mr = |secs: Option<f64>| Some(rays? / secs? * 1e-6);
            writeln!(
                w,
                "{}| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                mode_cell(s),
                s.percent,
                f(s.med("sah_cost"), 1),
                f(s.sah_ratio, 2),
                f(s.med("measured_cost"), 1),
                f(s.measured_ratio, 2),
                f(s.med("primary_measured_cost"), 1),
                f(s.med("shadow_measured_cost"), 1),
                f(s.med("bounce_measured_cost"), 1),
                f(mr(s.med("trace_seconds_1t")), 2),
                f(mr(s.med("trace_seconds")), 2),
                f(s.med("total_seconds"), 3),
                f(s.med("trace_seconds"), 3),
                f(s.med("seconds_per_ray").map(|v| v * 1e9), 0),
                f(s.seconds_per_ray_ratio, 2),
                s.break_even.map_or("-".into(), BreakEven::text)
            )?;
        }
        writeln!(w)?;
        for c in ex.corr.iter().filter(|c| c.scene == *scene && c.kind == "triangles") {
            writeln!(
                w,
                "Pearson correlation with the SAH cost over the {} percents{} (medians): measured cost **r = {}** \
                 (primary {}, shadow {}, bounce {}); measured seconds per ray r = {}. Measured cost with measured \
                 seconds per ray: r = {}.\n",
                c.percents,
                if multi { format!(" of the {} mode", c.mode) } else { String::new() },
                f(c.sah_vs_measured, 3),
                f(c.sah_vs_primary, 3),
                f(c.sah_vs_shadow, 3),
                f(c.sah_vs_bounce, 3),
                f(c.sah_vs_seconds_per_ray, 3),
                f(c.measured_vs_seconds_per_ray, 3)
            )?;
        }
        writeln!(w, "Per ray type: nodes visited and triangles tested per ray, Mrays/s on 1 thread / all threads.\n")?;
        writeln!(
            w,
            "{mode_head}| percent | primary nodes | primary tests | shadow nodes | shadow tests | bounce nodes | \
             bounce tests | primary Mrays/s | shadow Mrays/s | bounce Mrays/s |"
        )?;
        writeln!(w, "{mode_sep}|---|---|---|---|---|---|---|---|---|---|")?;
        for s in &g {
            let m = |t: &str, x: &str| s.med(&format!("{t}_{x}"));
            let speed = |t: &str| format!("{} / {}", f(m(t, "mrays_1t"), 2), f(m(t, "mrays"), 2));
            writeln!(
                w,
                "{}| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                mode_cell(s),
                s.percent,
                f(m("primary", "nodes_per_ray"), 1),
                f(m("primary", "tests_per_ray"), 1),
                f(m("shadow", "nodes_per_ray"), 1),
                f(m("shadow", "tests_per_ray"), 1),
                f(m("bounce", "nodes_per_ray"), 1),
                f(m("bounce", "tests_per_ray"), 1),
                speed("primary"),
                speed("shadow"),
                speed("bounce")
            )?;
        }
        writeln!(w)?;
        if let Some(h) = ex.heat.iter().find(|h| h.scene == *scene) {
            let names: Vec<String> =
                h.images.iter().map(|i| format!("{}% (largest pixel {})", i.percent, i.heat_max)).collect();
            writeln!(
                w,
                "Heatmaps, seed 1: nodes visited + triangles tested per pixel by its primary and shadow ray, \
                 {0}x{0}, turbo colour map on one scale from 0 to {1} for both (legend under each image): {2}.\n",
                h.size,
                h.scale,
                names.join(" and ")
            )?;
            let cells: Vec<String> =
                h.images.iter().map(|i| format!("![{}% tree heatmap]({})", i.percent, i.file)).collect();
            writeln!(w, "{}\n", cells.join(" "))?;
        }
        let base = format!("plots/{}_triangles", slug(scene));
        for (suffix, what) in
            [("measured_vs_sah", "measured cost vs SAH cost"), ("trace_vs_build", "trace time vs build time")]
        {
            let p = format!("{base}_{suffix}.svg");
            if ex.plots.contains(&p) {
                writeln!(w, "![{scene}: {what}]({p})\n")?;
            }
        }
    }
    Ok(())
}

/// The modes side by side per scene, kind and percent: each cell holds one value per mode, in `modes`
/// order, against the same full build, so a reader compares refill and refine at a glance.
fn side_by_side(w: &mut String, summary: &[SummaryRow], modes: &[String]) -> Result<()> {
    let order = modes.join(" / ");
    writeln!(w, "## Refill and refine side by side\n")?;
    writeln!(
        w,
        "Every cell holds one value per mode: **{order}**. *total s* is T(p), the whole pipeline's wall time \
         (sample + build + refill + refine + cost), *time x* its ratio to the full build's, *SAH x* the SAH \
         cost's; *ns/ray* the measured mean time per primary, shadow and bounce ray (all threads), *rays x* the \
         mean over all three types as a ratio to the full build's; *break-even rays*: below this many rays that \
         mode and percent beats the full build in build + trace time (*always*: faster build and rays no slower; \
         *never*: build no faster). At 100% both modes build the full build's tree.\n"
    )?;
    for (scene, kind) in groups(summary) {
        let g: Vec<&SummaryRow> = summary.iter().filter(|s| s.scene == scene && s.kind == kind).collect();
        let rays = g.iter().any(|s| s.med("seconds_per_ray").is_some());
        let mut percents: Vec<f64> = Vec::new();
        for s in &g {
            if !percents.contains(&s.percent) {
                percents.push(s.percent);
            }
        }
        writeln!(w, "### {scene} ({kind})\n")?;
        let mut head = vec!["percent", "total s", "time x", "SAH x", "refined leaves"];
        if rays {
            head.extend(["primary ns/ray", "shadow ns/ray", "bounce ns/ray", "rays x", "break-even rays"]);
        }
        writeln!(w, "| {} |", head.join(" | "))?;
        writeln!(w, "|{}", "---|".repeat(head.len()))?;
        for p in percents {
            let cell = |val: &dyn Fn(&SummaryRow) -> String| -> String {
                modes
                    .iter()
                    .map(|m| g.iter().find(|s| s.mode == *m && s.percent == p).map_or("-".into(), |s| val(s)))
                    .collect::<Vec<_>>()
                    .join(" / ")
            };
            let mut cells = vec![
                p.to_string(),
                cell(&|s| f(s.med("total_seconds"), 3)),
                cell(&|s| f(s.total_ratio, 2)),
                cell(&|s| f(s.sah_ratio, 3)),
                cell(&|s| f(s.med("refined_leaves"), 0)),
            ];
            if rays {
                cells.extend([
                    cell(&|s| f(s.ns_per_ray("primary"), 0)),
                    cell(&|s| f(s.ns_per_ray("shadow"), 0)),
                    cell(&|s| f(s.ns_per_ray("bounce"), 0)),
                    cell(&|s| f(s.seconds_per_ray_ratio, 2)),
                    cell(&|s| s.break_even.map_or("-".into(), BreakEven::text)),
                ]);
            }
            writeln!(w, "| {} |", cells.join(" | "))?;
        }
        writeln!(w)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn break_even_cases() {
        assert_eq!(BreakEven::new(2.0, 1e-6), BreakEven::Below(2e6));
        assert_eq!(BreakEven::new(2.0, 0.0), BreakEven::Always);
        assert_eq!(BreakEven::new(2.0, -1e-7), BreakEven::Always);
        assert_eq!(BreakEven::new(-1.0, 1e-6), BreakEven::Never);
        assert_eq!(BreakEven::new(0.0, 0.0), BreakEven::Never);
        assert_eq!(BreakEven::new(-1.0, -1e-6), BreakEven::Above(1e6));
        assert_eq!(BreakEven::Below(788_300.0).text(), "788.3k");
        assert_eq!(BreakEven::Above(2.5e6).text(), "above 2.50M");
    }

    /// Each line of T + R t is the best over the stretch of R where it forms the lower envelope.
    #[test]
    fn best_range_is_the_lower_envelope_stretch() {
        let lines = [(1.0, 1e-6), (0.5, 2e-6), (2.0, 0.5e-6), (3.0, 1e-6), (1.5, 1.5e-6)];
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
        let (lo, hi) = best_range(&lines, 1).unwrap();
        assert!(lo == 0.0 && close(hi.unwrap(), 5e5), "{lo} {hi:?}");
        let (lo, hi) = best_range(&lines, 0).unwrap();
        assert!(close(lo, 5e5) && close(hi.unwrap(), 2e6), "{lo} {hi:?}");
        let (lo, hi) = best_range(&lines, 2).unwrap();
        assert!(close(lo, 2e6) && hi.is_none(), "{lo} {hi:?}");
        // Dominated (same slope, slower build) and never on the envelope.
        assert_eq!(best_range(&lines, 3), None);
        assert_eq!(best_range(&lines, 4), None);
        assert_eq!(range_text(0.0, None), "any ray count");
        assert_eq!(range_text(0.0, Some(5e5)), "0..500.0k rays");
        assert_eq!(range_text(2e6, None), "2.00M rays and more");
    }

    #[test]
    fn pearson_of_lines_and_noise() {
        let line: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, 3.0 * i as f64 + 1.0)).collect();
        assert!((pearson(&line).unwrap() - 1.0).abs() < 1e-12);
        let down: Vec<(f64, f64)> = line.iter().map(|&(x, y)| (x, -y)).collect();
        assert!((pearson(&down).unwrap() + 1.0).abs() < 1e-12);
        assert_eq!(pearson(&[(1.0, 2.0), (1.0, 3.0), (1.0, 4.0)]), None);
        assert_eq!(pearson(&line[..2]), None);
    }
}
