//! The experiment's outputs besides results.csv: summary.csv, results.json, plots/ and report.md.
//!
//! [`ReportData`] computes everything first; this file writes it:
//! the CSV and JSON here, the plots by [`plot`](super::plot), report.md by [`markdown`](super::markdown).

use anyhow::Result;
use serde_json::json;

use super::analysis::verdict_lines;
use super::context::context;
use super::markdown::markdown;
use super::report_data::ReportData;
use super::summary::{summary_json, write_summary_csv};
use super::{Plan, Row, write_atomic};

/// What `write_outputs` wrote, and the verdict in a few lines for the terminal.
pub struct Outputs {
    pub written: Vec<String>,
    pub verdict: Vec<String>,
}

/// Writes summary.csv, results.json, plots/ and report.md; returns the paths written and the verdict.
pub fn write_outputs(plan: &Plan, rows: &[Row], wall_seconds: f64, wall_seconds_before: f64) -> Result<Outputs> {
    write_outputs_in(plan, rows, context(plan, wall_seconds, wall_seconds_before))
}

/// [`write_outputs`] with the run's context given (the golden test fixes the machine and the date).
fn write_outputs_in(plan: &Plan, rows: &[Row], ctx: serde_json::Value) -> Result<Outputs> {
    let out = &plan.out;
    let mut d = ReportData::gather(plan, rows, ctx)?;
    let mut written = vec![out.join("results.csv").display().to_string()];
    let p = out.join("summary.csv");
    write_summary_csv(&p, &d.all)?;
    written.push(p.display().to_string());
    let doc = json!({
        "context": d.ctx,
        "rows": rows,
        "summary": d.all.iter().map(summary_json).collect::<Vec<_>>(),
        "recommendations": d.recs,
        "correlations": d.corr,
        "heatmaps": d.heat,
        "cost_models": d.fits,
    });
    let p = out.join("results.json");
    write_atomic(&p, serde_json::to_string_pretty(&doc)?.as_bytes())?;
    written.push(p.display().to_string());
    match super::plot::write_plots(&out.join("plots"), &d.lines, &d.thesis) {
        Ok(files) => d.plots = files,
        Err(e) => d.plot_error = Some(format!("{e:#}")),
    }
    if let Some(e) = &d.plot_error
        && !plan.quiet
    {
        eprintln!("kdsample: warning: plots not written: {e}");
    }
    written.extend(d.plots.iter().map(|f| out.join(f).display().to_string()));
    written.extend(d.heat.iter().flat_map(|h| h.images.iter().map(|i| out.join(&i.file).display().to_string())));
    let p = out.join("report.md");
    write_atomic(&p, markdown(&d)?.as_bytes())?;
    written.push(p.display().to_string());
    Ok(Outputs { written, verdict: verdict_lines(&d.recs) })
}

#[cfg(test)]
mod golden_tests {
    use super::*;
    use std::path::{Path, PathBuf};

    /// The fixture: results.csv of a quick run (two built-in scenes, both kinds and modes, two seeds,
    /// traced), its heatmaps' JSON, and the machine and date it ran on.
    fn fixture() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/report-golden")
    }

    /// report.md on a fixed results.csv is byte for byte the stored one: formatting changes show in review
    /// as a diff of `report.md`. `KDSAMPLE_BLESS=1 cargo test -p kdsample-cli golden` rewrites it.
    #[test]
    fn report_md_of_a_fixed_results_csv_is_byte_for_byte_the_stored_one() {
        let dir = fixture();
        let fixed: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("context.json")).unwrap()).unwrap();
        let run: super::super::shard::RunId = serde_json::from_value(fixed["run"].clone()).unwrap();
        let tmp = std::env::temp_dir().join(format!("kdsample-golden-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(tmp.join("plots")).unwrap();
        for e in std::fs::read_dir(dir.join("plots")).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), tmp.join("plots").join(e.file_name())).unwrap();
            // The heatmaps count as drawn when their images exist: empty stand-ins do.
            let h: super::super::trace::Heatmaps =
                serde_json::from_str(&std::fs::read_to_string(e.path()).unwrap()).unwrap();
            for i in &h.images {
                std::fs::write(tmp.join(&i.file), b"").unwrap();
            }
        }
        let plan = run.plan(&tmp, true);
        let rows = super::super::read_rows(&dir.join("results.csv")).unwrap();
        let mut ctx = context(&plan, fixed["wall_seconds"].as_f64().unwrap(), 0.0);
        for k in ["cpu_model", "date", "load_average", "threads"] {
            ctx[k] = fixed[k].clone();
        }
        ctx["version"] = fixed["run"]["version"].clone();
        write_outputs_in(&plan, &rows, ctx).unwrap();
        let got = std::fs::read_to_string(tmp.join("report.md")).unwrap();
        let _ = std::fs::remove_dir_all(&tmp);
        let golden = dir.join("report.md");
        if std::env::var_os("KDSAMPLE_BLESS").is_some() {
            std::fs::write(&golden, &got).unwrap();
        }
        let want = std::fs::read_to_string(&golden).unwrap();
        if got != want {
            let (g, w): (Vec<&str>, Vec<&str>) = (got.lines().collect(), want.lines().collect());
            let i = g.iter().zip(&w).position(|(a, b)| a != b).unwrap_or(g.len().min(w.len()));
            panic!(
                "report.md differs from {} first at line {}:\n got: {}\nwant: {}\n(KDSAMPLE_BLESS=1 rewrites it)",
                golden.display(),
                i + 1,
                g.get(i).unwrap_or(&"<end>"),
                w.get(i).unwrap_or(&"<end>")
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::analysis::*;
    use super::super::format::range_text;
    use super::super::summary::BreakEven;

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

#[cfg(test)]
mod verdict_tests {
    use super::super::analysis::*;
    use super::super::summary::{Agg, SummaryRow};

    /// A summary line with the medians the verdict reads.
    fn line(builder: &str, mode: &str, percent: f64, total: f64, per_ray: f64) -> SummaryRow {
        let a = |v: f64| Some(Agg { median: v, min: v, max: v });
        SummaryRow {
            scene: "s".into(),
            kind: "triangles".into(),
            preset: "pbrt".into(),
            builder: builder.into(),
            mode: mode.into(),
            percent,
            seeds: 1,
            primitives: 1000,
            sample_size: 1000,
            max_depth_limit: 20,
            metrics: vec![("total_seconds".into(), a(total)), ("sah_cost".into(), a(100.0))],
            sah_ratio: Some(1.0),
            build_ratio: None,
            total_ratio: None,
            trace_metrics: vec![("seconds_per_ray".into(), a(per_ray))],
            measured_ratio: None,
            seconds_per_ray_ratio: None,
            break_even: None,
            refine_metrics: Vec::new(),
            model_metrics: Vec::new(),
            noise_metrics: Vec::new(),
        }
    }

    /// The verdict weighs the other builders' full builds beside the sampled ones, and its saving is
    /// against the fastest full build, not the preset's.
    #[test]
    fn verdict_picks_a_faster_builders_full_build_and_measures_savings_against_it() {
        let summary = vec![line("exact", "refill", 100.0, 2.0, 1e-6), line("exact", "refill", 10.0, 0.5, 1.7e-6)];
        let alts = vec![line("pruned:64", "full", 100.0, 1.1, 1e-6)];
        // 1M rays: exact 3.0 s, 10% 2.2 s, pruned 2.1 s.
        let r = &recommend(&summary, &alts, 1e6)[0];
        assert_eq!((r.budget_mode.as_deref(), r.budget_builder.as_deref()), (Some("full"), Some("pruned:64")));
        assert_eq!(r.full_builder.as_deref(), Some("pruned:64"));
        assert!(r.sentence.contains("pruned:64 builder"), "{}", r.sentence);
        // 100K rays: 10% 0.67 s beats pruned 1.2 s beyond the noise; the saving is against pruned's, not
        // exact's 2.1 s.
        let mut r = recommend(&summary, &alts, 1e5)[0].clone();
        assert_eq!((r.budget_mode.as_deref(), r.budget_percent), (Some("refill"), Some(10.0)));
        assert!((r.full_budget_seconds.unwrap() - 1.2).abs() < 1e-9, "{r:?}");
        assert_eq!(r.beyond_noise, Some(true));
        apply_commands(std::slice::from_mut(&mut r), "sample");
        let v = &verdict_lines(std::slice::from_ref(&r))[0];
        assert!(v.contains("refill at 10%") && v.contains("44% less") && v.contains("pruned:64 builder"), "{v}");
        assert!(v.ends_with("`kdsample build s --preset pbrt --sample 10`, in Python `v, f = kdsample.load(\"s\"); tree = KdTree(v, f, preset=\"pbrt\", sample=10)`"), "{v}");
        // Without alternatives the preset's full build is the baseline, as before.
        let r = &recommend(&summary, &[], 1e5)[0];
        assert_eq!(r.full_builder.as_deref(), Some("exact"));
    }

    /// A saving smaller than the two lines' noise is no saving: the verdict says so and applies the
    /// fastest full build.
    #[test]
    fn a_saving_within_the_noise_makes_the_verdict_the_full_build() {
        // 100K rays: 10% 1.12 s against pruned's 1.2 s, each +-5% of its build time and more of its rays.
        let summary = vec![line("exact", "refill", 100.0, 2.0, 1e-6), line("exact", "refine", 10.0, 1.0, 1.2e-6)];
        let alts = vec![line("pruned:64", "full", 100.0, 1.1, 1e-6)];
        let mut recs = recommend(&summary, &alts, 1e5);
        assert_eq!(recs[0].budget_percent, Some(10.0), "the best pair is still named");
        assert_eq!(recs[0].beyond_noise, Some(false));
        apply_commands(&mut recs, "sample");
        let v = &verdict_lines(&recs)[0];
        assert!(v.contains("no sampling rate beats the full build beyond the measurement noise"), "{v}");
        assert!(v.contains("`kdsample build s --preset pbrt --builder pruned:64`"), "{v}");
        assert!(v.contains("builder=\"pruned:64\""), "{v}");
        // Measured noise widens the range: a 30% timing spread adds 30% of the rays' time.
        let mut noisy = vec![line("exact", "refill", 100.0, 2.0, 1e-6), line("exact", "refill", 10.0, 0.5, 1.7e-6)];
        for l in &mut noisy {
            l.noise_metrics = vec![("trace_spread".into(), Some(Agg { median: 0.3, min: 0.3, max: 0.3 }))];
        }
        let r = &recommend(&noisy, &alts, 1e5)[0];
        assert!(r.budget_uncertainty.unwrap() > 1e5 * 0.3 * 1.7e-6, "{r:?}");
    }

    /// One tree measured in several rows (every mode and seed at 100%) shows the run's own drift between
    /// rows; every line's noise is at least that.
    #[test]
    fn the_same_trees_spread_between_rows_widens_every_lines_noise() {
        let mut full = line("exact", "refill", 100.0, 2.0, 1e-6);
        full.seeds = 3;
        full.trace_metrics = vec![("seconds_per_ray".into(), Some(Agg { median: 1e-6, min: 0.9e-6, max: 1.1e-6 }))];
        let summary = vec![full, line("exact", "refine", 100.0, 2.0, 1e-6), line("exact", "refill", 10.0, 0.5, 1.2e-6)];
        let g: Vec<&SummaryRow> = summary.iter().collect();
        assert!((same_tree_drift(&g).unwrap() - 0.1).abs() < 1e-9);
        assert_eq!(same_tree_drift(&g[2..]), None, "no 100% row, no drift to measure");
        let r = &recommend(&summary, &[], 1e6)[0];
        assert!((r.trace_drift.unwrap() - 0.1).abs() < 1e-9, "{r:?}");
        // The 10% line: 5% of its 0.5 s build plus 10% of its 1.2 s of rays.
        assert!((r.budget_uncertainty.unwrap() - (0.025 + 0.12)).abs() < 1e-9, "{r:?}");
        // A steadier run keeps the 5% floor.
        let steady = vec![line("exact", "refill", 100.0, 2.0, 1e-6), line("exact", "refill", 10.0, 0.5, 1.2e-6)];
        assert_eq!(recommend(&steady, &[], 1e6)[0].trace_drift, Some(TRACE_DRIFT));
    }

    /// When Embree's build + trace is the least, the verdict says "use Embree" with its build quality, and
    /// gives kdsample's own best choice with the command that applies it.
    #[test]
    fn verdict_names_embree_when_it_wins_and_gives_kdsamples_own_choice_with_its_command() {
        let summary = vec![line("exact", "refill", 100.0, 2.0, 1e-6), line("exact", "refill", 10.0, 0.5, 1.1e-6)];
        let alts =
            vec![line("embree-medium", "full", 100.0, 0.2, 0.5e-6), line("embree-high", "full", 100.0, 0.6, 0.45e-6)];
        // 1M rays: exact 3.0 s, 10% 1.6 s, MEDIUM 0.7 s, HIGH 1.05 s.
        let mut recs = recommend(&summary, &alts, 1e6);
        let r = &recs[0];
        assert_eq!(r.budget_builder.as_deref(), Some("embree-medium"));
        assert!(r.chooses_embree());
        let own = r.without_embree.as_deref().expect("kdsample's own choice");
        assert_eq!((own.budget_mode.as_deref(), own.budget_percent), (Some("refill"), Some(10.0)));
        assert_eq!(own.full_builder.as_deref(), Some("exact"));
        apply_commands(&mut recs, "sample");
        assert_eq!(recs[0].command, None, "Embree's choice is no kdsample command");
        let v = &verdict_lines(&recs)[0];
        assert!(v.starts_with("s (triangles): for 1000000 rays use Embree MEDIUM: 0.700 ± "), "{v}");
        assert!(v.contains("RTC_BUILD_QUALITY_MEDIUM"), "{v}");
        assert!(v.contains("with kdsample alone, for 1000000 rays use refill at 10%"), "{v}");
        assert!(v.ends_with("`kdsample build s --preset pbrt --sample 10`, in Python `v, f = kdsample.load(\"s\"); tree = KdTree(v, f, preset=\"pbrt\", sample=10)`"), "{v}");
        // A kdsample build within Embree's noise: no kdsample build beats Embree beyond it.
        let close = vec![line("exact", "refill", 100.0, 2.0, 1e-6), line("exact", "refine", 10.0, 0.18, 0.51e-6)];
        let mut recs = recommend(&close, &alts, 1e6);
        assert_eq!((recs[0].budget_percent, recs[0].beyond_noise), (Some(10.0), Some(false)));
        assert!(recs[0].chooses_embree());
        apply_commands(&mut recs, "sample");
        let v = &verdict_lines(&recs)[0];
        assert!(v.contains("no kdsample build beats Embree MEDIUM beyond the measurement noise"), "{v}");
        assert!(v.contains("with kdsample alone, for 1000000 rays use refine at 10%") && v.contains("--refine"), "{v}");
        // Embree's lines need measured rays: with ray times from the SAH they are not weighed.
        let mut untraced = summary.clone();
        for l in &mut untraced {
            l.trace_metrics.clear();
        }
        let r = &recommend(&untraced, &alts, 1e6)[0];
        assert_ne!(r.ray_cost_source, "measured");
        assert!(!r.chooses_embree() && r.without_embree.is_none(), "{r:?}");
    }
}
