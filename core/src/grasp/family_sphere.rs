//! Grasps for spherical objects (thesis 6.4.2, Alg. 2): apple, lemon,
//! grapefruit.
//!
//! Priors: the grasp point lies on the object's sphere; the approach points
//! from it to the centre; the closing direction is X x gravity; width and
//! depth are the diameter and the radius.
//!
//! The sphere is centred on the box. **(decision, beyond Alg. 2)** Where
//! Alg. 2 takes r = min(edges)/2, the box is read as the ellipsoid it
//! bounds: for a ball's box (all edges equal) that is the same sphere, while
//! a flattened apple or a lemon lying down keeps its width and length (the
//! refinement, [`super::box_refinement`], puts the box's horizontal axes
//! along the fruit's). The grasp point is on the ellipsoid along the sampled
//! direction, the width the ellipsoid's extent along the closing direction,
//! the depth from the surface point's distance to the centre. Off its axes an
//! elongated fruit's surface does not face the fingers and it slips, so for
//! a box whose horizontal edges differ by more than [`ELONGATED_RATIO`] the
//! approaches lie in the two vertical planes through its horizontal axes,
//! where X x gravity runs along the other axis; a long one's (more than
//! [`LONG_FRUIT_RATIO`]) grasps closing along its length are the planner's
//! last resort. Alg. 2 takes the
//! object frame's y as gravity; here gravity is used directly, so the box's
//! axis order does not matter. An approach parallel to gravity (straight down
//! or up) has no X x gravity; it closes along the narrower horizontal axis
//! instead. The depth is capped at the gripper's maximum depth.
//!
//! Sampling: `candidates_per_object` points on a Fibonacci sphere (evenly
//! spread, deterministic), one pose each; for an elongated fruit a quarter of
//! them in each of the four vertical half-planes, from the table's level up
//! to nearly straight down. The highest come first ([`highest_first`]).

use nalgebra::{Point3, Vector3};

use super::{GeneratorInput, Grasp, round_side_depth};

/// Candidate grasps in the object frame (Alg. 2).
pub fn generate(input: &GeneratorInput<'_>) -> Vec<Grasp> {
    let h = input.frame.half_extents;
    let n = input.density.candidates_per_object.max(1);
    let gravity = input.gravity_in_object.into_inner();
    let directions = highest_first(
        if elongated(&h, &gravity) { principal_plane_directions(&gravity, n) } else { fibonacci_directions(n) },
        &gravity,
    );
    let mut grasps = Vec::with_capacity(directions.len());
    for direction in directions {
        let approach = -direction;
        let mut closing = approach.cross(&gravity);
        if closing.norm() < 1e-6 {
            closing = narrowest_horizontal_axis(&h, &gravity);
        }
        // The fruit's surface along the direction, and its extent across the fingers.
        let to_surface = surface_distance(&h, &direction);
        let p = Point3::from(direction * to_surface);
        let width = extent_along(&h, &closing.normalize());
        if let Some(g) = Grasp::from_axes(&approach, &closing, p, width, round_side_depth(to_surface, input.max_depth_m)) {
            grasps.push(g);
        }
    }
    grasps
}

/// The directions (centre to grasp point) ordered from the highest, straight
/// up, to the lowest **(decision, beyond Alg. 2)**. A round fruit's grasps all
/// score the same (Eq. 6.5 is symmetric about its centre), so the first one
/// the filters keep is the one tried; low on the fruit the fingers come close
/// to the table and the palm to the fruit's hidden side. Highest first, the
/// grasp trials held 3 more half-hidden lemons on seeds 4000-4099 (50%
/// occlusion) than in the lattice's own order, which starts at the bottom,
/// and no outcome changed on seeds 3000-3499, 7000-7499, 8000-8499 and
/// 5000-5299. (Nearest the equator from above first held 1 more.)
pub fn highest_first(mut directions: Vec<Vector3<f64>>, gravity: &Vector3<f64>) -> Vec<Vector3<f64>> {
    directions.sort_by(|a, b| a.dot(gravity).total_cmp(&b.dot(gravity)));
    directions
}

/// Horizontal half axes differing by more than this ratio make a fruit elongated.
pub const ELONGATED_RATIO: f64 = 1.1;

/// The two object axes most across gravity.
fn horizontal_axes(gravity: &Vector3<f64>) -> [usize; 2] {
    let mut axes = [0, 1, 2];
    axes.sort_by(|a, b| gravity[*a].abs().total_cmp(&gravity[*b].abs()));
    [axes[0], axes[1]]
}

/// Whether the box's horizontal edges differ by more than [`ELONGATED_RATIO`].
fn elongated(h: &Vector3<f64>, gravity: &Vector3<f64>) -> bool {
    let [a, b] = horizontal_axes(gravity);
    h[a].max(h[b]) > ELONGATED_RATIO * h[a].min(h[b])
}

/// Horizontal half axes differing by more than this ratio make a fruit long
/// **(decision)**: a lemon lying down (the simulator's: 1.3-1.4 times as
/// long as wide). Closed end to end, the fingers meet a long fruit's pointed
/// ends, whose surface faces them at 30-37 degrees, past the friction cone,
/// and it slips; the planner takes those grasps only where none closing
/// across the length is left ([`super::scene_grasps::object_grasps`]).
pub const LONG_FRUIT_RATIO: f64 = 1.2;

/// The unit object axis along a long fruit's length (its horizontal edges
/// differing by more than [`LONG_FRUIT_RATIO`]), or `None`.
pub fn long_axis(h: &Vector3<f64>, gravity: &Vector3<f64>) -> Option<Vector3<f64>> {
    let [a, b] = horizontal_axes(gravity);
    let (long, short) = if h[a] >= h[b] { (a, b) } else { (b, a) };
    (h[long] > LONG_FRUIT_RATIO * h[short]).then(|| {
        let mut e = Vector3::zeros();
        e[long] = 1.0;
        e
    })
}

/// The unit object axis along the box's narrower horizontal edge.
fn narrowest_horizontal_axis(h: &Vector3<f64>, gravity: &Vector3<f64>) -> Vector3<f64> {
    let [a, b] = horizontal_axes(gravity);
    let i = if h[a] <= h[b] { a } else { b };
    let mut e = Vector3::zeros();
    e[i] = 1.0;
    e
}

/// Evenly spread directions on the unit sphere (a Fibonacci lattice).
fn fibonacci_directions(n: usize) -> Vec<Vector3<f64>> {
    let golden_angle = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let v = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let ring = (1.0 - v * v).max(0.0).sqrt();
            let phi = golden_angle * i as f64;
            Vector3::new(ring * phi.cos(), v, ring * phi.sin())
        })
        .collect()
}

/// Directions in the two vertical planes through the horizontal axes of an
/// elongated fruit, from the table's level up to the top: an approach in one
/// plane closes along the other axis, so the fingers meet the fruit where its
/// surface faces them.
fn principal_plane_directions(gravity: &Vector3<f64>, n: usize) -> Vec<Vector3<f64>> {
    let up = -gravity.normalize();
    let [a, b] = horizontal_axes(gravity);
    let per_side = (n / 4).max(1);
    let mut out = Vec::with_capacity(4 * per_side);
    for axis in [a, b] {
        for sign in [-1.0, 1.0] {
            let mut e = Vector3::zeros();
            e[axis] = sign;
            for elevation in super::bin_centres(0.0, std::f64::consts::FRAC_PI_2, per_side) {
                out.push(e * elevation.cos() + up * elevation.sin());
            }
        }
    }
    out
}

/// The distance from the centre of the ellipsoid with half axes `h` to its
/// surface along the unit `direction`.
fn surface_distance(h: &Vector3<f64>, direction: &Vector3<f64>) -> f64 {
    1.0 / direction.component_div(h).norm()
}

/// The extent of the ellipsoid with half axes `h` along the unit `direction`
/// (twice its support distance).
fn extent_along(h: &Vector3<f64>, direction: &Vector3<f64>) -> f64 {
    2.0 * direction.component_mul(h).norm()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::test_inputs::{frame_at_origin, plain_input};
    use crate::shape_family::ShapeFamily;
    use nalgebra::{Matrix3, Unit};

    #[test]
    fn sphere_approaches_pass_through_the_centre() {
        let f = frame_at_origin(ShapeFamily::Sphere, Vector3::new(0.035, 0.035, 0.035));
        let gravity = Unit::new_normalize(Vector3::new(0.0, 0.9, 0.3));
        let input = GeneratorInput { gravity_in_object: gravity, ..plain_input(&f, 300) };
        let grasps = generate(&input);
        assert_eq!(grasps.len(), 300);
        for g in &grasps {
            let m = g.rotation.matrix();
            assert!((m.transpose() * m - Matrix3::identity()).abs().max() < 1e-12);
            assert!((m.determinant() - 1.0).abs() < 1e-12);
            // The line T + s X passes through the centre, at s = r.
            let to_centre = -g.translation.coords;
            assert!(to_centre.cross(&g.approach()).norm() < 1e-12);
            assert!((to_centre.dot(&g.approach()) - 0.035).abs() < 1e-12);
            // d = min(r + r / 4, 4 cm - 6 mm palm clearance) = 3.4 cm.
            assert!((g.width - 0.07).abs() < 1e-12 && (g.depth - 0.034).abs() < 1e-12);
            // Closing is horizontal (perpendicular to gravity) wherever X is not vertical.
            if g.approach().cross(&gravity).norm() > 1e-3 {
                assert!(g.closing().dot(&gravity).abs() < 1e-9);
            }
        }
        // Highest first: the first grasp comes in from nearly straight above, the last from below,
        // and the grasp points descend in between.
        let height = |g: &Grasp| -g.translation.coords.dot(&gravity);
        assert!(grasps[0].approach().dot(&gravity) > 0.99 && grasps[299].approach().dot(&gravity) < -0.99);
        assert!(grasps.windows(2).all(|w| height(&w[0]) >= height(&w[1]) - 1e-12), "ordered by height");
    }

    /// Grasps of a fruit with half axes `h` (y up), counted by whether they
    /// close along x (its length) or along z (across it); each is checked
    /// to lie on the ellipsoid, point at its centre and close along an axis.
    fn closings_of_a_lying_fruit(h: Vector3<f64>) -> (usize, usize) {
        let f = frame_at_origin(ShapeFamily::Sphere, h);
        let input = plain_input(&f, 300);
        let grasps = generate(&input);
        assert_eq!(grasps.len(), 300);
        let (mut along_length, mut across_length) = (0, 0);
        for g in &grasps {
            let t = g.translation.coords;
            assert!((t.component_div(&h).norm() - 1.0).abs() < 1e-12, "on the surface: {t}");
            assert!(t.cross(&g.approach()).norm() < 1e-12, "towards the centre");
            assert!(g.approach().y >= 0.0, "never from below");
            let c = g.closing();
            if c.x.abs() > 1.0 - 1e-12 {
                assert!((g.width - 2.0 * h.x).abs() < 1e-12);
                along_length += 1;
            } else {
                assert!(c.z.abs() > 1.0 - 1e-12, "along an axis: {c}");
                assert!((g.width - 2.0 * h.z).abs() < 1e-12);
                across_length += 1;
            }
        }
        (along_length, across_length)
    }

    #[test]
    fn an_elongated_fruit_is_grasped_on_its_ellipsoid_and_closed_along_its_axes() {
        // An apple 7.6 cm long and 6.6 cm across (1.15: elongated, not long).
        // From its ends (and straight down) the fingers close across the fruit; from its sides, along it.
        let (along, across) = closings_of_a_lying_fruit(Vector3::new(0.038, 0.033, 0.033));
        assert!(across >= 150 && along > 0, "{across} {along}");
    }

    #[test]
    fn a_long_fruit_has_its_length_along_one_level_axis() {
        // A lemon lying along x: half axes 4.2 cm, 2.8 cm up, 2.8 cm across (1.5);
        // the apple above (1.15) is not long; the axis order does not matter.
        let down = Vector3::y();
        assert_eq!(long_axis(&Vector3::new(0.042, 0.028, 0.028), &down), Some(Vector3::x()));
        assert_eq!(long_axis(&Vector3::new(0.028, 0.028, 0.042), &down), Some(Vector3::z()));
        assert_eq!(long_axis(&Vector3::new(0.038, 0.033, 0.033), &down), None);
        // Standing on its end it is long upwards, not along a level axis.
        assert_eq!(long_axis(&Vector3::new(0.028, 0.042, 0.028), &down), None);
        let (along, across) = closings_of_a_lying_fruit(Vector3::new(0.042, 0.028, 0.028));
        assert!(along > 0 && across >= 150, "{along} {across}");
    }
}
