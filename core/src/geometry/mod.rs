//! Geometry of oriented 3D boxes: exact intersection volume and IoU
//! ([`box_iou`]) and 3D non-maximum suppression ([`box_nms`]), used by RCV to
//! merge duplicate detections and to score boxes against ground truth
//! (thesis 5.2.3, 5.3.2); and the connected clusters of a point cloud
//! ([`point_clusters`]), which GoalGrasp's box refinement uses to leave a
//! neighbour's strip out of an object's points.

pub mod box_iou;
pub mod box_nms;
pub mod point_clusters;

pub use box_iou::{intersection_volume, iou_3d};
pub use box_nms::{nms_3d, nms_3d_per_class};
