//! Argument value types shared by several commands, parsed by clap from their variant names
//! (no list of spellings is written twice).

use clap::ValueEnum;
use nerf_core::config::{Backend, EvalAppearance};
use nerf_data::Split;

/// A split of a scene (`--split`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SplitArg {
    Train,
    Val,
    Test,
}

impl From<SplitArg> for Split {
    fn from(s: SplitArg) -> Self {
        match s {
            SplitArg::Train => Split::Train,
            SplitArg::Val => Split::Val,
            SplitArg::Test => Split::Test,
        }
    }
}

/// A backend to run a command on instead of the run's own (`--backend`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BackendArg {
    Flex,
    Ndarray,
    Wgpu,
}

impl From<BackendArg> for Backend {
    fn from(b: BackendArg) -> Self {
        match b {
            BackendArg::Flex => Backend::Flex,
            BackendArg::Ndarray => Backend::Ndarray,
            BackendArg::Wgpu => Backend::Wgpu,
        }
    }
}

/// How NeRF-W models score held-out images (`--appearance`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
#[value(rename_all = "kebab-case")]
pub enum AppearanceArg {
    /// The mean of the training latents; every pixel is scored.
    Mean,
    /// A latent fitted on each image's left half; the right half is scored.
    LeftHalf,
}

impl From<AppearanceArg> for EvalAppearance {
    fn from(a: AppearanceArg) -> Self {
        match a {
            AppearanceArg::Mean => EvalAppearance::Mean,
            AppearanceArg::LeftHalf => EvalAppearance::LeftHalf,
        }
    }
}

/// A memory size (`--max-memory`): a number with a unit, `B`, `KiB`, `MiB`, `GiB` or `TiB`
/// (`K`, `M`, `G`, `T` are read as the binary units too).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemorySize(pub f64);

impl std::str::FromStr for MemorySize {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.trim();
        let split = s.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(s.len());
        let (number, unit) = s.split_at(split);
        let value: f64 = number.parse().map_err(|_| format!("{s:?} is not a size like 16GiB or 500MiB"))?;
        let scale = match unit.trim() {
            "B" => 1.0,
            "K" | "KiB" => 1024.0,
            "M" | "MiB" => 1024f64.powi(2),
            "G" | "GiB" => 1024f64.powi(3),
            "T" | "TiB" => 1024f64.powi(4),
            "" => return Err(format!("{s:?} needs a unit: B, KiB, MiB, GiB or TiB")),
            other => return Err(format!("unknown unit {other:?} in {s:?}: use B, KiB, MiB, GiB or TiB")),
        };
        if !(value.is_finite() && value > 0.0) {
            return Err(format!("{s:?} must be a size above 0"));
        }
        Ok(Self(value * scale))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_sizes_need_a_unit() {
        assert_eq!("16GiB".parse::<MemorySize>(), Ok(MemorySize(16.0 * 1024f64.powi(3))));
        assert_eq!("1.5M".parse::<MemorySize>(), Ok(MemorySize(1.5 * 1024f64.powi(2))));
        assert_eq!("512 B".parse::<MemorySize>(), Ok(MemorySize(512.0)));
        for bad in ["16", "GiB", "16 PB", "0GiB", "-1GiB"] {
            assert!(bad.parse::<MemorySize>().is_err(), "{bad}");
        }
    }
}
