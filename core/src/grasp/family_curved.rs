//! Grasps for curved objects (thesis appendix A, Alg. 6): banana, cucumber.
//!
//! Priors: the grasp points lie along the object's curve; the approach is
//! perpendicular to the curve's plane; the closing direction is the curve's
//! normal at the grasp point; width and depth follow the box.
//!
//! In the aligned frame the curve lies in the x-z plane and runs along x, y
//! is the thickness across it. The curve is the least-squares quadratic
//! z = a x^2 + b x + c through the object's points in the x-z plane (Alg. 6
//! writes a(x - x0)^2 + b x + c, the same family of curves); with fewer than
//! [`MIN_FIT_POINTS`] points, or points too close together along x to fix a
//! parabola, it is the box's mid-line z = 0. Trajectories: that curve on the
//! top and bottom faces (y = ±h_y). At x: T = (x, ±h_y, f(x)) with f clamped
//! into the box, X = ∓y (towards the box's mid-plane), Y = normalised
//! (-f'(x), 0, 1), w = the median edge, d = 2/3 of the y edge (capped at the
//! gripper's maximum depth).
//!
//! **(decision, beyond Alg. 6)** The curve is fitted along the points' own
//! chord: the principal axis of their (x, z) scatter, which is the box's x
//! when the box is aligned with the fruit. A box from RCV may be turned by
//! 20-40 degrees in that plane (the tightest box around a bent fruit is
//! ambiguous); fitted along the box's x, the parabola then misses the bend
//! and the fingers close obliquely across the fruit, which slips (bananas
//! held 2 of 13 times in the grasp trials on seeds 5000-5299).
//!
//! **(decision, beyond Alg. 6)** Where the fruit lies flat, that fit is only
//! the first guess: the curve is the fruit's ridge ([`fit_ridge`]), the
//! highest line along its top, which one view's points do not bias towards
//! the camera as they bias their mean (bananas held 15 of 33 times on the
//! grasp trials' seeds 3000-3499 with the mean, 31 with the ridge).
//!
//! Sampling: half of `candidates_per_object` along each face's curve, at bin
//! centres over the points' extent along the chord (the box's x range without
//! points).

use nalgebra::{Matrix3, Point3, Vector3};

use super::{GeneratorInput, Grasp, bin_centres, longest_run, value_range};

/// Fewest points for the quadratic fit.
pub const MIN_FIT_POINTS: usize = 6;

/// A quadratic z = a x^2 + b x + c in the object's x-z plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quadratic {
    /// Coefficient of x^2.
    pub a: f64,
    /// Coefficient of x.
    pub b: f64,
    /// Constant term.
    pub c: f64,
}

impl Quadratic {
    /// f(x).
    pub fn value(&self, x: f64) -> f64 {
        (self.a * x + self.b) * x + self.c
    }

    /// f'(x).
    pub fn slope(&self, x: f64) -> f64 {
        2.0 * self.a * x + self.b
    }
}

/// The least-squares quadratic through the points' (x, z), or `None` when
/// there are too few points or their x values cannot fix a parabola.
pub fn fit_quadratic(points_in_object: &[Point3<f64>]) -> Option<Quadratic> {
    fit_quadratic_through(points_in_object, MIN_FIT_POINTS)
}

/// [`fit_quadratic`] through at least `fewest` points.
fn fit_quadratic_through(points_in_object: &[Point3<f64>], fewest: usize) -> Option<Quadratic> {
    if points_in_object.len() < fewest.max(3) {
        return None;
    }
    // Scaled abscissa keeps the normal equations well conditioned at any size.
    let scale = points_in_object.iter().map(|p| p.x.abs()).fold(0.0, f64::max);
    if scale <= 0.0 {
        return None;
    }
    let mut normal = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for p in points_in_object {
        let u = p.x / scale;
        let basis = Vector3::new(u * u, u, 1.0);
        normal += basis * basis.transpose();
        rhs += basis * p.z;
    }
    let eigen = normal.symmetric_eigenvalues();
    if eigen.min() <= 1e-9 * eigen.max() {
        return None;
    }
    let k = normal.cholesky()?.solve(&rhs);
    Some(Quadratic { a: k.x / (scale * scale), b: k.y / scale, c: k.z })
}

/// The angle, radians within (-pi/2, pi/2], from the object frame's x to the
/// principal axis of the points' (x, z) scatter (the chord of a bent object);
/// 0 with fewer than [`MIN_FIT_POINTS`] points or a scatter without a
/// principal direction.
pub fn chord_angle(points_in_object: &[Point3<f64>]) -> f64 {
    if points_in_object.len() < MIN_FIT_POINTS {
        return 0.0;
    }
    let n = points_in_object.len() as f64;
    let (mx, mz) = points_in_object.iter().fold((0.0, 0.0), |(x, z), p| (x + p.x / n, z + p.z / n));
    let (mut sxx, mut szz, mut sxz) = (0.0, 0.0, 0.0);
    for p in points_in_object {
        let (dx, dz) = (p.x - mx, p.z - mz);
        sxx += dx * dx;
        szz += dz * dz;
        sxz += dx * dz;
    }
    if sxz.abs() <= 1e-12 * (sxx + szz) {
        // Already along an axis: x when x holds the larger spread.
        return if szz > sxx { std::f64::consts::FRAC_PI_2 } else { 0.0 };
    }
    0.5 * (2.0 * sxz).atan2(sxx - szz)
}

/// The object frame turned by `angle` about y: x along the chord, z across it.
fn chord_frame(angle: f64) -> nalgebra::Rotation3<f64> {
    nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), -angle)
}

/// Candidate grasps in the object frame (Alg. 6).
pub fn generate(input: &GeneratorInput<'_>) -> Vec<Grasp> {
    let h = input.frame.half_extents;
    // The points in the chord's frame (x along the chord), where the parabola is fitted.
    let object_from_chord = chord_frame(chord_angle(input.points_in_object));
    let chord_from_object = object_from_chord.inverse();
    let points_in_chord: Vec<Point3<f64>> = input.points_in_object.iter().map(|p| chord_from_object * p).collect();
    let mean = fit_quadratic(&points_in_chord).unwrap_or(Quadratic { a: 0.0, b: 0.0, c: 0.0 });
    let up_in_chord = chord_from_object * -input.gravity_in_object.into_inner();
    let curve = fit_ridge(&points_in_chord, &up_in_chord, &mean).unwrap_or(mean);
    let (x_lo, x_hi) = if points_in_chord.len() >= MIN_FIT_POINTS {
        value_range(points_in_chord.iter().map(|p| p.x))
    } else {
        (-h.x, h.x)
    };
    let mut edges = [2.0 * h.x, 2.0 * h.y, 2.0 * h.z];
    edges.sort_by(f64::total_cmp);
    let width = edges[1];
    let depth = (2.0 / 3.0 * 2.0 * h.y).min(input.max_depth_m);
    let per_curve = (input.density.candidates_per_object / 2).max(1);
    let mut grasps = Vec::with_capacity(2 * per_curve);
    for face in [-1.0, 1.0] {
        let approach = Vector3::new(0.0, -face, 0.0);
        for x in bin_centres(x_lo, x_hi, per_curve) {
            let on_curve = object_from_chord * Point3::new(x, face * h.y, curve.value(x));
            let p = Point3::new(on_curve.x.clamp(-h.x, h.x), on_curve.y, on_curve.z.clamp(-h.z, h.z));
            let closing_in_chord = Vector3::new(-curve.slope(x), 0.0, 1.0);
            let closing = object_from_chord * closing_in_chord;
            let width = local_width(&points_in_chord, x, &closing_in_chord).map_or(width, |w| w.min(width));
            if let Some(g) = Grasp::from_axes(&approach, &closing, p, width, depth) {
                grasps.push(g);
            }
        }
    }
    grasps
}

/// The slices of points along the chord a ridge point is fitted in, metres.
pub const RIDGE_SLICE_M: f64 = 0.015;
/// A slice's ridge is fitted to its points within this fraction of the
/// object's thickness under the slice's top.
pub const RIDGE_CAP_FRACTION: f64 = 0.25;
/// Fewest points in a slice's cap for a ridge point.
pub const MIN_RIDGE_SLICE_POINTS: usize = 8;
/// Fewest ridge points for the ridge's curve **(decision)**: one more than a
/// quadratic needs. A banana half hidden behind a neighbour shows 4-5
/// slices with a ridge, and the curve through all its points then took
/// the seen arm's chord: 13-20 degrees off the true normal where the ridge
/// points' curve was within 7 (6033, 6043 and 6472 of the occluded trials,
/// checked against the true centreline).
pub const MIN_RIDGE_SLICES: usize = 4;
/// The thickness axis must be within this cosine of the vertical for a ridge.
pub const RIDGE_VERTICAL_COS: f64 = 0.9;

/// Most slices missing between two ridge points of one run of them.
pub const MAX_RIDGE_GAP_SLICES: usize = 1;

/// The object's curve from its ridge **(decision, beyond Alg. 6)**: the
/// quadratic through the highest line along the fruit's top, or `None` where
/// the fruit does not lie flat (its thickness axis y not vertical) or too few
/// slices give a ridge point.
///
/// The least-squares curve through all the points is biased towards the
/// camera: one view sees the far side of the fruit only down to its
/// silhouette, and how much of it it sees changes as the fruit bends, so at
/// the bend the curve's normal is off by 4-11 degrees, where a flat pad
/// holds a banana only within 6-9 degrees of it. A fruit lying on the table
/// has its highest line over its centreline whatever the camera sees of its
/// sides, and the camera sees it from above. In each slice across the chord
/// ([`RIDGE_SLICE_M`]) the points within [`RIDGE_CAP_FRACTION`] of the
/// thickness under the top, straightened along `prior`'s slope, get a
/// parabola in height across the fruit; its vertex is the ridge point.
///
/// The curve goes through the longest run of ridge points with at most
/// [`MAX_RIDGE_GAP_SLICES`] slices missing between neighbours **(decision)**:
/// a slice cut by a neighbour's shadow can give a vertex off the fruit's
/// top, and a lone one 75 mm from the other four bent their curve until its
/// grasps closed up to 50 degrees off a contact normal (3053 of the grasp
/// trials, held with the curve through all the points).
pub fn fit_ridge(points_in_chord: &[Point3<f64>], up: &Vector3<f64>, prior: &Quadratic) -> Option<Quadratic> {
    let up = up.try_normalize(1e-12)?;
    if up.y.abs() < RIDGE_VERTICAL_COS || points_in_chord.len() < MIN_FIT_POINTS {
        return None;
    }
    let height = |p: &Point3<f64>| p.y * up.y.signum();
    let (lo_h, hi_h) = value_range(points_in_chord.iter().map(height));
    let cap_depth = RIDGE_CAP_FRACTION * (hi_h - lo_h);
    let (x_lo, x_hi) = value_range(points_in_chord.iter().map(|p| p.x));
    let slices = ((x_hi - x_lo) / RIDGE_SLICE_M).floor().max(1.0) as usize;
    // (slice index, ridge point)
    let mut ridge: Vec<(usize, Point3<f64>)> = Vec::with_capacity(slices);
    for (index, centre) in bin_centres(x_lo, x_hi, slices).enumerate() {
        let slope = prior.slope(centre);
        let slice: Vec<(f64, f64)> = points_in_chord
            .iter()
            .filter(|p| (p.x - centre).abs() <= RIDGE_SLICE_M / 2.0)
            .map(|p| (p.z - slope * (p.x - centre), height(p)))
            .collect();
        let Some(top) = slice.iter().map(|(_, h)| *h).reduce(f64::max) else { continue };
        let cap: Vec<(f64, f64)> = slice.into_iter().filter(|(_, h)| *h >= top - cap_depth).collect();
        if cap.len() < MIN_RIDGE_SLICE_POINTS {
            continue;
        }
        if let Some(vertex) = symmetric_vertex(&cap) {
            ridge.push((index, Point3::new(centre, 0.0, vertex)));
        }
    }
    let run = longest_run(&ridge, |(before, _), (after, _)| after - before <= MAX_RIDGE_GAP_SLICES + 1);
    let run: Vec<Point3<f64>> = run.iter().map(|(_, p)| *p).collect();
    fit_quadratic_through(&run, MIN_RIDGE_SLICES)
}

/// Refits of [`symmetric_vertex`]'s window.
pub const VERTEX_REFITS: usize = 3;

/// The vertex of a cap's profile (points (across, height)): the highest point
/// of a parabola through them, refitted [`VERTEX_REFITS`] times to the points
/// within the widest window about the last vertex that the points fill on
/// both sides. A cap seen further down one side than the other would pull a
/// single fit's vertex that way (a section is no parabola); a window
/// symmetric about the vertex does not, for any symmetric section. `None`
/// where the profile is not curved down or its vertex leaves the points.
pub fn symmetric_vertex(cap: &[(f64, f64)]) -> Option<f64> {
    let fit = |window: &[(f64, f64)]| -> Option<f64> {
        let across: Vec<Point3<f64>> = window.iter().map(|(z, h)| Point3::new(*z, 0.0, *h)).collect();
        let profile = fit_quadratic(&across)?;
        (profile.a < 0.0).then(|| -profile.b / (2.0 * profile.a))
    };
    let (z_lo, z_hi) = value_range(cap.iter().map(|(z, _)| *z));
    let mut vertex = fit(cap)?;
    for _ in 0..VERTEX_REFITS {
        if !(vertex > z_lo && vertex < z_hi) {
            return None;
        }
        let half = (vertex - z_lo).min(z_hi - vertex);
        let window: Vec<(f64, f64)> = cap.iter().copied().filter(|(z, _)| (z - vertex).abs() <= half).collect();
        if window.len() < MIN_RIDGE_SLICE_POINTS {
            return None;
        }
        vertex = fit(&window)?;
    }
    (vertex > z_lo && vertex < z_hi).then_some(vertex)
}

/// Half the slice of points around a grasp that its width is measured on, metres.
pub const WIDTH_SLICE_HALF_M: f64 = 0.01;
/// Fewest points in the slice for a measured width.
pub const MIN_WIDTH_POINTS: usize = 5;
/// Added to a measured width for the points the camera does not see, metres.
pub const WIDTH_MARGIN_M: f64 = 0.004;

/// The object's width across `closing` (in the x-z plane) at `x`, from the
/// points within [`WIDTH_SLICE_HALF_M`] of it along x, plus
/// [`WIDTH_MARGIN_M`] **(decision, beyond Alg. 6's median edge)**: a curved
/// object's box includes its bend, so the median edge can exceed the stroke
/// although the fruit itself is 3-4 cm thick. `None` with too few points.
pub fn local_width(points_in_object: &[Point3<f64>], x: f64, closing: &Vector3<f64>) -> Option<f64> {
    let y = Vector3::new(closing.x, 0.0, closing.z).try_normalize(1e-12)?;
    let (mut lo, mut hi, mut n) = (f64::INFINITY, f64::NEG_INFINITY, 0);
    for p in points_in_object.iter().filter(|p| (p.x - x).abs() <= WIDTH_SLICE_HALF_M) {
        let s = p.x * y.x + p.z * y.z;
        lo = lo.min(s);
        hi = hi.max(s);
        n += 1;
    }
    (n >= MIN_WIDTH_POINTS).then_some(hi - lo + WIDTH_MARGIN_M)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::test_inputs::{frame_at_origin, plain_input};
    use crate::shape_family::ShapeFamily;

    /// A banana: the curve z = 4 x^2 - 0.02 for x in [-0.09, 0.09], 3 cm thick.
    fn banana_points() -> Vec<Point3<f64>> {
        let mut points = Vec::new();
        for i in 0..60 {
            let x = -0.09 + 0.18 * i as f64 / 59.0;
            for (dy, dz) in [(-0.012, 0.0), (0.012, 0.0), (0.0, -0.012), (0.0, 0.012)] {
                points.push(Point3::new(x, dy, 4.0 * x * x - 0.02 + dz));
            }
        }
        points
    }

    #[test]
    fn curved_grasps_follow_the_fitted_curve_and_close_along_its_normal() {
        let points = banana_points();
        let q = fit_quadratic(&points).expect("enough points");
        assert!((q.a - 4.0).abs() < 1e-9 && q.b.abs() < 1e-9 && (q.c + 0.02).abs() < 1e-9);
        let f = frame_at_origin(ShapeFamily::Curved, Vector3::new(0.1, 0.015, 0.025));
        let input = GeneratorInput { points_in_object: &points, ..plain_input(&f, 400) };
        let grasps = generate(&input);
        assert_eq!(grasps.len(), 400);
        for g in &grasps {
            let m = g.rotation.matrix();
            assert!((m.transpose() * m - nalgebra::Matrix3::identity()).abs().max() < 1e-12);
            assert!((m.determinant() - 1.0).abs() < 1e-12);
            assert!((g.approach().y.abs() - 1.0).abs() < 1e-12);
            let x = g.translation.x;
            let z = (4.0 * x * x - 0.02).clamp(-0.025, 0.025);
            assert!((g.translation.z - z).abs() < 1e-9);
            // Y is perpendicular to the curve's tangent (1, 0, f'(x)).
            assert!(g.closing().dot(&Vector3::new(1.0, 0.0, 8.0 * x)).abs() < 1e-9);
            // Measured on the points: 2.4 cm across the tube (+-1.2 cm about the
            // curve along z, at most that across the slanted normal) plus the
            // 4 mm margin, never more than the 5 cm median edge.
            assert!(g.width <= 0.05 + 1e-12 && g.width > 0.02, "{}", g.width);
            assert!((g.depth - 0.02).abs() < 1e-12);
        }
        assert!(fit_quadratic(&points[..3]).is_none());
        // At the vertex the normal is z: the slice's points span z in
        // [-0.032, -0.008] (the curve at x = 0 is -0.02, +-1.2 cm), width 2.4 cm + 4 mm.
        let w = local_width(&points, 0.0, &Vector3::z()).expect("points");
        assert!((w - 0.028).abs() < 0.001, "{w}");
        assert!(local_width(&points, 0.5, &Vector3::z()).is_none());
    }

    #[test]
    fn a_box_turned_in_the_curve_plane_still_gives_grasps_across_the_bent_fruit() {
        // The banana of the test above seen in a box turned by 25 degrees about y.
        let turn = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), 25f64.to_radians());
        let points: Vec<Point3<f64>> = banana_points().iter().map(|p| turn * p).collect();
        assert!((chord_angle(&points) - (-25f64).to_radians()).abs() < 1e-9, "{}", chord_angle(&points).to_degrees());
        let f = frame_at_origin(ShapeFamily::Curved, Vector3::new(0.1, 0.015, 0.06));
        let input = GeneratorInput { points_in_object: &points, ..plain_input(&f, 100) };
        let grasps = generate(&input);
        assert_eq!(grasps.len(), 100);
        for g in &grasps {
            // Back in the fruit's own frame: on its curve, closing along its normal, about 3 cm wide.
            let (t, y) = (turn.inverse() * g.translation, turn.inverse() * g.closing());
            assert!((t.z - (4.0 * t.x * t.x - 0.02)).abs() < 1e-9, "{t}");
            assert!(y.dot(&Vector3::new(1.0, 0.0, 8.0 * t.x)).abs() < 1e-9);
            assert!(g.width < 0.04, "{}", g.width);
        }
    }

    /// The centreline of [`seen_banana`]: z = 4.5 x^2 - 0.02.
    const BANANA_CENTRELINE: Quadratic = Quadratic { a: 4.5, b: 0.0, c: -0.02 };

    /// Cameras above and to one side of [`seen_banana`].
    const BANANA_EYES: [[f64; 3]; 5] = [[0.3, 0.5, -0.4], [-0.2, 0.4, 0.5], [0.0, 0.6, -0.3], [0.5, 0.4, 0.0], [0.4, 0.3, 0.3]];

    /// What a camera above and to one side sees of a banana lying flat (y up):
    /// its centreline [`BANANA_CENTRELINE`] for x in [-0.09, 0.09], its section an
    /// ellipse 1.45 cm across and 1.9 cm up, the camera at `eye`.
    fn seen_banana(eye: Point3<f64>) -> Vec<Point3<f64>> {
        let (across, up) = (0.0145, 0.019);
        let mut points = Vec::new();
        for i in 0..=180 {
            let x = -0.09 + 0.001 * f64::from(i);
            let centre = Point3::new(x, 0.0, BANANA_CENTRELINE.value(x));
            let sideways = Vector3::new(-BANANA_CENTRELINE.slope(x), 0.0, 1.0).normalize();
            for k in 0..120 {
                let angle = std::f64::consts::TAU * f64::from(k) / 120.0;
                let p = centre + sideways * (across * angle.cos()) + Vector3::y() * (up * angle.sin());
                let normal = sideways * (angle.cos() / across) + Vector3::y() * (angle.sin() / up);
                if normal.dot(&(eye - p)) > 0.0 {
                    points.push(p);
                }
            }
        }
        points
    }

    /// The angle between the normals of `q` and `truth` at `x`, degrees.
    fn normal_error_deg(q: &Quadratic, truth: &Quadratic, x: f64) -> f64 {
        (q.slope(x).atan() - truth.slope(x).atan()).abs().to_degrees()
    }

    /// The mean curve of `points` seen from `eye`, after checking that their
    /// ridge follows the banana's arm from x = -0.08 to -0.03 to within 3
    /// degrees of its normal.
    fn mean_after_the_ridge_follows_the_arm(points: &[Point3<f64>], eye: &Point3<f64>) -> Quadratic {
        let mean = fit_quadratic(points).expect("points");
        let ridge = fit_ridge(points, &Vector3::y(), &mean).expect("a ridge from the arm");
        for x in [-0.08, -0.055, -0.03] {
            assert!(normal_error_deg(&ridge, &BANANA_CENTRELINE, x) < 3.0, "eye {eye}, x {x}: {ridge:?}");
        }
        mean
    }

    #[test]
    fn the_ridge_of_a_half_seen_banana_gives_its_centreline_where_the_points_mean_does_not() {
        let truth = BANANA_CENTRELINE;
        let up = Vector3::y();
        for eye in BANANA_EYES.map(Point3::from) {
            let points = seen_banana(eye);
            let mean = fit_quadratic(&points).expect("points");
            let ridge = fit_ridge(&points, &up, &mean).expect("a ridge");
            for x in [-0.04, 0.0, 0.04] {
                assert!(normal_error_deg(&ridge, &truth, x) < 1.0, "eye {eye}, x {x}: {ridge:?}");
                assert!((ridge.value(x) - truth.value(x)).abs() < 1e-3, "eye {eye}, x {x}: {ridge:?}");
            }
            // The mean of the seen points is pulled towards the camera, and by
            // how much changes along the bend: its normal turns by more than
            // 2.5 degrees or it sits more than 5 mm off at the bend.
            let worst_mean_deg = [-0.04, 0.0, 0.04].map(|x| normal_error_deg(&mean, &truth, x)).into_iter().fold(0.0, f64::max);
            assert!(worst_mean_deg > 2.5 || (mean.value(0.0) - truth.value(0.0)).abs() > 0.005, "eye {eye}: {mean:?}");
            // Not lying flat (y horizontal): no ridge; nor from a handful of points.
            assert!(fit_ridge(&points, &Vector3::x(), &mean).is_none());
            assert!(fit_ridge(&points[..40], &up, &mean).is_none());
        }
    }

    #[test]
    fn the_ridge_of_a_banana_seen_along_one_arm_still_gives_its_curve() {
        // A neighbour hides all but the arm from x = -0.09 to -0.025: 65 mm, four slices with a ridge point.
        for eye in BANANA_EYES[..4].iter().copied().map(Point3::from) {
            let points: Vec<Point3<f64>> = seen_banana(eye).into_iter().filter(|p| p.x <= -0.025).collect();
            let mean = mean_after_the_ridge_follows_the_arm(&points, &eye);
            // The curve through all the seen points takes the arm's chord: 10-15 degrees off the normal at its ends.
            let worst_mean_deg = [-0.08, -0.03].map(|x| normal_error_deg(&mean, &BANANA_CENTRELINE, x)).into_iter().fold(0.0, f64::max);
            assert!(worst_mean_deg > 8.0, "eye {eye}: {mean:?}");
        }
    }

    #[test]
    fn a_lone_slice_far_from_the_ridge_does_not_bend_it() {
        // One arm seen (x <= -0.025) and, through a gap, a patch 2 cm off the
        // fruit (a neighbour's top) at x in [0.05, 0.065]: five slices apart.
        for eye in BANANA_EYES[..4].iter().copied().map(Point3::from) {
            let seen = seen_banana(eye);
            let arm = seen.iter().copied().filter(|p| p.x <= -0.025);
            let patch = seen.iter().filter(|p| (0.05..=0.065).contains(&p.x)).map(|p| p + Vector3::new(0.0, 0.0, 0.02));
            let points: Vec<Point3<f64>> = arm.chain(patch).collect();
            mean_after_the_ridge_follows_the_arm(&points, &eye);
        }
    }

    #[test]
    fn the_longest_run_allows_one_missing_slice_between_neighbours() {
        let at = |indices: &[usize]| indices.iter().map(|&i| (i, ())).collect::<Vec<_>>();
        let run = |indices: &[usize]| longest_run(&at(indices), |(a, _), (b, _)| b - a <= 2).iter().map(|(i, _)| *i).collect::<Vec<_>>();
        assert_eq!(run(&[0, 5, 6, 8, 9]), vec![5, 6, 8, 9]);
        assert_eq!(run(&[0, 1, 2, 6, 7]), vec![0, 1, 2]);
        assert_eq!(run(&[3]), vec![3]);
        assert!(run(&[]).is_empty());
        // Ties keep the first.
        assert_eq!(run(&[0, 1, 5, 6]), vec![0, 1]);
    }

    #[test]
    fn the_chord_of_points_along_an_axis_is_that_axis() {
        let along_x: Vec<Point3<f64>> = (0..10).map(|i| Point3::new(f64::from(i) * 0.01, 0.0, 0.0)).collect();
        assert_eq!(chord_angle(&along_x), 0.0);
        let along_z: Vec<Point3<f64>> = along_x.iter().map(|p| Point3::new(0.0, 0.0, p.x)).collect();
        assert_eq!(chord_angle(&along_z), std::f64::consts::FRAC_PI_2);
        assert_eq!(chord_angle(&along_x[..3]), 0.0);
    }
}
