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
//! farthest from the camera first ([`far_side_first`]). A container narrow
//! enough for the open gripper to span, with nothing seen on its side and no
//! handle (a cup, not a mug), gets half of the budget around its body
//! instead ([`body_grasps`], a decision beyond Alg. 7); Eq. 6.5 scores them
//! above the rim pinches, their contact point being nearer the centre.

use nalgebra::{Point3, Vector3};

use super::family_cylinder::side_poses;
use super::{GeneratorInput, Grasp, PALM_CLEARANCE_M, bin_centres, round_side_depth, turn_angles};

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

/// Room beyond a container's diameter that the fingers need for
/// [`body_grasps`], metres: the collision check's default opening margin
/// ([`super::CollisionConfig::opening_margin_m`]).
pub const BODY_OPENING_MARGIN_M: f64 = 0.01;

/// A container whose seen points reach this far out past its body's radius
/// has something on its side (a mug's handle), metres: it gets no
/// [`body_grasps`], whose fingers would close on it.
pub const BODY_PROTRUSION_M: f64 = 0.008;

/// Classes of container with a handle, seen or not **(decision)**: they get no
/// [`body_grasps`]. A mug's handle hidden behind its body leaves no seen
/// point past it ([`BODY_PROTRUSION_M`]), and body grasps on three mugs
/// narrow enough for them closed a finger or the palm on it (seeds 8107,
/// 8254, 8466).
pub const HANDLED_CLASSES: [&str; 1] = ["mug"];

/// A container's points are taken this far out of its box, metres, for
/// [`BODY_PROTRUSION_M`]: its box holds the body alone
/// ([`super::box_refinement`]), a mug's handle reaches 25-35 mm past it.
pub const SIDE_SEARCH_MARGIN_M: f64 = 0.04;

/// Fewest points past [`BODY_PROTRUSION_M`] that stand for something on the
/// side rather than depth noise at the silhouette.
pub const MIN_PROTRUSION_POINTS: usize = 10;

/// Candidate grasps in the object frame (Alg. 7): rim pinches, and for a
/// container the open gripper spans with [`BODY_OPENING_MARGIN_M`] to spare,
/// not of [`HANDLED_CLASSES`] and with nothing seen on its side (a cup),
/// grasps around its body too (listed first), half of the budget each.
pub fn generate(input: &GeneratorInput<'_>) -> Vec<Grasp> {
    let h = input.frame.half_extents;
    let budget = input.density.candidates_per_object.max(1);
    let rim_width = h.x.min(h.y).min(h.z);
    let radius = h.x.min(h.z);
    let protruding = input.points_in_object.iter().filter(|p| p.x.hypot(p.z) > radius + BODY_PROTRUSION_M).count();
    let handled = HANDLED_CLASSES.contains(&input.class);
    if 2.0 * radius + BODY_OPENING_MARGIN_M > input.stroke_m || handled || protruding >= MIN_PROTRUSION_POINTS || budget < 2 {
        return rim_grasps(input, &[-1.0], budget, rim_width);
    }
    let mut grasps = body_grasps(input, radius, budget / 2);
    grasps.extend(rim_grasps(input, &[-1.0], budget - budget / 2, rim_width));
    grasps
}

/// **(decision, beyond Alg. 7)** About `n` grasps around a narrow container's
/// body: the cylinder's level side poses about its vertical axis (Alg. 3: X
/// to the axis, Y across it, w = 2R, without the tilted copies, whose palm
/// edge met the wall near the rim), and a tenth from above, the fingers
/// straddling the whole body with the palm [`super::PALM_CLEARANCE_M`] over
/// the rim. A rim pinch closes a flat pad on the concave inner wall, which
/// touches the pad at its edges: the pad sits flush only when the pinch is
/// centred on the axis to about a millimetre, and a cup's rim pinches
/// slipped where its box was that far off (seeds 4016, 4086). Around the
/// convex outer wall each pad touches at the point whose normal is the
/// pad's, wherever the centre lies.
pub fn body_grasps(input: &GeneratorInput<'_>, radius: f64, n: usize) -> Vec<Grasp> {
    let h = input.frame.half_extents;
    let from_above = (n / 10).max(1);
    let depth = round_side_depth(radius, input.max_depth_m);
    let mut grasps = side_poses(radius, -h.y, h.y, n.saturating_sub(from_above).max(1), depth);
    let over_rim_depth = (2.0 * h.y).min(input.max_depth_m - PALM_CLEARANCE_M).max(0.0);
    let rim_centre = Point3::new(0.0, -h.y, 0.0);
    for spin in bin_centres(0.0, std::f64::consts::PI, from_above) {
        let closing = Vector3::new(spin.cos(), 0.0, spin.sin());
        grasps.extend(Grasp::from_axes(&Vector3::y(), &closing, rim_centre, 2.0 * radius, over_rim_depth));
    }
    grasps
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
    use crate::grasp::test_inputs::{frame_at_origin, plain_input};
    use crate::shape_family::ShapeFamily;
    use nalgebra::Matrix3;

    #[test]
    fn container_grasps_straddle_the_rim_from_above() {
        let f = frame_at_origin(ShapeFamily::Container, Vector3::new(0.075, 0.03, 0.075));
        let grasps = generate(&plain_input(&f, 360));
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
    fn a_cup_the_open_gripper_spans_is_grasped_around_its_body_first_then_on_its_rim() {
        // A cup 70 mm across and 84 mm tall: 70 + BODY_OPENING_MARGIN_M fits the 85 mm stroke.
        let f = frame_at_origin(ShapeFamily::Container, Vector3::new(0.035, 0.042, 0.035));
        let input = GeneratorInput { class: "cup", ..plain_input(&f, 400) };
        let grasps = generate(&input);
        let (body, rim): (Vec<&Grasp>, Vec<&Grasp>) = grasps.iter().partition(|g| (g.width - 0.07).abs() < 1e-12);
        // 184 level side poses (8 heights of 23) and a tenth of 200 from above; the rim the other 200.
        assert_eq!((body.len(), rim.len()), (204, 200));
        assert!(grasps[..204].iter().all(|g| (g.width - 0.07).abs() < 1e-12), "the body's grasps come first");
        let (from_above, side): (Vec<&Grasp>, Vec<&Grasp>) = body.iter().partition(|g| (g.approach() - Vector3::y()).norm() < 1e-12);
        assert_eq!((from_above.len(), side.len()), (20, 184));
        for g in &body {
            let m = g.rotation.matrix();
            assert!((m.transpose() * m - Matrix3::identity()).abs().max() < 1e-12 && (m.determinant() - 1.0).abs() < 1e-12);
            // Closing level, across the vertical axis, through it.
            assert!(g.closing().y.abs() < 1e-12);
            let to_axis = Vector3::new(g.translation.x, 0.0, g.translation.z);
            assert!(to_axis.dot(&g.closing()).abs() < 1e-12, "closing through the axis");
        }
        for g in &from_above {
            // At the rim's centre; the palm 6 mm (PALM_CLEARANCE_M) over the rim, 34 mm over the fingertips.
            assert!((g.translation - Point3::new(0.0, -0.042, 0.0)).norm() < 1e-12);
            assert!((g.depth - 0.034).abs() < 1e-12);
        }
        for g in &side {
            // On the wall, approaching the axis level; the palm keeps its clearance (40 - 6 mm), so
            // the fingertips stop 1 mm short of the axis.
            let radial = Vector3::new(g.translation.x, 0.0, g.translation.z);
            assert!((radial.norm() - 0.035).abs() < 1e-12 && g.translation.y.abs() < 0.042);
            assert!((g.approach() + radial.normalize()).norm() < 1e-12);
            assert!((g.depth - 0.034).abs() < 1e-12);
        }
        for g in &rim {
            assert!((g.translation.y + 0.042).abs() < 1e-12 && (g.approach() - Vector3::y()).norm() < 1e-12);
        }

        // Seen points on the body keep its grasps; a handle's points 2 cm out of it take them away.
        let wall: Vec<Point3<f64>> = (0..360).map(|k| {
            let a = (k as f64).to_radians();
            Point3::new(0.035 * a.cos(), -0.04 + 0.0002 * k as f64, 0.035 * a.sin())
        }).collect();
        let seen_body = generate(&GeneratorInput { points_in_object: &wall, ..input });
        assert_eq!(seen_body.len(), 404);
        let handle: Vec<Point3<f64>> = wall.iter().copied().chain((0..MIN_PROTRUSION_POINTS).map(|k| Point3::new(0.055, -0.03 + 0.003 * k as f64, 0.0))).collect();
        let with_handle = generate(&GeneratorInput { points_in_object: &handle, ..input });
        assert_eq!(with_handle.len(), 400);
        assert!(with_handle.iter().all(|g| (g.width - 0.035).abs() < 1e-12), "rim pinches only");
        // A mug's handle may be out of sight: rim pinches only, whatever the points.
        let mug = generate(&GeneratorInput { class: "mug", points_in_object: &wall, ..input });
        assert_eq!(mug.len(), 400);
        assert!(mug.iter().all(|g| (g.width - 0.035).abs() < 1e-12));

        // A cup 80 mm across leaves too little room: rim pinches only, the whole budget.
        let wide = frame_at_origin(ShapeFamily::Container, Vector3::new(0.04, 0.05, 0.04));
        let rim_only = generate(&GeneratorInput { frame: &wide, ..input });
        assert_eq!(rim_only.len(), 400);
        assert!(rim_only.iter().all(|g| (g.width - 0.04).abs() < 1e-12 && (g.approach() - Vector3::y()).norm() < 1e-12));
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
        let f = frame_at_origin(ShapeFamily::Container, Vector3::new(0.04, 0.05, 0.04));
        let camera = Point3::new(0.0, -0.4, -0.6);
        let grasps = generate(&GeneratorInput { viewpoint_in_object: Some(camera), ..plain_input(&f, 72) });
        assert_eq!(grasps.len(), 72, "the same pinches, reordered");
        let away_from_camera = |g: &Grasp| g.translation.z / 0.04;
        assert!(away_from_camera(&grasps[0]) > 0.99, "first pinch at {:?}", grasps[0].translation);
        assert!(away_from_camera(&grasps[71]) < -0.99, "last pinch at {:?}", grasps[71].translation);
    }
}
