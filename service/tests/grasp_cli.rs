//! `handover grasp` and `handover sim grasp-trials`, run as the real binary.

mod common;
use common::*;
use std::path::Path;

#[test]
fn grasp_writes_scored_grasps_with_tool_poses_and_explains_an_absent_target() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("scene");
    let s = scene.to_str().expect("utf-8");
    ok(&handover(&["sim", "scene", "--seed", "4", "--objects", "2", "--classes", "small_box,jar", "--out", s]));
    let out = dir.path().join("grasps.json");
    let preview = dir.path().join("grasps.png");
    ok(&handover(&["grasp", "--detector", "ground-truth", "--frame", s, "--target", "small_box", "--out", out.to_str().expect("utf-8"), "--preview", preview.to_str().expect("utf-8")]));
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).expect("read")).expect("json");
    let grasps = json["grasps"].as_array().expect("grasps");
    assert!(!grasps.is_empty());
    let scores: Vec<f64> = grasps.iter().map(|g| g["score"].as_f64().expect("score")).collect();
    // Best first: those clearing the neighbours, then the others, each by score (scores within
    // SCORE_RESOLUTION count as equal and keep the generator's order), so the scores rise at most once.
    let tie = handover_core::grasp::scene_grasps::SCORE_RESOLUTION;
    assert!(scores.windows(2).filter(|w| w[0] < w[1] - tie).count() <= 1, "best first: {scores:?}");
    for g in grasps {
        let width = g["width"].as_f64().expect("width");
        assert!(width <= 0.085 + 1e-9);
        // The fingers open wider than the grasp, at most to the stroke.
        let opening = g["opening_m"].as_f64().expect("opening");
        assert!(opening >= width.min(0.085) - 1e-12 && opening <= 0.085 + 1e-12, "{width} {opening}");
        assert_eq!(g["rotation"].as_array().expect("rows").len(), 3);
        assert_eq!(g["base_from_tool"][3][3], 1.0);
    }
    assert!(preview.is_file());

    let absent = handover(&["grasp", "--detector", "ground-truth", "--frame", s, "--target", "mug", "--out", out.to_str().expect("utf-8")]);
    assert!(!absent.status.success());
    let stderr = String::from_utf8_lossy(&absent.stderr);
    assert!(stderr.contains("mug") && !stderr.contains("panicked"), "{stderr}");
}

#[test]
fn grasp_trials_report_success_per_family_and_the_executed_scores() {
    let dir = tempfile::tempdir().expect("tempdir");
    let json = dir.path().join("trials.json");
    let table = ok(&handover(&["sim", "grasp-trials", "--trials", "4", "--seed", "3000", "--json", json.to_str().expect("utf-8")]));
    assert!(table.contains("per family"), "{table}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("read")).expect("json");
    assert_eq!(report["overall"]["trials"], 4);
    let trials = report["trials"].as_array().expect("trials");
    assert_eq!(trials.len(), 4);
    for t in trials {
        assert!(t["success"].as_bool().expect("bool") || t["failure"].is_string(), "a failed trial says why: {t}");
    }
    let executed = report["score_histogram"].as_array().expect("bins").iter().map(|b| b.as_u64().expect("count")).sum::<u64>();
    assert!(executed >= report["overall"]["successes"].as_u64().expect("count"));
}

#[test]
fn grasp_trials_retry_a_failed_grasp_and_run_with_the_shipped_detectors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let json = dir.path().join("trials.json");
    // Seeds 3000-3005 with the trained models and up to three attempts, as the service grasps.
    let table = ok(&handover(&[
        "sim", "grasp-trials", "--trials", "6", "--seed", "3000", "--attempts", "3", "--detector", "onnx", "--json", json.to_str().expect("utf-8"),
    ]));
    assert!(table.contains("within 3 attempt(s)") && table.contains("at the first"), "{table}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("read")).expect("json");
    assert_eq!(report["detector"], "onnx");
    let count = |key: &str| report[key]["successes"].as_u64().expect("count");
    assert!(count("overall") >= count("first_attempt"), "{report}");
    for t in report["trials"].as_array().expect("trials") {
        let attempts = t["attempts"].as_u64().expect("attempts");
        assert!((0..=3).contains(&attempts), "{t}");
        assert!(t["success"].as_bool().expect("bool") || t["failure"].is_string(), "a failed trial says why: {t}");
    }
}

#[test]
fn grasp_trials_find_a_faint_half_hidden_target_by_the_last_resort_and_take_rcv_thresholds_from_a_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    // Seed 4012 at 50% occlusion: an apple half hidden behind a pill bottle, which the camera model
    // scores about 0.02 as an apple, under `min_requested_score` (0.05), and names nothing else.
    let trial = |config: Option<&Path>| -> serde_json::Value {
        let json = dir.path().join("trial.json");
        let mut args = vec!["sim", "grasp-trials", "--trials", "1", "--seed", "4012", "--occlusion", "0.5", "--detector", "onnx"];
        args.extend(["--json", json.to_str().expect("utf-8")]);
        if let Some(path) = config {
            args.extend(["--rcv-config", path.to_str().expect("utf-8")]);
        }
        ok(&handover(&args));
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("read")).expect("json");
        report["trials"][0].clone()
    };
    let not_detected = |t: &serde_json::Value| t["failure"].as_str().is_some_and(|f| f.contains("no detection of the requested class"));
    let found = trial(None);
    assert_eq!(found["class"], "apple", "{found}");
    assert!(!not_detected(&found) && found["grasps"].as_u64().expect("grasps") > 0, "the last resort finds the apple: {found}");
    // The last resort off (its floor at `min_requested_score`): the apple is not found.
    let off = dir.path().join("off.json");
    std::fs::write(&off, r#"{"min_unexplained_requested_score": 0.05}"#).expect("write");
    let missed = trial(Some(&off));
    assert!(not_detected(&missed), "{missed}");
    // A bad file is named before any scene is made.
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"min_score": "high"}"#).expect("write");
    let result = handover(&["sim", "grasp-trials", "--trials", "1", "--rcv-config", bad.to_str().expect("utf-8")]);
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("bad.json") && !stderr.contains("panicked"), "{stderr}");
}
