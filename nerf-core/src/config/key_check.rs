//! Checks one TOML document against the schema before it is merged: unknown keys (with a
//! suggestion) and wrong types, each reported with the file, line and dotted key.

use std::ops::Range;

use toml::de::{DeTable, DeValue};

use crate::config::error::ConfigError;
use crate::config::loader::renamed;
use crate::config::run::RunConfig;
use crate::config::suggest::closest;

/// One key found in a document.
#[derive(Debug, Clone)]
pub(crate) struct KeyInfo {
    pub path: String,
    pub line: usize,
    pub value_span: Range<usize>,
}

/// 1-based line of a byte offset.
pub(crate) fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end].iter().filter(|&&b| b == b'\n').count() + 1
}

/// The schema as a TOML table: every valid key with its default.
pub(crate) fn schema() -> toml::Table {
    toml::Table::try_from(RunConfig::default()).expect("the default config serialises to a table")
}

/// The schema, built once.
fn root_schema() -> &'static toml::Table {
    static SCHEMA: std::sync::OnceLock<toml::Table> = std::sync::OnceLock::new();
    SCHEMA.get_or_init(schema)
}

/// The schema's table at the dotted `path` (`""`: the top level; empty where there is none).
fn table_at(root: &toml::Table, path: &str) -> toml::Table {
    let mut t = root.clone();
    for part in path.split('.').filter(|p| !p.is_empty()) {
        t = match t.get(part) {
            Some(toml::Value::Table(sub)) => sub.clone(),
            _ => return toml::Table::new(),
        };
    }
    t
}

fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() { name.to_owned() } else { format!("{prefix}.{name}") }
}

fn leaf_paths(table: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (k, v) in table {
        let p = join(prefix, k);
        match v {
            toml::Value::Table(t) => leaf_paths(t, &p, out),
            _ => out.push(p),
        }
    }
}

/// Suggests a valid key for `name` written under `prefix`: a close sibling, or the same name
/// in another section (`lr` at the top level → `train.lr`).
pub(crate) fn suggest(name: &str, siblings: &toml::Table, prefix: &str) -> Option<String> {
    if let Some(s) = closest(name, siblings.keys().map(String::as_str)) {
        return Some(join(prefix, s));
    }
    let mut all = Vec::new();
    leaf_paths(&schema(), "", &mut all);
    all.extend(schema().iter().filter(|(_, v)| v.is_table()).map(|(k, _)| k.clone()));
    all.into_iter().find(|p| p.rsplit('.').next() == Some(name))
}

/// Walks `text`, returning every key (under its current name) with its line, or the first
/// unknown key; a table under a renamed name ([`RENAMED_KEYS`](crate::config::RENAMED_KEYS))
/// adds a warning.
pub(crate) fn walk(text: &str, origin: &str, warnings: &mut Vec<String>) -> Result<Vec<KeyInfo>, ConfigError> {
    let doc =
        DeTable::parse(text).map_err(|e| ConfigError::Syntax { origin: origin.to_owned(), message: e.to_string() })?;
    let mut out = Vec::new();
    walk_table(doc.get_ref(), &schema(), "", text, origin, &mut out, warnings)?;
    Ok(out)
}

fn walk_table(
    table: &DeTable<'_>,
    schema: &toml::Table,
    prefix: &str,
    text: &str,
    origin: &str,
    out: &mut Vec<KeyInfo>,
    warnings: &mut Vec<String>,
) -> Result<(), ConfigError> {
    for (key, value) in table.iter() {
        let written: &str = key.get_ref().as_ref();
        let line = line_of(text, key.span().start);
        let written_path = join(prefix, written);
        // A key renamed into another table is checked against the table its new name lives in
        // (`model.ngp.kernels` is `model.kernels`, a key of `[model]`).
        let moved;
        let (name, path, schema) = match renamed(&written_path) {
            Some(new) => {
                warnings.push(format!(
                    "{origin} line {line}: `{written_path}` is now `{new}`; the old name is read for this release"
                ));
                let (parent, name) = new.rsplit_once('.').unwrap_or(("", new));
                let schema = if parent == prefix {
                    schema
                } else {
                    moved = table_at(root_schema(), parent);
                    &moved
                };
                (name, new.to_owned(), schema)
            }
            None => (written, written_path, schema),
        };
        let leaf = KeyInfo { path: path.clone(), line, value_span: value.span() };
        if prefix.is_empty() && name == "extends" {
            out.push(leaf);
            continue;
        }
        match (schema.get(name), value.get_ref()) {
            (None, _) => {
                return Err(ConfigError::UnknownKey {
                    origin: format!("{origin} line {line}"),
                    key: path,
                    suggestion: suggest(name, schema, prefix),
                });
            }
            (Some(toml::Value::Table(sub)), DeValue::Table(t)) => {
                walk_table(t, sub, &path, text, origin, out, warnings)?;
            }
            _ => out.push(leaf),
        }
    }
    Ok(())
}

/// Deserialises `text` alone into the schema to catch wrong types, naming the key and line.
pub(crate) fn type_check(text: &str, origin: &str, keys: &[KeyInfo]) -> Result<(), ConfigError> {
    let Err(e) = toml::from_str::<RunConfig>(text) else {
        return Ok(());
    };
    let span = e.span().unwrap_or(0..0);
    let key = keys
        .iter()
        .filter(|k| k.value_span.start <= span.start && span.start < k.value_span.end.max(k.value_span.start + 1))
        .min_by_key(|k| k.value_span.len())
        .map(|k| k.path.clone());
    let line = line_of(text, span.start);
    match key {
        Some(key) => Err(ConfigError::WrongType {
            origin: format!("{origin} line {line}"),
            key,
            message: e.message().to_owned(),
        }),
        None => Err(ConfigError::Syntax { origin: format!("{origin} line {line}"), message: e.message().to_owned() }),
    }
}
