//! What the summary means: break-even ray counts, SAH-vs-measured correlations, the recommendation of
//! mode and percent, and the verdict lines.

use serde::Serialize;

use super::context::Thesis;
use super::format::{range_text, ray_count, scene_title};
use super::full_build::{builder_label, embree_quality, is_embree};
use super::summary::*;

/// Seconds per SAH unit when no triangle ray measurement of the scene exists (a nominal 1 ns).
pub const NOMINAL_SECONDS_PER_SAH: f64 = 1e-9;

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

/// Which named cost model's SAH best predicts measured time for one scene and kind: Pearson r of each
/// model's SAH with the measured seconds per ray (all three ray types, all threads) over every traced tree
/// of the run (every mode, percent and seed).
#[derive(Clone, Debug, Serialize)]
pub struct ModelFit {
    pub scene: String,
    pub kind: String,
    /// Trees with both numbers.
    pub trees: usize,
    /// r per model, in `COST_MODELS` order (None for fewer than 3 trees or no spread).
    pub correlations: Vec<ModelR>,
    /// The model with the largest r, and its r (None when no r exists).
    pub best_model: Option<String>,
    pub best_r: Option<f64>,
}

/// One cost model's correlation with measured time.
#[derive(Clone, Debug, Serialize)]
pub struct ModelR {
    pub model: String,
    pub r: Option<f64>,
}

/// A [`ModelFit`] for every scene x kind with traced trees, in row order.
pub fn model_fits(rows: &[super::Row]) -> Vec<ModelFit> {
    let mut keys: Vec<(String, String)> = Vec::new();
    for r in rows.iter().filter(|r| r.seconds_per_ray.is_some()) {
        if !keys.iter().any(|(s, k)| *s == r.scene && *k == r.kind) {
            keys.push((r.scene.clone(), r.kind.clone()));
        }
    }
    keys.into_iter()
        .map(|(scene, kind)| {
            let g: Vec<&super::Row> = rows.iter().filter(|r| r.scene == scene && r.kind == kind).collect();
            let mut trees = 0;
            let correlations: Vec<ModelR> = kdsample::kdtree::stats::COST_MODELS
                .iter()
                .map(|m| {
                    let col = model_metric(m.name);
                    let pairs: Vec<(f64, f64)> =
                        g.iter().filter_map(|r| Some((metric(r, &col)?, r.seconds_per_ray?))).collect();
                    trees = trees.max(pairs.len());
                    ModelR { model: m.name.to_string(), r: pearson(&pairs) }
                })
                .collect();
            let best = correlations.iter().filter_map(|c| Some((c.model.clone(), c.r?))).fold(
                None,
                |b: Option<(String, f64)>, c| if b.as_ref().is_none_or(|b| c.1 > b.1) { Some(c) } else { b },
            );
            ModelFit {
                scene,
                kind,
                trees,
                correlations,
                best_model: best.as_ref().map(|b| b.0.clone()),
                best_r: best.map(|b| b.1),
            }
        })
        .collect()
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
    /// The builder of that choice (`full` mode: a full build by one of `--full-builders`).
    pub budget_builder: Option<String>,
    /// The preset of that choice.
    pub budget_preset: Option<String>,
    /// Half-widths of `budget_seconds` and `full_budget_seconds` from the measurement noise
    /// ([`value_uncertainty`]), and whether the choice beats the fastest full build by more than both
    /// (None when the choice is a full build).
    pub budget_uncertainty: Option<f64>,
    pub full_budget_uncertainty: Option<f64>,
    pub beyond_noise: Option<bool>,
    /// The relative noise of a measured time per ray used in those half-widths: the run's own
    /// [`same_tree_drift`], at least [`TRACE_DRIFT`] (None when the rays were not traced).
    pub trace_drift: Option<f64>,
    /// The fastest full build's preset (the command applies it when the choice is not beyond the noise).
    pub full_preset: Option<String>,
    /// The choice as a command and as a Python call ([`apply_commands`]).
    pub command: Option<String>,
    pub python: Option<String>,
    /// T + R * t_ray of that pair, in seconds.
    pub budget_seconds: Option<f64>,
    /// T + R * t_ray of the fastest full build (the preset's builder's or one of `--full-builders`'), in
    /// seconds.
    pub full_budget_seconds: Option<f64>,
    /// The builder of that fastest full build.
    pub full_builder: Option<String>,
    /// The chosen pair's T and t_ray as ratios to the fastest full build's.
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
    /// When the choice is Embree's BVH: the recommendation among kdsample's own builds alone (what to
    /// use with kdsample; its `command` applies it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub without_embree: Option<Box<Recommendation>>,
}

impl Recommendation {
    /// The builder the advice applies: the fastest full build's when the best choice is not better
    /// beyond the noise, else the best choice's.
    pub fn chosen_builder(&self) -> Option<&str> {
        if self.beyond_noise == Some(false) { self.full_builder.as_deref() } else { self.budget_builder.as_deref() }
    }

    /// Whether the advice is Embree's BVH rather than a kdsample tree.
    pub fn chooses_embree(&self) -> bool {
        self.chosen_builder().is_some_and(is_embree)
    }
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

/// (a) the knee: among p < 100, the line with the largest build-time saving per unit of relative SAH
/// rise (infinite where the SAH did not rise while time fell; ties: the larger saving), as (score,
/// saving, line).
fn knee<'a>(g: &[&'a SummaryRow]) -> Option<(f64, f64, &'a SummaryRow)> {
    let mut knee: Option<(f64, f64, &SummaryRow)> = None;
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
    knee
}

/// What (b) prices a ray at for one scene and kind: measured seconds per ray where every line was traced,
/// else its SAH cost times the scene's measured seconds per SAH unit on triangles ("scaled"), else times
/// 1 ns ("nominal"). Returns the source's name and the price of a line.
fn ray_price<'a>(
    summary: &'a [SummaryRow],
    g: &[&SummaryRow],
    scene: &str,
    kind: &str,
) -> (&'static str, impl Fn(&SummaryRow) -> Option<f64> + 'a) {
    let tri_unit =
        full_line(summary, scene, "triangles").and_then(|s| Some(s.med("seconds_per_ray")? / s.med("sah_cost")?));
    let source = if kind == "triangles" && g.iter().all(|s| s.med("seconds_per_ray").is_some()) {
        "measured"
    } else if tri_unit.is_some() {
        "scaled"
    } else {
        "nominal"
    };
    let per_ray = move |s: &SummaryRow| -> Option<f64> {
        let c = s.med("sah_cost")?;
        Some(match source {
            "measured" => s.med("seconds_per_ray")?,
            "scaled" => c * tri_unit.unwrap_or(NOMINAL_SECONDS_PER_SAH),
            _ => c * NOMINAL_SECONDS_PER_SAH,
        })
    };
    (source, per_ray)
}

/// (b)'s choice among the candidates (line, T, t_ray): the least `T + R t_ray`, the fastest full
/// build's, and the ray counts over which the choice stays the best.
struct BudgetChoice<'a> {
    cands: Vec<(&'a SummaryRow, f64, f64)>,
    best: Option<usize>,
    full: Option<usize>,
    range: Option<(f64, Option<f64>)>,
}

impl<'a> BudgetChoice<'a> {
    fn new(cands: Vec<(&'a SummaryRow, f64, f64)>, ray_budget: f64) -> BudgetChoice<'a> {
        let value = |i: usize| cands[i].1 + ray_budget * cands[i].2;
        let least = |keep: &dyn Fn(&SummaryRow) -> bool| {
            (0..cands.len())
                .filter(|&i| keep(cands[i].0))
                .fold(None, |b: Option<usize>, i| if b.is_none_or(|b| value(i) < value(b)) { Some(i) } else { b })
        };
        let best = least(&|_| true);
        // The baseline: the fastest full build at this ray budget.
        let full = least(&|s| s.percent >= 100.0);
        let lines: Vec<(f64, f64)> = cands.iter().map(|c| (c.1, c.2)).collect();
        let range = best.and_then(|b| best_range(&lines, b));
        BudgetChoice { cands, best, full, range }
    }

    fn best(&self) -> Option<(&'a SummaryRow, f64, f64)> {
        self.best.map(|i| self.cands[i])
    }

    fn full(&self) -> Option<(&'a SummaryRow, f64, f64)> {
        self.full.map(|i| self.cands[i])
    }
}

/// The least relative uncertainty of a build time: these shared machines' run-to-run noise (a single
/// seed shows no spread of its own).
pub const BUILD_NOISE: f64 = 0.05;

/// The least relative uncertainty of a measured time per ray: how far one tree's rays measured at
/// another moment of the run may differ on these shared machines (both modes' 100% trees, the same tree,
/// measured 1-6% apart in a quick run). A run measures its own ([`same_tree_drift`]) where it can.
pub const TRACE_DRIFT: f64 = 0.05;

/// How far apart one tree's time per ray came out in different rows of the run: the half-range over the
/// median of the preset's 100% lines' `seconds_per_ray` (every mode and seed builds the same tree there),
/// or None with fewer than two such rows. On the 2-vCPU EPYC the mansion's six came out 81-99 ns while
/// each row's own median was known to 0.3-2%: the rows' spread, not the samples', is the noise.
pub fn same_tree_drift(g: &[&SummaryRow]) -> Option<f64> {
    let full: Vec<(&SummaryRow, Agg)> = g
        .iter()
        .filter(|s| s.percent >= 100.0 && s.mode != super::FULL_MODE)
        .filter_map(|s| Some((*s, s.agg("seconds_per_ray")?)))
        .collect();
    if full.iter().map(|(s, _)| s.seeds).sum::<usize>() < 2 {
        return None;
    }
    let lo = full.iter().map(|f| f.1.min).fold(f64::INFINITY, f64::min);
    let hi = full.iter().map(|f| f.1.max).fold(f64::NEG_INFINITY, f64::max);
    let mut med: Vec<f64> = full.iter().map(|f| f.1.median).collect();
    med.sort_by(f64::total_cmp);
    let m = med[med.len() / 2];
    (m > 0.0).then(|| (hi - lo) / 2.0 / m)
}

/// The half-width of a line's `T + R t_ray` from its noise: T's spread over the seeds (at least
/// [`BUILD_NOISE`]), plus R times t_ray's, where t_ray was measured: the largest of the timing samples'
/// standard error (`trace_spread`), the seeds' spread and `drift` (the run's [`same_tree_drift`], at
/// least [`TRACE_DRIFT`]).
pub fn value_uncertainty(s: &SummaryRow, ray_budget: f64, source: &str, drift: f64) -> f64 {
    let half = |a: Agg| (a.max - a.min) / 2.0;
    let t = s.agg("total_seconds").map_or(0.0, |a| half(a).max(BUILD_NOISE * a.median));
    if source != "measured" {
        return t;
    }
    let Some(r) = s.agg("seconds_per_ray") else { return t };
    let spread = s.med("trace_spread").unwrap_or(0.0).max(drift);
    t + ray_budget * half(r).max(spread * r.median)
}

/// (b) in one plain sentence.
fn budget_sentence(scene: &str, kind: &str, c: &BudgetChoice, source: &str, ray_budget: f64) -> String {
    let Some((s, t, r)) = c.best() else {
        return format!("{scene} ({kind}): no pair with both a build time and a ray cost.");
    };
    let full = c.full();
    let what = if s.percent == 100.0 {
        format!("the full build (100%, {})", builder_label(&s.builder))
    } else {
        format!("{} at {}%", s.mode, s.percent)
    };
    let rays = if source == "measured" { "rays" } else { "rays (estimated from the SAH cost)" };
    let ratios = match full {
        Some((_, ft, fr)) if s.percent < 100.0 => {
            format!(" — {:.2}x the full build's time, {rays} x{:.2}", t / ft, r / fr)
        }
        _ => String::new(),
    };
    let range = c.range.map_or(String::new(), |(lo, hi)| format!("; best for {}", range_text(lo, hi)));
    let vs = match full {
        Some((fs, ft, fr)) if s.percent < 100.0 => format!(
            " (at {} rays: {:.3} s against the fastest full build's {:.3} s, {})",
            ray_count(ray_budget),
            t + ray_budget * r,
            ft + ray_budget * fr,
            builder_label(&fs.builder)
        ),
        _ => format!(" (at {} rays: {:.3} s; no sampled pair beats it)", ray_count(ray_budget), t + ray_budget * r),
    };
    format!("{scene} ({kind}): {what}{ratios}{range}{vs}.")
}

/// Both recommendations for every scene x kind in the summary; `alts` are the full builds by other
/// builders (mode `full`), candidates of (b) beside the preset's full build. Where Embree is the choice,
/// the choice among kdsample's own builds comes with it ([`Recommendation::without_embree`]).
pub fn recommend(summary: &[SummaryRow], alts: &[SummaryRow], ray_budget: f64) -> Vec<Recommendation> {
    let mut recs = recommend_among(summary, alts, ray_budget);
    if recs.iter().any(Recommendation::chooses_embree) {
        let kd_alts: Vec<SummaryRow> = alts.iter().filter(|s| !is_embree(&s.builder)).cloned().collect();
        let own = recommend_among(summary, &kd_alts, ray_budget);
        for r in recs.iter_mut().filter(|r| r.chooses_embree()) {
            r.without_embree = own.iter().find(|o| o.scene == r.scene && o.kind == r.kind).cloned().map(Box::new);
        }
    }
    recs
}

/// [`recommend`] among the summary's lines and `alts`, without the nested choice.
fn recommend_among(summary: &[SummaryRow], alts: &[SummaryRow], ray_budget: f64) -> Vec<Recommendation> {
    let mut out = Vec::new();
    for (scene, kind) in groups(summary) {
        let g: Vec<&SummaryRow> = summary.iter().filter(|s| s.scene == scene && s.kind == kind).collect();
        let knee = knee(&g);
        let (source, per_ray) = ray_price(summary, &g, &scene, &kind);
        // (line, T, t_ray) of every pair with both numbers; the full build once, as its baseline line (the
        // other modes' 100% lines build the same tree and differ from it only by timing noise), and the
        // full builds by other builders.
        let full_ref = full_line(summary, &scene, &kind);
        // Embree's builds count with measured rays only: they have no SAH cost to price rays by.
        let my_alts = alts
            .iter()
            .filter(|s| s.scene == scene && s.kind == kind && (source == "measured" || !is_embree(&s.builder)));
        let cands: Vec<(&SummaryRow, f64, f64)> = g
            .iter()
            .copied()
            .filter(|s| s.percent < 100.0 || full_ref.is_some_and(|f| std::ptr::eq(f, *s)))
            .chain(my_alts)
            .filter_map(|s| Some((s, s.med("total_seconds")?, per_ray(s)?)))
            .collect();
        let c = BudgetChoice::new(cands, ray_budget);
        let (b, full) = (c.best(), c.full());
        let drift = same_tree_drift(&g).unwrap_or(0.0).max(TRACE_DRIFT);
        let unc = |x: Option<(&SummaryRow, f64, f64)>| x.map(|x| value_uncertainty(x.0, ray_budget, source, drift));
        let (ub, uf) = (unc(b), unc(full));
        let beyond_noise = match (b, full, ub, uf) {
            (Some(b), Some(f), Some(ub), Some(uf)) if b.0.percent < 100.0 => {
                Some((f.1 + ray_budget * f.2) - (b.1 + ray_budget * b.2) > ub + uf)
            }
            _ => None,
        };
        out.push(Recommendation {
            sentence: budget_sentence(&scene, &kind, &c, source, ray_budget),
            scene,
            kind,
            knee_percent: knee.map(|k| k.2.percent),
            knee_mode: knee.map(|k| k.2.mode.clone()),
            knee_score: knee.map(|k| k.0),
            budget_percent: b.map(|b| b.0.percent),
            budget_mode: b.map(|b| b.0.mode.clone()),
            budget_builder: b.map(|b| b.0.builder.clone()),
            budget_preset: b.map(|b| b.0.preset.clone()),
            budget_uncertainty: ub,
            full_budget_uncertainty: uf,
            beyond_noise,
            trace_drift: (source == "measured").then_some(drift),
            full_preset: full.map(|f| f.0.preset.clone()),
            command: None,
            python: None,
            budget_seconds: b.map(|b| b.1 + ray_budget * b.2),
            full_budget_seconds: full.map(|f| f.1 + ray_budget * f.2),
            full_builder: full.map(|f| f.0.builder.clone()),
            budget_time_ratio: b.zip(full).map(|(b, f)| b.1 / f.1),
            budget_ray_ratio: b.zip(full).map(|(b, f)| b.2 / f.2),
            best_from_rays: c.range.map(|r| r.0),
            best_to_rays: c.range.and_then(|r| r.1),
            ray_budget,
            ray_cost_source: source.into(),
            without_embree: None,
        });
    }
    out
}

/// A scene spec as a shell word: quoted when it holds anything but plain path characters.
fn shell_word(s: &str) -> String {
    if s.chars().all(|c| c.is_ascii_alphanumeric() || "/._-:+=,@".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Fills each recommendation's `command` (`kdsample build SCENE --preset P --sample 10 --refine`) and
/// `python` (`v, f = kdsample.load("SCENE"); tree = KdTree(v, f, preset="P", sample=10, refine=True)`): the
/// choice, applied. `depth_from` is the run's `--depth-from`.
pub fn apply_commands(recs: &mut [Recommendation], depth_from: &str) {
    for r in recs {
        // Embree's choice is applied in Embree; kdsample's own best comes with its command.
        if let Some(own) = r.without_embree.as_deref_mut() {
            apply_commands(std::slice::from_mut(own), depth_from);
        }
        if r.chooses_embree() {
            continue;
        }
        // Within the noise the advice is the fastest full build.
        let (preset, p, mode, chosen) = if r.beyond_noise == Some(false) {
            (&r.full_preset, Some(100.0), &Some("refill".to_string()), &r.full_builder)
        } else {
            (&r.budget_preset, r.budget_percent, &r.budget_mode, &r.budget_builder)
        };
        let (Some(preset), Some(p), Some(mode)) = (preset, p, mode) else {
            continue;
        };
        let own = kdsample::kdtree::Preset::from_name(preset)
            .map(|p| kdsample::kdtree::BuildParams::preset(p).builder.name());
        let builder = chosen.as_ref().filter(|b| own.as_ref() != Some(*b));
        let mut cli = format!("kdsample build {}", shell_word(&r.scene));
        if r.kind != "triangles" {
            cli += &format!(" --kind {}", r.kind);
        }
        cli += &format!(" --preset {preset}");
        // The file as the user named it, as a Python string literal (JSON's escapes are Python's).
        let load = format!("v, f = kdsample.load({})", serde_json::Value::from(r.scene.as_str()));
        let mut py = match r.kind.as_str() {
            "triangles" => format!("KdTree(v, f, preset=\"{preset}\""),
            "corners" => format!("KdTree(v[f].reshape(-1, 3), preset=\"{preset}\""),
            _ => format!("KdTree(v, preset=\"{preset}\""),
        };
        if let Some(b) = builder {
            cli += &format!(" --builder {b}");
            py += &format!(", builder=\"{b}\"");
        }
        if p < 100.0 {
            cli += &format!(" --sample {p}");
            py += &format!(", sample={p}");
            if mode == "refine" {
                cli += " --refine";
                py += ", refine=True";
            }
            if depth_from != "sample" {
                cli += &format!(" --depth-from {depth_from}");
            }
        }
        r.command = Some(cli);
        r.python = Some(format!("{load}; tree = {py})"));
    }
}

/// One line per scene and kind: the recommended mode and percent for the ray budget, what it saves and
/// with what uncertainty, and the command that applies it; or that no sampling rate beats the full
/// build beyond the measurement noise.
pub fn verdict_lines(recs: &[Recommendation]) -> Vec<String> {
    recs.iter().map(verdict_line).collect()
}

fn verdict_line(r: &Recommendation) -> String {
    format!("{} ({}): {}", scene_title(&r.scene), r.kind, verdict_text(r))
}

/// A verdict after its head: "for R rays use ...", with the numbers and the command that applies it.
fn verdict_text(r: &Recommendation) -> String {
    let (Some(p), Some(t), Some(full)) = (r.budget_percent, r.budget_seconds, r.full_budget_seconds) else {
        return "no recommendation (no full build in the plan)".into();
    };
    // Two decimals, more where the uncertainty needs them to show (a point cloud's 0.004 s).
    let u_min = r.budget_uncertainty.into_iter().chain(r.full_budget_uncertainty).fold(f64::INFINITY, f64::min);
    let d = if u_min.is_finite() && u_min > 0.0 { (1.0 - u_min.log10().floor()).clamp(2.0, 6.0) as usize } else { 2 };
    let pm = |u: Option<f64>| u.map_or(String::new(), |u| format!(" ± {u:.d$}"));
    let (ub, uf) = (pm(r.budget_uncertainty), pm(r.full_budget_uncertainty));
    let (t_s, full_s) = (format!("{t:.d$}"), format!("{full:.d$}"));
    let mode = r.budget_mode.as_deref().unwrap_or("refill");
    let builder = builder_label(r.budget_builder.as_deref().unwrap_or(""));
    let what = if p >= 100.0 { format!("the full build ({builder})") } else { format!("{mode} at {p}%") };
    let full_by = builder_label(r.full_builder.as_deref().unwrap_or(""));
    let saving = if full > 0.0 { 100.0 * (1.0 - t / full) } else { 0.0 };
    let source = match r.ray_cost_source.as_str() {
        "measured" => String::new(),
        s => format!("; ray time {s} from the SAH, not traced"),
    };
    let apply = match (&r.command, &r.python) {
        (Some(c), Some(p)) => format!(": `{c}`, in Python `{p}`"),
        _ => String::new(),
    };
    let rays = format!("for {:.0} rays", r.ray_budget);
    if r.chooses_embree() {
        let chosen = r.chosen_builder().unwrap_or_default();
        let label = builder_label(chosen);
        let how = format!(
            "Embree 3's rtcCommitScene at RTC_BUILD_QUALITY_{}, rays by rtcIntersect1 / rtcOccluded1",
            embree_quality(chosen).unwrap_or_default()
        );
        let own = r
            .without_embree
            .as_deref()
            .map_or(String::new(), |o| format!("; with kdsample alone, {}", verdict_text(o)));
        if r.beyond_noise == Some(false) {
            return format!(
                "{rays} no kdsample build beats {label} beyond the measurement noise (the best, {what}, {t_s}{ub} s \
                 build + trace against {full_s}{uf} s); use {label} ({how}){own}"
            );
        }
        return format!("{rays} use {label}: {t_s}{ub} s build + trace, the least of all builds measured ({how}){own}");
    }
    if p >= 100.0 {
        return format!("{rays} use {what}: {t_s}{ub} s build + trace; no sampling rate beats it{source}{apply}");
    }
    if r.beyond_noise == Some(false) {
        return format!(
            "{rays} no sampling rate beats the full build beyond the measurement noise (the best, {what}, {t_s}{ub} \
             s build + trace against {full_s}{uf} s at 100%, {full_by}{source}); use the full build{apply}"
        );
    }
    format!(
        "{rays} use {what}: {t_s}{ub} s build + trace against {full_s}{uf} s at 100% ({saving:.0}% less than the \
         fastest full build, {full_by}{source}){apply}"
    )
}

/// The thesis's SAH ratio to 100% at 50% over its scenes (its Figure 3, `data/thesis.json`), as (min, max).
pub fn thesis_sah_at_50() -> (f64, f64) {
    let ratios = super::context::thesis().ok().map(|t| {
        let at = |p: f64| t.percents.iter().position(|&q| q == p);
        let v: Vec<f64> = t.sah_cost.values().filter_map(|v| Some(v.get(at(50.0)?)? / v.get(at(100.0)?)?)).collect();
        v
    });
    let v = ratios.unwrap_or_default();
    match (v.iter().copied().reduce(f64::min), v.iter().copied().reduce(f64::max)) {
        (Some(lo), Some(hi)) => (lo, hi),
        _ => (1.035, 1.214),
    }
}

/// One sentence on the thesis's choice of 50%: its SAH rose 3.5-21% there; ours at 50% in the refill
/// mode (the thesis's method), per scene and kind, from the summary.
pub(super) fn thesis_agreement(summary: &[SummaryRow]) -> String {
    let ours: Vec<String> = summary
        .iter()
        .filter(|r| r.percent == 50.0 && r.mode == "refill")
        .filter_map(|r| Some(format!("{} {} x{:.2}", r.scene, r.kind, r.sah_ratio?)))
        .collect();
    // How many of ours rose no more than the thesis's (up to its x1.21), the plain answer to "do we agree":
    // a ratio below its x1.035 means sampling cost even less here, which agrees with its choice.
    let ratios: Vec<f64> =
        summary.iter().filter(|r| r.percent == 50.0 && r.mode == "refill").filter_map(|r| r.sah_ratio).collect();
    let (lo, hi) = thesis_sah_at_50();
    let within = ratios.iter().filter(|&&x| x <= hi + 5e-4).count();
    let agree = match (ratios.len(), within) {
        (0, _) => String::new(),
        (n, k) if k == n => format!(
            " All {n} rose no more than the thesis's x{hi:.3}: at 50% sampling costs no more here than there, and \
             we agree with its choice."
        ),
        (n, 0) => format!(
            " None of the {n} stays at or below the thesis's x{hi:.3}: at 50% we do not reproduce its figure \
             (section \"Thesis comparison\" says why)."
        ),
        (n, k) => format!(
            " {k} of {n} stay at or below the thesis's x{hi:.3} and {} rose more: at 50% we reproduce its figure \
             only in part (section \"Thesis comparison\" says why).",
            n - k
        ),
    };
    let ours = if ours.is_empty() { "no 50% refill rows in this run".to_string() } else { ours.join(", ") };
    format!(
        "The thesis chose 50% for its scenes, where its SAH cost rose to x{lo:.3}-x{hi:.3} of the full build's \
         (its Figure 3); the refill mode's SAH at 50% here, as a ratio to 100%: {ours}.{agree} The tables \
         \"Ratios to 100%\" below set every percent beside the thesis's."
    )
}

/// The thesis's numbers against ours at 1%, one line per scene and kind: (min, max) of the thesis's SAH
/// ratio and levels over its scenes.
/// A (min, max) range.
pub type Range = (f64, f64);

pub fn thesis_ranges(t: &Thesis) -> Option<(Range, Range, Range)> {
    let at = |p: f64| t.percents.iter().position(|&q| q == p);
    let (i100, i1) = (at(100.0)?, at(1.0)?);
    let range = |v: Vec<f64>| v.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    let sah = range(t.sah_cost.values().filter_map(|v| Some(v.get(i1)? / v.get(i100)?)).collect());
    let levels = range(t.levels.values().flat_map(|v| v.iter().copied()).collect());
    let sample = range(t.scenes.iter().map(|s| (s.primitives as f64 * 0.01).ceil()).collect());
    Some((sah, levels, sample))
}

/// How many times more primitives a thesis leaf held at 1% than at 100%, over its scenes (leaves =
/// (nodes + 1) / 2 of its binary trees; points lie in one leaf each), as (min, max).
pub fn thesis_leaf_growth(t: &Thesis) -> Option<(f64, f64)> {
    let (i100, i1) = (t.percents.iter().position(|&q| q == 100.0)?, t.percents.iter().position(|&q| q == 1.0)?);
    let g: Vec<f64> = t.nodes.values().filter_map(|v| Some((v.get(i100)? + 1.0) / (v.get(i1)? + 1.0))).collect();
    (!g.is_empty()).then(|| g.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x))))
}
