//! Connected clusters of a point cloud **(decision, beyond the thesis)**.
//!
//! Two points are linked when they lie within a link distance of each other,
//! and a cluster is a set of points joined by a chain of links (single
//! linkage). A segmented object's points can carry a strip of a neighbour's
//! surface (the foot of a box's face next to a phone lying flat), which a fit
//! taking every point for the object stretches to; the object itself is the
//! largest cluster when the link is shorter than the gap between them and
//! longer than the camera's spacing between neighbouring points on a surface.
//!
//! The neighbours within the link come from a k-d tree ([`kiddo`], already
//! RCV's for its normals), and the links are joined with `petgraph`'s
//! union-find.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;
use petgraph::unionfind::UnionFind;

/// The clusters of `points` linked at `link_m`, as indices into `points`:
/// the largest first (of two as large, the one holding the earlier point),
/// each in ascending order; empty for no points.
pub fn connected_clusters(points: &[Point3<f64>], link_m: f64) -> Vec<Vec<usize>> {
    if points.is_empty() {
        return Vec::new();
    }
    let coordinates: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&coordinates);
    let mut sets = UnionFind::<usize>::new(points.len());
    for (i, q) in coordinates.iter().enumerate() {
        for neighbour in tree.within_unsorted::<SquaredEuclidean>(q, link_m * link_m) {
            sets.union(i, neighbour.item as usize);
        }
    }
    // Clusters in the order of their first point, then the largest first (a stable sort keeps that order among equals).
    let mut slot_of_label = vec![usize::MAX; points.len()];
    let mut clusters: Vec<Vec<usize>> = Vec::new();
    for (i, label) in sets.into_labeling().into_iter().enumerate() {
        if slot_of_label[label] == usize::MAX {
            slot_of_label[label] = clusters.len();
            clusters.push(Vec::new());
        }
        clusters[slot_of_label[label]].push(i);
    }
    clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
    clusters
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A grid of `nx` x `ny` points `step` apart from `origin`, in the z = 0 plane.
    fn sheet(origin: (f64, f64), nx: usize, ny: usize, step: f64) -> Vec<Point3<f64>> {
        (0..nx).flat_map(|i| (0..ny).map(move |j| Point3::new(origin.0 + i as f64 * step, origin.1 + j as f64 * step, 0.0))).collect()
    }

    #[test]
    fn a_strip_beyond_the_link_is_left_out_of_the_larger_sheet() {
        // A 30 x 15 sheet 2 mm apart and a 3 x 10 strip whose nearest point is 7 mm past its edge.
        let mut points = sheet((0.0, 0.0), 30, 15, 0.002);
        let strip = sheet((0.058 + 0.007, 0.0), 3, 10, 0.002);
        points.extend(strip);
        let clusters = connected_clusters(&points, 0.006);
        assert_eq!(clusters, vec![(0..450).collect::<Vec<_>>(), (450..480).collect()]);
        // Linked at 8 mm, the gap is bridged.
        assert_eq!(connected_clusters(&points, 0.008), vec![(0..480).collect::<Vec<_>>()]);
    }

    #[test]
    fn a_chain_of_links_joins_points_far_apart() {
        // 20 points 5 mm apart on a line: one cluster at a 6 mm link, single points at 4 mm.
        let line: Vec<Point3<f64>> = (0..20).map(|i| Point3::new(i as f64 * 0.005, 0.0, 0.0)).collect();
        assert_eq!(connected_clusters(&line, 0.006).len(), 1);
        assert_eq!(connected_clusters(&line, 0.004), (0..20).map(|i| vec![i]).collect::<Vec<_>>());
        assert!(connected_clusters(&[], 0.006).is_empty());
    }

    /// The clusters by a breadth-first walk over every pair (the second method), largest first.
    fn clusters_by_walk(points: &[Point3<f64>], link: f64) -> Vec<Vec<usize>> {
        let mut label = vec![usize::MAX; points.len()];
        let mut clusters: Vec<Vec<usize>> = Vec::new();
        for start in 0..points.len() {
            if label[start] != usize::MAX {
                continue;
            }
            let id = clusters.len();
            let mut queue = vec![start];
            label[start] = id;
            while let Some(i) = queue.pop() {
                for j in 0..points.len() {
                    if label[j] == usize::MAX && (points[i] - points[j]).norm() <= link {
                        label[j] = id;
                        queue.push(j);
                    }
                }
            }
            clusters.push((0..points.len()).filter(|i| label[*i] == id).collect());
        }
        clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
        clusters
    }

    #[test]
    fn the_tree_and_a_walk_over_every_pair_find_the_same_clusters() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..20 {
            let points: Vec<Point3<f64>> =
                (0..300).map(|_| Point3::new(rng.random_range(0.0..0.1), rng.random_range(0.0..0.1), rng.random_range(0.0..0.02))).collect();
            let clusters = connected_clusters(&points, 0.008);
            assert!(clusters.len() > 1 && clusters[0].len() > 1, "a cloud with several clusters: {:?}", clusters.iter().map(Vec::len).collect::<Vec<_>>());
            assert_eq!(clusters, clusters_by_walk(&points, 0.008));
        }
    }
}
