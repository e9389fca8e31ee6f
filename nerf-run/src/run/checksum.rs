//! Checksums of checkpoint files: FNV-1a 64 of the bytes, as 16 hex digits. Each step of
//! FNV-1a is a bijection of the running hash, so any change of a single byte (a flipped bit)
//! changes the checksum; it guards against damaged files, not against tampering.

use std::path::Path;

use anyhow::{Context, Result, bail};

/// The checksum of `bytes`.
pub fn checksum(bytes: &[u8]) -> String {
    format!("{:016x}", nerf_core::config::fnv1a_bytes(bytes))
}

/// Reads `dir/name`, checking it against `expected` (when a checksum was recorded).
pub fn read_checked(dir: &Path, name: &str, expected: Option<&String>) -> Result<Vec<u8>> {
    let path = dir.join(name);
    let bytes = std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
    if let Some(want) = expected {
        let got = checksum(&bytes);
        if &got != want {
            bail!(
                "{} does not match the checksum checkpoint.json records for it ({got}, not {want}): the file is \
                 damaged",
                path.display()
            );
        }
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_flipped_bit_changes_the_checksum() {
        let bytes: Vec<u8> = (0..64u8).collect();
        let base = checksum(&bytes);
        assert_eq!(checksum(b""), "cbf29ce484222325");
        for i in 0..bytes.len() * 8 {
            let mut b = bytes.clone();
            b[i / 8] ^= 1 << (i % 8);
            assert_ne!(checksum(&b), base, "bit {i}");
        }
    }
}
