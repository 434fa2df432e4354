//! The house rules `docs/architecture.md` states, read from the source: no two library
//! modules import each other, the runtime tracker imports nothing of the evaluation
//! harness, only the 68-point geometry names the eye corners by index, the commands'
//! functions stay short, and the README stays a front door.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(rust_files(&p));
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    out
}

/// A file's text without its `#[cfg(test)]` module and its comments.
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let text = match text.find("#[cfg(test)]") {
        Some(i) => &text[..i],
        None => &text[..],
    };
    text.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The top-level library module a file under `src/` belongs to.
fn module_of(path: &Path) -> String {
    let rel = path.strip_prefix(root().join("src")).unwrap();
    let first = rel
        .components()
        .next()
        .unwrap()
        .as_os_str()
        .to_string_lossy();
    first.trim_end_matches(".rs").to_string()
}

/// Each library module and the others its code names as `crate::…`.
fn imports() -> BTreeMap<String, BTreeSet<String>> {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in rust_files(&root().join("src")) {
        let m = module_of(&f);
        if ["main", "lib", "cli"].contains(&m.as_str()) {
            continue;
        }
        let text = code(&f);
        let deps = graph.entry(m.clone()).or_default();
        for part in text.split("crate::").skip(1) {
            let name: String = part
                .chars()
                .take_while(|c| c.is_ascii_lowercase() || *c == '_')
                .collect();
            if !name.is_empty() && name != m {
                deps.insert(name);
            }
        }
    }
    graph
}

#[test]
fn no_two_library_modules_import_each_other() {
    let graph = imports();
    assert!(graph.len() > 15, "the modules were found: {graph:?}");
    assert!(graph["track"].contains("fit"), "the graph sees imports");
    let mut circles = Vec::new();
    for (a, deps) in &graph {
        for b in deps {
            if graph.get(b).is_some_and(|d| d.contains(a)) && a < b {
                circles.push(format!("{a} ↔ {b}"));
            }
        }
    }
    assert!(circles.is_empty(), "import circles: {circles:?}");
}

#[test]
fn the_runtime_tracker_imports_nothing_of_the_evaluation() {
    let graph = imports();
    for runtime in ["track", "app", "send", "video_out", "capture", "fit", "asm"] {
        assert!(
            !graph[runtime].contains("eval"),
            "{runtime} imports the evaluation harness"
        );
    }
}

#[test]
fn only_the_geometry_names_the_outer_eye_corners_by_index() {
    let geometry = root().join("src/asm/landmarks.rs");
    // The correspondence table lists every iBUG point by its index, 17 to 67.
    let table = root().join("src/fit/correspond.rs");
    let mut found = Vec::new();
    for f in rust_files(&root().join("src")) {
        if f == geometry || f == table {
            continue;
        }
        for (n, line) in code(&f).lines().enumerate() {
            let indexed = ["[36]", "[45]", "(36,", "(36, 45)", " 36..", "..48"];
            if indexed.iter().any(|i| line.contains(i)) {
                found.push(format!("{}:{}: {}", f.display(), n + 1, line.trim()));
            }
        }
    }
    assert!(
        found.is_empty(),
        "eye points by index outside the geometry: {found:#?}"
    );
}

#[test]
fn no_command_function_is_over_120_lines() {
    let mut long = Vec::new();
    for f in rust_files(&root().join("src/cli")) {
        let text = std::fs::read_to_string(&f).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            let t = l.trim_start();
            if !(t.starts_with("fn ") || t.starts_with("pub fn ")) {
                continue;
            }
            let indent = l.len() - t.len();
            // The body opens where the signature (one line or several) ends.
            let Some(open) = lines[i..].iter().position(|x| x.ends_with('{')) else {
                continue;
            };
            let close = format!("{}}}", " ".repeat(indent));
            let Some(end) = lines[i + open..].iter().position(|x| *x == close) else {
                continue;
            };
            let length = open + end + 1;
            if length > 120 {
                long.push(format!("{}:{} is {length} lines", f.display(), i + 1));
            }
        }
    }
    assert!(long.is_empty(), "{long:?}");
}

#[test]
fn the_readme_stays_a_front_door() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let n = readme.lines().count();
    assert!(n <= 300, "README.md is {n} lines; results go to docs/");
    for needed in [
        "cargo run --release",
        "cargo test --release",
        "docs/live.png",
    ] {
        assert!(readme.contains(needed), "README.md lacks {needed}");
    }
}
