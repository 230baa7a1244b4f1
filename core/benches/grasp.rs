//! GoalGrasp for one object (thesis Alg. 4 per object): generation of about
//! 500 candidates, the filters of Eq. 6.1-6.4, the gripper collision check
//! along the approach, the stability score of Eq. 6.5 and the sort, with
//! three neighbouring objects on the table. Also generation alone, a
//! four-object scene (mode 1's precomputation, Table 6.3's scene size) and
//! the point-level antipodal baseline, and the box refinements that run on
//! each detected object before planning (a box's footprint, a rim, the
//! occlusion test that decides whether a footprint is fitted).
//!
//! Target: about a millisecond per object on one core (the thesis reports
//! 0.204 s per target in mode 2 including RCV detection).
//!
//! `cargo bench -p handover-core --bench grasp -- --measurement-time 3`

// criterion_group! and criterion_main! generate undocumented functions.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use handover_core::grasp::{
    AntipodalConfig, AnyPoseReachable, GoalGraspConfig, SamplingDensity, SceneContext, SceneObject, TablePlane,
    antipodal_object_grasps, generate_candidates, object_grasps, scene_grasps,
};
use handover_core::DepthImage;
use handover_core::grasp::box_refinement::refine_box_with_points;
use handover_core::occlusion::occluded_outline_fraction;
use handover_core::oriented_box::OrientedBox3;
use handover_core::shape_family::ShapeFamily;
use nalgebra::{Matrix3, Point3, Rotation3, Vector3};

/// Table top at camera y = 0.5 (level camera, y down).
const TABLE_Y: f64 = 0.5;

fn resting(class: &str, x: f64, z: f64, size: Vector3<f64>) -> SceneObject {
    let bbox = OrientedBox3 {
        center: Point3::new(x, TABLE_Y - size.y / 2.0, z),
        size,
        rotation: Rotation3::from_axis_angle(&Vector3::y_axis(), 0.3),
    };
    SceneObject::new(class, 0.9, bbox)
}

/// A medicine box among a bottle, an apple and a bowl.
fn scene() -> Vec<SceneObject> {
    let m = Matrix3::from_columns(&[Vector3::y(), Vector3::z(), Vector3::x()]);
    let bottle = SceneObject::new(
        "water_bottle",
        0.85,
        OrientedBox3 {
            center: Point3::new(0.12, TABLE_Y - 0.11, 0.8),
            size: Vector3::new(0.22, 0.07, 0.07),
            rotation: Rotation3::from_matrix_unchecked(m),
        },
    );
    vec![
        resting("medicine_box", 0.0, 0.8, Vector3::new(0.08, 0.05, 0.04)),
        bottle,
        resting("apple", -0.1, 0.85, Vector3::repeat(0.075)),
        resting("bowl", 0.0, 1.0, Vector3::new(0.15, 0.06, 0.15)),
    ]
}

fn context() -> SceneContext {
    SceneContext {
        table: Some(TablePlane { point: Point3::new(0.0, TABLE_Y, 0.0), up: -Vector3::y_axis() }),
        ..SceneContext::level_camera()
    }
}

fn config() -> GoalGraspConfig {
    GoalGraspConfig { density: SamplingDensity { candidates_per_object: 500, seed: 7 }, ..GoalGraspConfig::default() }
}

/// Points and outward normals on the six faces of a box.
fn box_cloud(b: &OrientedBox3, per_edge: usize) -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
    let h = b.size / 2.0;
    let (mut points, mut normals) = (Vec::new(), Vec::new());
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in [-1.0, 1.0] {
            for i in 0..per_edge {
                for j in 0..per_edge {
                    let mut p = Vector3::zeros();
                    p[axis] = side * h[axis];
                    p[u] = -h[u] + 2.0 * h[u] * (i as f64 + 0.5) / per_edge as f64;
                    p[v] = -h[v] + 2.0 * h[v] * (j as f64 + 0.5) / per_edge as f64;
                    let mut n = Vector3::zeros();
                    n[axis] = side;
                    points.push(b.center + b.rotation * p);
                    normals.push(b.rotation * n);
                }
            }
        }
    }
    (points, normals)
}

fn bench(c: &mut Criterion) {
    let objects = scene();
    let ctx = context();
    let config = config();
    let gravity = nalgebra::Unit::new_normalize(ctx.gravity);
    let mut group = c.benchmark_group("grasp");

    let (_, candidates) = generate_candidates(&objects[0], &gravity, None, None, &config).expect("box candidates");
    let (_, bottle) = generate_candidates(&objects[1], &gravity, None, None, &config).expect("bottle candidates");
    println!("candidates: box {}, bottle {}", candidates.len(), bottle.len());

    group.bench_function("generate_box_504", |b| {
        b.iter(|| generate_candidates(black_box(&objects[0]), &gravity, None, None, &config).map(|(_, g)| g.len()))
    });
    group.bench_function("object_box_504_generate_filter_collide_score", |b| {
        b.iter(|| object_grasps(black_box(&objects), 0, &ctx, &config, &AnyPoseReachable).map(|g| g.grasps.len()))
    });
    group.bench_function("object_box_504_thesis_filters_only", |b| {
        let thesis = GoalGraspConfig { check_collisions: false, ..config };
        b.iter(|| object_grasps(black_box(&objects), 0, &ctx, &thesis, &AnyPoseReachable).map(|g| g.grasps.len()))
    });
    group.bench_function("object_bottle_generate_filter_collide_score", |b| {
        b.iter(|| object_grasps(black_box(&objects), 1, &ctx, &config, &AnyPoseReachable).map(|g| g.grasps.len()))
    });
    group.bench_function("scene_4_objects_mode_1_precompute", |b| {
        b.iter(|| scene_grasps(black_box(&objects), &ctx, &config, &AnyPoseReachable).len())
    });

    // The camera's points of every object as the seen surface (21,600 points,
    // the target's own among them), as the service passes a frame's.
    let seen: Vec<Point3<f64>> = objects.iter().flat_map(|o| box_cloud(&o.bbox, 30).0).collect();
    let seeing = SceneContext { seen_surface: seen.into(), ..ctx.clone() };
    group.bench_function("object_box_504_with_seen_surface_21600_points", |b| {
        b.iter(|| object_grasps(black_box(&objects), 0, &seeing, &config, &AnyPoseReachable).map(|g| g.grasps.len()))
    });

    let (points, normals) = box_cloud(&objects[0].bbox, 10);
    let mut with_points = objects.clone();
    with_points[0].points = points;
    let antipodal = AntipodalConfig::default();
    group.bench_function("antipodal_baseline_box_600_points", |b| {
        b.iter(|| {
            antipodal_object_grasps(
                black_box(&with_points),
                0,
                Some(&normals),
                &ctx,
                &config,
                &antipodal,
                &AnyPoseReachable,
            )
            .map(|g| g.grasps.len())
        })
    });

    // The box refinements run once per detected object before planning: a
    // phone's footprint from 4,000 points of its top, a cup's rim from its
    // points, and the occlusion test on a 640 x 480 depth image.
    let phone = OrientedBox3 {
        center: Point3::new(0.0, TABLE_Y - 0.0045, 0.8),
        size: Vector3::new(0.15, 0.009, 0.075),
        rotation: Rotation3::from_axis_angle(&Vector3::y_axis(), 0.3),
    };
    let top: Vec<Point3<f64>> = (0..80)
        .flat_map(|i| (0..50).map(move |j| Vector3::new(-0.075 + 0.15 * i as f64 / 79.0, -0.0045, -0.0375 + 0.075 * j as f64 / 49.0)))
        .map(|p| phone.center + phone.rotation * p)
        .collect();
    let turned = OrientedBox3 { rotation: Rotation3::from_axis_angle(&Vector3::y_axis(), 0.36), size: Vector3::new(0.155, 0.01, 0.086), ..phone };
    let table = ctx.table.expect("table");
    group.bench_function("refine_box_footprint_4000_points", |b| {
        b.iter(|| refine_box_with_points(black_box(&turned), ShapeFamily::Box, &top, &ctx.gravity, Some(&table)))
    });
    let rim: Vec<Point3<f64>> = (0..400)
        .flat_map(|i| {
            let a = std::f64::consts::TAU * i as f64 / 400.0;
            (0..10).map(move |k| Vector3::new(0.033 * a.cos(), -0.09 + 0.009 * k as f64, 0.033 * a.sin()))
        })
        .map(|p| Point3::new(0.0, TABLE_Y, 0.8) + p)
        .collect();
    let cup = OrientedBox3 { center: Point3::new(0.0, TABLE_Y - 0.045, 0.8), size: Vector3::new(0.066, 0.09, 0.066), rotation: Rotation3::identity() };
    group.bench_function("refine_box_rim_4000_points", |b| {
        b.iter(|| refine_box_with_points(black_box(&cup), ShapeFamily::Container, &rim, &ctx.gravity, Some(&table)))
    });
    let mut depth = DepthImage::from_vec(640, 480, vec![1.0; 640 * 480]).expect("size");
    let mut mask = Vec::new();
    for v in 200..245 {
        for u in 300..390 {
            depth.set(u, v, 0.95);
            mask.push((u, v));
        }
    }
    group.bench_function("occluded_outline_90x45_pixels", |b| b.iter(|| occluded_outline_fraction(black_box(&depth), &mask)));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
