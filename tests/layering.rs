//! The layering of `src/`, checked (as rust-analyzer's tidy tests check
//! theirs) by reading the code's paths: the planner, area, energy and
//! mission code stays pure — no async runtime, no MAVLink, no storage, no
//! argument parsing, no daemon — plan and mission open no files, and no two
//! modules (top-level, or the daemon's parts) use each other; the command
//! line is the binary's own.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Modules that must stay pure.
const PURE: &[&str] = &["area", "plan", "energy", "mission", "survey"];
/// Crates a pure module must not touch.
const IMPURE_CRATES: &[&str] =
    &["tokio", "mavlink", "sled", "clap", "axum", "hyper", "ureq", "rppal", "tracing"];
/// Our modules a pure module must not use.
const IMPURE_MODULES: &[&str] =
    &["daemon", "mav", "sim", "store", "cli", "simulate", "sense", "calib", "charts", "render"];
/// Modules that may not read files themselves (they parse text they are given).
const NO_FILES: &[&str] = &["plan", "mission", "survey"];

struct Source {
    /// Module path under `src`, e.g. ["daemon", "policy", "replan"].
    module: Vec<String>,
    /// The code before any `#[cfg(test)]`, line comments removed.
    code: String,
}

fn sources() -> Vec<Source> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let files = common::rust_files(&root);
    files
        .iter()
        .filter_map(|path| {
            let rel = path.strip_prefix(&root).ok()?.with_extension("");
            let mut module: Vec<String> =
                rel.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
            if module.last().is_some_and(|m| m == "mod") {
                module.pop();
            }
            if module == ["lib"] || module == ["main"] {
                return None;
            }
            let text = std::fs::read_to_string(path).expect("a readable source file");
            let before_tests = text.split("#[cfg(test)]").next().unwrap_or_default();
            let code = before_tests
                .lines()
                .filter(|l| !l.trim_start().starts_with("//"))
                .collect::<Vec<_>>()
                .join("\n");
            Some(Source { module, code })
        })
        .collect()
}

/// Identifiers following `prefix` in `code`, including each first name of a
/// `prefix{a, b::c}` group.
fn names_after(code: &str, prefix: &str) -> BTreeSet<String> {
    let ident = |s: &str| -> String {
        s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect()
    };
    let mut out = BTreeSet::new();
    for (at, _) in code.match_indices(prefix) {
        let before = code[..at].chars().last();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let rest = &code[at + prefix.len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let body = group.split('}').next().unwrap_or_default();
            for part in body.split(',') {
                let name = ident(part.trim());
                if !name.is_empty() {
                    out.insert(name);
                }
            }
        } else {
            let name = ident(rest);
            if !name.is_empty() {
                out.insert(name);
            }
        }
    }
    out
}

/// What each top-level module uses of the others.
fn top_level_uses(srcs: &[Source]) -> BTreeMap<String, BTreeSet<String>> {
    let mut uses: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for s in srcs {
        let me = &s.module[0];
        let entry = uses.entry(me.clone()).or_default();
        // The command line lives in the binary: it reaches the library as `eecpp::`.
        let root = if me == "cli" { "eecpp::" } else { "crate::" };
        for name in names_after(&s.code, root) {
            if &name != me {
                entry.insert(name);
            }
        }
    }
    uses
}

/// What each part of the daemon uses of its other parts.
fn daemon_uses(srcs: &[Source]) -> BTreeMap<String, BTreeSet<String>> {
    let mut uses: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for s in srcs.iter().filter(|s| s.module.len() >= 2 && s.module[0] == "daemon") {
        let me = &s.module[1];
        // From daemon/x.rs (or x/mod.rs) `super::` is the daemon; from
        // daemon/x/y.rs it is x, and the daemon is `super::super::`.
        let up = if s.module.len() == 2 { "super::" } else { "super::super::" };
        let mut found = names_after(&s.code, up);
        found.extend(names_after(&s.code, "crate::daemon::"));
        let entry = uses.entry(me.clone()).or_default();
        for name in found {
            // Only the daemon's parts (lower case), not its items (Shutdown, …).
            if &name != me && name.chars().next().is_some_and(|c| c.is_lowercase()) {
                entry.insert(name);
            }
        }
    }
    uses
}

fn cycles(uses: &BTreeMap<String, BTreeSet<String>>) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for (a, theirs) in uses {
        for b in theirs {
            if a < b && uses.get(b).is_some_and(|u| u.contains(a)) {
                out.push((a.clone(), b.clone()));
            }
        }
    }
    out
}

#[test]
fn the_planner_area_energy_and_mission_code_stays_pure() {
    let srcs = sources();
    assert!(srcs.len() > 50, "found only {} source files", srcs.len());
    let mut bad = Vec::new();
    for s in srcs.iter().filter(|s| PURE.contains(&s.module[0].as_str())) {
        let name = s.module.join("::");
        for krate in IMPURE_CRATES {
            let as_path = !names_after(&s.code, &format!("{krate}::")).is_empty();
            let as_use = s.code.contains(&format!("use {krate};"));
            if as_path || as_use {
                bad.push(format!("{name} uses the crate {krate}"));
            }
        }
        for m in names_after(&s.code, "crate::") {
            if IMPURE_MODULES.contains(&m.as_str()) {
                bad.push(format!("{name} uses crate::{m}"));
            }
            if NO_FILES.contains(&s.module[0].as_str()) && m == "limited" {
                bad.push(format!("{name} reads files (crate::limited)"));
            }
        }
        if NO_FILES.contains(&s.module[0].as_str())
            && (s.code.contains("std::fs") || s.code.contains("File::open"))
        {
            bad.push(format!("{name} reads files (std::fs)"));
        }
    }
    assert!(bad.is_empty(), "layering broken:\n  {}", bad.join("\n  "));
}

#[test]
fn no_two_modules_use_each_other() {
    let srcs = sources();
    let top = top_level_uses(&srcs);
    assert!(top.get("cli").is_some_and(|u| u.contains("plan")), "the reader sees cli → plan");
    assert_eq!(cycles(&top), Vec::<(String, String)>::new(), "top-level modules: {top:#?}");
    let daemon = daemon_uses(&srcs);
    assert!(
        daemon.get("policy").is_some_and(|u| u.contains("shared")),
        "the reader sees policy → shared: {daemon:#?}"
    );
    assert_eq!(cycles(&daemon), Vec::<(String, String)>::new(), "the daemon's parts: {daemon:#?}");
    // Only the binary and the cli itself use the cli: the library does not
    // declare it at all, so nothing in it can.
    let users: Vec<&String> = top
        .iter()
        .filter(|(m, u)| m.as_str() != "cli" && u.contains("cli"))
        .map(|(m, _)| m)
        .collect();
    assert!(users.is_empty(), "modules using cli: {users:?}");
    let lib = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs"))
        .expect("src/lib.rs");
    assert!(!lib.contains("mod cli"), "cli belongs to the binary (src/main.rs), not the library");
}

#[test]
fn the_reader_finds_a_cycle_it_is_shown() {
    // The checks above must be able to fail: a made-up pair that uses each other.
    let srcs = vec![
        Source { module: vec!["daemon".into(), "a".into()], code: "use super::b::X;".into() },
        Source {
            module: vec!["daemon".into(), "b".into(), "c".into()],
            code: "use super::super::{a::Y, Shutdown};".into(),
        },
    ];
    let uses = daemon_uses(&srcs);
    assert_eq!(cycles(&uses), vec![("a".to_string(), "b".to_string())]);
    let pure = Source { module: vec!["plan".into()], code: "fn f() { tokio::spawn(x); }".into() };
    assert!(!names_after(&pure.code, "tokio::").is_empty());
    assert!(names_after("my_tokio::x", "tokio::").is_empty(), "a longer name is not the crate");
}
