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
//! Sampling: half of `candidates_per_object` along each face's curve, at bin
//! centres over the box's x range.

use nalgebra::{Matrix3, Point3, Vector3};

use super::{GeneratorInput, Grasp, bin_centres};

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
    if points_in_object.len() < MIN_FIT_POINTS {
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

/// Candidate grasps in the object frame (Alg. 6).
pub fn generate(input: &GeneratorInput<'_>) -> Vec<Grasp> {
    let h = input.frame.half_extents;
    let curve = fit_quadratic(input.points_in_object).unwrap_or(Quadratic { a: 0.0, b: 0.0, c: 0.0 });
    let mut edges = [2.0 * h.x, 2.0 * h.y, 2.0 * h.z];
    edges.sort_by(f64::total_cmp);
    let width = edges[1];
    let depth = (2.0 / 3.0 * 2.0 * h.y).min(input.max_depth_m);
    let per_curve = (input.density.candidates_per_object / 2).max(1);
    let mut grasps = Vec::with_capacity(2 * per_curve);
    for face in [-1.0, 1.0] {
        let approach = Vector3::new(0.0, -face, 0.0);
        for x in bin_centres(-h.x, h.x, per_curve) {
            let p = Point3::new(x, face * h.y, curve.value(x).clamp(-h.z, h.z));
            let closing = Vector3::new(-curve.slope(x), 0.0, 1.0);
            let width = local_width(input.points_in_object, x, &closing).map_or(width, |w| w.min(width));
            if let Some(g) = Grasp::from_axes(&approach, &closing, p, width, depth) {
                grasps.push(g);
            }
        }
    }
    grasps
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
    use crate::grasp::{ObjectFrame, SamplingDensity};
    use crate::shape_family::ShapeFamily;
    use nalgebra::Isometry3;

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
        let f = ObjectFrame {
            family: ShapeFamily::Curved,
            scene_from_object: Isometry3::identity(),
            half_extents: Vector3::new(0.1, 0.015, 0.025),
        };
        let input = GeneratorInput {
            frame: &f,
            points_in_object: &points,
            gravity_in_object: Vector3::y_axis(),
            max_depth_m: 0.04,
            density: SamplingDensity { candidates_per_object: 400, seed: 0 },
        };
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
}
