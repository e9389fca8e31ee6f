//! Loading: file → unknown-key and type checks → `extends` base merged under it → `--set`
//! overrides → defaults for absent keys → semantic validation.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::config::error::ConfigError;
use crate::config::key_check::{self, schema, suggest};
use crate::config::run::RunConfig;
use crate::config::validate::validate;

/// Keys renamed in this release: a table or key written under the old dotted name is read as
/// the new one, with a warning. The old names go in the next release.
pub const RENAMED_KEYS: &[(&str, &str)] =
    &[("model.wild", "model.nerfw"), ("model.nerf.kernels", "model.kernels"), ("model.ngp.kernels", "model.kernels")];

/// The current name of a renamed table `path`, if it is one.
pub(crate) fn renamed(path: &str) -> Option<&'static str> {
    RENAMED_KEYS.iter().find(|(old, _)| *old == path).map(|(_, new)| *new)
}

/// `key` with a renamed table prefix replaced by its current name.
fn current_key(key: &str) -> Option<String> {
    RENAMED_KEYS.iter().find_map(|(old, new)| {
        key.strip_prefix(old).filter(|rest| rest.is_empty() || rest.starts_with('.')).map(|rest| format!("{new}{rest}"))
    })
}

/// Moves tables and keys written under renamed names to their current names. A method's key
/// folded into one shared key (`model.ngp.kernels` → `model.kernels`) is taken from the method
/// the same file selects (`model.kind`), so a resolved config that holds both method tables
/// keeps its own method's value; in a file that selects none, the last in [`RENAMED_KEYS`] wins.
fn rename_tables(table: &mut toml::Table) {
    let kind = table.get("model").and_then(|m| m.get("kind")).and_then(toml::Value::as_str).map(str::to_owned);
    for (old, new) in RENAMED_KEYS {
        let (old_parts, new_parts): (Vec<&str>, Vec<&str>) = (old.split('.').collect(), new.split('.').collect());
        let Some((old_last, old_parents)) = old_parts.split_last() else { continue };
        let mut parent = Some(&mut *table);
        for p in old_parents {
            parent = parent.and_then(|t| t.get_mut(*p)).and_then(toml::Value::as_table_mut);
        }
        let Some(value) = parent.and_then(|t| t.remove(*old_last)) else { continue };
        let method = old.strip_prefix("model.").and_then(|rest| rest.split_once('.')).map(|(m, _)| m);
        let folded = old_parts.len() == 3 && new_parts.len() == 2;
        if folded && kind.is_some() && method != kind.as_deref() {
            continue;
        }
        insert_path(table, &new_parts, value);
    }
}

/// A resolved config and where each value came from.
#[derive(Debug, Clone)]
pub struct LoadedConfig {
    pub config: RunConfig,
    /// The files read, leaf first, then its `extends` chain.
    pub files: Vec<PathBuf>,
    /// Deprecated spellings that were read (each names the file and line, or the `--set`).
    pub warnings: Vec<String>,
    origins: BTreeMap<String, String>,
}

impl LoadedConfig {
    /// Where `key` (dotted) was set: `"FILE line N"`, `"--set ..."` or `"default"`.
    pub fn origin(&self, key: &str) -> String {
        self.origins.get(key).cloned().unwrap_or_else(|| "default".to_owned())
    }

    /// The resolved config as TOML (every key, `extends` and `--set` applied).
    pub fn to_toml(&self) -> String {
        self.config.to_toml()
    }
}

impl RunConfig {
    /// The config as TOML, every key written out.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a config always serialises")
    }

    /// [`RunConfig::hash`] as 16 hex digits, as checkpoints and summaries store it.
    pub fn hash_hex(&self) -> String {
        format!("{:016x}", self.hash())
    }

    /// FNV-1a 64 hash of [`RunConfig::to_toml`]: identifies a resolved config in checkpoints.
    pub fn hash(&self) -> u64 {
        fnv1a(&self.to_toml())
    }
}

/// FNV-1a 64 of `text`'s bytes ([`RunConfig::hash`] is that of its TOML; a checkpoint checks
/// the config text it stores against the hash it stores with it).
pub fn fnv1a(text: &str) -> u64 {
    fnv1a_bytes(text.as_bytes())
}

/// FNV-1a 64 of `bytes`: the one hash of configs and checkpoint files.
pub fn fnv1a_bytes(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3))
}

/// Loads `path`, resolving `extends` and applying `sets` (`KEY=VALUE`, dotted keys, TOML values;
/// a value that is not valid TOML is taken as a string).
pub fn load_config(path: &Path, sets: &[String]) -> Result<LoadedConfig, ConfigError> {
    let mut files = Vec::new();
    let mut origins = BTreeMap::new();
    let mut warnings = Vec::new();
    let table = load_file(path, &mut files, &mut origins, &mut warnings)?;
    finish(table, files, origins, warnings, sets)
}

/// Loads a config from text (`name` labels errors; `extends` is relative to the working
/// directory).
pub fn load_config_str(text: &str, name: &str, sets: &[String]) -> Result<LoadedConfig, ConfigError> {
    let mut files = Vec::new();
    let mut origins = BTreeMap::new();
    let mut warnings = Vec::new();
    let table = load_text(text, name, Path::new("."), &mut files, &mut origins, &mut warnings)?;
    finish(table, files, origins, warnings, sets)
}

fn finish(
    mut table: toml::Table,
    files: Vec<PathBuf>,
    mut origins: BTreeMap<String, String>,
    mut warnings: Vec<String>,
    sets: &[String],
) -> Result<LoadedConfig, ConfigError> {
    for arg in sets {
        apply_set(&mut table, arg, &mut origins, &mut warnings)?;
    }
    let config: RunConfig = toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| ConfigError::Syntax {
        origin: "merged config".into(),
        message: e.message().to_owned(),
    })?;
    validate(&config, &|key| origins.get(key).cloned().unwrap_or_else(|| "default".to_owned()))?;
    Ok(LoadedConfig { config, files, warnings, origins })
}

fn load_file(
    path: &Path,
    files: &mut Vec<PathBuf>,
    origins: &mut BTreeMap<String, String>,
    warnings: &mut Vec<String>,
) -> Result<toml::Table, ConfigError> {
    let canonical = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
    if files.iter().any(|f| f.canonicalize().map(|c| c == canonical).unwrap_or(false)) {
        let origin = files.last().map(|f| f.display().to_string()).unwrap_or_default();
        return Err(ConfigError::ExtendsCycle { origin, path: path.to_path_buf() });
    }
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: path.to_path_buf(), source })?;
    files.push(path.to_path_buf());
    let base_dir = path.parent().unwrap_or(Path::new("."));
    load_text(&text, &path.display().to_string(), base_dir, files, origins, warnings)
}

fn load_text(
    text: &str,
    name: &str,
    base_dir: &Path,
    files: &mut Vec<PathBuf>,
    origins: &mut BTreeMap<String, String>,
    warnings: &mut Vec<String>,
) -> Result<toml::Table, ConfigError> {
    let keys = key_check::walk(text, name, warnings)?;
    key_check::type_check(text, name, &keys)?;
    let mut table: toml::Table =
        toml::from_str(text).map_err(|e| ConfigError::Syntax { origin: name.to_owned(), message: e.to_string() })?;
    let mut merged = match table.remove("extends") {
        Some(toml::Value::String(base)) if !base.is_empty() => {
            load_file(&base_dir.join(base), files, origins, warnings)?
        }
        _ => toml::Table::new(),
    };
    rename_tables(&mut table);
    for k in keys.iter().filter(|k| k.path != "extends") {
        origins.insert(k.path.clone(), format!("{name} line {}", k.line));
    }
    deep_merge(&mut merged, table);
    Ok(merged)
}

/// Overlays `top` on `base`: tables merge key by key, anything else replaces.
fn deep_merge(base: &mut toml::Table, top: toml::Table) {
    for (k, v) in top {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(t)) => deep_merge(b, t),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// A `--set` value: TOML if it parses as one (`500`, `1e-3`, `"wgpu"`, `true`), else a string.
fn parse_value(raw: &str) -> toml::Value {
    let raw = raw.trim();
    match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(raw.to_owned())),
        Err(_) => toml::Value::String(raw.to_owned()),
    }
}

fn apply_set(
    table: &mut toml::Table,
    arg: &str,
    origins: &mut BTreeMap<String, String>,
    warnings: &mut Vec<String>,
) -> Result<(), ConfigError> {
    let bad = |message: &str| ConfigError::BadSet { arg: arg.to_owned(), message: message.to_owned() };
    let Some((key, raw)) = arg.split_once('=') else {
        return Err(bad("expected KEY=VALUE, for example train.steps=500"));
    };
    let current = current_key(key.trim());
    if let Some(new) = &current {
        warnings.push(format!("--set {arg}: `{}` is now `{new}`; the old name is read for this release", key.trim()));
    }
    let key = current.as_deref().unwrap_or(key.trim());
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(bad("the key is empty; expected KEY=VALUE, for example train.steps=500"));
    }
    if key == "extends" {
        return Err(bad("`extends` cannot be set from the command line"));
    }
    let parts: Vec<&str> = key.split('.').collect();
    let mut level = schema();
    for (i, part) in parts.iter().enumerate() {
        let prefix = parts[..i].join(".");
        match level.get(*part).cloned() {
            None => {
                return Err(ConfigError::UnknownKey {
                    origin: format!("--set {arg}"),
                    key: key.to_owned(),
                    suggestion: suggest(part, &level, &prefix),
                });
            }
            Some(toml::Value::Table(t)) if i + 1 < parts.len() => level = t,
            Some(toml::Value::Table(_)) => {
                return Err(bad(&format!("`{key}` is a section; set one of its keys, e.g. {key}.KEY=VALUE")));
            }
            Some(_) if i + 1 < parts.len() => {
                return Err(bad(&format!("`{}` is a value, not a section", parts[..=i].join("."))));
            }
            Some(_) => {}
        }
    }
    let value = parse_value(raw);
    // Type-check this one value alone, so the error names this --set.
    let mut single = toml::Table::new();
    insert_path(&mut single, &parts, value.clone());
    if let Err(e) = toml::Value::Table(single).try_into::<RunConfig>() {
        return Err(ConfigError::WrongType {
            origin: format!("--set {arg}"),
            key: key.to_owned(),
            message: e.message().to_owned(),
        });
    }
    insert_path(table, &parts, value);
    origins.insert(key.to_owned(), format!("--set {arg}"));
    Ok(())
}

fn insert_path(table: &mut toml::Table, parts: &[&str], value: toml::Value) {
    let (last, sections) = parts.split_last().expect("a key has at least one part");
    let mut cur = table;
    for s in sections {
        let entry = cur.entry((*s).to_owned()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if !entry.is_table() {
            *entry = toml::Value::Table(toml::Table::new());
        }
        cur = entry.as_table_mut().expect("just made a table");
    }
    cur.insert((*last).to_owned(), value);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Backend;

    fn sets(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn defaults_fill_absent_keys() {
        let c = load_config_str("[train]\nsteps = 7\n", "t.toml", &[]).expect("ok").config;
        assert_eq!(c.train.steps, 7);
        assert_eq!(c.train.lr, RunConfig::default().train.lr);
        assert_eq!(c.model, RunConfig::default().model);
    }

    #[test]
    fn unknown_key_names_file_line_key_and_suggests() {
        let e = load_config_str("seed = 1\n[train]\nlrr = 0.1\n", "x.toml", &[]).expect_err("unknown");
        let msg = e.to_string();
        assert!(msg.contains("x.toml line 3"), "{msg}");
        assert!(msg.contains("`train.lrr`") && msg.contains("did you mean `train.lr`"), "{msg}");
        let e = load_config_str("lr = 0.1\n", "x.toml", &[]).expect_err("misplaced");
        assert!(e.to_string().contains("did you mean `train.lr`"), "{e}");
    }

    #[test]
    fn wrong_type_and_bad_backend_name_the_key_and_line() {
        let e = load_config_str("\n[train]\nsteps = \"many\"\n", "y.toml", &[]).expect_err("type");
        assert!(matches!(e, ConfigError::WrongType { .. }), "{e}");
        assert_eq!(e.key(), Some("train.steps"));
        assert!(e.to_string().contains("y.toml line 3"), "{e}");
        let e = load_config_str("backend = \"cuda\"\n", "y.toml", &[]).expect_err("backend");
        assert_eq!(e.key(), Some("backend"));
        assert!(e.to_string().contains("wgpu"), "{e}");
    }

    #[test]
    fn set_overrides_parse_as_toml_or_string() {
        let c = load_config_str(
            "",
            "s.toml",
            &sets(&["train.steps=500", "backend=\"wgpu\"", "data.path=../a/b.png", "train.lr=1"]),
        )
        .expect("ok")
        .config;
        assert_eq!(c.train.steps, 500);
        assert_eq!(c.backend, Backend::Wgpu);
        assert_eq!(c.data.path, "../a/b.png");
        assert_eq!(c.train.lr, 1.0);
        let e = load_config_str("", "s.toml", &sets(&["train.steps"])).expect_err("no =");
        assert!(matches!(e, ConfigError::BadSet { .. }), "{e}");
        let e = load_config_str("", "s.toml", &sets(&["train.stpes=3"])).expect_err("typo");
        assert!(e.to_string().contains("did you mean `train.steps`"), "{e}");
        let e = load_config_str("", "s.toml", &sets(&["train.steps=-3"])).expect_err("type");
        assert!(e.to_string().contains("--set train.steps=-3"), "{e}");
    }

    #[test]
    fn invalid_values_are_rejected_with_their_origin() {
        for (text, key) in [
            ("[train]\nlr = nan\n", "train.lr"),
            ("[train]\nlr = -1.0\n", "train.lr"),
            ("[train]\nsteps = 0\n", "train.steps"),
        ] {
            let e = load_config_str(text, "v.toml", &[]).expect_err(text);
            assert!(matches!(e, ConfigError::Invalid { .. }), "{e}");
            assert_eq!(e.key(), Some(key));
            assert!(e.to_string().contains("v.toml line 2"), "{e}");
        }
    }

    #[test]
    fn extends_merges_and_detects_cycles() {
        let dir = std::env::temp_dir().join(format!("nerf-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(dir.join("base.toml"), "seed = 3\n[train]\nsteps = 10\nlr = 0.01\n").expect("w");
        std::fs::write(dir.join("leaf.toml"), "extends = \"base.toml\"\n[train]\nsteps = 20\n").expect("w");
        let loaded = load_config(&dir.join("leaf.toml"), &sets(&["seed=9"])).expect("ok");
        assert_eq!(loaded.config.train.steps, 20);
        assert_eq!(loaded.config.train.lr, 0.01);
        assert_eq!(loaded.config.seed, 9);
        assert!(loaded.origin("train.lr").contains("base.toml line 4"));
        assert!(loaded.origin("train.steps").contains("leaf.toml line 3"));
        assert!(!loaded.to_toml().contains("extends"));
        std::fs::write(dir.join("a.toml"), "extends = \"b.toml\"\n").expect("w");
        std::fs::write(dir.join("b.toml"), "extends = \"a.toml\"\n").expect("w");
        let e = load_config(&dir.join("a.toml"), &[]).expect_err("cycle");
        assert!(matches!(e, ConfigError::ExtendsCycle { .. }), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn resolved_config_round_trips() {
        let c = load_config_str("seed = 4\n[model.encoding]\nkind = \"gaussian\"\n", "r.toml", &[]).expect("ok");
        let again = load_config_str(&c.to_toml(), "resolved.toml", &[]).expect("round trip");
        assert_eq!(again.config, c.config);
        assert_eq!(again.config.hash(), c.config.hash());
    }
}
