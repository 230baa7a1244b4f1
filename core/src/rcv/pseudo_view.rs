//! Step 2c of RCV (thesis 5.2.3): orthographic "pseudo-view" images of a set of
//! points expressed in a projection frame. The front view looks along axis 3,
//! the side view along axis 1; both put axis 2 on the image's vertical, so the
//! two views agree on one extent (the basis of the cross-view step).
//!
//! Each point is splatted as a square as large as its sample footprint (the
//! patch of surface one depth pixel covers, `z / f`), with a z-buffer keeping
//! the nearest; remaining pinholes are closed from their neighbours.

use image::{Rgb, RgbImage};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// How pseudo-views are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PseudoViewConfig {
    /// Width and height of both images, pixels (SPEC: 160-320).
    pub image_size: u32,
    /// Empty border around the points, as a fraction of their largest extent.
    pub margin: f64,
    /// Fill small holes after splatting.
    pub close_holes: bool,
}

impl Default for PseudoViewConfig {
    fn default() -> Self {
        PseudoViewConfig { image_size: 160, margin: 0.1, close_holes: true }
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
    let view = |kind: ViewKind| {
        let (h_axis, v_axis, d_axis) = kind.axes();
        let half = f64::from(size) / 2.0 * metres_per_pixel;
        let origin = ((lo[h_axis] + hi[h_axis]) / 2.0 - half, (lo[v_axis] + hi[v_axis]) / 2.0 - half);
        let n = size as usize * size as usize;
        let mut depth = vec![f64::INFINITY; n];
        let mut image = RgbImage::new(size, size);
        let mut source_pixels = vec![None; n];
        for p in &finite {
            let x = (p.position[h_axis] - origin.0) / metres_per_pixel;
            let y = (p.position[v_axis] - origin.1) / metres_per_pixel;
            let d = p.position[d_axis];
            let splat = (p.footprint_m / metres_per_pixel).clamp(1.0, 9.0);
            let (x0, x1) = ((x - splat / 2.0).floor().max(0.0) as i64, ((x + splat / 2.0).ceil() as i64).min(i64::from(size)));
            let (y0, y1) = ((y - splat / 2.0).floor().max(0.0) as i64, ((y + splat / 2.0).ceil() as i64).min(i64::from(size)));
            for py in y0..y1 {
                for px in x0..x1 {
                    let i = py as usize * size as usize + px as usize;
                    if d < depth[i] {
                        depth[i] = d;
                        image.put_pixel(px as u32, py as u32, Rgb(p.color));
                        source_pixels[i] = Some(p.pixel);
                    }
                }
            }
        }
        if config.close_holes {
            close_pinholes(&mut image, &mut source_pixels, &depth, size);
        }
        PseudoView { kind, image, source_pixels, metres_per_pixel, origin }
    };
    Some([view(ViewKind::Front), view(ViewKind::Side)])
}

/// Fills empty pixels surrounded by filled ones (at least 5 of 8 neighbours)
/// with the nearest neighbour's colour and provenance.
fn close_pinholes(image: &mut RgbImage, sources: &mut [Option<(u32, u32)>], depth: &[f64], size: u32) {
    let s = size as usize;
    let snapshot: Vec<Option<(u32, u32)>> = sources.to_vec();
    for y in 1..s.saturating_sub(1) {
        for x in 1..s.saturating_sub(1) {
            let i = y * s + x;
            if snapshot[i].is_some() {
                continue;
            }
            let mut filled = 0;
            let mut nearest: Option<usize> = None;
            for (dx, dy) in [(-1i64, -1i64), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let j = (y as i64 + dy) as usize * s + (x as i64 + dx) as usize;
                if snapshot[j].is_some() {
                    filled += 1;
                    if nearest.is_none_or(|k| depth[j] < depth[k]) {
                        nearest = Some(j);
                    }
                }
            }
            if let (true, Some(j)) = (filled >= 5, nearest) {
                let color = *image.get_pixel((j % s) as u32, (j / s) as u32);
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
            let s = v.image.width() as usize;
            let filled: Vec<usize> = (0..s).filter(|y| (0..s).any(|x| v.source_pixels[y * s + x].is_some())).collect();
            (filled[0], filled[filled.len() - 1])
        };
        assert_eq!(rows(&front), rows(&side));
        // Front shows axis 1 (10 cm) across, side shows axis 3 (4 cm) across.
        let cols = |v: &PseudoView| {
            let s = v.image.width() as usize;
            (0..s).filter(|x| (0..s).any(|y| v.source_pixels[y * s + x].is_some())).count() as f64 * v.metres_per_pixel
        };
        assert!((cols(&front) - 0.10).abs() < 3.0 * front.metres_per_pixel + 0.002);
        assert!((cols(&side) - 0.04).abs() < 3.0 * side.metres_per_pixel + 0.002);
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
