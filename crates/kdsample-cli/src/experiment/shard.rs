//! Shards of one experiment run (`--shard K/N`) and their merge (`kdsample experiment merge`).
//!
//! Every shard computes the same assignment from the plan alone: the plan's rows, each with an expected
//! cost (estimated primitive count x (percent + [`FIXED_PERCENT`])), sorted by cost (largest first, ties
//! in plan order) and dealt greedily to the shard with the least cost so far (longest processing time
//! first). Shard K of N runs the rows dealt to K. Each shard writes a usual output folder whose
//! results.json records the shard and the run's identity ([`RunId`]); the merge checks that the shards
//! share one identity, combines their rows and writes the outputs of a single run.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use kdsample::kdtree::Preset;
use kdsample::sample::{DepthFrom, Mode};
use kdsample::scene::{PrimKind, builtin};

use super::{Plan, Row, RowKey, context, read_rows, report, trace, write_rows};

/// The share of a row's cost that does not scale with the percent, in percent points: the refill (or
/// refine) over all primitives, the cost computation and the rays traced are paid at every percent.
pub const FIXED_PERCENT: f64 = 10.0;

/// Shard `index` (1-based) of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    /// `K/N` with 1 <= K <= N.
    fn from_str(s: &str) -> Result<Shard, String> {
        let bad = || format!("expected K/N with 1 <= K <= N (for example 2/3), got {s:?}");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let k: usize = k.trim().parse().map_err(|_| bad())?;
        let n: usize = n.trim().parse().map_err(|_| bad())?;
        if n == 0 {
            return Err(format!("{s:?}: the shard count N must be at least 1"));
        }
        if k == 0 || k > n {
            return Err(format!("{s:?}: shard K must be from 1 to {n} (shards are numbered from 1)"));
        }
        Ok(Shard { index: k, count: n })
    }
}

/// The primitive count a scene is expected to have, without loading it: exact for built-ins (their
/// triangle count), the file size over 25 bytes for files (about a triangle's share of a binary mesh).
/// Only the assignment and the progress estimate use it, and they need it deterministic, not exact.
pub fn expected_primitives(spec: &str) -> f64 {
    if let Some(rest) = spec.strip_prefix("builtin:") {
        let (name, size) = rest.split_once(':').map_or((rest, None), |(n, s)| (n, Some(s)));
        let size = match size {
            Some(s) => s.parse().ok(),
            None => builtin::info(name).map(|i| i.default_size),
        };
        return size.and_then(|s| builtin::triangle_count(name, s)).unwrap_or(1) as f64;
    }
    std::fs::metadata(spec).map_or(1.0, |m| (m.len() as f64 / 25.0).max(1.0))
}

/// Primitives of a kind per triangle, roughly (a closed mesh has about half as many vertices as faces).
fn kind_factor(kind: PrimKind) -> f64 {
    match kind {
        PrimKind::Points => 0.5,
        PrimKind::Triangles => 1.0,
        PrimKind::Corners => 3.0,
    }
}

/// Every row of the plan in output order (scene, kind, mode, percent, seed), with its expected cost.
pub fn planned_rows(plan: &Plan) -> Vec<(RowKey, f64)> {
    let jobs = plan.jobs();
    let mut out = Vec::with_capacity(plan.scenes.len() * jobs.len());
    for scene in &plan.scenes {
        let prims = expected_primitives(scene);
        for j in &jobs {
            out.push((plan.key(scene, j), prims * kind_factor(j.kind) * (j.percent + FIXED_PERCENT)));
        }
    }
    out
}

/// The shard (0-based) of every planned row, in the order of `rows`: greedy longest processing time
/// first over the rows sorted by cost (largest first, ties in plan order), each to the least loaded
/// shard (ties to the lowest).
pub fn assign(rows: &[(RowKey, f64)], count: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..rows.len()).collect();
    order.sort_by(|&a, &b| rows[b].1.total_cmp(&rows[a].1).then(a.cmp(&b)));
    let mut load = vec![0.0f64; count.max(1)];
    let mut out = vec![0; rows.len()];
    for i in order {
        let s = (0..load.len()).min_by(|&a, &b| load[a].total_cmp(&load[b]).then(a.cmp(&b))).unwrap_or(0);
        load[s] += rows[i].1;
        out[i] = s;
    }
    out
}

/// The rows this invocation is responsible for (the shard's share, or every row), with expected costs,
/// in plan order.
pub fn my_rows(plan: &Plan) -> Vec<(RowKey, f64)> {
    let rows = planned_rows(plan);
    match plan.shard {
        None => rows,
        Some(sh) => {
            let owner = assign(&rows, sh.count);
            rows.into_iter().zip(owner).filter(|(_, o)| *o + 1 == sh.index).map(|(r, _)| r).collect()
        }
    }
}

/// `--plan N`: the run's rows dealt to `count` shards, as each shard would take them, with every
/// shard's expected share of the run's cost and its scenes; and the largest row's share, which bounds
/// what more shards can gain (a shard holds at least one row).
pub fn plan_table(plan: &Plan, count: usize) -> String {
    let rows = planned_rows(plan);
    let owner = assign(&rows, count);
    let total: f64 = rows.iter().map(|r| r.1).sum::<f64>().max(f64::MIN_POSITIVE);
    let mut out = format!(
        "plan: {} rows over {count} shards (expected cost: primitives x (percent + {FIXED_PERCENT}), as shares of the run)\n",
        rows.len()
    );
    out += "shard  rows  cost share  scenes\n";
    let mut busiest = 0.0f64;
    for s in 0..count {
        let mine: Vec<&(RowKey, f64)> = rows.iter().zip(&owner).filter(|(_, o)| **o == s).map(|(r, _)| r).collect();
        let load: f64 = mine.iter().map(|r| r.1).sum();
        busiest = busiest.max(load);
        let mut scenes: Vec<&str> = Vec::new();
        for r in &mine {
            if !scenes.contains(&r.0.0.as_str()) {
                scenes.push(&r.0.0);
            }
        }
        let shard = format!("{}/{count}", s + 1);
        let scenes = if scenes.is_empty() { "-".to_string() } else { scenes.join(", ") };
        out += &format!("{shard:<6} {:>4}  {:>9.1}%  {scenes}\n", mine.len(), 100.0 * load / total);
    }
    let largest = rows.iter().map(|r| r.1).fold(0.0, f64::max);
    let mean = total / count as f64;
    out += &format!(
        "busiest shard: {:.2}x the mean; largest row: {:.1}% of the run, so more than {} shards cannot shorten it\n",
        busiest / mean,
        100.0 * largest / total,
        (total / largest.max(f64::MIN_POSITIVE)).floor().max(1.0) as u64
    );
    out
}

/// What makes two output folders parts of one run: every resolved parameter that changes the rows or
/// the report, and the program's version. Recorded as `context.run` in results.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunId {
    pub version: String,
    pub scenes: Vec<String>,
    pub kinds: Vec<PrimKind>,
    pub modes: Vec<Mode>,
    /// `--full-builders` by name (absent in shards written before it existed: none).
    #[serde(default)]
    pub full_builders: Vec<String>,
    pub refine_top_rule: String,
    pub percents: Vec<f64>,
    pub seeds: u64,
    pub points_preset: Preset,
    pub triangles_preset: Preset,
    pub depth_from: DepthFrom,
    pub ray_budget: f64,
    pub ray_view: u32,
    /// `--view` and `--up` (absent in shards written before they existed: auto).
    #[serde(default)]
    pub view: crate::render::view::ViewSpec,
    pub no_trace: bool,
    pub quick: bool,
}

impl RunId {
    pub fn of(plan: &Plan) -> RunId {
        RunId {
            version: env!("CARGO_PKG_VERSION").to_string(),
            scenes: plan.scenes.clone(),
            kinds: plan.kinds.clone(),
            modes: plan.modes.clone(),
            full_builders: plan.full_builders.iter().map(|b| b.name()).collect(),
            refine_top_rule: kdsample::sample::TopRule::DEFAULT.name(),
            percents: plan.percents.clone(),
            seeds: plan.seeds,
            points_preset: plan.points_preset,
            triangles_preset: plan.triangles_preset,
            depth_from: plan.depth_from,
            ray_budget: plan.ray_budget,
            ray_view: plan.ray_view,
            view: plan.view.clone(),
            no_trace: plan.no_trace,
            quick: plan.quick,
        }
    }

    /// The plan of the whole run, writing to `out`.
    pub fn plan(&self, out: &Path, quiet: bool) -> Plan {
        Plan {
            scenes: self.scenes.clone(),
            kinds: self.kinds.clone(),
            modes: self.modes.clone(),
            full_builders: self.full_builders.iter().filter_map(|b| super::FullBuild::parse(b).ok()).collect(),
            percents: self.percents.clone(),
            seeds: self.seeds,
            points_preset: self.points_preset,
            triangles_preset: self.triangles_preset,
            depth_from: self.depth_from,
            ray_budget: self.ray_budget,
            ray_view: self.ray_view,
            view: self.view.clone(),
            no_trace: self.no_trace,
            out: out.to_path_buf(),
            resume: false,
            quiet,
            quick: self.quick,
            shard: None,
            // A merge traces nothing; a shard's own invocation sets its timing.
            timing: super::trace::TimingPolicy::DEFAULT,
        }
    }

    /// The fields in which `other` differs, as `name: ours vs theirs`, joined by `; ` (None: equal).
    pub fn difference(&self, other: &RunId) -> Option<String> {
        let (a, b) = (serde_json::to_value(self).ok()?, serde_json::to_value(other).ok()?);
        let (a, b) = (a.as_object()?, b.as_object()?);
        let diffs: Vec<String> = a
            .iter()
            .filter(|(k, v)| b.get(*k) != Some(v))
            .map(|(k, v)| {
                let theirs = b.get(k).map_or("nothing".to_string(), |t| t.to_string());
                format!("{k}: {v} vs {theirs}")
            })
            .collect();
        (!diffs.is_empty()).then(|| diffs.join("; "))
    }
}

/// Adds to OUT/results.json's context what makes output folders parts of one run (`run`, which
/// `experiment merge` checks), which shard of it the folder holds (`shard`, null for all rows), how
/// `peak_rss_bytes` was measured (`peak_rss`), and `extra`; rewritten atomically. (Kept apart from
/// report.rs's writer, which knows nothing of shards.)
pub fn annotate_results_json(plan: &Plan, extra: serde_json::Map<String, serde_json::Value>) -> Result<()> {
    let path = plan.out.join("results.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut doc: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let Some(ctx) = doc.get_mut("context").and_then(|c| c.as_object_mut()) else {
        bail!("{}: no context object", path.display());
    };
    ctx.insert("run".into(), serde_json::to_value(RunId::of(plan))?);
    ctx.insert("shard".into(), serde_json::to_value(plan.shard)?);
    let peak = if crate::memory::reset_peak_rss() {
        "per row: the build's peak, reset before each build through /proc/self/clear_refs"
    } else {
        "the process's peak up to the end of each row's build (the OS allows no reset)"
    };
    ctx.insert("peak_rss".into(), peak.into());
    ctx.extend(extra);
    super::write_atomic(&path, serde_json::to_string_pretty(&doc)?.as_bytes())
}

/// What a shard folder's results.json says about it.
struct ShardDir {
    dir: PathBuf,
    run: RunId,
    shard: Option<Shard>,
    wall_seconds_total: f64,
}

fn read_shard_dir(dir: &Path) -> Result<ShardDir> {
    if !dir.is_dir() {
        bail!("{}: no such folder", dir.display());
    }
    let path = dir.join("results.json");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        anyhow::anyhow!(
            "{}: cannot read results.json ({e}); a shard writes it when it finishes: run the shard again with --resume",
            dir.display()
        )
    })?;
    let doc: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let ctx = &doc["context"];
    let run: RunId = serde_json::from_value(ctx["run"].clone()).map_err(|_| {
        anyhow::anyhow!(
            "{} has no run identity (context.run): it was written by an older kdsample or is not an experiment's",
            path.display()
        )
    })?;
    let shard: Option<Shard> = serde_json::from_value(ctx["shard"].clone()).unwrap_or(None);
    let wall_seconds_total = ctx["wall_seconds_total"].as_f64().or_else(|| ctx["wall_seconds"].as_f64()).unwrap_or(0.0);
    Ok(ShardDir { dir: dir.to_path_buf(), run, shard, wall_seconds_total })
}

/// A row's key as text for messages.
fn key_text(k: &RowKey) -> String {
    if k.4 == super::FULL_MODE {
        format!("{} {} full build by {} seed {}", k.0, k.1, k.3, k.6)
    } else {
        format!("{} {} {} {}% seed {}", k.0, k.1, k.4, f64::from_bits(k.5), k.6)
    }
}

/// At most `n` keys as text, with "and K more".
fn some_keys(keys: &[RowKey], n: usize) -> String {
    let mut s: Vec<String> = keys.iter().take(n).map(key_text).collect();
    if keys.len() > n {
        s.push(format!("and {} more", keys.len() - n));
    }
    s.join("; ")
}

/// `kdsample experiment merge OUT SHARD_DIR...`: checks that the folders are shards of one run, combines
/// their rows and writes the outputs of a single run into OUT. Missing rows are reported and make the
/// exit status 1 (the outputs are still written, from the rows present); duplicates are reported and
/// dropped (the first folder's row is kept).
pub fn merge_cli(out: &Path, dirs: &[PathBuf], quiet: bool) -> Result<ExitCode> {
    if dirs.is_empty() {
        bail!("merge: name at least one shard folder");
    }
    let shards: Vec<ShardDir> = dirs.iter().map(|d| read_shard_dir(d)).collect::<Result<_>>()?;
    check_one_run(&shards, out)?;
    let first = &shards[0];
    let plan = first.run.plan(out, quiet);
    let _lock = super::lock::OutputLock::acquire(out)?;
    let note = |line: String| {
        if !quiet {
            eprintln!("{line}");
        }
    };
    let notes_bad = note_shards(&shards, &note);
    let m = merged_rows(&plan, &shards, &note)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_rows(&out.join("results.csv"), &m.rows)?;
    let heat_missing = copy_heatmaps(&plan, &shards, out)?;
    if !heat_missing.is_empty() {
        note(format!("merge: no shard has the heatmaps of {}", heat_missing.join(", ")));
    }
    let wall = shards.iter().map(|s| s.wall_seconds_total).fold(0.0, f64::max);
    let mut extra = serde_json::Map::new();
    extra.insert("merged_from".into(), serde_json::Value::Array(m.merged_from));
    extra.insert("merge_missing_rows".into(), m.missing.len().into());
    extra.insert("merge_duplicated_rows".into(), m.dups.len().into());
    let outs = report::write_outputs(&plan, &m.rows, wall, 0.0)?;
    annotate_results_json(&plan, extra)?;
    if !quiet {
        eprintln!(
            "merged {} folders: {} of {} rows ({} duplicated, {} missing)",
            shards.len(),
            m.rows.len(),
            m.planned,
            m.dups.len(),
            m.missing.len()
        );
        super::print_written(&plan, &outs);
    }
    if !m.missing.is_empty() || notes_bad {
        eprintln!(
            "kdsample: error: the merge is incomplete ({} of {} rows missing); run the missing shards (with --resume) and merge again",
            m.missing.len(),
            m.planned
        );
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

/// Errors unless the folders are shards of one run (same parameters and shard count) and OUT is none of them.
fn check_one_run(shards: &[ShardDir], out: &Path) -> Result<()> {
    let first = &shards[0];
    for s in &shards[1..] {
        if let Some(d) = first.run.difference(&s.run) {
            bail!("{} and {} are not shards of one run: they differ in {d}", first.dir.display(), s.dir.display());
        }
        let counts = (first.shard.map(|x| x.count), s.shard.map(|x| x.count));
        if counts.0 != counts.1 {
            let name = |x: Option<Shard>| x.map_or("not a shard".to_string(), |x| format!("shard {x}"));
            bail!(
                "{} ({}) and {} ({}) are not shards of one run: their shard counts differ",
                first.dir.display(),
                name(first.shard),
                s.dir.display(),
                name(s.shard)
            );
        }
    }
    let out_abs = std::fs::canonicalize(out).ok();
    for s in shards {
        if out_abs.is_some() && std::fs::canonicalize(&s.dir).ok() == out_abs {
            bail!("merge: OUT {} is one of the shard folders; merge into a new folder", out.display());
        }
    }
    Ok(())
}

/// Notes the shards given twice and those not given; true when some are missing.
fn note_shards(shards: &[ShardDir], note: &dyn Fn(String)) -> bool {
    let Some(count) = shards[0].shard.map(|x| x.count) else { return false };
    let mut by_index: HashMap<usize, Vec<&Path>> = HashMap::new();
    for s in shards {
        by_index.entry(s.shard.map_or(0, |x| x.index)).or_default().push(&s.dir);
    }
    for (i, ds) in by_index.iter().filter(|(_, v)| v.len() > 1) {
        let names: Vec<String> = ds.iter().map(|d| d.display().to_string()).collect();
        note(format!("merge: shard {i}/{count} is given {} times: {}", ds.len(), names.join(", ")));
    }
    let missing: Vec<String> =
        (1..=count).filter(|i| !by_index.contains_key(i)).map(|i| format!("{i}/{count}")).collect();
    if !missing.is_empty() {
        note(format!("merge: shards not given: {}", missing.join(", ")));
        return true;
    }
    false
}

/// The shards' rows combined: each planned row once (the first folder's), in the run's order.
struct Merged {
    rows: Vec<Row>,
    dups: Vec<RowKey>,
    missing: Vec<RowKey>,
    planned: usize,
    merged_from: Vec<serde_json::Value>,
}

/// Reads every shard's rows and keeps those in the plan, each once; notes the dropped and missing ones.
fn merged_rows(plan: &Plan, shards: &[ShardDir], note: &dyn Fn(String)) -> Result<Merged> {
    let planned: Vec<RowKey> = planned_rows(plan).into_iter().map(|(k, _)| k).collect();
    let in_plan: HashSet<&RowKey> = planned.iter().collect();
    let mut rows: Vec<Row> = Vec::new();
    let mut seen: HashSet<RowKey> = HashSet::new();
    let (mut dups, mut foreign) = (Vec::new(), 0usize);
    let mut merged_from = Vec::new();
    for s in shards {
        let csv = s.dir.join("results.csv");
        let shard_rows = if csv.exists() { read_rows(&csv)? } else { Vec::new() };
        merged_from.push(serde_json::json!({
            "folder": s.dir.display().to_string(),
            "shard": s.shard,
            "rows": shard_rows.len(),
            "wall_seconds_total": s.wall_seconds_total,
        }));
        for r in shard_rows {
            let k = r.key();
            if !in_plan.contains(&k) {
                foreign += 1;
            } else if !seen.insert(k.clone()) {
                dups.push(k);
            } else {
                rows.push(r);
            }
        }
    }
    let missing: Vec<RowKey> = planned.iter().filter(|k| !seen.contains(*k)).cloned().collect();
    if foreign > 0 {
        note(format!("merge: {foreign} rows not in the run dropped"));
    }
    if !dups.is_empty() {
        note(format!("merge: {} duplicated rows (the first folder's kept): {}", dups.len(), some_keys(&dups, 5)));
    }
    if !missing.is_empty() {
        note(format!("merge: {} of {} rows missing: {}", missing.len(), planned.len(), some_keys(&missing, 5)));
    }
    rows.sort_by_key(|r| plan.order(r));
    Ok(Merged { rows, dups, missing, planned: planned.len(), merged_from })
}

/// Copies each scene's heatmaps from the shard that drew them; returns the scenes no shard has.
fn copy_heatmaps(plan: &Plan, shards: &[ShardDir], out: &Path) -> Result<Vec<String>> {
    let mut heat_missing = Vec::new();
    for scene in super::heatmap_scenes(plan) {
        let base = format!("{}_triangles", context::slug(&scene));
        match shards.iter().find_map(|s| trace::read_heatmaps(&s.dir, &base).map(|h| (s, h))) {
            Some((s, h)) => {
                std::fs::create_dir_all(out.join("plots"))?;
                for img in &h.images {
                    let bytes = std::fs::read(s.dir.join(&img.file))
                        .with_context(|| format!("reading {}", s.dir.join(&img.file).display()))?;
                    super::write_atomic(&out.join(&img.file), &bytes)?;
                }
                let bytes = std::fs::read(trace::heatmaps_json(&s.dir, &base))?;
                super::write_atomic(&trace::heatmaps_json(out, &base), &bytes)?;
            }
            None => heat_missing.push(scene),
        }
    }
    Ok(heat_missing)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_values_parse_or_fail_clearly() {
        assert_eq!("2/3".parse::<Shard>(), Ok(Shard { index: 2, count: 3 }));
        assert_eq!("1/1".parse::<Shard>(), Ok(Shard { index: 1, count: 1 }));
        for bad in ["0/3", "4/3", "3", "a/b", "1/0", "", "-1/3", "1/3/4"] {
            let e = bad.parse::<Shard>().unwrap_err();
            assert!(e.contains("K") || e.contains("N"), "{bad}: {e}");
        }
    }

    #[test]
    fn assignment_is_balanced_and_covers_every_row_once() {
        let rows: Vec<(RowKey, f64)> = (0..40u64)
            .map(|i| (("s".into(), "t".into(), "p".into(), "b".into(), "m".into(), i, i), ((i * 37) % 11 + 1) as f64))
            .collect();
        let a = assign(&rows, 3);
        assert_eq!(a, assign(&rows, 3), "deterministic");
        let mut load = [0.0; 3];
        for (r, s) in rows.iter().zip(&a) {
            load[*s] += r.1;
        }
        let (lo, hi) = (load.iter().copied().fold(f64::MAX, f64::min), load.iter().copied().fold(0.0, f64::max));
        assert!(hi - lo <= 11.0, "{load:?}");
        assert!(assign(&rows, 1).iter().all(|&s| s == 0));
    }
}
