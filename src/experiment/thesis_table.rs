//! The thesis's BMW column (Figures 3-8 of `../shared/thesis/README.md`) and the report's side-by-side
//! table of our BMW rows against it, with ratios to 100% and relative differences.

/// One percent of the thesis's BMW column: its SAH cost, nodes, levels and build time (its machine).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThesisLine {
    pub percent: f64,
    pub sah_cost: f64,
    pub nodes: usize,
    pub levels: u32,
    pub build_seconds: f64,
}

/// The thesis's BMW primitives (Figure 2): about 3 x its 792,746 triangles, so triangle corners.
pub const THESIS_BMW_PRIMITIVES: usize = 2_378_178;

/// The thesis's BMW column at its 11 percents (Figures 3, 4 and 5-8).
pub const THESIS_BMW: [ThesisLine; 11] = [
    line(100.0, 20.3705, 95_684, 17, 267.0),
    line(50.0, 21.8756, 95_566, 17, 138.0),
    line(40.0, 23.3739, 82_932, 17, 115.0),
    line(30.0, 26.2615, 134_353, 18, 90.0),
    line(20.0, 28.2949, 88_615, 17, 56.0),
    line(10.0, 30.2203, 57_849, 17, 27.0),
    line(5.0, 31.6427, 45_630, 16, 13.0),
    line(4.0, 32.889, 38_245, 16, 10.0),
    line(3.0, 35.2765, 37_297, 16, 7.0),
    line(2.0, 37.9099, 30_093, 15, 4.0),
    line(1.0, 39.3723, 21_028, 15, 2.0),
];

const fn line(percent: f64, sah_cost: f64, nodes: usize, levels: u32, build_seconds: f64) -> ThesisLine {
    ThesisLine { percent, sah_cost, nodes, levels, build_seconds }
}

/// The thesis's BMW line at `percent`, if it has one.
pub fn thesis_bmw(percent: f64) -> Option<&'static ThesisLine> {
    THESIS_BMW.iter().find(|l| l.percent == percent)
}

/// Whether a scene spec names the BMW (`bmw-m6.pbrt`, anywhere).
pub fn is_bmw(scene: &str) -> bool {
    std::path::Path::new(scene)
        .file_name()
        .is_some_and(|f| f.to_string_lossy().to_ascii_lowercase().starts_with("bmw-m6"))
}
