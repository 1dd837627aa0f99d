//! Numbers and names as report.md, the plots and the terminal print them: no computation, no I/O.

/// A number with `digits` decimals, or `-` when there is none.
pub fn f(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// A tick label without noise: `200k`, `1.5M`, `12`, `0.25`, `0.0025`.
pub fn short_number(v: f64) -> String {
    let trim = |s: String| {
        if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
    };
    let a = v.abs();
    if a >= 1e6 {
        trim(format!("{:.1}", v / 1e6)) + "M"
    } else if a >= 1e4 {
        trim(format!("{:.1}", v / 1e3)) + "k"
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        trim(format!("{v:.2}"))
    } else if a == 0.0 {
        "0".into()
    } else {
        // Two significant digits, so that close ticks (0.0025, 0.003) stay distinct.
        let decimals = (1 - a.log10().floor() as i32).max(0) as usize;
        trim(format!("{v:.decimals$}"))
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

/// "0..1.2M rays", "from 3.4M rays up" or "any ray count".
pub fn range_text(from: f64, to: Option<f64>) -> String {
    match (from > 0.0, to) {
        (false, None) => "any ray count".into(),
        (false, Some(t)) => format!("0..{} rays", ray_count(t)),
        (true, None) => format!("{} rays and more", ray_count(from)),
        (true, Some(t)) => format!("{}..{} rays", ray_count(from), ray_count(t)),
    }
}

/// `12.3 s`, or `40.0 s in all (12.3 s in this invocation, resumed)` after a resume.
pub fn wall_time_text(ctx: &serde_json::Value) -> String {
    let now = ctx["wall_seconds"].as_f64().unwrap_or(0.0);
    let total = ctx["wall_seconds_total"].as_f64().unwrap_or(now);
    if total > now + 0.05 {
        format!("{total:.1} s in all ({now:.1} s in this invocation, resumed)")
    } else {
        format!("{now:.1} s")
    }
}

/// The intersection cost of a preset named in a summary line ("-" for an unknown name).
pub fn preset_isect(preset: &str) -> String {
    kdsample::kdtree::Preset::from_name(preset)
        .map_or("-".into(), |p| short_number(kdsample::kdtree::BuildParams::preset(p).isect_cost as f64))
}

/// A cost model's name with its costs, e.g. `calibrated (trav 10.66 : isect 2.33)`.
pub fn model_label(name: &str) -> String {
    kdsample::kdtree::stats::COST_MODELS.iter().find(|m| m.name == name).map_or(name.to_string(), |m| {
        format!("{} (trav {} : isect {})", m.name, short_number(m.trav), short_number(m.isect))
    })
}

/// A scene as titles and tables name it: a file by its name (not the path it was given by), a
/// built-in by its spec.
pub fn scene_title(scene: &str) -> String {
    if scene.starts_with("builtin:") {
        return scene.to_string();
    }
    std::path::Path::new(scene).file_name().map_or(scene.to_string(), |n| n.to_string_lossy().into_owned())
}
