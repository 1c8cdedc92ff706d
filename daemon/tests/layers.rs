//! The daemon reads as layers (issue 12): every module of `daemon/src` imports only modules
//! below it in this order, so there is no import cycle and no service reaches up into the
//! wiring. The order is the README's layer table: data, mechanisms, services, wiring,
//! commands. Test code (`tests.rs` files, `#[cfg(test)] mod tests`) may use any module.
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Every top-level module, lowest first.
const ORDER: &[(&str, &str)] = &[
    // first: it uses no other module, and config, records and live use its types
    ("alerts", "data"),
    ("input_format", "data"),
    ("records", "data"),
    ("stream", "data"),
    ("schedule", "data"),
    ("site", "data"),
    ("config", "data"),
    ("telemetry", "data"),
    ("live", "data"),
    ("trajair_data", "data"),
    ("listener", "mechanisms"),
    ("synth", "mechanisms"),
    ("store", "services"),
    ("serial", "services"),
    ("ingest", "services"),
    ("metar", "services"),
    ("predict", "services"),
    ("http", "services"),
    ("beast_out", "services"),
    ("daemon", "wiring"),
    ("commands", "commands"),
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

/// The `crate::<module>` references of a file's non-test code.
fn references(text: &str) -> BTreeSet<String> {
    // Code after the first `#[cfg(test)]` is test code in every file of this crate.
    let code = text.split("#[cfg(test)]").next().unwrap_or("");
    let mut out = BTreeSet::new();
    for line in code.lines() {
        let line = line.trim_start();
        if line.starts_with("//") {
            continue;
        }
        let mut rest = line;
        while let Some(at) = rest.find("crate::") {
            let after = &rest[at + 7..];
            let name: String = after.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
            if !name.is_empty() {
                out.insert(name);
            }
            rest = after;
        }
    }
    out
}

#[test]
fn no_module_imports_one_above_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let rank: BTreeMap<&str, usize> = ORDER.iter().enumerate().map(|(i, (m, _))| (*m, i)).collect();
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut violations = Vec::new();
    for file in &files {
        let rel = file.strip_prefix(&src).unwrap();
        let top = rel.components().next().unwrap().as_os_str().to_string_lossy().trim_end_matches(".rs").to_string();
        if top == "lib" || top == "main" || rel.file_name().is_some_and(|f| f == "tests.rs") {
            continue;
        }
        let Some(&mine) = rank.get(top.as_str()) else {
            violations.push(format!("{}: module {top} is not in the layer table", rel.display()));
            continue;
        };
        for r in references(&std::fs::read_to_string(file).unwrap()) {
            if r == top {
                continue;
            }
            match rank.get(r.as_str()) {
                Some(&theirs) if theirs < mine => {
                    graph.entry(top.clone()).or_default().insert(r);
                }
                Some(_) => violations.push(format!("{}: {top} ({}) uses crate::{r} ({}), which is not below it", rel.display(), ORDER[mine].1, ORDER[rank[r.as_str()]].1)),
                None => violations.push(format!("{}: crate::{r} is not a module of the table", rel.display())),
            }
        }
    }
    assert!(violations.is_empty(), "{}", violations.join("\n"));
    // Every layer is in use and the graph is what the table says: print it for the README.
    for (m, deps) in &graph {
        eprintln!("{m} -> {}", deps.iter().cloned().collect::<Vec<_>>().join(", "));
    }
    assert!(graph.get("daemon").is_some_and(|d| d.contains("ingest") && d.contains("predict") && d.contains("store")));
    assert!(!graph.get("predict").is_some_and(|d| d.contains("store") || d.contains("daemon")), "predict is synchronous, below the store wiring");
}

/// The check can fail: an upward reference in a service is found.
#[test]
fn an_upward_reference_is_seen() {
    let refs = references("use crate::records::FixRow;\n// crate::daemon in a comment\nfn f() { crate::daemon::run(); }\n#[cfg(test)]\nmod tests { use crate::commands; }\n");
    assert_eq!(refs.into_iter().collect::<Vec<_>>(), ["daemon", "records"]);
}
