//! `handover detect`, `handover eval detect` and `handover annotate` on
//! simulated scenes, run as the real binary.

mod common;
use common::*;
use std::process::Command;

#[test]
fn detect_finds_the_requested_target_and_writes_boxes_and_a_preview() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("scene");
    let s = scene.to_str().expect("utf-8");
    ok(&handover(&["sim", "scene", "--seed", "12", "--objects", "3", "--classes", "mug,water_bottle,small_box", "--out", s]));
    let truth: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(scene.join("ground_truth.json")).expect("read")).expect("json");
    let target = truth["objects"][0]["class"].as_str().expect("class").to_string();
    let out = dir.path().join("boxes.json");
    let preview = dir.path().join("preview.png");
    ok(&handover(&["detect", "--detector", "ground-truth", "--frame", s, "--target", &target, "--out", out.to_str().expect("utf-8"), "--preview", preview.to_str().expect("utf-8")]));
    let boxes: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).expect("read")).expect("json");
    let detections = boxes["detections"].as_array().expect("detections");
    assert_eq!(detections.len(), 1, "{boxes}");
    let d = &detections[0];
    assert_eq!(d["class"], target.as_str());
    assert_eq!(d["converged"], true);
    assert_eq!(d["box"]["corners"].as_array().expect("corners").len(), 8);
    assert_eq!(d["box"]["rotation"].as_array().expect("rows").len(), 3);
    // The box's centre is near the truth's (camera frame).
    let (p, t) = (&d["box"]["center"], &truth["objects"][0]["box_in_camera"]["center"]);
    let distance: f64 = (0..3).map(|i| (p[i].as_f64().expect("num") - t[i].as_f64().expect("num")).powi(2)).sum::<f64>().sqrt();
    assert!(distance < 0.03, "centre off by {distance} m");
    assert!(preview.is_file());
}

#[test]
fn detect_on_a_plain_frame_folder_explains_what_the_ground_truth_detector_needs() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("scene");
    let s = scene.to_str().expect("utf-8");
    ok(&handover(&["sim", "scene", "--seed", "1", "--objects", "1", "--out", s]));
    std::fs::remove_file(scene.join("ground_truth.json")).expect("remove");
    let result = handover(&["detect", "--detector", "ground-truth", "--frame", s, "--out", dir.path().join("b.json").to_str().expect("utf-8")]);
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("ground_truth.json") && !stderr.contains("panicked"), "{stderr}");
}

#[test]
fn eval_detect_scores_rcv_against_the_pca_baseline_and_annotate_labels_frames() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scenes = dir.path().join("scenes");
    ok(&handover(&["sim", "scenes", "--count", "4", "--seed", "500", "--out", scenes.to_str().expect("utf-8")]));
    let json = dir.path().join("eval.json");
    let table = ok(&handover(&["eval", "detect", "--detector", "ground-truth", "--scenes", scenes.to_str().expect("utf-8"), "--json", json.to_str().expect("utf-8")]));
    assert!(table.contains("mAP@0.25") && table.contains("pca-baseline"), "{table}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("read")).expect("json");
    assert_eq!(report["scenes"], 4);
    let methods = report["methods"].as_array().expect("methods");
    let (rcv, baseline) = (&methods[0], &methods[1]);
    assert_eq!(rcv["method"], "rcv");
    let map = |m: &serde_json::Value| m["mean_ap"][1].as_f64().expect("mAP");
    assert!(map(rcv) > 0.8 && map(rcv) > map(baseline), "rcv {} vs baseline {}", map(rcv), map(baseline));
    // The boxes GoalGrasp plans on (completed, refined, rested on the table) are scored too.
    assert_eq!(methods[2]["method"], "rcv+completion");
    assert!(map(&methods[2]) > 0.8, "{}", methods[2]);
    assert!(!methods[2]["per_class_matched_iou"].as_object().expect("per-class IoU").is_empty());
    // Every class absent from a scene is asked for once there; the simulator's labels name nothing absent.
    let requests = &report["requests"];
    let count = |key: &str| requests[key].as_u64().expect("count");
    assert!(count("absent") >= 4 * (22 - 8), "{requests}");
    assert_eq!((count("absent_found"), count("absent_found_last_resort")), (0, 0), "{requests}");
    assert!(table.contains("absent from the scene: 0 of"), "{table}");

    let labels = dir.path().join("labels");
    let said = ok(&handover(&["annotate", "--detector", "ground-truth", "--frames", scenes.to_str().expect("utf-8"), "--out", labels.to_str().expect("utf-8")]));
    assert!(said.contains("3D boxes for 4 frames"), "{said}");
    assert_eq!(std::fs::read_dir(&labels).expect("labels").count(), 4);
}

#[test]
fn detect_runs_the_shipped_models_by_default_and_names_a_missing_one() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("scene");
    let s = scene.to_str().expect("utf-8");
    ok(&handover(&["sim", "scene", "--seed", "4", "--objects", "1", "--classes", "large_cylinder", "--out", s]));
    std::fs::remove_file(scene.join("ground_truth.json")).expect("remove"); // a plain recorded frame
    let out = dir.path().join("boxes.json");
    ok(&handover(&["detect", "--frame", s, "--target", "large_cylinder", "--out", out.to_str().expect("utf-8")]));
    let boxes: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).expect("read")).expect("json");
    assert_eq!(boxes["detector"], "camera.int8.onnx + pseudo_view.int8.onnx", "{boxes}");
    let found = boxes["detections"].as_array().expect("detections");
    assert!(found.iter().all(|d| d["class"] == "large_cylinder"), "{boxes}");

    let missing = dir.path().join("no_such_model.onnx");
    let result = Command::new(env!("CARGO_BIN_EXE_handover"))
        .args(["detect", "--frame", s, "--out", out.to_str().expect("utf-8")])
        .env("HANDOVER_CAMERA_MODEL", &missing)
        .output()
        .expect("runs");
    assert!(!result.status.success());
    let stderr = text(&result.stderr);
    assert!(stderr.contains("no_such_model.onnx") && !stderr.contains("panicked"), "{stderr}");
}
