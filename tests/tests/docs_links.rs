//! The documentation holds together: every relative Markdown link `[..](path)` in README.md,
//! ARCHITECTURE.md and `docs/` points at a file that exists, and every verb `ftcctl --help` lists
//! is named in README.md or a page of `docs/`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use ftc_tests::{bin, root};
use std::path::{Path, PathBuf};

/// README.md, ARCHITECTURE.md and every `.md` under `docs/`.
fn pages() -> Vec<PathBuf> {
    let mut pages = vec![root().join("README.md"), root().join("ARCHITECTURE.md")];
    if let Ok(dir) = std::fs::read_dir(root().join("docs")) {
        pages.extend(dir.map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|x| x == "md")));
    }
    pages
}

/// The targets of the inline links `](target)` of a Markdown text, outside code spans and blocks.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        // Code spans may hold `](` in examples: drop them.
        let prose: String = line.split('`').step_by(2).collect();
        let mut rest = prose.as_str();
        while let Some(i) = rest.find("](") {
            let after = &rest[i + 2..];
            let Some(end) = after.find(')') else { break };
            out.push(after[..end].to_owned());
            rest = &after[end..];
        }
    }
    out
}

fn is_relative(target: &str) -> bool {
    !(target.contains("://") || target.starts_with('#') || target.starts_with("mailto:"))
}

#[test]
fn every_relative_link_resolves() {
    let mut broken = Vec::new();
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        for target in links(&text).into_iter().filter(|t| is_relative(t)) {
            let file = target.split('#').next().unwrap();
            let at = page.parent().unwrap_or(Path::new(".")).join(file);
            if !at.exists() {
                broken.push(format!("{}: ({target})", page.display()));
            }
        }
    }
    assert!(broken.is_empty(), "links to nothing:\n{}", broken.join("\n"));
}

#[test]
fn the_link_reader_sees_links_and_skips_code() {
    let text = "See [a](docs/a.md) and [b](https://x.org).\n`[c](nope.md)`\n```\n[d](nope.md)\n```\n";
    assert_eq!(links(text), ["docs/a.md", "https://x.org"]);
}

#[test]
fn every_ftcctl_verb_is_documented() {
    let help = std::process::Command::new(bin("ftcctl")).arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    let verbs: Vec<&str> = help
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|v| *v != "help")
        .collect();
    assert!(verbs.len() >= 18, "ftcctl --help lists its verbs: {verbs:?}\n{help}");
    let docs: String = pages().iter().map(|p| std::fs::read_to_string(p).unwrap()).collect();
    let missing: Vec<&&str> = verbs.iter().filter(|v| !docs.contains(&format!("ftcctl {v}"))).collect();
    assert!(missing.is_empty(), "verbs no page names as `ftcctl VERB`: {missing:?}");
}
