//! Which level faces of a partly hidden box an occluder hides, and the box
//! completed past them **(decision, beyond the thesis)**.
//!
//! A box-shaped object's footprint comes from its seen top, and where
//! something nearer hides part of the object the box that bounds the seen
//! points stops at the occluder: on the hidden side its face is where the
//! occluder's silhouette begins, and on the other sides where the object's
//! own does. The depth image tells them apart. Just outside a face that is
//! the object's own, at the height of its top edge, the camera sees past the
//! object (the table, something farther) or its own side wall below the
//! edge; just outside a face the occluder cut, it sees the occluder, nearer
//! than the edge ([`hidden_face_shares`]).
//!
//! Which side an occluder cut had been guessed from the seen sides' lengths
//! alone: a phone 143 mm long, seen 72 mm along its length and 75 mm
//! across, was lengthened across and grasped along its length (seed 6020 of
//! the occluded trials). Knowing the side, the box grows from the face that
//! is seen, which keeps that face where it is ([`completed_past_hidden_face`]).

use nalgebra::{Point3, Vector3};

use crate::frame::{CameraIntrinsics, DepthImage};
use crate::geometry::box_iou::intersection_volume;
use crate::occlusion::OCCLUDER_NEARER_M;
use crate::oriented_box::OrientedBox3;

use super::box_refinement::{axis_nearest, level_axes};

/// Points sampled along each level face's top edge.
pub const EDGE_SAMPLES: usize = 9;
/// How far out from a face the camera's view is read, metres: the depth
/// image at these points just outside the top edge, the first reading that
/// differs from the edge's depth by more than [`OCCLUDER_NEARER_M`] decides.
pub const LOOK_OUT_M: [f64; 4] = [0.003, 0.006, 0.009, 0.012];
/// A face is hidden where at least this share of its edge's samples sees
/// something nearer just outside it (or leaves the image): where the
/// occluder covers only part of the edge, the rest is seen and bounds the
/// box where the object ends.
pub const MIN_HIDDEN_SHARE: f64 = 0.75;

/// A level face of a box: the box axis it is across and which way it faces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxFace {
    /// The box axis (0, 1 or 2) the face is across.
    pub axis: usize,
    /// +1 for the face at +size / 2 along the axis, -1 for the other.
    pub sign: f64,
}

impl BoxFace {
    /// The face's outward normal in the frame `bbox` is expressed in.
    pub fn outward(&self, bbox: &OrientedBox3) -> Vector3<f64> {
        bbox.rotation.matrix().column(self.axis) * self.sign
    }

    /// The face of `bbox` whose outward normal is nearest `outward`.
    pub fn nearest(bbox: &OrientedBox3, outward: &Vector3<f64>) -> BoxFace {
        let (axis, along) = axis_nearest(bbox, outward);
        BoxFace { axis, sign: if along < 0.0 { -1.0 } else { 1.0 } }
    }

    /// Of the faces in `shares` (level faces of `bbox`), the one whose outward
    /// normal is nearest `direction`; none where no face of them is within 45
    /// degrees of it.
    fn facing(shares: &[(BoxFace, f64)], bbox: &OrientedBox3, direction: &Vector3<f64>) -> Option<BoxFace> {
        let along = |face: &BoxFace| face.outward(bbox).dot(direction) / direction.norm();
        shares.iter().map(|(face, _)| *face).filter(|face| along(face) > std::f64::consts::FRAC_1_SQRT_2).max_by(|a, b| along(a).total_cmp(&along(b)))
    }
}

/// Each level face of `bbox` (camera frame) with the share of the samples
/// along its top edge where the camera sees something nearer than the edge
/// just outside the face ([`LOOK_OUT_M`]), or where that lies outside the
/// image. None where no axis of the box is within 45 degrees of `gravity`
/// (it does not stand on a face), or `gravity` is zero.
pub fn hidden_face_shares(
    bbox: &OrientedBox3,
    depth: &DepthImage,
    intrinsics: &CameraIntrinsics,
    gravity: &Vector3<f64>,
) -> Option<Vec<(BoxFace, f64)>> {
    let g = gravity.try_normalize(1e-12)?;
    let axes = bbox.rotation.matrix();
    let level = level_axes(bbox, &g);
    let [a, b] = <[usize; 2]>::try_from(level.as_slice()).ok()?;
    let vertical = 3 - a - b;
    let up = -axes.column(vertical) * axes.column(vertical).dot(&g).signum();
    let top = bbox.center + up * bbox.size[vertical] / 2.0;
    let faces = level.iter().flat_map(|&axis| [1.0, -1.0].map(|sign| BoxFace { axis, sign }));
    Some(
        faces
            .map(|face| {
                let along = level.iter().copied().find(|i| *i != face.axis).unwrap_or(face.axis);
                let outward = face.outward(bbox);
                let edge_middle = top + outward * bbox.size[face.axis] / 2.0;
                let hidden = (0..EDGE_SAMPLES)
                    .filter(|k| {
                        // Samples over the edge's middle 80%, clear of the corners.
                        let t = -0.8 + 1.6 * *k as f64 / (EDGE_SAMPLES - 1) as f64;
                        let on_edge = edge_middle + axes.column(along) * t * bbox.size[along] / 2.0;
                        sees_nearer_outside(&on_edge, &outward, depth, intrinsics)
                    })
                    .count();
                (face, hidden as f64 / EDGE_SAMPLES as f64)
            })
            .collect(),
    )
}

/// Whether, looking just outside `on_edge` along `outward`, the first
/// reading that differs from the edge's depth by more than
/// [`OCCLUDER_NEARER_M`] is nearer, or the look leaves the image.
fn sees_nearer_outside(on_edge: &Point3<f64>, outward: &Vector3<f64>, depth: &DepthImage, intrinsics: &CameraIntrinsics) -> bool {
    for distance in LOOK_OUT_M {
        let outside = on_edge + outward * distance;
        let Some(pixel) = intrinsics.project(&outside) else { return true };
        let (u, v) = (pixel.x.floor(), pixel.y.floor());
        if u < 0.0 || v < 0.0 || u >= f64::from(depth.width()) || v >= f64::from(depth.height()) {
            return true;
        }
        let reading = f64::from(depth.get(u as u32, v as u32));
        if reading > 0.0 && reading.is_finite() && (reading - on_edge.z).abs() > OCCLUDER_NEARER_M {
            return reading < on_edge.z;
        }
    }
    false
}

/// The faces of `shares` at least [`MIN_HIDDEN_SHARE`] hidden.
pub fn hidden_faces(shares: &[(BoxFace, f64)]) -> Vec<BoxFace> {
    shares.iter().filter(|(_, share)| *share >= MIN_HIDDEN_SHARE).map(|(face, _)| *face).collect()
}

/// A lying tool's end is hidden where at least this share of its edge's
/// samples sees something nearer just outside it **(decision)**: an end is
/// as narrow as the shaft, a centimetre on a pen, and an occluder's outline
/// crossing it at a slant leaves a third of its samples seeing the table
/// (seed 6164 of the occluded trials, 6 of 9 hidden).
pub const MIN_HIDDEN_END_SHARE: f64 = 0.5;

/// The one end of `bbox` (a level face across its longest edge; `shares`
/// are its level faces') at least [`MIN_HIDDEN_END_SHARE`] hidden; none
/// where neither end or both are.
pub fn hidden_end(bbox: &OrientedBox3, shares: &[(BoxFace, f64)]) -> Option<BoxFace> {
    let long = bbox.size.imax();
    let ends: Vec<BoxFace> =
        shares.iter().filter(|(face, share)| face.axis == long && *share >= MIN_HIDDEN_END_SHARE).map(|(face, _)| *face).collect();
    let [end] = ends[..] else { return None };
    Some(end)
}

/// `bbox` grown out past its one hidden face ([`hidden_face_shares`]: the
/// one level face at least [`MIN_HIDDEN_SHARE`] hidden), the face opposite
/// kept where it is **(decision)**. Where the gripper can close across the
/// other level side (at most `stroke_m`; both its faces are seen), the side
/// across the hidden face is taken as at least `at_least_m` long, past the
/// stroke, so that it is not closed across. Where the other side is wider,
/// the hidden side is the only one to close across, and it is taken as at
/// least the stroke less `clearance_m` on each side: the fingers then open
/// as wide as they can, the near one `clearance_m` outside the seen face.
/// The object cannot reach into its neighbours, so the box grows at most
/// to the nearest of the `others`' boxes past the hidden face (cut back in
/// steps of [`GROWTH_STEP_M`]).
/// Returns the box and its hidden face; none where not exactly one level
/// face is hidden: the caller then guesses.
pub fn completed_past_hidden_face(
    bbox: &OrientedBox3,
    shares: &[(BoxFace, f64)],
    others: &[OrientedBox3],
    at_least_m: f64,
    stroke_m: f64,
    clearance_m: f64,
) -> Option<(OrientedBox3, BoxFace)> {
    let hidden = hidden_faces(shares);
    let [face] = hidden.as_slice() else { return None };
    Some((grown_past_face(bbox, shares, *face, others, at_least_m, stroke_m, clearance_m)?, *face))
}

/// A box the depth image shows partly hidden, completed past its hidden face
/// from what is seen of its top where that can be **(decision)**.
/// `seen_top` is the footprint fitted to the seen top with its face shares;
/// `rcv_box` is RCV's box turned to the seen top's yaw, with its shares.
/// Where one face of the seen top is hidden, its other three are the
/// object's own, and the seen top grows past that one
/// ([`completed_past_hidden_face`]): RCV's box bounds the object from
/// several views, and its faces can stand off the seen ones (a half-hidden
/// phone 74 mm wide came 91 mm wide, seed 6618 of the occluded trials, and
/// one 76 mm wide had its face on the seen side 15 mm out, 6682). Where the
/// seen top has more than one face hidden (the occluder's silhouette runs
/// on past a corner) but RCV's box only one, the seen top grows past that
/// face where it shows it hidden too; otherwise RCV's box does. A seen top
/// grown past its hidden face is at least as long across it as RCV's box,
/// whatever the neighbours' boxes (a small box 64 mm long, of which 32 mm
/// showed beside a neighbour whose box touched the seen top, seed 6647).
/// Returns the box and the outward normal of the face it grew past; none
/// where neither box has exactly one hidden face.
#[allow(clippy::too_many_arguments)]
pub fn completed_from_seen_top(
    seen_top: Option<(&OrientedBox3, &[(BoxFace, f64)])>,
    rcv_box: &OrientedBox3,
    rcv_shares: &[(BoxFace, f64)],
    others: &[OrientedBox3],
    at_least_m: f64,
    stroke_m: f64,
    clearance_m: f64,
) -> Option<(OrientedBox3, Vector3<f64>)> {
    // The seen top grown past `face`, at least as long across it as RCV's box.
    let top_grown = |top: &OrientedBox3, face: BoxFace, grown: OrientedBox3| {
        let outward = face.outward(top);
        (lengthened_past(&grown, face, extent_along(rcv_box, &outward)), outward)
    };
    if let Some((top, shares)) = seen_top {
        if let Some((grown, face)) = completed_past_hidden_face(top, shares, others, at_least_m, stroke_m, clearance_m) {
            return Some(top_grown(top, face, grown));
        }
    }
    let (rcv_grown, rcv_face) = completed_past_hidden_face(rcv_box, rcv_shares, others, at_least_m, stroke_m, clearance_m)?;
    let outward = rcv_face.outward(rcv_box);
    let top_face = seen_top.and_then(|(top, shares)| {
        let face = BoxFace::facing(shares, top, &outward).filter(|face| hidden_faces(shares).contains(face))?;
        Some(top_grown(top, face, grown_past_face(top, shares, face, others, at_least_m, stroke_m, clearance_m)?))
    });
    Some(top_face.unwrap_or((rcv_grown, outward)))
}

/// `bbox` grown out past `face` as [`completed_past_hidden_face`] grows it
/// past its one hidden face; `shares` are its level faces', from which the
/// other level axis is read. None where they have no other axis.
fn grown_past_face(
    bbox: &OrientedBox3,
    shares: &[(BoxFace, f64)],
    face: BoxFace,
    others: &[OrientedBox3],
    at_least_m: f64,
    stroke_m: f64,
    clearance_m: f64,
) -> Option<OrientedBox3> {
    let other = shares.iter().map(|(f, _)| f.axis).find(|axis| *axis != face.axis)?;
    let length = if bbox.size[other] <= stroke_m { at_least_m } else { stroke_m - 2.0 * clearance_m };
    Some(grown_to_length_past(bbox, face, length, others))
}

/// `bbox` lengthened out past `face` to `length` across it, the face
/// opposite kept where it is, the growth cut back in steps of
/// [`GROWTH_STEP_M`] until it is clear of the `others`' boxes (each less
/// [`NEIGHBOUR_BOX_SLACK_M`]): the object cannot reach into its neighbours.
pub fn grown_to_length_past(bbox: &OrientedBox3, face: BoxFace, length: f64, others: &[OrientedBox3]) -> OrientedBox3 {
    let outward = face.outward(bbox);
    let grown_face = bbox.center + outward * bbox.size[face.axis] / 2.0;
    // The slab between the box's face and `growth` past it.
    let slab = |growth: f64| {
        let mut size = bbox.size;
        size[face.axis] = growth;
        OrientedBox3 { center: grown_face + outward * growth / 2.0, size, ..*bbox }
    };
    let mut growth = length - bbox.size[face.axis];
    let others: Vec<OrientedBox3> = others.iter().map(|o| o.grown(-NEIGHBOUR_BOX_SLACK_M)).collect();
    while growth > 0.0 && others.iter().any(|o| intersection_volume(&slab(growth), o) > 0.0) {
        growth -= GROWTH_STEP_M;
    }
    lengthened_past(bbox, face, bbox.size[face.axis] + growth)
}

/// `bbox` lengthened out past `face` to at least `length` across it, the
/// face opposite kept where it is.
fn lengthened_past(bbox: &OrientedBox3, face: BoxFace, length: f64) -> OrientedBox3 {
    let growth = length - bbox.size[face.axis];
    if growth <= 0.0 {
        return *bbox;
    }
    let mut size = bbox.size;
    size[face.axis] = length;
    OrientedBox3 { center: bbox.center + face.outward(bbox) * growth / 2.0, size, ..*bbox }
}

/// The length of `bbox`'s shadow on a line along the unit vector `direction`.
fn extent_along(bbox: &OrientedBox3, direction: &Vector3<f64>) -> f64 {
    (0..3).map(|i| bbox.rotation.matrix().column(i).dot(direction).abs() * bbox.size[i]).sum()
}

/// A neighbour's box stops a box's growth ([`grown_past_face`]) only where it
/// reaches this far into the growth, metres **(decision)**: its faces are
/// within a few millimetres, and the corner of a round neighbour's box is
/// not the neighbour (a jar's box 4 mm from a medicine box's side reached
/// 1 mm into the slab past the box's hidden end, seed 6279).
pub const NEIGHBOUR_BOX_SLACK_M: f64 = 0.003;

/// [`completed_past_hidden_face`] cuts a box's growth back in these steps
/// until it is clear of the neighbours' boxes, metres.
pub const GROWTH_STEP_M: f64 = 0.002;

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    /// The camera looks straight down (gravity along +z, the optical axis) at a table 0.8 m away.
    const TABLE_DEPTH_M: f64 = 0.8;

    fn camera() -> CameraIntrinsics {
        CameraIntrinsics::azure_kinect_like(640, 480)
    }

    fn level_box(center: Point3<f64>, size: Vector3<f64>) -> OrientedBox3 {
        OrientedBox3 { center, size, rotation: Rotation3::identity() }
    }

    /// The depth image of the table and `solids` (boxes along the camera's axes, seen from above:
    /// each pixel reads the nearest top face over it).
    fn depth_of(solids: &[OrientedBox3]) -> DepthImage {
        let intrinsics = camera();
        let mut depth = DepthImage::from_vec(640, 480, vec![TABLE_DEPTH_M as f32; 640 * 480]).expect("size");
        for v in 0..480 {
            for u in 0..640 {
                for solid in solids {
                    let top = solid.center.z - solid.size.z / 2.0;
                    let p = intrinsics.unproject(u, v, top);
                    let inside = (p.x - solid.center.x).abs() <= solid.size.x / 2.0 && (p.y - solid.center.y).abs() <= solid.size.y / 2.0;
                    if inside && top < f64::from(depth.get(u, v)) {
                        depth.set(u, v, top as f32);
                    }
                }
            }
        }
        depth
    }

    /// A phone 140 x 70 x 10 mm on the table under the camera.
    fn phone() -> OrientedBox3 {
        level_box(Point3::new(0.0, 0.0, TABLE_DEPTH_M - 0.005), Vector3::new(0.14, 0.07, 0.01))
    }

    /// A plate 20 cm nearer the camera over everything past x = `from_x`.
    fn plate_over(from_x: f64) -> OrientedBox3 {
        level_box(Point3::new(from_x + 0.15, 0.0, 0.6), Vector3::new(0.3, 0.4, 0.01))
    }

    fn share_of(shares: &[(BoxFace, f64)], axis: usize, sign: f64) -> f64 {
        shares.iter().find(|(f, _)| f.axis == axis && f.sign == sign).map(|(_, s)| *s).expect("a level face")
    }

    #[test]
    fn a_box_in_the_open_has_no_hidden_face() {
        let shares = hidden_face_shares(&phone(), &depth_of(&[phone()]), &camera(), &Vector3::z()).expect("stands on a face");
        assert_eq!(shares.len(), 4, "the four level faces: {shares:?}");
        assert!(shares.iter().all(|(_, share)| *share == 0.0), "{shares:?}");
        assert_eq!(completed_past_hidden_face(&phone(), &shares, &[], 0.1, 0.085, 0.003), None);
        // Without gravity no face is level.
        assert!(hidden_face_shares(&phone(), &depth_of(&[phone()]), &camera(), &Vector3::zeros()).is_none());
    }

    #[test]
    fn the_face_a_nearer_object_cuts_is_hidden_and_the_box_grows_past_it_from_the_seen_face() {
        // The plate hides the phone past x = 0: the seen part is 70 x 70 mm, the same both ways.
        let depth = depth_of(&[phone(), plate_over(0.0)]);
        let seen = level_box(Point3::new(-0.035, 0.0, TABLE_DEPTH_M - 0.005), Vector3::new(0.07, 0.07, 0.01));
        let shares = hidden_face_shares(&seen, &depth, &camera(), &Vector3::z()).expect("stands on a face");
        assert_eq!(share_of(&shares, 0, 1.0), 1.0, "{shares:?}");
        assert_eq!(share_of(&shares, 0, -1.0), 0.0, "{shares:?}");
        // The plate's edge reaches the long faces' ends only, outside the samples.
        assert_eq!(share_of(&shares, 1, 1.0), 0.0, "{shares:?}");
        assert_eq!(share_of(&shares, 1, -1.0), 0.0, "{shares:?}");
        // 70 mm across closes in the 85 mm stroke: the hidden side is taken past it, from the seen end at x = -70 mm.
        let completed = completed_past_hidden_face(&seen, &shares, &[], 0.1, 0.085, 0.003).expect("one hidden face").0;
        assert!((completed.size - Vector3::new(0.1, 0.07, 0.01)).norm() < 1e-12, "{completed:?}");
        assert!((completed.center.x - completed.size.x / 2.0 + 0.07).abs() < 1e-12, "the seen end stays: {completed:?}");
        assert_eq!((completed.center.y, completed.center.z), (seen.center.y, seen.center.z));
        // A neighbour's box from 20 mm past the hidden face stops the growth there, less its slack.
        let neighbour = level_box(Point3::new(0.05, 0.0, TABLE_DEPTH_M - 0.05), Vector3::new(0.06, 0.1, 0.1));
        let stopped = completed_past_hidden_face(&seen, &shares, &[neighbour], 0.1, 0.085, 0.003).expect("one hidden face").0;
        let far_end = stopped.center.x + stopped.size.x / 2.0;
        let stop = 0.02 + NEIGHBOUR_BOX_SLACK_M;
        assert!(far_end <= stop + 1e-9 && far_end > stop - GROWTH_STEP_M, "{stopped:?}");
        assert!((stopped.center.x - stopped.size.x / 2.0 + 0.07).abs() < 1e-12, "the seen end stays: {stopped:?}");
        // A neighbour's box reaching 2 mm into the growth's side (a round neighbour's corner) does not stop it.
        let beside = level_box(Point3::new(0.01, 0.035 + 0.05 - 0.002, TABLE_DEPTH_M - 0.05), Vector3::new(0.02, 0.1, 0.1));
        let past = completed_past_hidden_face(&seen, &shares, &[beside], 0.1, 0.085, 0.003).expect("one hidden face").0;
        assert!((past.size.x - 0.1).abs() < 1e-12, "{past:?}");
        // A box already that long is kept.
        let long = level_box(seen.center, Vector3::new(0.12, 0.07, 0.01));
        assert_eq!(completed_past_hidden_face(&long, &shares, &[], 0.1, 0.085, 0.003), Some((long, BoxFace { axis: 0, sign: 1.0 })));
    }

    #[test]
    fn a_hidden_side_that_is_the_only_one_to_close_across_is_taken_as_wide_as_the_stroke_closes_on() {
        // A tray 120 mm wide, hidden past x = 0; its seen part is 50 mm along x.
        let tray = level_box(Point3::new(0.0, 0.0, TABLE_DEPTH_M - 0.005), Vector3::new(0.1, 0.12, 0.01));
        let depth = depth_of(&[tray, plate_over(0.0)]);
        let seen = level_box(Point3::new(-0.025, 0.0, TABLE_DEPTH_M - 0.005), Vector3::new(0.05, 0.12, 0.01));
        let shares = hidden_face_shares(&seen, &depth, &camera(), &Vector3::z()).expect("stands on a face");
        let completed = completed_past_hidden_face(&seen, &shares, &[], 0.1, 0.085, 0.003).expect("one hidden face").0;
        // 85 mm less 3 mm each side, grown from the seen end at x = -50 mm.
        assert!((completed.size.x - 0.079).abs() < 1e-12, "{completed:?}");
        assert!((completed.center.x - completed.size.x / 2.0 + 0.05).abs() < 1e-12, "the seen end stays: {completed:?}");
    }

    #[test]
    fn a_box_cut_across_a_corner_or_by_the_images_edge_is_judged_as_such() {
        // A plate over the corner x > 0, y > 0 hides two faces over half their edges: neither is the cut one.
        let corner = level_box(Point3::new(0.15, 0.2, 0.6), Vector3::new(0.3, 0.4, 0.01));
        let depth = depth_of(&[phone(), corner]);
        let shares = hidden_face_shares(&phone(), &depth, &camera(), &Vector3::z()).expect("stands on a face");
        assert!(shares.iter().all(|(_, share)| *share < MIN_HIDDEN_SHARE), "{shares:?}");
        assert_eq!(completed_past_hidden_face(&phone(), &shares, &[], 0.1, 0.085, 0.003), None);
        // Past the image's edge nothing is seen: a phone at the image's right edge has that face hidden.
        let right_edge_x = (640.0 - camera().cx) / camera().fx * (TABLE_DEPTH_M - 0.01);
        let at_edge = level_box(Point3::new(right_edge_x - 0.07, 0.0, TABLE_DEPTH_M - 0.005), Vector3::new(0.14, 0.07, 0.01));
        let shares = hidden_face_shares(&at_edge, &depth_of(&[at_edge]), &camera(), &Vector3::z()).expect("stands on a face");
        assert_eq!(share_of(&shares, 0, 1.0), 1.0, "{shares:?}");
        assert_eq!(share_of(&shares, 0, -1.0), 0.0, "{shares:?}");
    }

    /// [`hidden_face_shares`] of `bbox` in `depth`, under the camera looking straight down.
    fn shares_seen(bbox: &OrientedBox3, depth: &DepthImage) -> Vec<(BoxFace, f64)> {
        hidden_face_shares(bbox, depth, &camera(), &Vector3::z()).expect("stands on a face")
    }

    /// The part of `phone()` seen left of x = 0: 70 x 70 mm.
    fn seen_half_phone() -> OrientedBox3 {
        level_box(Point3::new(-0.035, 0.0, TABLE_DEPTH_M - 0.005), Vector3::new(0.07, 0.07, 0.01))
    }

    /// [`completed_from_seen_top`] of `top` and `rcv` as `depth` shows them, with a 100 mm hidden side,
    /// the 85 mm stroke and 3 mm clearance.
    fn completed_in(depth: &DepthImage, top: &OrientedBox3, rcv: &OrientedBox3, others: &[OrientedBox3]) -> Option<(OrientedBox3, Vector3<f64>)> {
        completed_from_seen_top(Some((top, &shares_seen(top, depth))), rcv, &shares_seen(rcv, depth), others, 0.1, 0.085, 0.003)
    }

    #[test]
    fn a_seen_top_with_one_hidden_face_grows_past_it_with_its_own_sides_not_rcvs() {
        let depth = depth_of(&[phone(), plate_over(0.0)]);
        // RCV's box stands 15 mm off the phone's seen long face at y = +35 mm and runs 20 mm under the plate.
        let rcv = level_box(Point3::new(-0.025, 0.0075, TABLE_DEPTH_M - 0.005), Vector3::new(0.09, 0.085, 0.01));
        let (completed, outward) = completed_in(&depth, &seen_half_phone(), &rcv, &[]).expect("one hidden face");
        assert_eq!(outward, Vector3::x());
        // 100 mm from the seen end at x = -70 mm, and the seen top's 70 mm across, where the phone is.
        assert!((completed.size - Vector3::new(0.1, 0.07, 0.01)).norm() < 1e-12, "{completed:?}");
        assert!((completed.center - Point3::new(-0.02, 0.0, TABLE_DEPTH_M - 0.005)).norm() < 1e-12, "{completed:?}");
        // Without a seen top, RCV's box grows from its own seen end, as wide as it was.
        let (from_rcv, _) = completed_from_seen_top(None, &rcv, &shares_seen(&rcv, &depth), &[], 0.1, 0.085, 0.003).expect("one hidden face");
        assert!((from_rcv.size - Vector3::new(0.1, 0.085, 0.01)).norm() < 1e-12, "{from_rcv:?}");
        // Neither box with one hidden face: nothing to grow.
        let open = shares_seen(&phone(), &depth_of(&[phone()]));
        assert_eq!(completed_from_seen_top(Some((&phone(), &open)), &phone(), &open, &[], 0.1, 0.085, 0.003), None);
    }

    #[test]
    fn a_seen_top_hidden_on_two_faces_grows_past_the_one_rcvs_box_shows_hidden() {
        // A strip 20 mm nearer than the phone's top runs along its seen long face (y = +36 to +50 mm):
        // the seen top's face there looks onto it, RCV's face 17 mm further out looks past it.
        let strip = level_box(Point3::new(-0.1, 0.043, TABLE_DEPTH_M - 0.025), Vector3::new(0.2, 0.014, 0.01));
        let depth = depth_of(&[phone(), plate_over(0.0), strip]);
        let top = seen_half_phone();
        assert_eq!(hidden_faces(&shares_seen(&top, &depth)), vec![BoxFace { axis: 0, sign: 1.0 }, BoxFace { axis: 1, sign: 1.0 }]);
        let rcv = level_box(Point3::new(-0.035, 0.0085, TABLE_DEPTH_M - 0.005), Vector3::new(0.07, 0.087, 0.01));
        assert_eq!(hidden_faces(&shares_seen(&rcv, &depth)), vec![BoxFace { axis: 0, sign: 1.0 }]);
        let (completed, outward) = completed_in(&depth, &top, &rcv, &[]).expect("one hidden face");
        assert_eq!(outward, Vector3::x());
        assert!((completed.size - Vector3::new(0.1, 0.07, 0.01)).norm() < 1e-12, "{completed:?}");
        assert!((completed.center.y).abs() < 1e-12, "across, the seen top's: {completed:?}");
    }

    #[test]
    fn a_seen_top_is_grown_at_least_as_long_as_rcvs_box_where_a_neighbours_box_blocks_it() {
        let depth = depth_of(&[phone(), plate_over(0.0)]);
        let rcv = level_box(Point3::new(-0.025, 0.0, TABLE_DEPTH_M - 0.005), Vector3::new(0.09, 0.07, 0.01));
        // A neighbour's box reaching over the seen top's hidden face.
        let neighbour = level_box(Point3::new(0.03, 0.0, TABLE_DEPTH_M - 0.05), Vector3::new(0.06, 0.1, 0.1));
        let (completed, _) = completed_in(&depth, &seen_half_phone(), &rcv, &[neighbour]).expect("one hidden face");
        assert!((completed.size.x - 0.09).abs() < 1e-12, "RCV's 90 mm: {completed:?}");
        assert!((completed.center.x - completed.size.x / 2.0 + 0.07).abs() < 1e-12, "the seen end stays: {completed:?}");
    }

    #[test]
    fn the_face_facing_a_direction_is_the_nearest_within_45_degrees() {
        let shares = shares_seen(&phone(), &depth_of(&[phone()]));
        let turned = Vector3::new(1.0, 0.9, 0.0);
        assert_eq!(BoxFace::facing(&shares, &phone(), &turned), Some(BoxFace { axis: 0, sign: 1.0 }));
        assert_eq!(BoxFace::facing(&shares, &phone(), &-Vector3::y()), Some(BoxFace { axis: 1, sign: -1.0 }));
        assert_eq!(BoxFace::facing(&shares, &phone(), &Vector3::z()), None, "the top is not a level face");
    }

    /// A pen 140 x 10 x 10 mm along x on the table under the camera.
    fn pen() -> OrientedBox3 {
        level_box(Point3::new(0.0, 0.0, TABLE_DEPTH_M - 0.005), Vector3::new(0.14, 0.01, 0.01))
    }

    #[test]
    fn a_pens_one_end_an_occluder_hides_is_its_hidden_end_and_the_box_grows_past_it_to_a_length() {
        // The plate hides the pen past x = 0.02: the seen part is 90 mm of it.
        let depth = depth_of(&[pen(), plate_over(0.02)]);
        let seen = level_box(Point3::new(-0.025, 0.0, TABLE_DEPTH_M - 0.005), Vector3::new(0.09, 0.01, 0.01));
        let shares = hidden_face_shares(&seen, &depth, &camera(), &Vector3::z()).expect("lies on a face");
        let end = hidden_end(&seen, &shares).expect("one end hidden");
        assert_eq!(end, BoxFace { axis: 0, sign: 1.0 });
        // In the open neither end is hidden; with both ends cut, neither is the hidden one.
        assert_eq!(hidden_end(&pen(), &shares_seen(&pen(), &depth_of(&[pen()]))), None);
        let both = [(BoxFace { axis: 0, sign: 1.0 }, 0.6), (BoxFace { axis: 0, sign: -1.0 }, 0.5), (BoxFace { axis: 1, sign: 1.0 }, 0.0)];
        assert_eq!(hidden_end(&seen, &both), None);
        // A long side hidden is no end; an end two thirds hidden (an outline crossing it at a slant) is.
        let side = [(BoxFace { axis: 1, sign: 1.0 }, 1.0), (BoxFace { axis: 0, sign: 1.0 }, 0.0), (BoxFace { axis: 0, sign: -1.0 }, 0.0)];
        assert_eq!(hidden_end(&seen, &side), None);
        let slant = [(BoxFace { axis: 0, sign: -1.0 }, 6.0 / 9.0), (BoxFace { axis: 0, sign: 1.0 }, 0.0), (BoxFace { axis: 1, sign: 1.0 }, 0.3)];
        assert_eq!(hidden_end(&seen, &slant), Some(BoxFace { axis: 0, sign: -1.0 }));
        // Grown past the hidden end to 130 mm, the seen end at x = -70 mm kept.
        let grown = grown_to_length_past(&seen, end, 0.13, &[]);
        assert!((grown.size - Vector3::new(0.13, 0.01, 0.01)).norm() < 1e-12, "{grown:?}");
        assert!((grown.center.x - grown.size.x / 2.0 + 0.07).abs() < 1e-12, "the seen end stays: {grown:?}");
        // A neighbour's box from x = 0.04 stops it there, less its slack.
        let neighbour = level_box(Point3::new(0.07, 0.0, TABLE_DEPTH_M - 0.05), Vector3::new(0.06, 0.1, 0.1));
        let stopped = grown_to_length_past(&seen, end, 0.13, &[neighbour]);
        let far_end = stopped.center.x + stopped.size.x / 2.0;
        let stop = 0.04 + NEIGHBOUR_BOX_SLACK_M;
        assert!(far_end <= stop + 1e-9 && far_end > stop - GROWTH_STEP_M, "{stopped:?}");
        // A box already as long is kept.
        assert_eq!(grown_to_length_past(&pen(), end, 0.13, &[]), pen());
    }

    #[test]
    fn the_nearest_face_to_an_outward_direction_is_found_on_any_axis_and_side() {
        let turned = OrientedBox3 { rotation: Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3), ..pen() };
        let along = turned.rotation * Vector3::x();
        assert_eq!(BoxFace::nearest(&turned, &along), BoxFace { axis: 0, sign: 1.0 });
        assert_eq!(BoxFace::nearest(&turned, &-along), BoxFace { axis: 0, sign: -1.0 });
        assert_eq!(BoxFace::nearest(&turned, &Vector3::new(0.0, 0.0, -2.0)), BoxFace { axis: 2, sign: -1.0 });
        for face in [BoxFace { axis: 1, sign: 1.0 }, BoxFace { axis: 1, sign: -1.0 }] {
            assert_eq!(BoxFace::nearest(&turned, &face.outward(&turned)), face);
        }
    }
}
