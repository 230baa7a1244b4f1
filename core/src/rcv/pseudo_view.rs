//! Step 2c of RCV (thesis 5.2.3): orthographic "pseudo-view" images of a set of
//! points expressed in a projection frame. The front view looks along axis 3,
//! the side view along axis 1; both put axis 2 on the image's vertical, so the
//! two views agree on one extent (the basis of the cross-view step).
//!
//! Each point is splatted as a square as large as its sample footprint (the
//! patch of surface one depth pixel covers, `z / f`), with a z-buffer keeping
//! the nearest; remaining pinholes are closed from their neighbours.

use image::RgbImage;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// How pseudo-views are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PseudoViewConfig {
    /// Width and height of a square view, pixels (SPEC: 160-320): the points'
    /// largest extent plus the margins spans this many pixels.
    pub image_size: u32,
    /// Empty border around the points, as a fraction of their largest extent.
    pub margin: f64,
    /// Fill small holes after splatting.
    pub close_holes: bool,
    /// **(decision)** Cut each view to the points' extent along its two axes
    /// plus the margin, rounded up to a multiple of this many pixels (the 2D
    /// detector's stride, so it needs no padding), instead of the square
    /// `image_size` view. The scale and every shown pixel stay those of the
    /// square view; only empty rows and columns go. A flat or long object's
    /// views then hold about half the pixels, and the detector's time follows
    /// its input's area. `None` keeps square views (SPEC 1.2c).
    pub crop_multiple: Option<u32>,
}

impl Default for PseudoViewConfig {
    fn default() -> Self {
        PseudoViewConfig { image_size: 160, margin: 0.1, close_holes: true, crop_multiple: Some(32) }
    }
}

/// Which of the two views.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViewKind {
    /// Looking along axis 3: image x = axis 1, image y = axis 2.
    Front,
    /// Looking along axis 1: image x = axis 3, image y = axis 2.
    Side,
}

impl ViewKind {
    /// The frame axes on the image's (horizontal, vertical, depth) directions.
    pub fn axes(self) -> (usize, usize, usize) {
        match self {
            ViewKind::Front => (0, 1, 2),
            ViewKind::Side => (2, 1, 0),
        }
    }
}

/// One rendered pseudo-view and its mapping between pixels and frame coordinates.
#[derive(Debug, Clone)]
pub struct PseudoView {
    /// Which view.
    pub kind: ViewKind,
    /// The image; empty pixels are black.
    pub image: RgbImage,
    /// For each pixel, the camera pixel its point came from.
    pub source_pixels: Vec<Option<(u32, u32)>>,
    /// Metres per pixel, the same in both views and on both image axes.
    pub metres_per_pixel: f64,
    /// Frame coordinate of the left edge (horizontal axis) and top edge (vertical axis).
    pub origin: (f64, f64),
}

impl PseudoView {
    /// The horizontal frame-coordinate range of pixel columns `[x_min, x_max)`.
    pub fn horizontal_range(&self, x_min: f64, x_max: f64) -> (f64, f64) {
        (self.origin.0 + x_min * self.metres_per_pixel, self.origin.0 + x_max * self.metres_per_pixel)
    }

    /// The vertical frame-coordinate range of pixel rows `[y_min, y_max)`.
    pub fn vertical_range(&self, y_min: f64, y_max: f64) -> (f64, f64) {
        (self.origin.1 + y_min * self.metres_per_pixel, self.origin.1 + y_max * self.metres_per_pixel)
    }

    /// The pixel coordinates (continuous) of a frame coordinate pair.
    pub fn to_pixel(&self, horizontal: f64, vertical: f64) -> (f64, f64) {
        ((horizontal - self.origin.0) / self.metres_per_pixel, (vertical - self.origin.1) / self.metres_per_pixel)
    }

    /// Number of pixels showing a point.
    pub fn filled_pixels(&self) -> usize {
        self.source_pixels.iter().filter(|s| s.is_some()).count()
    }
}

/// A point as the pseudo-view renderer takes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewPoint {
    /// Position in the projection frame, metres.
    pub position: Point3<f64>,
    /// Colour.
    pub color: [u8; 3],
    /// Camera pixel it came from.
    pub pixel: (u32, u32),
    /// Side of the surface patch it stands for, metres.
    pub footprint_m: f64,
}

/// Renders the front and side views of `points` (in the projection frame).
/// Returns `None` when there are no finite points.
pub fn render_pseudo_views(points: &[ViewPoint], config: &PseudoViewConfig) -> Option<[PseudoView; 2]> {
    let finite: Vec<&ViewPoint> = points.iter().filter(|p| p.position.iter().all(|c| c.is_finite())).collect();
    if finite.is_empty() {
        return None;
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &finite {
        for i in 0..3 {
            lo[i] = lo[i].min(p.position[i]);
            hi[i] = hi[i].max(p.position[i]);
        }
    }
    let extent = (0..3).map(|i| hi[i] - lo[i]).fold(0.0, f64::max).max(1e-3);
    let size = config.image_size.max(8);
    let metres_per_pixel = extent * (1.0 + 2.0 * config.margin) / f64::from(size);
    let margin_px = config.margin * extent / metres_per_pixel;
    // Pixels kept along an axis, and where they start in the square view (whole
    // pixels, so a cut view shows exactly what the square one shows there).
    let kept = |axis: usize| -> (u32, u32) {
        let Some(multiple) = config.crop_multiple.filter(|m| *m > 0) else {
            return (size, 0);
        };
        let needed = ((hi[axis] - lo[axis]) / metres_per_pixel + 2.0 * margin_px).ceil().max(1.0) as u32;
        let length = needed.div_ceil(multiple).saturating_mul(multiple).min(size);
        (length, (size - length) / 2)
    };
    let view = |kind: ViewKind| {
        let (h_axis, v_axis, d_axis) = kind.axes();
        let half = f64::from(size) / 2.0 * metres_per_pixel;
        let ((width, skip_x), (height, skip_y)) = (kept(h_axis), kept(v_axis));
        let origin = (
            (lo[h_axis] + hi[h_axis]) / 2.0 - half + f64::from(skip_x) * metres_per_pixel,
            (lo[v_axis] + hi[v_axis]) / 2.0 - half + f64::from(skip_y) * metres_per_pixel,
        );
        let (w, h) = (width as usize, height as usize);
        // Z-buffer pass: the nearest point per pixel (the first of equals).
        let mut depth = vec![f64::INFINITY; w * h];
        let mut nearest = vec![u32::MAX; w * h];
        for (k, p) in finite.iter().enumerate() {
            let x = (p.position[h_axis] - origin.0) / metres_per_pixel;
            let y = (p.position[v_axis] - origin.1) / metres_per_pixel;
            let d = p.position[d_axis];
            let splat = (p.footprint_m / metres_per_pixel).clamp(1.0, 9.0);
            let (x0, x1) = ((x - splat / 2.0).floor().max(0.0) as usize, ((x + splat / 2.0).ceil().max(0.0) as usize).min(w));
            let (y0, y1) = ((y - splat / 2.0).floor().max(0.0) as usize, ((y + splat / 2.0).ceil().max(0.0) as usize).min(h));
            for py in y0..y1 {
                let row = py * w;
                for i in row + x0..row + x1 {
                    if d < depth[i] {
                        depth[i] = d;
                        nearest[i] = k as u32;
                    }
                }
            }
        }
        let mut image = RgbImage::new(width, height);
        let mut source_pixels = vec![None; w * h];
        for ((i, &k), rgb) in nearest.iter().enumerate().zip(image.as_mut().chunks_exact_mut(3)) {
            if let Some(p) = finite.get(k as usize) {
                rgb.copy_from_slice(&p.color);
                source_pixels[i] = Some(p.pixel);
            }
        }
        if config.close_holes {
            close_pinholes(&mut image, &mut source_pixels, &depth);
        }
        PseudoView { kind, image, source_pixels, metres_per_pixel, origin }
    };
    Some([view(ViewKind::Front), view(ViewKind::Side)])
}

/// Fills empty pixels surrounded by filled ones (at least 5 of 8 neighbours)
/// with the nearest neighbour's colour and provenance.
fn close_pinholes(image: &mut RgbImage, sources: &mut [Option<(u32, u32)>], depth: &[f64]) {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let snapshot: Vec<Option<(u32, u32)>> = sources.to_vec();
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let i = y * w + x;
            if snapshot[i].is_some() {
                continue;
            }
            let mut filled = 0;
            let mut nearest: Option<usize> = None;
            for (dx, dy) in [(-1i64, -1i64), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let j = (y as i64 + dy) as usize * w + (x as i64 + dx) as usize;
                if snapshot[j].is_some() {
                    filled += 1;
                    if nearest.is_none_or(|k| depth[j] < depth[k]) {
                        nearest = Some(j);
                    }
                }
            }
            if let (true, Some(j)) = (filled >= 5, nearest) {
                let color = *image.get_pixel((j % w) as u32, (j / w) as u32);
                image.put_pixel(x as u32, y as u32, color);
                sources[i] = snapshot[j];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_box(half: [f64; 3], step: f64) -> Vec<ViewPoint> {
        // Points on the surface of an axis-aligned box in the projection frame.
        let mut points = Vec::new();
        let n: Vec<i64> = (0..3).map(|i| (2.0 * half[i] / step).round() as i64).collect();
        for i in 0..=n[0] {
            for j in 0..=n[1] {
                for k in 0..=n[2] {
                    let on_surface = i == 0 || j == 0 || k == 0 || i == n[0] || j == n[1] || k == n[2];
                    if on_surface {
                        let p = Point3::new(-half[0] + i as f64 * step, -half[1] + j as f64 * step, -half[2] + k as f64 * step);
                        points.push(ViewPoint { position: p, color: [200, 100, 50], pixel: (0, 0), footprint_m: step });
                    }
                }
            }
        }
        points
    }

    #[test]
    fn both_views_share_the_vertical_extent_and_scale() {
        let points = grid_box([0.05, 0.03, 0.02], 0.002);
        let [front, side] = render_pseudo_views(&points, &PseudoViewConfig::default()).expect("views");
        assert_eq!(front.metres_per_pixel, side.metres_per_pixel);
        assert_eq!(front.origin.1, side.origin.1, "same vertical mapping");
        // The filled rows of both views span the same vertical range.
        let rows = |v: &PseudoView| {
            let (w, h) = (v.image.width() as usize, v.image.height() as usize);
            let filled: Vec<usize> = (0..h).filter(|y| (0..w).any(|x| v.source_pixels[y * w + x].is_some())).collect();
            (filled[0], filled[filled.len() - 1])
        };
        assert_eq!(rows(&front), rows(&side));
        // Front shows axis 1 (10 cm) across, side shows axis 3 (4 cm) across.
        let cols = |v: &PseudoView| {
            let (w, h) = (v.image.width() as usize, v.image.height() as usize);
            (0..w).filter(|x| (0..h).any(|y| v.source_pixels[y * w + x].is_some())).count() as f64 * v.metres_per_pixel
        };
        assert!((cols(&front) - 0.10).abs() < 3.0 * front.metres_per_pixel + 0.002);
        assert!((cols(&side) - 0.04).abs() < 3.0 * side.metres_per_pixel + 0.002);
    }

    #[test]
    fn a_cut_view_shows_exactly_what_the_square_view_shows_there() {
        // A flat box, 10 x 6 x 2 cm: the largest extent (10 cm) spans the full
        // 160 px; margins of 10% of it (13.3 px) on each side.
        let points = grid_box([0.05, 0.03, 0.01], 0.002);
        let square_config = PseudoViewConfig { crop_multiple: None, ..PseudoViewConfig::default() };
        let square = render_pseudo_views(&points, &square_config).expect("views");
        let cut = render_pseudo_views(&points, &PseudoViewConfig::default()).expect("views");
        let mpp = square[0].metres_per_pixel;
        assert!((mpp - 0.10 * 1.2 / 160.0).abs() < 1e-9);
        // Front: 10 cm across (160 px), 6 cm (80 px) + margins = 106.7 px high -> 128.
        // Side: 2 cm (26.7 px) + margins = 53.3 px across -> 64, the same 128 high.
        assert_eq!(cut[0].image.dimensions(), (160, 128));
        assert_eq!(cut[1].image.dimensions(), (64, 128));
        for (s, c) in square.iter().zip(&cut) {
            assert_eq!(s.image.dimensions(), (160, 160));
            assert_eq!(c.metres_per_pixel, mpp, "same scale");
            let dx = ((c.origin.0 - s.origin.0) / mpp).round() as usize;
            let dy = ((c.origin.1 - s.origin.1) / mpp).round() as usize;
            assert!((c.origin.0 - s.origin.0 - dx as f64 * mpp).abs() < 1e-12, "whole-pixel offset");
            let (w, h) = (c.image.width() as usize, c.image.height() as usize);
            let mut differing = 0;
            for y in 0..h {
                for x in 0..w {
                    let same = c.source_pixels[y * w + x] == s.source_pixels[(y + dy) * 160 + x + dx]
                        && c.image.get_pixel(x as u32, y as u32) == s.image.get_pixel((x + dx) as u32, (y + dy) as u32);
                    differing += usize::from(!same);
                }
            }
            assert!(differing * 1000 <= w * h, "{differing} of {} pixels differ", w * h);
            // Nothing shown in the square view is lost.
            assert_eq!(c.filled_pixels(), s.filled_pixels());
        }
    }

    #[test]
    fn splats_leave_no_holes_on_a_densely_sampled_face() {
        let points = grid_box([0.05, 0.05, 0.05], 0.0025);
        let [front, _] = render_pseudo_views(&points, &PseudoViewConfig::default()).expect("views");
        let (x0, y0) = front.to_pixel(-0.045, -0.045);
        let (x1, y1) = front.to_pixel(0.045, 0.045);
        let s = front.image.width() as usize;
        for y in y0.ceil() as usize..y1.floor() as usize {
            for x in x0.ceil() as usize..x1.floor() as usize {
                assert!(front.source_pixels[y * s + x].is_some(), "hole at ({x},{y})");
            }
        }
    }

    #[test]
    fn no_finite_points_no_views() {
        let p = ViewPoint { position: Point3::new(f64::NAN, 0.0, 0.0), color: [0; 3], pixel: (0, 0), footprint_m: 0.001 };
        assert!(render_pseudo_views(&[p], &PseudoViewConfig::default()).is_none());
        assert!(render_pseudo_views(&[], &PseudoViewConfig::default()).is_none());
    }
}
