//! A small software rasterizer: triangles, a z-buffer, near-plane clipping and flat Lambert
//! shading. No GPU and no system libraries, so `cargo test` renders anywhere.

use crate::layout::TableTexture;
use crate::scene::{Paint, Part, Quat, Solid, Vec3};
use rapier3d::math::Pose;

pub use reinbot_core::Image;

/// A pinhole camera: where it is, where it looks, its vertical field of view.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    pub eye: Vec3,
    pub forward: Vec3,
    pub up: Vec3,
    pub fov_y: f32,
}

impl Camera {
    pub fn look_at(eye: Vec3, target: Vec3, up_hint: Vec3, fov_y: f32) -> Self {
        let forward = (target - eye).normalize();
        let right = forward.cross(up_hint).normalize();
        let up = right.cross(forward);
        Self {
            eye,
            forward,
            up,
            fov_y,
        }
    }

    fn basis(&self) -> (Vec3, Vec3, Vec3) {
        let right = self.forward.cross(self.up).normalize();
        (right, self.up, self.forward)
    }
}

/// Triangle soup of a unit solid, with one normal per triangle.
struct UnitMesh {
    tris: Vec<([Vec3; 3], Vec3)>,
}

fn box_mesh() -> UnitMesh {
    let mut tris = Vec::with_capacity(12);
    // Each face: normal axis, sign; corners in counter-clockwise order seen from outside.
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let corner = |a: f32, b: f32| {
                let mut p = [0.0f32; 3];
                p[axis] = sign;
                p[u] = a;
                p[v] = b;
                Vec3::new(p[0], p[1], p[2])
            };
            let mut n = [0.0f32; 3];
            n[axis] = sign;
            let normal = Vec3::new(n[0], n[1], n[2]);
            let quad = if sign > 0.0 {
                [
                    corner(-1.0, -1.0),
                    corner(1.0, -1.0),
                    corner(1.0, 1.0),
                    corner(-1.0, 1.0),
                ]
            } else {
                [
                    corner(-1.0, -1.0),
                    corner(-1.0, 1.0),
                    corner(1.0, 1.0),
                    corner(1.0, -1.0),
                ]
            };
            tris.push(([quad[0], quad[1], quad[2]], normal));
            tris.push(([quad[0], quad[2], quad[3]], normal));
        }
    }
    UnitMesh { tris }
}

const CYLINDER_SIDES: usize = 12;

fn cylinder_mesh() -> UnitMesh {
    let mut tris = Vec::new();
    let ring: Vec<Vec3> = (0..CYLINDER_SIDES)
        .map(|i| {
            let a = i as f32 / CYLINDER_SIDES as f32 * std::f32::consts::TAU;
            Vec3::new(a.cos(), a.sin(), 0.0)
        })
        .collect();
    for i in 0..CYLINDER_SIDES {
        let (a, b) = (ring[i], ring[(i + 1) % CYLINDER_SIDES]);
        let top = Vec3::Z;
        let bottom = -Vec3::Z;
        tris.push(([top, a + top, b + top], Vec3::Z));
        tris.push(([bottom, b + bottom, a + bottom], -Vec3::Z));
        let n = ((a + b) * 0.5).normalize();
        tris.push(([a + bottom, b + bottom, b + top], n));
        tris.push(([a + bottom, b + top, a + top], n));
    }
    UnitMesh { tris }
}

/// What changes a part's colour at draw time.
#[derive(Debug, Clone, Copy)]
pub struct Lights {
    pub led: bool,
    pub bulb: bool,
}

/// Reusable buffers and meshes; one per environment so rendering allocates nothing per frame.
pub struct Renderer {
    cube: UnitMesh,
    cylinder: UnitMesh,
    depth: Vec<f32>,
    light_dir: Vec3,
}

impl Default for Renderer {
    fn default() -> Self {
        Self {
            cube: box_mesh(),
            cylinder: cylinder_mesh(),
            depth: Vec::new(),
            light_dir: Vec3::new(0.3, -0.5, 1.0).normalize(),
        }
    }
}

const NEAR: f32 = 0.01;
const AMBIENT: f32 = 0.45;
const DIFFUSE: f32 = 0.55;
const SKY: [f32; 3] = [0.55, 0.6, 0.68];

/// A vertex after the view transform, carrying world x/y for textures.
#[derive(Clone, Copy)]
struct CamVertex {
    c: Vec3,
    world_xy: [f32; 2],
}

impl Renderer {
    /// Draws `parts` (with bodies looked up through `pose_of`) into `out` as seen by `camera`.
    pub fn render(
        &mut self,
        parts: &[Part],
        pose_of: &dyn Fn(&Part) -> Pose,
        lights: Lights,
        camera: &Camera,
        out: &mut Image,
    ) {
        let (w, h) = (out.width as usize, out.height as usize);
        self.depth.clear();
        self.depth.resize(w * h, 0.0);
        let sky = to_u8(SKY);
        for px in out.data.chunks_exact_mut(3) {
            px.copy_from_slice(&sky);
        }
        let (right, up, forward) = camera.basis();
        let focal = (h as f32 / 2.0) / (camera.fov_y / 2.0).tan();
        let view = |p: Vec3| {
            let d = p - camera.eye;
            CamVertex {
                c: Vec3::new(d.dot(right), d.dot(up), d.dot(forward)),
                world_xy: [p.x, p.y],
            }
        };
        for part in parts {
            let pose = pose_of(part);
            let (mesh, scale) = match part.solid {
                Solid::Box { half } => (&self.cube, Vec3::new(half[0], half[1], half[2])),
                Solid::Cylinder {
                    radius,
                    half_height,
                } => (&self.cylinder, Vec3::new(radius, radius, half_height)),
            };
            for (verts, normal) in &mesh.tris {
                let n_world = pose.rotation * (*normal / scale).normalize();
                let world = verts.map(|v| pose.transform_point(v * scale));
                // Back-face culling: skip triangles facing away from the eye.
                if n_world.dot(world[0] - camera.eye) >= 0.0 {
                    continue;
                }
                let shade = AMBIENT + DIFFUSE * n_world.dot(self.light_dir).max(0.0);
                let tri = world.map(view);
                let (clipped, n) = clip_near(tri);
                for k in 1..n.saturating_sub(1) {
                    raster(
                        [clipped[0], clipped[k], clipped[k + 1]],
                        part.paint,
                        lights,
                        shade,
                        focal,
                        out,
                        &mut self.depth,
                    );
                }
            }
        }
    }
}

fn to_u8(c: [f32; 3]) -> [u8; 3] {
    c.map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8)
}

/// Sutherland–Hodgman against the plane z = NEAR in camera space: clipping a triangle by one
/// plane leaves at most 4 vertices; returns them and how many there are.
fn clip_near(tri: [CamVertex; 3]) -> ([CamVertex; 4], usize) {
    let mut out = [tri[0]; 4];
    let mut n = 0;
    for i in 0..3 {
        let (a, b) = (tri[i], tri[(i + 1) % 3]);
        let (ia, ib) = (a.c.z >= NEAR, b.c.z >= NEAR);
        if ia {
            out[n] = a;
            n += 1;
        }
        if ia != ib {
            let t = (NEAR - a.c.z) / (b.c.z - a.c.z);
            out[n] = CamVertex {
                c: a.c + (b.c - a.c) * t,
                world_xy: [
                    a.world_xy[0] + (b.world_xy[0] - a.world_xy[0]) * t,
                    a.world_xy[1] + (b.world_xy[1] - a.world_xy[1]) * t,
                ],
            };
            n += 1;
        }
    }
    (out, n)
}

fn table_texture(base: [f32; 3], texture: TableTexture, xy: [f32; 2]) -> [f32; 3] {
    let factor = match texture {
        TableTexture::Plain => 1.0,
        TableTexture::Checker => {
            let (i, j) = ((xy[0] / 0.08).floor() as i32, (xy[1] / 0.08).floor() as i32);
            if (i + j).rem_euclid(2) == 0 { 1.0 } else { 0.7 }
        }
        TableTexture::Stripes => {
            if ((xy[0] / 0.05).floor() as i32).rem_euclid(2) == 0 {
                1.0
            } else {
                0.8
            }
        }
    };
    base.map(|c| c * factor)
}

fn paint_color(paint: Paint, lights: Lights) -> [f32; 3] {
    match paint {
        Paint::Flat(c) | Paint::Table(c, _) => c,
        Paint::Led => {
            if lights.led {
                [0.2, 1.0, 0.3]
            } else {
                [0.08, 0.25, 0.1]
            }
        }
        Paint::Bulb => {
            if lights.bulb {
                [1.0, 0.95, 0.4]
            } else {
                [0.35, 0.33, 0.25]
            }
        }
    }
}

fn raster(
    tri: [CamVertex; 3],
    paint: Paint,
    lights: Lights,
    shade: f32,
    focal: f32,
    out: &mut Image,
    depth: &mut [f32],
) {
    let (w, h) = (out.width as i32, out.height as i32);
    let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
    // Screen position and 1/z of each vertex.
    let s = tri.map(|v| {
        let inv_z = 1.0 / v.c.z;
        (
            cx + v.c.x * focal * inv_z,
            cy - v.c.y * focal * inv_z,
            inv_z,
        )
    });
    let area = (s[1].0 - s[0].0) * (s[2].1 - s[0].1) - (s[1].1 - s[0].1) * (s[2].0 - s[0].0);
    if area.abs() < 1e-12 {
        return;
    }
    let min_x = s
        .iter()
        .map(|p| p.0)
        .fold(f32::INFINITY, f32::min)
        .floor()
        .max(0.0) as i32;
    let max_x = s
        .iter()
        .map(|p| p.0)
        .fold(f32::NEG_INFINITY, f32::max)
        .ceil()
        .min(w as f32 - 1.0) as i32;
    let min_y = s
        .iter()
        .map(|p| p.1)
        .fold(f32::INFINITY, f32::min)
        .floor()
        .max(0.0) as i32;
    let max_y = s
        .iter()
        .map(|p| p.1)
        .fold(f32::NEG_INFINITY, f32::max)
        .ceil()
        .min(h as f32 - 1.0) as i32;
    if min_x > max_x || min_y > max_y {
        return;
    }
    let flat = to_u8(paint_color(paint, lights).map(|c| c * shade));
    let textured = match paint {
        Paint::Table(base, texture) if texture != TableTexture::Plain => Some((base, texture)),
        _ => None,
    };
    let inv_area = 1.0 / area;
    for y in min_y..=max_y {
        let py = y as f32 + 0.5;
        for x in min_x..=max_x {
            let px = x as f32 + 0.5;
            let w0 =
                ((s[2].0 - s[1].0) * (py - s[1].1) - (s[2].1 - s[1].1) * (px - s[1].0)) * inv_area;
            let w1 =
                ((s[0].0 - s[2].0) * (py - s[2].1) - (s[0].1 - s[2].1) * (px - s[2].0)) * inv_area;
            let w2 = 1.0 - w0 - w1;
            if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                continue;
            }
            let inv_z = w0 * s[0].2 + w1 * s[1].2 + w2 * s[2].2;
            let idx = (y * w + x) as usize;
            if inv_z <= depth[idx] {
                continue;
            }
            depth[idx] = inv_z;
            let color = match textured {
                None => flat,
                Some((base, texture)) => {
                    // Perspective-correct world position for the texture lookup.
                    let wx = (w0 * tri[0].world_xy[0] * s[0].2
                        + w1 * tri[1].world_xy[0] * s[1].2
                        + w2 * tri[2].world_xy[0] * s[2].2)
                        / inv_z;
                    let wy = (w0 * tri[0].world_xy[1] * s[0].2
                        + w1 * tri[1].world_xy[1] * s[1].2
                        + w2 * tri[2].world_xy[1] * s[2].2)
                        / inv_z;
                    to_u8(table_texture(base, texture, [wx, wy]).map(|c| c * shade))
                }
            };
            out.data[idx * 3..idx * 3 + 3].copy_from_slice(&color);
        }
    }
}

/// Rotation about z by `yaw`.
pub fn yaw_rotation(yaw: f32) -> Quat {
    Quat::from_rotation_z(yaw)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_in_front_of_the_camera_covers_the_centre_and_not_the_corners() {
        let parts = vec![Part {
            body: None,
            local: Pose::from_translation(Vec3::new(0.0, 0.0, 0.0)),
            solid: Solid::Box {
                half: [0.1, 0.1, 0.1],
            },
            paint: Paint::Flat([1.0, 0.0, 0.0]),
        }];
        let camera = Camera::look_at(Vec3::new(0.0, -1.0, 0.0), Vec3::ZERO, Vec3::Z, 0.8);
        let mut image = Image::new(32, 32);
        Renderer::default().render(
            &parts,
            &|p: &Part| p.local,
            Lights {
                led: false,
                bulb: false,
            },
            &camera,
            &mut image,
        );
        let centre = image.pixel(16, 16);
        assert!(centre[0] > 100 && centre[1] < 20, "centre is {centre:?}");
        assert_eq!(image.pixel(0, 0), to_u8(SKY));
    }

    #[test]
    fn nearer_surfaces_hide_farther_ones_whatever_the_draw_order() {
        let near = Part {
            body: None,
            local: Pose::from_translation(Vec3::new(0.0, -0.3, 0.0)),
            solid: Solid::Box {
                half: [0.05, 0.05, 0.05],
            },
            paint: Paint::Flat([0.0, 0.0, 1.0]),
        };
        let far = Part {
            body: None,
            local: Pose::from_translation(Vec3::new(0.0, 0.3, 0.0)),
            solid: Solid::Box {
                half: [0.3, 0.05, 0.3],
            },
            paint: Paint::Flat([0.0, 1.0, 0.0]),
        };
        let camera = Camera::look_at(Vec3::new(0.0, -1.0, 0.0), Vec3::ZERO, Vec3::Z, 0.8);
        for order in [
            vec![near.clone(), far.clone()],
            vec![far.clone(), near.clone()],
        ] {
            let mut image = Image::new(32, 32);
            Renderer::default().render(
                &order,
                &|p: &Part| p.local,
                Lights {
                    led: false,
                    bulb: false,
                },
                &camera,
                &mut image,
            );
            let c = image.pixel(16, 16);
            assert!(c[2] > 100 && c[1] < 20, "centre shows the far box: {c:?}");
        }
    }

    #[test]
    fn geometry_behind_the_camera_is_clipped_not_smeared() {
        // A floor that extends behind the camera: the upper half of the image stays sky.
        let floor = Part {
            body: None,
            local: Pose::from_translation(Vec3::new(0.0, 0.0, -0.2)),
            solid: Solid::Box {
                half: [5.0, 5.0, 0.01],
            },
            paint: Paint::Flat([0.5, 0.5, 0.5]),
        };
        let camera = Camera::look_at(Vec3::ZERO, Vec3::new(0.0, 1.0, 0.0), Vec3::Z, 1.0);
        let mut image = Image::new(32, 32);
        Renderer::default().render(
            &[floor],
            &|p: &Part| p.local,
            Lights {
                led: false,
                bulb: false,
            },
            &camera,
            &mut image,
        );
        assert_eq!(image.pixel(16, 2), to_u8(SKY));
        assert_ne!(image.pixel(16, 30), to_u8(SKY));
    }
}
