//! The crate's layers (docs/architecture.md) point one way, and no file imports another that
//! (through others) imports it back. Read from the sources: every `crate::a::b` and
//! `super::b` path in code (comments skipped) is an edge from its file to that module.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

mod common;

/// The layers, lowest first: a module may use only modules of lower layers (and its own
/// folder). Siblings in one layer do not use each other.
const LAYERS: [&[&str]; 14] = [
    &["math", "choice", "checks", "seeds"],
    &["model"],
    &["team"],
    &["analytic"],
    &["world", "control"],
    &["scene", "baselines"],
    &["setup"],
    &["sim"],
    &["deploy"],
    &["record"],
    &["run"],
    &["bench", "sweep"],
    &["matrix", "comparison"],
    &["cli"],
];

fn layer_of(top: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&top))
}

/// Every source file as its module path (`control::lqt`, `sim`) and its code without comments.
fn modules() -> BTreeMap<String, String> {
    fn walk(dir: &Path, prefix: &str, out: &mut BTreeMap<String, String>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
            if path.is_dir() {
                walk(&path, &format!("{prefix}{stem}::"), out);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let name = if stem == "mod" {
                    prefix.trim_end_matches("::").to_owned()
                } else {
                    format!("{prefix}{stem}")
                };
                let code: String = std::fs::read_to_string(&path)
                    .unwrap()
                    .lines()
                    .filter(|l| !l.trim_start().starts_with("//"))
                    .collect::<Vec<_>>()
                    .join("\n");
                out.insert(name, code);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(&common::repo().join("src"), "", &mut out);
    out.remove("lib");
    out.remove("main");
    out
}

/// The module paths `code` names after `prefix` (`crate::`, `super::`), with a `{a, b::X}`
/// group opened: `a::b::C` → `[a, b]`; `x::{y, z::W}` → `[x, y]`, `[x, z]`.
fn paths_after(code: &str, prefix: &str) -> Vec<Vec<String>> {
    /// Lower-case segments `a::b::` from the start of `s`, and the rest after them.
    fn segments(s: &str) -> (Vec<String>, &str) {
        let mut out = vec![];
        let mut rest = s;
        loop {
            let len = rest
                .find(|c: char| !(c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_'))
                .unwrap_or(rest.len());
            if len == 0 {
                return (out, rest);
            }
            out.push(rest[..len].to_owned());
            match rest[len..].strip_prefix("::") {
                Some(r) => rest = r,
                None => return (out, &rest[len..]),
            }
        }
    }
    let mut out = vec![];
    for (i, _) in code.match_indices(prefix) {
        let (head, rest) = segments(&code[i + prefix.len()..]);
        match rest.strip_prefix('{') {
            Some(group) => {
                let group = group.split('}').next().unwrap_or("");
                for item in group.split(',') {
                    let (tail, _) = segments(item.trim());
                    out.push(head.iter().cloned().chain(tail).collect());
                }
            }
            None if !head.is_empty() => out.push(head),
            None => {}
        }
    }
    out
}

/// The modules a file uses: the longest known module prefix of each path it names.
fn edges(modules: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<String>> {
    let mut out = BTreeMap::new();
    for (name, code) in modules {
        let parent = name.rsplit_once("::").map_or("", |(p, _)| p);
        let mut deps = BTreeSet::new();
        let mut add = |segments: &[String]| {
            for k in (1..=segments.len()).rev() {
                let m = segments[..k].join("::");
                if modules.contains_key(&m) {
                    if &m != name {
                        deps.insert(m);
                    }
                    return;
                }
            }
        };
        for p in paths_after(code, "crate::") {
            add(&p);
        }
        for p in paths_after(code, "super::") {
            let mut full: Vec<String> = parent.split("::").map(str::to_owned).collect();
            full.retain(|s| !s.is_empty());
            full.extend(p);
            add(&full);
        }
        out.insert(name.clone(), deps);
    }
    out
}

#[test]
fn every_module_uses_only_lower_layers() {
    let modules = modules();
    let mut wrong = vec![];
    for (from, deps) in edges(&modules) {
        let top = from.split("::").next().unwrap();
        let Some(l_from) = layer_of(top) else {
            panic!("module {from} is in no layer: add {top} to LAYERS (and docs/architecture.md)");
        };
        for to in deps {
            let top_to = to.split("::").next().unwrap();
            if top_to == top {
                continue;
            }
            let l_to = layer_of(top_to).unwrap_or(usize::MAX);
            if l_to >= l_from {
                wrong.push(format!("{from} → {to} (layer {l_from} → {l_to})"));
            }
        }
    }
    println!("{} modules checked", modules.len());
    assert!(
        wrong.is_empty(),
        "edges that do not point down:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn no_file_imports_itself_back() {
    let graph = edges(&modules());
    // Depth-first search for a back edge; report every cycle found.
    fn visit(
        u: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
        cycles: &mut Vec<String>,
    ) {
        state.insert(u.to_owned(), 1);
        stack.push(u.to_owned());
        for v in graph.get(u).into_iter().flatten() {
            match state.get(v.as_str()) {
                Some(1) => {
                    let at = stack.iter().position(|s| s == v).unwrap();
                    cycles.push(format!("{} → {v}", stack[at..].join(" → ")));
                }
                None => visit(v, graph, state, stack, cycles),
                _ => {}
            }
        }
        stack.pop();
        state.insert(u.to_owned(), 2);
    }
    let (mut state, mut stack, mut cycles) = (BTreeMap::new(), vec![], vec![]);
    for u in graph.keys() {
        if !state.contains_key(u) {
            visit(u, &graph, &mut state, &mut stack, &mut cycles);
        }
    }
    println!(
        "{} files, {} edges",
        graph.len(),
        graph.values().map(|d| d.len()).sum::<usize>()
    );
    assert!(cycles.is_empty(), "import circles:\n{}", cycles.join("\n"));
}

/// The checker sees what it should: a known downward edge, a `{…}` group and a `super::` path.
#[test]
fn the_layer_checker_reads_paths_and_groups() {
    let graph = edges(&modules());
    assert!(graph["world"].contains("team"), "{:?}", graph["world"]);
    assert!(graph["control::robot_agent"].contains("control::adaptive"));
    assert!(graph["setup"].contains("world"));
    assert!(!graph["control::lqt"].contains("control::shared_control"));
}
