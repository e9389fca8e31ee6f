//! "Did you mean" suggestions.

/// Levenshtein distance between two strings (in chars): the `strsim` crate's.
pub fn edit_distance(a: &str, b: &str) -> usize {
    strsim::levenshtein(a, b)
}

/// The closest candidate within a distance that still reads as a typo.
pub(crate) fn closest<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).max(2);
    candidates
        .into_iter()
        .map(|c| (edit_distance(word, c), c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_and_suggestions() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(closest("lrr", ["steps", "lr", "batch_size"]), Some("lr"));
        assert_eq!(closest("stpes", ["steps", "lr"]), Some("steps"));
        assert_eq!(closest("zzzzzz", ["steps", "lr"]), None);
    }
}
