//! Grasps for ring objects (thesis appendix A, Alg. 9): tape.
//!
//! Priors: the grasp points lie on the ring's circles; the approach is
//! perpendicular to the ring's plane; the closing direction is perpendicular
//! to the side surface; width and depth follow the box.
//!
//! In the aligned frame y is the ring's axis (its shortest edge,
//! [`super::frame_alignment`]). On both rim circles (y = ±h_y) of radius
//! R = min(x, z edges)/2: X along the axis into the ring, Y radial towards
//! the axis, w = 0.5 min(edges), d = 0.5 y edge (capped at the gripper's
//! maximum depth). A ring lying flat is grasped from above through its top
//! rim (the bottom rim's upward approaches fall to filter 6.1); one standing
//! on edge from either side.
//!
//! Sampling: half of `candidates_per_object` evenly around each rim.

use super::{GeneratorInput, Grasp, family_container::rim_grasps};

/// Candidate grasps in the object frame (Alg. 9).
pub fn generate(input: &GeneratorInput<'_>) -> Vec<Grasp> {
    let h = input.frame.half_extents;
    let per_rim = (input.density.candidates_per_object / 2).max(1);
    rim_grasps(input, &[-1.0, 1.0], per_rim, h.x.min(h.y).min(h.z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::test_inputs::{frame_at_origin, plain_input};
    use crate::shape_family::ShapeFamily;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn ring_grasps_come_in_along_the_axis_on_both_rims() {
        let f = frame_at_origin(ShapeFamily::Ring, Vector3::new(0.05, 0.025, 0.05));
        let grasps = generate(&plain_input(&f, 400));
        assert_eq!(grasps.len(), 400);
        let top = grasps.iter().filter(|g| g.translation.y < 0.0).count();
        assert_eq!(top, 200);
        for g in &grasps {
            let m = g.rotation.matrix();
            assert!((m.transpose() * m - Matrix3::identity()).abs().max() < 1e-12);
            assert!((m.determinant() - 1.0).abs() < 1e-12);
            // X points from the rim's face into the ring, along the axis.
            assert!((g.approach().y + g.translation.y.signum()).abs() < 1e-12);
            assert!(g.closing().y.abs() < 1e-12);
            assert!((g.width - 0.025).abs() < 1e-12 && (g.depth - crate::grasp::family_container::RIM_DEPTH_M).abs() < 1e-12);
        }
    }
}
