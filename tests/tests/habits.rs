//! Habits the repository keeps, checked on its own files: no source line over rustfmt's
//! `max_width` (rustfmt leaves long string literals and comments alone), and no document that
//! cites material outside the repository instead of stating it.

use nerf_tests::{files_under, repo_root};

fn max_width() -> usize {
    let text = std::fs::read_to_string(repo_root().join("rustfmt.toml")).expect("rustfmt.toml");
    let table: toml::Table = toml::from_str(&text).expect("rustfmt.toml is TOML");
    table.get("max_width").and_then(toml::Value::as_integer).expect("rustfmt.toml sets max_width") as usize
}

#[test]
fn no_source_line_is_wider_than_rustfmt_allows() {
    let width = max_width();
    let sources = files_under(&repo_root(), &["rs"]);
    assert!(sources.len() > 50, "found only {} sources", sources.len());
    let mut long = Vec::new();
    for path in &sources {
        let text = std::fs::read_to_string(path).expect("utf8 source");
        for (i, line) in text.lines().enumerate() {
            let columns = line.chars().count();
            if columns > width {
                long.push(format!("{}:{}: {columns} columns", path.display(), i + 1));
            }
        }
    }
    assert!(long.is_empty(), "lines over max_width = {width}:\n{}", long.join("\n"));
}

#[test]
fn documents_state_their_facts_instead_of_citing_files_outside_the_repository() {
    let docs = files_under(&repo_root(), &["md", "rs", "toml", "py"]);
    // Data folders beside the checkout are read by tests and benches; documents about them
    // are fine. What may not be cited is another document as the source of a fact.
    let outside = ["cli-contract.md", "burn-0.22-notes.md", "DEVELOPERS.md"];
    let this_file = repo_root().join("tests/tests/habits.rs");
    let mut found = Vec::new();
    for path in docs.iter().filter(|p| p.canonicalize().ok() != this_file.canonicalize().ok()) {
        let text = std::fs::read_to_string(path).expect("utf8 text");
        for name in outside.iter().filter(|n| text.contains(*n)) {
            found.push(format!("{} cites {name}", path.display()));
        }
    }
    assert!(found.is_empty(), "{}", found.join("\n"));
}
