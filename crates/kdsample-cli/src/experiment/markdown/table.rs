//! report.md's tables: a table with named columns, narrow projections of a wide one for the report's
//! body (the full width goes to the appendix), and the one-line caption every table carries, saying which
//! rays and which pipeline stages its times include.

use std::fmt::Write as _;

use anyhow::Result;

use super::super::summary::SummaryRow;
use super::super::trace::RAY_TYPES;

/// The widest table the report's body holds, in columns; a wider one is split there and kept whole in
/// the appendix.
pub const MAX_BODY_COLUMNS: usize = 10;

/// How a caption line starts (tests and readers find captions by it).
pub const CAPTION_START: &str = "*Rays: ";

/// A markdown table: a header of column names and rows of cells.
#[derive(Clone, Debug, Default)]
pub struct Table {
    pub head: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    pub fn new<S: Into<String>>(head: impl IntoIterator<Item = S>) -> Table {
        Table { head: head.into_iter().map(Into::into).collect(), rows: Vec::new() }
    }

    pub fn row(&mut self, cells: Vec<String>) {
        debug_assert_eq!(cells.len(), self.head.len(), "{:?}", self.head);
        self.rows.push(cells);
    }

    /// The columns named in `names`, in that order; names the table lacks are left out (e.g. `mode` in a
    /// run of one mode).
    pub fn select(&self, names: &[&str]) -> Table {
        let idx: Vec<usize> = names.iter().filter_map(|n| self.head.iter().position(|h| h == n)).collect();
        Table {
            head: idx.iter().map(|&i| self.head[i].clone()).collect(),
            rows: self.rows.iter().map(|r| idx.iter().map(|&i| r[i].clone()).collect()).collect(),
        }
    }

    /// Writes the caption, a blank line, the table and a blank line.
    pub fn write(&self, w: &mut String, caption: &str) -> Result<()> {
        writeln!(w, "{caption}\n")?;
        writeln!(w, "| {} |", self.head.join(" | "))?;
        writeln!(w, "|{}", "---|".repeat(self.head.len()))?;
        for r in &self.rows {
            writeln!(w, "| {} |", r.join(" | "))?;
        }
        writeln!(w)?;
        Ok(())
    }
}

/// The caption line: `*Rays: RAYS. Times: TIMES.*`.
pub fn caption(rays: &str, times: &str) -> String {
    format!("{CAPTION_START}{rays}. Times: {times}.*")
}

/// Caption of a table without times or rays (structure, counts, SAH).
pub fn no_times_caption(what: &str) -> String {
    caption("none (no ray is traced for these numbers)", &format!("none ({what})"))
}

/// "576" or "91-179": the median count of a column over lines, as a range when they differ.
fn count_range(lines: &[&SummaryRow], col: &str) -> Option<String> {
    let v: Vec<f64> = lines.iter().filter_map(|s| s.med(col)).collect();
    let lo = v.iter().copied().reduce(f64::min)?;
    let hi = v.iter().copied().reduce(f64::max)?;
    Some(if hi > lo { format!("{lo:.0}-{hi:.0}") } else { format!("{lo:.0}") })
}

/// The rays the lines traced per tree, of the types named in `types` (`primary`, `shadow`, `bounce`), from
/// their ray counts: "576 primary (24x24 view) + 91 shadow + 91 bounce per tree (one shadow and one
/// bounce per primary hit)"; `None` when none of them traced.
pub fn rays_text(lines: &[&SummaryRow], types: &[&str], view: u32) -> Option<String> {
    let parts: Vec<String> = RAY_TYPES
        .iter()
        .map(|t| t.name())
        .filter(|t| types.contains(t))
        .filter_map(|t| {
            let n = count_range(lines, &format!("{t}_rays"))?;
            Some(if t == "primary" { format!("{n} primary ({view}x{view} view)") } else { format!("{n} {t}") })
        })
        .collect();
    if parts.is_empty() {
        return None;
    }
    let secondary: Vec<&str> = types.iter().copied().filter(|t| *t != "primary").collect();
    let per_hit = if secondary.is_empty() {
        String::new()
    } else {
        format!(" (one {} per primary hit)", secondary.join(" and one "))
    };
    Some(format!("{} per tree{per_hit}", parts.join(" + ")))
}

/// The rays text of a table with nothing traced: points have no surface, triangles were not traced.
pub fn untraced_rays(kind: &str) -> String {
    if kind == "triangles" {
        "none (not traced in this run)".into()
    } else {
        format!("none ({kind} have no surface and are never traced)")
    }
}

/// The stages that `total_seconds` of the lines covers: sample + build + refill (+ refine when a line
/// refined) + cost.
pub fn total_stages(lines: &[&SummaryRow]) -> String {
    let refine = lines.iter().any(|s| s.mode == "refine" && s.percent < 100.0);
    format!("sample + build + refill{} + cost (SAH and statistics)", if refine { " + refine" } else { "" })
}
