//! The ONNX detector through the real ONNX Runtime, on tiny graphs with known
//! outputs (written by `scripts/make_onnx_test_models.py`): decoding of both YOLO
//! layouts, class-wise NMS, letterbox un-mapping, batching, class lists, and the
//! errors for a missing library, a missing or corrupt model, a wrong output shape
//! and mismatched class lists.
//!
//! These tests need the ONNX Runtime library that `scripts/setup.sh` installs;
//! without it they fail and say so.

use handover_core::detector2d::{Detection2d, Detector2d, DetectorImage};
use handover_core::onnx_detector::{CameraAndViewDetectors, OnnxDetector, OnnxDetectorConfig, OnnxError, resolve_library_path, shared_detector};
use handover_core::BoundingBox2d;
use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests").join("data").join(name)
}

fn require_runtime() {
    if let Err(e) = resolve_library_path(None) {
        panic!("these tests need ONNX Runtime: run scripts/setup.sh first ({e})");
    }
}

fn load(name: &str) -> OnnxDetector {
    require_runtime();
    OnnxDetector::load(&data(name), OnnxDetectorConfig::default()).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn load_err(name: &str, config: OnnxDetectorConfig) -> OnnxError {
    require_runtime();
    match OnnxDetector::load(&data(name), config) {
        Ok(d) => panic!("{name} loaded, but should not have: {d:?}"),
        Err(e) => e,
    }
}

fn white(w: u32, h: u32) -> RgbImage {
    RgbImage::from_pixel(w, h, Rgb([255, 255, 255]))
}

fn summary(detections: &[Detection2d]) -> Vec<(String, f64, [f64; 4])> {
    detections
        .iter()
        .map(|d| {
            let b = &d.bbox;
            let r = |v: f64| (v * 1e3).round() / 1e3;
            (d.class.clone(), r(d.score), [r(b.x_min), r(b.y_min), r(b.x_max), r(b.y_max)])
        })
        .collect()
}

/// What both constant models must give on a white 64x64 image (the model input size).
fn expected() -> Vec<(String, f64, [f64; 4])> {
    vec![
        ("mug".into(), 0.9, [12.0, 12.0, 28.0, 28.0]),
        ("apple".into(), 0.7, [13.0, 12.0, 29.0, 28.0]),
        ("water_bottle".into(), 0.6, [43.0, 30.0, 53.0, 50.0]),
        ("mug".into(), 0.3, [6.0, 46.0, 14.0, 54.0]),
    ]
}

#[test]
fn yolov8_output_decodes_with_class_wise_nms() {
    let detector = load("yolov8_constant.onnx");
    assert_eq!(detector.classes(), ["mug", "apple", "water_bottle"], "names from the metadata");
    assert_eq!(detector.input_size(), (64, 64), "dynamic input: size from the imgsz metadata");
    let image = white(64, 64);
    let found = detector.detect(&DetectorImage::plain(&image)).expect("runs");
    assert_eq!(summary(&found), expected());
    assert_eq!(detector.name(), "yolov8_constant.onnx");
}

#[test]
fn yolov5_output_decodes_to_the_same_detections() {
    let detector = load("yolov5_constant.onnx");
    let image = white(64, 64);
    let found = detector.detect(&DetectorImage::plain(&image)).expect("runs");
    // Scores are objectness x class probability; the same detections as the v8 model.
    assert_eq!(summary(&found), expected());
}

#[test]
fn boxes_are_mapped_back_through_the_letterbox() {
    // The full 64x64 input, not the smallest canvas.
    let full = OnnxDetectorConfig { canvas_multiple: None, ..OnnxDetectorConfig::default() };
    let detector = OnnxDetector::load(&data("yolov8_constant.onnx"), full.clone()).expect("loads");
    // 128x64 into 64x64: scale 1/2, 16 rows of padding above and below.
    let image = white(128, 64);
    let found = detector.detect(&DetectorImage::plain(&image)).expect("runs");
    let boxes: Vec<[f64; 4]> = summary(&found).into_iter().map(|s| s.2).collect();
    assert_eq!(
        boxes,
        vec![
            [24.0, 0.0, 56.0, 24.0],   // y 12..28 in the input: partly in the padding, clipped
            [26.0, 0.0, 58.0, 24.0],
            [86.0, 28.0, 106.0, 64.0], // y 30..50 -> 28..68, clipped to the image's 64 rows
            [12.0, 60.0, 28.0, 64.0],
        ]
    );
    // A box wholly in the padding vanishes rather than becoming a degenerate box.
    let config = OnnxDetectorConfig { input_size: Some((64, 64)), ..full };
    let detector = OnnxDetector::load(&data("yolov8_constant.onnx"), config).expect("loads");
    let tall = white(16, 64); // scale 1, 24 columns of padding each side
    let found = detector.detect(&DetectorImage::plain(&tall)).expect("runs");
    assert!(found.iter().all(|d| d.bbox.area() > 0.0 && d.bbox.x_max <= 16.0 && d.bbox.x_min >= 0.0), "{found:?}");
    assert!(found.iter().all(|d| d.bbox != BoundingBox2d { x_min: 0.0, y_min: 0.0, x_max: 0.0, y_max: 0.0 }));
}

#[test]
fn a_dynamic_size_model_runs_on_the_smallest_canvas_that_holds_the_image() {
    let detector = load("yolov8_constant.onnx");
    let (wide, square, tall) = (white(128, 64), white(64, 64), white(16, 64));
    let canvas = |image: &RgbImage| detector.canvas_for(&[DetectorImage::plain(image)]);
    // Scaled by 1/2 to 64x32: a 64x32 canvas; a square image keeps the full input.
    assert_eq!(canvas(&wide), (64, 32));
    assert_eq!(canvas(&square), (64, 64));
    // 16 columns round up to 32; a batch takes the largest canvas any image needs.
    assert_eq!(canvas(&tall), (32, 64));
    assert_eq!(detector.canvas_for(&[DetectorImage::plain(&wide), DetectorImage::plain(&tall)]), (64, 64));
    // With no padding rows the constant model's boxes map back at scale 2 from row 0.
    let found = detector.detect(&DetectorImage::plain(&wide)).expect("runs");
    let boxes: Vec<[f64; 4]> = summary(&found).into_iter().map(|s| s.2).collect();
    assert_eq!(boxes, vec![[24.0, 24.0, 56.0, 56.0], [26.0, 24.0, 58.0, 56.0], [86.0, 60.0, 106.0, 64.0]]);
    // Turned off, the full input size is used.
    let full = OnnxDetector::load(&data("yolov8_constant.onnx"), OnnxDetectorConfig { canvas_multiple: None, ..OnnxDetectorConfig::default() })
        .expect("loads");
    assert_eq!(full.canvas_for(&[DetectorImage::plain(&wide)]), (64, 64));
}

#[test]
fn a_batch_gives_each_image_its_own_detections() {
    let black = RgbImage::new(64, 64);
    let white = white(64, 64);
    let images = [DetectorImage::plain(&white), DetectorImage::plain(&black), DetectorImage::plain(&white)];
    // Dynamic batch: one run of three; fixed batch 1: three runs.
    for name in ["yolov8_constant.onnx", "yolov5_constant.onnx"] {
        let detector = load(name);
        let out = detector.detect_batch(&images).expect("runs");
        assert_eq!(out.len(), 3, "{name}");
        assert_eq!(summary(&out[0]), expected(), "{name}");
        assert!(out[1].is_empty(), "{name}: a black image scores zero: {:?}", out[1]);
        assert_eq!(summary(&out[2]), expected(), "{name}");
        assert!(detector.detect_batch(&[]).expect("empty batch").is_empty());
    }
}

#[test]
fn thresholds_are_configurable() {
    require_runtime();
    let config = OnnxDetectorConfig { score_threshold: 0.05, nms_iou: 0.99, max_detections: 5, ..OnnxDetectorConfig::default() };
    let detector = OnnxDetector::load(&data("yolov8_constant.onnx"), config).expect("loads");
    let image = white(64, 64);
    let found = detector.detect(&DetectorImage::plain(&image)).expect("runs");
    let scores: Vec<f64> = summary(&found).into_iter().map(|s| s.1).collect();
    assert_eq!(scores, vec![0.9, 0.8, 0.7, 0.6, 0.3], "no suppression at IoU 0.99, capped at 5");
}

#[test]
fn class_names_come_from_a_side_file_when_the_metadata_has_none() {
    let detector = load("yolov8_side_classes.onnx");
    assert_eq!(detector.classes(), ["mug", "apple", "water_bottle"]);
    let image = white(64, 64);
    assert_eq!(summary(&detector.detect(&DetectorImage::plain(&image)).expect("runs")), expected());
}

#[test]
fn class_list_mismatches_are_errors() {
    let e = load_err("yolov8_mismatch.onnx", OnnxDetectorConfig::default());
    assert!(matches!(e, OnnxError::Classes { .. }), "{e}");
    let message = e.to_string();
    eprintln!("{message}");
    assert!(message.contains("class list mismatch") && message.contains("banana") && message.contains("apple"), "{message}");

    let expected = Some(vec!["mug".to_string(), "apple".to_string()]);
    let e = load_err("yolov8_constant.onnx", OnnxDetectorConfig { expected_classes: expected, ..OnnxDetectorConfig::default() });
    assert!(e.to_string().contains("expected [\"mug\", \"apple\"]"), "{e}");
}

#[test]
fn an_output_fitting_neither_layout_names_the_expected_shapes() {
    let e = load_err("wrong_shape.onnx", OnnxDetectorConfig::default());
    let message = e.to_string();
    eprintln!("{message}");
    assert!(matches!(e, OnnxError::OutputShape { .. }), "{message}");
    assert!(message.contains("[batch, N, 8]") && message.contains("[batch, 7, N]") && message.contains("[-1, 10, 6]"), "{message}");
}

#[test]
fn missing_and_corrupt_model_files_are_clear_errors() {
    let e = load_err("no_such_model.onnx", OnnxDetectorConfig::default());
    assert!(matches!(e, OnnxError::ModelNotFound(_)), "{e}");
    assert!(e.to_string().contains("no_such_model.onnx") && e.to_string().contains("does not exist"));

    let corrupt = std::env::temp_dir().join(format!("handover-corrupt-{}.onnx", std::process::id()));
    std::fs::write(&corrupt, b"this is not a protobuf \x00\x01\x02").expect("write");
    let e = OnnxDetector::load(&corrupt, OnnxDetectorConfig::default()).expect_err("corrupt model");
    std::fs::remove_file(&corrupt).ok();
    eprintln!("{e}");
    assert!(matches!(e, OnnxError::ModelInvalid { .. }), "{e}");
    assert!(e.to_string().contains("not a loadable ONNX model"), "{e}");
}

#[test]
fn a_missing_runtime_library_says_how_to_install_it() {
    let config = OnnxDetectorConfig { library: Some(PathBuf::from("/nonexistent/libonnxruntime.so.1.31.1")), ..OnnxDetectorConfig::default() };
    let e = OnnxDetector::load(&data("yolov8_constant.onnx"), config).expect_err("no library");
    let message = e.to_string();
    eprintln!("{message}");
    assert!(matches!(e, OnnxError::LibraryNotFound { .. }), "{message}");
    assert!(message.contains("/nonexistent/libonnxruntime.so.1.31.1") && message.contains("scripts/setup.sh"), "{message}");
    assert!(message.contains(".onnxruntime"), "names where setup.sh installs it: {message}");
}

#[test]
fn the_detector_is_usable_from_several_threads() {
    let detector = load("yolov8_constant.onnx");
    let image = white(64, 64);
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..4).map(|_| s.spawn(|| detector.detect(&DetectorImage::plain(&image)).expect("runs"))).collect();
        for h in handles {
            assert_eq!(summary(&h.join().expect("thread")), expected());
        }
    });
}

#[test]
fn rcv_pairs_route_pseudo_views_to_the_view_model_and_share_sessions() {
    require_runtime();
    let config = OnnxDetectorConfig::default();
    let pair = CameraAndViewDetectors::load(&data("yolov8_constant.onnx"), &data("yolov5_constant.onnx"), &config).expect("loads");
    assert_eq!(pair.name(), "yolov8_constant.onnx + yolov5_constant.onnx");
    // Loading again reuses the same sessions.
    assert!(std::sync::Arc::ptr_eq(&pair.camera, &shared_detector(&data("yolov8_constant.onnx"), &config).expect("shared")));
    let image = white(64, 64);
    let sources = vec![Some((0u32, 0u32)); 64 * 64];
    let view = DetectorImage { color: &image, source_pixels: Some(&sources) };
    let out = pair.detect_batch(&[view, view]).expect("runs");
    assert_eq!(out.len(), 2);
    assert_eq!(summary(&out[1]), expected());
    assert_eq!(summary(&pair.detect(&DetectorImage::plain(&image)).expect("runs")), expected());
    // A mixed batch is split between the models.
    assert_eq!(pair.detect_batch(&[DetectorImage::plain(&image), view]).expect("runs").len(), 2);
    // Pseudo-views, cut to their points at the model's scale, are never enlarged.
    assert!(!pair.view.config().scale_up && pair.camera.config().scale_up);

    let e = CameraAndViewDetectors::load(&data("yolov8_constant.onnx"), &data("yolov8_other_classes.onnx"), &config).expect_err("mismatch");
    assert!(e.to_string().contains("class list mismatch") && e.to_string().contains("cup"), "{e}");
}

#[test]
fn a_batch_of_different_sizes_runs_each_size_on_its_own_canvas_in_order() {
    // Pseudo-views cut to their points differ in size: each must get what it
    // would get alone, not the padding of the largest canvas in the batch.
    let detector = load("yolov8_constant.onnx");
    let (wide, tall, square) = (white(128, 64), white(16, 64), white(64, 64));
    let images = [DetectorImage::plain(&wide), DetectorImage::plain(&tall), DetectorImage::plain(&square), DetectorImage::plain(&wide)];
    let together = detector.detect_batch(&images).expect("runs");
    let alone: Vec<Vec<Detection2d>> = images.iter().map(|image| detector.detect(image).expect("runs")).collect();
    assert_eq!(together, alone);
    // The wide image alone runs on 64x32 (three boxes); on the batch's largest canvas it would have four.
    assert_eq!(together[0].len(), 3);
}

#[test]
fn without_scale_up_a_small_image_keeps_its_size() {
    let small = white(16, 32);
    let enlarging = load("yolov8_constant.onnx");
    assert_eq!(enlarging.canvas_for(&[DetectorImage::plain(&small)]), (32, 64), "YOLO's default: scaled by 2 to 32x64");
    let keeping = OnnxDetector::load(&data("yolov8_constant.onnx"), OnnxDetectorConfig { scale_up: false, ..OnnxDetectorConfig::default() })
        .expect("loads");
    assert_eq!(keeping.canvas_for(&[DetectorImage::plain(&small)]), (32, 32), "scale 1: 16 columns round up to 32");
    let found = keeping.detect(&DetectorImage::plain(&small)).expect("runs");
    assert!(found.iter().all(|d| d.bbox.x_max <= 16.0 && d.bbox.y_max <= 32.0), "{found:?}");
    // A larger image is still scaled down to fit.
    assert_eq!(keeping.canvas_for(&[DetectorImage::plain(&white(128, 64))]), (64, 32));
}

#[test]
fn a_batch_split_between_sessions_gives_every_image_what_it_gets_alone() {
    // Several sessions run parts of one batch side by side; each image must
    // still get its own detections, in order, whatever the part it fell in.
    require_runtime();
    let one = load("yolov8_constant.onnx");
    let three = OnnxDetector::load(&data("yolov8_constant.onnx"), OnnxDetectorConfig { sessions: 3, ..OnnxDetectorConfig::default() })
        .expect("loads with three sessions");
    assert_eq!((one.session_count(), three.session_count()), (1, 3));
    let (wide, tall, square, black) = (white(128, 64), white(16, 64), white(64, 64), RgbImage::new(64, 64));
    let images: Vec<DetectorImage<'_>> =
        [&wide, &square, &black, &tall, &square, &wide, &black, &square].iter().map(|image| DetectorImage::plain(image)).collect();
    let alone: Vec<Vec<Detection2d>> = images.iter().map(|image| one.detect(image).expect("runs")).collect();
    assert_eq!(three.detect_batch(&images).expect("runs"), alone);
    assert_eq!(one.detect_batch(&images).expect("runs"), alone);
    assert!(alone[2].is_empty() && !alone[1].is_empty(), "black images find nothing, white ones the constant boxes");
    // A fixed-batch model splits into runs of its batch size between sessions too.
    let fixed = OnnxDetector::load(&data("yolov5_constant.onnx"), OnnxDetectorConfig { sessions: 2, ..OnnxDetectorConfig::default() })
        .expect("loads");
    let squares = [DetectorImage::plain(&square), DetectorImage::plain(&black), DetectorImage::plain(&square)];
    let out = fixed.detect_batch(&squares).expect("runs");
    assert_eq!(summary(&out[0]), expected());
    assert!(out[1].is_empty());
    assert_eq!(summary(&out[2]), expected());
    // Used from more threads than it has sessions, calls queue.
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..4).map(|_| s.spawn(|| three.detect_batch(&images).expect("runs"))).collect();
        for h in handles {
            assert_eq!(h.join().expect("thread"), alone);
        }
    });
    // Zero sessions is an error, not a detector that cannot run.
    let e = load_err("yolov8_constant.onnx", OnnxDetectorConfig { sessions: 0, ..OnnxDetectorConfig::default() });
    assert!(e.to_string().contains("sessions"), "{e}");
}
