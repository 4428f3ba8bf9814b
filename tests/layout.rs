//! The crate's dependency rules (README "Layout"), checked on the source text: layers import
//! only downward; `clap`, `indicatif` and printing only in the command line; a command's
//! file imports no other command; no public function returns `Result<_, String>`.

use std::path::{Path, PathBuf};

/// Top-level library modules and their layer: a module may use only modules of a lower
/// layer. `fmt` (number formatting, no imports) is below all, so that messages of every
/// layer can echo numbers through it.
const LAYERS: &[(&str, u8)] = &[
    ("fmt", 0),
    ("error", 1),
    ("linear", 1),
    ("output", 2),
    ("problem", 2),
    ("sim", 3),
    ("metrics", 4),
    ("heuristic", 4),
    ("estimate", 5),
    ("optimize", 5),
    ("sweep", 5),
    ("tune", 6),
    ("reproduce", 6),
    ("batch", 7),
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The file's code without comment lines (doc examples are allowed to print).
fn code(p: &Path) -> String {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// (top-level module, file, code) of every library file.
fn library() -> Vec<(String, PathBuf, String)> {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    files
        .into_iter()
        .filter_map(|p| {
            let rel = p.strip_prefix(src()).unwrap().to_string_lossy().to_string();
            let top = rel
                .split('/')
                .next()
                .unwrap()
                .trim_end_matches(".rs")
                .to_string();
            (top != "cli" && top != "main" && top != "lib").then(|| {
                let c = code(&p);
                (top, p, c)
            })
        })
        .collect()
}

#[test]
fn library_modules_import_only_lower_layers() {
    let layer = |m: &str| LAYERS.iter().find(|l| l.0 == m).map(|l| l.1);
    let mut bad = Vec::new();
    for (top, p, c) in library() {
        let own = layer(&top).unwrap_or_else(|| panic!("{top} is not in LAYERS"));
        for (name, l) in LAYERS {
            if *name != top && c.contains(&format!("crate::{name}::")) && *l >= own {
                bad.push(format!(
                    "{} uses crate::{name} (layer {l} >= {own})",
                    p.display()
                ));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn argument_parsing_progress_bars_and_printing_only_in_the_command_line() {
    let mut bad = Vec::new();
    for (_, p, c) in library() {
        for w in [
            "clap::",
            "indicatif::",
            "println!",
            "eprintln!",
            "print!(",
            "eprint!(",
        ] {
            if c.contains(w) {
                bad.push(format!("{}: {w}", p.display()));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn a_command_imports_no_other_command() {
    let mut bad = Vec::new();
    for e in std::fs::read_dir(src().join("cli")).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if name == "mod.rs" || name == "common.rs" {
            continue;
        }
        for (i, l) in code(&p).lines().enumerate() {
            let mut rest = l;
            while let Some(k) = rest.find("super::") {
                rest = &rest[k + 7..];
                if !rest.starts_with("common") {
                    bad.push(format!("{name}:{}: {}", i + 1, l.trim()));
                }
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn no_public_function_returns_a_string_error() {
    let mut bad = Vec::new();
    for (_, p, c) in library() {
        // A public signature runs from `pub fn` to its body's `{`.
        let mut rest = c.as_str();
        while let Some(k) = rest.find("pub fn ") {
            rest = &rest[k..];
            let sig = &rest[..rest.find('{').unwrap_or(rest.len())];
            if sig.contains("String>") && sig.contains("Result<") {
                let ret = &sig[sig.find("->").unwrap_or(0)..];
                if ret.replace(' ', "").ends_with(",String>") {
                    bad.push(format!(
                        "{}: {}",
                        p.display(),
                        sig.split('(').next().unwrap()
                    ));
                }
            }
            rest = &rest[7..];
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}
