//! The rectangle a box stands on, from the points seen on its top
//! **(decision, beyond the thesis)**.
//!
//! RCV turns a box to the direction its points spread along (thesis 5.3.3),
//! and a few degrees off a long box's true yaw its box must grow across it:
//! a phone 15 cm long whose box is 3.5 degrees off is 9 mm wider than the
//! phone, enough to take a 78 mm phone past the gripper's 85 mm stroke. A
//! camera above a box sees its whole top, and the top covers the footprint,
//! so the footprint is the smallest-area rectangle holding the seen points
//! (the rotating-calipers rectangle of the points' hull, Freeman and Shapira
//! 1975). Flying pixels at depth edges lie outside the true rectangle, so it
//! is found on trimmed extents instead: each side at the [`TRIM_QUANTILE`]
//! of the points' coordinates across it, the area minimised over the yaw on
//! a coarse grid and then about its best angle; the edges at that yaw are
//! read at the [`EDGE_QUANTILE`] and grown back by what it cuts off an
//! evenly filled rectangle. Where a neighbour in front cuts the top short,
//! the smallest rectangle can turn to the cut; the yaw along which the most
//! points lie on the rectangle's sides is then taken ([`footprint_rectangle`]).

/// While the yaw is searched, each side of the rectangle cuts off this
/// fraction of the points beyond it: a small one, since a rectangle turned
/// off the points' yaw sticks out past them only at its corners.
pub const TRIM_QUANTILE: f64 = 0.002;
/// At the yaw found, each edge is read at this quantile of the points
/// across it, and the edges are grown back by the 2% it cuts off a
/// rectangle filled evenly. Depth noise blurs an edge both ways, and the
/// lowest quantiles lie in the blur's outer tail (edges 1-4 mm too wide on
/// simulated phones at 0.2%); the sides' points, which lie on the edges,
/// and the noise make the grown edges 2-3% long there.
pub const EDGE_QUANTILE: f64 = 0.01;
/// The coarse search over the yaw: this many angles over a quarter turn (a
/// rectangle turned a quarter turn is the same rectangle).
pub const COARSE_ANGLES: usize = 90;
/// The fine search: steps of this many radians on either side of the coarse best.
pub const FINE_STEP_RAD: f64 = 0.002;
/// Most points the coarse search looks at (an even subsample of more).
pub const MAX_COARSE_POINTS: usize = 500;
/// Most points the fine search and the edges look at.
pub const MAX_POINTS: usize = 3000;

/// A rectangle in the plane: the centre, the angle of its first axis from x
/// (radians, in [-pi/4, pi/4)), and its edges along its first and second axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rectangle {
    /// Centre (x, y).
    pub center: (f64, f64),
    /// Angle of the first axis from x, radians.
    pub angle: f64,
    /// Edge along the first axis.
    pub length_along: f64,
    /// Edge along the second axis (the first turned a quarter turn counter-clockwise).
    pub length_across: f64,
}

/// The smallest-area rectangle holding `points` once each side has cut off
/// [`TRIM_QUANTILE`] of them, its edges read at the [`EDGE_QUANTILE`] and
/// grown back by what that cuts off an evenly filled rectangle; `None` for
/// fewer than 3 points.
pub fn trimmed_min_area_rectangle(points: &[(f64, f64)]) -> Option<Rectangle> {
    rectangle_at_best_yaw(points, MAX_COARSE_POINTS, trimmed_area)
}

/// Points within this distance of a side of the trimmed rectangle lie on
/// that side ([`points_on_the_sides`]), metres: the depth noise's blur of an
/// edge, 1-2 mm on the simulated camera.
pub const ON_EDGE_BAND_M: f64 = 0.002;
/// A yaw that puts this many times as many points on the rectangle's sides
/// as the smallest rectangle's yaw does is taken instead of it
/// ([`footprint_rectangle`]) **(decision)**: on the occluded grasp trials
/// (seeds 4000-4099 and 6000-6899) 1.3 gave the same outcomes, and 1.1 lost
/// a medicine box that the smallest rectangle held (6773).
pub const SIDES_GAIN: f64 = 1.2;

/// The rectangle of a box's seen top **(decision)**: the smallest-area one
/// ([`trimmed_min_area_rectangle`]), unless another yaw puts
/// [`SIDES_GAIN`] times as many points on the trimmed rectangle's sides
/// ([`points_on_the_sides`]), when the rectangle at that yaw; `None` for
/// fewer than 3 points. A top that a neighbour in front cuts short ends at
/// the neighbour's outline, not at a side of the box, and the smallest
/// rectangle may turn to that outline: a phone's top cut to a right
/// triangle has the same area turned to the cut as to its sides, and was
/// boxed 20 degrees off (seed 6132 of the occluded trials); two sides of a
/// large box seen without its top, an L, were boxed along its diagonal, 27
/// degrees off (seed 6190). Along the box's sides lie the points of every
/// side in view; along the cut, those of one outline, seldom straight. On a
/// top seen whole the two yaws agree to a degree or two, and where its points
/// are sparse the count is noisy, so the smallest rectangle stands unless
/// clearly beaten.
pub fn footprint_rectangle(points: &[(f64, f64)]) -> Option<Rectangle> {
    let smallest = trimmed_min_area_rectangle(points)?;
    let along_sides = rectangle_at_best_yaw(points, MAX_POINTS, |p, a, scratch| -points_on_the_sides(p, a, scratch))?;
    let sample = subsample(points, MAX_POINTS);
    let mut scratch = Vec::with_capacity(sample.len());
    let mut on_sides = |r: &Rectangle| points_on_the_sides(&sample, r.angle, &mut scratch);
    let gained = on_sides(&along_sides) >= SIDES_GAIN * on_sides(&smallest);
    Some(if gained { along_sides } else { smallest })
}

/// An even subsample of at most `most` of `points`.
fn subsample(points: &[(f64, f64)], most: usize) -> Vec<(f64, f64)> {
    points.iter().step_by(points.len().div_ceil(most).max(1)).copied().collect()
}

/// The rectangle at the yaw that minimises `cost` (points, angle, scratch),
/// searched on a coarse grid over at most `coarse_points` of `points` and
/// then about its best angle, its edges read at the [`EDGE_QUANTILE`] and
/// grown back; `None` for fewer than 3 points.
fn rectangle_at_best_yaw(
    points: &[(f64, f64)],
    coarse_points: usize,
    cost: impl Fn(&[(f64, f64)], f64, &mut Vec<f64>) -> f64,
) -> Option<Rectangle> {
    if points.len() < 3 {
        return None;
    }
    let (coarse_sample, sample) = (subsample(points, coarse_points), subsample(points, MAX_POINTS));
    let mut scratch = Vec::with_capacity(sample.len());
    let quarter = std::f64::consts::FRAC_PI_2;
    let coarse_step = quarter / COARSE_ANGLES as f64;
    let coarse = (0..COARSE_ANGLES)
        .map(|i| -quarter / 2.0 + i as f64 * coarse_step)
        .map(|a| (a, cost(&coarse_sample, a, &mut scratch)))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let fine_steps = (coarse_step / FINE_STEP_RAD).ceil() as i64;
    let (angle, _) = (-fine_steps..=fine_steps)
        .map(|k| coarse.0 + k as f64 * FINE_STEP_RAD)
        .map(|a| (a, cost(&sample, a, &mut scratch)))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let (along, across) = trimmed_extents(&sample, angle, EDGE_QUANTILE, &mut scratch);
    let (mid_along, mid_across) = ((along.0 + along.1) / 2.0, (across.0 + across.1) / 2.0);
    let (s, c) = angle.sin_cos();
    let center = (mid_along * c - mid_across * s, mid_along * s + mid_across * c);
    // The quantiles cut 2 EDGE_QUANTILE off an evenly filled rectangle's edges.
    let untrim = 1.0 / (1.0 - 2.0 * EDGE_QUANTILE);
    let (length_along, length_across) = ((along.1 - along.0) * untrim, (across.1 - across.0) * untrim);
    // The fine search may step past the quarter turn's ends: the same
    // rectangle, its axes a quarter turn on.
    Some(if angle < -quarter / 2.0 {
        Rectangle { center, angle: angle + quarter, length_along: length_across, length_across: length_along }
    } else if angle >= quarter / 2.0 {
        Rectangle { center, angle: angle - quarter, length_along: length_across, length_across: length_along }
    } else {
        Rectangle { center, angle, length_along, length_across }
    })
}

/// The area of the rectangle at `angle` whose sides each cut off [`TRIM_QUANTILE`] of `points`.
fn trimmed_area(points: &[(f64, f64)], angle: f64, scratch: &mut Vec<f64>) -> f64 {
    let (along, across) = trimmed_extents(points, angle, TRIM_QUANTILE, scratch);
    (along.1 - along.0) * (across.1 - across.0)
}

/// The number of `points` within [`ON_EDGE_BAND_M`] of a side of the
/// trimmed rectangle at `angle` (each side cutting off [`TRIM_QUANTILE`] of
/// them), once for each side they are near.
fn points_on_the_sides(points: &[(f64, f64)], angle: f64, scratch: &mut Vec<f64>) -> f64 {
    let (along, across) = trimmed_extents(points, angle, TRIM_QUANTILE, scratch);
    let (s, c) = angle.sin_cos();
    let near = |value: f64, (lo, hi): (f64, f64)| usize::from(value - lo < ON_EDGE_BAND_M) + usize::from(hi - value < ON_EDGE_BAND_M);
    points.iter().map(|&(x, y)| near(x * c + y * s, along) + near(-x * s + y * c, across)).sum::<usize>() as f64
}

/// The trimmed (low, high) coordinates of `points` along the axis at `angle`
/// and along the axis a quarter turn from it.
fn trimmed_extents(points: &[(f64, f64)], angle: f64, quantile: f64, scratch: &mut Vec<f64>) -> ((f64, f64), (f64, f64)) {
    let (s, c) = angle.sin_cos();
    let mut extent = |coordinate: &dyn Fn(f64, f64) -> f64| {
        scratch.clear();
        scratch.extend(points.iter().map(|&(x, y)| coordinate(x, y)));
        trimmed_range(scratch, quantile)
    };
    let along = extent(&|x, y| x * c + y * s);
    let across = extent(&|x, y| -x * s + y * c);
    (along, across)
}

/// The `quantile` and 1 - `quantile` nearest-rank quantiles of non-empty `values` (reordered).
fn trimmed_range(values: &mut [f64], quantile: f64) -> (f64, f64) {
    let last = values.len() - 1;
    let cut = ((last as f64) * quantile).round() as usize;
    let lo = *values.select_nth_unstable_by(cut, f64::total_cmp).1;
    let hi = *values.select_nth_unstable_by(last - cut, f64::total_cmp).1;
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Points filling a `length` x `width` rectangle centred at `center`, turned by `angle`.
    fn filled(center: (f64, f64), angle: f64, length: f64, width: f64, n: usize, seed: u64) -> Vec<(f64, f64)> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let (s, c) = f64::sin_cos(angle);
        (0..n)
            .map(|_| {
                let (a, b) = (rng.random_range(-0.5..0.5) * length, rng.random_range(-0.5..0.5) * width);
                (center.0 + a * c - b * s, center.1 + a * s + b * c)
            })
            .collect()
    }

    /// The rectangle's long and short edges and the angle between its long
    /// axis and `angle`, degrees, up to a half turn.
    fn long_axis_off_deg(r: &Rectangle, angle: f64) -> (f64, f64, f64) {
        // Up to a quarter turn with the edges swapped.
        let (long, short, long_angle) = if r.length_along >= r.length_across {
            (r.length_along, r.length_across, r.angle)
        } else {
            (r.length_across, r.length_along, r.angle + std::f64::consts::FRAC_PI_2)
        };
        let off = (long_angle - angle).rem_euclid(std::f64::consts::PI);
        (long, short, off.min(std::f64::consts::PI - off).to_degrees())
    }

    /// `points` turned by `angle` about the origin, then moved by `offset`.
    fn turned(points: &[(f64, f64)], angle: f64, offset: (f64, f64)) -> Vec<(f64, f64)> {
        let (s, c) = angle.sin_cos();
        points.iter().map(|&(x, y)| (offset.0 + x * c - y * s, offset.1 + x * s + y * c)).collect()
    }

    #[test]
    fn a_turned_phone_gets_its_yaw_and_edges_back() {
        for (k, angle_deg) in [-40.0f64, -12.0, 3.5, 30.0].into_iter().enumerate() {
            let angle = angle_deg.to_radians();
            let points = filled((0.3, -0.1), angle, 0.15, 0.075, 4000, k as u64);
            let r = trimmed_min_area_rectangle(&points).expect("a rectangle");
            let (long, short, off) = long_axis_off_deg(&r, angle);
            assert!(off < 0.5, "{angle_deg}: {off} deg off");
            assert!((long - 0.15).abs() < 0.001 && (short - 0.075).abs() < 0.001, "{angle_deg}: {long} x {short}");
            assert!((r.center.0 - 0.3).abs() < 0.001 && (r.center.1 + 0.1).abs() < 0.001, "{angle_deg}: {:?}", r.center);
        }
    }

    #[test]
    fn a_top_cut_short_by_a_round_neighbour_keeps_the_yaw_of_its_sides() {
        // A phone's top, 150 x 72 mm, of which a round neighbour in front
        // hides the part inside a circle through two opposite corners: a
        // triangle with two straight sides and a curved cut, turned 10 degrees.
        let whole = filled((0.0, 0.0), 0.0, 0.15, 0.072, 4000, 5);
        let (bx, by) = (0.072f64, 0.15);
        let t = 0.2 / bx.hypot(by);
        let (cx, cy, radius) = (-t * bx, -t * by, (0.075f64.powi(2) + 0.036f64.powi(2) + 0.04).sqrt());
        let seen: Vec<(f64, f64)> = whole.into_iter().filter(|&(x, y)| (x - cx).hypot(y - cy) >= radius).collect();
        assert!(seen.len() > 1000 && seen.len() < 1600, "{}", seen.len());
        let angle = 10f64.to_radians();
        let points = turned(&seen, angle, (0.35, 0.3));
        let (_, _, off) = long_axis_off_deg(&footprint_rectangle(&points).expect("a rectangle"), angle);
        assert!(off < 1.0, "{off} deg off");
        // The smallest rectangle turns towards the cut.
        let (_, _, smallest_off) = long_axis_off_deg(&trimmed_min_area_rectangle(&points).expect("a rectangle"), angle);
        assert!(smallest_off > 10.0, "{smallest_off} deg off");
    }

    #[test]
    fn two_sides_seen_without_the_top_give_the_box_its_yaw() {
        // The upper edges of two sides of a box 150 x 60 mm, an L of points a
        // millimetre apart and up to half a millimetre off, turned 20 degrees.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut jitter = || rng.random_range(-0.0005..0.0005);
        let long_side: Vec<(f64, f64)> = (0..150).map(|i| (0.001 * f64::from(i), 0.0)).collect();
        let short_side: Vec<(f64, f64)> = (1..60).map(|i| (0.0, 0.001 * f64::from(i))).collect();
        let l: Vec<(f64, f64)> = long_side.into_iter().chain(short_side).map(|(x, y)| (x + jitter(), y + jitter())).collect();
        let angle = 20f64.to_radians();
        let points = turned(&l, angle, (-0.2, 0.4));
        let (long, _, off) = long_axis_off_deg(&footprint_rectangle(&points).expect("a rectangle"), angle);
        assert!(off < 1.0, "{off} deg off");
        assert!((long - 0.15).abs() < 0.005, "{long}");
        // The smallest rectangle lies along the L's diagonal.
        let (_, _, smallest_off) = long_axis_off_deg(&trimmed_min_area_rectangle(&points).expect("a rectangle"), angle);
        assert!(smallest_off > 10.0, "{smallest_off} deg off");
    }

    #[test]
    fn a_top_seen_whole_keeps_the_smallest_rectangle() {
        for (k, angle_deg) in [-40.0f64, -12.0, 3.5, 30.0].into_iter().enumerate() {
            for n in [300, 4000] {
                let points = filled((0.3, -0.1), angle_deg.to_radians(), 0.15, 0.075, n, k as u64);
                assert_eq!(footprint_rectangle(&points), trimmed_min_area_rectangle(&points), "{angle_deg} deg, {n} points");
            }
        }
        assert!(footprint_rectangle(&[(0.0, 0.0), (1.0, 0.0)]).is_none());
    }

    #[test]
    fn flying_pixels_do_not_widen_it() {
        let mut points = filled((0.0, 0.0), 0.2, 0.15, 0.075, 3000, 9);
        // A few points (0.15%) smeared out past one long side, as at a depth edge.
        points.extend((0..5).map(|i| (0.02 * i as f64 - 0.05, 0.07)));
        let r = trimmed_min_area_rectangle(&points).expect("a rectangle");
        let short = r.length_along.min(r.length_across);
        assert!((short - 0.075).abs() < 0.001, "{short}");
        // Their hull's rectangle is wider.
        let (s, c) = f64::sin_cos(0.2);
        let across: Vec<f64> = points.iter().map(|&(x, y)| -x * s + y * c).collect();
        let hull_width = across.iter().cloned().fold(f64::MIN, f64::max) - across.iter().cloned().fold(f64::MAX, f64::min);
        assert!(hull_width > 0.09, "{hull_width}");
    }

    #[test]
    fn a_square_of_four_corners_is_its_own_rectangle() {
        // Hand-made: the square with corners (+-1, 0), (0, +-1) is turned 45
        // degrees; four points trim none, but the edges still grow by 2%.
        let corners = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)];
        let r = trimmed_min_area_rectangle(&corners).expect("a rectangle");
        let edge = 2f64.sqrt() / (1.0 - 2.0 * EDGE_QUANTILE);
        assert!((r.length_along - edge).abs() < 1e-6 && (r.length_across - edge).abs() < 1e-6, "{r:?}");
        assert!((r.angle.abs() - std::f64::consts::FRAC_PI_4).abs() < 1e-6, "{r:?}");
        assert!(r.center.0.abs() < 1e-9 && r.center.1.abs() < 1e-9);
        assert!(trimmed_min_area_rectangle(&corners[..2]).is_none());
    }
}
