//! Output paths that cannot leave their folder.

use std::path::{Component, Path, PathBuf};

/// `base` joined with `relative` when `relative` names a place inside `base`: only plain
/// names (and `.`), no root, drive prefix or `..`. `None` otherwise, so that a name read from
/// a file (a frame's `file_path`) can never make a command write outside its output folder.
pub fn join_inside(base: &Path, relative: &Path) -> Option<PathBuf> {
    let mut out = base.to_path_buf();
    let mut named = false;
    for part in relative.components() {
        match part {
            Component::Normal(name) => {
                out.push(name);
                named = true;
            }
            Component::CurDir => {}
            Component::ParentDir | Component::RootDir | Component::Prefix(_) => return None,
        }
    }
    named.then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_plain_relative_names_stay_inside() {
        let base = Path::new("/out");
        assert_eq!(join_inside(base, Path::new("./train/r_0.png")), Some(PathBuf::from("/out/train/r_0.png")));
        assert_eq!(join_inside(base, Path::new("train/r_0.png")), Some(PathBuf::from("/out/train/r_0.png")));
        for bad in ["/etc/passwd", "../x.png", "train/../../x.png", "", ".", "a/../b"] {
            assert_eq!(join_inside(base, Path::new(bad)), None, "{bad}");
        }
    }
}
