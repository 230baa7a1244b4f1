//! Grasps for cylindrical objects (thesis 6.4.3, Alg. 3): bottles, jars, cans.
//!
//! Priors: the grasp point lies on the side or at the centre of an end face;
//! the approach is the surface's inward normal; the closing direction is
//! perpendicular to the axis; width and depth are the diameter and the radius.
//!
//! In the aligned frame y is the axis (the longest edge, [`super::frame_alignment`])
//! and r = min(x, z edges)/2. Side: points on circles of radius r around the
//! axis at heights along y; X points to the axis, Y = X x y (tangent to the
//! circle), w = 2r, d = r; plus a copy turned about Y by a random angle in
//! [-pi/4, pi/4]. Caps: the centres of both end faces; X along the axis,
//! inwards; Y the object's x turned about the axis by a random angle. The
//! depth is capped at the gripper's maximum depth.
//!
//! Sampling: a tenth of `candidates_per_object` on the caps (half each, at
//! least one), the rest on the side, half of it tilted copies; the side poses
//! lie on a grid of heights x angles with about three times as many angles as
//! heights.

use nalgebra::{Point3, Rotation3, Vector3};
use rand::Rng;

use super::{GeneratorInput, Grasp, PALM_CLEARANCE_M, bin_centres, circle_grid, random_tilt, round_side_depth, turn_angles};

/// Candidate grasps in the object frame (Alg. 3).
pub fn generate(input: &GeneratorInput<'_>) -> Vec<Grasp> {
    let h = input.frame.half_extents;
    let r = h.x.min(h.z);
    let depth = round_side_depth(r, input.max_depth_m);
    // Cap grasps straddle the end face: the palm keeps its clearance above it.
    let cap_depth = r.min(input.max_depth_m - PALM_CLEARANCE_M).max(0.0);
    let budget = input.density.candidates_per_object.max(1);
    let per_cap = (budget / 20).max(1);
    let side = (budget.saturating_sub(2 * per_cap) / 2).max(1);
    let mut rng = input.rng();
    let mut grasps = side_grasps(r, -h.y, h.y, side, depth, &mut rng);
    for cap in [-1.0, 1.0] {
        let p = Point3::new(0.0, cap * h.y, 0.0);
        let approach = Vector3::new(0.0, -cap, 0.0);
        for _ in 0..per_cap {
            let spin = rng.random_range(0.0..std::f64::consts::TAU);
            let closing = Rotation3::from_axis_angle(&Vector3::y_axis(), spin) * Vector3::x();
            if let Some(g) = Grasp::from_axes(&approach, &closing, p, 2.0 * r, cap_depth) {
                grasps.push(g);
            }
        }
    }
    grasps
}

/// Side grasps around the y axis between heights `y_lo` and `y_hi` on a
/// circle of radius `r`: about `n` poses plus as many tilted copies (shared
/// with the tool generator, Alg. 8).
pub(crate) fn side_grasps(r: f64, y_lo: f64, y_hi: f64, n: usize, depth: f64, rng: &mut impl Rng) -> Vec<Grasp> {
    side_poses(r, y_lo, y_hi, n, depth).into_iter().flat_map(|g| [g, g.tilted_about_closing(random_tilt(rng))]).collect()
}

/// The side poses of [`side_grasps`] without their tilted copies: about `n`
/// on a grid of heights x angles, each approaching the y axis level.
pub(crate) fn side_poses(r: f64, y_lo: f64, y_hi: f64, n: usize, depth: f64) -> Vec<Grasp> {
    let (levels, per_circle) = circle_grid(n);
    let mut grasps = Vec::with_capacity(levels * per_circle);
    for y in bin_centres(y_lo, y_hi, levels) {
        for theta in turn_angles(per_circle) {
            let radial = Vector3::new(theta.cos(), 0.0, theta.sin());
            let p = Point3::new(r * radial.x, y, r * radial.z);
            let approach = -radial;
            let closing = approach.cross(&Vector3::y());
            grasps.extend(Grasp::from_axes(&approach, &closing, p, 2.0 * r, depth));
        }
    }
    grasps
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::test_inputs::{frame_at_origin, plain_input};
    use crate::grasp::SamplingDensity;
    use crate::shape_family::ShapeFamily;
    use nalgebra::Matrix3;

    #[test]
    fn cylinder_widths_equal_the_diameter_and_side_approaches_meet_the_axis() {
        let f = frame_at_origin(ShapeFamily::Cylinder, Vector3::new(0.035, 0.11, 0.036));
        let input = GeneratorInput { density: SamplingDensity { candidates_per_object: 400, seed: 3 }, ..plain_input(&f, 400) };
        let grasps = generate(&input);
        assert!((350..=450).contains(&grasps.len()), "{} candidates", grasps.len());
        let mut caps = 0;
        for g in &grasps {
            let m = g.rotation.matrix();
            assert!((m.transpose() * m - Matrix3::identity()).abs().max() < 1e-12);
            assert!((m.determinant() - 1.0).abs() < 1e-12);
            assert!((g.width - 0.07).abs() < 1e-12);
            // Caps: d = r = 3.5 cm; sides: r + r/4 = 4.375 cm past the surface; both
            // capped at the 4 - 0.6 = 3.4 cm the palm's clearance allows.
            assert!((g.depth - 0.034).abs() < 1e-12);
            // Closing is always perpendicular to the axis.
            assert!(g.closing().y.abs() < 1e-12);
            if (g.translation.y.abs() - 0.11).abs() < 1e-12 {
                caps += 1;
                assert!((g.approach().y.abs() - 1.0).abs() < 1e-12);
            } else {
                // On the side surface, and the approach line meets the axis.
                let radial = (g.translation.x.powi(2) + g.translation.z.powi(2)).sqrt();
                assert!((radial - 0.035).abs() < 1e-12);
                let x = g.approach();
                let t = Vector3::new(g.translation.x, 0.0, g.translation.z);
                assert!(t.cross(&Vector3::new(x.x, 0.0, x.z)).norm() < 1e-12);
                assert!(x.dot(&t) < 0.0);
            }
        }
        assert_eq!(caps, 40);
    }
}
