//! No import circles in any crate of the workspace: no two modules depend
//! on each other, directly or through others (docs/architecture.md).
//!
//! A module is a source file (`src/a/b.rs` or `src/a/b/mod.rs` is `a::b`);
//! it depends on every module its code names with a `crate::` path (in
//! `use` items and inline), and on the modules `super::` resolves to. A
//! module's own `#[cfg(test)]` tests and its submodules naming their
//! parent (`super::`) are not dependencies of the parent.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

const CRATES: [&str; 6] = [
    "dac-core", "dac-nn", "dac-env", "dac-run", "dac-cli", "dac-py",
];

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// `src/a/b.rs` -> ["a", "b"]; `src/a/mod.rs` -> ["a"]; `src/lib.rs` -> [].
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into()).collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts
}

/// The code of a file without its `#[cfg(test)]` module and comments.
fn code(text: &str) -> String {
    let text = match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => &text[..i],
        None => text,
    };
    text.lines()
        .map(|l| l.split("//").next().unwrap_or_default())
        .collect::<Vec<_>>()
        .join("\n")
}

/// Every path in `code` starting with `prefix` (`crate::`), as segments,
/// with `use` groups (`crate::a::{b, c::d}`) expanded one level.
fn paths(code: &str, prefix: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for (i, _) in code.match_indices(prefix) {
        if i > 0 && code[..i].ends_with(|c: char| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let rest = &code[i + prefix.len()..];
        let head: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
            .collect();
        let segs: Vec<String> = head
            .split("::")
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .collect();
        let after = &rest[head.len()..];
        if after.starts_with('{') {
            let group = &after[1..after.find('}').unwrap_or(after.len())];
            for item in group.split(',') {
                let mut s = segs.clone();
                s.extend(
                    item.trim()
                        .split("::")
                        .map(|x| x.trim().trim_start_matches('{').to_string())
                        .filter(|x| !x.is_empty() && x != "self"),
                );
                out.push(s);
            }
        } else {
            out.push(segs);
        }
    }
    out
}

/// The longest prefix of `path` that is a module of the crate.
fn resolve(modules: &BTreeSet<Vec<String>>, path: &[String]) -> Option<Vec<String>> {
    (1..=path.len())
        .rev()
        .map(|n| path[..n].to_vec())
        .find(|p| modules.contains(p))
}

/// Module dependency graph of one crate.
fn graph(src: &Path) -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let mut files = Vec::new();
    sources(src, &mut files);
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(src, f)).collect();
    let mut g = BTreeMap::new();
    for f in &files {
        let m = module_of(src, f);
        let text = code(&fs::read_to_string(f).unwrap());
        let mut deps = BTreeSet::new();
        for p in paths(&text, "crate::") {
            if let Some(d) = resolve(&modules, &p) {
                deps.insert(d);
            }
        }
        let parent: Vec<String> = m[..m.len().saturating_sub(1)].to_vec();
        for p in paths(&text, "super::") {
            let mut full = parent.clone();
            full.extend(p);
            if let Some(d) = resolve(&modules, &full) {
                // A submodule naming its parent is part of the parent.
                if d != parent {
                    deps.insert(d);
                }
            }
        }
        deps.remove(&m);
        deps.remove(&Vec::new()); // the crate root re-exports, it is no module of its own
        g.insert(m, deps);
    }
    g
}

/// A cycle through `start`, if any (depth-first search).
fn cycle_from(
    g: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
    start: &Vec<String>,
) -> Option<Vec<Vec<String>>> {
    fn dfs(
        g: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        node: &Vec<String>,
        start: &Vec<String>,
        path: &mut Vec<Vec<String>>,
        seen: &mut BTreeSet<Vec<String>>,
    ) -> bool {
        for next in g.get(node).into_iter().flatten() {
            if next == start {
                return true;
            }
            // A module depends on its own submodules (`mod x;`) freely.
            if next.starts_with(node) || !seen.insert(next.clone()) {
                continue;
            }
            path.push(next.clone());
            if dfs(g, next, start, path, seen) {
                return true;
            }
            path.pop();
        }
        false
    }
    let mut path = vec![start.clone()];
    let mut seen = BTreeSet::new();
    dfs(g, start, start, &mut path, &mut seen).then_some(path)
}

#[test]
fn no_crate_has_an_import_circle() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut circles = Vec::new();
    for c in CRATES {
        let g = graph(&root.join(c).join("src"));
        for m in g.keys() {
            if let Some(cycle) = cycle_from(&g, m) {
                let names: Vec<String> = cycle.iter().map(|m| m.join("::")).collect();
                circles.push(format!("{c}: {} -> {}", names.join(" -> "), names[0]));
            }
        }
    }
    assert!(
        circles.is_empty(),
        "import circles:\n{}",
        circles.join("\n")
    );
}

#[test]
fn the_checker_sees_a_circle() {
    // Two modules naming each other, written to disk as a crate would be.
    let dir = std::env::temp_dir().join(format!("dac-cycle-{}", std::process::id()));
    let src = dir.join("src");
    fs::create_dir_all(src.join("a")).unwrap();
    fs::write(src.join("lib.rs"), "mod a;\nmod b;\n").unwrap();
    fs::write(src.join("a/mod.rs"), "mod inner;\nuse crate::b::B;\n").unwrap();
    fs::write(src.join("a/inner.rs"), "use super::X;\n").unwrap();
    fs::write(
        src.join("b.rs"),
        "pub struct B;\nfn f() { crate::a::g(); }\n",
    )
    .unwrap();
    let g = graph(&src);
    assert!(cycle_from(&g, &vec!["a".to_string()]).is_some(), "{g:?}");
    // The submodule naming its parent is no circle.
    assert!(cycle_from(&g, &vec!["a".to_string(), "inner".to_string()]).is_none());
    fs::remove_dir_all(&dir).unwrap();
}
