//! File-name-safe forms of labels.

/// `label` with every character that is not an ASCII letter or digit as `-`, lower case.
pub fn slug(label: &str) -> String {
    label.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '-' }).collect()
}
