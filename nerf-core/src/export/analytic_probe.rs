//! The procedural scene as a [`FieldProbe`]: its exact density and its closed-form render
//! (`ProceduralScene::trace_ray`), so that exports can be checked against known spheres.

use nerf_data::{ProceduralScene, RayBatchCpu};

use crate::export::probe::{FieldProbe, RenderedRays};

impl FieldProbe for ProceduralScene {
    fn density(&self, points: &[f32]) -> Vec<f32> {
        points.chunks_exact(3).map(|p| ProceduralScene::density(self, [p[0], p[1], p[2]])).collect()
    }

    fn render(&self, rays: &RayBatchCpu) -> RenderedRays {
        let mut out = RenderedRays::default();
        for i in 0..rays.len() {
            let v = |a: &[f32]| [a[i * 3], a[i * 3 + 1], a[i * 3 + 2]];
            let (rgb, opacity, depth) =
                self.trace_ray(v(&rays.origins), v(&rays.directions), rays.near[i], rays.far[i], [0.0; 3]);
            out.rgb.extend_from_slice(&rgb);
            out.opacity.push(opacity);
            out.depth.push(depth);
        }
        out
    }
}
