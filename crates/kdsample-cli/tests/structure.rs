//! The modules' shape, checked on their source: no import circle between the experiment's files nor
//! between the core's k-d tree files and folders (`build/`, `sampled/`, `trace/`; issue 38), and no
//! experiment function over 100 lines (issue 25: the report is computed first, then written by small
//! formatters).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Longest function allowed in `src/experiment/`, in lines from `fn` to its closing brace.
const MAX_FUNCTION_LINES: usize = 100;

/// Every `.rs` file under `dir` with its module path relative to `src/` (`experiment::markdown::table`).
fn module_files(src: &Path, dir: &Path, out: &mut Vec<(Vec<String>, PathBuf)>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            module_files(src, &p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            let rel = p.strip_prefix(src).unwrap().with_extension("");
            let mut path: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into_owned()).collect();
            if path.last().is_some_and(|l| l == "mod") {
                path.pop();
            }
            out.push((path, p));
        }
    }
}

/// The source without its test modules (they sit at the end of each file, after `#[cfg(test)]`).
fn without_tests(text: &str) -> &str {
    text.find("#[cfg(test)]").map_or(text, |i| &text[..i])
}

/// The first identifier of each item of a `use` group at `s` (`{a::b, c, d::{e}}` -> a, c, d), or the
/// identifier at `s`.
fn first_segments(s: &str) -> Vec<String> {
    let ident = |t: &str| t.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect::<String>();
    let Some(group) = s.strip_prefix('{') else { return vec![ident(s)] };
    let (mut depth, mut items, mut start) = (0, Vec::new(), 0);
    for (i, c) in group.char_indices() {
        match c {
            '{' => depth += 1,
            '}' if depth == 0 => {
                items.push(ident(group[start..i].trim_start()));
                break;
            }
            '}' => depth -= 1,
            ',' if depth == 0 => {
                items.push(ident(group[start..i].trim_start()));
                start = i + 1;
            }
            _ => {}
        }
    }
    items.into_iter().filter(|i| !i.is_empty()).collect()
}

/// The modules that the file of module `me` names through `super::` and `crate::` paths.
fn references(me: &[String], text: &str, modules: &BTreeSet<Vec<String>>) -> BTreeSet<Vec<String>> {
    let mut out = crate_references(text, modules);
    let mut rest = without_tests(text);
    while let Some(i) = rest.find("super::") {
        // Each `super` is one module up from this file's module (a mod.rs is its folder's module).
        let mut base: Vec<String> = me.to_vec();
        let mut s = &rest[i..];
        while let Some(t) = s.strip_prefix("super::") {
            base.pop();
            s = t;
        }
        // `super::super::x` counted from the last `super`; skip the chain's earlier matches.
        rest = &rest[i + 7..];
        while rest.starts_with("super::") {
            rest = &rest[7..];
        }
        for seg in first_segments(s) {
            let mut m = base.clone();
            m.push(seg);
            out.insert(if modules.contains(&m) { m } else { base.clone() });
        }
    }
    out
}

/// The deepest known module each `crate::a::b::{c, d}` path of `text` names (a module, or the module
/// holding the item named).
fn crate_references(text: &str, modules: &BTreeSet<Vec<String>>) -> BTreeSet<Vec<String>> {
    let ident = |t: &str| t.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect::<String>();
    let mut out = BTreeSet::new();
    let mut rest = without_tests(text);
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + 7..];
        let (mut base, mut s) = (Vec::new(), rest);
        loop {
            let seg = ident(s);
            let mut m = base.clone();
            m.push(seg.clone());
            if seg.is_empty() || !modules.contains(&m) {
                break;
            }
            base = m;
            s = &s[seg.len()..];
            match s.strip_prefix("::") {
                Some(t) => s = t,
                None => break,
            }
        }
        if s.starts_with('{') {
            for seg in first_segments(s) {
                let mut m = base.clone();
                m.push(seg);
                out.insert(if modules.contains(&m) { m } else { base.clone() });
            }
        } else if !base.is_empty() {
            out.insert(base);
        }
    }
    out
}

fn is_ancestor(a: &[String], b: &[String]) -> bool {
    a.len() <= b.len() && b[..a.len()] == *a
}

/// The import edges between the modules of the files under `src/dir` (neither containing the other: a
/// child naming its parent's items, or a parent its children's, is how Rust modules work, not a circle).
fn import_edges(src: &Path, dir: &str) -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let mut files = Vec::new();
    module_files(src, &src.join(dir), &mut files);
    let mut modules: BTreeSet<Vec<String>> = files.iter().map(|(m, _)| m.clone()).collect();
    // A folder's module is known even where the walk started inside it.
    modules.insert(dir.split('/').map(String::from).collect());
    let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for (m, p) in &files {
        let text = std::fs::read_to_string(p).unwrap();
        let to: BTreeSet<Vec<String>> = references(m, &text, &modules)
            .into_iter()
            .filter(|t| modules.contains(t) && !is_ancestor(t, m) && !is_ancestor(m, t))
            .collect();
        edges.insert(m.clone(), to);
    }
    edges
}

/// The first import circle of `edges`, as its modules, if any (depth-first search for a back edge).
fn find_circle(edges: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Option<Vec<String>> {
    fn visit(
        n: &Vec<String>,
        edges: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        state: &mut BTreeMap<Vec<String>, u8>,
        stack: &mut Vec<Vec<String>>,
    ) -> Option<Vec<String>> {
        state.insert(n.clone(), 1);
        stack.push(n.clone());
        for t in edges.get(n).into_iter().flatten() {
            match state.get(t).copied().unwrap_or(0) {
                1 => {
                    let i = stack.iter().position(|s| s == t).unwrap();
                    return Some(stack[i..].iter().chain([t]).map(|m| m.join("::")).collect());
                }
                0 => {
                    if let Some(c) = visit(t, edges, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.clone(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in edges.keys() {
        if state.get(n).copied().unwrap_or(0) == 0
            && let Some(c) = visit(n, edges, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

fn path(s: &str) -> Vec<String> {
    s.split("::").map(String::from).collect()
}

#[test]
fn the_experiment_modules_import_each_other_without_a_circle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let edges = import_edges(&src, "experiment");
    assert!(edges.len() >= 10, "found {} files", edges.len());
    // The checker sees real imports: markdown's sections use the report data and the summary.
    let md = edges.get(&path("experiment::markdown::measured")).expect("markdown/measured.rs");
    assert!(md.contains(&path("experiment::report_data")), "{md:?}");
    if let Some(c) = find_circle(&edges) {
        panic!("import circle: {}", c.join(" -> "));
    }
}

#[test]
fn the_kdtree_files_and_folders_import_each_other_without_a_circle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../kdsample/src");
    let edges = import_edges(&src, "kdtree");
    // Builders, the sampled pipeline and traversal each have a folder of their own.
    for folder in ["kdtree::build", "kdtree::sampled", "kdtree::trace"] {
        assert!(edges.contains_key(&path(folder)), "no folder {folder}");
    }
    assert!(edges.len() >= 20, "found {} files", edges.len());
    // The checker sees real imports, through `super::` and `crate::` paths alike.
    let refine = edges.get(&path("kdtree::sampled::refine")).expect("sampled/refine.rs");
    assert!(refine.contains(&path("kdtree::build")) && refine.contains(&path("kdtree::sampled::refill")), "{refine:?}");
    if let Some(c) = find_circle(&edges) {
        panic!("import circle: {}", c.join(" -> "));
    }
    // Folder by folder too: building never reaches into the sampled pipeline or traversal, and tracing
    // into neither builder folder.
    let folder = |m: &Vec<String>| m.get(1).cloned().unwrap_or_default();
    for (from, to) in &edges {
        for t in to {
            let (a, b) = (folder(from), folder(t));
            let bad = (a == "build" && (b == "sampled" || b == "trace"))
                || (a == "trace" && (b == "build" || b == "sampled"));
            assert!(!bad, "{} imports {}", from.join("::"), t.join("::"));
        }
    }
}

#[test]
fn no_experiment_function_is_longer_than_a_hundred_lines() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    module_files(&src, &src.join("experiment"), &mut files);
    let mut long = Vec::new();
    let mut seen = 0;
    for (_, p) in &files {
        let text = std::fs::read_to_string(p).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            let t = l.trim_start();
            let indent = &l[..l.len() - t.len()];
            let sig =
                ["fn ", "pub fn ", "pub(super) fn ", "pub(crate) fn ", "const fn "].iter().any(|s| t.starts_with(s));
            if !sig || t.ends_with('}') {
                continue;
            }
            // A declaration without a body (a trait's) has no closing brace of its own.
            let Some(end) = lines[i..].iter().position(|m| *m == format!("{indent}}}")) else { continue };
            seen += 1;
            if end + 1 > MAX_FUNCTION_LINES {
                long.push(format!("{}:{} {} lines", p.display(), i + 1, end + 1));
            }
        }
    }
    assert!(seen > 100, "found only {seen} functions");
    assert!(long.is_empty(), "functions over {MAX_FUNCTION_LINES} lines:\n{}", long.join("\n"));
}
