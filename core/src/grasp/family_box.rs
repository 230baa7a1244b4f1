//! Grasps for box-shaped objects (thesis 6.4.1, Alg. 1): boxes, power banks,
//! phones, books.
//!
//! Priors: the grasp point lies on a symmetry line of a face; the approach is
//! the face's inward normal; the closing direction is along an edge; width and
//! depth follow the edge lengths.
//!
//! Trajectories: the two symmetry lines of each of the six faces (12 lines).
//! On the face at ±h_k along axis k, the line along axis e (through the
//! face's centre) gives, for each point p: X = ∓e_k (from p to the box's
//! central axis parallel to e), Y = X x e_e, w = the box's edge along Y,
//! d = min(half edges, max gripper depth). Each pose gets a copy turned about
//! Y by a random angle in [-pi/4, pi/4].
//!
//! Sampling: `round(candidates_per_object / 24)` points per line (at least
//! one), evenly spaced at bin centres, so 24 poses per point step.

use nalgebra::{Point3, Vector3};

use super::{GeneratorInput, Grasp, bin_centres, random_tilt};

/// Candidate grasps in the object frame (Alg. 1).
pub fn generate(input: &GeneratorInput<'_>) -> Vec<Grasp> {
    let h = input.frame.half_extents;
    let per_line = (input.density.candidates_per_object as f64 / 24.0).round().max(1.0) as usize;
    // The palm keeps its clearance behind the face (a decision beyond Alg. 1).
    let depth = h.x.min(h.y).min(h.z).min(input.max_depth_m - super::PALM_CLEARANCE_M).max(0.0);
    let mut rng = input.rng();
    let mut grasps = Vec::with_capacity(24 * per_line);
    for face_axis in 0..3 {
        for side in [-1.0, 1.0] {
            let approach = -side * unit(face_axis);
            for line_axis in (0..3).filter(|a| *a != face_axis) {
                let across_axis = 3 - face_axis - line_axis;
                let closing = approach.cross(&unit(line_axis));
                let width = 2.0 * h[across_axis];
                for t in bin_centres(-h[line_axis], h[line_axis], per_line) {
                    let mut p = Point3::origin();
                    p[face_axis] = side * h[face_axis];
                    p[line_axis] = t;
                    if let Some(g) = Grasp::from_axes(&approach, &closing, p, width, depth) {
                        grasps.push(g);
                        grasps.push(g.tilted_about_closing(random_tilt(&mut rng)));
                    }
                }
            }
        }
    }
    grasps
}

fn unit(axis: usize) -> Vector3<f64> {
    let mut v = Vector3::zeros();
    v[axis] = 1.0;
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::test_inputs::plain_input;
    use crate::grasp::{ObjectFrame, SamplingDensity};
    use crate::shape_family::ShapeFamily;
    use nalgebra::{Isometry3, Matrix3};

    fn frame(size: Vector3<f64>) -> ObjectFrame {
        ObjectFrame { family: ShapeFamily::Box, scene_from_object: Isometry3::identity(), half_extents: size / 2.0 }
    }

    #[test]
    fn box_widths_equal_the_edge_across_the_closing_direction() {
        let f = frame(Vector3::new(0.06, 0.04, 0.12));
        let input = GeneratorInput { density: SamplingDensity { candidates_per_object: 240, seed: 1 }, ..plain_input(&f, 400) };
        let grasps = generate(&input);
        assert_eq!(grasps.len(), 240);
        assert_eq!(grasps, generate(&input), "the same seed gives the same grasps");
        let size = f.size();
        for g in &grasps {
            let m = g.rotation.matrix();
            assert!((m.transpose() * m - Matrix3::identity()).abs().max() < 1e-12);
            assert!((m.determinant() - 1.0).abs() < 1e-12);
            let y = g.closing();
            let axis = y.iamax();
            assert!((y[axis].abs() - 1.0).abs() < 1e-12, "closing along an edge");
            assert!((g.width - size[axis]).abs() < 1e-12);
            assert!((g.depth - 0.02).abs() < 1e-12);
            // T on the surface, on a face's symmetry line.
            let on_face = (0..3).filter(|i| (g.translation[*i].abs() - f.half_extents[*i]).abs() < 1e-12).count();
            assert_eq!(on_face, 1);
            let centred = (0..3).filter(|i| g.translation[*i].abs() < 1e-12).count();
            assert_eq!(centred, 1);
            // Approach tilted at most 45 degrees from the face's inward normal.
            let face = (0..3).find(|i| (g.translation[*i].abs() - f.half_extents[*i]).abs() < 1e-12).unwrap_or(0);
            let inward = -g.translation[face].signum() * unit(face);
            assert!(g.approach().dot(&inward) >= std::f64::consts::FRAC_PI_4.cos() - 1e-12);
        }
    }
}
