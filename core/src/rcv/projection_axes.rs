//! Choice of RCV's projection frame `R_n` (thesis 5.2.4, SPEC 1 step 2a).
//!
//! A frame is a rotation whose columns are the projection axes
//! `[axis1, axis2, axis3]`, expressed in the frame the points are given in
//! (called "camera" below). The front pseudo-view looks along axis 3 (image
//! plane axes 1, 2), the side view along axis 1 (image plane axes 3, 2); both
//! use axis 2 as the image's vertical.
//!
//! # Methods
//!
//! - [`AxisMethod::CameraAxes`]: the identity (the recursion's step 0).
//! - [`AxisMethod::NormalClusters`]: per-point normals clustered by axial
//!   K-Means ([`super::kmeans`], k = 3 by default); axis 1 is the centre of the
//!   largest cluster, axis 2 the next cluster's centre made orthogonal to it
//!   (Gram-Schmidt), axis 3 their cross product (SPEC 2a).
//! - [`AxisMethod::Pca`]: eigenvectors of the point covariance, largest
//!   eigenvalue first, axis 3 the cross product of the first two.
//!
//! # Canonical frame
//!
//! A method yields three orthonormal directions in preference order `d1, d2,
//! d3`, each defined only up to sign. They are made into one frame by:
//! - **With a gravity hint `g`** (the "down" direction in the points' frame,
//!   e.g. camera `+y` for a level camera): axis 2 is the `d_i` most aligned with
//!   `g` (largest `|d_i · g|`, earlier `d_i` on ties), signed so that
//!   `axis2 · g > 0`; of the two others, axis 3 is the one most aligned with the
//!   viewing direction `v` (the later one on ties), signed so that
//!   `axis3 · v >= 0` (pointing away from the camera); axis 1 = axis2 × axis3.
//!   Both pseudo-views are then upright, and the front view looks at the object
//!   roughly the way the camera does.
//! - **Without a hint**: the preference order is kept (axis 1 = `d1`, axis 2 =
//!   `d2`, axis 3 = axis1 × axis2); axis 2 is signed to point along camera `+y`
//!   (the image's downward direction), then axis 1 is flipped if needed so that
//!   axis 3 points away from the camera.
//!
//! The viewing direction `v` is the direction from the frame's origin (the
//! camera centre) to the centroid of the points, or `+z` when the centroid is
//! at the origin: so for points already centred in the previous step's frame,
//! "away from the camera" means along that frame's axis 3, which itself
//! pointed away from the camera. Sign ties (a dot product exactly 0) fall back
//! to the next camera axis in the order `+y`, `+z`, `+x`.
//!
//! Every returned frame is orthonormal and right-handed (determinant +1). The
//! gravity hint, like the normals, must be in the same frame as the points.
//!
//! # Fallbacks
//!
//! `NormalClusters` falls back to `Pca` when there are too few usable normals
//! or the clusters show no second direction at least
//! [`AxisParams::min_axis_separation_deg`] away from the first (e.g. a single
//! visible plane, all normals equal); `Pca` falls back to `CameraAxes` when
//! there are too few finite points or they are collinear or coincident. The
//! returned [`AxisChoice`] names the method actually used and why it differs.

use nalgebra::{Matrix3, Point3, Rotation3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

use super::kmeans::cluster_directions_on_threads;
use super::normals::estimate_normals;

/// How RCV chooses its projection axes (configuration; snake_case in files).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AxisMethod {
    /// The camera's own axes (identity frame).
    CameraAxes,
    /// K-Means clusters of the point normals (the thesis' choice after step 0).
    #[default]
    NormalClusters,
    /// Eigenvectors of the point covariance.
    Pca,
}

/// Tuning of [`projection_axes`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AxisParams {
    /// Number of K-Means clusters of the normals (SPEC decision: 3; at least
    /// 2 are used).
    pub clusters: usize,
    /// Most Lloyd iterations of K-Means.
    pub kmeans_iterations: usize,
    /// Seed of the K-Means initialisation.
    pub seed: u64,
    /// Neighbours per normal when [`projection_axes`] estimates the normals
    /// itself (an empty `normals` slice).
    pub normal_neighbours: usize,
    /// Most points whose normals RCV estimates for the clustering (evenly
    /// spread over the cloud; see
    /// [`super::normals::estimate_sampled_normals_towards`]): a knob that trades
    /// accuracy for time. **(decision)** 2,500, as many as RCV's capped cloud
    /// holds, so by default every point gets its normal. Measured with the
    /// simulator's labels on 100 scenes (seeds 500-599): 1,000 normals take
    /// 30% less time but lower mAP at 3D IoU 0.25 from 0.962 to 0.948 and at
    /// 0.5 from 0.654 to 0.640.
    pub max_normals: usize,
    /// Fewest finite points (for `Pca`) or usable normals (for
    /// `NormalClusters`) a method needs before it falls back.
    pub min_points: usize,
    /// Smallest angle, degrees, between the first cluster centre and a cluster
    /// taken as the second axis.
    pub min_axis_separation_deg: f64,
    /// Smallest fraction of the normals a cluster must hold to give the second
    /// axis.
    pub min_cluster_weight: f64,
    /// Threads the K-Means restarts may share (the result does not depend on
    /// it). Set by RCV at run time from its spare threads, never read from a
    /// configuration file.
    #[serde(skip, default = "one_thread")]
    pub threads: usize,
}

fn one_thread() -> usize {
    1
}

impl Default for AxisParams {
    fn default() -> Self {
        Self {
            clusters: 3,
            kmeans_iterations: 30,
            seed: 0,
            normal_neighbours: 30,
            max_normals: 2500,
            min_points: 10,
            min_axis_separation_deg: 30.0,
            min_cluster_weight: 0.02,
            threads: 1,
        }
    }
}

/// The chosen frame and how it was obtained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisChoice {
    /// Columns `[axis1, axis2, axis3]` in the points' frame; right-handed.
    pub rotation: Rotation3<f64>,
    /// The method that produced `rotation` (differs from the requested one
    /// after a fallback).
    pub method_used: AxisMethod,
    /// Why the requested method was not used, if it was not.
    pub fallback_reason: Option<String>,
}

/// Chooses the projection frame for `points` with `method` (see the module
/// documentation for the canonical frame and the fallbacks).
///
/// `normals` are the points' normals for `NormalClusters` (zero vectors are
/// ignored; orientation does not matter); when it is empty they are estimated
/// from `points` with [`AxisParams::normal_neighbours`] neighbours. It is not
/// used by the other methods. `gravity_hint_in_camera` is the "down" direction
/// in the points' frame, if known.
pub fn projection_axes(
    method: AxisMethod,
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    gravity_hint_in_camera: Option<Vector3<f64>>,
    params: &AxisParams,
) -> AxisChoice {
    let gravity = gravity_hint_in_camera
        .filter(|g| g.iter().all(|c| c.is_finite()) && g.norm() > 1e-12)
        .map(|g| g.normalize());
    let view = viewing_direction(points);
    let canonical = |d: [Vector3<f64>; 3]| canonical_frame(d, gravity.as_ref(), &view);

    match method {
        AxisMethod::CameraAxes => AxisChoice {
            rotation: Rotation3::identity(),
            method_used: AxisMethod::CameraAxes,
            fallback_reason: None,
        },
        AxisMethod::Pca => match pca_directions(points, params.min_points) {
            Ok(d) => AxisChoice {
                rotation: canonical(d),
                method_used: AxisMethod::Pca,
                fallback_reason: None,
            },
            Err(reason) => camera_fallback(reason),
        },
        AxisMethod::NormalClusters => {
            let estimated;
            let normals = if normals.is_empty() {
                estimated = estimate_normals(points, params.normal_neighbours);
                &estimated[..]
            } else {
                normals
            };
            match cluster_frame(normals, params) {
                Ok(d) => AxisChoice {
                    rotation: canonical(d),
                    method_used: AxisMethod::NormalClusters,
                    fallback_reason: None,
                },
                Err(reason) => match pca_directions(points, params.min_points) {
                    Ok(d) => AxisChoice {
                        rotation: canonical(d),
                        method_used: AxisMethod::Pca,
                        fallback_reason: Some(format!("normal clusters: {reason}; used PCA")),
                    },
                    Err(pca_reason) => {
                        camera_fallback(format!("normal clusters: {reason}; PCA: {pca_reason}"))
                    }
                },
            }
        }
    }
}

/// Largest angle, degrees, between corresponding axes of two frames, each
/// axis compared up to sign (`0` for equal frames, at most `90`): a measure of
/// how much the projection axes changed between recursion steps.
pub fn axis_change_deg(previous: &Rotation3<f64>, current: &Rotation3<f64>) -> f64 {
    (0..3)
        .map(|i| {
            let a = previous.matrix().column(i);
            let b = current.matrix().column(i);
            a.dot(&b).abs().clamp(0.0, 1.0).acos().to_degrees()
        })
        .fold(0.0, f64::max)
}

fn camera_fallback(reason: String) -> AxisChoice {
    AxisChoice {
        rotation: Rotation3::identity(),
        method_used: AxisMethod::CameraAxes,
        fallback_reason: Some(format!("{reason}; used camera axes")),
    }
}

/// Direction from the frame origin to the centroid of the finite points, `+z`
/// when undefined.
fn viewing_direction(points: &[Point3<f64>]) -> Vector3<f64> {
    let (sum, count) = finite(points).fold((Vector3::zeros(), 0usize), |(s, n), p| {
        (s + p.coords, n + 1)
    });
    if count == 0 {
        return Vector3::z();
    }
    let centroid = sum / count as f64;
    let norm = centroid.norm();
    if norm.is_finite() && norm > 1e-9 {
        centroid / norm
    } else {
        Vector3::z()
    }
}

fn finite(points: &[Point3<f64>]) -> impl Iterator<Item = &Point3<f64>> {
    points
        .iter()
        .filter(|p| p.coords.iter().all(|c| c.is_finite()))
}

/// Orthonormal directions from the normal clusters, dominant first.
fn cluster_frame(
    normals: &[Vector3<f64>],
    params: &AxisParams,
) -> Result<[Vector3<f64>; 3], String> {
    let usable = normals
        .iter()
        .filter(|n| n.iter().all(|c| c.is_finite()) && n.norm() > 1e-9)
        .count();
    let needed = params.min_points.max(3);
    if usable < needed {
        return Err(format!("{usable} usable normals, fewer than {needed}"));
    }
    let clusters = cluster_directions_on_threads(
        normals,
        params.clusters.max(2),
        params.kmeans_iterations,
        params.seed,
        params.threads,
    );
    let Some(first) = clusters.first() else {
        return Err("no cluster".to_owned());
    };
    let d1 = first.direction.into_inner();
    let max_cos = params.min_axis_separation_deg.to_radians().cos();
    let second = clusters[1..]
        .iter()
        .find(|c| c.weight >= params.min_cluster_weight && c.direction.dot(&d1).abs() <= max_cos);
    let Some(second) = second else {
        return Err(format!(
            "no second normal direction at least {} deg from the dominant one ({} clusters)",
            params.min_axis_separation_deg,
            clusters.len()
        ));
    };
    let c2 = second.direction.into_inner();
    let d2 = (c2 - d1 * c2.dot(&d1)).normalize();
    Ok([d1, d2, d1.cross(&d2)])
}

/// Orthonormal eigenvectors of the point covariance, largest eigenvalue first.
fn pca_directions(points: &[Point3<f64>], min_points: usize) -> Result<[Vector3<f64>; 3], String> {
    let needed = min_points.max(3);
    let (sum, count) = finite(points).fold((Vector3::zeros(), 0usize), |(s, n), p| {
        (s + p.coords, n + 1)
    });
    if count < needed {
        return Err(format!("{count} finite points, fewer than {needed}"));
    }
    let mean = sum / count as f64;
    let cov = finite(points).fold(Matrix3::zeros(), |acc, p| {
        let d = p.coords - mean;
        acc + d * d.transpose()
    }) / count as f64;
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let (l0, l1) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
    if l0.is_nan() || l0 <= 0.0 || l1 <= 1e-10 * l0 {
        return Err("points are collinear or coincident".to_owned());
    }
    let e0 = eig.eigenvectors.column(order[0]).normalize();
    let e1 = eig.eigenvectors.column(order[1]).into_owned();
    let e1 = (e1 - e0 * e1.dot(&e0)).normalize();
    Ok([e0, e1, e0.cross(&e1)])
}

/// `+1` or `-1`: the sign making `v` point along the first reference it is
/// not perpendicular to.
fn sign_along(v: &Vector3<f64>, references: &[Vector3<f64>]) -> f64 {
    references
        .iter()
        .map(|r| v.dot(r))
        .find(|d| d.abs() > 1e-12)
        .map_or(1.0, |d| d.signum())
}

/// The canonical right-handed frame from three orthonormal directions in
/// preference order (module documentation).
fn canonical_frame(
    d: [Vector3<f64>; 3],
    gravity: Option<&Vector3<f64>>,
    view: &Vector3<f64>,
) -> Rotation3<f64> {
    let (x, y, z) = (Vector3::x(), Vector3::y(), Vector3::z());
    let (a1, a2, a3) = match gravity {
        Some(g) => {
            let i2 = (0..3).fold(0, |best, i| {
                if d[i].dot(g).abs() > d[best].dot(g).abs() {
                    i
                } else {
                    best
                }
            });
            let a2 = d[i2] * sign_along(&d[i2], &[*g, y, z, x]);
            let rest: Vec<usize> = (0..3).filter(|&i| i != i2).collect();
            let (p, q) = (rest[0], rest[1]);
            let i3 = if d[p].dot(view).abs() > d[q].dot(view).abs() {
                p
            } else {
                q
            };
            let a3 = d[i3] * sign_along(&d[i3], &[*view, z, x, y]);
            (a2.cross(&a3), a2, a3)
        }
        None => {
            let a2 = d[1] * sign_along(&d[1], &[y, z, x]);
            let mut a1 = d[0];
            if sign_along(&a1.cross(&a2), &[*view, z, x, y]) < 0.0 {
                a1 = -a1;
            }
            (a1, a2, a1.cross(&a2))
        }
    };
    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[a1, a2, a3]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rcv::normals::estimate_normals;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use crate::rcv::kmeans::tests::axial_angle_deg;

    fn column(r: &Rotation3<f64>, i: usize) -> Vector3<f64> {
        r.matrix().column(i).into_owned()
    }

    fn assert_right_handed(r: &Rotation3<f64>) {
        let m = r.matrix();
        assert!(
            (m.determinant() - 1.0).abs() < 1e-9,
            "det {}",
            m.determinant()
        );
        assert!((m.transpose() * m - Matrix3::identity()).norm() < 1e-9);
    }

    /// Points on the faces of a box that a camera at the origin sees (outward
    /// face normal towards the camera), uniform by area.
    fn visible_box(
        seed: u64,
        half: Vector3<f64>,
        rotation: &Rotation3<f64>,
        centre: Point3<f64>,
        count: usize,
    ) -> Vec<Point3<f64>> {
        box_faces(seed, half, rotation, centre, count, true)
    }

    /// Points on the faces of a box (the visible ones only, or all six),
    /// uniform by area.
    fn box_faces(
        seed: u64,
        half: Vector3<f64>,
        rotation: &Rotation3<f64>,
        centre: Point3<f64>,
        count: usize,
        only_visible: bool,
    ) -> Vec<Point3<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let faces: Vec<(usize, f64)> = (0..6)
            .map(|f| (f / 2, if f % 2 == 0 { 1.0 } else { -1.0 }))
            .filter(|&(axis, s)| {
                if !only_visible {
                    return true;
                }
                let n = rotation * Vector3::ith(axis, s);
                let face_centre = centre + n * half[axis];
                n.dot(&(Point3::origin() - face_centre)) > 0.0
            })
            .collect();
        let area = |axis: usize| {
            (0..3)
                .filter(|&i| i != axis)
                .map(|i| half[i])
                .product::<f64>()
        };
        let total: f64 = faces.iter().map(|&(a, _)| area(a)).sum();
        (0..count)
            .map(|_| {
                let mut r = rng.random::<f64>() * total;
                let mut face = faces[faces.len() - 1];
                for &f in &faces {
                    if r < area(f.0) {
                        face = f;
                        break;
                    }
                    r -= area(f.0);
                }
                let mut c = Vector3::new(
                    rng.random_range(-half.x..half.x),
                    rng.random_range(-half.y..half.y),
                    rng.random_range(-half.z..half.z),
                );
                c[face.0] = face.1 * half[face.0];
                centre + rotation * c
            })
            .collect()
    }

    /// Each column of `r` matches a distinct box axis within `tol` degrees.
    fn assert_matches_box_axes(
        r: &Rotation3<f64>,
        box_rotation: &Rotation3<f64>,
        tol: f64,
    ) -> [usize; 3] {
        let mut used = [usize::MAX; 3];
        for (i, slot) in used.iter_mut().enumerate() {
            let a = column(r, i);
            let (best, angle) = (0..3)
                .map(|j| (j, axial_angle_deg(&a, &column(box_rotation, j))))
                .min_by(|x, y| x.1.total_cmp(&y.1))
                .unwrap_or((0, f64::INFINITY));
            assert!(angle < tol, "axis {i}: {angle} deg from box axis {best}");
            *slot = best;
        }
        let mut sorted = used;
        sorted.sort_unstable();
        assert_eq!(sorted, [0, 1, 2]);
        used
    }

    #[test]
    fn camera_axes_is_the_identity() {
        let choice = projection_axes(
            AxisMethod::CameraAxes,
            &[],
            &[],
            Some(Vector3::y()),
            &AxisParams::default(),
        );
        assert_eq!(choice.rotation, Rotation3::identity());
        assert_eq!(choice.method_used, AxisMethod::CameraAxes);
        assert!(choice.fallback_reason.is_none());
    }

    #[test]
    fn normal_clusters_recover_a_rotated_box_without_hint() {
        let box_rotation = Rotation3::from_euler_angles(0.5, -0.6, 0.9);
        let centre = Point3::new(0.04, -0.03, 0.8);
        let points = visible_box(
            21,
            Vector3::new(0.05, 0.035, 0.09),
            &box_rotation,
            centre,
            5000,
        );
        let normals = estimate_normals(&points, 20);
        let choice = projection_axes(
            AxisMethod::NormalClusters,
            &points,
            &normals,
            None,
            &AxisParams::default(),
        );
        assert_eq!(
            choice.method_used,
            AxisMethod::NormalClusters,
            "{:?}",
            choice.fallback_reason
        );
        assert_right_handed(&choice.rotation);
        assert_matches_box_axes(&choice.rotation, &box_rotation, 1.5);
        // Canonical signs: axis 2 along camera +y, axis 3 away from the camera.
        assert!(column(&choice.rotation, 1).y > 0.0);
        assert!(column(&choice.rotation, 2).dot(&centre.coords) > 0.0);
        // Normals estimated internally give the same frame.
        let internal = projection_axes(
            AxisMethod::NormalClusters,
            &points,
            &[],
            None,
            &AxisParams::default(),
        );
        assert!(axis_change_deg(&internal.rotation, &choice.rotation) < 0.5);
    }

    #[test]
    fn gravity_hint_selects_the_vertical_axis_and_signs() {
        // A box standing roughly upright (its z axis near camera -y, i.e. up,
        // tilted towards the camera) and turned about the vertical: the camera
        // sees its top and two sides.
        let box_rotation = Rotation3::from_axis_angle(&Vector3::x_axis(), 1.8)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), 0.6);
        let centre = Point3::new(-0.05, 0.1, 0.9);
        let points = visible_box(
            22,
            Vector3::new(0.04, 0.06, 0.1),
            &box_rotation,
            centre,
            5000,
        );
        let normals = estimate_normals(&points, 20);
        let gravity = Vector3::new(0.0, 1.0, 0.05);
        for method in [AxisMethod::NormalClusters, AxisMethod::Pca] {
            let choice = projection_axes(
                method,
                &points,
                &normals,
                Some(gravity),
                &AxisParams::default(),
            );
            assert_eq!(choice.method_used, method);
            assert_right_handed(&choice.rotation);
            let axis2 = column(&choice.rotation, 1);
            let box_up = column(&box_rotation, 2);
            // PCA of a partial view is only roughly aligned with the box.
            let tol = if method == AxisMethod::Pca { 20.0 } else { 1.5 };
            assert!(axial_angle_deg(&axis2, &box_up) < tol, "{method:?}");
            assert!(axis2.dot(&gravity) > 0.0);
            assert!(column(&choice.rotation, 2).dot(&centre.coords) > 0.0);
            if method == AxisMethod::NormalClusters {
                assert_matches_box_axes(&choice.rotation, &box_rotation, 1.5);
            }
        }
    }

    #[test]
    fn frame_is_stable_under_small_rotations() {
        let centre = Point3::new(0.0, 0.0, 0.7);
        let half = Vector3::new(0.05, 0.04, 0.08);
        let base = Rotation3::from_euler_angles(0.3, 0.4, -0.2);
        let tilted = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.02) * base;
        let params = AxisParams::default();
        let g = Some(Vector3::y());
        let a_pts = visible_box(30, half, &base, centre, 4000);
        let b_pts = visible_box(30, half, &tilted, centre, 4000);
        let a = projection_axes(
            AxisMethod::NormalClusters,
            &a_pts,
            &estimate_normals(&a_pts, 20),
            g,
            &params,
        );
        let b = projection_axes(
            AxisMethod::NormalClusters,
            &b_pts,
            &estimate_normals(&b_pts, 20),
            g,
            &params,
        );
        let change = axis_change_deg(&a.rotation, &b.rotation);
        // The box turned by 1.15 degrees: the axes follow, no permutation.
        assert!(change > 0.5 && change < 2.5, "{change}");
        // Same sign, not just same axis.
        for i in 0..3 {
            assert!(column(&a.rotation, i).dot(&column(&b.rotation, i)) > 0.99);
        }
    }

    #[test]
    fn pca_recovers_the_long_axis_of_an_elongated_box() {
        let box_rotation = Rotation3::from_euler_angles(-0.8, 0.35, 2.0);
        let centre = Point3::new(0.1, 0.0, 1.0);
        let points = box_faces(
            23,
            Vector3::new(0.15, 0.025, 0.04),
            &box_rotation,
            centre,
            5000,
            false,
        );
        let choice = projection_axes(AxisMethod::Pca, &points, &[], None, &AxisParams::default());
        assert_eq!(choice.method_used, AxisMethod::Pca);
        assert!(choice.fallback_reason.is_none());
        assert_right_handed(&choice.rotation);
        let angle = axial_angle_deg(&column(&choice.rotation, 0), &column(&box_rotation, 0));
        assert!(angle < 2.0, "long axis off by {angle} deg");
    }

    #[test]
    fn single_plane_falls_back_to_pca() {
        // One visible face: all normals equal.
        let mut rng = ChaCha8Rng::seed_from_u64(24);
        let points: Vec<Point3<f64>> = (0..500)
            .map(|_| {
                Point3::new(
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.03..0.03),
                    0.8,
                )
            })
            .collect();
        let normals = vec![Vector3::new(0.0, 0.0, -1.0); points.len()];
        let choice = projection_axes(
            AxisMethod::NormalClusters,
            &points,
            &normals,
            None,
            &AxisParams::default(),
        );
        assert_eq!(choice.method_used, AxisMethod::Pca);
        assert!(
            choice
                .fallback_reason
                .as_deref()
                .is_some_and(|r| r.contains("second normal direction"))
        );
        assert_right_handed(&choice.rotation);
        // PCA: long in-plane axis x first, then y, then the plane normal.
        assert!(axial_angle_deg(&column(&choice.rotation, 0), &Vector3::x()) < 2.0);
        assert!(axial_angle_deg(&column(&choice.rotation, 2), &Vector3::z()) < 1e-6);
        assert!(column(&choice.rotation, 2).z > 0.0);
    }

    #[test]
    fn degenerate_inputs_fall_back_to_camera_axes() {
        let params = AxisParams::default();
        for method in [AxisMethod::NormalClusters, AxisMethod::Pca] {
            let empty = projection_axes(method, &[], &[], None, &params);
            assert_eq!(empty.method_used, AxisMethod::CameraAxes);
            assert_eq!(empty.rotation, Rotation3::identity());
            assert!(empty.fallback_reason.is_some());
        }
        let line: Vec<Point3<f64>> = (0..40)
            .map(|i| Point3::new(0.01 * i as f64, 0.0, 1.0))
            .collect();
        let choice = projection_axes(
            AxisMethod::NormalClusters,
            &line,
            &[],
            Some(Vector3::y()),
            &params,
        );
        assert_eq!(choice.method_used, AxisMethod::CameraAxes);
        assert!(
            choice
                .fallback_reason
                .as_deref()
                .is_some_and(|r| r.contains("collinear"))
        );
        let nan = vec![Point3::new(f64::NAN, 0.0, 1.0); 50];
        let choice = projection_axes(AxisMethod::Pca, &nan, &[], None, &params);
        assert_eq!(choice.method_used, AxisMethod::CameraAxes);
    }

    #[test]
    fn frames_are_always_right_handed() {
        let mut rng = ChaCha8Rng::seed_from_u64(25);
        let params = AxisParams::default();
        for trial in 0..12 {
            let rotation = Rotation3::from_euler_angles(
                rng.random_range(-3.1..3.1),
                rng.random_range(-1.5..1.5),
                rng.random_range(-3.1..3.1),
            );
            let half = Vector3::new(
                rng.random_range(0.02..0.1),
                rng.random_range(0.02..0.1),
                rng.random_range(0.02..0.1),
            );
            let centre = Point3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(0.5..1.2),
            );
            let points = visible_box(100 + trial, half, &rotation, centre, 1500);
            let normals = estimate_normals(&points, 15);
            let hints = [None, Some(Vector3::y()), Some(Vector3::new(0.3, -0.9, 0.2))];
            for method in [
                AxisMethod::CameraAxes,
                AxisMethod::NormalClusters,
                AxisMethod::Pca,
            ] {
                for hint in hints {
                    let choice = projection_axes(method, &points, &normals, hint, &params);
                    assert_right_handed(&choice.rotation);
                    if let Some(g) = hint.filter(|_| choice.method_used != AxisMethod::CameraAxes) {
                        assert!(column(&choice.rotation, 1).dot(&g) > 0.0);
                    }
                }
            }
        }
    }

    #[test]
    fn axis_method_serialises_in_snake_case() {
        let names = [
            (AxisMethod::CameraAxes, "\"camera_axes\""),
            (AxisMethod::NormalClusters, "\"normal_clusters\""),
            (AxisMethod::Pca, "\"pca\""),
        ];
        for (method, name) in names {
            assert_eq!(serde_json::to_string(&method).ok().as_deref(), Some(name));
            assert_eq!(serde_json::from_str::<AxisMethod>(name).ok(), Some(method));
        }
        let params: Option<AxisParams> = serde_json::from_str(r#"{"clusters": 4}"#).ok();
        assert_eq!(
            params.map(|p| (p.clusters, p.kmeans_iterations)),
            Some((4, 30))
        );
    }

    #[test]
    fn axis_change_is_zero_for_equal_frames_and_ignores_signs() {
        let r = Rotation3::from_euler_angles(0.1, 0.2, 0.3);
        assert!(axis_change_deg(&r, &r) < 1e-6);
        let flipped = r * Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
        assert!(axis_change_deg(&r, &flipped) < 1e-6);
        let turned = r * Rotation3::from_axis_angle(&Vector3::z_axis(), 0.1);
        assert!((axis_change_deg(&r, &turned) - 0.1f64.to_degrees()).abs() < 1e-6);
    }
}
