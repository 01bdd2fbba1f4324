//! The module layering of `lbic-runtime` (see the crate doc): every `crate::` path in a
//! module's code (tests excluded) names a module of the same or a lower layer, the
//! transport modules name only transport modules, and the module graph has no cycle.
//! Upward re-exports are allowed only where listed (`ALLOWED_REEXPORTS`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// (module, layer): 0-2 transport, 3 messages, 4 components, 5 tasks, 6 runners; the
/// shared definitions `schedule` and `error` sit below the components.
const LAYERS: [(&str, u32); 19] = [
    ("words", 0),
    ("slot", 1),
    ("shm", 2),
    ("schedule", 0),
    ("error", 1),
    ("messages", 3),
    ("scene", 4),
    ("aim", 4),
    ("predictor", 4),
    ("planning", 4),
    ("feedforward", 4),
    ("controller", 4),
    ("world", 4),
    ("log", 4),
    ("components", 4),
    ("tasks", 5),
    ("round", 6),
    ("realtime", 6),
    ("lib", 7),
];

const TRANSPORT: [&str; 3] = ["words", "slot", "shm"];

/// `pub use` of a higher module kept for a former public path.
const ALLOWED_REEXPORTS: [(&str, &str); 1] = [("shm", "messages")];

/// The code of a source file before its test module, without comments.
fn code(src: &str) -> String {
    let mut out = String::new();
    for line in src.lines() {
        if line.trim_start().starts_with("#[cfg(test)]") {
            break;
        }
        let code = line.split("//").next().unwrap_or("");
        out.push_str(code);
        out.push('\n');
    }
    out
}

/// The modules named by `crate::` paths in `code`, each with whether the statement is a
/// `pub use` (a re-export).
fn targets(code: &str, modules: &BTreeSet<String>) -> Vec<(String, bool)> {
    let mut found = Vec::new();
    for stmt in code.split(';') {
        let reexport = stmt.trim_start().starts_with("pub use ");
        let mut rest = stmt;
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + "crate::".len()..];
            let names: Vec<String> = if let Some(inner) = rest.strip_prefix('{') {
                let end = inner.find('}').unwrap_or(inner.len());
                inner[..end]
                    .split(',')
                    .map(|p| p.trim().split("::").next().unwrap_or("").to_string())
                    .collect()
            } else {
                let end = rest
                    .find(|c: char| !(c.is_alphanumeric() || c == '_'))
                    .unwrap_or(rest.len());
                vec![rest[..end].to_string()]
            };
            for n in names {
                if modules.contains(&n) {
                    found.push((n, reexport));
                }
            }
        }
    }
    found
}

#[test]
fn modules_follow_the_layers_without_cycles() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let layer: BTreeMap<&str, u32> = LAYERS.into_iter().collect();
    let mut sources = BTreeMap::new();
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "rs") {
            let name = p.file_stem().unwrap().to_str().unwrap().to_string();
            assert!(
                layer.contains_key(name.as_str()),
                "module {name} has no layer in LAYERS"
            );
            sources.insert(name, std::fs::read_to_string(&p).unwrap());
        }
    }
    assert_eq!(
        sources.len(),
        LAYERS.len(),
        "LAYERS lists a module that is gone"
    );
    let modules: BTreeSet<String> = sources.keys().cloned().collect();
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut reexports = BTreeSet::new();
    let mut violations = Vec::new();
    for (m, src) in &sources {
        for (t, reexport) in targets(&code(src), &modules) {
            if &t == m {
                continue;
            }
            let up = layer[t.as_str()] > layer[m.as_str()];
            let transport_leak =
                TRANSPORT.contains(&m.as_str()) && !TRANSPORT.contains(&t.as_str());
            if reexport && (up || transport_leak) {
                reexports.insert((m.clone(), t));
                continue;
            }
            if up || transport_leak {
                violations.push(format!("{m} -> {t}"));
            }
            edges.entry(m.clone()).or_default().insert(t);
        }
    }
    assert!(violations.is_empty(), "upward uses: {violations:?}");
    let allowed: BTreeSet<(String, String)> = ALLOWED_REEXPORTS
        .iter()
        .map(|(a, b)| (a.to_string(), b.to_string()))
        .collect();
    assert_eq!(reexports, allowed, "upward re-exports");
    // No cycle: depth-first search with colours.
    fn visit(
        m: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) {
        match state.get(m) {
            Some(2) => return,
            Some(1) => panic!("module cycle: {} -> {m}", path.join(" -> ")),
            _ => {}
        }
        state.insert(m.to_string(), 1);
        path.push(m.to_string());
        for t in edges.get(m).into_iter().flatten() {
            visit(t, edges, state, path);
        }
        path.pop();
        state.insert(m.to_string(), 2);
    }
    let mut state = BTreeMap::new();
    for m in &modules {
        visit(m, &edges, &mut state, &mut Vec::new());
    }
    // The transport is generic over the messages: it names no message type.
    for m in TRANSPORT {
        let c = code(&sources[m]);
        for ty in [
            "VisionWindow",
            "PredictionMsg",
            "ReferenceMsg",
            "FeedforwardMsg",
            "ObservationMsg",
            "CommandMsg",
            "Measurement",
        ] {
            assert!(!c.contains(ty), "{m}.rs names the message {ty}");
        }
    }
}

#[test]
fn the_scanner_sees_uses_and_reexports() {
    let modules: BTreeSet<String> = ["a", "b", "c"].iter().map(|s| s.to_string()).collect();
    let t = targets(
        &code(
            "use crate::a::X;\npub use crate::b::{Y, Z};\nfn f() { crate::c::g(); } // crate::d\n#[cfg(test)]\nuse crate::a;",
        ),
        &modules,
    );
    assert_eq!(
        t,
        [
            ("a".to_string(), false),
            ("b".to_string(), true),
            ("c".to_string(), false)
        ]
    );
    let grouped = targets("use crate::{a::X, c};", &modules);
    assert_eq!(
        grouped,
        [("a".to_string(), false), ("c".to_string(), false)]
    );
}
