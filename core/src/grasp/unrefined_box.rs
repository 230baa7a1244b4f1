//! A box for a detection RCV could not refine **(decision, beyond the
//! thesis)**.
//!
//! When a pseudo-view shows no object at step 0 (5.2.3), RCV reports the
//! detection as not converged with the coarse box of its whole frustum: the
//! table far behind the object and the wall beyond it included, boxes one to
//! three metres long. As an obstacle such a box covers its neighbours, and
//! their grasps are all rejected (in the grasp trials a third of the scenes
//! held one). The object is still there, so it is not dropped; its box is
//! rebuilt from the frustum's points the way a person would read them:
//!
//! 1. points on the table ([`TABLE_POINTS_HEIGHT_M`]) or higher above it than
//!    any tabletop object stands ([`MAX_OBJECT_HEIGHT_M`]) are not the
//!    object's;
//! 2. the rest are split where their distance from the camera jumps by more
//!    than [`RANGE_GAP_M`] (an object's surface is continuous as the camera
//!    sees it; what lies behind it is not), and the part with the most points
//!    is the object (the points are the 2D detection's pixels, which the
//!    detected object fills more of than anything behind or before it);
//! 3. its box stands upright on the table: vertical from the table (or its
//!    lowest point without a table) to its highest point, horizontal edges
//!    along the principal axes of its footprint.

use nalgebra::{Matrix2, Point3, Rotation3, Unit, Vector2, Vector3};

use super::gripper_collision::TablePlane;
use super::longest_run;
use super::scene_grasps::TABLE_POINTS_HEIGHT_M;
use crate::oriented_box::OrientedBox3;

/// Points higher than this above the table are not a tabletop object's, metres.
pub const MAX_OBJECT_HEIGHT_M: f64 = 0.35;
/// A jump in distance from the camera larger than this separates two surfaces, metres.
pub const RANGE_GAP_M: f64 = 0.03;
/// Fewest points for a rebuilt box.
pub const MIN_POINTS: usize = 20;

/// The upright box of the largest surface among `points` (scene frame),
/// seen from `camera`, with `gravity` pointing down; `None` when fewer than
/// [`MIN_POINTS`] points remain.
pub fn unrefined_object_box(
    points: &[Point3<f64>],
    camera: &Point3<f64>,
    gravity: &Unit<Vector3<f64>>,
    table: Option<&TablePlane>,
) -> Option<OrientedBox3> {
    let up = -gravity.into_inner();
    let mut candidates: Vec<(f64, Point3<f64>)> = points
        .iter()
        .filter(|p| table.is_none_or(|t| (TABLE_POINTS_HEIGHT_M..=MAX_OBJECT_HEIGHT_M).contains(&t.height(p))))
        .map(|p| ((p - camera).norm(), *p))
        .filter(|(range, _)| range.is_finite())
        .collect();
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
    // The longest run of range-sorted points without a jump above `RANGE_GAP_M`.
    let largest = longest_run(&candidates, |(near, _), (far, _)| far - near <= RANGE_GAP_M);
    if largest.len() < MIN_POINTS {
        return None;
    }
    let surface: Vec<Point3<f64>> = largest.iter().map(|(_, p)| *p).collect();

    // Horizontal axes: the footprint's principal axes.
    let helper = if up.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let east = up.cross(&helper).normalize();
    let north = up.cross(&east);
    let n = surface.len() as f64;
    let mean = surface.iter().fold(Vector3::zeros(), |m, p| m + p.coords / n);
    let flat: Vec<Vector2<f64>> =
        surface.iter().map(|p| Vector2::new((p.coords - mean).dot(&east), (p.coords - mean).dot(&north))).collect();
    let scatter = flat.iter().fold(Matrix2::zeros(), |s, v| s + v * v.transpose());
    let eigen = scatter.symmetric_eigen();
    let major = eigen.eigenvectors.column(if eigen.eigenvalues[0] >= eigen.eigenvalues[1] { 0 } else { 1 }).into_owned();
    let axis_1 = (east * major.x + north * major.y).normalize();
    let axis_2 = up.cross(&axis_1);
    let axes = [axis_1, axis_2, up];

    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &surface {
        for i in 0..3 {
            let s = p.coords.dot(&axes[i]);
            lo[i] = lo[i].min(s);
            hi[i] = hi[i].max(s);
        }
    }
    if let Some(table) = table {
        // The object stands on the table: its box reaches down to it.
        lo[2] = table.point.coords.dot(&up);
    }
    let centre = (0..3).fold(Vector3::zeros(), |c, i| c + axes[i] * (lo[i] + hi[i]) / 2.0);
    let size = Vector3::new(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
    let rotation = Rotation3::from_basis_unchecked(&axes);
    Some(OrientedBox3 { center: Point3::from(centre), size, rotation })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A level camera at the origin (gravity +y), the table 0.2 m below it.
    fn table() -> TablePlane {
        TablePlane { point: Point3::new(0.0, 0.2, 0.0), up: -Vector3::y_axis() }
    }

    fn down() -> Unit<Vector3<f64>> {
        Vector3::y_axis()
    }

    /// The camera-facing side of an upright 6 x 10 cm (wide x tall) box whose
    /// front face is at depth `z`, on the table.
    fn front_face(z: f64) -> Vec<Point3<f64>> {
        let mut points = Vec::new();
        for i in 0..=12 {
            for j in 0..=20 {
                points.push(Point3::new(-0.03 + 0.005 * f64::from(i), 0.2 - 0.005 * f64::from(j), z));
            }
        }
        points
    }

    #[test]
    fn a_frustum_with_table_and_wall_behind_gives_the_objects_upright_box() {
        let mut frustum = front_face(0.8);
        // As a 2D box shows them: the table beside and behind the object out
        // to 2 m, and a strip of the wall at 2.1 m from the table up to a metre
        // above it (which covers fewer pixels than the object).
        for i in 0..20 {
            for j in 0..40 {
                frustum.push(Point3::new(-0.1 + 0.01 * f64::from(i), 0.2 + 0.0005, 0.8 + 0.03 * f64::from(j)));
            }
        }
        for i in 0..20 {
            for j in 0..10 {
                frustum.push(Point3::new(-0.1 + 0.01 * f64::from(i), 0.2 - 0.1 * f64::from(j), 2.1));
            }
        }
        let found = unrefined_object_box(&frustum, &Point3::origin(), &down(), Some(&table())).expect("a box");
        // The object's face: 6 cm wide, 10 cm tall from the table, flat in depth.
        let mut size = [found.size.x, found.size.y, found.size.z];
        size.sort_by(f64::total_cmp);
        assert!(size[0] < 1e-9 && (size[1] - 0.06).abs() < 1e-9 && (size[2] - 0.1).abs() < 1e-9, "{size:?}");
        assert!((found.center - Point3::new(0.0, 0.15, 0.8)).norm() < 1e-9, "{:?}", found.center);
        // Upright: one axis along gravity.
        let m = found.rotation.matrix();
        assert!((0..3).any(|i| m.column(i).dot(&Vector3::y()).abs() > 1.0 - 1e-9));
    }

    #[test]
    fn the_larger_of_two_surfaces_apart_in_depth_is_the_object() {
        // A small box face at 0.6 m in front of a larger one at 0.9 m.
        let mut frustum: Vec<Point3<f64>> = front_face(0.9);
        frustum.extend(front_face(0.6).into_iter().take(40));
        let found = unrefined_object_box(&frustum, &Point3::origin(), &down(), Some(&table())).expect("a box");
        assert!((found.center.z - 0.9).abs() < 1e-9);
    }

    #[test]
    fn too_few_points_off_the_table_give_no_box() {
        let on_table: Vec<Point3<f64>> = (0..100).map(|i| Point3::new(0.001 * f64::from(i), 0.199, 0.8)).collect();
        assert_eq!(unrefined_object_box(&on_table, &Point3::origin(), &down(), Some(&table())), None);
        assert_eq!(unrefined_object_box(&[], &Point3::origin(), &down(), None), None);
    }
}
