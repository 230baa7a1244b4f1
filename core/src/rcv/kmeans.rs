//! K-Means on directions (unit normals) where `n` and `-n` are the same
//! direction, for the normal-vector projection axes (thesis 5.2.4; SPEC 2a:
//! cluster sign-folded normals, k = 3).
//!
//! # Method: axial K-Means
//!
//! Rather than folding each normal into one hemisphere (which splits a cluster
//! lying across the fold's boundary, e.g. normals near the `x = 0` plane when
//! `x` is kept positive), the clustering works on axes directly ("diametrical
//! clustering"):
//! - the distance of a normal `n` to a centre `c` is `1 - (n · c)²`, the same for
//!   `n` and `-n` (assignment by largest `|n · c|`);
//! - a cluster's centre is the unit eigenvector of the largest eigenvalue of the
//!   members' outer-product sum `Σ n nᵀ`, the exact minimiser of the summed
//!   distance, whatever signs the members have.
//!
//! So each Lloyd step cannot increase the summed distance, and sign folding is
//! exact. Centres are reported with a canonical sign: their largest-magnitude
//! component positive.
//!
//! # Seeding
//!
//! k-means++ (D² sampling with the axial distance) from a ChaCha8 generator
//! seeded with `seed`, restarted [`RESTARTS`] times from the same stream, the
//! run with the smallest summed distance kept: the result depends only on the
//! inputs and `seed`. When fewer than `k` distinct directions exist (for
//! example all normals equal) fewer clusters are returned.

use nalgebra::{Matrix3, SymmetricEigen, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::normals::canonical_sign;

/// k-means++ restarts; the run with the smallest summed distance is kept.
pub const RESTARTS: usize = 4;

/// Normals shorter than this (or not finite) are ignored.
const MIN_NORM: f64 = 1e-9;

/// One cluster of directions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DirectionCluster {
    /// The cluster's axis, largest-magnitude component positive.
    pub direction: Unit<Vector3<f64>>,
    /// Number of normals assigned to the cluster.
    pub count: usize,
    /// `count` as a fraction of all non-zero normals, in `(0, 1]`.
    pub weight: f64,
    /// Mean `|n · direction|` of the members: 1 for a perfectly tight cluster.
    pub coherence: f64,
}

/// Clusters `normals` into at most `k` axial clusters (see the module
/// documentation), running at most `iterations` Lloyd steps per restart.
///
/// Zero, near-zero and non-finite normals are ignored; the others need not be
/// unit (they are normalised). Returns the non-empty clusters sorted by size,
/// largest first (ties: larger coherence first); empty when `k == 0` or no
/// normal is usable.
pub fn cluster_directions(
    normals: &[Vector3<f64>],
    k: usize,
    iterations: usize,
    seed: u64,
) -> Vec<DirectionCluster> {
    cluster_directions_on_threads(normals, k, iterations, seed, 1)
}

/// [`cluster_directions`] with the restarts shared among `threads` threads
/// (the calling one included): every restart is seeded first, in order from
/// the one generator, so the clusters are the same for any thread count.
pub fn cluster_directions_on_threads(
    normals: &[Vector3<f64>],
    k: usize,
    iterations: usize,
    seed: u64,
    threads: usize,
) -> Vec<DirectionCluster> {
    let units: Vec<Vector3<f64>> = normals
        .iter()
        .filter_map(|n| {
            let norm = n.norm();
            (norm.is_finite() && norm > MIN_NORM).then(|| n / norm)
        })
        .collect();
    if k == 0 || units.is_empty() {
        return Vec::new();
    }

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut scratch = vec![0.0f64; units.len()];
    let run_from = |mut centres: Vec<Vector3<f64>>| {
        let mut assignment = vec![0usize; units.len()];
        let cost = lloyd(&units, &mut centres, &mut assignment, iterations);
        (cost, centres, assignment)
    };
    // Every restart is seeded first, in order, so the runs do not depend on
    // how they are shared among threads.
    let seeds: Vec<Vec<Vector3<f64>>> = (0..RESTARTS).map(|_| seed_plus_plus(&units, k, &mut rng, &mut scratch)).collect();
    let runs = crate::parallel::map_chunks(&seeds, threads, |_, part| part.iter().cloned().map(&run_from).collect::<Vec<_>>());
    // The first run of least cost.
    let best = runs.into_iter().flatten().reduce(|kept, run| if run.0 < kept.0 { run } else { kept });
    let Some((_, mut centres, assignment)) = best else {
        return Vec::new();
    };
    trim_centres(&units, &mut centres, &assignment);

    let total = units.len() as f64;
    let mut clusters: Vec<DirectionCluster> = centres
        .iter()
        .enumerate()
        .filter_map(|(j, c)| {
            let (count, align) = units
                .iter()
                .zip(&assignment)
                .filter(|(_, a)| **a == j)
                .fold((0usize, 0.0f64), |(n, s), (u, _)| {
                    (n + 1, s + u.dot(c).abs())
                });
            (count > 0).then(|| DirectionCluster {
                direction: Unit::new_normalize(canonical_sign(*c)),
                count,
                weight: count as f64 / total,
                coherence: align / count as f64,
            })
        })
        .collect();
    clusters.sort_by(|a, b| {
        b.count
            .cmp(&a.count)
            .then(b.coherence.total_cmp(&a.coherence))
    });
    clusters
}

/// Members farther than this from their centre are left out of its trimmed re-estimate.
pub const TRIM_ANGLE_DEG: f64 = 10.0;

/// Re-estimates each centre from its members within [`TRIM_ANGLE_DEG`] of it,
/// twice. Normals estimated across an edge blend two faces and pull a plain
/// centre off the faces' true normal by a degree or more; the trimmed estimate
/// removes that bias (a refinement beyond the thesis' plain K-Means).
fn trim_centres(units: &[Vector3<f64>], centres: &mut [Vector3<f64>], assignment: &[usize]) {
    let cos_trim = TRIM_ANGLE_DEG.to_radians().cos();
    for _ in 0..2 {
        for (j, centre) in centres.iter_mut().enumerate() {
            let mut scatter = Matrix3::zeros();
            let mut members = 0;
            for (u, _) in units.iter().zip(assignment).filter(|(u, a)| **a == j && u.dot(centre).abs() >= cos_trim) {
                scatter += u * u.transpose();
                members += 1;
            }
            if members >= 3 {
                if let Some(axis) = principal_axis(&scatter) {
                    *centre = axis;
                }
            }
        }
    }
}

/// Axial distance `1 - (n · c)²`, in `[0, 1]`.
fn axial_distance(n: &Vector3<f64>, c: &Vector3<f64>) -> f64 {
    let d = n.dot(c);
    (1.0 - d * d).max(0.0)
}

/// k-means++ seeding with the axial distance; stops early when every normal
/// coincides with a chosen centre (fewer distinct directions than `k`).
fn seed_plus_plus(
    units: &[Vector3<f64>],
    k: usize,
    rng: &mut ChaCha8Rng,
    nearest: &mut [f64],
) -> Vec<Vector3<f64>> {
    let mut centres = Vec::with_capacity(k);
    let first = units[rng.random_range(0..units.len())];
    centres.push(first);
    for (d, u) in nearest.iter_mut().zip(units) {
        *d = axial_distance(u, &first);
    }
    while centres.len() < k {
        let total: f64 = nearest.iter().sum();
        if total.is_nan() || total <= 1e-15 {
            break;
        }
        let target = rng.random::<f64>() * total;
        let mut acc = 0.0;
        let mut pick = units.len() - 1;
        for (i, d) in nearest.iter().enumerate() {
            acc += d;
            if acc > target && *d > 0.0 {
                pick = i;
                break;
            }
        }
        // Rounding could leave `pick` on a zero-distance normal: take the
        // farthest normal instead.
        if nearest[pick] <= 0.0 {
            pick = argmax(nearest);
        }
        let c = units[pick];
        centres.push(c);
        for (d, u) in nearest.iter_mut().zip(units) {
            *d = d.min(axial_distance(u, &c));
        }
    }
    centres
}

/// Lloyd iterations; returns the summed axial distance of the final assignment.
fn lloyd(
    units: &[Vector3<f64>],
    centres: &mut [Vector3<f64>],
    assignment: &mut [usize],
    iterations: usize,
) -> f64 {
    let k = centres.len();
    let mut scatter = vec![Matrix3::<f64>::zeros(); k];
    let mut counts = vec![0usize; k];
    let mut cost = assign(units, centres, assignment);
    for _ in 0..iterations {
        scatter.iter_mut().for_each(|s| *s = Matrix3::zeros());
        counts.iter_mut().for_each(|c| *c = 0);
        for (u, &a) in units.iter().zip(assignment.iter()) {
            scatter[a] += u * u.transpose();
            counts[a] += 1;
        }
        for j in 0..k {
            if counts[j] == 0 {
                // Empty cluster: restart it on the worst-fitting normal.
                let worst = (0..units.len())
                    .max_by(|&a, &b| {
                        axial_distance(&units[a], &centres[assignment[a]])
                            .total_cmp(&axial_distance(&units[b], &centres[assignment[b]]))
                    })
                    .unwrap_or(0);
                centres[j] = units[worst];
                // So that another empty cluster picks a different normal.
                assignment[worst] = j;
            } else {
                centres[j] = principal_axis(&scatter[j]).unwrap_or(centres[j]);
            }
        }
        let previous = assignment.to_vec();
        cost = assign(units, centres, assignment);
        if previous == assignment {
            break;
        }
    }
    cost
}

/// Assigns each normal to the centre with the largest `|n · c|` (first on
/// ties); returns the summed axial distance.
fn assign(units: &[Vector3<f64>], centres: &[Vector3<f64>], assignment: &mut [usize]) -> f64 {
    let mut cost = 0.0;
    for (u, a) in units.iter().zip(assignment.iter_mut()) {
        let mut best = 0;
        let mut best_dist = f64::INFINITY;
        for (j, c) in centres.iter().enumerate() {
            let d = axial_distance(u, c);
            if d < best_dist {
                best_dist = d;
                best = j;
            }
        }
        *a = best;
        cost += best_dist;
    }
    cost
}

/// Unit eigenvector of the largest eigenvalue of a symmetric matrix.
pub(crate) fn principal_axis(m: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let eig = SymmetricEigen::new(*m);
    let i = eig.eigenvalues.imax();
    let v = eig.eigenvectors.column(i).into_owned();
    let norm = v.norm();
    (norm.is_finite() && norm > 0.0).then(|| v / norm)
}

fn argmax(values: &[f64]) -> usize {
    values
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::rcv::normals::estimate_normals_towards;
    use nalgebra::{Point3, Rotation3};

    /// Angle between two directions as lines (sign ignored), degrees.
    pub(crate) fn axial_angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        (a.dot(b).abs() / (a.norm() * b.norm()))
            .clamp(0.0, 1.0)
            .acos()
            .to_degrees()
    }

    /// Points on the surface of a box (all six faces, area-weighted) with the
    /// given half-extents, rotated by `rotation` and moved to `centre`.
    fn box_surface(
        seed: u64,
        half: Vector3<f64>,
        rotation: &Rotation3<f64>,
        centre: Point3<f64>,
        count: usize,
    ) -> Vec<Point3<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let areas = [half.y * half.z, half.x * half.z, half.x * half.y];
        let total: f64 = areas.iter().sum();
        (0..count)
            .map(|_| {
                let r = rng.random::<f64>() * total;
                let axis = if r < areas[0] {
                    0
                } else if r < areas[0] + areas[1] {
                    1
                } else {
                    2
                };
                let mut c = Vector3::new(
                    rng.random_range(-half.x..half.x),
                    rng.random_range(-half.y..half.y),
                    rng.random_range(-half.z..half.z),
                );
                c[axis] = if rng.random::<bool>() {
                    half[axis]
                } else {
                    -half[axis]
                };
                centre + rotation * c
            })
            .collect()
    }

    #[test]
    fn recovers_the_three_face_normals_of_a_rotated_box() {
        let rotation = Rotation3::from_euler_angles(0.4, -0.7, 1.1);
        let centre = Point3::new(0.05, 0.02, 0.9);
        let points = box_surface(11, Vector3::new(0.06, 0.04, 0.1), &rotation, centre, 6000);
        // Oriented towards the box centre: opposite faces get opposite signs,
        // which the axial distance folds.
        let normals = estimate_normals_towards(&points, 20, &centre);
        let clusters = cluster_directions(&normals, 3, 50, 7);
        assert_eq!(clusters.len(), 3);
        for axis in 0..3 {
            let truth = rotation * Vector3::ith(axis, 1.0);
            let best = clusters
                .iter()
                .map(|c| axial_angle_deg(&c.direction, &truth))
                .fold(f64::INFINITY, f64::min);
            assert!(best < 1.0, "axis {axis}: {best} deg");
        }
        // Sorted by size: the x-z faces (normal along the box's y) have the
        // largest area, the x-y faces the smallest.
        assert!(clusters.windows(2).all(|w| w[0].count >= w[1].count));
        assert!(axial_angle_deg(&clusters[0].direction, &(rotation * Vector3::y())) < 1.0);
        assert!(axial_angle_deg(&clusters[2].direction, &(rotation * Vector3::z())) < 1.0);
        let total: f64 = clusters.iter().map(|c| c.weight).sum();
        assert!((total - 1.0).abs() < 1e-12);
    }

    #[test]
    fn recovers_box_normals_for_many_rotations_and_seeds() {
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        for trial in 0..8u64 {
            let rotation = Rotation3::from_euler_angles(
                rng.random_range(-3.1..3.1),
                rng.random_range(-1.5..1.5),
                rng.random_range(-3.1..3.1),
            );
            let centre = Point3::new(0.0, 0.0, 0.8);
            let half = Vector3::new(0.05, 0.07, 0.03);
            let points = box_surface(200 + trial, half, &rotation, centre, 4000);
            let normals = estimate_normals_towards(&points, 20, &Point3::origin());
            let clusters = cluster_directions(&normals, 3, 50, trial);
            assert_eq!(clusters.len(), 3);
            for axis in 0..3 {
                let truth = rotation * Vector3::ith(axis, 1.0);
                let best = clusters
                    .iter()
                    .map(|c| axial_angle_deg(&c.direction, &truth))
                    .fold(f64::INFINITY, f64::min);
                assert!(best < 1.0, "trial {trial} axis {axis}: {best} deg");
            }
        }
    }

    #[test]
    fn exact_sign_folded_clusters_and_canonical_sign() {
        let rotation = Rotation3::from_euler_angles(-1.2, 0.3, 2.5);
        let axes: Vec<Vector3<f64>> = (0..3).map(|i| rotation * Vector3::ith(i, 1.0)).collect();
        let mut normals = Vec::new();
        for (i, a) in axes.iter().enumerate() {
            for j in 0..(100 * (i + 1)) {
                normals.push(if j % 2 == 0 { *a } else { -*a });
            }
        }
        normals.push(Vector3::zeros());
        normals.push(Vector3::new(f64::NAN, 0.0, 0.0));
        let clusters = cluster_directions(&normals, 3, 20, 1);
        assert_eq!(
            clusters.iter().map(|c| c.count).collect::<Vec<_>>(),
            vec![300, 200, 100]
        );
        for (c, truth) in clusters.iter().zip(axes.iter().rev()) {
            assert!(axial_angle_deg(&c.direction, truth) < 1e-6);
            assert!((c.coherence - 1.0).abs() < 1e-9);
            let i = c.direction.iamax();
            assert!(c.direction[i] > 0.0);
        }
    }

    #[test]
    fn deterministic_for_a_seed() {
        let rotation = Rotation3::from_euler_angles(0.1, 0.2, 0.3);
        let points = box_surface(
            3,
            Vector3::new(0.05, 0.05, 0.05),
            &rotation,
            Point3::new(0.0, 0.0, 1.0),
            2000,
        );
        let normals = estimate_normals_towards(&points, 15, &Point3::new(0.0, 0.0, 1.0));
        let a = cluster_directions(&normals, 3, 30, 42);
        let b = cluster_directions(&normals, 3, 30, 42);
        assert_eq!(a, b);
        // The restarts shared among threads give the same clusters.
        for threads in [2, 3, 4, 9] {
            assert_eq!(cluster_directions_on_threads(&normals, 3, 30, 42, threads), a, "{threads} threads");
        }
        // Also where restarts differ in cost (noisy normals of a sphere, 5 clusters).
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let scattered: Vec<Vector3<f64>> =
            (0..1500).map(|_| Vector3::new(rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5, rng.random::<f64>() - 0.5)).collect();
        let one = cluster_directions(&scattered, 5, 30, 7);
        assert_eq!(cluster_directions_on_threads(&scattered, 5, 30, 7, 2), one);
    }

    #[test]
    fn fewer_directions_than_k_and_degenerate_inputs() {
        let n = Vector3::new(0.0, -1.0, 0.0);
        let clusters = cluster_directions(&vec![n; 50], 3, 10, 0);
        assert_eq!(clusters.len(), 1);
        assert_eq!(clusters[0].count, 50);
        assert!((clusters[0].direction.into_inner() - Vector3::y()).norm() < 1e-12);
        assert!(cluster_directions(&[], 3, 10, 0).is_empty());
        assert!(cluster_directions(&[Vector3::zeros(); 5], 3, 10, 0).is_empty());
        assert!(cluster_directions(&[n; 5], 0, 10, 0).is_empty());
        // Two distinct axes, k = 3.
        let mut two = vec![Vector3::x(); 20];
        two.extend(vec![-Vector3::z(); 10]);
        let clusters = cluster_directions(&two, 3, 10, 5);
        assert_eq!(clusters.len(), 2);
        assert_eq!((clusters[0].count, clusters[1].count), (20, 10));
        // Zero iterations still gives the seeded assignment.
        assert_eq!(cluster_directions(&two, 2, 0, 5).len(), 2);
    }
}
