//! scenarios/README.md against the loader: every field the loader accepts in a section is in
//! that section's table, and every field a table names is accepted. The loader's own list is
//! read from its refusal of an unknown field ("unknown field `x`, expected one of `a`, `b`"),
//! so a field added to the code without the docs, or documented without the code, fails here.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use funnelrt_shared::scenario::Scenario;

const UNKNOWN: &str = "zz_not_a_field";

fn repo(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(path)
}

/// The field tables of scenarios/README.md, each under its label: the first backticked text of
/// the heading or the paragraph opening line that precedes it (`[funnel]`, `model = "car"`,
/// `[[plant.disturbance]]`), or `top` for "## Top level".
fn documented() -> Vec<(String, BTreeSet<String>)> {
    let text = std::fs::read_to_string(repo("scenarios/README.md")).unwrap();
    let mut label = String::new();
    let mut tables: Vec<(String, BTreeSet<String>)> = Vec::new();
    let mut in_rows = false;
    let mut prev_blank = true;
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("| `") {
            let name = rest.split('`').next().unwrap().to_string();
            if !in_rows {
                tables.push((label.clone(), BTreeSet::new()));
                in_rows = true;
            }
            tables.last_mut().unwrap().1.insert(name);
            continue;
        }
        in_rows = false;
        let opens_paragraph = std::mem::replace(&mut prev_blank, line.trim().is_empty());
        if line == "## Top level" {
            label = "top".into();
        } else if (line.starts_with("## ") || (opens_paragraph && line.starts_with('`')))
            && let Some(tick) = line.split('`').nth(1)
        {
            label = tick.to_string();
        }
    }
    // The table of the files (`a1.toml`, …) stands under "## The files": no label, no fields.
    tables.retain(|(label, _)| !label.is_empty());
    tables
}

/// The fields the loader accepts in `section` (a path of table names; `[[..]]` sections are an
/// array of one table), from its refusal of an unknown field there in the shipped `file`.
fn accepted(file: &str, section: &[&str], array: bool) -> BTreeSet<String> {
    let text = std::fs::read_to_string(repo("scenarios").join(file)).unwrap();
    let mut doc: toml::Table = toml::from_str(&text).unwrap();
    let mut table = &mut doc;
    for (i, name) in section.iter().enumerate() {
        let last = i + 1 == section.len();
        if array && last {
            let mut entry = toml::Table::new();
            entry.insert(UNKNOWN.into(), toml::Value::Integer(1));
            table.insert((*name).into(), toml::Value::Array(vec![entry.into()]));
            break;
        }
        table = table
            .entry(name.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .unwrap();
    }
    if !array {
        table.insert(UNKNOWN.into(), toml::Value::Integer(1));
    }
    let poked = toml::to_string(&doc).unwrap();
    let err = Scenario::parse(&poked, Path::new("docs-check.toml"))
        .expect_err("an unknown field is refused")
        .to_string();
    let fields = listed_after(&err, "expected");
    assert!(
        !fields.is_empty() && err.contains(UNKNOWN),
        "{file} {section:?}: {err}"
    );
    fields
}

/// The backticked names of a refusal after `marker` ("expected one of `a`, `b`").
fn listed_after(err: &str, marker: &str) -> BTreeSet<String> {
    err.split_once(marker)
        .unwrap_or_else(|| panic!("no list after `{marker}` in `{err}`"))
        .1
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

/// The values of `model` the loader accepts, from its refusal of an unknown one ("expected a
/// string, one of `car`, `fivebar`").
fn models() -> BTreeSet<String> {
    let text = std::fs::read_to_string(repo("scenarios/a1.toml")).unwrap();
    let mut doc: toml::Table = toml::from_str(&text).unwrap();
    doc.insert("model".into(), toml::Value::String(UNKNOWN.into()));
    let err = Scenario::parse(
        &toml::to_string(&doc).unwrap(),
        Path::new("docs-check.toml"),
    )
    .expect_err("an unknown model is refused")
    .to_string();
    let models = listed_after(&err, "one of");
    assert!(
        models.contains("car") && models.contains("fivebar"),
        "{err}"
    );
    models
}

/// The problems with `model = "PATH.xml"` and `[params]`: the shipped file scenario without
/// `[params]` loads, the same with a `[params]` section is refused naming `[params]`, and
/// scenarios/README.md says the section is absent for a mechanism file.
fn file_model_params_refused() -> Vec<String> {
    let path = repo("scenarios/b-mismatch-file.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut problems = Vec::new();
    if let Err(e) = Scenario::parse(&text, &path) {
        problems.push(format!("scenarios/b-mismatch-file.toml does not load: {e}"));
    }
    let with_params = format!("{text}\n[params]\nk = 1.0\n");
    match Scenario::parse(&with_params, &path) {
        Ok(_) => problems.push("a mechanism file scenario with [params] is accepted".into()),
        Err(e) if !e.to_string().contains("[params]") => problems.push(format!(
            "[params] with a mechanism file refused without naming it: {e}"
        )),
        Err(_) => {}
    }
    let readme = std::fs::read_to_string(repo("scenarios/README.md")).unwrap();
    if !readme.contains("absent for a mechanism file") {
        problems.push(
            "scenarios/README.md does not say [params] is absent for a mechanism file".into(),
        );
    }
    problems
}

#[test]
fn every_scenario_field_of_the_loader_is_documented_and_every_documented_field_exists() {
    // (label in scenarios/README.md, shipped file, section, whether an array of tables)
    // Fields that are sections of their own, documented under their own label.
    let subsections: [(&str, &[&str]); 3] = [
        (
            "top",
            &[
                "params",
                "rest",
                "reference",
                "funnel",
                "control",
                "plant",
                "sweep",
            ],
        ),
        ("[control]", &["adaptive_bias", "lqr"]),
        ("[plant]", &["disturbance", "noise"]),
    ];
    let sections: [(&str, &str, &[&str], bool); 14] = [
        ("top", "a1.toml", &[], false),
        ("model = \"car\"", "a1.toml", &["params"], false),
        ("model = \"fivebar\"", "b-nominal.toml", &["params"], false),
        ("[rest]", "b-nominal.toml", &["rest"], false),
        ("kind = \"cosine\"", "a1.toml", &["reference"], false),
        (
            "kind = \"rest-to-rest\"",
            "b-nominal.toml",
            &["reference"],
            false,
        ),
        ("[funnel]", "a1.toml", &["funnel"], false),
        ("[control]", "a1.toml", &["control"], false),
        (
            "[control.adaptive_bias]",
            "b-nominal.toml",
            &["control", "adaptive_bias"],
            false,
        ),
        ("[control.lqr]", "a1.toml", &["control", "lqr"], false),
        ("[plant]", "a1.toml", &["plant"], false),
        (
            "[[plant.disturbance]]",
            "a1.toml",
            &["plant", "disturbance"],
            true,
        ),
        ("[plant.noise]", "a1.toml", &["plant", "noise"], false),
        ("[sweep]", "b-mismatch.toml", &["sweep", "moderate"], false),
    ];
    let docs = documented();
    let mut problems = Vec::new();
    for (label, file, section, array) in sections {
        let mut code = accepted(file, section, array);
        if let Some((_, subs)) = subsections.iter().find(|(l, _)| *l == label) {
            for sub in *subs {
                assert!(code.remove(*sub), "{label}: `{sub}` is no longer a section");
            }
        }
        let Some((_, doc)) = docs.iter().find(|(l, _)| l == label) else {
            problems.push(format!("scenarios/README.md has no table for {label}"));
            continue;
        };
        for f in code.difference(doc) {
            problems.push(format!(
                "{label}: `{f}` is accepted but not in scenarios/README.md"
            ));
        }
        for f in doc.difference(&code) {
            problems.push(format!(
                "{label}: `{f}` is documented but the loader refuses it"
            ));
        }
    }
    let checked: BTreeSet<&str> = sections.iter().map(|s| s.0).collect();
    // Every model the loader accepts has its `[params]` table checked above: a model added to
    // the code comes with its own row in `sections` and its table in scenarios/README.md.
    for model in models() {
        let label = format!("model = \"{model}\"");
        if model == "PATH.xml" {
            // A mechanism file holds its own parameters: the loader must refuse a `[params]`
            // section with it, as the docs say, rather than read fields nobody checks.
            problems.extend(file_model_params_refused());
            continue;
        }
        if !checked.contains(label.as_str()) {
            problems.push(format!(
                "the loader accepts {label}, whose [params] fields are not checked here"
            ));
        }
    }
    for (label, _) in &docs {
        if !checked.contains(label.as_str()) {
            problems.push(format!(
                "scenarios/README.md: table under {label} is not checked"
            ));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
