//! The crate's layering, checked on its sources: every module uses only modules of its own layer or
//! of the layers below (model < physics < control < sim < policies < env < studies; `error` below
//! all), the modules of a layer use each other without a cycle, and so do the files of a module
//! split into a directory (`policies/nmpc/`, `sim/single_support/`).

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::Path;

const LAYERS: [&str; 8] = ["error", "model", "physics", "control", "sim", "policies", "env", "studies"];

/// `(layer, module)` of every `crate::layer::module` path in the code of `text`: comments and the
/// unit tests (`#[cfg(test)]` on, which may use the whole crate) left out.
fn references(text: &str) -> BTreeSet<(String, String)> {
    let mut out = BTreeSet::new();
    let code_part = text.split("#[cfg(test)]").next().unwrap_or("");
    for line in code_part.lines() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + "crate::".len()..];
            let path: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':').collect();
            let mut parts = path.split("::").filter(|p| !p.is_empty());
            if let Some(layer) = parts.next() {
                out.insert((layer.to_string(), parts.next().unwrap_or("").to_string()));
            }
        }
    }
    out
}

/// The sibling files `super::name` refers to in the code of `text` (comments and unit tests left out).
fn sibling_references(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let code_part = text.split("#[cfg(test)]").next().unwrap_or("");
    for line in code_part.lines() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("super::") {
            rest = &rest[i + "super::".len()..];
            let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            if name.chars().next().is_some_and(|c| c.is_lowercase()) {
                out.insert(name);
            }
        }
    }
    out
}

/// Every source file as `(layer, module, text)`; a layer's `mod.rs` is module `""`, and every file
/// of a module split into a directory is that module.
fn sources() -> Vec<(String, String, String)> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = vec![("error".to_string(), String::new(), fs::read_to_string(src.join("error.rs")).unwrap())];
    for layer in &LAYERS[1..] {
        for entry in fs::read_dir(src.join(layer)).unwrap() {
            let path = entry.unwrap().path();
            let stem = path.file_stem().unwrap().to_string_lossy().to_string();
            if path.is_dir() {
                for (_, text) in split_module(&path) {
                    files.push((layer.to_string(), stem.clone(), text));
                }
                continue;
            }
            let module = if stem == "mod" { String::new() } else { stem };
            files.push((layer.to_string(), module, fs::read_to_string(&path).unwrap()));
        }
    }
    files
}

/// The files of a module split into the directory `dir`, as `(file stem, text)`, without its unit
/// tests (`tests.rs`, which may use the whole crate).
fn split_module(dir: &Path) -> Vec<(String, String)> {
    let mut files = Vec::new();
    for entry in fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        assert!(path.extension().is_some_and(|e| e == "rs"), "{}: one level of files only", path.display());
        if path.file_stem().is_some_and(|s| s == "tests") {
            continue;
        }
        files.push((path.file_stem().unwrap().to_string_lossy().to_string(), fs::read_to_string(&path).unwrap()));
    }
    files
}

/// Repeatedly removes the nodes that use no remaining node; what is left is in a cycle.
fn nodes_in_cycles<K: Ord + Clone>(mut graph: BTreeMap<K, BTreeSet<K>>) -> Vec<K> {
    loop {
        let leaves: Vec<K> = graph.iter().filter(|(_, uses)| uses.iter().all(|m| !graph.contains_key(m))).map(|(k, _)| k.clone()).collect();
        if leaves.is_empty() {
            return graph.into_keys().collect();
        }
        for k in leaves {
            graph.remove(&k);
        }
    }
}

#[test]
fn modules_use_only_their_layer_and_the_layers_below() {
    let rank = |layer: &str| LAYERS.iter().position(|l| *l == layer);
    let files = sources();
    assert!(files.len() > 30, "the sources were found ({} files)", files.len());
    let mut within: BTreeMap<(String, String), BTreeSet<String>> = BTreeMap::new();
    for (layer, module, text) in &files {
        let own = rank(layer).unwrap();
        for (used, used_module) in references(text) {
            let r = rank(&used).unwrap_or_else(|| panic!("{layer}/{module}: crate::{used} is not a layer"));
            assert!(r <= own, "{layer}/{module} uses crate::{used}::{used_module}, a layer above it");
            if r == own && !used_module.is_empty() && used_module != *module && !module.is_empty() {
                within.entry((layer.clone(), module.clone())).or_default().insert(used_module);
            }
        }
    }
    // No cycle among a layer's modules.
    let mut graph: BTreeMap<(String, String), BTreeSet<(String, String)>> = BTreeMap::new();
    for (layer, module, _) in &files {
        graph.entry((layer.clone(), module.clone())).or_default();
    }
    for ((layer, module), uses) in within {
        graph.entry((layer.clone(), module)).or_default().extend(uses.into_iter().map(|m| (layer.clone(), m)));
    }
    let cycle = nodes_in_cycles(graph);
    assert!(cycle.is_empty(), "modules in a cycle: {cycle:?}");
}

#[test]
fn the_files_of_a_split_module_use_each_other_without_a_cycle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut split = 0;
    for layer in &LAYERS[1..] {
        for entry in fs::read_dir(src.join(layer)).unwrap() {
            let dir = entry.unwrap().path();
            if !dir.is_dir() {
                continue;
            }
            split += 1;
            // `mod.rs` declares and re-exports the files; the files use each other through `super::`.
            let files: BTreeMap<String, String> = split_module(&dir).into_iter().filter(|(stem, _)| stem != "mod").collect();
            let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
            for (stem, text) in &files {
                let uses = sibling_references(text);
                for used in &uses {
                    assert!(files.contains_key(used), "{}/{stem} uses super::{used}, not a file of the module", dir.display());
                }
                graph.insert(stem.clone(), uses.into_iter().filter(|u| u != stem).collect());
            }
            let cycle = nodes_in_cycles(graph);
            assert!(cycle.is_empty(), "{}: files in a cycle: {cycle:?}", dir.display());
        }
    }
    assert!(split >= 2, "the split modules were found ({split})");
}

/// The checker sees a violation and a cycle when there is one.
#[test]
fn the_checker_can_fail() {
    let refs =
        references("use crate::sim::window::ds_interval; // crate::env::Env in a comment\nlet x = crate::model::Gait::default_gait();");
    assert!(refs.contains(&("sim".into(), "window".into())) && refs.contains(&("model".into(), "Gait".into())));
    assert!(!refs.iter().any(|(l, _)| l == "env"), "comments are not code");
    assert!(references("#[cfg(test)]\nuse crate::env::Env;").is_empty(), "unit tests are not checked");
    let siblings = sibling_references("use super::prediction::{reduced, Vector6}; // super::qp\nuse super::NmpcVariant;");
    assert_eq!(siblings, BTreeSet::from(["prediction".to_string()]), "files, not re-exported types or comments");
    let cyclic = BTreeMap::from([(1, BTreeSet::from([2])), (2, BTreeSet::from([1])), (3, BTreeSet::new())]);
    assert_eq!(nodes_in_cycles(cyclic), vec![1, 2]);
}

/// Lines of `text` before its unit tests (the first `#[cfg(test)]`), the part a reader reads.
fn lines_before_tests(text: &str) -> usize {
    text.lines().take_while(|line| line.trim() != "#[cfg(test)]").count()
}

/// No source file of the crate holds more than 800 lines of code and docs (unit tests excluded):
/// a larger one is split by concern, as `policies/nmpc/` is.
#[test]
fn every_source_file_stays_under_800_lines_without_its_tests() {
    fn walk(dir: &Path, out: &mut Vec<(String, usize)>) {
        for entry in fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push((path.display().to_string(), lines_before_tests(&fs::read_to_string(&path).unwrap())));
            }
        }
    }
    let mut files = Vec::new();
    walk(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"), &mut files);
    assert!(files.len() > 40, "the sources were found ({})", files.len());
    let long: Vec<_> = files.iter().filter(|(_, n)| *n > 800).collect();
    assert!(long.is_empty(), "over 800 lines: {long:?}");
    assert_eq!(lines_before_tests("a\nb\n#[cfg(test)]\nmod tests {}\n"), 2, "the counter stops at the tests");
}
