//! Grasps for tools (thesis appendix A, Alg. 8): screwdriver, pen.
//!
//! Priors: the grasp points lie on the handle; the approach is perpendicular
//! to the shaft; the closing direction is perpendicular to the shaft; width and
//! depth follow the box.
//!
//! In the aligned frame y is the shaft (the longest edge). The handle's range
//! along y comes from the point distribution ("derive y_range through the
//! distribution of points"): the points are binned along y into
//! [`HANDLE_BINS`] slices, each slice's thickness is the larger of its x and
//! z extents, and the handle is the run of consecutive slices around the
//! thickest one that are at least [`HANDLE_THICKNESS_FRACTION`] as thick.
//! Without enough points (fewer than [`MIN_HANDLE_POINTS`]) the whole length
//! is used. Around the handle the poses are those of the cylinder's side
//! (X to the axis, Y = X x y, w = 2r, d = r with r = min(x, z edges)/2, plus
//! a tilted copy; the handle is the thickest part, so the box's cross-section
//! is the handle's), all of `candidates_per_object` on the handle, half of it
//! tilted copies.

use nalgebra::{Point3, Unit, Vector3};

use super::{GeneratorInput, Grasp, bin_centres, circle_grid, family_cylinder::side_grasps, round_side_depth};

/// Slices along the shaft the handle is found from.
pub const HANDLE_BINS: usize = 10;
/// A slice belongs to the handle when it is at least this fraction as thick
/// as the thickest slice.
pub const HANDLE_THICKNESS_FRACTION: f64 = 0.7;
/// Fewest points in the box for the handle to be measured rather than assumed
/// to span the whole length.
pub const MIN_HANDLE_POINTS: usize = 20;

/// A pen is at least this long, metres **(decision, beyond Alg. 8)**:
/// the planner looks this far past the seen end of a pen an occluder cuts
/// short ([`shortest_length_m`]).
pub const PEN_SHORTEST_LENGTH_M: f64 = 0.13;

/// The shortest length a tool of `class` has, where it is known: a pen is
/// nearly as thick all along (its tip a little thinner), so the part an
/// occluder hides can be grasped as the part seen. None for a screwdriver,
/// whose hidden part may be its thin blade.
pub fn shortest_length_m(class: &str) -> Option<f64> {
    (class == "pen").then_some(PEN_SHORTEST_LENGTH_M)
}

/// Candidate grasps in the object frame (Alg. 8).
pub fn generate(input: &GeneratorInput<'_>) -> Vec<Grasp> {
    let h = input.frame.half_extents;
    let r = h.x.min(h.z);
    let (y_lo, y_hi) = handle_range(input.points_in_object, h.y);
    let n = (input.density.candidates_per_object / 2).max(1);
    let mut rng = input.rng();
    let depth = round_side_depth(r, input.max_depth_m);
    let mut grasps = side_grasps(r, y_lo, y_hi, n, depth, &mut rng);
    grasps.extend(pinches_from_above(r, y_lo, y_hi, &input.gravity_in_object, circle_grid(n).0, depth));
    grasps
}

/// A lying tool's shaft is at most this far from horizontal, degrees, for
/// [`pinches_from_above`].
pub const LYING_SHAFT_MAX_SLOPE_DEG: f64 = 30.0;
/// The pinches from above lean at most this far from straight down, degrees.
pub const PINCH_MAX_LEAN_DEG: f64 = 12.0;
/// Pinches from above per level along the handle.
pub const PINCHES_PER_LEVEL: usize = 5;

/// **(decision, beyond Alg. 8)** Extra grasps for a tool lying on the table
/// (a pen, a screwdriver): straight down onto the shaft and leaning at most
/// [`PINCH_MAX_LEAN_DEG`] about it, [`PINCHES_PER_LEVEL`] per level at
/// `levels` levels of the handle. Of the side poses around the shaft, only
/// those within about that lean of vertical keep the lower finger off the
/// table when the shaft is a centimetre thick: with a 1 cm pen, 10 of Alg. 8's
/// 400 poses (the simulator's exact box) and often none of them on a detected
/// box, so the pinches fill the one cone that works. None when the shaft
/// slopes by more than [`LYING_SHAFT_MAX_SLOPE_DEG`] (a standing tool).
pub fn pinches_from_above(r: f64, y_lo: f64, y_hi: f64, gravity: &Unit<Vector3<f64>>, levels: usize, depth: f64) -> Vec<Grasp> {
    let across = Vector3::new(gravity.x, 0.0, gravity.z);
    if gravity.y.abs() > LYING_SHAFT_MAX_SLOPE_DEG.to_radians().sin() || across.norm() < 1e-9 {
        return Vec::new();
    }
    // The grasp point on top of the shaft is opposite gravity's direction across it.
    let top = (-across.z).atan2(-across.x);
    let lean = PINCH_MAX_LEAN_DEG.to_radians();
    let mut grasps = Vec::with_capacity(levels * PINCHES_PER_LEVEL);
    for y in bin_centres(y_lo, y_hi, levels.max(1)) {
        for delta in bin_centres(-lean, lean, PINCHES_PER_LEVEL) {
            let theta = top + delta;
            let radial = Vector3::new(theta.cos(), 0.0, theta.sin());
            let approach = -radial;
            if let Some(g) = Grasp::from_axes(&approach, &approach.cross(&Vector3::y()), Point3::from(radial * r) + Vector3::y() * y, 2.0 * r, depth) {
                grasps.push(g);
            }
        }
    }
    grasps
}

/// The handle's range along y, `[lo, hi]` within `[-half_length, half_length]`,
/// from points in the aligned object frame (see the module documentation).
pub fn handle_range(points_in_object: &[Point3<f64>], half_length: f64) -> (f64, f64) {
    let full = (-half_length, half_length);
    if points_in_object.len() < MIN_HANDLE_POINTS || half_length <= 0.0 {
        return full;
    }
    let bin_length = 2.0 * half_length / HANDLE_BINS as f64;
    let mut lo = [[f64::INFINITY; 2]; HANDLE_BINS];
    let mut hi = [[f64::NEG_INFINITY; 2]; HANDLE_BINS];
    let mut count = [0usize; HANDLE_BINS];
    for p in points_in_object {
        let bin = (((p.y + half_length) / bin_length).floor().max(0.0) as usize).min(HANDLE_BINS - 1);
        count[bin] += 1;
        for (k, c) in [p.x, p.z].into_iter().enumerate() {
            lo[bin][k] = lo[bin][k].min(c);
            hi[bin][k] = hi[bin][k].max(c);
        }
    }
    let thickness: [f64; HANDLE_BINS] =
        std::array::from_fn(|b| if count[b] < 3 { 0.0 } else { (hi[b][0] - lo[b][0]).max(hi[b][1] - lo[b][1]) });
    let (thickest, max) =
        thickness.iter().copied().enumerate().fold((0, 0.0), |best, (b, t)| if t > best.1 { (b, t) } else { best });
    if max <= 0.0 {
        return full;
    }
    let keep = |b: usize| thickness[b] >= HANDLE_THICKNESS_FRACTION * max;
    let mut first = thickest;
    while first > 0 && keep(first - 1) {
        first -= 1;
    }
    let mut last = thickest;
    while last + 1 < HANDLE_BINS && keep(last + 1) {
        last += 1;
    }
    (-half_length + first as f64 * bin_length, -half_length + (last + 1) as f64 * bin_length)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::test_inputs::{frame_at_origin, plain_input};
    use crate::grasp::SamplingDensity;
    use crate::shape_family::ShapeFamily;
    use nalgebra::{Matrix3, Vector3};

    /// A screwdriver along y: handle (radius 15 mm) on y in [0, 0.1], shaft
    /// (radius 3 mm) on y in [-0.1, 0].
    fn screwdriver_points() -> Vec<Point3<f64>> {
        let mut points = Vec::new();
        for i in 0..100 {
            let y = -0.1 + 0.002 * i as f64 + 0.001;
            let radius = if y > 0.0 { 0.015 } else { 0.003 };
            for k in 0..12 {
                let a = std::f64::consts::TAU * k as f64 / 12.0;
                points.push(Point3::new(radius * a.cos(), y, radius * a.sin()));
            }
        }
        points
    }

    #[test]
    fn tool_grasps_stay_on_the_thicker_part() {
        let points = screwdriver_points();
        let (lo, hi) = handle_range(&points, 0.1);
        assert!((lo - 0.0).abs() < 1e-12 && (hi - 0.1).abs() < 1e-12, "handle [{lo}, {hi}]");
        let f = frame_at_origin(ShapeFamily::Tool, Vector3::new(0.015, 0.1, 0.015));
        let input = GeneratorInput { points_in_object: &points, gravity_in_object: Vector3::z_axis(), density: SamplingDensity::default(), ..plain_input(&f, 400) };
        let grasps = generate(&input);
        assert!(grasps.len() >= 300);
        for g in &grasps {
            let m = g.rotation.matrix();
            assert!((m.transpose() * m - Matrix3::identity()).abs().max() < 1e-12);
            assert!((m.determinant() - 1.0).abs() < 1e-12);
            assert!(g.translation.y > 0.0 && g.translation.y < 0.1);
            assert!((g.width - 0.03).abs() < 1e-12);
            // 1.5 cm radius: the fingertips reach max(r / 4, 4 mm) = 4 mm past the axis.
            assert!((g.depth - 0.019).abs() < 1e-12);
            assert!(g.closing().y.abs() < 1e-12);
        }
        // Without points, the whole shaft.
        assert_eq!(handle_range(&[], 0.1), (-0.1, 0.1));
    }

    #[test]
    fn a_lying_tool_also_gets_pinches_from_above_and_a_standing_one_does_not() {
        // A pen along y, gravity along +z: the top of the shaft is at -z.
        let down = Vector3::z_axis();
        let pinches = pinches_from_above(0.005, -0.05, 0.05, &down, 4, 0.009);
        assert_eq!(pinches.len(), 4 * PINCHES_PER_LEVEL);
        for g in &pinches {
            let lean = g.approach().angle(&down).to_degrees();
            assert!(lean <= PINCH_MAX_LEAN_DEG + 1e-9, "leans {lean} deg");
            // On the shaft's surface, pointing through the axis, closing across the shaft.
            assert!((Vector3::new(g.translation.x, 0.0, g.translation.z).norm() - 0.005).abs() < 1e-12);
            assert!(g.translation.z < 0.0 && g.closing().y.abs() < 1e-12 && (g.width - 0.01).abs() < 1e-12);
            let to_axis = -Vector3::new(g.translation.x, 0.0, g.translation.z).normalize();
            assert!((g.approach() - to_axis).norm() < 1e-12);
        }
        // Straight down is among them (an odd count centres one on it).
        assert!(pinches.iter().any(|g| g.approach().angle(&down) < 1e-9));
        // Standing (shaft along gravity) or steeper than the limit: none.
        assert!(pinches_from_above(0.005, -0.05, 0.05, &Vector3::y_axis(), 4, 0.009).is_empty());
        let steep = Unit::new_normalize(Vector3::new(0.0, 0.6, 0.8));
        assert!(pinches_from_above(0.005, -0.05, 0.05, &steep, 4, 0.009).is_empty());
        let gentle = Unit::new_normalize(Vector3::new(0.0, 0.4, 0.9));
        assert_eq!(pinches_from_above(0.005, -0.05, 0.05, &gentle, 4, 0.009).len(), 20);
    }
}
