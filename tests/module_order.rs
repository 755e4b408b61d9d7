//! The library's modules import one way (`docs/architecture.md`): each module of
//! `src/` uses only modules above it in [`ORDER`]. Fails naming the file and the import that
//! goes upwards, or a module missing from the order.

use std::path::{Path, PathBuf};

/// Lowest first: a module may use the ones before it, never one after it.
const ORDER: &[&str] = &[
    "machine",
    "model",
    "engine",
    "stimulus",
    "measurement",
    "analysis",
    "report",
    "lm",
    "small_signal",
    "compare",
    "synthetic",
    "fit",
    "diagnose",
    "live",
    "cli",
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level module a file of `src/` belongs to (`src/fit/objective.rs` → `fit`).
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    Some(first.trim_end_matches(".rs").to_string())
}

/// The crate-level modules a source text names as `crate::m` (the binary's files name the
/// library as `voicecoil::m`).
fn used_modules(text: &str) -> Vec<String> {
    let mut used = Vec::new();
    for prefix in ["crate::", "voicecoil::"] {
        for (at, _) in text.match_indices(prefix) {
            let rest = &text[at + prefix.len()..];
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                used.push(name);
            }
        }
    }
    used
}

#[test]
fn every_module_imports_only_the_modules_below_it() {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let rank = |m: &str| ORDER.iter().position(|o| *o == m);
    let mut upward = Vec::new();
    let mut unknown = Vec::new();
    for file in &files {
        let Some(module) = module_of(&src, file) else {
            continue;
        };
        if module == "lib" || module == "main" {
            continue;
        }
        let Some(own) = rank(&module) else {
            unknown.push(module);
            continue;
        };
        let text = std::fs::read_to_string(file).unwrap();
        for used in used_modules(&text) {
            if let Some(r) = rank(&used) {
                if r > own {
                    upward.push(format!(
                        "{}: {module} uses {used}",
                        file.strip_prefix(&src).unwrap().display()
                    ));
                }
            }
        }
    }
    unknown.sort();
    unknown.dedup();
    assert!(
        unknown.is_empty(),
        "modules missing from ORDER (and from architecture.md): {unknown:?}"
    );
    assert!(
        upward.is_empty(),
        "imports against the module order:\n{}",
        upward.join("\n")
    );
}

#[test]
fn the_check_sees_an_upward_import() {
    // The scanner itself: a text naming a higher module is found.
    assert_eq!(
        used_modules("use crate::fit::lm;\nlet x = voicecoil::diagnose::run();"),
        vec!["fit".to_string(), "diagnose".to_string()]
    );
}
