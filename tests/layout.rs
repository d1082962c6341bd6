//! The house's layout, kept: the top-level modules of each crate depend on each other one way
//! (services in the order docs/DESIGN.md §1 writes down), the command line holds no experiment
//! protocol and stays small, and no function outside the tests is over 80 lines.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Every `.rs` file under `dir`.
fn sources(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(sources(&path));
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
    out.sort();
    out
}

/// The code of a file without its unit tests, comments, strings and character literals: what
/// is left are the paths it uses and its braces.
fn code_of(text: &str) -> String {
    let text = text.split("#[cfg(test)]\nmod tests").next().unwrap_or(text);
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let mut chars = line.chars().peekable();
        let mut in_str = false;
        while let Some(c) = chars.next() {
            match (in_str, c) {
                (true, '\\') => {
                    chars.next();
                }
                (true, '"') => in_str = false,
                (true, _) => {}
                (false, '"') => in_str = true,
                (false, '/') if chars.peek() == Some(&'/') => break,
                (false, '\'') => {
                    // A character literal ('{', '\n'), not a lifetime ('a).
                    let rest: String = chars.clone().take(3).collect();
                    if rest.starts_with('\\') || rest.chars().nth(1) == Some('\'') {
                        while let Some(d) = chars.next() {
                            if d == '\\' {
                                chars.next();
                            } else if d == '\'' {
                                break;
                            }
                        }
                    }
                }
                (false, _) => out.push(c),
            }
        }
        out.push('\n');
    }
    out
}

/// A crate's top-level modules (the first folder or file under `src/`) and which of them each
/// uses through `crate::…`.
fn module_graph(krate: &str) -> BTreeMap<String, BTreeSet<String>> {
    let src = common::root().join(krate).join("src");
    let top = |p: &Path| {
        let first = p.strip_prefix(&src).unwrap().components().next().unwrap();
        let name = first.as_os_str().to_string_lossy().into_owned();
        name.strip_suffix(".rs").unwrap_or(&name).to_string()
    };
    let files = sources(&src);
    let modules: BTreeSet<String> = files.iter().map(|p| top(p)).collect();
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for file in &files {
        let from = top(file);
        if from == "lib" || from == "main" {
            continue;
        }
        let code = code_of(&std::fs::read_to_string(file).unwrap());
        let mut used = BTreeSet::new();
        for (i, _) in code.match_indices("crate::") {
            let rest = &code[i + "crate::".len()..];
            let names: Vec<&str> = match rest.strip_prefix('{') {
                Some(group) => group[..group.find('}').unwrap_or(group.len())]
                    .split(',')
                    .map(|s| s.trim().split("::").next().unwrap_or("").trim())
                    .collect(),
                None => vec![
                    rest.split(|c: char| !c.is_alphanumeric() && c != '_')
                        .next()
                        .unwrap(),
                ],
            };
            used.extend(names.into_iter().map(str::to_string));
        }
        let entry = graph.entry(from.clone()).or_default();
        entry.extend(
            used.into_iter()
                .filter(|u| *u != from && modules.contains(u)),
        );
    }
    graph
}

/// A path of imports from a module back to itself, if there is one.
fn cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        graph: &BTreeMap<String, BTreeSet<String>>,
        node: &str,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == node) {
            let mut c = path[i..].to_vec();
            c.push(node.to_string());
            return Some(c);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            if let Some(c) = visit(graph, next, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(node.to_string());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|start| visit(graph, start, &mut Vec::new(), &mut done))
}

#[test]
fn the_top_level_modules_of_each_crate_import_each_other_one_way() {
    for krate in ["services", "sim", "tools", "experiment", "hal", "gait"] {
        let graph = module_graph(krate);
        assert!(
            cycle(&graph).is_none(),
            "{krate}: the modules {:?} import each other in a circle",
            cycle(&graph).unwrap()
        );
    }
}

/// The layers docs/DESIGN.md §1 writes for `krate`, lowest first: its line
/// "- `krate`: a < b < c".
fn documented_layers(krate: &str) -> Vec<String> {
    let design = std::fs::read_to_string(common::root().join("docs/DESIGN.md")).unwrap();
    let prefix = format!("- `{krate}` layers: ");
    let line = design
        .lines()
        .find_map(|l| l.strip_prefix(&prefix))
        .unwrap_or_else(|| panic!("docs/DESIGN.md has no line `{prefix}…`"));
    line.split('<')
        .map(|m| m.trim().trim_matches('`').to_string())
        .collect()
}

#[test]
fn services_and_the_experiments_follow_the_layers_design_writes_down() {
    for krate in ["services", "experiment", "sim"] {
        let layers = documented_layers(krate);
        let graph = module_graph(krate);
        let rank = |m: &str| layers.iter().position(|l| l == m);
        for (from, uses) in &graph {
            let r = rank(from)
                .unwrap_or_else(|| panic!("{krate}::{from} is in no layer of docs/DESIGN.md §1"));
            for to in uses {
                let t = rank(to)
                    .unwrap_or_else(|| panic!("{krate}::{to} is in no layer of docs/DESIGN.md §1"));
                assert!(
                    t < r,
                    "{krate}::{from} uses {krate}::{to}, which docs/DESIGN.md §1 puts above it"
                );
            }
        }
    }
}

#[test]
fn the_command_line_parses_and_prints_and_stays_small() {
    let src = common::root().join("tools/src");
    let files = sources(&src);
    let lines: usize = files
        .iter()
        .map(|f| std::fs::read_to_string(f).unwrap().lines().count())
        .sum();
    assert!(
        lines <= 3500,
        "tools/src has {lines} lines, more than 3 500"
    );
    for protocol in ["table1", "table1.rs", "seeds.rs", "harness.rs"] {
        assert!(
            !src.join(protocol).exists(),
            "tools/src/{protocol}: an experiment's protocol belongs in experiment/"
        );
    }
}

/// Functions over `max` lines in `file`: (line, name, length).
fn long_functions(file: &Path, max: usize) -> Vec<(usize, String, usize)> {
    let code = code_of(&std::fs::read_to_string(file).unwrap());
    let lines: Vec<&str> = code.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let words: Vec<&str> = line.split_whitespace().collect();
        let Some(at) = words.iter().position(|w| *w == "fn") else {
            continue;
        };
        let before_ok = words[..at].iter().all(|w| {
            [
                "pub",
                "pub(crate)",
                "pub(super)",
                "const",
                "unsafe",
                "async",
            ]
            .contains(w)
        });
        if !before_ok || at + 1 >= words.len() {
            continue;
        }
        let name = words[at + 1].split(['(', '<']).next().unwrap().to_string();
        let (mut depth, mut started) = (0i32, false);
        for (j, l) in lines.iter().enumerate().skip(i) {
            if !started && l.contains(';') && !l.contains('{') {
                break;
            }
            for c in l.chars() {
                match c {
                    '{' => (depth, started) = (depth + 1, true),
                    '}' => depth -= 1,
                    _ => {}
                }
            }
            if started && depth == 0 {
                let len = j - i + 1;
                if len > max {
                    out.push((i + 1, name.clone(), len));
                }
                break;
            }
        }
    }
    out
}

#[test]
fn no_function_outside_the_tests_is_over_80_lines() {
    let mut long = Vec::new();
    for krate in ["services", "tools", "experiment"] {
        for file in sources(&common::root().join(krate).join("src")) {
            for (line, name, len) in long_functions(&file, 80) {
                long.push(format!("{}:{line} {name}: {len} lines", file.display()));
            }
        }
    }
    assert!(
        long.is_empty(),
        "functions over 80 lines:\n{}",
        long.join("\n")
    );
}

#[test]
fn the_checks_see_a_circle_and_a_long_function() {
    let graph: BTreeMap<String, BTreeSet<String>> = [
        ("a".to_string(), BTreeSet::from(["b".to_string()])),
        ("b".to_string(), BTreeSet::from(["a".to_string()])),
    ]
    .into();
    assert_eq!(cycle(&graph).unwrap(), ["a", "b", "a"]);
    let dir = common::TempDir::new("aicgait-layout");
    let file = dir.join("long.rs");
    let body = "    let x = '{';\n".repeat(85);
    std::fs::write(
        &file,
        format!("pub fn long() {{\n{body}}}\n// fn not_a_function() {{\n"),
    )
    .unwrap();
    assert_eq!(long_functions(&file, 80), [(1, "long".to_string(), 87)]);
    assert!(code_of("let s = \"crate::x {\"; // crate::y").trim() == "let s = ;");
}
