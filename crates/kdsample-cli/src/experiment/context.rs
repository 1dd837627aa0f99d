//! The run's context (machine, time, load, wall time over invocations) and the thesis's figures as data.

use std::path::Path;

use anyhow::{Context, Result};
use serde::Deserialize;
use serde_json::json;

use super::Plan;
use kdsample::kdtree::BuildParams;

/// The thesis's figures (its Figures 2-8), kept in the project as data.
pub const THESIS_JSON: &str = include_str!("../../data/thesis.json");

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
            "view": plan.view.to_string(),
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

/// One percent of one of the thesis's scenes: SAH cost, nodes, levels and build time (its machine).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThesisLine {
    pub percent: f64,
    pub sah_cost: f64,
    pub nodes: f64,
    pub levels: f64,
    pub build_seconds: f64,
}

/// The thesis's lines for scene `name` ("bmw", "dragon", ...), one per percent it has every figure for.
pub fn scene_lines(th: &Thesis, name: &str) -> Vec<ThesisLine> {
    let col = |m: &std::collections::BTreeMap<String, Vec<f64>>, i: usize| m.get(name).and_then(|v| v.get(i)).copied();
    th.percents
        .iter()
        .enumerate()
        .filter_map(|(i, &percent)| {
            Some(ThesisLine {
                percent,
                sah_cost: col(&th.sah_cost, i)?,
                nodes: col(&th.nodes, i)?,
                levels: col(&th.levels, i)?,
                build_seconds: col(&th.build_seconds, i)?,
            })
        })
        .collect()
}
