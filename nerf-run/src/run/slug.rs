//! Names that become file or folder names: the one rule every such name is checked by (a suite's
//! name, a run's label, a sweep task's id, read from a suite or read back from `plan.json`), and
//! the file-name-safe form of a label.

use anyhow::{Result, bail};

/// The longest name a file or folder may get from a suite.
pub const MAX_NAME: usize = 96;

/// `label` with every character that is not an ASCII letter or digit as `-`, lower case.
pub fn slug(label: &str) -> String {
    label.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '-' }).collect()
}

/// `name` if it may be one file or folder name: 1 to [`MAX_NAME`] ASCII letters, digits, `-`,
/// `_` and `.`, not starting with `.` (so never `.`, `..` or hidden) and so with no `/`, no
/// newline and nothing a shell or a Slurm script would read as code. `what` names it in the
/// error (`suite name`, `run label "x"`, `task id`).
pub fn checked_name<'a>(what: &str, name: &'a str) -> Result<&'a str> {
    let allowed = |c: char| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.');
    if name.is_empty() || name.len() > MAX_NAME || name.starts_with('.') || !name.chars().all(allowed) {
        bail!(
            "{what} {name:?} cannot name a file: use 1 to {MAX_NAME} letters, digits, '-', '_' or '.', not starting \
             with '.'"
        );
    }
    Ok(name)
}

/// The folder name of a run labelled `label` ([`slug`]), checked by [`checked_name`]: an empty
/// label, or one of only `-`, names no folder of its own.
pub fn run_folder(label: &str) -> Result<String> {
    let s = slug(label);
    if s.chars().all(|c| c == '-') {
        bail!("run label {label:?} names no folder: give it a letter or a digit");
    }
    checked_name(&format!("run label {label:?}"), &s)?;
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_plain_single_component_names_pass() {
        for ok in ["image", "lego_100-ngp", "v1.2", "A"] {
            assert_eq!(checked_name("name", ok).ok(), Some(ok));
        }
        for bad in ["", ".", "..", ".hidden", "../../escape", "/abs/victim", "a/b", "demo\necho x", "a b", "é"] {
            assert!(checked_name("suite name", bad).is_err(), "{bad:?}");
        }
        assert!(checked_name("n", &"x".repeat(MAX_NAME + 1)).is_err());
        assert_eq!(run_folder("PE L=8").ok().as_deref(), Some("pe-l-8"));
        for bad in ["", "  ", "//"] {
            assert!(run_folder(bad).is_err(), "{bad:?}");
        }
    }
}
