//! `handover bench detect`: how long RCV takes on a 640x480 frame with the
//! shipped detectors (#4; thesis 5.3.5 runs at about 7 Hz on an RTX 3090).
//!
//! Two cases, each over simulated scenes held out from training:
//! - **one target**: `handover detect --target CLASS` on scenes of 1 to 8 objects,
//!   the target being the scene's first object (what a request for one item runs);
//! - **full scene**: every object of 8-object scenes.
//!
//! Each run is timed from the frame in memory to the boxes, split into the 2D
//! models' inference (camera image, pseudo-views) and RCV's geometry (frustum,
//! normals and axes, pseudo-view rendering, cross-view boxes and NMS), and set
//! against its budget: the camera's frame period (33 ms) for one target, 150 ms
//! for a full scene. One untimed run first loads the models.
//!
//! `--threads 1,2` (threads per model and for RCV's geometry) and `--config
//! a.json,b.json` (RCV configurations, e.g. one convergence rule against
//! another) make variants, every count with every file. All variants run on
//! each scene before the next one, so they are compared on the same scenes
//! under the same machine load; the `vs first` column is the median over the
//! scenes of a variant's time over the first variant's on the same scene,
//! which a noisy machine disturbs far less than the ratio of two medians.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use handover_core::detector2d::Detector2d;
use handover_core::onnx_detector::CameraAndViewDetectors;
use handover_core::rcv::recursion::{Rcv, RcvConfig, StageTimings};
use robot_io::sim::render::{RenderOptions, render};
use robot_io::sim::scene_folder::write_scene_folder;
use robot_io::sim::scene_generator::{SceneRequest, generate};
use serde::Serialize;

use super::detect::{DetectorChoice, load_frame, rcv_config};

/// A 30 Hz camera's frame period, ms: the budget for one target.
pub const FRAME_PERIOD_MS: f64 = 1000.0 / 30.0;
/// The budget for every object of an 8-object scene, ms.
pub const FULL_SCENE_BUDGET_MS: f64 = 150.0;

/// Options of `handover bench detect`.
#[derive(Debug, Args)]
pub struct BenchDetectArgs {
    /// Scenes per case.
    #[arg(long, default_value_t = 30)]
    pub scenes: usize,
    /// Seed of the first scene (keep apart from the training seeds, 20000-21999).
    #[arg(long, default_value_t = 70_000)]
    pub seed: u64,
    /// The 2D detectors.
    #[arg(long, value_enum, default_value_t = DetectorChoice::Onnx)]
    pub detector: DetectorChoice,
    /// Threads: the models' (the camera model's intra-op threads, the pseudo-view model's
    /// sessions of one thread each) and RCV's for its geometry, one variant per count
    /// (comma-separated, compared scene by scene in one run); by default `HANDOVER_DETECTOR_THREADS`, else the cores up to 4. The
    /// ground-truth detector runs once, on one thread.
    #[arg(long, value_delimiter = ',')]
    pub threads: Vec<usize>,
    /// RCV thresholds as JSON files (as `handover detect --config` reads them), comma-separated:
    /// both cases run once per file, on the same scenes; by default RCV's defaults.
    #[arg(long, value_delimiter = ',')]
    pub config: Vec<PathBuf>,
    /// Write the results as JSON here too.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Median and 90th percentile of one stage, ms.
#[derive(Debug, Clone, Serialize)]
pub struct Spread {
    /// Median.
    pub median_ms: f64,
    /// 90th percentile.
    pub p90_ms: f64,
}

impl Spread {
    fn of(values: &mut [f64]) -> Spread {
        values.sort_by(f64::total_cmp);
        let at = |q: f64| if values.is_empty() { 0.0 } else { values[((values.len() - 1) as f64 * q).round() as usize] };
        Spread { median_ms: at(0.5), p90_ms: at(0.9) }
    }
}

/// One case's timings.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    /// "one target" or "full scene".
    pub case: String,
    /// The models' and RCV's geometry threads (1 for the ground-truth detector).
    pub threads: usize,
    /// The RCV configuration file, or "defaults".
    pub config: String,
    /// Runs timed.
    pub runs: usize,
    /// Runs that gave at least one box of the requested class (one target) or any box.
    pub runs_with_a_box: usize,
    /// Recursion steps per object found, on average (each step is one pseudo-view batch).
    pub mean_steps: f64,
    /// Frame to boxes.
    pub total: Spread,
    /// Camera-image model.
    pub camera_inference: Spread,
    /// Pseudo-view model, summed over the steps.
    pub view_inference: Spread,
    /// Everything else: frustum, normals and axes, rendering, boxes, NMS.
    pub geometry: Spread,
    /// The geometry's stages as RCV times them (summed over its threads when
    /// several hypotheses run side by side, so they may add up to more than `geometry`).
    pub geometry_stages: GeometryStages,
    /// The budget, ms.
    pub budget_ms: f64,
    /// Median total over the budget (below 1 meets it).
    pub median_over_budget: f64,
    /// Median over the scenes of this row's total over the first row's of the
    /// same case on the same scene (1 for the first row).
    pub median_ratio_to_first: f64,
}

/// Medians of RCV's geometry stages, ms.
#[derive(Debug, Clone, Serialize)]
pub struct GeometryStages {
    /// Frustum points from the camera detections.
    pub frustum: Spread,
    /// Normals and projection axes.
    pub axes: Spread,
    /// Pseudo-view rendering.
    pub rendering: Spread,
    /// Cross-view boxes, segmentation, convergence and NMS.
    pub boxes: Spread,
}

/// The benchmark's report.
#[derive(Debug, Serialize)]
pub struct BenchDetectReport {
    /// Detector name.
    pub detector: String,
    /// Both cases.
    pub cases: Vec<CaseResult>,
}

/// One way of running RCV that the benchmark compares: a thread count and a configuration.
struct Variant<'a> {
    threads: usize,
    config_file: Option<&'a Path>,
    models: Option<CameraAndViewDetectors>,
}

/// One variant's measurements in one case, scene by scene.
#[derive(Default)]
struct Samples {
    totals: Vec<f64>,
    camera: Vec<f64>,
    view: Vec<f64>,
    geometry: Vec<f64>,
    frustum: Vec<f64>,
    axes: Vec<f64>,
    rendering: Vec<f64>,
    boxes: Vec<f64>,
    with_box: usize,
    steps: usize,
    objects_found: usize,
}

/// Runs the benchmark and prints a table.
///
/// Every variant (thread count x configuration file) runs on each scene
/// before the next scene is made, so a shift in the machine's load touches
/// all variants alike; `median_ratio_to_first` is the median over the scenes
/// of each variant's time over the first variant's on the same scene.
pub fn run(args: &BenchDetectArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.scenes > 0, "--scenes must be at least 1");
    let thread_counts = match (args.detector, args.threads.is_empty()) {
        (DetectorChoice::GroundTruth, _) => vec![1],
        (DetectorChoice::Onnx, true) => vec![crate::robot::perception::detector_threads()?],
        (DetectorChoice::Onnx, false) => args.threads.clone(),
    };
    anyhow::ensure!(thread_counts.iter().all(|n| (1..=64).contains(n)), "--threads: each count must be from 1 to 64");
    let configs: Vec<Option<&Path>> = if args.config.is_empty() { vec![None] } else { args.config.iter().map(|p| Some(p.as_path())).collect() };
    for path in configs.iter().flatten() {
        rcv_config(Some(path), None)?; // a bad file fails before the scenes are made
    }
    let mut variants = Vec::new();
    for &threads in &thread_counts {
        let models = match args.detector {
            DetectorChoice::GroundTruth => None,
            DetectorChoice::Onnx => {
                let (camera, view) = crate::robot::perception::model_paths();
                Some(crate::robot::perception::load_models_with_threads(&camera, &view, threads)?)
            }
        };
        for &config_file in &configs {
            variants.push(Variant { threads, config_file, models: models.clone() });
        }
    }
    let dir = tempfile::tempdir().context("a temporary folder for the scenes")?;
    let mut detector_name = String::new();
    let mut by_case: Vec<Vec<CaseResult>> = Vec::new();
    for (case, full) in [("one target", false), ("full scene", true)] {
        let mut samples: Vec<Samples> = variants.iter().map(|_| Samples::default()).collect();
        for i in 0..args.scenes {
            let seed = args.seed + i as u64 + if full { 1_000 } else { 0 };
            let objects = if full { 8 } else { 1 + (i % 8) };
            let folder = dir.path().join(format!("scene_{seed}"));
            let generated = generate(&SceneRequest::new(seed, objects)).with_context(|| format!("scene {seed}"))?;
            let rendered = render(&generated.scene, &RenderOptions { seed, ..RenderOptions::default() });
            write_scene_folder(&folder, &generated.scene, &rendered)?;
            let target = (!full).then(|| rendered.truth.objects[0].class.clone());
            let loaded = load_frame(&folder, DetectorChoice::GroundTruth)?;
            for (variant, taken) in variants.iter().zip(&mut samples) {
                let detector: &dyn Detector2d = match &variant.models {
                    Some(m) => m,
                    None => loaded.detector.as_ref(),
                };
                detector_name = detector.name();
                let config = RcvConfig { threads: variant.threads, ..rcv_config(variant.config_file, loaded.base_from_camera.as_ref())? };
                let rcv = Rcv { image_detector: detector, view_detector: detector, config };
                if i == 0 {
                    rcv.detect(&loaded.frame, target.as_deref())?; // loads the models, warms the caches
                }
                let start = Instant::now();
                let output = rcv.detect(&loaded.frame, target.as_deref())?;
                let total_ms = start.elapsed().as_secs_f64() * 1000.0;
                taken.with_box += usize::from(!output.detections.is_empty());
                taken.steps += output.detections.iter().map(|d| d.steps).sum::<usize>();
                taken.objects_found += output.detections.len();
                let StageTimings { image_detector_ms, view_detector_ms, frustum_ms, axes_ms, pseudo_view_ms, boxes_ms } = output.timings;
                taken.frustum.push(frustum_ms);
                taken.axes.push(axes_ms);
                taken.rendering.push(pseudo_view_ms);
                taken.boxes.push(boxes_ms);
                taken.totals.push(total_ms);
                taken.camera.push(image_detector_ms);
                taken.view.push(view_detector_ms);
                taken.geometry.push((total_ms - image_detector_ms - view_detector_ms).max(0.0));
            }
            if (i + 1) % 10 == 0 {
                eprintln!("bench detect: {case}, {}/{} scenes", i + 1, args.scenes);
            }
        }
        let budget_ms = if full { FULL_SCENE_BUDGET_MS } else { FRAME_PERIOD_MS };
        let first = samples[0].totals.clone();
        let results = variants
            .iter()
            .zip(samples)
            .map(|(variant, mut taken)| {
                let mut ratios: Vec<f64> = taken.totals.iter().zip(&first).map(|(t, f)| t / f).collect();
                let total = Spread::of(&mut taken.totals);
                CaseResult {
                    case: case.into(),
                    threads: variant.threads,
                    config: variant.config_file.map_or_else(|| "defaults".to_owned(), |p| p.display().to_string()),
                    runs: args.scenes,
                    runs_with_a_box: taken.with_box,
                    mean_steps: taken.steps as f64 / taken.objects_found.max(1) as f64,
                    median_over_budget: total.median_ms / budget_ms,
                    median_ratio_to_first: Spread::of(&mut ratios).median_ms,
                    total,
                    camera_inference: Spread::of(&mut taken.camera),
                    view_inference: Spread::of(&mut taken.view),
                    geometry: Spread::of(&mut taken.geometry),
                    geometry_stages: GeometryStages {
                        frustum: Spread::of(&mut taken.frustum),
                        axes: Spread::of(&mut taken.axes),
                        rendering: Spread::of(&mut taken.rendering),
                        boxes: Spread::of(&mut taken.boxes),
                    },
                    budget_ms,
                }
            })
            .collect();
        by_case.push(results);
    }
    // Rows by variant, each with both cases.
    let mut cases = Vec::new();
    for v in 0..variants.len() {
        cases.extend(by_case.iter().map(|results| results[v].clone()));
    }
    let report = BenchDetectReport { detector: detector_name, cases };
    print_report(&report);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

fn print_report(report: &BenchDetectReport) {
    println!("RCV on 640x480 frames, detector {} (ms: median / p90)", report.detector);
    println!(
        "{:<11} {:>7} {:>5} {:>5} {:>13} {:>13} {:>13} {:>13} {:>8} {:>10} {:>8}  config",
        "case", "threads", "boxes", "steps", "total", "camera model", "view model", "geometry", "budget", "median/bud", "vs first"
    );
    for c in &report.cases {
        let cell = |s: &Spread| format!("{:.1} / {:.1}", s.median_ms, s.p90_ms);
        println!(
            "{:<11} {:>7} {:>2}/{:<2} {:>5.2} {:>13} {:>13} {:>13} {:>13} {:>8.0} {:>10.2} {:>8.2}  {}",
            c.case,
            c.threads,
            c.runs_with_a_box,
            c.runs,
            c.mean_steps,
            cell(&c.total),
            cell(&c.camera_inference),
            cell(&c.view_inference),
            cell(&c.geometry),
            c.budget_ms,
            c.median_over_budget,
            c.median_ratio_to_first,
            c.config
        );
    }
    println!("geometry by stage (ms, median): frustum, normals and axes, rendering, boxes and NMS");
    for c in &report.cases {
        let g = &c.geometry_stages;
        println!(
            "{:<11} {:>7} {:>8.2} {:>8.2} {:>8.2} {:>8.2}  {}",
            c.case, c.threads, g.frustum.median_ms, g.axes.median_ms, g.rendering.median_ms, g.boxes.median_ms, c.config
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_takes_the_median_and_the_90th_percentile() {
        let mut v: Vec<f64> = (1..=11).rev().map(f64::from).collect();
        let s = Spread::of(&mut v);
        assert_eq!((s.median_ms, s.p90_ms), (6.0, 10.0));
    }

    #[test]
    fn each_thread_count_runs_both_cases_with_the_shipped_models() {
        let dir = tempfile::tempdir().expect("temp dir");
        let json = dir.path().join("bench.json");
        run(&BenchDetectArgs { scenes: 1, seed: 70_000, detector: DetectorChoice::Onnx, threads: vec![1, 2], config: Vec::new(), json: Some(json.clone()) })
            .expect("runs (needs ONNX Runtime: scripts/setup.sh)");
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(json).expect("json")).expect("parses");
        let rows: Vec<(String, u64)> = report["cases"]
            .as_array()
            .expect("cases")
            .iter()
            .map(|c| (c["case"].as_str().expect("case").to_owned(), c["threads"].as_u64().expect("threads")))
            .collect();
        let expected: Vec<(String, u64)> =
            [("one target", 1), ("full scene", 1), ("one target", 2), ("full scene", 2)].iter().map(|(c, t)| (c.to_string(), *t)).collect();
        assert_eq!(rows, expected);
        let bad = run(&BenchDetectArgs { scenes: 1, seed: 70_000, detector: DetectorChoice::Onnx, threads: vec![0], config: Vec::new(), json: None });
        assert!(bad.expect_err("0 threads").to_string().contains("--threads"));
    }

    #[test]
    fn configuration_files_are_variants_run_on_the_same_scenes_and_compared_with_the_first() {
        let dir = tempfile::tempdir().expect("temp dir");
        let (early, late, json) = (dir.path().join("early.json"), dir.path().join("late.json"), dir.path().join("bench.json"));
        std::fs::write(&early, r#"{"axes_checked_before_views": true}"#).expect("write");
        std::fs::write(&late, r#"{"axes_checked_before_views": false}"#).expect("write");
        let args = |config: Vec<PathBuf>, json: Option<PathBuf>| BenchDetectArgs {
            scenes: 3,
            seed: 70_000,
            detector: DetectorChoice::GroundTruth,
            threads: Vec::new(),
            config,
            json,
        };
        run(&args(vec![early.clone(), late.clone()], Some(json.clone()))).expect("runs");
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(json).expect("json")).expect("parses");
        let cases = report["cases"].as_array().expect("cases");
        let rows: Vec<(&str, &str)> = cases.iter().map(|c| (c["case"].as_str().expect("case"), c["config"].as_str().expect("config"))).collect();
        let (e, l) = (early.to_str().expect("utf-8"), late.to_str().expect("utf-8"));
        assert_eq!(rows, [("one target", e), ("full scene", e), ("one target", l), ("full scene", l)]);
        for c in &cases[..2] {
            assert_eq!(c["median_ratio_to_first"], 1.0, "the first variant against itself");
        }
        for (early_row, late_row) in cases[..2].iter().zip(&cases[2..]) {
            // Checking the axes before the views never takes more steps.
            assert!(early_row["mean_steps"].as_f64() <= late_row["mean_steps"].as_f64(), "{early_row} {late_row}");
            assert!(late_row["median_ratio_to_first"].as_f64().expect("ratio") > 0.0);
        }
        let missing = run(&args(vec![dir.path().join("absent.json")], None));
        assert!(missing.expect_err("no such file").to_string().contains("absent.json"));
    }

    #[test]
    fn the_ground_truth_detector_runs_both_cases_within_reason() {
        let dir = tempfile::tempdir().expect("temp dir");
        let json = dir.path().join("bench.json");
        run(&BenchDetectArgs { scenes: 2, seed: 70_000, detector: DetectorChoice::GroundTruth, threads: vec![4], config: Vec::new(), json: Some(json.clone()) }).expect("runs");
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(json).expect("json")).expect("parses");
        let cases = report["cases"].as_array().expect("cases");
        assert_eq!(cases.len(), 2);
        for c in cases {
            assert_eq!(c["runs_with_a_box"], 2, "{c}");
            assert!(c["total"]["median_ms"].as_f64().expect("ms") > 0.0);
        }
    }
}
