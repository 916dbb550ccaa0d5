//! The layering of the code, checked from the `crate::` paths in every source file:
//! - in `shared` and `controller-svc`, a layer imports only from the layers below it (each crate's
//!   `src/lib.rs` lists them);
//! - in every crate, no two modules import each other, nor does any longer cycle exist.
//!
//! A module is a file: `config/mod.rs` is `config`, `config/check.rs` is `config::check`. A path
//! `crate::a::b::Item` names the longest module prefix it has (`a::b` when that is a module).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// `shared`'s layers, bottom first.
const LAYERS: &[&str] = &["platform", "model", "emulation|monitor", "config", "ipc", "drive", "service"];

/// `controller-svc`'s layers, bottom first: the mathematics, the records of a cycle, the running
/// service, the runs and their reports, the studies of many runs.
const CONTROLLER_LAYERS: &[&str] = &["control", "recording", "service", "run", "sweep"];

fn rank_in(layers: &[&str], module: &str) -> Option<usize> {
    let top = module.split("::").next().unwrap();
    if top == "test_support" {
        return Some(0);
    }
    layers.iter().position(|l| l.split('|').any(|n| n == top))
}

fn rank(module: &str) -> Option<usize> {
    rank_in(LAYERS, module)
}

/// Each import of `g` that reaches a layer above its own, as `from → to`.
fn upward_imports(layers: &[&str], g: &BTreeMap<String, BTreeSet<String>>) -> Vec<String> {
    let mut upward = Vec::new();
    for (m, deps) in g {
        let r =
            rank_in(layers, m).unwrap_or_else(|| panic!("{m} is in no layer; add its folder to the table"));
        for d in deps {
            if rank_in(layers, d).unwrap() > r {
                upward.push(format!("{m} → {d}"));
            }
        }
    }
    upward
}

/// The module a file is (relative to the crate's `src`); `None` for a crate root or a binary's
/// separate tree.
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let parts: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into_owned()).collect();
    let parts: Vec<&str> = parts.iter().map(String::as_str).filter(|p| *p != "mod").collect();
    match parts.as_slice() {
        [] | ["lib"] | ["main"] => None,
        ["bin", ..] => None,
        _ => Some(parts.join("::")),
    }
}

/// Module → the modules its `crate::` paths name (itself left out).
fn graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let files = ftc_tests::rust_sources(src, &[]);
    let modules: BTreeMap<String, PathBuf> =
        files.iter().filter_map(|f| Some((module_of(src, f)?, f.clone()))).collect();
    let mut g = BTreeMap::new();
    for (m, f) in &modules {
        let text = std::fs::read_to_string(f).unwrap();
        // Code only: a test module at the bottom of a file may reach anything.
        let code = text.split("#[cfg(test)]").next().unwrap();
        let mut deps = BTreeSet::new();
        for (i, _) in code.match_indices("crate::") {
            let rest = &code[i + "crate::".len()..];
            let path: String =
                rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':').collect();
            let segments: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
            let found = (1..=segments.len())
                .rev()
                .map(|n| segments[..n].join("::"))
                .find(|p| modules.contains_key(p));
            if let Some(dep) = found.filter(|d| d != m) {
                deps.insert(dep);
            }
        }
        g.insert(m.clone(), deps);
    }
    g
}

/// A cycle in the graph, if any (as the modules along it).
fn cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        m: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(m.to_owned(), 1);
        path.push(m.to_owned());
        for d in g.get(m).into_iter().flatten() {
            match state.get(d.as_str()).copied().unwrap_or(0) {
                1 => {
                    let start = path.iter().position(|p| p == d).unwrap();
                    let mut c = path[start..].to_vec();
                    c.push(d.clone());
                    return Some(c);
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
        state.insert(m.to_owned(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for m in g.keys() {
        if state.get(m.as_str()).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(m, g, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn shared_imports_only_downwards() {
    let g = graph(&ftc_tests::root().join("shared/src"));
    assert!(g.len() > 15, "the modules of shared: {:?}", g.keys());
    let upward = upward_imports(LAYERS, &g);
    assert!(upward.is_empty(), "imports from a layer above: {upward:?}");
    let folders: BTreeSet<&str> = g.keys().map(|m| m.split("::").next().unwrap()).collect();
    assert!(folders.len() >= 4, "layer folders: {folders:?}");
}

#[test]
fn controller_svc_imports_only_downwards() {
    let src = ftc_tests::root().join("controller-svc/src");
    let g = graph(&src);
    assert!(g.len() > 25, "the modules of controller-svc: {:?}", g.keys());
    let upward = upward_imports(CONTROLLER_LAYERS, &g);
    assert!(upward.is_empty(), "imports from a layer above: {upward:?}");
    // Every layer is a folder of `.rs` files, and nothing sits beside them but the crate roots.
    for layer in CONTROLLER_LAYERS {
        let dir = src.join(layer);
        assert!(dir.join("mod.rs").is_file(), "{layer}/ is a module folder");
        assert!(
            g.keys().filter(|m| m.starts_with(&format!("{layer}::"))).count() >= 2,
            "{layer}/ holds modules"
        );
    }
    let loose: Vec<&String> =
        g.keys().filter(|m| !m.contains("::") && rank_in(CONTROLLER_LAYERS, m).is_none()).collect();
    assert!(loose.is_empty(), "modules outside the layers: {loose:?}");
}

#[test]
fn no_crate_has_a_module_cycle() {
    for krate in ["shared", "controller-svc", "ftcctl", "hw-bridge", "plant-sim", "gateway", "foxglove-view"]
    {
        let g = graph(&ftc_tests::root().join(krate).join("src"));
        assert!(!g.is_empty(), "{krate} has modules");
        if let Some(c) = cycle(&g) {
            panic!("{krate}: modules import each other: {}", c.join(" → "));
        }
    }
}

#[test]
fn the_check_finds_a_cycle_and_an_upward_import() {
    // The checker itself, on a made-up graph: it must not pass everything.
    let mut g = BTreeMap::new();
    g.insert("a".to_owned(), BTreeSet::from(["b".to_owned()]));
    g.insert("b".to_owned(), BTreeSet::from(["c".to_owned()]));
    g.insert("c".to_owned(), BTreeSet::from(["a".to_owned()]));
    assert_eq!(cycle(&g).unwrap(), ["a", "b", "c", "a"]);
    g.insert("c".to_owned(), BTreeSet::new());
    assert_eq!(cycle(&g), None);
    assert!(rank("service::process").unwrap() > rank("ipc::stream").unwrap());
    assert_eq!(rank("emulation::plant"), rank("monitor::stats"));
    // An upward import in controller-svc's table: the law reaching for the service.
    g.insert("control::law".to_owned(), BTreeSet::from(["service::telemetry".to_owned()]));
    g.insert("service::telemetry".to_owned(), BTreeSet::from(["control::law".to_owned()]));
    g.remove("a");
    g.remove("b");
    g.remove("c");
    assert_eq!(upward_imports(CONTROLLER_LAYERS, &g), ["control::law → service::telemetry"]);
}
