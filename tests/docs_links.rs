//! Every citation in the documentation points at something in the repository: the files in
//! `docs/`, `README.md`, `CONTRIBUTING.md` and `scenarios/README.md` are read, and each Markdown
//! link `[..](path)` (relative to the file, with its `#anchor` checked against the target's
//! headings) and each backticked `*.md` path (relative to the repository root, with a following
//! `§N` or `section N` checked against a heading numbered `N.`) must resolve. The code comments
//! (`//`, `///`, `//!` in every `*.rs` file of the crates, tests and benches) are read too: a
//! backticked `*.md` path in them must resolve the same way (outputs under `out/` aside), and
//! neither the docs nor the comments may name a file outside the repository (`/work/`,
//! `shared/style.md`, `shared/spec/`, `../shared`). A failure names the file and the line.

use std::path::{Path, PathBuf};

/// The repository root (the launcher crate lives there).
fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The Markdown files whose citations are checked.
fn documents() -> Vec<PathBuf> {
    let root = root();
    let mut files: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .expect("read docs/")
        .map(|entry| entry.expect("a docs/ entry").path())
        .filter(|path| path.extension().is_some_and(|ext| ext == "md"))
        .collect();
    files.sort();
    files.push(root.join("README.md"));
    files.push(root.join("CONTRIBUTING.md"));
    files.push(root.join("scenarios/README.md"));
    files
}

/// The folders whose Rust files' comments are checked (each searched below, `target/` aside).
const CODE_FOLDERS: [&str; 7] = [
    "shared",
    "plant",
    "controller",
    "bridge",
    "src",
    "tests",
    "benches",
];

/// Text that names a file outside the repository: the workplace's paths and the project brief's
/// files, which a reader of the repository does not have.
const OUTSIDE: [&str; 4] = ["/work/", "shared/style.md", "shared/spec/", "../shared"];

/// Every `*.rs` file below the code folders, sorted.
fn rust_files() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        for entry in entries {
            let path = entry.expect("a directory entry").path();
            if path.is_dir() {
                if path.file_name().is_some_and(|n| n != "target") {
                    walk(&path, out);
                }
            } else if path.extension().is_some_and(|ext| ext == "rs") {
                out.push(path);
            }
        }
    }
    let mut files = Vec::new();
    for folder in CODE_FOLDERS {
        walk(&root().join(folder), &mut files);
    }
    files.sort();
    files
}

/// The comment of one line of Rust: the text from the first `//` outside a string literal.
fn line_comment(line: &str) -> Option<&str> {
    let bytes = line.as_bytes();
    let mut in_string = false;
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'\\' if in_string => i += 1,
            b'"' => in_string = !in_string,
            b'\'' if !in_string && bytes.get(i + 2) == Some(&b'\'') => i += 2,
            b'\'' if !in_string && bytes.get(i + 1) == Some(&b'\\') => i += 3,
            b'/' if !in_string && bytes.get(i + 1) == Some(&b'/') => return Some(&line[i..]),
            _ => {}
        }
        i += 1;
    }
    None
}

/// What one line names outside the repository, as messages.
fn outside_citations(line: &str) -> Vec<String> {
    OUTSIDE
        .iter()
        .filter(|pattern| line.contains(*pattern))
        .map(|pattern| format!("names `{pattern}`, outside the repository"))
        .collect()
}

/// Every problem of the comments of the Rust text `text` (read from `file`), as `file:line: what`:
/// a file outside the repository, or a backticked `*.md` path that does not resolve.
fn check_code(file: &Path, text: &str) -> Vec<String> {
    let mut problems = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let Some(comment) = line_comment(line) else {
            continue;
        };
        let mut why = outside_citations(comment);
        for citation in citations(comment) {
            if let Citation::Path(path, _) = &citation
                && !path.starts_with("out/")
                && let Some(broken) = broken(file, &citation)
            {
                why.push(format!("{citation:?}: {broken}"));
            }
        }
        for w in why {
            problems.push(format!(
                "{}:{}: {w}",
                file.strip_prefix(root()).unwrap_or(file).display(),
                i + 1
            ));
        }
    }
    problems
}

/// GitHub's anchor of a heading: lower case, punctuation dropped, spaces turned into hyphens.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == ' ' || *c == '-' || *c == '_')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The headings of a Markdown text (outside fenced code blocks), without their `#` marks.
fn headings(text: &str) -> Vec<String> {
    let mut fenced = false;
    let mut out = Vec::new();
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
        } else if !fenced && line.starts_with('#') {
            out.push(line.trim_start_matches('#').trim().to_owned());
        }
    }
    out
}

/// What one line cites: Markdown link targets and backticked `.md` paths with the section
/// number that follows them, if any.
#[derive(Debug, PartialEq)]
enum Citation {
    /// `[text](target)`: a path relative to the citing file, possibly with `#anchor`.
    Link(String),
    /// `` `path.md` `` relative to the repository root, and the `N` of a following `§N`.
    Path(String, Option<u32>),
}

/// The section number at the start of `rest`: `§4`, ` §4`, `, section 4`, ` section 4`.
fn section_number(rest: &str) -> Option<u32> {
    let rest = rest.trim_start_matches([',', ' ']);
    let digits = rest
        .strip_prefix('§')
        .or_else(|| rest.strip_prefix("section "))?;
    let end = digits
        .find(|c: char| !c.is_ascii_digit())
        .unwrap_or(digits.len());
    digits[..end].parse().ok()
}

/// The citations on one line of Markdown prose.
fn citations(line: &str) -> Vec<Citation> {
    let mut out = Vec::new();
    // Markdown links: `](` up to the matching `)`.
    let mut rest = line;
    while let Some(start) = rest.find("](") {
        let after = &rest[start + 2..];
        let Some(end) = after.find(')') else { break };
        out.push(Citation::Link(after[..end].to_owned()));
        rest = &after[end..];
    }
    // Backticked spans: every other backtick opens one.
    let mut parts = line.split('`');
    parts.next();
    while let (Some(span), Some(after)) = (parts.next(), parts.clone().next()) {
        if span.ends_with(".md") && !span.contains(char::is_whitespace) {
            out.push(Citation::Path(span.to_owned(), section_number(after)));
        }
        parts.next();
    }
    out
}

/// Why a citation does not resolve, or `None` when it does. `file` is the citing file.
fn broken(file: &Path, citation: &Citation) -> Option<String> {
    let (target, anchor, section) = match citation {
        Citation::Link(link) => {
            if link.contains("://") || link.starts_with("mailto:") {
                return None;
            }
            let (path, anchor) = match link.split_once('#') {
                Some((path, anchor)) => (path, Some(anchor)),
                None => (link.as_str(), None),
            };
            let target = if path.is_empty() {
                file.to_owned()
            } else {
                file.parent().expect("a file has a directory").join(path)
            };
            (target, anchor, None)
        }
        Citation::Path(path, section) => (root().join(path), None, *section),
    };
    if !target.exists() {
        return Some(format!("{} does not exist", target.display()));
    }
    if anchor.is_none() && section.is_none() {
        return None;
    }
    let text = std::fs::read_to_string(&target).ok()?;
    let headings = headings(&text);
    if let Some(anchor) = anchor
        && !headings.iter().any(|h| slug(h) == anchor)
    {
        return Some(format!("{} has no heading #{anchor}", target.display()));
    }
    if let Some(n) = section
        && !headings.iter().any(|h| h.starts_with(&format!("{n}.")))
    {
        return Some(format!("{} has no section {n}", target.display()));
    }
    None
}

/// Every broken citation of `text` (read from `file`), as `file:line: what`.
fn check(file: &Path, text: &str) -> Vec<String> {
    let mut fenced = false;
    let mut problems = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        for why in outside_citations(line) {
            problems.push(format!(
                "{}:{}: {why}",
                file.strip_prefix(root()).unwrap_or(file).display(),
                i + 1
            ));
        }
        for citation in citations(line) {
            if let Some(why) = broken(file, &citation) {
                problems.push(format!(
                    "{}:{}: {citation:?}: {why}",
                    file.strip_prefix(root()).unwrap_or(file).display(),
                    i + 1
                ));
            }
        }
    }
    problems
}

#[test]
fn every_citation_in_the_docs_points_at_a_file_and_section_of_the_repository() {
    let mut problems = Vec::new();
    let mut cited = 0;
    for file in documents() {
        let text = std::fs::read_to_string(&file)
            .unwrap_or_else(|e| panic!("{}: cannot read: {e}", file.display()));
        cited += text.lines().map(|l| citations(l).len()).sum::<usize>();
        problems.extend(check(&file, &text));
    }
    assert!(
        cited > 50,
        "only {cited} citations found: is the parser broken?"
    );
    assert!(
        problems.is_empty(),
        "{} broken citations:\n{}",
        problems.len(),
        problems.join("\n")
    );
}

#[test]
fn no_code_comment_cites_a_file_outside_the_repository_or_a_missing_one() {
    let mut problems = Vec::new();
    let mut files = 0;
    for file in rust_files() {
        // This file's own comments describe the citations it checks.
        if file.ends_with("tests/docs_links.rs") {
            continue;
        }
        let text = std::fs::read_to_string(&file)
            .unwrap_or_else(|e| panic!("{}: cannot read: {e}", file.display()));
        files += 1;
        problems.extend(check_code(&file, &text));
    }
    assert!(
        files > 100,
        "only {files} Rust files found: is the walk broken?"
    );
    assert!(
        problems.is_empty(),
        "{} code comments cite what the repository does not hold:\n{}",
        problems.len(),
        problems.join("\n")
    );
}

#[test]
fn the_comment_checker_flags_outside_and_missing_files_and_reads_only_comments() {
    let file = root().join("shared/src/lib.rs");
    let text = "/// As `shared/style.md` §1 says.\n\
                let path = \"/work/shared\"; // see `docs/no-such-file.md`\n\
                //! Fine: `docs/method.md` §4, `out/results.md`, [`Model`](crate::model::Model).\n\
                let s = \"// `docs/no-such-file.md` in a string\";\n\
                // From ../shared/spec/theory.md.\n";
    let problems = check_code(&file, text);
    assert_eq!(problems.len(), 5, "{problems:#?}");
    let has = |line: &str, what: &str| {
        problems
            .iter()
            .any(|p| p.starts_with(&format!("shared/src/lib.rs:{line}:")) && p.contains(what))
    };
    assert!(has("1", "`shared/style.md`, outside"), "{problems:#?}");
    assert!(has("1", "style.md does not exist"), "{problems:#?}");
    assert!(has("2", "no-such-file.md does not exist"), "{problems:#?}");
    assert!(has("5", "`../shared`, outside"), "{problems:#?}");
    assert!(has("5", "`shared/spec/`, outside"), "{problems:#?}");
}

#[test]
fn the_checker_flags_missing_files_anchors_and_sections() {
    let file = root().join("docs/models.md");
    let text = "See `theory.md` §1 and [the models](models.md#no-such-heading).\n\
                ```\n`inside-a-code-block.md`\n```\n\
                Fine: `docs/method.md` §4, [here](method.md#1-system-class-paper), \
                `docs/benchmark-systems.md`; not fine: `docs/method.md` §9.\n";
    let problems = check(&file, text);
    assert_eq!(problems.len(), 3, "{problems:#?}");
    let has = |line: &str, what: &str| {
        problems
            .iter()
            .any(|p| p.starts_with(&format!("docs/models.md:{line}:")) && p.contains(what))
    };
    assert!(has("1", "theory.md\", Some(1)): "), "{problems:#?}");
    assert!(has("1", "has no heading #no-such-heading"), "{problems:#?}");
    assert!(has("5", "has no section 9"), "{problems:#?}");
}

#[test]
fn headings_become_github_anchors() {
    assert_eq!(slug("1. System class [paper]"), "1-system-class-paper");
    assert_eq!(
        slug("4. Feedforward by servo-constraints [paper + derived + design]"),
        "4-feedforward-by-servo-constraints-paper--derived--design"
    );
}
