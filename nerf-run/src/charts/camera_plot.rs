//! A picture of a scene's cameras: top (x–y) and side (x–z) views of the camera frusta, the
//! scene box, the world origin and a capture's sparse points (COLMAP's `points3D`; points
//! outside the cameras' and box's extent are clipped). No text is drawn (the command prints the legend), so no
//! font is needed.

use nerf_data::{Aabb, Camera, SceneSplit};

const SIDE: usize = 480;
const PAD: f32 = 24.0;

/// Colours of the splits in the picture, in `inspect`'s legend order.
pub const SPLIT_COLORS: [[u8; 3]; 3] = [[31, 119, 180], [255, 127, 14], [44, 160, 44]];
const BOX: [u8; 3] = [120, 120, 120];
const AXES: [u8; 3] = [200, 200, 200];
const POINTS: [u8; 3] = [170, 120, 70];

struct Canvas {
    width: usize,
    data: Vec<u8>,
}

impl Canvas {
    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= SIDE {
            return;
        }
        let i = (y as usize * self.width + x as usize) * 3;
        self.data[i..i + 3].copy_from_slice(&c);
    }

    fn line(&mut self, a: (f32, f32), b: (f32, f32), c: [u8; 3]) {
        let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 4 * SIDE);
        for s in 0..=steps {
            let t = s as f32 / steps as f32;
            self.put((a.0 + (b.0 - a.0) * t).round() as i64, (a.1 + (b.1 - a.1) * t).round() as i64, c);
        }
    }
}

/// One panel: world axes `(u, v)` mapped into `[x0, x0 + SIDE)`.
struct Panel {
    x0: f32,
    u: usize,
    v: usize,
    centre: [f32; 2],
    scale: f32,
}

impl Panel {
    fn map(&self, p: [f32; 3]) -> (f32, f32) {
        let h = SIDE as f32 / 2.0;
        (self.x0 + h + (p[self.u] - self.centre[0]) * self.scale, h - (p[self.v] - self.centre[1]) * self.scale)
    }
}

fn frustum(camera: &Camera, depth: f32) -> ([f32; 3], [[f32; 3]; 4]) {
    let o = camera.centre();
    let corners = [
        (0.0, 0.0),
        (camera.width as f32, 0.0),
        (camera.width as f32, camera.height as f32),
        (0.0, camera.height as f32),
    ]
    .map(|(u, v)| {
        let (_, d) = camera.ray_at(u, v);
        [o[0] + d[0] * depth, o[1] + d[1] * depth, o[2] + d[2] * depth]
    });
    (o, corners)
}

fn box_corners(b: &Aabb) -> Vec<[f32; 3]> {
    (0..8).map(|i| [0, 1, 2].map(|k| if (i >> k) & 1 == 1 { b.max[k] } else { b.min[k] })).collect()
}

/// Draws `splits` (with their colours) into an RGB8 buffer of `2·SIDE × SIDE`; returns
/// `(width, height, pixels)`.
pub fn plot_cameras(splits: &[(&SceneSplit, [u8; 3])]) -> (usize, usize, Vec<u8>) {
    let width = 2 * SIDE;
    let mut canvas = Canvas { width, data: vec![255; width * SIDE * 3] };
    // Extent: camera centres and the scene box.
    let mut points: Vec<[f32; 3]> =
        splits.iter().flat_map(|(s, _)| s.frames.iter().map(|f| f.camera.centre())).collect();
    if let Some((s, _)) = splits.first() {
        points.extend(box_corners(&s.scene_box));
    }
    let bounds = Aabb::around(points.iter().copied()).unwrap_or(Aabb::cube(1.0));
    let extent = (0..3).map(|k| bounds.max[k] - bounds.min[k]).fold(1e-3f32, f32::max);
    let scale = (SIDE as f32 - 2.0 * PAD) / extent;
    let mid = |k: usize| (bounds.max[k] + bounds.min[k]) / 2.0;
    let depth = 0.08 * extent;
    for (i, (u, v)) in [(0usize, 1usize), (0, 2)].into_iter().enumerate() {
        let panel = Panel { x0: (i * SIDE) as f32, u, v, centre: [mid(u), mid(v)], scale };
        // Origin axes.
        let o = panel.map([0.0; 3]);
        canvas.line((o.0 - 8.0, o.1), (o.0 + 8.0, o.1), AXES);
        canvas.line((o.0, o.1 - 8.0), (o.0, o.1 + 8.0), AXES);
        if let Some((s, _)) = splits.first() {
            for p in &s.points {
                let (x, y) = panel.map(*p);
                canvas.put(x.round() as i64, y.round() as i64, POINTS);
            }
            let c = box_corners(&s.scene_box);
            for a in 0..8 {
                for k in 0..3 {
                    let b = a ^ (1 << k);
                    if b > a {
                        canvas.line(panel.map(c[a]), panel.map(c[b]), BOX);
                    }
                }
            }
        }
        for (split, color) in splits {
            for f in &split.frames {
                let (centre, corners) = frustum(&f.camera, depth);
                let pc = panel.map(centre);
                for (k, corner) in corners.iter().enumerate() {
                    canvas.line(pc, panel.map(*corner), *color);
                    canvas.line(panel.map(*corner), panel.map(corners[(k + 1) % 4]), *color);
                }
                for dx in -1..=1 {
                    for dy in -1..=1 {
                        canvas.put(pc.0.round() as i64 + dx, pc.1.round() as i64 + dy, [0, 0, 0]);
                    }
                }
            }
        }
    }
    // Separator between the panels.
    canvas.line((SIDE as f32, 0.0), (SIDE as f32, SIDE as f32), AXES);
    (width, SIDE, canvas.data)
}
