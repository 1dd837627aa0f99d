//! Everything report.md, results.json and the plots say, computed once into one plain structure before
//! any of it is written: the writers (`markdown`, `plot`) only format what is here.

use anyhow::Result;

use super::analysis::{Correlation, ModelFit, Recommendation, apply_commands, correlations, model_fits, recommend};
use super::context::{Thesis, slug, thesis};
use super::summary::{SummaryRow, groups, modes, summarize};
use super::trace::{Heatmaps, read_heatmaps};
use super::{FULL_MODE, Plan, Row};

/// The report's data: the summary lines split by role, what they mean, and what was drawn.
pub struct ReportData<'a> {
    pub plan: &'a Plan,
    /// The run's context (machine, date, wall time) as results.json records it.
    pub ctx: serde_json::Value,
    /// Every summary line (summary.csv and results.json).
    pub all: Vec<SummaryRow>,
    /// The preset's builder's lines, every mode: the thesis's tables, the mode curves, the correlations.
    pub lines: Vec<SummaryRow>,
    /// The lines of the thesis's mode (refill when run) alone.
    pub thesis_lines: Vec<SummaryRow>,
    /// Full builds by the other builders (`--full-builders`, mode `full`): candidates of the verdict.
    pub alts: Vec<SummaryRow>,
    /// The modes of `lines`, in the run's order, and the thesis's mode's name.
    pub modes: Vec<String>,
    pub thesis_mode: &'static str,
    pub recs: Vec<Recommendation>,
    pub corr: Vec<Correlation>,
    pub fits: Vec<ModelFit>,
    /// The heatmaps drawn for triangle scenes (read back from their JSON, so a resumed run has them).
    pub heat: Vec<Heatmaps>,
    /// The plot files written (relative to the output folder), or why none could be.
    pub plots: Vec<String>,
    pub plot_error: Option<String>,
    /// The thesis's own figures (`data/thesis.json`).
    pub thesis: Thesis,
}

impl<'a> ReportData<'a> {
    /// Summarises `rows` and computes the recommendations, correlations and cost-model fits; the plots
    /// are added by whoever draws them.
    pub fn gather(plan: &'a Plan, rows: &[Row], ctx: serde_json::Value) -> Result<ReportData<'a>> {
        let all = summarize(rows);
        let (alts, lines): (Vec<SummaryRow>, Vec<SummaryRow>) = all.iter().cloned().partition(|s| s.mode == FULL_MODE);
        let thesis_mode = plan.thesis_mode().name();
        let thesis_lines = lines.iter().filter(|s| s.mode == thesis_mode).cloned().collect();
        let heat = if plan.trace() {
            groups(&lines)
                .iter()
                .filter(|(_, k)| k == "triangles")
                .filter_map(|(s, k)| read_heatmaps(&plan.out, &format!("{}_{k}", slug(s))))
                .collect()
        } else {
            Vec::new()
        };
        let mut recs = recommend(&lines, &alts, plan.ray_budget);
        apply_commands(&mut recs, plan.depth_from.name());
        Ok(ReportData {
            plan,
            ctx,
            recs,
            corr: correlations(&lines),
            fits: model_fits(rows),
            modes: modes(&lines),
            thesis_mode,
            all,
            thesis_lines,
            lines,
            alts,
            heat,
            plots: Vec::new(),
            plot_error: None,
            thesis: thesis()?,
        })
    }
}
