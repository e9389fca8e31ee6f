//! Docs that cannot drift: the config reference and the schema name the same keys, every
//! preset and suite file is listed, every relative link in README.md and docs/ resolves, and
//! every repository file that nerf-cli's `--help` texts name exists.

use std::collections::BTreeSet;
use std::path::PathBuf;

use nerf_core::config::RunConfig;
use nerf_tests::{files_under, repo_root};

fn read(rel: &str) -> String {
    std::fs::read_to_string(repo_root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// Every key of the schema, dotted (`model.ngp.levels`).
fn schema_keys() -> BTreeSet<String> {
    fn walk(t: &toml::Table, prefix: &str, out: &mut BTreeSet<String>) {
        for (k, v) in t {
            let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            match v {
                toml::Value::Table(sub) => walk(sub, &p, out),
                _ => {
                    out.insert(p);
                }
            }
        }
    }
    let mut keys = BTreeSet::new();
    walk(&toml::Table::try_from(RunConfig::default()).expect("table"), "", &mut keys);
    keys
}

/// The keys the reference's tables document: the first cell of each row, `| \`key\` |`.
fn documented_keys(doc: &str) -> BTreeSet<String> {
    doc.lines()
        .filter_map(|l| l.strip_prefix("| `"))
        .filter_map(|l| l.split_once("` |"))
        .map(|(k, _)| k.to_owned())
        .filter(|k| !k.contains('/') && !k.ends_with(".toml"))
        .collect()
}

#[test]
fn every_documented_key_exists_in_the_schema() {
    let doc = read("configs/README.md");
    let schema = schema_keys();
    let documented = documented_keys(&doc);
    assert!(documented.len() > 50, "the reference's key rows were not found: {documented:?}");
    let unknown: Vec<&String> = documented.iter().filter(|k| !schema.contains(*k)).collect();
    assert!(unknown.is_empty(), "configs/README.md documents keys the schema does not have: {unknown:?}");
    let missing: Vec<&String> = schema.iter().filter(|k| !documented.contains(*k)).collect();
    assert!(missing.is_empty(), "configs/README.md does not document: {missing:?}");
}

#[test]
fn every_preset_and_suite_file_is_listed_in_the_reference() {
    let doc = read("configs/README.md");
    let presets = doc.split("## Presets here").nth(1).expect("a '## Presets here' section");
    let mut missing = Vec::new();
    for sub in ["", "bench/", "sweeps/"] {
        let dir = repo_root().join("configs").join(sub);
        for entry in std::fs::read_dir(&dir).expect("configs") {
            let path = entry.expect("entry").path();
            if path.extension().is_some_and(|e| e == "toml") {
                let name = format!("{sub}{}", path.file_name().and_then(|n| n.to_str()).expect("name"));
                if !presets.contains(&format!("`{name}`")) {
                    missing.push(name);
                }
            }
        }
    }
    assert!(missing.is_empty(), "configs/README.md's presets table does not list {missing:?}");
}

/// The Markdown files the links are checked in: README.md, configs/README.md, docs/**.
fn markdown_files() -> Vec<PathBuf> {
    let root = repo_root();
    let mut files = vec![root.join("README.md"), root.join("configs/README.md"), root.join("bench/README.md")];
    files.retain(|f| f.is_file());
    files.extend(files_under(&root.join("docs"), &["md"]));
    files
}

/// The targets of the inline links `[text](target)` and images `![alt](target)` of `text`.
fn link_targets(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        if let Some(end) = rest.find(')') {
            let target = rest[..end].split_whitespace().next().unwrap_or("");
            out.push(target.to_owned());
            rest = &rest[end..];
        }
    }
    out
}

#[test]
fn every_relative_link_in_the_docs_resolves() {
    let mut broken = Vec::new();
    let mut checked = 0;
    for file in markdown_files() {
        let text = std::fs::read_to_string(&file).expect("read");
        for target in link_targets(&text) {
            if target.is_empty() || target.starts_with('#') || target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            let path = target.split('#').next().unwrap_or("");
            let resolved = file.parent().expect("parent").join(path);
            checked += 1;
            if !resolved.exists() {
                broken.push(format!("{}: {target}", file.strip_prefix(repo_root()).unwrap_or(&file).display()));
            }
        }
    }
    assert!(checked > 30, "only {checked} relative links found");
    assert!(broken.is_empty(), "links that resolve to nothing: {broken:#?}");
}

/// Repository paths (`configs/…`, `docs/…`, `bench/…`) named in `text`.
fn repo_paths(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for prefix in ["configs/", "docs/", "bench/"] {
        let mut rest = text;
        while let Some(i) = rest.find(prefix) {
            let before = rest[..i].chars().last();
            let tail = &rest[i..];
            let end = tail.find(|c: char| !(c.is_ascii_alphanumeric() || "/._-".contains(c))).unwrap_or(tail.len());
            let path = tail[..end].trim_end_matches('.');
            // A path inside another (`shared/docs/x`) or a bare folder is not a file name.
            if !before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '/' || c == '_') && path.contains('.') {
                out.push(path.to_owned());
            }
            rest = &tail[end..];
        }
    }
    out
}

#[test]
fn every_file_the_help_texts_name_exists() {
    use clap::CommandFactory;
    fn walk(cmd: &mut clap::Command, out: &mut String) {
        out.push_str(&cmd.render_long_help().to_string());
        for sub in cmd.get_subcommands_mut() {
            walk(sub, out);
        }
    }
    let mut text = String::new();
    walk(&mut nerf_cli::Cli::command(), &mut text);
    assert!(text.contains("fit"), "the help texts were not rendered");
    let named = repo_paths(&text);
    assert!(!named.is_empty(), "no file named in the help texts");
    let missing: Vec<&String> = named.iter().filter(|p| !repo_root().join(p).exists()).collect();
    assert!(missing.is_empty(), "--help names files that do not exist: {missing:?}");
}

#[test]
fn the_link_and_path_scanners_find_what_they_are_given() {
    assert_eq!(
        link_targets("see [a](docs/x.md#y) and ![b](p.png \"t\"), [c](https://e)"),
        ["docs/x.md#y", "p.png", "https://e"]
    );
    assert_eq!(repo_paths("(configs/README.md for every key) and docs/cli.md."), ["configs/README.md", "docs/cli.md"]);
    assert!(repo_paths("../shared/docs/x.md configs/bench/").is_empty());
    assert_eq!(
        documented_keys("| `a.b` | 1 |\n| `x.toml` | preset |\n| key | default |"),
        BTreeSet::from(["a.b".to_owned()])
    );
}
