//! The crate's module graph stays acyclic, and the simulator stays out of the runtime.
//!
//! Every `crate::` path in `src/` (and every top-level `super::` path) is an edge from the
//! file's module to the module it names. An edge is lifted to the two siblings under the
//! modules' nearest common ancestor (a parent naming its own child, or a child its parent,
//! is not a dependency between siblings). Then, at every level, the siblings' graph must
//! have no cycle, and only `sim`, `eval`, `tools` and `cli` may depend on `sim`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

type ModPath = Vec<String>;

fn module_of(relative: &Path) -> ModPath {
    let mut parts: Vec<String> = relative
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    let file = parts.pop().unwrap_or_default();
    let stem = file.trim_end_matches(".rs");
    if stem != "mod" && stem != "lib" {
        parts.push(stem.to_string());
    }
    parts
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("readable src") {
        let path = entry.expect("entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The code of a file without comments (line comments only: the crate uses no block ones).
fn code_lines(text: &str) -> Vec<&str> {
    text.lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect()
}

/// The paths named after `prefix` in `code`: `a::b::c`, or each item of `{a::b, c}`.
fn paths_after(code: &str, prefix: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(at) = rest.find(prefix) {
        let before = rest[..at].chars().last();
        rest = &rest[at + prefix.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        collect_tree(rest, &mut Vec::new(), &mut out);
    }
    out
}

/// Reads one use-tree at the start of `s` into `out` (with `base` before each path).
fn collect_tree(s: &str, base: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    let s = s.trim_start();
    if let Some(inner) = s.strip_prefix('{') {
        let mut depth = 0;
        let mut start = 0;
        for (i, c) in inner.char_indices() {
            match c {
                '{' => depth += 1,
                '}' if depth == 0 => {
                    collect_tree(&inner[start..i], &mut base.clone(), out);
                    return;
                }
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    collect_tree(&inner[start..i], &mut base.clone(), out);
                    start = i + 1;
                }
                _ => {}
            }
        }
        return;
    }
    let ident: String = s
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect();
    if ident.is_empty() {
        out.push(base.clone());
        return;
    }
    base.push(ident.clone());
    let after = &s[ident.len()..];
    match after.strip_prefix("::") {
        Some(next) => collect_tree(next, base, out),
        None => out.push(base.clone()),
    }
}

/// The longest prefix of `path` that is a module.
fn resolve(path: &[String], modules: &BTreeSet<ModPath>) -> ModPath {
    (0..=path.len())
        .rev()
        .map(|n| path[..n].to_vec())
        .find(|p| modules.contains(p))
        .unwrap_or_default()
}

/// Edges between siblings: `(parent, from_child, to_child)`.
fn sibling_edges(src: &Path) -> BTreeSet<(ModPath, String, String)> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let mut modules = BTreeSet::new();
    let mut texts = Vec::new();
    for file in &files {
        let relative = file.strip_prefix(src).expect("under src");
        // The binary's command-line front end is another crate: it sees `keygrasp::`.
        if relative.starts_with("cli") || relative == Path::new("main.rs") {
            continue;
        }
        let module = module_of(relative);
        modules.insert(module.clone());
        texts.push((
            module,
            std::fs::read_to_string(file).expect("readable file"),
        ));
    }
    let mut edges = BTreeSet::new();
    for (module, text) in &texts {
        let lines = code_lines(text);
        let code = lines.join("\n");
        let mut targets: Vec<ModPath> = paths_after(&code, "crate::")
            .iter()
            .map(|p| resolve(p, &modules))
            .collect();
        // `super::` at the top level of a file names the parent module; indented ones are
        // in inline modules (tests) and name the file itself.
        let parent = &module[..module.len().saturating_sub(1)];
        let top_level: String = lines
            .iter()
            .filter(|l| !l.starts_with(char::is_whitespace))
            .copied()
            .collect::<Vec<_>>()
            .join("\n");
        for p in paths_after(&top_level, "super::") {
            let mut full = parent.to_vec();
            full.extend(p);
            targets.push(resolve(&full, &modules));
        }
        for target in targets {
            let common = module
                .iter()
                .zip(&target)
                .take_while(|(a, b)| a == b)
                .count();
            if common == module.len() || common == target.len() {
                continue;
            }
            edges.insert((
                module[..common].to_vec(),
                module[common].clone(),
                target[common].clone(),
            ));
        }
    }
    edges
}

/// A cycle in `graph`, if there is one.
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(node.to_string(), 1);
        stack.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            match state.get(next.as_str()).copied().unwrap_or(0) {
                1 => {
                    let start = stack.iter().position(|n| n == next).unwrap_or(0);
                    let mut cycle = stack[start..].to_vec();
                    cycle.push(next.clone());
                    return Some(cycle);
                }
                0 => {
                    if let Some(cycle) = visit(next, graph, state, stack) {
                        return Some(cycle);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(node.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for node in graph.keys() {
        if state.get(node.as_str()).copied().unwrap_or(0) == 0 {
            if let Some(cycle) = visit(node, graph, &mut state, &mut Vec::new()) {
                return Some(cycle);
            }
        }
    }
    None
}

#[test]
fn the_module_graph_has_no_cycle_and_only_offline_modules_use_sim() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let edges = sibling_edges(&src);
    assert!(
        edges.len() > 30,
        "the parser found only {} edges",
        edges.len()
    );
    // Known edges are found, so an empty graph cannot pass by accident.
    let root: ModPath = Vec::new();
    assert!(edges.contains(&(root.clone(), "pipeline".into(), "fusion".into())));
    assert!(edges.contains(&(vec!["grasp".into()], "planner".into(), "optimise".into())));

    let mut levels: BTreeMap<ModPath, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for (parent, from, to) in &edges {
        levels
            .entry(parent.clone())
            .or_default()
            .entry(from.clone())
            .or_default()
            .insert(to.clone());
    }
    for (parent, graph) in &levels {
        if let Some(cycle) = find_cycle(graph) {
            panic!(
                "import cycle under crate::{}: {}",
                parent.join("::"),
                cycle.join(" → ")
            );
        }
    }
    let offline = ["sim", "eval", "tools"];
    let users: Vec<&String> = levels[&root]
        .iter()
        .filter(|(from, to)| to.contains("sim") && !offline.contains(&from.as_str()))
        .map(|(from, _)| from)
        .collect();
    assert!(users.is_empty(), "runtime modules import sim: {users:?}");
}

#[test]
fn the_checker_sees_a_cycle_and_nested_use_trees() {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    graph.entry("a".into()).or_default().insert("b".into());
    graph.entry("b".into()).or_default().insert("c".into());
    assert_eq!(find_cycle(&graph), None);
    graph.entry("c".into()).or_default().insert("a".into());
    assert_eq!(
        find_cycle(&graph),
        Some(vec!["a".into(), "b".into(), "c".into(), "a".into()])
    );
    let paths = paths_after(
        "use crate::{grasp::{plan, DropReason}, sim::Part};",
        "crate::",
    );
    let sim: Vec<String> = vec!["sim".into(), "Part".into()];
    assert!(paths.contains(&sim), "{paths:?}");
    assert!(paths.contains(&vec!["grasp".to_string(), "plan".to_string()]));
}
