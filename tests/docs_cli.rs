//! README.md against the command line: every subcommand and every flag of the user's commands
//! is in README.md, in a passage about that command, every flag README.md names is accepted by
//! a command, and the keys of
//! summary.json are the ones README.md lists. Read from `--help` and from a real summary, so
//! that a flag or key added to the code without the docs, or left in the docs after the code
//! dropped it, fails here.

mod common;

use std::collections::BTreeSet;
use std::path::PathBuf;

use common::{funnelrt, text};

/// The subcommands a user types (the process and bridge subcommands are documented in
/// docs/protocol.md and docs/deployment.md; their flags still count as accepted).
const USER_COMMANDS: [&str; 9] = [
    "simulate",
    "run",
    "feedforward",
    "results",
    "rate-sweep",
    "coverage",
    "robustness",
    "sweep",
    "monitor",
];

/// Flags README.md gives to cargo or to a bench (`cargo bench --bench latency -- --quick`),
/// not to funnelrt, and `--help`, which every command takes.
const OTHER_FLAGS: [&str; 6] = [
    "--release",
    "--workspace",
    "--bench",
    "--test",
    "--quick",
    "--help",
];

fn readme() -> String {
    std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap()
}

/// Every `--flag` token of `text` (letters, digits and dashes after two dashes).
fn flags_in(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let bytes = text.as_bytes();
    let mut i = 0;
    while let Some(at) = text[i..].find("--") {
        let start = i + at;
        let mut end = start + 2;
        while end < bytes.len() && (bytes[end].is_ascii_alphanumeric() || bytes[end] == b'-') {
            end += 1;
        }
        let before_ok =
            start == 0 || !(bytes[start - 1].is_ascii_alphanumeric() || bytes[start - 1] == b'-');
        if before_ok && end > start + 2 && bytes[start + 2].is_ascii_lowercase() {
            out.insert(text[start..end].trim_end_matches('-').to_string());
        }
        i = end.max(start + 2);
    }
    out
}

/// The flags `funnelrt <command> --help` lists (its option lines), without --help/--version.
fn flags_of(command: &str) -> BTreeSet<String> {
    let out = funnelrt(&[command, "--help"]);
    assert!(
        out.status.success(),
        "{command} --help: {}",
        text(&out.stderr)
    );
    text(&out.stdout)
        .lines()
        .filter_map(|l| {
            let l = l.trim_start();
            let l = l
                .strip_prefix("-")
                .filter(|r| r.len() > 2 && r.as_bytes()[1] == b',')
                .map_or(l, |r| r[2..].trim_start());
            l.starts_with("--")
                .then(|| l.split([' ', '=', '<', '[']).next().unwrap().to_string())
        })
        .filter(|f| f != "--help" && f != "--version")
        .collect()
}

/// The passages of `readme` about `funnelrt <command>`: from each place that names it to the
/// next place that names another user command, or to the next heading. A flag of `command`
/// must appear in one of them, so that a flag documented only beside another command (where a
/// reader of `command` would not look) counts as missing.
fn regions_of(readme: &str, command: &str) -> String {
    let names = |c: &str, at: usize| {
        let key = format!("funnelrt {c}");
        readme[at..].starts_with(&key)
            && !readme[at + key.len()..]
                .starts_with(|ch: char| ch.is_ascii_alphanumeric() || ch == '-')
    };
    let starts: Vec<usize> = readme.match_indices("funnelrt ").map(|(i, _)| i).collect();
    let mut out = String::new();
    for (k, &at) in starts.iter().enumerate() {
        if !names(command, at) {
            continue;
        }
        let next_command = starts[k + 1..]
            .iter()
            .copied()
            .find(|&b| USER_COMMANDS.iter().any(|&o| o != command && names(o, b)))
            .unwrap_or(readme.len());
        let next_heading = readme[at..].find("\n#").map_or(readme.len(), |h| at + h);
        out.push_str(&readme[at..next_command.min(next_heading)]);
        out.push('\n');
    }
    out
}

fn subcommands() -> Vec<String> {
    let out = funnelrt(&["--help"]);
    let help = text(&out.stdout);
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|c| c != "help")
        .collect()
}

#[test]
fn every_command_and_flag_is_in_the_readme_and_every_flag_it_names_exists() {
    let readme = readme();
    let mut problems = Vec::new();
    let commands = subcommands();
    let named = flags_in(&readme);
    for c in USER_COMMANDS {
        assert!(
            commands.iter().any(|k| k == c),
            "no subcommand {c}: {commands:?}"
        );
        if !readme.contains(&format!("funnelrt {c}")) {
            problems.push(format!("README.md never names `funnelrt {c}`"));
        }
        let about_c = flags_in(&regions_of(&readme, c));
        for f in flags_of(c) {
            if !named.contains(&f) {
                problems.push(format!("README.md lacks `funnelrt {c} {f}`"));
            } else if !about_c.contains(&f) {
                problems.push(format!(
                    "README.md names {f} only where it speaks of another command, never in \
                     a passage about `funnelrt {c}`"
                ));
            }
        }
    }
    let mut accepted: BTreeSet<String> = OTHER_FLAGS.iter().map(|f| f.to_string()).collect();
    for c in &commands {
        accepted.extend(flags_of(c));
    }
    for f in &named {
        if !accepted.contains(f) {
            problems.push(format!("README.md names {f}, which no command accepts"));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_summary_keys_are_the_ones_the_readme_lists() {
    let dir = common::out_dir("docs_cli_summary");
    let out = funnelrt(&[
        "simulate",
        "scenarios/a1.toml",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "simulate --json prints JSON only: {e}\n{}",
            text(&out.stdout)
        )
    });
    let keys: BTreeSet<String> = summary.as_object().unwrap().keys().cloned().collect();
    // The README's `summary.json` item: every backticked name in it up to the next item.
    let readme = readme();
    let item = readme
        .split("- `summary.json` —")
        .nth(1)
        .expect("README.md has a `summary.json` item")
        .split("\n- ")
        .next()
        .unwrap();
    let listed: BTreeSet<String> = item
        .split('`')
        .skip(1)
        .step_by(2)
        .filter(|w| {
            w.chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        })
        .map(str::to_string)
        .collect();
    let missing: Vec<_> = keys.difference(&listed).collect();
    let unknown: Vec<_> = listed.difference(&keys).collect();
    assert!(
        missing.is_empty() && unknown.is_empty(),
        "summary.json keys missing from README.md: {missing:?}; listed there but not in \
         summary.json: {unknown:?}"
    );
}

/// Every key path of `value` below `path`: objects by their keys, lists of objects as `.[]`,
/// each with whether it is a leaf that hides keys (null or an empty list).
fn key_paths(value: &serde_json::Value, path: &str, out: &mut Vec<(String, bool)>) {
    use serde_json::Value;
    match value {
        Value::Object(map) => {
            for (k, v) in map {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                key_paths(v, &p, out);
                out.push((p, v.is_null() || v.as_array().is_some_and(|a| a.is_empty())));
            }
        }
        Value::Array(items) if items.first().is_some_and(Value::is_object) => {
            for item in items {
                key_paths(item, &format!("{path}.[]"), out);
            }
        }
        _ => {}
    }
}

#[test]
fn every_nested_summary_key_is_in_docs_summary_md_and_every_key_it_lists_exists() {
    let dir = common::out_dir("docs_cli_nested");
    let out = funnelrt(&[
        "simulate",
        "scenarios/b-mismatch.toml",
        "--controller",
        "ff+fb",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut seen = Vec::new();
    key_paths(&summary, "", &mut seen);
    let hidden: BTreeSet<&str> = seen
        .iter()
        .filter(|(_, h)| *h)
        .map(|(p, _)| p.as_str())
        .collect();
    let seen: BTreeSet<&str> = seen.iter().map(|(p, _)| p.as_str()).collect();
    let doc =
        std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/summary.md"))
            .unwrap();
    // The first column of each table row: `| `key` | …`.
    let listed: BTreeSet<&str> = doc
        .lines()
        .filter_map(|l| l.strip_prefix("| `")?.split('`').next())
        .collect();
    let mut problems = Vec::new();
    for p in &seen {
        // An object is documented by its keys; its own row is optional.
        let is_object = seen.iter().any(|q| {
            q.strip_prefix(p)
                .is_some_and(|r| r.starts_with('.') && !hidden.contains(p))
        });
        if !listed.contains(p) && !is_object {
            problems.push(format!(
                "summary.json has `{p}`, docs/summary.md does not list it"
            ));
        }
    }
    for p in &listed {
        let below_hidden = hidden
            .iter()
            .any(|h| p.strip_prefix(h).is_some_and(|r| r.starts_with('.')));
        if !seen.contains(p) && !below_hidden {
            problems.push(format!(
                "docs/summary.md lists `{p}`, which the B-mismatch ff+fb summary.json lacks"
            ));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
