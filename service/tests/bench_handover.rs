//! The handover benchmark, run the way a user runs it (the real binary, real
//! files), and the safety properties checked on every step of benchmark trials.

use std::path::Path;
use std::process::{Command, Output};

use handover_core::mpc::{ActionLimits, DeepMpcConfig, HandoverController, Observation, PiConfig};
use handover_service::handover_trials::ControllerSpec;
use handover_service::handover_trials::trial::{Recording, TrialConfig, run_trial};
use nalgebra::Vector3;

fn handover(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_handover")).args(args).output().expect("the handover binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn font_installed() -> bool {
    handover_service::handover_trials::plot::FONT_CANDIDATES.iter().any(|p| Path::new(p).is_file())
        || std::env::var_os("HANDOVER_FONT").is_some()
}

#[test]
fn bench_handover_runs_end_to_end_and_reports_every_field_within_the_cap() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("report.json");
    let plot = dir.path().join("distance.png");
    let mut args = vec![
        "bench",
        "handover",
        "--controller",
        "deep-mpc,deep-mpc-velocity,pi,known-dynamics",
        "--trials",
        "2",
        "--seed",
        "3",
        "--speed-band",
        "15-20",
        "--out",
        out.to_str().expect("utf-8"),
    ];
    if font_installed() {
        args.extend(["--plot", plot.to_str().expect("utf-8")]);
    }
    let result = handover(&args);
    assert!(result.status.success(), "{}", text(&result.stderr));
    let stdout = text(&result.stdout);
    assert!(stdout.contains("deep-mpc / pi"), "the thesis-style ratio is printed: {stdout}");

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("report")).expect("json");
    let cap = report["speed_cap_m_s"].as_f64().expect("cap");
    assert!((cap - 0.20).abs() < 1e-12, "the band's top: {cap}");
    let controllers = report["controllers"].as_array().expect("controllers");
    assert_eq!(controllers.len(), 4);
    for c in controllers {
        let name = c["name"].as_str().expect("name");
        for field in [
            "mean_handover_time_s",
            "median_handover_time_s",
            "mean_path_length_m",
            "max_peak_speed_m_s",
            "mean_rms_jerk_m_s3",
            "successes",
        ] {
            assert!(c["summary"][field].is_number(), "{name}: summary.{field} missing");
        }
        let trials = c["trials"].as_array().expect("trials");
        assert_eq!(trials.len(), 2);
        for t in trials {
            for field in ["seed", "success", "path_length_m", "peak_speed_m_s", "rms_jerk_m_s3", "peak_jerk_m_s3"] {
                assert!(!t[field].is_null(), "{name}: trial field {field} missing");
            }
            let peak = t["peak_speed_m_s"].as_f64().expect("peak speed");
            assert!(peak <= cap + 1e-9, "{name}: peak speed {peak} above the cap {cap}");
            assert!(peak > 0.5 * cap, "{name}: the arm moved ({peak})");
            if t["success"].as_bool().expect("success") {
                assert!(t["handover_time_s"].as_f64().expect("time") > 0.5, "{name}: at least the hold time");
            }
        }
    }
    let ratios = report["ratios"].as_array().expect("ratios");
    assert!(ratios.iter().any(|r| r["controller"] == "deep-mpc" && r["baseline"] == "pi" && r["ratio"].is_number()));
    let headroom = ratios.iter().find(|r| r["controller"] == "known-dynamics").expect("the headroom is reported");
    assert!(headroom["ratio"].is_number() && headroom["goal_at_most"].is_null(), "no goal for the reference");
    assert!(stdout.contains("the headroom, no goal"), "{stdout}");
    if font_installed() {
        let img = image::open(&plot).expect("a readable PNG").to_rgb8();
        assert_eq!(img.dimensions(), (1000, 600));
    }

    // Path 1 (via the fixed intermediate position) releases too.
    let result = handover(&[
        "bench",
        "handover",
        "--controller",
        "pi",
        "--trials",
        "1",
        "--path",
        "1",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(result.status.success(), "{}", text(&result.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("report")).expect("json");
    assert_eq!(report["controllers"][0]["trials"][0]["success"], true, "path 1 hands over");

    // Overlapping tuning and evaluation seeds are refused.
    let result = handover(&[
        "bench",
        "handover",
        "--controller",
        "pi-tuned",
        "--trials",
        "5",
        "--seed",
        "0",
        "--tuning-seed",
        "3",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(!result.status.success());
    assert!(text(&result.stderr).contains("overlap"), "{}", text(&result.stderr));
}

/// A controller that ignores the limits it is given: it asks to jump twice past
/// the hand (and a metre up) in one step, so only the supervisor stands between
/// it and the arm.
struct Reckless;

impl HandoverController for Reckless {
    fn reset(&mut self) {}

    fn act(&mut self, observation: &Observation, _limits: &ActionLimits) -> Vector3<f64> {
        2.0 * observation.relative_position + Vector3::new(0.0, 0.0, 1.0)
    }

    fn observe_transition(&mut self, _executed: &Vector3<f64>, _next: &Observation) {}
}

#[test]
fn the_supervisor_keeps_every_step_of_benchmark_trials_under_the_cap_and_in_the_workspace() {
    // A workspace lower than many delivery points (up to 0.41 m), so the box binds too.
    let mut config = TrialConfig::default();
    config.workspace.max.z = 0.33;
    let cap = config.speed_cap_m_s();
    let mut interventions = 0;
    let mut controllers: Vec<Box<dyn HandoverController>> = vec![
        ControllerSpec::DeepMpc(DeepMpcConfig::velocity_aware()).build().expect("controller"),
        ControllerSpec::Pi(PiConfig { kp_per_s: 20.0, ki_per_s2: 5.0, ..PiConfig::default() })
            .build()
            .expect("controller"),
        Box::new(Reckless),
    ];
    let recording = Recording { trace: true, steps: true, transitions: false };
    for controller in &mut controllers {
        for seed in 100..104 {
            let trial = run_trial(controller.as_mut(), &config, seed, recording).expect("trial");
            assert!(!trial.steps.is_empty() && !trial.trace.is_empty());
            for step in &trial.steps {
                assert!(step.commanded_speed_m_s <= step.cap_m_s + 1e-12, "seed {seed}: {step:?}");
                assert!(step.cap_m_s <= cap, "seed {seed}: cap above the band");
                assert!(step.target_in_workspace, "seed {seed}: target outside the workspace at {step:?}");
                assert!(step.commanded_m <= cap * 0.5 + 1e-12, "seed {seed}: step {step:?}");
            }
            for p in &trial.trace {
                assert!(p.speed_m_s <= cap + 1e-9, "seed {seed}: {} m/s at t = {}", p.speed_m_s, p.t_s);
                let g = nalgebra::Point3::from(p.gripper);
                assert!(config.workspace.contains(&g), "seed {seed}: gripper at {g} outside the workspace");
            }
            assert!(trial.peak_speed_m_s <= cap + 1e-9);
            assert_eq!(trial.arm_refusals, 0, "seed {seed}: the arm refused a move");
            interventions += trial.interventions;
        }
    }
    assert!(interventions > 20, "the supervisor had to act: {interventions} interventions");
}
