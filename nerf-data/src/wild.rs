//! "Wild" photo collections made from a clean scene (for NeRF in the Wild): a documented,
//! seeded transform of the **training** images only, never of val/test.
//!
//! Each training frame `i` draws, from `Rng::new(seed, WILD_STREAM + i)` (so a frame's change
//! does not depend on the other frames):
//! - **exposure** `g = 2^u`, `u ~ U(−exposure_stops, exposure_stops)`;
//! - **white balance** `w_c = exp(u_c)`, `u_c ~ U(−white_balance, white_balance)` per channel;
//! - **tone** `γ = exp(u)`, `u ~ U(−ln(1 + tone), ln(1 + tone))`;
//!
//! and every pixel's straight (un-premultiplied) colour becomes `c' = clamp(g·w_c·c, 0, 1)^γ`
//! with alpha unchanged. The transform changes the object, not the backdrop: transparent
//! pixels are still composited on the scene's background, which the renderer holds fixed.
//! - **occluders** ("passers-by"): with probability `occluded_fraction` the frame gets
//!   `1..=max_occluders` opaque rectangles or ellipses, each with a random colour and stripes
//!   of a second colour, centred uniformly in the image, half-sizes in
//!   `occluder_size[0]..occluder_size[1]` of the image's smaller side. They are pasted after
//!   the photometric change (alpha 1 inside).
//!
//! Geometry is drawn in fractions of the image, so the same seed gives the same occluders at
//! any resolution. [`WildChange`] records every draw (`nerf-cli wild` writes them to
//! `wild.json`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::byte_image::ByteImage;
use crate::error::DataError;
use crate::rng::Rng;
use crate::scene::{SceneSplit, Split};

/// Stream offset of the per-frame generators ("wild").
pub const WILD_STREAM: u64 = 0x7769_6c64_0000_0000;

/// `[data.wild]`: how training images are made "wild" (see the module doc). Per-image
/// exposure, white balance and tone changes, and striped occluders pasted into some
/// **training** images (val/test are never changed); `nerf-cli wild` writes the same data to
/// disk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WildOptions {
    /// Apply the transform when a run loads its training split (`nerf-cli wild` ignores it).
    pub enabled: bool,
    /// Seeds the transform (independent of the run's `seed`).
    pub seed: u64,
    /// Probability that a training image gets occluders.
    pub occluded_fraction: f32,
    /// Occluders per occluded image: 1 ..= this.
    pub max_occluders: usize,
    /// Occluder half-size range, as fractions of the image's smaller side.
    pub occluder_size: [f32; 2],
    /// Exposure gain 2^u, u ~ U(−stops, stops).
    pub exposure_stops: f32,
    /// Per-channel gain exp(u), u ~ U(−white_balance, white_balance).
    pub white_balance: f32,
    /// Gamma exp(u), u ~ U(−ln(1 + tone), ln(1 + tone)).
    pub tone: f32,
}

impl Default for WildOptions {
    fn default() -> Self {
        Self {
            enabled: false,
            seed: 0,
            occluded_fraction: 0.5,
            max_occluders: 2,
            occluder_size: [0.08, 0.2],
            exposure_stops: 0.7,
            white_balance: 0.15,
            tone: 0.25,
        }
    }
}

/// The shape of an occluder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OccluderShape {
    Rectangle,
    Ellipse,
}

/// One pasted occluder, in fractions of the image (`x` of the width, `y` of the height, sizes
/// of the smaller side).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Occluder {
    pub shape: OccluderShape,
    pub center: [f32; 2],
    pub half_size: [f32; 2],
    pub color: [f32; 3],
    pub stripe_color: [f32; 3],
    /// Stripe period as a fraction of the smaller side; stripes run across `x` when `vertical`.
    pub stripe_period: f32,
    pub vertical: bool,
}

/// What one training frame got.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WildChange {
    pub frame: String,
    pub gain: f32,
    pub white_balance: [f32; 3],
    pub gamma: f32,
    pub occluders: Vec<Occluder>,
}

impl WildChange {
    /// The change of training frame `index` (named `frame`) under `options`.
    pub fn draw(options: &WildOptions, index: usize, frame: &str) -> Self {
        let mut rng = Rng::new(options.seed, WILD_STREAM.wrapping_add(index as u64));
        let sym = |rng: &mut Rng, a: f32| rng.uniform_in(-f64::from(a), f64::from(a)) as f32;
        let gain = 2f32.powf(sym(&mut rng, options.exposure_stops));
        let white_balance = [0, 1, 2].map(|_| sym(&mut rng, options.white_balance).exp());
        let gamma = sym(&mut rng, (1.0 + options.tone).ln()).exp();
        let mut occluders = Vec::new();
        if (rng.uniform() as f32) < options.occluded_fraction {
            let count = 1 + rng.below(options.max_occluders.max(1));
            let [lo, hi] = options.occluder_size;
            for _ in 0..count {
                let color = |rng: &mut Rng| [0, 1, 2].map(|_| rng.uniform() as f32);
                occluders.push(Occluder {
                    shape: if rng.uniform() < 0.5 { OccluderShape::Rectangle } else { OccluderShape::Ellipse },
                    center: [rng.uniform() as f32, rng.uniform() as f32],
                    half_size: [0, 1].map(|_| rng.uniform_in(f64::from(lo), f64::from(hi.max(lo))) as f32),
                    color: color(&mut rng),
                    stripe_color: color(&mut rng),
                    stripe_period: rng.uniform_in(0.03, 0.1) as f32,
                    vertical: rng.uniform() < 0.5,
                });
            }
        }
        Self { frame: frame.to_owned(), gain, white_balance, gamma, occluders }
    }

    /// Applies the change to `image` (RGB or straight-alpha RGBA) in place.
    pub fn apply(&self, image: &mut ByteImage) {
        let ch = image.channels;
        let lut: Vec<[u8; 256]> = (0..3)
            .map(|c| {
                let mut t = [0u8; 256];
                for (v, out) in t.iter_mut().enumerate() {
                    let x = (self.gain * self.white_balance[c] * v as f32 / 255.0).clamp(0.0, 1.0).powf(self.gamma);
                    *out = (x * 255.0).round() as u8;
                }
                t
            })
            .collect();
        for p in image.data.chunks_mut(ch) {
            for c in 0..3 {
                p[c] = lut[c][usize::from(p[c])];
            }
        }
        let (w, h) = (image.width as f32, image.height as f32);
        let side = w.min(h);
        for o in &self.occluders {
            let (cx, cy) = (o.center[0] * w, o.center[1] * h);
            let (hx, hy) = (o.half_size[0] * side, o.half_size[1] * side);
            let (r0, r1) = (((cy - hy).floor().max(0.0)) as usize, ((cy + hy).ceil().min(h)) as usize);
            let (c0, c1) = (((cx - hx).floor().max(0.0)) as usize, ((cx + hx).ceil().min(w)) as usize);
            for row in r0..r1 {
                for col in c0..c1 {
                    let (dx, dy) = ((col as f32 + 0.5 - cx) / hx, (row as f32 + 0.5 - cy) / hy);
                    let inside = match o.shape {
                        OccluderShape::Rectangle => dx.abs() <= 1.0 && dy.abs() <= 1.0,
                        OccluderShape::Ellipse => dx * dx + dy * dy <= 1.0,
                    };
                    if !inside {
                        continue;
                    }
                    let along = if o.vertical { col as f32 } else { row as f32 };
                    let stripe = (along / (o.stripe_period * side)).floor() as i64 % 2 == 1;
                    let color = if stripe { o.stripe_color } else { o.color };
                    let p = &mut image.data[(row * image.width + col) * ch..][..ch];
                    for c in 0..3 {
                        p[c] = (color[c] * 255.0).round() as u8;
                    }
                    if ch == 4 {
                        p[3] = 255;
                    }
                }
            }
        }
    }
}

/// Makes a training split wild in place and returns each frame's change. Refuses val and test
/// splits: they stay the clean scene the model is scored on.
pub fn make_wild(split: &mut SceneSplit, options: &WildOptions) -> Result<Vec<WildChange>, DataError> {
    if split.split != Split::Train {
        return Err(DataError::BadKey {
            path: split.source.clone(),
            message: format!("the wild transform applies to the train split only, not {}", split.split),
        });
    }
    Ok(split
        .frames
        .iter_mut()
        .enumerate()
        .map(|(i, f)| {
            let change = WildChange::draw(options, i, &f.name);
            change.apply(&mut f.image);
            change
        })
        .collect())
}

/// `wild.json`: how a wild scene folder was made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WildManifest {
    pub source: String,
    pub options: WildOptions,
    pub frames: Vec<WildChange>,
}

/// Writes a wild copy of the Blender scene `source` to `out` (which must not exist or be
/// empty): `transforms_*.json` and the val/test images are copied byte for byte, the training
/// images listed in `transforms_train.json` are rewritten as PNGs (at full resolution) with
/// their [`WildChange`], and `wild.json` records every change.
pub fn write_wild_blender(source: &Path, out: &Path, options: &WildOptions) -> Result<WildManifest, DataError> {
    if out.exists()
        && std::fs::read_dir(out).map_err(|e| DataError::Io { path: out.to_path_buf(), source: e })?.next().is_some()
    {
        return Err(DataError::BadKey {
            path: out.to_path_buf(),
            message: "the output folder exists and is not empty".into(),
        });
    }
    // The folder was empty or absent: on any error what was written into it goes again, so a
    // refused copy leaves no half-made scene behind.
    let existed = out.exists();
    write_wild_files(source, out, options).inspect_err(|_| {
        let _ = std::fs::remove_dir_all(out);
        if existed {
            let _ = std::fs::create_dir_all(out);
        }
    })
}

fn write_wild_files(source: &Path, out: &Path, options: &WildOptions) -> Result<WildManifest, DataError> {
    let mut frames = Vec::new();
    for split in [Split::Train, Split::Val, Split::Test] {
        let json = source.join(format!("transforms_{split}.json"));
        if split != Split::Train && !json.is_file() {
            continue;
        }
        let text = std::fs::read(&json).map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => DataError::NotFound { path: json.clone() },
            _ => DataError::Io { path: json.clone(), source: e },
        })?;
        let parsed: serde_json::Value = serde_json::from_slice(&text)
            .map_err(|e| DataError::Json { path: json.clone(), message: e.to_string() })?;
        let listed = parsed["frames"]
            .as_array()
            .ok_or_else(|| DataError::BadKey { path: json.clone(), message: "no `frames` array".into() })?;
        for (i, f) in listed.iter().enumerate() {
            let name = f["file_path"].as_str().ok_or_else(|| DataError::BadKey {
                path: json.clone(),
                message: format!("frame {i} has no file_path"),
            })?;
            let from = crate::formats::blender::image_path(source, name, "png");
            let relative = crate::formats::blender::image_path(Path::new(""), name, "png");
            // A file_path that climbs out with `..` would write outside `out` (over the source
            // image, even), and an absolute one would leave the copied JSON naming the clean
            // source image instead of its wild copy: both refused.
            let to = crate::paths::join_inside(out, &relative).ok_or_else(|| DataError::BadKey {
                path: json.clone(),
                message: format!(
                    "frame {i}: file_path {name:?} leaves the scene folder; the wild copy writes only inside {}",
                    out.display()
                ),
            })?;
            if let Some(dir) = to.parent() {
                std::fs::create_dir_all(dir).map_err(|e| DataError::Write { path: dir.to_path_buf(), source: e })?;
            }
            if split == Split::Train {
                let mut image = ByteImage::load(&from)?;
                let change = WildChange::draw(options, i, name);
                change.apply(&mut image);
                image.save_png(&to.with_extension("png"))?;
                frames.push(change);
            } else {
                let bytes = std::fs::read(&from).map_err(|e| DataError::Io { path: from.clone(), source: e })?;
                crate::atomic_file::atomic_write(&to, &bytes)?;
            }
        }
        crate::atomic_file::atomic_write(&out.join(json.file_name().unwrap_or_default()), &text)?;
    }
    let manifest = WildManifest { source: source.display().to_string(), options: options.clone(), frames };
    let text = serde_json::to_string_pretty(&manifest)
        .map_err(|e| DataError::Json { path: out.join("wild.json"), message: e.to_string() })?;
    crate::atomic_file::atomic_write(&out.join("wild.json"), text.as_bytes())?;
    Ok(manifest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::procedural::scene::ProceduralScene;

    #[test]
    fn the_transform_is_the_documented_curve_and_occluders_are_opaque() {
        let change = WildChange {
            frame: "f".into(),
            gain: 1.5,
            white_balance: [1.0, 0.5, 2.0],
            gamma: 2.0,
            occluders: vec![Occluder {
                shape: OccluderShape::Rectangle,
                center: [0.25, 0.25],
                half_size: [0.25, 0.25],
                color: [1.0, 0.0, 0.0],
                stripe_color: [0.0, 0.0, 1.0],
                stripe_period: 10.0,
                vertical: false,
            }],
        };
        // 4×4 RGBA, every pixel (100, 100, 100, 128).
        let mut img = ByteImage { width: 4, height: 4, channels: 4, data: [100, 100, 100, 128].repeat(16) };
        change.apply(&mut img);
        // The top-left 2×2 block is the occluder's first colour, opaque.
        for p in [0, 1, 4, 5] {
            assert_eq!(&img.data[p * 4..p * 4 + 4], &[255, 0, 0, 255], "pixel {p}");
        }
        // Elsewhere clamp(g·w·c)^γ per channel with alpha kept.
        let want =
            [1.0f32, 0.5, 2.0].map(|w| ((1.5 * w * 100.0 / 255.0f32).clamp(0.0, 1.0).powf(2.0) * 255.0).round() as u8);
        assert_eq!(&img.data[15 * 4..16 * 4], &[want[0], want[1], want[2], 128]);
        assert_eq!(want, [88, 22, 255]);
    }

    #[test]
    fn draws_are_seeded_per_frame_and_val_is_refused() {
        let options = WildOptions { occluded_fraction: 1.0, ..WildOptions::default() };
        let mut a = ProceduralScene::default().split(Split::Train, 6, 24, [1.0; 3]);
        let clean = a.clone();
        let mut b = a.clone();
        let ca = make_wild(&mut a, &options).unwrap();
        let cb = make_wild(&mut b, &options).unwrap();
        assert_eq!(ca, cb);
        assert_eq!(a, b);
        assert!(ca.iter().all(|c| !c.occluders.is_empty()));
        assert!(a.frames.iter().zip(&clean.frames).all(|(w, c)| w.image != c.image));
        // A frame's draw depends on its index, not on the frames before it.
        assert_eq!(WildChange::draw(&options, 4, "x"), ca[4].clone().with_name("x"));
        let other = WildOptions { seed: 1, ..options.clone() };
        assert_ne!(WildChange::draw(&other, 0, "x").gain, ca[0].gain);
        let mut val = ProceduralScene::default().split(Split::Val, 2, 24, [1.0; 3]);
        let before = val.clone();
        assert!(make_wild(&mut val, &options).is_err());
        assert_eq!(val, before);
    }

    impl WildChange {
        fn with_name(mut self, name: &str) -> Self {
            self.frame = name.to_owned();
            self
        }
    }
}
