//! The architecture of `src/`, checked: each top-level module uses only the layers below it,
//! and no modules import each other in a cycle, at the top level or one level down
//! (docs/design.md). Imports are read from the source text (`crate::...` paths outside
//! comments and test modules).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Top-level modules by layer: a module may use only modules of lower layers.
const LAYERS: [(&str, u8); 8] = [
    ("physics", 0),
    ("measure", 1),
    ("theory", 1),
    ("md", 2),
    ("dsmc", 2),
    ("scenario", 2),
    ("io", 3),
    ("app", 4),
];

/// Items of the crate root every module may use.
const ROOT_ITEMS: [&str; 4] = ["Vec3", "min_num", "max_num", "prefetch"];

fn rust_files(dir: &Path, found: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("src/ is readable") {
        let path = entry.expect("a directory entry").path();
        if path.is_dir() {
            rust_files(&path, found);
        } else if path.extension().is_some_and(|e| e == "rs") {
            found.push(path);
        }
    }
}

/// The module path of a file under `src/` (`src/md/cells/transit.rs` -> `[md, cells, transit]`).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).expect("under src");
    let mut parts: Vec<String> = rel
        .with_extension("")
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod") {
        parts.pop();
    }
    parts
}

/// The text of a file without its comments and its inline test module.
fn code_of(text: &str) -> String {
    let end = text.find("#[cfg(test)]\nmod ").unwrap_or(text.len());
    text[..end]
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Every `crate::a::b` path in `code`, as its first `depth` segments.
fn imports(code: &str, depth: usize) -> BTreeSet<Vec<String>> {
    let mut found = BTreeSet::new();
    for (i, _) in code.match_indices("crate::") {
        let rest = &code[i + "crate::".len()..];
        let mut segments = Vec::new();
        let mut s = rest;
        while segments.len() < depth {
            let len = s
                .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                .unwrap_or(s.len());
            if len == 0 {
                break;
            }
            segments.push(s[..len].to_owned());
            if !s[len..].starts_with("::") {
                break;
            }
            s = &s[len + 2..];
        }
        if let Some(first) = segments.first()
            && !ROOT_ITEMS.contains(&first.as_str())
            && first.chars().next().is_some_and(|c| c.is_ascii_lowercase())
        {
            found.insert(segments);
        }
    }
    found
}

/// The import graph between modules `depth` segments deep (a module's imports of its own
/// ancestors or descendants are left out: they are one module's inside).
fn graph(depth: usize) -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for file in files {
        let module = module_of(&src, &file);
        if module.is_empty() || module[0] == "lib" || module[0] == "bin" {
            continue;
        }
        if module.iter().any(|m| m == "tests" || m.ends_with("_tests")) {
            continue;
        }
        let text = std::fs::read_to_string(&file).expect("a source file");
        let from = module[..module.len().min(depth)].join("::");
        for target in imports(&code_of(&text), depth) {
            let to = target.join("::");
            let related = to == from
                || to.starts_with(&format!("{from}::"))
                || from.starts_with(&format!("{to}::"));
            if !related {
                edges.entry(from.clone()).or_default().insert(to);
            }
        }
    }
    edges
}

/// A cycle in `edges`, if there is one, as the modules along it.
fn cycle(edges: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(k) = path.iter().position(|p| p == node) {
            let mut found = path[k..].to_vec();
            found.push(node.to_owned());
            return Some(found);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_owned());
        for next in edges.get(node).into_iter().flatten() {
            if let Some(c) = visit(next, edges, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(node.to_owned());
        None
    }
    let mut done = BTreeSet::new();
    edges
        .keys()
        .find_map(|node| visit(node, edges, &mut Vec::new(), &mut done))
}

fn layer(module: &str) -> u8 {
    LAYERS
        .iter()
        .find(|(name, _)| *name == module)
        .unwrap_or_else(|| panic!("top-level module {module} has no layer in tests/layers.rs"))
        .1
}

#[test]
fn every_top_level_module_uses_only_lower_layers() {
    let edges = graph(1);
    assert!(edges.len() >= 6, "the import graph was not read: {edges:?}");
    for (from, targets) in &edges {
        for to in targets {
            assert!(
                layer(to) < layer(from),
                "{from} (layer {}) uses {to} (layer {}); move what it needs down a layer",
                layer(from),
                layer(to)
            );
        }
    }
}

#[test]
fn no_modules_import_each_other_in_a_cycle() {
    for depth in [1, 2] {
        let edges = graph(depth);
        assert_eq!(cycle(&edges), None, "an import cycle {depth} level(s) deep");
    }
}

#[test]
fn the_checker_finds_a_cycle_and_an_upward_import() {
    let code =
        "use crate::md::cells::Grid;\n// use crate::app::run;\nfn f() { crate::io::log::x(); }";
    let found = imports(&code_of(code), 2);
    let want: BTreeSet<Vec<String>> = [vec!["md", "cells"], vec!["io", "log"]]
        .into_iter()
        .map(|v| v.into_iter().map(String::from).collect())
        .collect();
    assert_eq!(found, want);
    let mut edges = BTreeMap::new();
    edges.insert("a".to_owned(), BTreeSet::from(["b".to_owned()]));
    edges.insert("b".to_owned(), BTreeSet::from(["c".to_owned()]));
    assert_eq!(cycle(&edges), None);
    edges.insert("c".to_owned(), BTreeSet::from(["a".to_owned()]));
    assert_eq!(
        cycle(&edges),
        Some(vec!["a".into(), "b".into(), "c".into(), "a".into()])
    );
}
