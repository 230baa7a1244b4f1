//! Fully oriented 3D boxes: the output of RCV (thesis 5.2) and the input of
//! GoalGrasp (6.4).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A box with a centre, edge lengths and a rotation, all in one frame: a point
/// `p` of the box's own frame is `rotation * p + center` in that frame. Edge
/// `size[i]` runs along column `i` of the rotation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OrientedBox3 {
    /// Centre, metres.
    pub center: Point3<f64>,
    /// Full edge lengths along the box's own x, y, z axes, metres.
    pub size: Vector3<f64>,
    /// Rotation from the box's own frame to the frame the box is expressed in.
    pub rotation: Rotation3<f64>,
}

impl OrientedBox3 {
    /// The box's own frame in the frame the box is expressed in (centre and rotation).
    pub fn pose(&self) -> Isometry3<f64> {
        Isometry3::from_parts(self.center.coords.into(), UnitQuaternion::from_rotation_matrix(&self.rotation))
    }

    /// The eight corners, ordered by the signs of (x, y, z) in the box frame:
    /// index bit 0 is +x, bit 1 is +y, bit 2 is +z.
    pub fn corners(&self) -> [Point3<f64>; 8] {
        let half = self.size / 2.0;
        std::array::from_fn(|i| {
            let local = Vector3::new(
                if i & 1 == 0 { -half.x } else { half.x },
                if i & 2 == 0 { -half.y } else { half.y },
                if i & 4 == 0 { -half.z } else { half.z },
            );
            self.center + self.rotation * local
        })
    }

    /// The 12 edges as pairs of corner indices into [`OrientedBox3::corners`].
    pub const EDGES: [(usize, usize); 12] = [
        (0, 1), (2, 3), (4, 5), (6, 7), // along x
        (0, 2), (1, 3), (4, 6), (5, 7), // along y
        (0, 4), (1, 5), (2, 6), (3, 7), // along z
    ];

    /// Volume in cubic metres.
    pub fn volume(&self) -> f64 {
        self.size.x * self.size.y * self.size.z
    }

    /// The same box expressed in another frame: `to_from_this` maps the frame
    /// the box is expressed in to the new one (its size is kept).
    pub fn transformed(&self, to_from_this: &Isometry3<f64>) -> OrientedBox3 {
        OrientedBox3 {
            center: to_from_this * self.center,
            size: self.size,
            rotation: to_from_this.rotation.to_rotation_matrix() * self.rotation,
        }
    }

    /// The same box with every face moved out by `margin_m` (in by a negative one).
    pub fn grown(&self, margin_m: f64) -> OrientedBox3 {
        OrientedBox3 { size: self.size.add_scalar(2.0 * margin_m), ..*self }
    }

    /// Whether a point (in the box's frame of expression) lies inside or on the box.
    pub fn contains(&self, point: &Point3<f64>) -> bool {
        let local = self.rotation.inverse() * (point - self.center);
        (0..3).all(|i| local[i].abs() <= self.size[i] / 2.0 + 1e-12)
    }

    /// The rotation as a row-major 3x3 array, as written in JSON files.
    pub fn rotation_rows(&self) -> [[f64; 3]; 3] {
        let m: &Matrix3<f64> = self.rotation.matrix();
        std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 2 x 4 x 6 m, centred at x = 1, turned 90 degrees about z.
    fn turned_box() -> OrientedBox3 {
        OrientedBox3 {
            center: Point3::new(1.0, 0.0, 0.0),
            size: Vector3::new(2.0, 4.0, 6.0),
            rotation: Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        }
    }

    #[test]
    fn corners_of_a_rotated_box_are_where_computed_by_hand() {
        let b = turned_box();
        // (+x, +y, +z) corner: local (1, 2, 3) rotated 90 deg about z is (-2, 1, 3).
        let c = b.corners()[7];
        assert!((c - Point3::new(-1.0, 1.0, 3.0)).norm() < 1e-12);
        assert!(b.contains(&Point3::new(-0.9, 0.9, 2.9)));
        // 1.5 m along base y is 1.5 m along the box's own x, whose half-length is 1.
        assert!(!b.contains(&Point3::new(1.0, 1.5, 0.0)));
        assert!((b.volume() - 48.0).abs() < 1e-12);
        // The pose maps the box's own corner (1, 2, 3) to the same place.
        assert!((b.pose() * Point3::new(1.0, 2.0, 3.0) - c).norm() < 1e-12);
    }

    #[test]
    fn a_transformed_box_has_the_transformed_pose_and_corners() {
        let b = turned_box();
        let to_from_this = Isometry3::new(Vector3::new(0.5, -2.0, 1.0), Vector3::new(0.3, -0.2, 0.7));
        let t = b.transformed(&to_from_this);
        assert_eq!(t.size, b.size);
        assert!((t.pose().to_homogeneous() - (to_from_this * b.pose()).to_homogeneous()).abs().max() < 1e-12);
        for (moved, corner) in t.corners().iter().zip(b.corners()) {
            assert!((moved - to_from_this * corner).norm() < 1e-12);
        }
    }

    #[test]
    fn a_grown_box_moves_every_face_out_and_keeps_its_pose() {
        let b = turned_box();
        let g = b.grown(0.25);
        assert_eq!((g.center, g.rotation), (b.center, b.rotation));
        assert!((g.size - Vector3::new(2.5, 4.5, 6.5)).norm() < 1e-12);
        // 1.2 m along base y is 1.2 m along the box's own x: outside the box, inside the grown one.
        assert!(!b.contains(&Point3::new(1.0, 1.2, 0.0)) && g.contains(&Point3::new(1.0, 1.2, 0.0)));
        assert!((b.grown(-0.5).size - Vector3::new(1.0, 3.0, 5.0)).norm() < 1e-12);
    }
}

/// An oriented box as written in JSON files (DESIGN "Files"): `center`, `size`,
/// `rotation` as a row-major 3x3 array, and the 8 `corners` in the order of
/// [`OrientedBox3::corners`] (for readers that only draw).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxRecord {
    /// Centre, metres.
    pub center: [f64; 3],
    /// Edge lengths along the box's own axes, metres.
    pub size: [f64; 3],
    /// Rotation from the box frame, row-major.
    pub rotation: [[f64; 3]; 3],
    /// The corners, metres.
    pub corners: [[f64; 3]; 8],
}

impl From<&OrientedBox3> for BoxRecord {
    fn from(b: &OrientedBox3) -> BoxRecord {
        BoxRecord {
            center: b.center.into(),
            size: b.size.into(),
            rotation: b.rotation_rows(),
            corners: b.corners().map(|c| c.into()),
        }
    }
}

impl BoxRecord {
    /// The box, with its rotation re-orthonormalised; `Err` names what is wrong.
    pub fn to_box(&self) -> Result<OrientedBox3, String> {
        let m = Matrix3::from_fn(|r, c| self.rotation[r][c]);
        let error = (m.transpose() * m - Matrix3::identity()).abs().max();
        if !error.is_finite() || error > 1e-4 || m.determinant() < 0.0 {
            return Err(format!("box rotation is not a rotation matrix (orthonormality error {error:.2e})"));
        }
        if self.size.iter().any(|s| !(s.is_finite() && *s >= 0.0)) {
            return Err("box size must be non-negative".into());
        }
        Ok(OrientedBox3 {
            center: Point3::from(self.center),
            size: Vector3::from(self.size),
            rotation: Rotation3::from_matrix(&m),
        })
    }
}
