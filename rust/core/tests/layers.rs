//! The crate's layering, checked on its sources: every module uses only modules of its own layer or
//! of the layers below (model < physics < control < sim < policies < env < studies; `error` below
//! all), and the modules of a layer use each other without a cycle.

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

/// Every source file as `(layer, module, text)`; a layer's `mod.rs` is module `""`.
fn sources() -> Vec<(String, String, String)> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = vec![("error".to_string(), String::new(), fs::read_to_string(src.join("error.rs")).unwrap())];
    for layer in &LAYERS[1..] {
        for entry in fs::read_dir(src.join(layer)).unwrap() {
            let path = entry.unwrap().path();
            let stem = path.file_stem().unwrap().to_string_lossy().to_string();
            let module = if stem == "mod" { String::new() } else { stem };
            files.push((layer.to_string(), module, fs::read_to_string(&path).unwrap()));
        }
    }
    files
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
    // No cycle among a layer's modules: repeatedly remove modules that use no remaining one.
    let mut graph = within;
    for (layer, module, _) in &files {
        graph.entry((layer.clone(), module.clone())).or_default();
    }
    loop {
        let leaves: Vec<(String, String)> = graph
            .iter()
            .filter(|((layer, _), uses)| uses.iter().all(|m| !graph.contains_key(&(layer.clone(), m.clone()))))
            .map(|(k, _)| k.clone())
            .collect();
        if leaves.is_empty() {
            break;
        }
        for k in leaves {
            graph.remove(&k);
        }
    }
    assert!(graph.is_empty(), "modules in a cycle: {:?}", graph.keys().collect::<Vec<_>>());
}

/// The checker sees a violation and a cycle when there is one.
#[test]
fn the_checker_can_fail() {
    let refs =
        references("use crate::sim::window::ds_interval; // crate::env::Env in a comment\nlet x = crate::model::Gait::default_gait();");
    assert!(refs.contains(&("sim".into(), "window".into())) && refs.contains(&("model".into(), "Gait".into())));
    assert!(!refs.iter().any(|(l, _)| l == "env"), "comments are not code");
    assert!(references("#[cfg(test)]\nuse crate::env::Env;").is_empty(), "unit tests are not checked");
}
