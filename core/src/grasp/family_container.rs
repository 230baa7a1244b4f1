//! Grasps for containers (thesis appendix A, Alg. 7): bowl, mug, cup.
//!
//! Priors: the grasp points lie on the rim; the approach is perpendicular to
//! the rim's plane; the closing direction is perpendicular to the wall; width
//! and depth follow the box.
//!
//! In the aligned frame y is vertical and points down, so the rim is the top
//! face y = -h_y ([`super::frame_alignment`]: containers stand upright). On
//! the rim circle of radius R = min(x, z edges)/2: X = +y (down into the
//! wall), Y radial towards the axis, w = 0.5 min(edges) (the fingers straddle
//! the wall, one inside, one outside), d = 0.5 y edge (capped at the
//! gripper's maximum depth and at [`RIM_DEPTH_M`] below the rim, a decision
//! beyond the thesis: flared walls lean away lower down).
//!
//! Sampling: `candidates_per_object` points evenly around the rim, the side
//! farthest from the camera first ([`far_side_first`]).

use nalgebra::{Point3, Vector3};

use super::{GeneratorInput, Grasp, turn_angles};

/// Deepest the fingers reach below a rim, metres **(decision, beyond Alg. 7's
/// d = 0.5 y edge)**: bowls and cups flare, so a few centimetres below the rim
/// the wall already leans 20 degrees and a parallel pinch there slips; close
/// under the rim the wall stands nearly vertical.
pub const RIM_DEPTH_M: f64 = 0.008;

/// The rim's angles (about the aligned y axis, from x towards z) ordered
/// from the side of the rim farthest from the camera at `viewpoint` (object
/// frame) round to the nearest **(decision, beyond Alg. 7)**. Every pinch of
/// a rim scores the same (Eq. 6.5 is symmetric about the axis), so the first
/// one the filters keep is the one tried; taken in turn from an arbitrary
/// start, a pinch slipped where the inner pad met the curved inner wall at
/// its corner, which a rim centre a millimetre or two off across the pinch
/// does. Far side first, the grasp trials asking for a cup, mug, bowl or tape
/// on seeds 3000-3499, 7000-7499 and 8000-8499 slipped 2 times in 264, where
/// they slipped 10 times before; the near side first did as well on seeds
/// 7000-7499 but held 57 of 92 half-hidden targets on seeds 4000-4099
/// against the far side's 59. Without a viewpoint the angles keep their order.
pub fn far_side_first(mut angles: Vec<f64>, viewpoint: Option<&Point3<f64>>) -> Vec<f64> {
    if let Some(eye) = viewpoint {
        let towards_eye = eye.z.atan2(eye.x);
        angles.sort_by(|a, b| (a - towards_eye).cos().total_cmp(&(b - towards_eye).cos()));
    }
    angles
}

/// Candidate grasps in the object frame (Alg. 7).
pub fn generate(input: &GeneratorInput<'_>) -> Vec<Grasp> {
    let h = input.frame.half_extents;
    rim_grasps(input, &[-1.0], input.density.candidates_per_object.max(1), h.x.min(h.y).min(h.z))
}

/// Grasps on the rim circles at `faces` (−1: y = −h_y, +1: y = +h_y), X along
/// the axis into the object, Y radial inwards, `per_rim` per circle, width
/// `width` (shared with the ring generator, Alg. 9).
pub(crate) fn rim_grasps(input: &GeneratorInput<'_>, faces: &[f64], per_rim: usize, width: f64) -> Vec<Grasp> {
    let h = input.frame.half_extents;
    let radius = h.x.min(h.z);
    let depth = h.y.min(input.max_depth_m).min(RIM_DEPTH_M);
    let angles = far_side_first(turn_angles(per_rim).collect(), input.viewpoint_in_object.as_ref());
    let mut grasps = Vec::with_capacity(faces.len() * per_rim);
    for face in faces {
        let approach = Vector3::new(0.0, -face, 0.0);
        for &theta in &angles {
            let radial = Vector3::new(theta.cos(), 0.0, theta.sin());
            let p = Point3::new(radius * radial.x, face * h.y, radius * radial.z);
            if let Some(g) = Grasp::from_axes(&approach, &-radial, p, width, depth) {
                grasps.push(g);
            }
        }
    }
    grasps
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::{ObjectFrame, SamplingDensity};
    use crate::shape_family::ShapeFamily;
    use nalgebra::{Isometry3, Matrix3};

    #[test]
    fn container_grasps_straddle_the_rim_from_above() {
        let f = ObjectFrame {
            family: ShapeFamily::Container,
            scene_from_object: Isometry3::identity(),
            half_extents: Vector3::new(0.075, 0.03, 0.075),
        };
        let input = GeneratorInput {
            frame: &f,
            points_in_object: &[],
            gravity_in_object: Vector3::y_axis(),
            viewpoint_in_object: None,
            max_depth_m: 0.04,
            density: SamplingDensity { candidates_per_object: 360, seed: 0 },
        };
        let grasps = generate(&input);
        assert_eq!(grasps.len(), 360);
        for g in &grasps {
            let m = g.rotation.matrix();
            assert!((m.transpose() * m - Matrix3::identity()).abs().max() < 1e-12);
            assert!((m.determinant() - 1.0).abs() < 1e-12);
            // Top face, on the rim circle, approaching along gravity.
            assert!((g.translation.y + 0.03).abs() < 1e-12);
            assert!(((g.translation.x.powi(2) + g.translation.z.powi(2)).sqrt() - 0.075).abs() < 1e-12);
            assert!((g.approach() - Vector3::y()).norm() < 1e-12);
            // Closing points at the axis.
            let inward = -Vector3::new(g.translation.x, 0.0, g.translation.z).normalize();
            assert!((g.closing() - inward).norm() < 1e-12);
            // Half the 6 cm height would be 3 cm; the fingers stop RIM_DEPTH_M under the rim.
            assert!((g.width - 0.03).abs() < 1e-12 && (g.depth - RIM_DEPTH_M).abs() < 1e-12);
        }
    }

    #[test]
    fn the_rims_far_side_comes_first_and_the_near_side_last() {
        use std::f64::consts::{FRAC_PI_2, PI};
        let quarters = vec![0.0, FRAC_PI_2, PI, 3.0 * FRAC_PI_2];
        // The camera out along +x: the far side is at pi, the near side at 0, the two across between.
        let eye = Point3::new(0.5, -0.3, 0.0);
        let ordered = far_side_first(quarters.clone(), Some(&eye));
        assert_eq!(ordered[0], PI);
        assert_eq!(ordered[3], 0.0);
        assert_eq!(far_side_first(quarters.clone(), None), quarters, "no camera, no reordering");

        // The generator's first pinch is the one opposite the camera, its last the one facing it.
        let f = ObjectFrame {
            family: ShapeFamily::Container,
            scene_from_object: Isometry3::identity(),
            half_extents: Vector3::new(0.04, 0.05, 0.04),
        };
        let camera = Point3::new(0.0, -0.4, -0.6);
        let input = GeneratorInput {
            frame: &f,
            points_in_object: &[],
            gravity_in_object: Vector3::y_axis(),
            viewpoint_in_object: Some(camera),
            max_depth_m: 0.04,
            density: SamplingDensity { candidates_per_object: 72, seed: 0 },
        };
        let grasps = generate(&input);
        assert_eq!(grasps.len(), 72, "the same pinches, reordered");
        let away_from_camera = |g: &Grasp| g.translation.z / 0.04;
        assert!(away_from_camera(&grasps[0]) > 0.99, "first pinch at {:?}", grasps[0].translation);
        assert!(away_from_camera(&grasps[71]) < -0.99, "last pinch at {:?}", grasps[71].translation);
    }
}
