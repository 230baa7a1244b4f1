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
//! for a full scene. One untimed run first loads the models. With
//! `--threads 1,2` both cases run once per thread count (sessions per model,
//! one thread each, and RCV's geometry threads), so the counts are compared on
//! the same scenes in one run.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use handover_core::detector2d::Detector2d;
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
    /// Threads: sessions per model (one thread each) and RCV's for its geometry, one run of both
    /// cases for each (comma-separated, so the counts are compared in one run on the
    /// same machine state); by default `HANDOVER_DETECTOR_THREADS`, else the cores up to 4. The
    /// ground-truth detector runs once, on one thread.
    #[arg(long, value_delimiter = ',')]
    pub threads: Vec<usize>,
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
    /// Sessions per model and RCV's geometry threads (1 for the ground-truth detector).
    pub threads: usize,
    /// Runs timed.
    pub runs: usize,
    /// Runs that gave at least one box of the requested class (one target) or any box.
    pub runs_with_a_box: usize,
    /// Frame to boxes.
    pub total: Spread,
    /// Camera-image model.
    pub camera_inference: Spread,
    /// Pseudo-view model, summed over the steps.
    pub view_inference: Spread,
    /// Everything else: frustum, normals and axes, rendering, boxes, NMS.
    pub geometry: Spread,
    /// The budget, ms.
    pub budget_ms: f64,
    /// Median total over the budget (below 1 meets it).
    pub median_over_budget: f64,
}

/// The benchmark's report.
#[derive(Debug, Serialize)]
pub struct BenchDetectReport {
    /// Detector name.
    pub detector: String,
    /// Both cases.
    pub cases: Vec<CaseResult>,
}

/// Runs the benchmark and prints a table.
pub fn run(args: &BenchDetectArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.scenes > 0, "--scenes must be at least 1");
    let thread_counts = match (args.detector, args.threads.is_empty()) {
        (DetectorChoice::GroundTruth, _) => vec![1],
        (DetectorChoice::Onnx, true) => vec![crate::robot::perception::detector_threads()?],
        (DetectorChoice::Onnx, false) => args.threads.clone(),
    };
    anyhow::ensure!(thread_counts.iter().all(|n| (1..=64).contains(n)), "--threads: each count must be from 1 to 64");
    let dir = tempfile::tempdir().context("a temporary folder for the scenes")?;
    let mut detector_name = String::new();
    let mut cases = Vec::new();
    for &threads in &thread_counts {
        let models = match args.detector {
            DetectorChoice::GroundTruth => None,
            DetectorChoice::Onnx => {
                let (camera, view) = crate::robot::perception::model_paths();
                Some(crate::robot::perception::load_models_with_threads(&camera, &view, threads)?)
            }
        };
        for (case, full) in [("one target", false), ("full scene", true)] {
            let (mut totals, mut camera, mut view, mut geometry) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            let mut with_box = 0;
            for i in 0..args.scenes {
                let seed = args.seed + i as u64 + if full { 1_000 } else { 0 };
                let objects = if full { 8 } else { 1 + (i % 8) };
                let folder = dir.path().join(format!("scene_{seed}"));
                let generated = generate(&SceneRequest::new(seed, objects)).with_context(|| format!("scene {seed}"))?;
                let rendered = render(&generated.scene, &RenderOptions { seed, ..RenderOptions::default() });
                write_scene_folder(&folder, &generated.scene, &rendered)?;
                let target = (!full).then(|| rendered.truth.objects[0].class.clone());
                let loaded = load_frame(&folder, DetectorChoice::GroundTruth)?;
                let detector: &dyn Detector2d = match &models {
                    Some(m) => m,
                    None => loaded.detector.as_ref(),
                };
                detector_name = detector.name();
                let config = RcvConfig { threads, ..rcv_config(None, loaded.base_from_camera.as_ref())? };
                let rcv = Rcv { image_detector: detector, view_detector: detector, config };
                if i == 0 {
                    rcv.detect(&loaded.frame, target.as_deref())?; // loads the models, warms the caches
                }
                let start = Instant::now();
                let output = rcv.detect(&loaded.frame, target.as_deref())?;
                let total_ms = start.elapsed().as_secs_f64() * 1000.0;
                with_box += usize::from(!output.detections.is_empty());
                let StageTimings { image_detector_ms, view_detector_ms, .. } = output.timings;
                totals.push(total_ms);
                camera.push(image_detector_ms);
                view.push(view_detector_ms);
                geometry.push((total_ms - image_detector_ms - view_detector_ms).max(0.0));
                if (i + 1) % 10 == 0 {
                    eprintln!("bench detect: {case}, {threads} thread(s), {}/{} scenes", i + 1, args.scenes);
                }
            }
            let budget_ms = if full { FULL_SCENE_BUDGET_MS } else { FRAME_PERIOD_MS };
            let total = Spread::of(&mut totals);
            cases.push(CaseResult {
                case: case.into(),
                threads,
                runs: args.scenes,
                runs_with_a_box: with_box,
                median_over_budget: total.median_ms / budget_ms,
                total,
                camera_inference: Spread::of(&mut camera),
                view_inference: Spread::of(&mut view),
                geometry: Spread::of(&mut geometry),
                budget_ms,
            });
        }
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
        "{:<11} {:>7} {:>5} {:>13} {:>13} {:>13} {:>13} {:>8} {:>10}",
        "case", "threads", "boxes", "total", "camera model", "view model", "geometry", "budget", "median/bud"
    );
    for c in &report.cases {
        let cell = |s: &Spread| format!("{:.1} / {:.1}", s.median_ms, s.p90_ms);
        println!(
            "{:<11} {:>7} {:>2}/{:<2} {:>13} {:>13} {:>13} {:>13} {:>8.0} {:>10.2}",
            c.case,
            c.threads,
            c.runs_with_a_box,
            c.runs,
            cell(&c.total),
            cell(&c.camera_inference),
            cell(&c.view_inference),
            cell(&c.geometry),
            c.budget_ms,
            c.median_over_budget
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
        run(&BenchDetectArgs { scenes: 1, seed: 70_000, detector: DetectorChoice::Onnx, threads: vec![1, 2], json: Some(json.clone()) })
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
        let bad = run(&BenchDetectArgs { scenes: 1, seed: 70_000, detector: DetectorChoice::Onnx, threads: vec![0], json: None });
        assert!(bad.expect_err("0 threads").to_string().contains("--threads"));
    }

    #[test]
    fn the_ground_truth_detector_runs_both_cases_within_reason() {
        let dir = tempfile::tempdir().expect("temp dir");
        let json = dir.path().join("bench.json");
        run(&BenchDetectArgs { scenes: 2, seed: 70_000, detector: DetectorChoice::GroundTruth, threads: vec![4], json: Some(json.clone()) }).expect("runs");
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(json).expect("json")).expect("parses");
        let cases = report["cases"].as_array().expect("cases");
        assert_eq!(cases.len(), 2);
        for c in cases {
            assert_eq!(c["runs_with_a_box"], 2, "{c}");
            assert!(c["total"]["median_ms"].as_f64().expect("ms") > 0.0);
        }
    }
}
