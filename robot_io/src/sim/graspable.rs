//! Whether a parallel-jaw gripper can hold an object at all as it rests on
//! the table: the thesis leaves such objects out of its grasp trials (Table
//! 6.1, "'/' indicates that the object is larger than the size of the
//! gripper"), and `handover sim grasp-trials` reports them apart.
//!
//! An object resting on a support can only be held across a **horizontal**
//! line: a closing direction with a vertical component puts the lower finger
//! under the object, inside the support. So the object fits the gripper when
//! its narrowest horizontal width, the smallest extent of its mesh along any
//! horizontal direction, is at most the stroke; a hollow object (a bowl, a
//! mug, a cup, a roll of tape: [`ObjectClass::is_hollow`]) fits whatever its
//! width, since a finger goes inside and the gripper holds the wall. The width is computed exactly
//! from the convex hull of the mesh's vertices projected onto the table plane
//! (the narrowest extent of a convex polygon is attained across one of its
//! edges, the rotating-calipers argument), written here because it is a few
//! lines on top of a hull and no dependency of the project offers it in 2D.

use super::scene::SceneObject;
#[cfg(doc)]
use super::catalog::ObjectClass;

/// The narrowest extent of `object`'s mesh, at its pose, along any horizontal
/// direction of the base frame, metres.
pub fn narrowest_horizontal_width_m(object: &SceneObject) -> f64 {
    let points: Vec<[f64; 2]> = object.mesh_in_base().positions.iter().map(|p| [p.x, p.y]).collect();
    narrowest_width_2d(&points)
}

/// An object's narrowest horizontal width and whether a gripper closes across it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperFit {
    /// [`narrowest_horizontal_width_m`].
    pub narrowest_width_m: f64,
    /// Whether a gripper opening to the stroke can close across the object
    /// (or, when it is hollow, across its wall) as it rests.
    pub fits: bool,
}

/// How `object` fits a gripper opening to `stroke_m`.
pub fn gripper_fit(object: &SceneObject, stroke_m: f64) -> GripperFit {
    let narrowest_width_m = narrowest_horizontal_width_m(object);
    GripperFit { narrowest_width_m, fits: object.class.is_hollow() || narrowest_width_m <= stroke_m }
}

/// The smallest extent of a planar point set along any direction: the minimum,
/// over the edges of its convex hull, of the farthest hull point from the
/// edge's line (0 for fewer than three points off one line).
pub fn narrowest_width_2d(points: &[[f64; 2]]) -> f64 {
    let hull = convex_hull(points);
    if hull.len() < 3 {
        return 0.0;
    }
    let mut narrowest = f64::INFINITY;
    for (i, a) in hull.iter().enumerate() {
        let b = hull[(i + 1) % hull.len()];
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let length = ex.hypot(ey);
        if length == 0.0 {
            continue;
        }
        let farthest = hull.iter().map(|p| ((p[0] - a[0]) * ey - (p[1] - a[1]) * ex).abs() / length).fold(0.0, f64::max);
        narrowest = narrowest.min(farthest);
    }
    if narrowest.is_finite() { narrowest } else { 0.0 }
}

/// The convex hull of `points` (Andrew's monotone chain), counter-clockwise,
/// without collinear points; non-finite points are ignored.
fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut sorted: Vec<[f64; 2]> = points.iter().copied().filter(|p| p[0].is_finite() && p[1].is_finite()).collect();
    sorted.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    sorted.dedup();
    if sorted.len() < 3 {
        return sorted;
    }
    let cross = |o: &[f64; 2], a: &[f64; 2], b: &[f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * sorted.len());
    for pass in [&sorted[..], &sorted.iter().rev().copied().collect::<Vec<_>>()[..]] {
        let start = hull.len();
        for p in pass {
            while hull.len() >= start + 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(*p);
        }
        hull.pop(); // the last point starts the other pass
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::catalog::ObjectClass;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

    fn object(class: ObjectClass, size: Vector3<f64>, roll: f64, pitch: f64, yaw: f64) -> SceneObject {
        SceneObject {
            id: 1,
            class,
            base_from_object: Isometry3::from_parts(Translation3::new(0.5, 0.1, 0.05), UnitQuaternion::from_euler_angles(roll, pitch, yaw)),
            size,
            color: class.palette()[0],
        }
    }

    /// The narrowest extent by brute force over directions every 0.01 degree.
    fn sampled_width(points: &[[f64; 2]]) -> f64 {
        (0..18_000)
            .map(|i| {
                let t = (f64::from(i) * 0.01).to_radians();
                let along = points.iter().map(|p| p[0] * t.cos() + p[1] * t.sin());
                let (lo, hi) = along.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
                hi - lo
            })
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn a_box_standing_or_lying_is_as_narrow_as_its_shorter_horizontal_edge_at_any_yaw() {
        for yaw in [0.0, 0.4, 1.3, -2.2] {
            let upright = object(ObjectClass::LargeBox, Vector3::new(0.20, 0.07, 0.12), 0.0, 0.0, yaw);
            assert!((narrowest_horizontal_width_m(&upright) - 0.07).abs() < 1e-9, "yaw {yaw}");
            // Lying on its side (rolled a quarter turn about x): the 0.12 edge is now horizontal.
            let lying = object(ObjectClass::LargeBox, Vector3::new(0.20, 0.07, 0.12), std::f64::consts::FRAC_PI_2, 0.0, yaw);
            assert!((narrowest_horizontal_width_m(&lying) - 0.12).abs() < 1e-9, "yaw {yaw}");
            assert!(gripper_fit(&upright, 0.085).fits && !gripper_fit(&lying, 0.085).fits);
        }
    }

    #[test]
    fn a_book_lying_flat_does_not_fit_and_a_cylinder_fits_by_its_diameter() {
        let book = object(ObjectClass::Book, Vector3::new(0.21, 0.14, 0.03), 0.0, 0.0, 0.6);
        assert!((narrowest_horizontal_width_m(&book) - 0.14).abs() < 1e-9);
        assert!(!gripper_fit(&book, 0.085).fits);
        for (diameter, fits) in [(0.08, true), (0.089, false)] {
            let can = object(ObjectClass::LargeCylinder, Vector3::new(diameter, diameter, 0.18), 0.0, 0.0, 0.3);
            let width = narrowest_horizontal_width_m(&can);
            // A polygonal circle: between its inscribed and circumscribed diameters.
            assert!(width <= diameter + 1e-9 && width > diameter * 0.98, "{width}");
            assert_eq!(gripper_fit(&can, 0.085).fits, fits);
        }
    }

    #[test]
    fn a_wide_bowl_fits_by_its_wall() {
        let bowl = object(ObjectClass::Bowl, Vector3::new(0.16, 0.16, 0.06), 0.0, 0.0, 0.0);
        assert!(narrowest_horizontal_width_m(&bowl) > 0.15);
        assert!(gripper_fit(&bowl, 0.085).fits);
    }

    #[test]
    fn the_hull_width_agrees_with_a_brute_force_search_over_directions() {
        for (class, size, rpy) in [
            (ObjectClass::Mug, Vector3::new(0.115, 0.08, 0.1), (0.0, 0.0, 0.9)),
            (ObjectClass::Banana, Vector3::new(0.18, 0.07, 0.04), (0.0, 0.0, -0.5)),
            (ObjectClass::WaterBottle, Vector3::new(0.07, 0.07, 0.22), (std::f64::consts::FRAC_PI_2, 0.0, 0.2)),
        ] {
            let o = object(class, size, rpy.0, rpy.1, rpy.2);
            let points: Vec<[f64; 2]> = o.mesh_in_base().positions.iter().map(|p| [p.x, p.y]).collect();
            let (exact, sampled) = (narrowest_width_2d(&points), sampled_width(&points));
            // Sampling can only miss the narrowest direction, by at most the extent times the step.
            assert!(exact <= sampled + 1e-12 && sampled - exact < 0.25 * (0.01f64).to_radians(), "{class:?}: {exact} {sampled}");
        }
    }

    #[test]
    fn degenerate_point_sets_have_no_width() {
        assert_eq!(narrowest_width_2d(&[]), 0.0);
        assert_eq!(narrowest_width_2d(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]), 0.0);
        assert_eq!(narrowest_width_2d(&[[0.0, 0.0], [f64::NAN, 1.0], [1.0, 0.0]]), 0.0);
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]];
        assert!((narrowest_width_2d(&square) - 1.0).abs() < 1e-12);
    }
}
