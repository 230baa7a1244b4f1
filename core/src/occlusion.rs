//! Whether something nearer the camera hides part of a segmented object
//! **(decision, beyond the thesis)**.
//!
//! Where an object's outline in the image is its own silhouette, the pixels
//! just outside it see what lies behind it (the table, another object
//! further away). Where something nearer covers it, they see that occluder,
//! which is nearer than the object by at least the gap between them. The
//! share of the outline with a nearer neighbour is then the share of it that
//! is an occluding contour, and a fit that takes the seen points for the
//! whole object (a box's footprint) is only safe where it is close to zero.
//!
//! The image's edge cuts an object short as an occluder does, and counts as one.
//!
//! The depth camera drops readings on the far side of depth edges, which is
//! the occluded object's side, and RCV's segmented points can stop a few
//! pixels short of the occluder (a half-hidden remote control's did), so the
//! neighbour is looked for up to [`MAX_LOOK_OUT_PIXELS`] pixels out, past
//! missing readings and past readings within [`OCCLUDER_NEARER_M`] of the
//! object's own (its surface left out of its pixels), to the first step in
//! depth.

use crate::frame::DepthImage;

/// A neighbour this much nearer than the object's pixel is an occluder, metres.
pub const OCCLUDER_NEARER_M: f64 = 0.015;
/// How many pixels past the outline a neighbour is looked for, across missing
/// readings and the object's own surface: on the simulated camera's view of
/// the table, a step of one pixel down the image comes about 1.2 mm nearer,
/// so the table in front of an object's foot stays within
/// [`OCCLUDER_NEARER_M`] of it for these 6 pixels (about 7 mm).
pub const MAX_LOOK_OUT_PIXELS: u32 = 6;

/// The share of `pixels`' outline (4-neighbour steps out of the set that
/// reach a reading or leave the image) where the first reading outside that
/// differs from the pixel inside by more than [`OCCLUDER_NEARER_M`] is nearer,
/// or the step leaves the image; `None` when no step counts.
pub fn occluded_outline_fraction(depth: &DepthImage, pixels: &[(u32, u32)]) -> Option<f64> {
    let (width, height) = (depth.width(), depth.height());
    let index = |u: u32, v: u32| v as usize * width as usize + u as usize;
    let mut inside = vec![false; width as usize * height as usize];
    for &(u, v) in pixels.iter().filter(|(u, v)| *u < width && *v < height) {
        inside[index(u, v)] = true;
    }
    let in_image = |(x, y): (i64, i64)| x >= 0 && y >= 0 && x < i64::from(width) && y < i64::from(height);
    let (mut outline, mut occluded) = (0usize, 0usize);
    for &(u, v) in pixels.iter().filter(|(u, v)| *u < width && *v < height) {
        let own = f64::from(depth.get(u, v));
        if own <= 0.0 || !own.is_finite() {
            continue;
        }
        for (du, dv) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
            let first = (i64::from(u) + du, i64::from(v) + dv);
            // The image's edge cuts the object as an occluder does.
            if !in_image(first) {
                outline += 1;
                occluded += 1;
                continue;
            }
            if inside[index(first.0 as u32, first.1 as u32)] {
                continue;
            }
            let mut readings = (1..=i64::from(MAX_LOOK_OUT_PIXELS))
                .map(|k| (i64::from(u) + du * k, i64::from(v) + dv * k))
                .take_while(|&p| in_image(p))
                .map(|(x, y)| (x as u32, y as u32))
                .take_while(|&(x, y)| !inside[index(x, y)])
                .map(|(x, y)| f64::from(depth.get(x, y)))
                .filter(|d| *d > 0.0 && d.is_finite())
                .peekable();
            if readings.peek().is_some() {
                outline += 1;
                // Past the object's own surface left out of its pixels, to the first step in depth.
                let step = readings.find(|d| (d - own).abs() > OCCLUDER_NEARER_M);
                occluded += usize::from(step.is_some_and(|d| d < own));
            }
        }
    }
    (outline > 0).then(|| occluded as f64 / outline as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 40 x 30 image of a table at 1 m with a 10 x 10 object at 0.9 m at
    /// (10..20, 10..20), and its pixels.
    fn scene() -> (DepthImage, Vec<(u32, u32)>) {
        let mut depth = DepthImage::from_vec(40, 30, vec![1.0; 1200]).expect("size");
        let mut pixels = Vec::new();
        for v in 10..20 {
            for u in 10..20 {
                depth.set(u, v, 0.9);
                pixels.push((u, v));
            }
        }
        (depth, pixels)
    }

    /// An occluder at 0.8 m over columns 17..25 and rows 5..25 of [`scene`].
    fn cover_right_side(depth: &mut DepthImage) {
        for v in 5..25 {
            for u in 17..25 {
                depth.set(u, v, 0.8);
            }
        }
    }

    #[test]
    fn an_object_in_the_open_has_no_occluded_outline() {
        let (depth, pixels) = scene();
        assert_eq!(occluded_outline_fraction(&depth, &pixels), Some(0.0));
    }

    #[test]
    fn a_nearer_object_over_one_side_occludes_a_quarter_of_the_outline() {
        let (mut depth, mut pixels) = scene();
        // The object keeps columns 10..17 and its right side now borders the occluder.
        cover_right_side(&mut depth);
        pixels.retain(|&(u, _)| u < 17);
        // Outline steps: 10 left, 10 right (occluded), 7 top, 7 bottom.
        let fraction = occluded_outline_fraction(&depth, &pixels).expect("an outline");
        assert!((fraction - 10.0 / 34.0).abs() < 1e-12, "{fraction}");
        // Readings lost on the object's side of the edge do not hide the occluder.
        for v in 10..20 {
            depth.set(16, v, 0.0);
        }
        pixels.retain(|&(u, _)| u < 16);
        let fraction = occluded_outline_fraction(&depth, &pixels).expect("an outline");
        assert!((fraction - 10.0 / 32.0).abs() < 1e-12, "{fraction}");
    }

    #[test]
    fn an_occluder_past_the_objects_own_unsegmented_surface_is_still_seen() {
        let (mut depth, mut pixels) = scene();
        cover_right_side(&mut depth);
        // The segmentation stops 3 pixels short of the occluder: columns 14..17 are the
        // object's surface (0.9 m) but not among its pixels.
        pixels.retain(|&(u, _)| u < 14);
        // Outline steps: 10 left, 10 right (occluded, past the object's own surface), 4 top, 4 bottom.
        let fraction = occluded_outline_fraction(&depth, &pixels).expect("an outline");
        assert!((fraction - 10.0 / 28.0).abs() < 1e-12, "{fraction}");
        // More than MAX_LOOK_OUT_PIXELS pixels of its own surface away, the occluder is not looked for.
        pixels.retain(|&(u, _)| u < 17 - MAX_LOOK_OUT_PIXELS);
        assert_eq!(occluded_outline_fraction(&depth, &pixels), Some(0.0));
    }

    #[test]
    fn an_object_in_front_of_another_is_not_occluded_by_it() {
        let (mut depth, pixels) = scene();
        // A farther object right behind, at 0.95 m.
        for v in 5..25 {
            for u in 20..30 {
                depth.set(u, v, 0.95);
            }
        }
        assert_eq!(occluded_outline_fraction(&depth, &pixels), Some(0.0));
        assert_eq!(occluded_outline_fraction(&DepthImage::missing(40, 30), &pixels), None);
    }

    #[test]
    fn the_image_edge_cuts_an_object_as_an_occluder_does() {
        let (mut depth, _) = scene();
        // An object at 0.9 m over columns 0..10, rows 10..20, cut by the left edge.
        let mut pixels = Vec::new();
        for v in 10..20 {
            for u in 0..10 {
                depth.set(u, v, 0.9);
                pixels.push((u, v));
            }
        }
        // 10 steps off the image, 10 to the right, 10 up, 10 down.
        assert_eq!(occluded_outline_fraction(&depth, &pixels), Some(0.25));
    }
}
