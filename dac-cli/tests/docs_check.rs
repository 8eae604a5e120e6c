//! The docs a reader can trust: README.md, docs/*.md and the crates'
//! READMEs are checked against the repository and the `dac` binary.
//!
//! - no path outside the repository and no citation of files that do not
//!   ship with it (the facts are in docs/references.md);
//! - no working-notes vocabulary (who measured, whose builds, which work
//!   period): the docs speak of the project, its results and its users;
//! - every relative link resolves (file and `#anchor`), and every file of
//!   the repository a doc names (`dac-core/src/...`, `docs/...`, ...)
//!   exists;
//! - every flag of a `dac` command shown in the docs is in that
//!   subcommand's `--help`, and every flag of every subcommand appears in
//!   docs/cli.md.
//!
//! Each rule is a function over text, also run on planted violations, so a
//! rule that stops finding anything fails here too.

mod common;

use common::words;
use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Component, Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The user docs: README.md, docs/*.md and every crate's README.md.
fn docs() -> Vec<PathBuf> {
    let r = root();
    let mut out = vec![r.join("README.md")];
    let mut md: Vec<PathBuf> = fs::read_dir(r.join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    md.sort();
    out.extend(md);
    for c in ["dac-core", "dac-nn", "dac-env", "dac-cli"] {
        let p = r.join(c).join("README.md");
        if p.is_file() {
            out.push(p);
        }
    }
    out
}

/// Every text file of the project (sources, docs, scripts, configs), not
/// build outputs.
fn project_files() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if p.is_dir() {
                if !matches!(name.as_str(), "target" | ".git" | "runs" | "shared") {
                    walk(&p, out);
                }
            } else if ["rs", "md", "toml", "sh", "py"]
                .iter()
                .any(|x| name.ends_with(&format!(".{x}")))
                || name == "run"
            {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&root(), &mut out);
    out.sort();
    out
}

fn rel(p: &Path) -> String {
    p.strip_prefix(root()).unwrap_or(p).display().to_string()
}

fn report(what: &str, bad: Vec<String>) {
    assert!(bad.is_empty(), "{what}:\n  {}", bad.join("\n  "));
}

// ---------------------------------------------------------------------------
// Rule 1: nothing outside the repository.

/// Paths and file names that do not ship with the project. Written split so
/// that this file does not match itself.
fn outside_markers() -> Vec<String> {
    [
        ["../", "shared"],
        ["shared", "/spec"],
        ["shared", "/paper"],
        ["/wo", "rk/"],
        ["bro-", "facts"],
        ["dmc-", "tasks.md"],
        ["baselines", " facts"],
        ["baselines-", "facts"],
        ["reference-", "facts"],
        ["design", " notes"],
        ["design-", "notes"],
    ]
    .iter()
    .map(|[a, b]| format!("{a}{b}"))
    .collect()
}

fn outside_paths(text: &str) -> Vec<String> {
    let markers = outside_markers();
    let mut bad = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let lower = line.to_lowercase();
        for m in &markers {
            if lower.contains(m.as_str()) {
                bad.push(format!("line {}: {m:?} in {line:?}", n + 1));
            }
        }
    }
    bad
}

#[test]
fn nothing_cites_a_path_outside_the_repository() {
    let me = root().join("dac-cli/tests/docs_check.rs");
    let mut bad = Vec::new();
    for f in project_files() {
        if f == me {
            continue;
        }
        let Ok(text) = fs::read_to_string(&f) else {
            continue;
        };
        bad.extend(
            outside_paths(&text)
                .into_iter()
                .map(|b| format!("{}: {b}", rel(&f))),
        );
    }
    report("paths or files outside the repository", bad);
}

// ---------------------------------------------------------------------------
// Rule 2: no working notes.

/// Phrases of working notes (who did what, when, whose machine), matched
/// case-insensitively at word boundaries.
const NOTES: &[&str] = &[
    "the lead",
    "helper engineer",
    "the helper",
    "engineer",
    "engineers",
    "session",
    "sessions",
    "work period",
    "measured by us",
    "not measured by us",
    "whose builds",
    "builds were paused",
    "should re-measure",
    "to re-measure",
    "we measured",
    "i could not",
];

fn is_word(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// Whether `needle` occurs in `hay` at word boundaries (both lowercase).
fn has_phrase(hay: &str, needle: &str) -> bool {
    let mut start = 0;
    while let Some(i) = hay[start..].find(needle) {
        let a = start + i;
        let b = a + needle.len();
        let before = hay[..a].chars().next_back();
        let after = hay[b..].chars().next();
        if !before.is_some_and(is_word) && !after.is_some_and(is_word) {
            return true;
        }
        start = a + needle.len().max(1);
    }
    false
}

fn working_notes(text: &str) -> Vec<String> {
    let mut bad = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let lower = line.to_lowercase();
        for p in NOTES {
            if has_phrase(&lower, p) {
                bad.push(format!("line {}: {p:?} in {line:?}", n + 1));
            }
        }
        // A branch of the project's work ("on the issue-13 branch").
        if let Some(i) = lower.find("issue-") {
            let rest = &lower[i + 6..];
            let digits = rest.chars().take_while(|c| c.is_ascii_digit()).count();
            if digits > 0 && rest[digits..].trim_start().starts_with("branch") {
                bad.push(format!("line {}: a work branch in {line:?}", n + 1));
            }
        }
    }
    bad
}

#[test]
fn the_docs_hold_no_working_notes() {
    let mut bad = Vec::new();
    for f in docs() {
        let text = fs::read_to_string(&f).unwrap();
        bad.extend(
            working_notes(&text)
                .into_iter()
                .map(|b| format!("{}: {b}", rel(&f))),
        );
    }
    report("working notes in the docs", bad);
}

// ---------------------------------------------------------------------------
// Rule 3: links and cited files exist.

/// GitHub's anchor of a heading: lowercase, spaces to `-`, everything but
/// letters, digits, `-` and `_` dropped.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of a Markdown file's headings (outside code blocks), with
/// GitHub's `-1`, `-2` suffixes for repeated headings.
fn anchors(md: &str) -> BTreeSet<String> {
    let (mut out, mut seen, mut code) = (BTreeSet::new(), BTreeMap::new(), false);
    for line in md.lines() {
        if line.trim_start().starts_with("```") {
            code = !code;
            continue;
        }
        if code || !line.starts_with('#') {
            continue;
        }
        let s = slug(line.trim_start_matches('#'));
        let k: &mut usize = seen.entry(s.clone()).or_default();
        out.insert(if *k == 0 {
            s.clone()
        } else {
            format!("{s}-{k}")
        });
        *k += 1;
    }
    out
}

/// The targets of `[text](target)` links, with their line numbers, outside
/// code blocks and code spans.
fn link_targets(md: &str) -> Vec<(usize, String)> {
    let (mut out, mut code) = (Vec::new(), false);
    for (n, line) in md.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            code = !code;
            continue;
        }
        if code {
            continue;
        }
        let mut in_span = false;
        let b = line.as_bytes();
        let mut i = 0;
        while i < b.len() {
            if b[i] == b'`' {
                in_span = !in_span;
            } else if !in_span
                && b[i] == b']'
                && b.get(i + 1) == Some(&b'(')
                && let Some(j) = line[i + 2..].find(')')
            {
                let t = line[i + 2..i + 2 + j].trim();
                let t = t.split_whitespace().next().unwrap_or("");
                out.push((n + 1, t.to_string()));
                i += 2 + j;
            }
            i += 1;
        }
    }
    out
}

/// Lexically normalised `base/target`; `None` if it climbs out of `root`.
fn resolve(base: &Path, target: &str, root: &Path) -> Option<PathBuf> {
    let mut p = base.to_path_buf();
    for c in Path::new(target).components() {
        match c {
            Component::ParentDir => {
                if !p.pop() || !p.starts_with(root) {
                    return None;
                }
            }
            Component::CurDir => {}
            Component::Normal(x) => p.push(x),
            _ => return None,
        }
    }
    p.starts_with(root).then_some(p)
}

/// Broken relative links of the Markdown file at `file` (its text `md`):
/// targets that do not exist, lie outside `root`, or name a missing anchor.
fn broken_links(file: &Path, md: &str, root: &Path) -> Vec<String> {
    let mut bad = Vec::new();
    for (n, t) in link_targets(md) {
        if t.is_empty() || t.contains("://") || t.starts_with("mailto:") {
            continue;
        }
        let (path, anchor) = match t.split_once('#') {
            Some((p, a)) => (p, Some(a)),
            None => (t.as_str(), None),
        };
        let target = if path.is_empty() {
            Some(file.to_path_buf())
        } else {
            resolve(file.parent().unwrap(), path, root)
        };
        let Some(target) = target else {
            bad.push(format!("line {n}: {t} leaves the repository"));
            continue;
        };
        if !path.is_empty() && !target.exists() {
            bad.push(format!("line {n}: {t} does not exist"));
            continue;
        }
        if let Some(a) = anchor {
            let text = if path.is_empty() {
                md.to_string()
            } else {
                fs::read_to_string(&target).unwrap_or_default()
            };
            if !anchors(&text).contains(a) {
                bad.push(format!("line {n}: {t}: no heading with anchor #{a}"));
            }
        }
    }
    bad
}

/// The project's top-level folders a doc cites files under.
const TOP: &[&str] = &[
    "dac-core/",
    "dac-nn/",
    "dac-env/",
    "dac-cli/",
    "docs/",
    "examples/",
    "tests/",
    "benches/",
    "scripts/",
    ".ci/",
];

/// Repository paths a text names (`dac-core/src/x.rs`, `docs/cli.md`,
/// `scripts/setup.sh`), with a `:line` or `::item` suffix removed.
fn cited_files(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        for (i, _) in line.char_indices() {
            let prev = line[..i].chars().next_back();
            if prev.is_some_and(|c| is_word(c) || c == '/' || c == '.' || c == '-') {
                continue;
            }
            let rest = &line[i..];
            if !TOP.iter().any(|t| rest.starts_with(t)) {
                continue;
            }
            let end = rest
                .find(|c: char| !(is_word(c) || matches!(c, '/' | '.' | '-' | '*' | '<' | '>')))
                .unwrap_or(rest.len());
            let mut p = rest[..end].trim_end_matches('.').to_string();
            if let Some(k) = p.find("::") {
                p.truncate(k);
            }
            // Only files with an extension, no patterns or placeholders.
            let last = p.rsplit('/').next().unwrap_or("");
            if p.contains(['*', '<', '>']) || !last.contains('.') {
                continue;
            }
            out.push((n + 1, p));
        }
    }
    out
}

#[test]
fn every_relative_link_and_cited_file_exists() {
    let r = root();
    let mut bad = Vec::new();
    for f in docs() {
        let text = fs::read_to_string(&f).unwrap();
        bad.extend(
            broken_links(&f, &text, &r)
                .into_iter()
                .map(|b| format!("{}: {b}", rel(&f))),
        );
        for (n, p) in cited_files(&text) {
            if !r.join(&p).exists() {
                bad.push(format!(
                    "{}: line {n}: cites {p}, which does not exist",
                    rel(&f)
                ));
            }
        }
    }
    report("broken links or cited files", bad);
}

// ---------------------------------------------------------------------------
// Rule 4: the docs' `dac` flags exist, and docs/cli.md documents every flag.

/// The `dac` commands of a Markdown text, as the words after `dac`: lines
/// of ```sh blocks and `$ ` lines (continued with `\`), and code spans that
/// start with `dac `. `cargo run ... --bin dac -- ARGS` counts as `dac ARGS`.
fn dac_commands(md: &str) -> Vec<(usize, Vec<String>)> {
    let mut out = Vec::new();
    let (mut in_sh, mut in_code, mut pending, mut first) = (false, false, String::new(), 0);
    let mut push = |n: usize, w: Vec<String>| {
        if w.first().is_some_and(|c| c == "dac") {
            out.push((n, w[1..].to_vec()));
        } else if let Some(i) = w.windows(2).position(|p| p[0] == "--bin" && p[1] == "dac")
            && let Some(j) = w[i..].iter().position(|x| x == "--")
        {
            out.push((n, w[i + j + 1..].to_vec()));
        }
    };
    for (n, line) in md.lines().enumerate() {
        let t = line.trim();
        if t.starts_with("```") {
            in_sh = !in_code && t == "```sh";
            in_code = !in_code;
            continue;
        }
        let cmd = if in_sh {
            Some(t)
        } else if !in_code {
            t.strip_prefix("$ ")
        } else {
            None
        };
        if let Some(c) = cmd {
            if pending.is_empty() {
                first = n + 1;
            }
            pending.push_str(c.trim_end_matches('\\'));
            pending.push(' ');
            if !c.ends_with('\\') {
                push(first, words(&pending));
                pending.clear();
            }
            continue;
        }
        if in_code {
            continue;
        }
        // Code spans of prose.
        let mut parts = line.split('`');
        parts.next();
        while let Some(span) = parts.next() {
            if let Some(rest) = span.strip_prefix("dac ") {
                let mut w = vec!["dac".to_string()];
                w.extend(words(rest));
                push(n + 1, w);
            }
            parts.next();
        }
    }
    out
}

/// The `--long` flags of a text (help output, or one command's words).
fn long_flags(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (i, _) in text.match_indices("--") {
        if text[..i]
            .chars()
            .next_back()
            .is_some_and(|c| is_word(c) || c == '-')
        {
            continue;
        }
        let name: String = text[i + 2..]
            .chars()
            .take_while(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '-')
            .collect();
        let name = name.trim_end_matches('-');
        if !name.is_empty() {
            out.insert(format!("--{name}"));
        }
    }
    out
}

/// The options a help text defines: the `--long` name of each line that
/// starts with `-x, --long` or `--long` (not flags its prose mentions).
fn defined_flags(help: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in help.lines() {
        let t = line.trim_start();
        let def = if t.starts_with("--") {
            t
        } else if t.len() > 4 && t.starts_with('-') && t[2..].starts_with(", --") {
            &t[4..]
        } else {
            continue;
        };
        let head = def.split("  ").next().unwrap_or("");
        if let Some(f) = long_flags(head).into_iter().next() {
            out.insert(f);
        }
    }
    out
}

/// The options of a help text that take a value (`--out <OUT>`).
fn value_flags(help: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in help.lines() {
        let t = line.trim_start();
        let def = t
            .strip_prefix("-")
            .and_then(|r| r.get(3..))
            .filter(|_| !t.starts_with("--"));
        let def = if t.starts_with("--") { Some(t) } else { def };
        let Some(def) = def else { continue };
        let head = def.split("  ").next().unwrap_or("");
        if head.contains('<') {
            out.extend(long_flags(head).into_iter().next());
        }
    }
    out
}

/// `dac <path> --help`.
fn help(path: &[String]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_dac"))
        .args(path)
        .arg("--help")
        .output()
        .unwrap();
    assert!(out.status.success(), "dac {path:?} --help failed");
    String::from_utf8(out.stdout).unwrap()
}

/// The subcommands a help text lists under `Commands:`.
fn subcommands(help: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut on = false;
    for line in help.lines() {
        if line.trim_end() == "Commands:" {
            on = true;
            continue;
        }
        if on {
            if !line.starts_with("  ") {
                break;
            }
            let name = line.split_whitespace().next().unwrap_or("");
            if name != "help" && !name.is_empty() {
                out.push(name.to_string());
            }
        }
    }
    out
}

/// Every subcommand path of `dac` with its help text.
fn all_helps() -> BTreeMap<Vec<String>, String> {
    let mut out = BTreeMap::new();
    let mut todo = vec![Vec::<String>::new()];
    while let Some(path) = todo.pop() {
        let h = help(&path);
        for s in subcommands(&h) {
            let mut p = path.clone();
            p.push(s);
            todo.push(p);
        }
        out.insert(path, h);
    }
    out
}

/// The longest subcommand path a command's words start with.
fn command_path(w: &[String], helps: &BTreeMap<Vec<String>, String>) -> Vec<String> {
    let mut path = Vec::new();
    for x in w {
        let mut p = path.clone();
        p.push(x.clone());
        if helps.contains_key(&p) {
            path = p;
        } else {
            break;
        }
    }
    path
}

/// Flags of the docs' `dac` commands that the subcommand's help lacks.
fn unknown_flags(md: &str, helps: &BTreeMap<Vec<String>, String>) -> Vec<String> {
    let mut bad = Vec::new();
    for (n, w) in dac_commands(md) {
        let path = command_path(&w, helps);
        let known = defined_flags(&helps[&path]);
        let takes = value_flags(&helps[&path]);
        let args = &w[path.len()..];
        for (i, word) in args.iter().enumerate() {
            // A flag's value may look like a flag (`--extra '--qos=long'`).
            let value = i > 0 && takes.contains(args[i - 1].as_str());
            if value || !word.starts_with("--") {
                continue;
            }
            for f in long_flags(word) {
                if !known.contains(&f) {
                    bad.push(format!("line {n}: `dac {}` has no {f}", path.join(" ")));
                }
            }
        }
    }
    bad
}

#[test]
fn every_dac_flag_in_the_docs_exists_in_its_subcommand() {
    let helps = all_helps();
    let mut bad = Vec::new();
    for f in docs() {
        let text = fs::read_to_string(&f).unwrap();
        bad.extend(
            unknown_flags(&text, &helps)
                .into_iter()
                .map(|b| format!("{}: {b}", rel(&f))),
        );
    }
    report("flags the CLI does not have", bad);
}

/// Flags of the CLI's help texts that `cli_md` never mentions.
fn undocumented_flags(cli_md: &str, helps: &BTreeMap<Vec<String>, String>) -> Vec<String> {
    let documented = long_flags(cli_md);
    let mut bad = Vec::new();
    for (path, h) in helps {
        for f in defined_flags(h) {
            if f != "--help" && f != "--version" && !documented.contains(&f) {
                bad.push(format!("dac {} {f}", path.join(" ")));
            }
        }
    }
    bad
}

#[test]
fn docs_cli_md_names_every_flag_of_every_subcommand() {
    let helps = all_helps();
    assert!(
        helps.len() > 8,
        "too few subcommands found: {:?}",
        helps.keys()
    );
    let cli = fs::read_to_string(root().join("docs/cli.md")).unwrap();
    report(
        "flags missing from docs/cli.md",
        undocumented_flags(&cli, &helps),
    );
}

// ---------------------------------------------------------------------------
// The rules find planted violations.

#[test]
fn each_rule_finds_a_planted_violation() {
    let r = root();
    let planted_path = format!("see `{}{}/bro.md` section 3", "../shared", "/spec");
    assert_eq!(outside_paths(&planted_path).len(), 2, "{planted_path}");
    assert!(outside_paths("see docs/references.md, BRO §3").is_empty());

    assert_eq!(working_notes("The lead should re-measure this.").len(), 2);
    assert_eq!(
        working_notes("checked by hand on the issue-13 branch").len(),
        1
    );
    assert!(working_notes("the leading term; sessions_of is a fn").is_empty());

    let f = r.join("docs/planted.md");
    let md = "[a](cli.md) [b](cli.md#dac-train) [c](nope.md) [d](cli.md#nope) \
              [e](../../outside.md) [f](#here) [g](#gone)\n\n# Here\n";
    let bad = broken_links(&f, md, &r);
    assert_eq!(bad.len(), 4, "{bad:?}");
    assert!(bad.iter().any(|b| b.contains("nope.md")));
    assert!(bad.iter().any(|b| b.contains("#nope")));
    assert!(bad.iter().any(|b| b.contains("leaves the repository")));
    assert!(bad.iter().any(|b| b.contains("#gone")));
    let cited: Vec<String> = cited_files(
        "`dac-core/src/nope.rs`, benches/update.rs::update_flops, runs/x/a.rs, `suite/<domain>.py`",
    )
    .into_iter()
    .map(|(_, p)| p)
    .collect();
    assert_eq!(cited, ["dac-core/src/nope.rs", "benches/update.rs"]);

    let helps = all_helps();
    let md = "```sh\ndac train --task cheetah-run --stepz 10 \\\n    --seed 1\n\
              cargo run --release -p dac-cli --bin dac -- eval RUN --episodez 3\n```\n\
              and `dac sweep run FILE --workerz 2`, `dac sweep --out D --algos dac`,\n\
              `dac sweep slurm F --extra '--qos=long'`\n";
    let bad = unknown_flags(md, &helps);
    assert_eq!(bad.len(), 3, "{bad:?}");
    assert!(
        bad[0].contains("line 2: `dac train` has no --stepz"),
        "{bad:?}"
    );
    assert!(
        bad[1].contains("line 4: `dac eval` has no --episodez"),
        "{bad:?}"
    );
    assert!(
        bad[2].contains("line 6: `dac sweep run` has no --workerz"),
        "{bad:?}"
    );
    let cli = fs::read_to_string(r.join("docs/cli.md")).unwrap();
    let without = cli.replace("--dry-run", "--dry-walk");
    let bad = undocumented_flags(&without, &helps);
    assert!(bad.iter().any(|b| b.ends_with("--dry-run")), "{bad:?}");
}
