//! The shape the code keeps: no function over 80 lines (counted from its `fn` line to the closing
//! `}` at the same indent, rustfmt's layout, up to a file's `#[cfg(test)]`), in every source file
//! outside `target/`, `patches/` and folders named `tests` or `benches`; no
//! `#[allow(clippy::too_many_arguments)]` and no clippy threshold raised instead.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

const MAX_LINES: usize = 80;

/// The files the rule covers.
fn sources() -> Vec<PathBuf> {
    ftc_tests::rust_sources(
        &ftc_tests::root(),
        &["target", "patches", "tests", "benches", ".git", "node_modules"],
    )
}

/// Each function of `text` as (name, first line, length in lines).
fn functions(text: &str) -> Vec<(String, usize, usize)> {
    let code = text.split("#[cfg(test)]").next().unwrap();
    let lines: Vec<&str> = code.lines().collect();
    let mut found = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let trimmed = line.trim_start();
        let indent = line.len() - trimmed.len();
        let Some(at) = trimmed.find("fn ") else { continue };
        let head = &trimmed[..at];
        let is_fn = head.split_whitespace().all(|w| {
            matches!(w, "pub" | "const" | "unsafe" | "async" | "extern" | "\"C\"") || w.starts_with("pub(")
        });
        if !is_fn || trimmed.starts_with("//") {
            continue;
        }
        let name: String =
            trimmed[at + 3..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        let opens = trimmed.matches('{').count();
        if opens > 0 && opens == trimmed.matches('}').count() {
            found.push((name, i + 1, 1)); // on one line
            continue;
        }
        // A declaration without a body (a trait's) ends in `;` before any `{`.
        let end = lines[i..].iter().position(|l| {
            let t = l.trim_start();
            l.len() - t.len() == indent && (t.starts_with('}') || t.ends_with(';') && !t.contains('{'))
        });
        if let Some(n) = end {
            if lines[i + n].trim_start().starts_with('}') {
                found.push((name, i + 1, n + 1));
            }
        }
    }
    found
}

#[test]
fn no_function_is_over_80_lines() {
    let files = sources();
    assert!(files.len() > 80, "source files found: {}", files.len());
    let mut all = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let rel = f.strip_prefix(ftc_tests::root()).unwrap().display().to_string();
        all.extend(functions(&text).into_iter().map(|(name, line, n)| (n, format!("{rel}:{line} {name}"))));
    }
    assert!(all.len() > 500, "functions found: {}", all.len());
    all.sort();
    let longest: Vec<String> = all.iter().rev().take(3).map(|(n, f)| format!("{f} ({n} lines)")).collect();
    println!("the three longest: {longest:?}");
    let over: Vec<&(usize, String)> = all.iter().filter(|(n, _)| *n > MAX_LINES).collect();
    assert!(over.is_empty(), "functions over {MAX_LINES} lines: {over:?}");
}

#[test]
fn no_lint_is_waved_through_for_length_or_arguments() {
    let files = sources();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for lint in ["too_many_arguments", "too_many_lines"] {
            assert!(!text.contains(&format!("clippy::{lint}")), "{} allows clippy::{lint}", f.display());
        }
    }
    let clippy = std::fs::read_to_string(ftc_tests::root().join("clippy.toml")).unwrap();
    for key in ["too-many-arguments-threshold", "too-many-lines-threshold"] {
        assert!(!clippy.contains(key), "clippy.toml raises {key}");
    }
}

#[test]
fn the_counter_counts_a_function_and_skips_a_declaration() {
    let text = "trait T {\n    fn f(&self);\n    fn one() -> u8 { 1 }\n}\n\npub(crate) fn g() {\n    let x = 1;\n}\n\n#[cfg(test)]\nfn h() {\n}\n";
    assert_eq!(functions(text), [("one".to_owned(), 3, 1), ("g".to_owned(), 6, 3)]);
}
