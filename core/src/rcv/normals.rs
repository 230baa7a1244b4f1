//! Per-point surface normals by k-nearest-neighbour PCA (input of the
//! normal-vector projection axes, thesis 5.2.4).
//!
//! For every point the `k` nearest points of the cloud (the point itself
//! included, as in Open3D's KNN search) are found with a k-d tree
//! ([`kiddo::ImmutableKdTree`], which, unlike kiddo's mutable tree, accepts any
//! number of points sharing a coordinate, as depth-image clouds and sampled
//! planes do). The normal is the eigenvector of the smallest eigenvalue of the
//! neighbourhood's covariance (computed in double precision), made unit and
//! oriented towards a viewpoint (the camera centre by default).
//!
//! Speed: the tree stores single-precision coordinates relative to the cloud's
//! minimum corner (neighbour selection needs no more), points are queried in
//! Morton order, and the 3x3 eigenproblem is solved in closed form with an
//! iterative fallback; buffers are reused across points (kiddo's query still
//! returns one small vector per point). About 10-15 ms for 5,000 points with
//! k = 30 on one core (`tests::timing`).
//!
//! # Zero normals
//!
//! A point gets the zero vector instead of a unit normal when
//! - its coordinates are not finite (NaN or infinite, or beyond
//!   [`MAX_COORDINATE`]: such points are left out of the tree, so they are
//!   never anyone's neighbour either);
//! - fewer than [`MIN_NEIGHBOURS`] neighbours are available (`k < 3`, or fewer
//!   than 3 finite points in the whole cloud);
//! - its neighbourhood is degenerate: all neighbours coincide (largest
//!   eigenvalue zero) or lie on one line (middle eigenvalue at most
//!   [`DEGENERATE_EIGEN_RATIO`] times the largest), where the normal is not
//!   defined.
//!
//! Callers (K-Means, [`super::kmeans`]) skip zero normals.

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};

/// Fewest neighbours (the point itself included) a normal is estimated from.
pub const MIN_NEIGHBOURS: usize = 3;

/// A neighbourhood whose middle covariance eigenvalue is at most this fraction
/// of the largest is taken as collinear: its normal is undefined (zero vector).
pub const DEGENERATE_EIGEN_RATIO: f64 = 1e-10;

/// Points with a coordinate beyond this magnitude (metres) are treated like
/// non-finite ones (the k-d tree holds single-precision coordinates).
pub const MAX_COORDINATE: f64 = 1e15;

/// Unit normals of `points` from their `k` nearest neighbours (the point
/// itself included), oriented towards the origin, i.e. towards the camera
/// centre when the points are in the camera frame.
///
/// Returns one vector per input point, in input order; see the module
/// documentation for the points that get a zero vector.
pub fn estimate_normals(points: &[Point3<f64>], k: usize) -> Vec<Vector3<f64>> {
    estimate_normals_towards(points, k, &Point3::origin())
}

/// Like [`estimate_normals`], with each normal `n` of a point `p` oriented so
/// that `n · (viewpoint - p) >= 0`. A normal exactly perpendicular to the line
/// of sight keeps a canonical sign: its largest-magnitude component positive.
pub fn estimate_normals_towards(
    points: &[Point3<f64>],
    k: usize,
    viewpoint: &Point3<f64>,
) -> Vec<Vector3<f64>> {
    estimate_sampled_normals_towards(points, k, viewpoint, usize::MAX)
}

/// Like [`estimate_normals_towards`], but estimates the normals of at most
/// `max_normals` points, every `ceil(n / max_normals)`-th finite point in input
/// order; the others get the zero vector. Neighbours are still searched among
/// all points, so each estimated normal is the same as with every point
/// estimated. The cost falls in proportion; the projection axes clustered from
/// fewer normals (thesis 5.2.4) are a little less accurate (see
/// [`super::projection_axes::AxisParams::max_normals`]).
pub fn estimate_sampled_normals_towards(
    points: &[Point3<f64>],
    k: usize,
    viewpoint: &Point3<f64>,
    max_normals: usize,
) -> Vec<Vector3<f64>> {
    estimate_sampled_normals_on_threads(points, k, viewpoint, max_normals, 1)
}

/// [`estimate_sampled_normals_towards`] with the neighbour queries shared
/// among `threads` threads (the calling one included); the normals are the
/// same for any thread count.
pub fn estimate_sampled_normals_on_threads(
    points: &[Point3<f64>],
    k: usize,
    viewpoint: &Point3<f64>,
    max_normals: usize,
    threads: usize,
) -> Vec<Vector3<f64>> {
    let mut normals = vec![Vector3::zeros(); points.len()];
    if k < MIN_NEIGHBOURS {
        return normals;
    }

    // Finite points only, with the index of each in the input.
    let mut finite: Vec<Vector3<f64>> = Vec::with_capacity(points.len());
    let mut input_index: Vec<usize> = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        if p.coords.iter().all(|c| c.abs() <= MAX_COORDINATE) {
            finite.push(p.coords);
            input_index.push(i);
        }
    }
    if finite.len() < MIN_NEIGHBOURS {
        return normals;
    }
    let Some(qty) = NonZero::new(k.min(finite.len())) else {
        return normals;
    };

    // The tree holds single-precision copies, relative to the cloud's
    // minimum corner: enough to pick neighbours (the covariance uses the
    // double-precision points) and faster to search.
    let lo = finite
        .iter()
        .fold(Vector3::repeat(f64::INFINITY), |m, p| m.inf(p));
    let tree_points: Vec<[f32; 3]> = finite
        .iter()
        .map(|p| {
            let d = p - lo;
            [d.x as f32, d.y as f32, d.z as f32]
        })
        .collect();
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(&tree_points);

    // Queries in Morton (Z-curve) order: successive queries visit the same
    // parts of the tree, which is kinder to the cache than scan order.
    let stride = finite.len().div_ceil(max_normals.max(1));
    let queries: Vec<usize> = morton_order(&finite, &lo).into_iter().filter(|i| i % stride == 0).collect();
    let estimate = |part: &[usize]| -> Vec<(usize, Vector3<f64>)> {
        // Neighbour coordinates, reused for every point of the part.
        let mut neighbourhood: Vec<Vector3<f64>> = Vec::with_capacity(qty.get());
        let mut found = Vec::with_capacity(part.len());
        for &i in part {
            // Unsorted (a heap): the covariance does not care about order.
            let nearest = tree.nearest_n_within::<SquaredEuclidean>(&tree_points[i], f32::INFINITY, qty, false);
            neighbourhood.clear();
            neighbourhood.extend(nearest.iter().filter_map(|nn| usize::try_from(nn.item).ok().and_then(|j| finite.get(j)).copied()));
            if neighbourhood.len() < MIN_NEIGHBOURS {
                continue;
            }
            if let Some(normal) = neighbourhood_normal(&neighbourhood) {
                found.push((i, orient(normal, &(viewpoint.coords - finite[i]))));
            }
        }
        found
    };
    let threads = threads.min(queries.len().div_ceil(MIN_QUERIES_PER_THREAD));
    let parts = crate::parallel::map_chunks(&queries, threads, |_, part| estimate(part));
    for (i, normal) in parts.into_iter().flatten() {
        normals[input_index[i]] = normal;
    }
    normals
}

/// Fewest neighbour queries worth a thread of their own.
const MIN_QUERIES_PER_THREAD: usize = 256;

/// Indices of `points` sorted by their Morton code (10 bits per axis over the
/// points' bounding box, whose minimum corner is `lo`).
fn morton_order(points: &[Vector3<f64>], lo: &Vector3<f64>) -> Vec<usize> {
    let hi = points
        .iter()
        .fold(Vector3::repeat(f64::NEG_INFINITY), |m, p| m.sup(p));
    let extent = (hi - lo).max();
    let scale = if extent > 0.0 { 1023.0 / extent } else { 0.0 };
    // Spreads the low 10 bits of `v` to every third bit.
    let spread = |v: u64| {
        let mut x = v & 0x3ff;
        x = (x | (x << 16)) & 0x0300_00ff;
        x = (x | (x << 8)) & 0x0300_f00f;
        x = (x | (x << 4)) & 0x030c_30c3;
        (x | (x << 2)) & 0x0924_9249
    };
    let mut keyed: Vec<(u64, usize)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let c = (p - lo) * scale;
            let code = spread(c.x as u64) | (spread(c.y as u64) << 1) | (spread(c.z as u64) << 2);
            (code, i)
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// Flips each non-zero normal so that `n · (viewpoint - p) >= 0`, with the
/// same tie rule as [`estimate_normals_towards`]. `normals` and `points` are
/// paired by index (extra entries of the longer slice are left alone).
pub fn orient_towards(
    normals: &mut [Vector3<f64>],
    points: &[Point3<f64>],
    viewpoint: &Point3<f64>,
) {
    for (n, p) in normals.iter_mut().zip(points) {
        if *n != Vector3::zeros() {
            *n = orient(*n, &(viewpoint - p));
        }
    }
}

/// Unit normal of a neighbourhood (at least 3 points): the eigenvector of the
/// smallest eigenvalue of its covariance; `None` when degenerate.
fn neighbourhood_normal(neighbourhood: &[Vector3<f64>]) -> Option<Vector3<f64>> {
    // Two passes (mean, then centred sums): points far from the origin with
    // millimetre neighbourhoods would lose precision in one-pass sums.
    let inv_n = 1.0 / neighbourhood.len() as f64;
    let mean = neighbourhood
        .iter()
        .fold(Vector3::zeros(), |acc, q| acc + q)
        * inv_n;
    let (mut xx, mut xy, mut xz, mut yy, mut yz, mut zz) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for q in neighbourhood {
        let d = q - mean;
        xx += d.x * d.x;
        xy += d.x * d.y;
        xz += d.x * d.z;
        yy += d.y * d.y;
        yz += d.y * d.z;
        zz += d.z * d.z;
    }
    let cov = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
    // Scaled to a largest entry of 1, so that the thresholds are relative.
    let scale = cov.amax();
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    smallest_eigenvector(&(cov / scale))
}

/// Unit eigenvector of the smallest eigenvalue of a symmetric positive
/// semi-definite matrix with largest entry 1; `None` when the middle
/// eigenvalue is at most [`DEGENERATE_EIGEN_RATIO`] times the largest.
///
/// Closed form (trigonometric eigenvalues, eigenvector as the longest cross
/// product of two rows of `A - λ_min I`), several times faster than the
/// iterative [`SymmetricEigen`], which is used instead when the smallest
/// eigenvalue is close to the middle one (where the cross products lose
/// accuracy).
fn smallest_eigenvector(a: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let (a00, a01, a02, a11, a12, a22) = (
        a[(0, 0)],
        a[(0, 1)],
        a[(0, 2)],
        a[(1, 1)],
        a[(1, 2)],
        a[(2, 2)],
    );
    let q = (a00 + a11 + a22) / 3.0;
    let p1 = a01 * a01 + a02 * a02 + a12 * a12;
    let p2 = (a00 - q).powi(2) + (a11 - q).powi(2) + (a22 - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if p > 1e-9 {
        let b = (a - Matrix3::from_diagonal_element(q)) / p;
        let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        let largest = q + 2.0 * p * phi.cos();
        let smallest = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
        let middle = 3.0 * q - largest - smallest;
        if largest <= 0.0 || middle <= DEGENERATE_EIGEN_RATIO * largest {
            return None;
        }
        if middle - smallest > 1e-4 * largest {
            let m = a - Matrix3::from_diagonal_element(smallest);
            let (r0, r1, r2) = (
                m.row(0).transpose(),
                m.row(1).transpose(),
                m.row(2).transpose(),
            );
            let candidates = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
            let (best, norm2) = candidates.iter().map(|c| (c, c.norm_squared())).fold(
                (&candidates[0], -1.0),
                |acc, x| if x.1 > acc.1 { x } else { acc },
            );
            if norm2 > 1e-20 {
                return Some(best / norm2.sqrt());
            }
        }
    }
    // Close or equal eigenvalues: iterative solver.
    let eig = SymmetricEigen::new(*a);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let (smallest, middle, largest) = (
        order[0],
        eig.eigenvalues[order[1]],
        eig.eigenvalues[order[2]],
    );
    if largest.is_nan() || largest <= 0.0 || middle <= DEGENERATE_EIGEN_RATIO * largest {
        return None;
    }
    let normal = eig.eigenvectors.column(smallest).into_owned();
    let norm = normal.norm();
    (norm.is_finite() && norm > 0.0).then(|| normal / norm)
}

/// `normal` or its opposite, whichever has a non-negative dot product with
/// `towards`; ties go to the largest-magnitude component being positive.
fn orient(normal: Vector3<f64>, towards: &Vector3<f64>) -> Vector3<f64> {
    let dot = normal.dot(towards);
    if dot > 0.0 {
        normal
    } else if dot < 0.0 {
        -normal
    } else {
        canonical_sign(normal)
    }
}

/// `v` or `-v`, whichever has its largest-magnitude component positive
/// (the first such component on ties).
pub(crate) fn canonical_sign(v: Vector3<f64>) -> Vector3<f64> {
    let i = v.iamax();
    if v[i] < 0.0 { -v } else { v }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
        // Box-Muller.
        let u1: f64 = rng.random::<f64>().max(1e-300);
        let u2: f64 = rng.random();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        (a.dot(b) / (a.norm() * b.norm()))
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees()
    }

    /// Random points on the plane through `centre` with unit normal `normal`,
    /// within a square of half-side `half`, with Gaussian noise of `sigma`
    /// along the normal.
    fn plane_points(
        rng: &mut ChaCha8Rng,
        centre: Point3<f64>,
        normal: Vector3<f64>,
        half: f64,
        count: usize,
        sigma: f64,
    ) -> Vec<Point3<f64>> {
        let n = normal.normalize();
        let u = n.cross(&Vector3::new(0.3, -0.2, 0.9)).normalize();
        let v = n.cross(&u);
        (0..count)
            .map(|_| {
                let a = rng.random_range(-half..half);
                let b = rng.random_range(-half..half);
                centre + u * a + v * b + n * (sigma * gaussian(rng))
            })
            .collect()
    }

    #[test]
    fn noise_free_plane_normals_equal_the_plane_normal() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let normal = Vector3::new(0.2, -0.5, -1.0).normalize();
        let points = plane_points(
            &mut rng,
            Point3::new(0.1, 0.05, 0.8),
            normal,
            0.1,
            2000,
            0.0,
        );
        let normals = estimate_normals(&points, 20);
        assert_eq!(normals.len(), points.len());
        for n in &normals {
            // `normal` faces the camera at the origin (normal · p < 0).
            assert!((n.norm() - 1.0).abs() < 1e-9);
            assert!((n - normal).norm() < 1e-6, "normal {n:?} vs {normal:?}");
        }
    }

    #[test]
    fn axis_aligned_grid_plane_with_shared_coordinates() {
        // Every point has z = 0.5 and x, y on a grid: many equal coordinates.
        let points: Vec<Point3<f64>> = (0..60)
            .flat_map(|i| {
                (0..60).map(move |j| Point3::new(i as f64 * 0.002, j as f64 * 0.002, 0.5))
            })
            .collect();
        let normals = estimate_normals(&points, 12);
        for n in &normals {
            assert!((n - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9, "{n:?}");
        }
    }

    #[test]
    fn noisy_plane_normals_within_a_few_degrees() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let normal = Vector3::new(0.0, 0.3, -1.0).normalize();
        // 5000 points on a 20 cm square: spacing ~3 mm; noise 0.3 mm.
        let points = plane_points(
            &mut rng,
            Point3::new(0.0, 0.0, 1.0),
            normal,
            0.1,
            5000,
            3e-4,
        );
        let normals = estimate_normals(&points, 30);
        let angles: Vec<f64> = normals.iter().map(|n| angle_deg(n, &normal)).collect();
        let mean = angles.iter().sum::<f64>() / angles.len() as f64;
        let worst = angles.iter().cloned().fold(0.0, f64::max);
        assert!(mean < 3.0, "mean error {mean} deg");
        assert!(worst < 12.0, "worst error {worst} deg");
    }

    #[test]
    fn sphere_normals_point_radially() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let centre = Point3::new(0.05, -0.02, 0.6);
        let radius = 0.05;
        let points: Vec<Point3<f64>> = (0..8000)
            .map(|_| {
                let d = Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng))
                    .normalize();
                centre + d * radius
            })
            .collect();
        // Orient outwards: viewpoint far away would not do for the far side,
        // so orient towards the centre and compare with the inward radial.
        let normals = estimate_normals_towards(&points, 15, &centre);
        let angles: Vec<f64> = points
            .iter()
            .zip(&normals)
            .map(|(p, n)| angle_deg(n, &(centre - p)))
            .collect();
        let mean = angles.iter().sum::<f64>() / angles.len() as f64;
        let worst = angles.iter().cloned().fold(0.0, f64::max);
        // Irregular random sampling shifts a neighbourhood's centroid off its
        // point: a small bias that grows with the neighbourhood's size.
        assert!(mean < 1.0, "mean radial error {mean} deg");
        assert!(worst < 5.0, "worst radial error {worst} deg");
    }

    #[test]
    fn normals_are_the_same_on_any_thread_count_and_match_a_brute_force_search() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let centre = Point3::new(0.02, 0.01, 0.7);
        let points: Vec<Point3<f64>> = (0..1500)
            .map(|_| centre + Vector3::new(gaussian(&mut rng), gaussian(&mut rng), 0.3 * gaussian(&mut rng)).normalize() * 0.05)
            .collect();
        let one = estimate_sampled_normals_on_threads(&points, 16, &Point3::origin(), 1000, 1);
        for threads in [2, 3, 8] {
            assert_eq!(estimate_sampled_normals_on_threads(&points, 16, &Point3::origin(), 1000, threads), one, "{threads} threads");
        }
        // The second method: every distance computed, the 16 nearest taken.
        for (i, p) in points.iter().enumerate().step_by(2) {
            let mut by_distance: Vec<(f64, usize)> = points.iter().enumerate().map(|(j, q)| ((q - p).norm_squared(), j)).collect();
            by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
            let neighbourhood: Vec<Vector3<f64>> = by_distance[..16].iter().map(|&(_, j)| points[j].coords).collect();
            let expected = orient(neighbourhood_normal(&neighbourhood).expect("a normal"), &(-p.coords));
            assert!((one[i] - expected).norm() < 1e-9, "point {i}: {:?} vs {expected:?}", one[i]);
        }
    }

    #[test]
    fn sampled_normals_are_the_full_estimate_at_every_strideth_point() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let centre = Point3::new(0.0, 0.0, 0.6);
        let points: Vec<Point3<f64>> = (0..2500)
            .map(|_| centre + Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng)).normalize() * 0.04)
            .collect();
        let all = estimate_normals_towards(&points, 16, &centre);
        let sampled = estimate_sampled_normals_towards(&points, 16, &centre, 1000);
        // 2,500 points, at most 1,000 normals: every third point (834 of them).
        let estimated: Vec<usize> = (0..points.len()).filter(|&i| sampled[i] != Vector3::zeros()).collect();
        assert_eq!(estimated, (0..points.len()).step_by(3).collect::<Vec<_>>());
        for (i, (s, a)) in sampled.iter().zip(&all).enumerate() {
            if i % 3 == 0 {
                assert!((s - a).norm() < 1e-12, "point {i}: {s:?} vs {a:?}");
            }
        }
        // A limit above the cloud's size estimates every point.
        assert_eq!(estimate_sampled_normals_towards(&points, 16, &centre, 5000), all);
    }

    #[test]
    fn normals_are_oriented_towards_the_viewpoint() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let normal = Vector3::new(1.0, 0.0, 0.0);
        let points = plane_points(
            &mut rng,
            Point3::new(0.3, 0.0, 0.0),
            normal,
            0.05,
            500,
            1e-4,
        );
        for viewpoint in [Point3::new(1.0, 0.0, 0.0), Point3::new(-1.0, 0.2, 0.3)] {
            let normals = estimate_normals_towards(&points, 10, &viewpoint);
            for (p, n) in points.iter().zip(&normals) {
                assert!(n.dot(&(viewpoint - p)) > 0.0);
            }
        }
        // orient_towards flips a flipped set back.
        let mut normals = estimate_normals_towards(&points, 10, &Point3::new(1.0, 0.0, 0.0));
        orient_towards(&mut normals, &points, &Point3::new(-1.0, 0.0, 0.0));
        assert!(normals.iter().all(|n| n.x < 0.0));
    }

    #[test]
    fn nan_points_get_zero_normals_and_do_not_disturb_others() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let normal = Vector3::new(0.0, 0.0, -1.0);
        let mut points = plane_points(&mut rng, Point3::new(0.0, 0.0, 0.7), normal, 0.05, 800, 0.0);
        for i in (0..points.len()).step_by(7) {
            points[i] = if i % 2 == 0 {
                Point3::new(f64::NAN, 0.0, 0.0)
            } else {
                Point3::new(0.0, f64::INFINITY, f64::NAN)
            };
        }
        points[3] = Point3::new(1e300, 0.0, 0.7);
        let normals = estimate_normals(&points, 16);
        for (p, n) in points.iter().zip(&normals) {
            if p.coords.iter().all(|c| c.abs() <= MAX_COORDINATE) {
                assert!((n - normal).norm() < 1e-6);
            } else {
                assert_eq!(*n, Vector3::zeros());
            }
        }
    }

    #[test]
    fn empty_tiny_and_degenerate_inputs_give_zero_normals() {
        assert!(estimate_normals(&[], 30).is_empty());
        let two = [Point3::new(0.0, 0.0, 1.0), Point3::new(0.01, 0.0, 1.0)];
        assert_eq!(estimate_normals(&two, 30), vec![Vector3::zeros(); 2]);
        // k below 3.
        let tri = [
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(0.01, 0.0, 1.0),
            Point3::new(0.0, 0.01, 1.0),
        ];
        assert_eq!(estimate_normals(&tri, 2), vec![Vector3::zeros(); 3]);
        // Exactly three points: one plane.
        for n in estimate_normals(&tri, 30) {
            assert!((n - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
        }
        // Collinear points and coincident points: undefined normal.
        let line: Vec<Point3<f64>> = (0..50)
            .map(|i| Point3::new(i as f64 * 0.01, 0.0, 1.0))
            .collect();
        assert!(
            estimate_normals(&line, 10)
                .iter()
                .all(|n| *n == Vector3::zeros())
        );
        let same = vec![Point3::new(0.1, 0.2, 0.3); 40];
        assert!(
            estimate_normals(&same, 10)
                .iter()
                .all(|n| *n == Vector3::zeros())
        );
    }

    #[test]
    fn closed_form_eigenvector_matches_the_iterative_solver() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..500 {
            // Random rotation of a random spectrum, some nearly planar.
            let axis = Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng));
            let r = nalgebra::Rotation3::new(axis);
            let smallest = if rng.random::<bool>() {
                rng.random_range(0.0..1e-6)
            } else {
                rng.random_range(0.0..0.3)
            };
            let l = Vector3::new(
                smallest,
                rng.random_range(0.4..0.7),
                rng.random_range(0.7..1.0),
            );
            let m = r.matrix() * Matrix3::from_diagonal(&l) * r.matrix().transpose();
            let m = m / m.amax();
            let Some(n) = smallest_eigenvector(&m) else {
                panic!("no eigenvector for {m}");
            };
            let truth = r * Vector3::x();
            assert!(n.dot(&truth).abs() > 1.0 - 1e-10, "{n} vs {truth}");
        }
        // Isotropic, diagonal and rank-one matrices take the fallback path.
        assert!(smallest_eigenvector(&Matrix3::identity()).is_some());
        let diag = smallest_eigenvector(&Matrix3::from_diagonal(&Vector3::new(1.0, 0.5, 0.1)));
        assert!(diag.is_some_and(|n| n.z.abs() > 1.0 - 1e-12));
        let v = Vector3::new(0.6, 0.8, 0.0);
        assert!(smallest_eigenvector(&(v * v.transpose())).is_none());
    }

    /// Timing of `estimate_normals` (k = 30) on 5k and 20k points on a box
    /// surface: `cargo test --release -p handover-core --lib
    /// rcv::normals::tests::timing -- --ignored --nocapture`.
    #[test]
    #[ignore = "timing, run on demand in release"]
    fn timing() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        for count in [5_000usize, 20_000] {
            let points: Vec<Point3<f64>> = (0..count)
                .map(|_| {
                    let face = rng.random_range(0..6usize);
                    let mut c = [
                        rng.random_range(-0.05..0.05),
                        rng.random_range(-0.04..0.04),
                        rng.random_range(-0.1..0.1),
                    ];
                    let half = [0.05, 0.04, 0.1];
                    let axis = face / 2;
                    c[axis] = if face % 2 == 0 {
                        half[axis]
                    } else {
                        -half[axis]
                    };
                    Point3::new(c[0], c[1], c[2] + 0.8)
                })
                .collect();
            let mut times = Vec::new();
            for _ in 0..15 {
                let start = std::time::Instant::now();
                std::hint::black_box(estimate_normals(std::hint::black_box(&points), 30));
                times.push(start.elapsed().as_secs_f64() * 1e3);
            }
            times.sort_by(f64::total_cmp);
            println!(
                "estimate_normals: {count} points, k = 30: best {:.2} ms, median {:.2} ms",
                times[0],
                times[times.len() / 2]
            );
            let normals = estimate_normals(&points, 30);
            let mut times = Vec::new();
            for _ in 0..15 {
                let start = std::time::Instant::now();
                std::hint::black_box(crate::rcv::kmeans::cluster_directions(&normals, 3, 30, 0));
                times.push(start.elapsed().as_secs_f64() * 1e3);
            }
            times.sort_by(f64::total_cmp);
            println!(
                "cluster_directions: {count} normals, k = 3: best {:.2} ms, median {:.2} ms",
                times[0],
                times[times.len() / 2]
            );
        }
    }
}
