//! The crate's modules depend on each other one way: from the driver
//! (`simulation`) down to the maths, with no cycle. Each module's
//! `crate::X` references (in `use` lines and paths, comments and unit
//! tests left out) are the edges of the graph checked here.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Module name → source text (a file `src/a.rs` or `src/a/…` is module `a`).
fn sources(src: &Path) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut stack = vec![src.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).expect("the source folder reads") {
            let path = entry.expect("an entry").path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let rel = path.strip_prefix(src).expect("under src");
            let first = rel.components().next().expect("a component").as_os_str().to_string_lossy();
            let module = first.trim_end_matches(".rs").to_string();
            // The crate root and the prelude re-export everything.
            if module == "lib" || module == "prelude" {
                continue;
            }
            out.push((module, std::fs::read_to_string(&path).expect("a source file reads")));
        }
    }
    out
}

/// The modules `text` names as `crate::X`, outside comments and unit tests.
fn references(text: &str) -> BTreeSet<String> {
    let code = match text.find("#[cfg(test)]\nmod tests") {
        Some(k) => &text[..k],
        None => text,
    };
    let mut out = BTreeSet::new();
    let ident = |s: &str| s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect::<String>();
    for line in code.lines() {
        let line = line.split("//").next().unwrap_or("");
        let mut rest = line;
        while let Some(k) = rest.find("crate::") {
            rest = &rest[k + "crate::".len()..];
            if let Some(group) = rest.strip_prefix('{') {
                // `crate::{a, b::c}`: the first identifier of each item.
                let inner = group.split('}').next().unwrap_or("");
                out.extend(inner.split(',').map(|item| ident(item.trim())).filter(|m| !m.is_empty()));
            } else {
                out.insert(ident(rest));
            }
        }
    }
    out
}

/// The module graph of `files` (edges between distinct known modules).
fn graph(files: &[(String, String)]) -> BTreeMap<String, BTreeSet<String>> {
    let known: BTreeSet<&String> = files.iter().map(|(m, _)| m).collect();
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (module, text) in files {
        let deps = g.entry(module.clone()).or_default();
        deps.extend(references(text).into_iter().filter(|d| d != module && known.contains(d)));
    }
    g
}

/// A cycle of the graph, as the modules along it, if there is one.
fn find_cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    // 0: not seen, 1: on the current path, 2: done.
    fn visit(
        m: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(m.to_string(), 1);
        path.push(m.to_string());
        for d in g.get(m).into_iter().flatten() {
            match state.get(d.as_str()).copied().unwrap_or(0) {
                1 => {
                    let start = path.iter().position(|p| p == d).expect("on the path");
                    let mut cycle = path[start..].to_vec();
                    cycle.push(d.clone());
                    return Some(cycle);
                }
                0 => {
                    if let Some(c) = visit(d, g, state, path) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        path.pop();
        state.insert(m.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for m in g.keys() {
        if state.get(m).copied().unwrap_or(0) == 0
            && let Some(c) = visit(m, g, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

#[test]
fn the_detector_finds_a_cycle_and_ignores_comments_and_tests() {
    let file = |m: &str, text: &str| (m.to_string(), text.to_string());
    let cyclic = [
        file("a", "use crate::b::X;\n"),
        file("b", "use crate::{math::Vector, c};\n"),
        file("c", "fn f() { crate::a::g() }\n"),
        file("math", ""),
    ];
    let cycle = find_cycle(&graph(&cyclic)).expect("a → b → c → a");
    assert_eq!(cycle.first(), cycle.last());
    assert_eq!(cycle.len(), 4, "{cycle:?}");
    let acyclic = [
        file("a", "use crate::b::X;\n"),
        file("b", "//! See [`crate::a`].\nuse crate::math::Vector;\n#[cfg(test)]\nmod tests {\n    use crate::a;\n}\n"),
        file("math", ""),
    ];
    assert_eq!(find_cycle(&graph(&acyclic)), None);
}

#[test]
fn the_module_graph_has_no_cycle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let g = graph(&sources(&src));
    assert!(g.len() > 20, "the modules were found: {:?}", g.keys());
    if let Some(cycle) = find_cycle(&g) {
        panic!("modules import each other in a cycle: {}", cycle.join(" → "));
    }
    assert!(g["simulation"].contains("model"), "references were found: {g:?}");
    // Neither the communication model nor the events know the model.
    for low in ["comm", "events", "neighbors"] {
        assert!(!g[low].contains("model"), "{low} imports model: {:?}", g[low]);
    }
}
