//! The plane-sweep volume, the input of Stereo Magnification's network: a second image
//! reprojected into the reference camera once per MPI plane.
//!
//! For plane `k` at depth `d_k` and reference pixel `(row, col)`: the pixel's ray (its camera-z
//! component is −1, so the ray parameter is the depth) meets the plane at `X = o + d_k·d`; `X`
//! is projected into the source camera and the source image is read there by bilinear
//! interpolation, with black (0) outside the image. Where the scene really lies on plane `k`,
//! slice `k` lines up with the reference image: the network reads depth from that agreement.

use nerf_data::{ByteImage, Camera};

/// `[D, 3, H, W]` channel-first plane-sweep volume of `image` (seen by `source`) in the
/// `reference` camera's pixels, for the depths `depths` (nearest first; `∞` reads the
/// direction).
pub fn plane_sweep_volume(
    reference: &Camera,
    source: &Camera,
    image: &ByteImage,
    depths: &[f32],
    background: [f32; 3],
) -> Vec<f32> {
    let (w, h) = (reference.width, reference.height);
    let mut out = vec![0f32; depths.len() * 3 * h * w];
    for (k, &depth) in depths.iter().enumerate() {
        let d = if depth.is_finite() { depth } else { 1e6 };
        for row in 0..h {
            for col in 0..w {
                let (o, dir) = reference.pixel_ray(row, col);
                let x = [o[0] + d * dir[0], o[1] + d * dir[1], o[2] + d * dir[2]];
                let Some((u, v, _)) = source.project(x) else { continue };
                let rgb = bilinear(image, u - 0.5, v - 0.5, background);
                for c in 0..3 {
                    out[((k * 3 + c) * h + row) * w + col] = rgb[c];
                }
            }
        }
    }
    out
}

/// The image at continuous texel coordinates `(x, y)` (texel centres at integers), black
/// outside.
fn bilinear(image: &ByteImage, x: f32, y: f32, background: [f32; 3]) -> [f32; 3] {
    let (j0, i0) = (x.floor() as i64, y.floor() as i64);
    let (a, b) = (x - j0 as f32, y - i0 as f32);
    let mut out = [0f32; 3];
    for (di, dj, wt) in [(0, 0, (1.0 - a) * (1.0 - b)), (0, 1, a * (1.0 - b)), (1, 0, (1.0 - a) * b), (1, 1, a * b)] {
        let (i, j) = (i0 + di, j0 + dj);
        if i < 0 || j < 0 || i >= image.height as i64 || j >= image.width as i64 {
            continue;
        }
        let c = image.rgb(i as usize * image.width + j as usize, background);
        for ch in 0..3 {
            out[ch] += wt * c[ch];
        }
    }
    out
}
