//! The layering of `src/lib.rs`'s overview is the layering of the code: every module path in
//! a library file (`crate::`, `super::`, `self::` or a bare child's) names a module of the
//! same or an earlier entry of the numbered list (entries may name sub-modules:
//! `jobs::scan`), and no file imports (directly or through others, parent and child
//! included, the crate root too) a file that imports it back. The
//! command line (`main.rs`, `cli/`, `commands/`) sits on top and is left out; so are tests.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const SRC: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/src");

/// Library source files by module path (`engine::cpu`), skipping the binary's modules.
fn library_files() -> BTreeMap<String, String> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(Path::new(SRC), &mut files);
    let mut out = BTreeMap::new();
    for p in files {
        let rel = p.strip_prefix(SRC).unwrap().with_extension("");
        let mut parts: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into()).collect();
        if parts.last().is_some_and(|l| l == "mod") {
            parts.pop();
        }
        if matches!(parts[0].as_str(), "main" | "cli" | "commands") {
            continue;
        }
        let module = if parts == ["lib"] {
            "crate".to_string()
        } else {
            parts.join("::")
        };
        out.insert(module, std::fs::read_to_string(&p).unwrap());
    }
    out
}

/// The code of a file without comments and without its `#[cfg(test)]` module.
fn code(text: &str) -> String {
    let text = match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => &text[..i],
        None => text,
    };
    text.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The modules a file refers to: `crate::a::b::Item` resolves to the longest module path
/// that exists (`a::b`, else `a`); `super::x` likewise from the parent; a bare `child::x` or
/// `self::child::x` (a path starting at one of the file's own child modules, as a
/// re-export does) from the file's own module. `mod child;` declares, it does not refer.
fn references(module: &str, text: &str, modules: &BTreeSet<String>) -> BTreeSet<String> {
    let resolve = |path: Vec<&str>| -> Option<String> {
        (1..=path.len())
            .rev()
            .map(|n| path[..n].join("::"))
            .find(|m| modules.contains(m) && m != "crate")
    };
    let own: Vec<&str> = match module {
        "crate" => Vec::new(),
        m => m.split("::").collect(),
    };
    let mut out = BTreeSet::new();
    let code = code(text);
    let ident = |c: char| c.is_alphanumeric() || c == '_' || c == ':';
    // Every maximal run of path characters is one path (`a::b::C`), none preceded by another.
    let tokens = code.split(|c: char| !ident(c)).filter(|t| t.contains("::"));
    for token in tokens {
        let segs: Vec<&str> = token.split("::").collect();
        let (base, rest): (Vec<&str>, &[&str]) = match segs[0] {
            "crate" => (Vec::new(), &segs[1..]),
            "super" => (parent(module), &segs[1..]),
            "self" => (own.clone(), &segs[1..]),
            first if modules.contains(&child(module, first)) => (own.clone(), &segs[..]),
            _ => continue,
        };
        let mut path = base;
        path.extend(rest.iter().filter(|s| !s.is_empty()));
        if let Some(m) = resolve(path) {
            if m != module {
                out.insert(m);
            }
        }
    }
    out
}

/// The module path of `module`'s child `name`.
fn child(module: &str, name: &str) -> String {
    match module {
        "crate" => name.to_string(),
        m => format!("{m}::{name}"),
    }
}

fn parent(module: &str) -> Vec<&str> {
    let mut p: Vec<&str> = module.split("::").collect();
    p.pop();
    p
}

/// Stage of each module `lib.rs`'s numbered overview names (`plan`, `jobs::scan`).
fn stages(lib: &str) -> BTreeMap<String, usize> {
    let mut out = BTreeMap::new();
    let mut stage = None;
    for line in lib.lines().take_while(|l| l.starts_with("//!")) {
        let l = line.trim_start_matches("//!").trim();
        let number = l
            .split_once(". ")
            .and_then(|(n, _)| n.parse::<usize>().ok());
        if let Some(n) = number {
            stage = Some(n);
        } else if l.is_empty() {
            stage = None;
        }
        let Some(n) = stage else { continue };
        let mut rest = l;
        while let Some(i) = rest.find("[`") {
            rest = &rest[i + 2..];
            let name: String = rest.chars().take_while(|c| *c != '`').collect();
            out.entry(name).or_insert(n);
        }
    }
    out
}

/// The overview entry a module falls under: the longest listed module path that is it or
/// one of its ancestors.
fn entry_of<'a>(module: &str, stage: &'a BTreeMap<String, usize>) -> Option<(&'a str, usize)> {
    let parts: Vec<&str> = module.split("::").collect();
    (1..=parts.len()).rev().find_map(|n| {
        stage
            .get_key_value(&parts[..n].join("::"))
            .map(|(k, v)| (k.as_str(), *v))
    })
}

#[test]
fn imports_follow_the_stages_of_the_overview() {
    let files = library_files();
    let modules: BTreeSet<String> = files.keys().cloned().collect();
    let stage = stages(&files["crate"]);
    let mut bad = Vec::new();
    for (m, text) in &files {
        if m == "crate" {
            continue;
        }
        let Some((entry, own)) = entry_of(m, &stage) else {
            bad.push(format!("module {m} is not in lib.rs's numbered overview"));
            continue;
        };
        for r in references(m, text, &modules) {
            match entry_of(&r, &stage) {
                Some((e, _)) if e == entry => {}
                // A parent holds its children's declarations: `jobs` is listed before them.
                Some((_, s)) if s <= own || r.starts_with(&format!("{m}::")) => {}
                s => bad.push(format!("{m} (stage {own}) uses {r} ({s:?})")),
            }
        }
    }
    assert!(bad.is_empty(), "layering violations:\n{}", bad.join("\n"));
    assert!(stage.len() >= 25, "overview lists only {stage:?}");
}

#[test]
fn no_file_imports_one_that_imports_it_back() {
    let files = library_files();
    let modules: BTreeSet<String> = files.keys().cloned().collect();
    let graph: BTreeMap<String, BTreeSet<String>> = files
        .iter()
        .map(|(m, t)| (m.clone(), references(m, t, &modules)))
        .collect();
    // Depth-first search for a cycle, printing it.
    fn visit(
        m: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == m) {
            let mut cycle = path[i..].to_vec();
            cycle.push(m.to_string());
            return Some(cycle);
        }
        if done.contains(m) {
            return None;
        }
        path.push(m.to_string());
        for r in g.get(m).into_iter().flatten() {
            if let Some(c) = visit(r, g, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(m.to_string());
        None
    }
    let mut done = BTreeSet::new();
    for m in graph.keys() {
        if let Some(c) = visit(m, &graph, &mut Vec::new(), &mut done) {
            panic!("import cycle: {}", c.join(" -> "));
        }
    }
    // The check sees the edges it should (a broken parser would pass vacuously).
    assert!(graph["engine::cpu"].contains("engine::simd"), "{graph:?}");
    assert!(
        graph["jobs::scan"].contains("jobs::checkpoint"),
        "{graph:?}"
    );
    // ... and the edges of a parent to its children and back (a re-export, `super::`).
    assert!(graph["engine"].contains("engine::run"), "{graph:?}");
    assert!(graph["plan"].contains("plan::layout"), "{graph:?}");
    assert!(graph["engine::gpu::queue"].contains("engine"), "{graph:?}");
}
