//! Multiplane images: the plane-induced homography (disparity oracle), the warp and the two
//! compositors against closed forms and finite differences, an opaque plane that reproduces its
//! own image, backend agreement, and a short fit on the real fern.

use burn::prelude::*;
use nerf_core::config::{Backend, load_config};
use nerf_core::eval::render_frame;
use nerf_core::models::mpi::{
    Compositing, Mpi, MpiGeometry, MpiModelConfig, apply_homography, logit, over_composite, plane_depths,
    volume_composite,
};
use nerf_core::models::nerfw::Appearance;
use nerf_core::models::{SceneModel, SceneModelConfig};
use nerf_data::Rng;
use nerf_data::load_split;
use nerf_data::{Camera, IDENTITY_POSE, RayBatchCpu, Split, camera_rays, look_at};
use nerf_tests::{repo_root, require_wgpu, shared_data, tensor_values};

const W: usize = 8;
const H: usize = 6;
const F: f32 = 7.0;

/// A world MPI: `D` planes from depth 1 to 5 in a reference camera at `pose`, texture `W × H`
/// with the reference image's own intrinsics (no padding).
fn geometry(planes: usize, pose: [[f32; 4]; 3]) -> MpiGeometry {
    MpiGeometry {
        depths: plane_depths(1.0, 5.0, planes),
        width: W,
        height: H,
        fx: F,
        fy: F,
        cx: W as f32 / 2.0,
        cy: H as f32 / 2.0,
        pose,
        ndc: None,
    }
}

fn reference_camera(pose: [[f32; 4]; 3]) -> Camera {
    Camera { fx: F, fy: F, cx: W as f32 / 2.0, cy: H as f32 / 2.0, width: W, height: H, c2w: pose, distortion: None }
}

fn translated(pose: [[f32; 4]; 3], t: [f32; 3]) -> [[f32; 4]; 3] {
    let mut p = pose;
    for r in 0..3 {
        p[r][3] += (0..3).map(|c| pose[r][c] * t[c]).sum::<f32>();
    }
    p
}

#[test]
fn planes_are_even_in_disparity() {
    let d = plane_depths(2.0, 8.0, 4);
    let disparity: Vec<f64> = d.iter().map(|v| 1.0 / f64::from(*v)).collect();
    for (k, want) in [0.5, 0.375, 0.25, 0.125].iter().enumerate() {
        assert!((disparity[k] - want).abs() < 1e-7, "plane {k}: disparity {} ≠ {want}", disparity[k]);
    }
    assert_eq!(plane_depths(1.0, f32::INFINITY, 3).last().copied(), Some(f32::INFINITY));
}

/// The paper's geometry: a camera translated by `t` along the reference camera's x axis sees a
/// point of the plane at depth `d` shifted by the disparity `f·t/d` (target pixel `u` reads
/// texture pixel `u + f·t/d`); vertical motion shifts `v` the other way (image `v` points down).
#[test]
fn the_homography_moves_points_by_the_disparity() {
    let pose = look_at([0.3, -0.2, 1.0], [0.0, 0.1, -3.0], [0.0, 1.0, 0.0]);
    let g = geometry(5, pose);
    for (tx, ty) in [(0.25f32, 0.0f32), (0.0, -0.4), (0.1, 0.3)] {
        let target = Camera { c2w: translated(pose, [tx, ty, 0.0]), ..reference_camera(pose) };
        for k in 0..g.planes() {
            let d = f64::from(g.depths[k]);
            let h = g.homography(&target, k);
            for (u, v) in [(0.5, 0.5), (3.0, 2.0), (7.5, 5.5)] {
                let (u2, v2) = apply_homography(&h, u, v);
                let want = (u + f64::from(F) * f64::from(tx) / d, v - f64::from(F) * f64::from(ty) / d);
                assert!(
                    (u2 - want.0).abs() < 1e-4 && (v2 - want.1).abs() < 1e-4,
                    "plane {k} (d = {d}), t = ({tx}, {ty}): ({u2}, {v2}) ≠ {want:?}"
                );
            }
        }
    }
    // Moving towards the planes magnifies about the principal point by d/(d − t_z).
    let target = Camera { c2w: translated(pose, [0.0, 0.0, -0.5]), ..reference_camera(pose) };
    let h = g.homography(&target, 0);
    let (u2, _) = apply_homography(&h, 6.0, 3.0);
    let d = f64::from(g.depths[0]);
    let want = 4.0 + 2.0 * (d - 0.5) / d;
    assert!((u2 - want).abs() < 1e-4, "zoom: {u2} ≠ {want}");
}

/// The per-ray warp the renderer uses (ray–plane intersection, then projection) is the
/// homography, for a camera rotated and moved off the reference.
#[test]
fn the_ray_warp_is_the_plane_induced_homography() {
    let pose = look_at([0.0, 0.0, 0.0], [0.2, -0.1, -4.0], [0.0, 1.0, 0.0]);
    let g = geometry(4, pose);
    let target = Camera {
        c2w: look_at([0.4, 0.3, 0.2], [0.0, 0.0, -3.0], [0.1, 1.0, 0.0]),
        fx: 6.0,
        fy: 6.5,
        cx: 3.7,
        cy: 3.1,
        ..reference_camera(pose)
    };
    for k in 0..g.planes() {
        let h = g.homography(&target, k);
        for row in 0..H {
            for col in 0..W {
                let (o, d) = target.pixel_ray(row, col);
                let (u, v, t) = g.hit(o, d, k).expect("every ray meets the planes in front");
                let (hu, hv) = apply_homography(&h, col as f64 + 0.5, row as f64 + 0.5);
                assert!(
                    (u - hu).abs() < 1e-3 && (v - hv).abs() < 1e-3,
                    "plane {k}, pixel ({row}, {col}): ray ({u}, {v}) ≠ H ({hu}, {hv})"
                );
                // The hit lies on the plane: its reference depth is d_k.
                let p = [0, 1, 2].map(|a| f64::from(o[a]) + t * f64::from(d[a]));
                let depth = g.depths[k];
                let back = [0, 1, 2].map(|a| f64::from(pose[a][2]));
                let rel = [0, 1, 2].map(|a| p[a] - f64::from(pose[a][3]));
                let z = back[0] * rel[0] + back[1] * rel[1] + back[2] * rel[2];
                assert!((z + f64::from(depth)).abs() < 1e-4, "the hit is at reference z {z}, not −{depth}");
            }
        }
    }
}

/// In NDC (forward-facing scenes) a ray meets each plane at the same texture pixel, and the
/// same place along the ray, as the world ray it came from: `z' = 1 − 2n/d` is the plane at
/// depth `d`, and NDC `x', y'` are the reference pixel's coordinates.
#[test]
fn ndc_rays_warp_like_the_world_rays_they_come_from() {
    let (fx, fy, near) = (6.5f32, 6.0f32, 1.0f32);
    let world = MpiGeometry {
        fx: fx * 1.2,
        fy: fy * 1.2,
        cx: W as f32 / 2.0 * 1.2 + 1.0,
        cy: H as f32 / 2.0 * 1.2 + 0.5,
        ..geometry(5, IDENTITY_POSE)
    };
    let ndc = MpiGeometry {
        ndc: Some(nerf_core::models::mpi::MpiNdc { fx, fy, width: W, height: H, near }),
        ..world.clone()
    };
    let camera = Camera {
        fx,
        fy,
        c2w: look_at([0.2, -0.1, 0.15], [0.0, 0.05, -4.0], [0.0, 1.0, 0.0]),
        ..reference_camera(IDENTITY_POSE)
    };
    let space = nerf_data::NdcSpace { fx, fy, width: W, height: H, near, depth_bounds: (1.0, 5.0) };
    let world_rays = camera_rays(&camera, 0.0, 10.0, None, [1.0; 3]);
    let ndc_rays = camera_rays(&camera, 0.0, 1.0, Some(&space), [1.0; 3]);
    for r in 0..world_rays.len() {
        let ray = |b: &RayBatchCpu| {
            (
                [b.origins[3 * r], b.origins[3 * r + 1], b.origins[3 * r + 2]],
                [b.directions[3 * r], b.directions[3 * r + 1], b.directions[3 * r + 2]],
            )
        };
        let ((wo, wd), (no, nd)) = (ray(&world_rays), ray(&ndc_rays));
        for k in 0..world.planes() {
            let (u, v, _) = world.hit(wo, wd, k).expect("world hit");
            let (un, vn, t) = ndc.hit(no, nd, k).expect("NDC hit");
            assert!(
                (u - un).abs() < 1e-3 && (v - vn).abs() < 1e-3,
                "ray {r}, plane {k}: world ({u}, {v}) vs NDC ({un}, {vn})"
            );
            assert!((0.0..=1.0).contains(&t), "NDC t {t} outside [0, 1]");
        }
    }
}

fn image_values(seed: u64) -> Vec<f32> {
    let mut rng = Rng::new(seed, 5);
    (0..W * H * 3).map(|_| rng.uniform_in(0.05, 0.95) as f32).collect()
}

/// Logits of an MPI that is transparent except plane `opaque` (alpha logit +40), whose colour is
/// `image` (`[H·W·3]`); the others carry random colours.
fn single_plane_logits(planes: usize, opaque: usize, image: &[f32]) -> Vec<f32> {
    let mut rng = Rng::new(9, 1);
    let mut out = Vec::new();
    for k in 0..planes {
        for p in 0..W * H {
            if k == opaque {
                out.extend((0..3).map(|c| logit(f64::from(image[p * 3 + c])) as f32));
                out.push(40.0);
            } else {
                out.extend((0..3).map(|_| rng.uniform_in(-2.0, 2.0) as f32));
                out.push(-40.0);
            }
        }
    }
    out
}

/// Renders `camera` with an MPI of `logits`, composited by `compositing`.
fn render(
    device: &Device,
    g: &MpiGeometry,
    logits: Vec<f32>,
    opaque_back: bool,
    camera: &Camera,
    compositing: Compositing,
) -> (Vec<f32>, Vec<f32>) {
    let mpi = Mpi::from_logits(g.clone(), opaque_back, logits, device);
    let rays = camera_rays(camera, 0.0, 10.0, None, [0.3, 0.6, 0.9]);
    let s = mpi.sample(&g.samples(&rays));
    let bg = Tensor::<2>::from_data(TensorData::new(rays.background.clone(), [rays.len(), 3]), device);
    let out = match compositing {
        Compositing::Over => over_composite(s.rgb, s.alpha, s.t, bg),
        Compositing::Volume => volume_composite(s.rgb, s.alpha, s.t, s.ray_norm, bg),
    };
    (tensor_values(out.rgb), tensor_values(out.depth))
}

/// From the reference view, texel centres fall on pixel centres: an MPI with a single opaque
/// plane renders exactly that plane's image (to f32 rounding; identical after 8 bits), its
/// depth is that plane's, and the same holds for the opaque back plane alone.
#[test]
fn a_single_opaque_plane_renders_its_own_image_from_the_reference_view() {
    let device = Device::flex();
    let pose = look_at([0.5, 0.0, 2.0], [0.0, 0.0, -2.0], [0.0, 1.0, 0.0]);
    let g = geometry(6, pose);
    let camera = reference_camera(pose);
    let image = image_values(3);
    for (opaque, opaque_back) in [(2, false), (5, true), (0, true)] {
        let mut logits = single_plane_logits(6, opaque, &image);
        if opaque_back && opaque == 5 {
            for p in 0..W * H {
                logits[(5 * W * H + p) * 4 + 3] = -40.0; // the flag alone makes it opaque
            }
        }
        for compositing in [Compositing::Over, Compositing::Volume] {
            let (rgb, depth) = render(&device, &g, logits.clone(), opaque_back, &camera, compositing);
            for (i, (a, b)) in rgb.iter().zip(&image).enumerate() {
                assert!((a - b).abs() < 2e-6, "plane {opaque}, {compositing:?}: value {i}: {a} ≠ {b}");
                assert_eq!((a * 255.0).round(), (b * 255.0).round());
            }
            // Depth is the ray parameter of the hit: d_k·|d|/|d| with d's z = −1 in camera axes.
            for (i, z) in depth.iter().enumerate() {
                assert!(
                    (z - g.depths[opaque]).abs() < 1e-4 * g.depths[opaque],
                    "{compositing:?}: pixel {i}: depth {z} ≠ {}",
                    g.depths[opaque]
                );
            }
        }
    }
}

/// `Σ_k c_k α_k Π_{j<k}(1 − α_j) + Π_k(1 − α_k)·bg` in f64.
fn over_cpu(rgb: &[f32], alpha: &[f32], t: &[f32], bg: [f32; 3], planes: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let rays = alpha.len() / planes;
    let (mut c, mut depth, mut opacity) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..rays {
        let (mut through, mut col, mut z) = (1.0f64, [0.0f64; 3], 0.0);
        for k in 0..planes {
            let a = f64::from(alpha[r * planes + k]);
            for ch in 0..3 {
                col[ch] += through * a * f64::from(rgb[(r * planes + k) * 3 + ch]);
            }
            z += through * a * f64::from(t[r * planes + k]);
            through *= 1.0 - a;
        }
        c.extend((0..3).map(|ch| col[ch] + through * f64::from(bg[ch])));
        depth.push(z);
        opacity.push(1.0 - through);
    }
    (c, depth, opacity)
}

struct Composited {
    rgb: Vec<f32>,
    depth: Vec<f32>,
    opacity: Vec<f32>,
    d_rgb: Vec<f32>,
    d_alpha: Vec<f32>,
}

fn composite_probe(
    backend: Backend,
    compositing: Compositing,
    rgb: &[f32],
    alpha: &[f32],
    t: &[f32],
    planes: usize,
) -> Composited {
    let device = nerf_cli::backend::device(backend).autodiff();
    let rays = alpha.len() / planes;
    let c = Tensor::<3>::from_data(TensorData::new(rgb.to_vec(), [rays, planes, 3]), &device).require_grad();
    let a = Tensor::<2>::from_data(TensorData::new(alpha.to_vec(), [rays, planes]), &device).require_grad();
    let tt = Tensor::<2>::from_data(TensorData::new(t.to_vec(), [rays, planes]), &device);
    let bg = Tensor::<2>::from_data(TensorData::new([0.2f32, 0.5, 0.9].repeat(rays), [rays, 3]), &device);
    let norm = Tensor::<2>::from_data(
        TensorData::new((0..rays).map(|r| 1.0 + 0.1 * r as f32).collect::<Vec<_>>(), [rays, 1]),
        &device,
    );
    let out = match compositing {
        Compositing::Over => over_composite(c.clone(), a.clone(), tt, bg),
        Compositing::Volume => volume_composite(c.clone(), a.clone(), tt, norm, bg),
    };
    let w = Tensor::<2>::from_data(
        TensorData::new((0..rays * 3).map(|i| 0.3 + 0.1 * (i % 7) as f32).collect::<Vec<_>>(), [rays, 3]),
        &device,
    );
    let loss = (out.rgb.clone() * w).sum() + out.depth.clone().sum() * 0.1;
    let grads = loss.backward();
    Composited {
        rgb: tensor_values(out.rgb),
        depth: tensor_values(out.depth.unsqueeze_dim::<2>(1)),
        opacity: tensor_values(out.opacity.unsqueeze_dim::<2>(1)),
        d_rgb: tensor_values(c.grad(&grads).expect("colour gradient")),
        d_alpha: tensor_values(a.grad(&grads).expect("alpha gradient")),
    }
}

fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol * (1.0 + y.abs()), "{what}[{i}]: {x} vs {y}");
    }
}

/// Over compositing of known planes equals the closed form; the volume formulation (densities
/// `−ln(1 − α)/δ` at the plane hits through the NeRF renderer) equals it in values and
/// gradients; all three backends agree.
/// Plane colours, alphas and depths of 6 rays through 5 planes: an opaque back plane on ray
/// 0, a transparent hit on ray 1.
fn composite_inputs() -> (Vec<f32>, Vec<f32>, Vec<f32>, usize, usize) {
    let planes = 5;
    let mut rng = Rng::new(4, 4);
    let rays = 6;
    let rgb: Vec<f32> = (0..rays * planes * 3).map(|_| rng.uniform() as f32).collect();
    let mut alpha: Vec<f32> = (0..rays * planes).map(|_| rng.uniform_in(0.0, 0.9) as f32).collect();
    alpha[planes - 1] = 1.0; // an opaque back plane on ray 0
    alpha[planes + 2] = 0.0; // a transparent hit on ray 1
    let t: Vec<f32> =
        (0..rays * planes).map(|i| 1.0 + 0.3 * (i % planes) as f32 + 0.01 * (i / planes) as f32).collect();
    (rgb, alpha, t, rays, planes)
}

/// The alphas strictly inside (0, 1): at α = 1, −ln(1 − α) hits the clamp and its gradient is
/// 0 in the volume form, not the over form's.
fn inner_alphas(alpha: &[f32]) -> Vec<usize> {
    (0..alpha.len()).filter(|&i| alpha[i] > 0.0 && alpha[i] < 1.0).collect()
}

/// Both compositors on `backend` agree with flex's, values and gradients.
fn compositing_agrees_with_flex(backend: Backend) {
    let (rgb, alpha, t, _, planes) = composite_inputs();
    let pick = |v: &[f32]| inner_alphas(&alpha).iter().map(|&i| v[i]).collect::<Vec<_>>();
    for compositing in [Compositing::Over, Compositing::Volume] {
        let base = composite_probe(Backend::Flex, compositing, &rgb, &alpha, &t, planes);
        let other = composite_probe(backend, compositing, &rgb, &alpha, &t, planes);
        close(&other.rgb, &base.rgb, 1e-6, &format!("{backend:?} {compositing:?} rgb"));
        close(&other.d_rgb, &base.d_rgb, 1e-6, &format!("{backend:?} {compositing:?} d/dc"));
        close(&pick(&other.d_alpha), &pick(&base.d_alpha), 1e-5, &format!("{backend:?} {compositing:?} d/dα"));
    }
}

#[test]
fn compositing_agrees_across_the_cpu_backends() {
    compositing_agrees_with_flex(Backend::Ndarray);
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn compositing_agrees_on_wgpu() {
    require_wgpu("compositing_agrees_on_wgpu");
    compositing_agrees_with_flex(Backend::Wgpu);
}

#[test]
fn over_compositing_is_the_closed_form_and_equals_the_volume_formulation() {
    let (rgb, alpha, t, rays, planes) = composite_inputs();
    let (want_rgb, want_depth, want_opacity) = over_cpu(&rgb, &alpha, &t, [0.2, 0.5, 0.9], planes);
    let to32 = |v: Vec<f64>| v.into_iter().map(|x| x as f32).collect::<Vec<_>>();
    let over = composite_probe(Backend::Flex, Compositing::Over, &rgb, &alpha, &t, planes);
    close(&over.rgb, &to32(want_rgb), 1e-6, "over rgb");
    close(&over.depth, &to32(want_depth), 1e-6, "over depth");
    close(&over.opacity, &to32(want_opacity), 1e-6, "over opacity");
    let volume = composite_probe(Backend::Flex, Compositing::Volume, &rgb, &alpha, &t, planes);
    close(&volume.rgb, &over.rgb, 1e-5, "volume vs over rgb");
    close(&volume.depth, &over.depth, 1e-5, "volume vs over depth");
    close(&volume.d_rgb, &over.d_rgb, 1e-5, "volume vs over d/dc");
    let inner = inner_alphas(&alpha);
    let pick = |v: &[f32]| inner.iter().map(|&i| v[i]).collect::<Vec<_>>();
    close(&pick(&volume.d_alpha), &pick(&over.d_alpha), 1e-4, "volume vs over d/dα");
    // d rgb_r / d c_k = w_k · weight: the closed-form weights.
    for r in 0..rays {
        let mut through = 1.0f64;
        for k in 0..planes {
            let a = f64::from(alpha[r * planes + k]);
            let wk = through * a;
            let g = f64::from(over.d_rgb[(r * planes + k) * 3]);
            let loss_w = 0.3 + 0.1 * ((r * 3) % 7) as f64;
            assert!((g - wk * loss_w).abs() < 1e-5, "ray {r}, plane {k}: d/dc {g} ≠ {}", wk * loss_w);
            through *= 1.0 - a;
        }
    }
}

/// A small MPI seen from a view beside its reference camera, with a loss on the render.
struct WarpProbe {
    loss: f64,
    rgb: Vec<f32>,
    grad: Vec<f32>,
}

fn warp_logits() -> Vec<f32> {
    let mut rng = Rng::new(21, 3);
    (0..4 * W * H * 4).map(|_| rng.uniform_in(-2.0, 2.0) as f32).collect()
}

fn warp_probe(backend: Backend, logits: Vec<f32>, compositing: Compositing) -> WarpProbe {
    let device = nerf_cli::backend::device(backend).autodiff();
    let pose = IDENTITY_POSE;
    let g = geometry(4, pose);
    let target = Camera {
        c2w: look_at([0.35, -0.2, 0.1], [0.05, 0.0, -3.0], [0.0, 1.0, 0.0]),
        fx: 6.3,
        ..reference_camera(pose)
    };
    let mpi = Mpi::from_logits(g.clone(), true, logits, &device);
    let rays: RayBatchCpu = camera_rays(&target, 0.0, 10.0, None, [0.3, 0.6, 0.9]);
    let s = mpi.sample(&g.samples(&rays));
    let n = rays.len();
    let bg = Tensor::<2>::from_data(TensorData::new(rays.background.clone(), [n, 3]), &device);
    let out = match compositing {
        Compositing::Over => over_composite(s.rgb, s.alpha, s.t, bg),
        Compositing::Volume => volume_composite(s.rgb, s.alpha, s.t, s.ray_norm, bg),
    };
    let w = Tensor::<2>::from_data(
        TensorData::new((0..n * 3).map(|i| ((i * 37) % 11) as f32 / 11.0 - 0.4).collect::<Vec<_>>(), [n, 3]),
        &device,
    );
    let loss = (out.rgb.clone() * w).sum() + s.total_variation * 3.0;
    let grads = loss.backward();
    WarpProbe {
        loss: f64::from(loss.clone().into_scalar::<f32>()),
        rgb: tensor_values(out.rgb),
        grad: mpi
            .planes
            .iter()
            .flat_map(|p| {
                tensor_values(p.val().grad(&grads).unwrap_or_else(|| Tensor::zeros(p.val().dims(), &p.device())))
            })
            .collect(),
    }
}

/// Gradients through the homography warp, the bilinear reads, the back-plane rule, the
/// compositing and the total variation match central finite differences in the texel logits;
/// both compositors give the same gradients, and so do all three backends.
#[test]
fn gradients_through_the_warp_match_finite_differences_and_agree_across_cpu_backends() {
    let base = warp_logits();
    let probe = warp_probe(Backend::Flex, base.clone(), Compositing::Over);
    let touched: Vec<usize> = (0..base.len()).filter(|&i| probe.grad[i].abs() > 1e-3).collect();
    assert!(touched.len() > 100, "only {} logits get gradients", touched.len());
    // The opaque back plane's alpha logits are not used, so they get no gradient; its colours do.
    let back = 3 * W * H;
    assert!((back..4 * W * H).all(|p| probe.grad[p * 4 + 3] == 0.0), "the opaque back plane's alpha got a gradient");
    assert!((back..4 * W * H).any(|p| probe.grad[p * 4].abs() > 1e-3), "the back plane's colour got no gradient");
    let h = 1e-2f32;
    for &i in touched.iter().step_by(touched.len() / 12) {
        let mut plus = base.clone();
        plus[i] += h;
        let mut minus = base.clone();
        minus[i] -= h;
        let fd = (warp_probe(Backend::Flex, plus, Compositing::Over).loss
            - warp_probe(Backend::Flex, minus, Compositing::Over).loss)
            / (2.0 * f64::from(h));
        let g = f64::from(probe.grad[i]);
        assert!((fd - g).abs() < 2e-3 + 2e-2 * g.abs(), "logit {i}: autodiff {g} vs finite difference {fd}");
    }
    let volume = warp_probe(Backend::Flex, base.clone(), Compositing::Volume);
    close(&volume.rgb, &probe.rgb, 1e-5, "volume vs over render");
    close(&volume.grad, &probe.grad, 1e-4, "volume vs over gradient");
    warp_agrees_with_flex(Backend::Ndarray);
}

/// The warp's render and gradients on `backend` equal flex's.
fn warp_agrees_with_flex(backend: Backend) {
    let base = warp_logits();
    let probe = warp_probe(Backend::Flex, base.clone(), Compositing::Over);
    let other = warp_probe(backend, base, Compositing::Over);
    close(&other.rgb, &probe.rgb, 1e-6, &format!("{backend:?} render"));
    close(&other.grad, &probe.grad, 1e-5, &format!("{backend:?} gradient"));
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_warp_agrees_on_wgpu() {
    require_wgpu("the_warp_agrees_on_wgpu");
    warp_agrees_with_flex(Backend::Wgpu);
}

/// The total variation of a stack: 0 for constant planes; for a plane whose texel logits step
/// by one column (`sigmoid(a)` left of the step, `sigmoid(b)` right), a 2×2 neighbourhood that
/// straddles the step has two of its four pairs differing by `|σ(a) − σ(b)|` in each channel.
#[test]
fn the_total_variation_is_zero_for_flat_planes_and_counts_steps() {
    let device = Device::flex();
    let g = MpiGeometry { depths: vec![2.0], ..geometry(1, IDENTITY_POSE) };
    let camera = reference_camera(IDENTITY_POSE);
    // A ray hitting texture pixel (u, v) = (4.0, 3.0): corners (2..=3, 3..=4), straddling the
    // step between columns 3 and 4.
    let (o, d) = camera.ray_at(4.0, 3.0);
    let rays = RayBatchCpu {
        origins: o.to_vec(),
        directions: d.to_vec(),
        near: vec![0.0],
        far: vec![10.0],
        colors: vec![0.0; 3],
        background: vec![0.0; 3],
        image: vec![0],
    };
    let hits = g.samples(&rays);
    let flat = Mpi::from_logits(g.clone(), false, vec![0.7; W * H * 4], &device);
    assert_eq!(tensor_values(flat.sample(&hits).total_variation), vec![0.0]);
    let (a, b) = (-1.0f32, 2.0f32);
    let step: Vec<f32> = (0..W * H).flat_map(|p| [if p % W < 4 { a } else { b }; 4]).collect();
    let stepped = Mpi::from_logits(g, false, step, &device);
    let tv = tensor_values(stepped.sample(&hits).total_variation)[0];
    let sig = |x: f32| 1.0 / (1.0 + (-x).exp());
    let want = 2.0 * (sig(b) - sig(a)) / 4.0; // two of four pairs, mean over pairs and channels
    assert!((tv - want).abs() < 1e-6, "total variation {tv} ≠ {want}");
}

/// `model.kind = "mpi"` on the real fern (NDC): the auto geometry puts the texture around the
/// reference view and the planes inside the scene's bounds; 40 Adam steps of render-and-compare
/// raise the held-out PSNR well above the initial flat planes' (measured on flex: 12.63 →
/// 21.08 dB; with the preset's old lr 0.1 it was 13.02, so the bar catches a learning rate that
/// cannot move the logits).
#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn an_mpi_fit_on_fern_improves_on_its_initial_planes() {
    let fern = shared_data("an_mpi_fit_on_fern_improves_on_its_initial_planes", "nerf_llff_data/fern");
    let mut config =
        load_config(&repo_root().join("configs/fern-mpi.toml"), &[]).expect("configs/fern-mpi.toml").config;
    config.data.path = fern.display().to_string();
    config.data.downscale = 4; // 126×94
    config.model.mpi.planes = 16;
    config.train.steps = 40;
    config.train.max_seconds = 0.0;
    config.backend = Backend::Flex;
    let train = load_split(&config.data, Split::Train).expect("fern train");
    let val = load_split(&config.data, Split::Val).expect("fern val");
    let SceneModelConfig::Mpi(shape) = SceneModelConfig::from_run(&config, &train) else {
        panic!("kind mpi builds an MPI")
    };
    let g = &shape.geometry;
    let (w, h) = (train.frames[0].image.width, train.frames[0].image.height);
    assert!(g.width > w && g.height > h, "the texture {}×{} is not padded around {w}×{h}", g.width, g.height);
    assert!(g.ndc.is_some() && g.depths.windows(2).all(|d| d[0] < d[1]), "planes {:?}", g.depths);
    let device = Device::flex();
    let score = |model: &SceneModel| {
        let r = render_frame(model, &val, 0, 8192, &device, &Appearance::Mean);
        nerf_core::eval::frame_quality(&r, &val, 0).0
    };
    let before = score(&SceneModelConfig::Mpi(shape.clone()).init(&device));
    let fit =
        nerf_core::train::fit_scene(&config, &train, None, &device, None, &mut |_| std::ops::ControlFlow::Continue(()))
            .expect("fit");
    let after = score(&fit.state.model);
    assert!(after > before + 6.0 && after > 19.0, "val PSNR {before:.2} → {after:.2} dB after 40 steps");
}

/// The MPI scene model on a world-space scene (the procedural spheres, reference camera at the
/// mean pose) renders the same frame with either compositor, with depths inside its planes.
#[test]
fn the_mpi_scene_model_renders_the_same_with_either_compositor() {
    let device = Device::flex();
    let scene = nerf_data::ProceduralScene::default().split(Split::Train, 3, 12, [1.0; 3]);
    let config = nerf_core::config::load_config_str(
        "[data]\nkind = \"procedural\"\n[train]\nbatch_size = 64\n[model]\nkind = \"mpi\"\n[model.mpi]\nplanes = 6\n",
        "inline.toml",
        &[],
    )
    .expect("inline config")
    .config;
    let SceneModelConfig::Mpi(shape) = SceneModelConfig::from_run(&config, &scene) else {
        panic!("kind mpi builds an MPI")
    };
    let over = SceneModelConfig::Mpi(MpiModelConfig { compositing: Compositing::Over, ..shape.clone() }).init(&device);
    let volume = SceneModelConfig::Mpi(MpiModelConfig { compositing: Compositing::Volume, ..shape }).init(&device);
    let a = render_frame(&over, &scene, 1, 64, &device, &Appearance::Mean);
    let b = render_frame(&volume, &scene, 1, 64, &device, &Appearance::Mean);
    close(&a.rgb.pixels, &b.rgb.pixels, 1e-5, "procedural render");
    close(&a.depth, &b.depth, 1e-4, "procedural depth");
    let g = &over.mpi().expect("an MPI").config.geometry;
    assert!(a.depth.iter().all(|z| z.is_finite() && *z >= 0.0), "depths {:?}", &a.depth[..4]);
    assert!(g.depths.windows(2).all(|d| d[0] < d[1]) && g.depths[0] >= scene.near, "planes {:?}", g.depths);
}
