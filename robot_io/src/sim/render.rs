//! The simulated RGB-D camera's renderer: a z-buffered triangle rasterizer with
//! perspective-correct depth, flat Lambert shading, a per-pixel instance mask,
//! and the ground truth of every render (boxes, visible 2D boxes, visible
//! fractions). Depth noise is applied afterwards by [`super::depth_noise`].
//!
//! Written here rather than taken from a crate because the simulator needs
//! exactly this: depth along the optical axis, instance ids and incidence
//! angles per pixel in one pass, with no GPU.

use super::depth_noise::DepthNoiseModel;
use super::hand::hand_mesh;
use super::mesh::{self, Rgb, TriMesh};
use super::scene::{Scene, Surface, isometry_rows};
use handover_core::{BoundingBox2d, BoxRecord, CameraIntrinsics, DepthImage, OrientedBox3, RgbdFrame};
use image::RgbImage;
use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Instance value of pixels that show no object (table, platform, floor).
pub const BACKGROUND_INSTANCE: u16 = 0;
/// Instance value of the hand's pixels.
pub const HAND_INSTANCE: u16 = 65535;
/// Instance value of the robot's gripper pixels (no class; not in ground truth).
pub const GRIPPER_INSTANCE: u16 = 65534;
/// Class name of the hand in ground truth.
pub const HAND_CLASS: &str = "hand";
/// Ground-truth format version.
pub const GROUND_TRUTH_VERSION: u32 = 1;

const NEAR_PLANE_M: f64 = 0.05;
const DEPTH_ONLY: DrawMode = DrawMode { shade: false, cull_back_faces: false };
/// Drop of the floor below the table top, metres.
const TABLE_TO_FLOOR_M: f64 = 0.72;
const FLOOR_COLOR: Rgb = [120, 118, 112];

/// What to render and how.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Simulated time, seconds: places a moving hand and stamps the frame.
    pub time_s: f64,
    /// Depth noise; `None` renders exact depth (for analytic tests).
    pub noise: Option<DepthNoiseModel>,
    /// Seed of the noise, so a render is repeatable.
    pub seed: u64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions { time_s: 0.0, noise: Some(DepthNoiseModel::azure_kinect_like()), seed: 0 }
    }
}

/// A per-pixel instance mask: object ids, [`BACKGROUND_INSTANCE`] or [`HAND_INSTANCE`].
#[derive(Debug, Clone, PartialEq)]
pub struct InstanceMask {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major instance ids.
    pub ids: Vec<u16>,
}

impl InstanceMask {
    /// The id at pixel `(u, v)`.
    pub fn get(&self, u: u32, v: u32) -> u16 {
        self.ids[v as usize * self.width as usize + u as usize]
    }

    /// The mask as a 16-bit grey image (the file `instances.png`).
    pub fn to_image(&self) -> image::ImageBuffer<image::Luma<u16>, Vec<u16>> {
        image::ImageBuffer::from_raw(self.width, self.height, self.ids.clone())
            .unwrap_or_else(|| image::ImageBuffer::new(self.width, self.height))
    }
}

/// Ground truth of one object (or the hand) in one render.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectTruth {
    /// Object id (its value in the instance mask).
    pub id: u16,
    /// Class name.
    pub class: String,
    /// Shape family name (`"hand"` for the hand).
    pub family: String,
    /// The object's box in the robot base frame.
    pub box_in_base: BoxRecord,
    /// The same box in the camera frame.
    pub box_in_camera: BoxRecord,
    /// 2D box around the visible pixels, `None` when none is visible.
    pub visible_bbox: Option<BoundingBox2d>,
    /// Pixels showing the object.
    pub visible_pixels: u64,
    /// Pixels it would cover with no other object or hand in the way.
    pub unoccluded_pixels: u64,
    /// `visible_pixels / unoccluded_pixels` (0 when it is out of view).
    pub visible_fraction: f64,
}

impl ObjectTruth {
    /// The fraction of the object's pixels hidden by other objects.
    pub fn occlusion(&self) -> f64 {
        if self.unoccluded_pixels == 0 { 0.0 } else { 1.0 - self.visible_fraction }
    }
}

/// The ground truth of a render (`ground_truth.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// Format version.
    pub version: u32,
    /// Simulated time of the render, seconds.
    pub stamp: f64,
    /// Camera pose in the base frame, 4x4 row-major.
    pub base_from_camera: [[f64; 4]; 4],
    /// Every object, then the hand if present.
    pub objects: Vec<ObjectTruth>,
}

impl GroundTruth {
    /// The truth of object `id`.
    pub fn object(&self, id: u16) -> Option<&ObjectTruth> {
        self.objects.iter().find(|o| o.id == id)
    }
}

/// One rendered frame with everything known about it.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// The RGB-D frame a camera would deliver.
    pub frame: RgbdFrame,
    /// Which object each pixel shows.
    pub instances: InstanceMask,
    /// Boxes and visibility of every object.
    pub truth: GroundTruth,
}

/// Per-pixel buffers of one rasterization.
struct Buffers {
    width: u32,
    height: u32,
    depth: Vec<f32>,
    instance: Vec<u16>,
    color: Vec<Rgb>,
    cos_incidence: Vec<f32>,
}

impl Buffers {
    fn new(width: u32, height: u32) -> Buffers {
        let n = width as usize * height as usize;
        Buffers {
            width,
            height,
            depth: vec![f32::INFINITY; n],
            instance: vec![BACKGROUND_INSTANCE; n],
            color: vec![[0, 0, 0]; n],
            cos_incidence: vec![1.0; n],
        }
    }
}

/// A triangle in camera coordinates after near-plane clipping.
type CameraTriangle = [Point3<f64>; 3];

/// Clips a triangle against the near plane `z = NEAR_PLANE_M` (Sutherland-Hodgman)
/// and fans the result back into triangles.
fn clip_near(triangle: &CameraTriangle, out: &mut Vec<CameraTriangle>) {
    let inside = |p: &Point3<f64>| p.z >= NEAR_PLANE_M;
    if triangle.iter().all(inside) {
        out.push(*triangle);
        return;
    }
    if !triangle.iter().any(inside) {
        return;
    }
    let mut polygon: Vec<Point3<f64>> = Vec::with_capacity(4);
    for i in 0..3 {
        let (a, b) = (triangle[i], triangle[(i + 1) % 3]);
        if inside(&a) {
            polygon.push(a);
        }
        if inside(&a) != inside(&b) {
            let t = (NEAR_PLANE_M - a.z) / (b.z - a.z);
            polygon.push(a + (b - a) * t);
        }
    }
    for i in 1..polygon.len().saturating_sub(1) {
        out.push([polygon[0], polygon[i], polygon[i + 1]]);
    }
}

/// How a mesh is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
struct DrawMode {
    /// Compute colours and incidence angles (false: depth and ids only).
    shade: bool,
    /// Skip triangles facing away: only for closed solids seen from outside.
    cull_back_faces: bool,
}

/// Pixel rectangle `[u0, u1) x [v0, v1)` a rasterization touched.
type PixelRect = (usize, usize, usize, usize);

/// Rasterizes `mesh` (vertices in the camera frame) into the buffers, with the
/// given instance id; returns the pixel rectangle it covered. Each triangle is
/// walked row by row over the exact span its edges cut from the row.
fn rasterize(
    buffers: &mut Buffers,
    intrinsics: &CameraIntrinsics,
    mesh: &TriMesh,
    instance: u16,
    light_in_camera: &Vector3<f64>,
    mode: DrawMode,
) -> Option<PixelRect> {
    let shade = mode.shade;
    let mut clipped = Vec::with_capacity(2);
    let (w, h) = (buffers.width as i64, buffers.height as i64);
    let mut touched: Option<PixelRect> = None;
    for (index, tri) in mesh.triangles.iter().enumerate() {
        let corners = tri.map(|i| mesh.positions[i as usize]);
        let normal = (corners[1] - corners[0]).cross(&(corners[2] - corners[0]));
        let Some(normal) = normal.try_normalize(1e-20) else { continue };
        let back_facing = normal.dot(&corners[0].coords) > 0.0;
        if back_facing && mode.cull_back_faces {
            continue;
        }
        // Two-sided otherwise: hollow objects show their insides.
        let facing = if back_facing { -normal } else { normal };
        let color = if shade {
            let lambert = facing.dot(light_in_camera).max(0.0);
            let intensity = 0.42 + 0.58 * lambert;
            mesh.colors[index].map(|c| (f64::from(c) * intensity).round().clamp(0.0, 255.0) as u8)
        } else {
            [0, 0, 0]
        };
        clipped.clear();
        clip_near(&corners, &mut clipped);
        for triangle in &clipped {
            let screen = triangle.map(|p| {
                (intrinsics.fx * p.x / p.z + intrinsics.cx, intrinsics.fy * p.y / p.z + intrinsics.cy, 1.0 / p.z)
            });
            let area = (screen[1].0 - screen[0].0) * (screen[2].1 - screen[0].1)
                - (screen[2].0 - screen[0].0) * (screen[1].1 - screen[0].1);
            if area.abs() < 1e-12 {
                continue;
            }
            let min_x = screen.iter().map(|s| s.0).fold(f64::INFINITY, f64::min);
            let max_x = screen.iter().map(|s| s.0).fold(f64::NEG_INFINITY, f64::max);
            let min_y = screen.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
            let max_y = screen.iter().map(|s| s.1).fold(f64::NEG_INFINITY, f64::max);
            // Pixel u covers [u, u+1); sample at its centre.
            let u0 = ((min_x - 0.5).ceil() as i64).max(0);
            let u1 = ((max_x - 0.5).floor() as i64).min(w - 1);
            let v0 = ((min_y - 0.5).ceil() as i64).max(0);
            let v1 = ((max_y - 0.5).floor() as i64).min(h - 1);
            if u0 > u1 || v0 > v1 {
                continue;
            }
            let inv_area = 1.0 / area;
            touched = Some(match touched {
                None => (u0 as usize, (u1 + 1) as usize, v0 as usize, (v1 + 1) as usize),
                Some((a, b, c, d)) => (a.min(u0 as usize), b.max((u1 + 1) as usize), c.min(v0 as usize), d.max((v1 + 1) as usize)),
            });
            for v in v0..=v1 {
                let y = v as f64 + 0.5;
                // The span of this row inside the triangle: intersect the row with each edge.
                let (mut span_lo, mut span_hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for e in 0..3 {
                    let (a, b) = (screen[e], screen[(e + 1) % 3]);
                    if (a.1 <= y && b.1 >= y) || (b.1 <= y && a.1 >= y) {
                        if (b.1 - a.1).abs() < 1e-12 {
                            span_lo = span_lo.min(a.0.min(b.0));
                            span_hi = span_hi.max(a.0.max(b.0));
                        } else {
                            let x = a.0 + (y - a.1) / (b.1 - a.1) * (b.0 - a.0);
                            span_lo = span_lo.min(x);
                            span_hi = span_hi.max(x);
                        }
                    }
                }
                if span_lo > span_hi {
                    continue;
                }
                // One pixel of slack each side; the barycentric test below decides.
                let row_u0 = ((span_lo - 1.5).ceil() as i64).max(u0);
                let row_u1 = ((span_hi + 0.5).floor() as i64).min(u1);
                for u in row_u0..=row_u1 {
                    let x = u as f64 + 0.5;
                    let b0 = ((screen[1].0 - x) * (screen[2].1 - y) - (screen[2].0 - x) * (screen[1].1 - y)) * inv_area;
                    let b1 = ((screen[2].0 - x) * (screen[0].1 - y) - (screen[0].0 - x) * (screen[2].1 - y)) * inv_area;
                    let b2 = 1.0 - b0 - b1;
                    if b0 < 0.0 || b1 < 0.0 || b2 < 0.0 {
                        continue;
                    }
                    let inverse_depth = b0 * screen[0].2 + b1 * screen[1].2 + b2 * screen[2].2;
                    let depth = (1.0 / inverse_depth) as f32;
                    let pixel = v as usize * w as usize + u as usize;
                    if depth < buffers.depth[pixel] {
                        buffers.depth[pixel] = depth;
                        buffers.instance[pixel] = instance;
                        if shade {
                            buffers.color[pixel] = color;
                            let ray = Vector3::new((x - intrinsics.cx) / intrinsics.fx, (y - intrinsics.cy) / intrinsics.fy, 1.0)
                                .normalize();
                            buffers.cos_incidence[pixel] = facing.dot(&ray).abs() as f32;
                        }
                    }
                }
            }
        }
    }
    touched
}

/// A mesh to draw and the instance id its pixels get.
struct Drawable {
    mesh_in_camera: TriMesh,
    instance: u16,
}

/// Everything of the scene that is not an object: table, platform, floor.
fn environment_meshes(scene: &Scene) -> Vec<TriMesh> {
    let surface_block = |surface: &Surface, bottom: f64| {
        let thickness = (surface.height - bottom).max(0.01);
        let size = Vector3::new(surface.size[0], surface.size[1], thickness);
        let edge = surface.color.map(|c| (f64::from(c) * 0.8) as u8);
        let mut block = mesh::cuboid(&size, [edge, edge, edge, edge, edge, surface.color]);
        block.transform(&Isometry3::translation(surface.center[0], surface.center[1], surface.height - thickness / 2.0));
        block
    };
    let floor_z = scene.table.height - TABLE_TO_FLOOR_M;
    let mut meshes = vec![surface_block(&scene.table, scene.table.height - 0.03)];
    if let Some(platform) = &scene.platform {
        meshes.push(surface_block(platform, floor_z));
    }
    let mut floor = mesh::cuboid(&Vector3::new(8.0, 8.0, 0.01), [FLOOR_COLOR; 6]);
    floor.transform(&Isometry3::translation(0.5, 0.0, floor_z - 0.005));
    meshes.push(floor);
    meshes
}

/// The meshes of the scene's objects and hand at time `t`, in the base frame, with ids.
pub fn object_meshes_in_base(scene: &Scene, time_s: f64) -> Vec<(u16, TriMesh)> {
    let mut meshes: Vec<(u16, TriMesh)> = scene.objects.iter().map(|o| (o.id, o.mesh_in_base())).collect();
    if let Some(hand) = &scene.hand {
        meshes.push((HAND_INSTANCE, hand_mesh(hand.color).transformed(&hand.base_from_hand(time_s))));
    }
    meshes
}

/// Pixels of object `id` that the camera sees, and that it would see with nothing
/// in the way: `(visible, unoccluded)`. Cheaper than a full [`render`] (no
/// shading, no environment), for placing occluders.
pub fn visibility_of(scene: &Scene, id: u16, time_s: f64) -> (u64, u64) {
    let intrinsics = scene.camera.intrinsics;
    let camera_from_base = scene.camera.base_from_camera.inverse();
    let mut all = Buffers::new(intrinsics.width, intrinsics.height);
    let mut alone = Buffers::new(intrinsics.width, intrinsics.height);
    for (instance, mesh) in object_meshes_in_base(scene, time_s) {
        let in_camera = mesh.transformed(&camera_from_base);
        rasterize(&mut all, &intrinsics, &in_camera, instance, &Vector3::z(), DEPTH_ONLY);
        if instance == id {
            rasterize(&mut alone, &intrinsics, &in_camera, instance, &Vector3::z(), DEPTH_ONLY);
        }
    }
    let count = |b: &Buffers| b.instance.iter().filter(|&&i| i == id).count() as u64;
    (count(&all), count(&alone))
}

/// Renders the scene as the simulated camera sees it at `options.time_s`.
pub fn render(scene: &Scene, options: &RenderOptions) -> Rendered {
    render_with(scene, options, &[])
}

/// Renders the scene plus `robot_meshes` (base frame, e.g. the gripper), which
/// occlude like anything else but are not objects of the ground truth.
pub fn render_with(scene: &Scene, options: &RenderOptions, robot_meshes: &[(u16, TriMesh)]) -> Rendered {
    let intrinsics = scene.camera.intrinsics;
    let camera_from_base = scene.camera.base_from_camera.inverse();
    let light_in_camera = (camera_from_base.rotation * Vector3::new(-0.3, 0.2, 1.0)).normalize();

    let drawables: Vec<Drawable> = object_meshes_in_base(scene, options.time_s)
        .into_iter()
        .chain(robot_meshes.iter().cloned())
        .map(|(instance, mesh)| Drawable { mesh_in_camera: mesh.transformed(&camera_from_base), instance })
        .collect();

    let mut buffers = Buffers::new(intrinsics.width, intrinsics.height);
    for environment in environment_meshes(scene) {
        let mesh = environment.transformed(&camera_from_base);
        rasterize(&mut buffers, &intrinsics, &mesh, BACKGROUND_INSTANCE, &light_in_camera, DrawMode { shade: true, cull_back_faces: true });
    }
    for d in &drawables {
        rasterize(&mut buffers, &intrinsics, &d.mesh_in_camera, d.instance, &light_in_camera, DrawMode { shade: true, cull_back_faces: false });
    }

    let truth = ground_truth(scene, options.time_s, &drawables, &buffers);

    let mut depth = DepthImage::from_vec(
        intrinsics.width,
        intrinsics.height,
        buffers.depth.iter().map(|d| if d.is_finite() { *d } else { 0.0 }).collect(),
    )
    .unwrap_or_else(|| DepthImage::missing(intrinsics.width, intrinsics.height));
    let mut color = RgbImage::from_fn(intrinsics.width, intrinsics.height, |u, v| {
        image::Rgb(buffers.color[v as usize * intrinsics.width as usize + u as usize])
    });
    if let Some(noise) = &options.noise {
        noise.apply(&mut depth, &buffers.cos_incidence, options.seed);
        noise.apply_to_color(&mut color, options.seed);
    }
    Rendered {
        frame: RgbdFrame { color, depth_m: depth, intrinsics, stamp: options.time_s },
        instances: InstanceMask { width: intrinsics.width, height: intrinsics.height, ids: buffers.instance },
        truth,
    }
}

/// Counts, per drawable, its visible pixels in `buffers` and the pixels it covers alone.
fn ground_truth(scene: &Scene, time_s: f64, drawables: &[Drawable], buffers: &Buffers) -> GroundTruth {
    let intrinsics = scene.camera.intrinsics;
    let base_from_camera = scene.camera.base_from_camera;
    let camera_from_base = base_from_camera.inverse();
    let width = intrinsics.width as usize;
    // One pass over the mask: visible pixels and their extent per instance.
    let mut visible: std::collections::HashMap<u16, (u64, usize, usize, usize, usize)> = std::collections::HashMap::new();
    for (pixel, &id) in buffers.instance.iter().enumerate() {
        if id != BACKGROUND_INSTANCE {
            let (u, v) = (pixel % width, pixel / width);
            let e = visible.entry(id).or_insert((0, u, v, u, v));
            e.0 += 1;
            e.1 = e.1.min(u);
            e.2 = e.2.min(v);
            e.3 = e.3.max(u);
            e.4 = e.4.max(v);
        }
    }
    let mut alone = Buffers::new(intrinsics.width, intrinsics.height);
    let light = Vector3::z();
    let mut objects = Vec::with_capacity(drawables.len());
    for d in drawables {
        if d.instance == GRIPPER_INSTANCE {
            continue;
        }
        // Drawn alone into a reused buffer; only the rectangle it touched is counted and cleared.
        let unoccluded = match rasterize(&mut alone, &intrinsics, &d.mesh_in_camera, d.instance, &light, DEPTH_ONLY) {
            Some((u0, u1, v0, v1)) => {
                let mut count = 0;
                for v in v0..v1 {
                    for pixel in v * width + u0..v * width + u1 {
                        count += u64::from(alone.instance[pixel] == d.instance);
                        alone.instance[pixel] = BACKGROUND_INSTANCE;
                        alone.depth[pixel] = f32::INFINITY;
                    }
                }
                count
            }
            None => 0,
        };
        let (visible, visible_bbox) = match visible.get(&d.instance) {
            Some(&(count, u_min, v_min, u_max, v_max)) => (
                count,
                Some(BoundingBox2d { x_min: u_min as f64, y_min: v_min as f64, x_max: (u_max + 1) as f64, y_max: (v_max + 1) as f64 }),
            ),
            None => (0, None),
        };
        let (class, family, box_in_base) = if d.instance == HAND_INSTANCE {
            let hand = scene.hand.as_ref();
            let base_from_hand = hand.map(|h| h.base_from_hand(time_s)).unwrap_or_else(Isometry3::identity);
            (HAND_CLASS.to_string(), HAND_CLASS.to_string(), hand_box(&base_from_hand))
        } else {
            match scene.object(d.instance) {
                Some(o) => (o.class.name().to_string(), o.family().name().to_string(), o.box_in_base()),
                None => continue,
            }
        };
        let box_in_camera = box_in_base.transformed(&camera_from_base);
        objects.push(ObjectTruth {
            id: d.instance,
            class,
            family,
            box_in_base: BoxRecord::from(&box_in_base),
            box_in_camera: BoxRecord::from(&box_in_camera),
            visible_bbox,
            visible_pixels: visible,
            unoccluded_pixels: unoccluded,
            visible_fraction: if unoccluded > 0 { (visible as f64 / unoccluded as f64).min(1.0) } else { 0.0 },
        });
    }
    GroundTruth { version: GROUND_TRUTH_VERSION, stamp: time_s, base_from_camera: isometry_rows(&base_from_camera), objects }
}

/// The hand's bounding box in the base frame.
fn hand_box(base_from_hand: &Isometry3<f64>) -> OrientedBox3 {
    let (min, max) = hand_mesh([0, 0, 0]).aabb();
    let centre = nalgebra::center(&min, &max);
    OrientedBox3 {
        center: base_from_hand * centre,
        size: max - min,
        rotation: base_from_hand.rotation.to_rotation_matrix(),
    }
}


#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::catalog::ObjectClass;
    use crate::sim::scene::{CameraSetup, SceneObject, look_at};

    fn exact() -> RenderOptions {
        RenderOptions { time_s: 0.0, noise: None, seed: 0 }
    }

    fn camera_above(height: f64) -> CameraSetup {
        CameraSetup {
            base_from_camera: look_at(&Point3::new(0.5, 0.0, height), &Point3::new(0.5, 0.0, 0.0)),
            intrinsics: CameraIntrinsics::azure_kinect_like(640, 480),
        }
    }

    #[test]
    fn a_table_seen_from_straight_above_has_constant_depth() {
        let scene = Scene { camera: camera_above(0.8), ..Scene::default() };
        let r = render(&scene, &exact());
        let depth = &r.frame.depth_m;
        // The 0.9 x 1.3 m table fills the 0.8 m view (about 0.8 x 0.6 m).
        for v in (0..480).step_by(17) {
            for u in (0..640).step_by(13) {
                assert!((depth.get(u, v) - 0.8).abs() < 1e-5, "({u},{v}): {}", depth.get(u, v));
            }
        }
    }

    #[test]
    fn a_tilted_plane_matches_the_ray_plane_intersection() {
        // Camera at 45 degrees: depth of the table plane z = 0 along each pixel's ray.
        let setup = CameraSetup::default_inclined();
        let scene = Scene { camera: setup, table: Surface { size: [4.0, 4.0], ..Surface::default() }, ..Scene::default() };
        let r = render(&scene, &exact());
        let k = setup.intrinsics;
        for (u, v) in [(10, 470), (320, 240), (630, 300), (100, 100)] {
            let ray_in_camera = Vector3::new((f64::from(u) + 0.5 - k.cx) / k.fx, (f64::from(v) + 0.5 - k.cy) / k.fy, 1.0);
            let ray = setup.base_from_camera.rotation * ray_in_camera;
            let origin = setup.base_from_camera.translation.vector;
            let z_along_axis = -origin.z / ray.z; // ray_in_camera has unit z component
            let got = f64::from(r.frame.depth_m.get(u, v));
            assert!((got - z_along_axis).abs() < 1e-5, "({u},{v}) {got} vs {z_along_axis}");
        }
    }

    #[test]
    fn a_sphere_has_the_analytic_depth_profile() {
        let radius = 0.06;
        let centre = Point3::new(0.5, 0.0, radius);
        let mut scene = Scene { camera: camera_above(0.8), ..Scene::default() };
        scene.objects.push(SceneObject {
            id: 1,
            class: ObjectClass::Grapefruit,
            base_from_object: Isometry3::translation(centre.x, centre.y, centre.z),
            size: Vector3::repeat(2.0 * radius),
            color: [240, 150, 70],
        });
        // Replace the grapefruit's slightly flattened mesh by a fine sphere through the
        // same machinery the renderer uses for objects.
        let mut buffers = Buffers::new(640, 480);
        let camera_from_base = scene.camera.base_from_camera.inverse();
        let fine = mesh::sphere(radius, 96, 192, [200, 100, 50]).transformed(&(camera_from_base * Isometry3::translation(centre.x, centre.y, centre.z)));
        rasterize(&mut buffers, &scene.camera.intrinsics, &fine, 1, &Vector3::z(), DrawMode { shade: true, cull_back_faces: true });
        let k = scene.camera.intrinsics;
        let centre_in_camera = camera_from_base * centre;
        let mut checked = 0;
        for v in (150..330).step_by(2) {
            for u in (230..410).step_by(2) {
                let d = Vector3::new((f64::from(u) + 0.5 - k.cx) / k.fx, (f64::from(v) + 0.5 - k.cy) / k.fy, 1.0);
                // |t d - c|^2 = r^2, nearest root; depth along the axis is t (d.z = 1).
                let (a, b, c) = (d.dot(&d), -2.0 * d.dot(&centre_in_camera.coords), centre_in_camera.coords.norm_squared() - radius * radius);
                let disc = b * b - 4.0 * a * c;
                let pixel = v as usize * 640 + u as usize;
                // disc / 4a = r^2 - (distance of the ray from the centre)^2: stay off the silhouette.
                let margin = disc / (4.0 * a);
                if margin > 0.19 * radius * radius {
                    let t = (-b - disc.sqrt()) / (2.0 * a);
                    assert!((f64::from(buffers.depth[pixel]) - t).abs() < 5e-4, "({u},{v}) {} vs {t}", buffers.depth[pixel]);
                    checked += 1;
                } else if margin < -0.21 * radius * radius {
                    assert!(buffers.depth[pixel].is_infinite(), "({u},{v}) outside the silhouette");
                }
            }
        }
        assert!(checked > 500);
        // And the grapefruit object itself: visible and unoccluded.
        let r = render(&scene, &exact());
        let truth = r.truth.object(1).expect("grapefruit");
        assert!(truth.visible_pixels > 1000 && (truth.visible_fraction - 1.0).abs() < 1e-12);
    }

    #[test]
    fn an_object_in_front_occludes_one_behind_it() {
        let mut scene = Scene::default();
        let eye = scene.camera.base_from_camera.translation.vector;
        let target = Point3::new(0.4, 0.0, 0.04);
        let toward_camera = Vector3::new(eye.x - target.x, eye.y - target.y, 0.0).normalize();
        let front = target + toward_camera * 0.12 + Vector3::new(0.0, 0.0, 0.04);
        let box_size = Vector3::new(0.1, 0.2, 0.08);
        scene.objects.push(SceneObject { id: 1, class: ObjectClass::Apple, base_from_object: Isometry3::translation(target.x, target.y, target.z), size: Vector3::new(0.08, 0.08, 0.08), color: [200, 30, 40] });
        scene.objects.push(SceneObject { id: 2, class: ObjectClass::LargeBox, base_from_object: Isometry3::translation(front.x, front.y, front.z), size: box_size, color: [170, 130, 80] });
        let r = render(&scene, &exact());
        let apple = r.truth.object(1).expect("apple");
        assert!(apple.occlusion() > 0.2 && apple.occlusion() < 0.95, "apple occlusion {}", apple.occlusion());
        assert!(r.truth.object(2).expect("box").occlusion() < 1e-9);
        // Mask and boxes agree.
        let bbox = apple.visible_bbox.expect("some of it visible");
        let count = (0..480).flat_map(|v| (0..640).map(move |u| (u, v))).filter(|&(u, v)| r.instances.get(u, v) == 1).count();
        assert_eq!(count as u64, apple.visible_pixels);
        assert!(bbox.area() >= count as f64);
    }
}
