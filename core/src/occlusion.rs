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
//! RCV keeps an even subsample of a frustum's points, so an object's pixels
//! can be a sparse grid with gaps between them, and a stray reading of the
//! table beside a flat object among them. The pixels are closed over gaps up
//! to [`CLOSING_RADIUS_PIXELS`] wide first (`closed_over_gaps`), and a step
//! out that comes back into them within [`MAX_LOOK_OUT_PIXELS`] crossed a
//! wider gap, not the outline, and does not count: counted, the gaps of a
//! phone half hidden behind a bottle made its outline 4% occluded instead of
//! 33%, and its seen top was taken for its footprint (seed 6125 of the
//! occluded trials).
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
    let (mut outline, mut occluded) = (0usize, 0usize);
    for_each_outline_step(depth, pixels, |hidden| {
        outline += 1;
        occluded += usize::from(hidden);
    });
    (outline > 0).then(|| occluded as f64 / outline as f64)
}

/// Calls `step` with whether the step is occluded, for every outline step
/// that counts of `pixels` closed over their gaps ([`closed_over_gaps`]).
fn for_each_outline_step(depth: &DepthImage, pixels: &[(u32, u32)], mut step: impl FnMut(bool)) {
    let (width, height) = (depth.width(), depth.height());
    let index = |u: u32, v: u32| v as usize * width as usize + u as usize;
    let (inside, pixels) = closed_over_gaps(pixels, width, height);
    let in_image = |(x, y): (i64, i64)| x >= 0 && y >= 0 && x < i64::from(width) && y < i64::from(height);
    for &(u, v) in &pixels {
        let own = f64::from(depth.get(u, v));
        if own <= 0.0 || !own.is_finite() {
            continue;
        }
        for (du, dv) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
            let first = (i64::from(u) + du, i64::from(v) + dv);
            // The image's edge cuts the object as an occluder does.
            if !in_image(first) {
                step(true);
                continue;
            }
            // Out to the first step in depth, past the object's own surface left out of its pixels;
            // a walk that comes back into the pixels crossed a gap in them, not the outline.
            let mut seen_reading = false;
            let mut nearer = None;
            for k in 1..=i64::from(MAX_LOOK_OUT_PIXELS) {
                let (x, y) = (i64::from(u) + du * k, i64::from(v) + dv * k);
                if !in_image((x, y)) {
                    break;
                }
                let (x, y) = (x as u32, y as u32);
                if inside[index(x, y)] {
                    seen_reading = false;
                    break;
                }
                let d = f64::from(depth.get(x, y));
                if d > 0.0 && d.is_finite() {
                    seen_reading = true;
                    if (d - own).abs() > OCCLUDER_NEARER_M {
                        nearer = Some(d < own);
                        break;
                    }
                }
            }
            if seen_reading {
                step(nearer == Some(true));
            }
        }
    }
}

/// [`occluded_outline_fraction`] closes an object's pixels over gaps up to
/// this many pixels wide before it walks their outline.
pub const CLOSING_RADIUS_PIXELS: u32 = 2;

/// The mask of `pixels` (within the `width` x `height` image) closed over
/// gaps, and its pixels row by row: every pixel of theirs, and every other
/// pixel whose (2r + 1)-square window (r = [`CLOSING_RADIUS_PIXELS`]) lies
/// wholly within their dilation by that window (a morphological closing, by
/// summed-area tables over their bounding box). RCV's subsample leaves the gaps; a stray
/// reading of the table it kept beyond a flat object's far edge then looked
/// back across a gap at the object's own top, nearer than itself, and an
/// unhidden phone's outline counted 15% occluded (seed 8354 of the trials).
fn closed_over_gaps(pixels: &[(u32, u32)], width: u32, height: u32) -> (Vec<bool>, Vec<(u32, u32)>) {
    let mut inside = vec![false; width as usize * height as usize];
    let kept: Vec<(u32, u32)> = pixels.iter().copied().filter(|(u, v)| *u < width && *v < height).collect();
    let (Some(u_min), Some(u_max), Some(v_min), Some(v_max)) = (
        kept.iter().map(|p| p.0).min(),
        kept.iter().map(|p| p.0).max(),
        kept.iter().map(|p| p.1).min(),
        kept.iter().map(|p| p.1).max(),
    ) else {
        return (inside, kept);
    };
    let r = CLOSING_RADIUS_PIXELS as usize;
    // A local grid around the pixels, 2r wider each side, clipped to the image.
    let (x0, y0) = ((u_min as usize).saturating_sub(2 * r), (v_min as usize).saturating_sub(2 * r));
    let (x1, y1) = ((u_max as usize + 2 * r).min(width as usize - 1), (v_max as usize + 2 * r).min(height as usize - 1));
    let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
    let mut set = vec![0u32; w * h];
    for &(u, v) in &kept {
        set[(v as usize - y0) * w + (u as usize - x0)] = 1;
    }
    // The number of set cells in the window of radius r about (x, y), and whether the window lies in the grid.
    let window = |table: &[u32], x: usize, y: usize| -> (u32, bool) {
        let whole = x >= r && y >= r && x + r < w && y + r < h;
        let (xa, ya, xb, yb) = (x.saturating_sub(r), y.saturating_sub(r), (x + r).min(w - 1), (y + r).min(h - 1));
        let at = |x: usize, y: usize| table[y * (w + 1) + x];
        (at(xb + 1, yb + 1) + at(xa, ya) - at(xa, yb + 1) - at(xb + 1, ya), whole)
    };
    let summed = |cells: &[u32]| {
        let mut table = vec![0u32; (w + 1) * (h + 1)];
        for y in 0..h {
            for x in 0..w {
                table[(y + 1) * (w + 1) + x + 1] = cells[y * w + x] + table[y * (w + 1) + x + 1] + table[(y + 1) * (w + 1) + x] - table[y * (w + 1) + x];
            }
        }
        table
    };
    let of_set = summed(&set);
    let dilated: Vec<u32> = (0..w * h).map(|i| u32::from(window(&of_set, i % w, i / w).0 > 0)).collect();
    let of_dilated = summed(&dilated);
    let full = ((2 * r + 1) * (2 * r + 1)) as u32;
    let mut closed = Vec::with_capacity(kept.len());
    for y in 0..h {
        for x in 0..w {
            let (count, whole) = window(&of_dilated, x, y);
            if set[y * w + x] == 1 || (whole && count == full) {
                let (u, v) = ((x + x0) as u32, (y + y0) as u32);
                inside[v as usize * width as usize + u as usize] = true;
                closed.push((u, v));
            }
        }
    }
    (inside, closed)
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
    fn the_gaps_of_a_sparse_subsample_of_the_pixels_are_not_outline() {
        let (mut depth, pixels) = scene();
        cover_right_side(&mut depth);
        let whole: Vec<(u32, u32)> = pixels.iter().copied().filter(|&(u, _)| u < 17).collect();
        let sparse: Vec<(u32, u32)> = whole.iter().copied().filter(|&(u, v)| (u + v) % 2 == 0).collect();
        // The sparse set's outline is its border pixels': a quarter to a third of it borders the occluder, as the whole set's does.
        let (of_whole, of_sparse) = (occluded_outline_fraction(&depth, &whole).expect("an outline"), occluded_outline_fraction(&depth, &sparse).expect("an outline"));
        assert!((of_sparse - of_whole).abs() < 0.05, "{of_sparse} against {of_whole}");
        // In the open, no step of the sparse set is occluded.
        let (open, _) = scene();
        assert_eq!(occluded_outline_fraction(&open, &sparse), Some(0.0));
    }

    #[test]
    fn a_stray_reading_of_the_table_beside_a_sparse_object_does_not_take_it_for_an_occluder() {
        let (depth, pixels) = scene();
        let mut sparse: Vec<(u32, u32)> = pixels.into_iter().filter(|&(u, v)| (u + v) % 2 == 0).collect();
        // The table just over the object's top row, over a pixel of the object the subsample left out.
        assert!(!sparse.contains(&(15, 10)));
        sparse.push((15, 9));
        assert_eq!(occluded_outline_fraction(&depth, &sparse), Some(0.0));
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
