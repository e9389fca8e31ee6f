//! Mesh and point-cloud exports against known geometry: the procedural spheres (exact density
//! and exact renders, `ProceduralScene` as a `FieldProbe`), whose surfaces, volumes and
//! colours are known in closed form.

use nerf_core::export::{FieldProbe, MeshOptions, PointCloudOptions, ToWorld, auto_threshold, mesh_field, point_cloud};
use nerf_data::vector::dot;
use nerf_data::{Aabb, ProceduralScene, Sphere, Split};

/// Signed distance to the union of the spheres (exact outside it, a bound inside).
fn union_distance(scene: &ProceduralScene, p: [f32; 3]) -> f32 {
    scene
        .spheres
        .iter()
        .map(|s| {
            let d = [p[0] - s.centre[0], p[1] - s.centre[1], p[2] - s.centre[2]];
            dot(d, d).sqrt() - s.radius
        })
        .fold(f32::INFINITY, f32::min)
}

fn two_apart(density: f32) -> ProceduralScene {
    ProceduralScene {
        spheres: vec![
            Sphere { centre: [-0.45, 0.1, 0.0], radius: 0.4, density, color: [0.9, 0.2, 0.1] },
            Sphere { centre: [0.5, -0.2, 0.1], radius: 0.3, density, color: [0.1, 0.3, 0.85] },
        ],
    }
}

const OPTIONS: MeshOptions = MeshOptions { resolution: 64, smooth: 0, largest: 0, colors: false };

#[test]
fn the_mesh_of_the_quickstart_spheres_lies_on_their_union_and_is_closed() {
    let scene = ProceduralScene::default();
    // Half the smallest density (σ 8): every sphere's boundary, overlaps inside.
    let (mesh, report) = mesh_field(&scene, Aabb::cube(1.0), 4.0, &OPTIONS).expect("mesh");
    let cell = report.cell;
    assert!((cell - 2.0 / 64.0).abs() < 1e-7);
    assert_eq!(mesh.open_and_nonmanifold_edges(), (0, 0));
    assert_eq!(report.components, 1, "the three spheres overlap: one surface");
    let d: Vec<f32> = mesh.vertices.iter().map(|v| union_distance(&scene, *v).abs()).collect();
    let worst = d.iter().copied().fold(0.0f32, f32::max);
    let mean = d.iter().sum::<f32>() / d.len() as f32;
    // Every vertex sits on a lattice edge that crosses the surface, so within a cell's
    // diagonal of it; a step density puts it at a fixed fraction of the edge.
    assert!(worst <= 3f32.sqrt() * cell, "worst {worst} vs cell {cell}");
    assert!(mean < 0.5 * cell, "mean {mean}");
    // Normals point out of the union: along the gradient of the distance.
    for (v, n) in mesh.vertices.iter().zip(&mesh.normals).step_by(97) {
        let h = 1e-3;
        let g = [0, 1, 2].map(|k| {
            let (mut a, mut b) = (*v, *v);
            a[k] += h;
            b[k] -= h;
            union_distance(&scene, a) - union_distance(&scene, b)
        });
        assert!(dot(g, *n) > 0.0, "{v:?}: normal {n:?}, gradient {g:?}");
    }
}

#[test]
fn two_spheres_enclose_their_analytic_volume_and_carry_their_colours() {
    let scene = two_apart(30.0);
    let options = MeshOptions { colors: true, ..OPTIONS };
    let (mesh, report) = mesh_field(&scene, Aabb::cube(1.0), 15.0, &options).expect("mesh");
    assert_eq!(report.components, 2);
    assert_eq!(mesh.open_and_nonmanifold_edges(), (0, 0));
    let want: f64 = scene.spheres.iter().map(|s| 4.0 / 3.0 * std::f64::consts::PI * f64::from(s.radius).powi(3)).sum();
    let got = mesh.volume();
    assert!((got - want).abs() / want < 0.03, "volume {got} vs {want}");
    // Each vertex renders its own sphere's colour (the ray looks at it along the normal).
    assert_eq!(report.unseen, 0);
    for (v, c) in mesh.vertices.iter().zip(&mesh.colors) {
        let s = if v[0] < 0.0 { &scene.spheres[0] } else { &scene.spheres[1] };
        assert!((0..3).all(|k| (c[k] - s.color[k]).abs() < 0.02), "{v:?}: {c:?} vs {:?}", s.color);
    }
    // The largest component alone is the bigger sphere.
    let (big, report) =
        mesh_field(&scene, Aabb::cube(1.0), 15.0, &MeshOptions { largest: 1, ..OPTIONS }).expect("mesh");
    assert_eq!(report.components, 2);
    assert!(big.vertices.iter().all(|v| v[0] < 0.0));
    let one = 4.0 / 3.0 * std::f64::consts::PI * 0.4f64.powi(3);
    assert!((big.volume() - one).abs() / one < 0.03, "{} vs {one}", big.volume());
}

#[test]
fn auto_threshold_is_half_a_solid_density_and_its_mesh_keeps_the_volume() {
    let scene = two_apart(30.0);
    let train = scene.split(Split::Train, 8, 24, [1.0; 3]);
    let cloud = point_cloud(&scene, &train, PointCloudOptions { count: 512, min_opacity: 0.9, seed: 1 });
    assert_eq!(cloud.points.len(), 512);
    // Every expected-depth point lies inside a sphere, where σ = 30: the median is 30.
    let threshold = auto_threshold(&scene, &cloud.points).expect("points");
    assert_eq!(threshold, 15.0);
    let (mesh, _) = mesh_field(&scene, Aabb::cube(1.0), threshold, &OPTIONS).expect("mesh");
    let want: f64 = scene.spheres.iter().map(|s| 4.0 / 3.0 * std::f64::consts::PI * f64::from(s.radius).powi(3)).sum();
    assert!((mesh.volume() - want).abs() / want < 0.03);
}

#[test]
fn point_clouds_lie_on_the_spheres_within_the_depth_light_reaches() {
    // Dense spheres stop rays at their surface; soft ones let them in by about 1/σ.
    // Measured: σ 400: worst 0.0025, mean 0.0016; σ 30: worst 0.033, mean 0.021.
    for density in [400.0f32, 30.0] {
        let scene = two_apart(density);
        let train = scene.split(Split::Train, 12, 48, [1.0; 3]);
        let options = PointCloudOptions { count: 1500, min_opacity: 0.9, seed: 7 };
        let cloud = point_cloud(&scene, &train, options);
        assert_eq!(cloud.points.len(), 1500);
        assert_eq!(cloud, point_cloud(&scene, &train, options), "seeded");
        let depth: Vec<f32> = cloud.points.iter().map(|p| -union_distance(&scene, *p)).collect();
        let worst = depth.iter().copied().fold(0.0f32, |a, d| a.max(d.abs()));
        let mean = depth.iter().sum::<f32>() / depth.len() as f32;
        // Inside (positive depth), on average within the mean free path 1/σ.
        assert!(worst < 3.0 / density, "σ {density}: worst {worst}");
        assert!(mean > 0.0 && mean < 1.0 / density, "σ {density}: mean depth {mean}");
        // Colours are the sphere's, but for rays that graze one sphere before the other.
        let off: Vec<f32> = cloud
            .points
            .iter()
            .zip(&cloud.colors)
            .map(|(p, c)| {
                let s = if p[0] < 0.0 { &scene.spheres[0] } else { &scene.spheres[1] };
                (0..3).map(|k| (c[k] - s.color[k]).abs()).fold(0.0f32, f32::max)
            })
            .collect();
        assert!(off.iter().filter(|&&e| e < 0.01).count() * 100 >= 95 * off.len(), "σ {density}");
        assert!(off.iter().all(|&e| e < 0.1), "σ {density}");
    }
    // Nothing opaque, nothing kept: a scene of one faint sphere.
    let faint = ProceduralScene { spheres: vec![Sphere { density: 0.5, ..two_apart(1.0).spheres[0] }] };
    let train = faint.split(Split::Train, 4, 16, [1.0; 3]);
    let cloud = point_cloud(&faint, &train, PointCloudOptions { count: 100, min_opacity: 0.9, seed: 0 });
    assert!(cloud.points.is_empty());
    assert_eq!(cloud.rendered, 4 * 16 * 16, "every pixel was tried");
    assert!(auto_threshold(&faint, &cloud.points).is_none());
}

#[test]
fn a_threshold_outside_the_densities_is_refused_with_their_range() {
    let scene = two_apart(30.0);
    let e = mesh_field(&scene, Aabb::cube(1.0), 50.0, &OPTIONS).expect_err("nothing above 50");
    let msg = e.to_string();
    assert!(msg.contains("0 .. 30") && msg.contains("threshold 50"), "{msg}");
    let probe: &dyn FieldProbe = &scene;
    assert_eq!(probe.density(&[-0.45, 0.1, 0.0, 2.0, 2.0, 2.0]), vec![30.0, 0.0]);
}

#[test]
fn exports_of_the_procedural_scene_are_already_in_its_frame() {
    let train = ProceduralScene::default().split(Split::Train, 2, 8, [1.0; 3]);
    let w = ToWorld::of(&train);
    assert_eq!(w.apply([0.25, -0.5, 0.75]), [0.25, -0.5, 0.75]);
    assert!(!w.flips_at([0.0; 3]));
}

/// A ball given in fern's own (file) coordinates, seen by the model in NDC: densities are
/// looked up through the same map the export writes with.
struct BallInFileFrame {
    to_world: ToWorld,
    centre: [f32; 3],
    radius: f32,
}

impl FieldProbe for BallInFileFrame {
    fn density(&self, points: &[f32]) -> Vec<f32> {
        points
            .chunks_exact(3)
            .map(|q| {
                let p = self.to_world.apply([q[0], q[1], q[2]]);
                let d = [p[0] - self.centre[0], p[1] - self.centre[1], p[2] - self.centre[2]];
                if dot(d, d) < self.radius * self.radius { 10.0 } else { 0.0 }
            })
            .collect()
    }

    fn render(&self, _rays: &nerf_data::RayBatchCpu) -> nerf_core::export::RenderedRays {
        unreachable!("the mesh is exported without colours")
    }
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn a_forward_facing_mesh_comes_out_in_the_capture_frame_and_outward() {
    // fern in NDC: the lattice lives in NDC between the scene's depth bounds, the vertices are
    // mapped through NDC⁻¹ and LLFF's rescale and recentring (undone), and NDC's reversal of
    // orientation is undone by rewinding. A ball 3 (rescaled) units in front of the average
    // camera, stated in the file's frame, must come out there, closed and outward.
    let root = nerf_tests::shared_data("a_forward_facing_mesh_comes_out_in_the_capture_frame", "nerf_llff_data/fern");
    let train =
        nerf_data::formats::llff::load_llff(&root, Split::Train, &nerf_data::DataSection::default()).expect("fern");
    let to_world = ToWorld::of(&train);
    assert!(train.ndc.is_some() && to_world.flips_at([0.0, 0.0, 0.0]));
    let scale = train.to_source.scale;
    let centre = train.to_source.apply([0.0, 0.0, -3.0]);
    let radius = 0.6 * scale;
    let ball = BallInFileFrame { to_world, centre, radius };
    let ndc = train.ndc.expect("ndc");
    let z = |depth: f32| ndc.from_world([0.0, 0.0, -depth])[2];
    let mesh_box = Aabb { min: [-0.5, -0.5, z(2.0)], max: [0.5, 0.5, z(4.5)] };
    let (mut mesh, _) = mesh_field(&ball, mesh_box, 5.0, &OPTIONS).expect("mesh");
    assert_eq!(mesh.open_and_nonmanifold_edges(), (0, 0));
    // Outward in NDC; the map to the world reverses orientation, which `mesh` undoes.
    assert!(mesh.volume() > 0.0);
    ball.to_world.mesh(&mut mesh);
    let want = 4.0 / 3.0 * std::f64::consts::PI * f64::from(radius).powi(3);
    let got = mesh.volume();
    assert!((got - want).abs() / want < 0.05, "volume {got} vs {want}");
    let off: Vec<f32> = mesh
        .vertices
        .iter()
        .map(|v| {
            let d = [v[0] - centre[0], v[1] - centre[1], v[2] - centre[2]];
            (dot(d, d).sqrt() - radius).abs() / radius
        })
        .collect();
    let mean = off.iter().sum::<f32>() / off.len() as f32;
    // Measured: volume 1872.8 against 1870.4, mean radial error 1.8 % of the radius (a step
    // density puts vertices mid-edge, and an NDC cell is 0.07 rescaled units deep there).
    assert!(mean < 0.03, "mean radial error {mean} of the radius");
    // The recomputed normals point out of the ball in the file's frame.
    for (v, n) in mesh.vertices.iter().zip(&mesh.normals).step_by(53) {
        assert!(dot([v[0] - centre[0], v[1] - centre[1], v[2] - centre[2]], *n) > 0.0);
    }
}
