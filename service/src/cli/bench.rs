//! `handover bench ...`: benchmarks of the handover motion in the simulator.
//!
//! - `bench handover`: direct handovers into a moving hand with Deep-MPC and PI
//!   controllers (thesis 7.3.3, Table 7.2: 7 s with Deep-MPC, 10 s with PI);
//!   prints a table, writes JSON and, with `--plot`, a PNG of the hand-gripper
//!   distance over one trial;
//! - `bench transition-models`: Fig. 7.5, the residual against the direct
//!   transition model learning online from the same 2,000 transitions, as a PNG.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use handover_core::handover_motion::SpeedBand;
use handover_core::mpc::{DeepMpcConfig, HandRollout, PiConfig, PlanDescent};
use nalgebra::Point3;
use serde::Serialize;

use crate::handover_trials::controllers::{MpcSearchResult, PiSearchResult, SessionResult};
use crate::handover_trials::plot::{LinePlot, PALETTE, ReferenceLine, Series, moving_average, write_png};
use crate::handover_trials::transition_models::{ModelComparison, compare_transition_models};
use crate::handover_trials::trial::Recording;
use crate::handover_trials::{
    ControllerKind, ControllerSpec, MpcSearch, PerceptionConfig, PiSearch, TrialConfig, run_session, tune_deep_mpc,
    tune_pi,
};

/// Benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Load benchmark of `handover serve` on loopback against a bare axum endpoint: throughput, latency, event fan-out.
    Service(super::bench_service::BenchServiceArgs),
    /// RCV's time per frame with the shipped 2D detectors: one target and a full scene, inference against geometry.
    Detect(super::bench_detect::BenchDetectArgs),
    /// Direct handovers into a moving hand: Deep-MPC against PI (thesis Table 7.2).
    Handover(HandoverBenchArgs),
    /// Fig. 7.5: residual vs direct transition model, online, on the same transitions.
    TransitionModels(TransitionModelsArgs),
}

/// Which of the interaction model's paths (Table 8.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PathChoice {
    /// Path 1: first to a fixed intermediate position, then track the hand.
    #[value(name = "1")]
    One,
    /// Path 2: track the hand directly (the default).
    #[value(name = "2")]
    Two,
}

/// The fixed intermediate position of path 1, robot base frame: high above the
/// near edge of the handover zone, inside the workspace.
pub const PATH_1_VIA: [f64; 3] = [0.4, -0.12, 0.4];

/// The simulated trial's options shared by the benchmarks.
#[derive(Debug, Clone, Args)]
pub struct TrialArgs {
    /// The user's speed band in cm/s (thesis Table 8.1); its top caps the gripper's speed.
    #[arg(long, default_value = "20-25")]
    pub speed_band: SpeedBand,
    /// Hand detections per second (RCV runs at about 7 Hz, thesis 5.3.5).
    #[arg(long, default_value_t = 7.0)]
    pub detection_hz: f64,
    /// Delay from a frame's capture to its detection, ms.
    #[arg(long, default_value_t = 100.0)]
    pub latency_ms: f64,
    /// Detection noise, standard deviation per axis, mm.
    #[arg(long, default_value_t = 5.0)]
    pub noise_mm: f64,
    /// Relative jitter of the interval between frames.
    #[arg(long, default_value_t = 0.1)]
    pub jitter: f64,
    /// Probability that a frame gives no detection (occlusion).
    #[arg(long, default_value_t = 0.05)]
    pub miss_rate: f64,
    /// The gripper must come this close to the delivery point, cm.
    #[arg(long, default_value_t = 3.0)]
    pub handover_distance_cm: f64,
    /// For this long before releasing, s.
    #[arg(long, default_value_t = 0.5)]
    pub hold_s: f64,
    /// Hold position when the hand has not been seen for this long, s.
    #[arg(long, default_value_t = 0.5)]
    pub lost_hand_timeout_s: f64,
    /// A trial that has not released by then failed, s.
    #[arg(long, default_value_t = 30.0)]
    pub timeout_s: f64,
    /// Fit the hand's velocity over this many detections and give it to the controllers (0: don't).
    #[arg(long, default_value_t = 5)]
    pub hand_velocity_window: usize,
    /// Path 2 (track directly) or path 1 (via a fixed intermediate position first).
    #[arg(long, value_enum, default_value = "2")]
    pub path: PathChoice,
}

impl TrialArgs {
    /// The trial configuration these options describe.
    pub fn config(&self) -> anyhow::Result<TrialConfig> {
        let defaults = TrialConfig::default();
        let mut handover = defaults.handover;
        handover.handover_distance_m = self.handover_distance_cm / 100.0;
        handover.hold_time_s = self.hold_s;
        handover.lost_hand_timeout_s = self.lost_hand_timeout_s;
        handover.approach_lookahead_s = 1.0 / self.detection_hz;
        handover.approach_limits.max_speed_m_s = self.speed_band.cap_m_s();
        handover.via_position = match self.path {
            PathChoice::One => Some(Point3::from(PATH_1_VIA)),
            PathChoice::Two => None,
        };
        if let Some(via) = handover.via_position {
            anyhow::ensure!(
                defaults.workspace.contains(&via),
                "path 1's intermediate position {via} is outside the workspace"
            );
        }
        let config = TrialConfig {
            speed_band: self.speed_band,
            perception: PerceptionConfig {
                rate_hz: self.detection_hz,
                latency_s: self.latency_ms / 1000.0,
                noise_m: self.noise_mm / 1000.0,
                jitter: self.jitter,
                miss_rate: self.miss_rate,
            },
            handover,
            timeout_s: self.timeout_s,
            hand_velocity_window: self.hand_velocity_window,
            ..defaults
        };
        config.validate()?;
        Ok(config)
    }
}

/// Options of `handover bench handover`.
#[derive(Debug, Args)]
pub struct HandoverBenchArgs {
    /// Controllers to compare (comma-separated): deep-mpc, deep-mpc-velocity, pi, pi-tuned,
    /// deep-mpc-velocity-tuned, and known-dynamics (the headroom: the exact dynamics instead of a learned model).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "deep-mpc,deep-mpc-velocity,pi,pi-tuned,deep-mpc-velocity-tuned,known-dynamics"
    )]
    pub controller: Vec<ControllerKind>,
    /// Evaluation trials per controller (the same trials for each).
    #[arg(long, default_value_t = 50)]
    pub trials: usize,
    /// Seed of the first evaluation trial; trial i uses seed + i.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Proportional gain of `pi`, 1/s (default: Deep-MPC's proportional initialiser's).
    #[arg(long)]
    pub pi_kp: Option<f64>,
    /// Integral gain of `pi`, 1/s^2.
    #[arg(long, default_value_t = 0.5)]
    pub pi_ki: f64,
    /// Tuning trials for `pi-tuned` and `deep-mpc-velocity-tuned`.
    #[arg(long, default_value_t = 50)]
    pub tuning_trials: usize,
    /// Seed of the first tuning trial (default: seed + 1,000,000); must not overlap the evaluation trials.
    #[arg(long)]
    pub tuning_seed: Option<u64>,
    /// Give Deep-MPC a fresh model at every trial instead of learning across them.
    #[arg(long)]
    pub fresh_model: bool,
    /// Gain of Deep-MPC's proportional initialiser, 1/s (default: Table 7.1 setup, 3 /s).
    #[arg(long)]
    pub mpc_p_gain: Option<f64>,
    /// Deep-MPC's trust radius: how far (fraction of a max step) the optimised actions may leave the P plan.
    #[arg(long)]
    pub mpc_trust_radius: Option<f64>,
    /// The one-step prediction error (mm) at which Deep-MPC stops trusting its model
    /// (default: 2.5 x the error floor the detection noise alone gives, sqrt(6) x noise, at least 10 mm).
    #[arg(long)]
    pub mpc_distrust_mm: Option<f64>,
    /// How the velocity-aware Deep-MPC continues the hand's motion over its horizon: its
    /// model's predictions (the default) or the observed displacement held constant.
    #[arg(long, value_enum)]
    pub mpc_hand_rollout: Option<HandRolloutChoice>,
    /// How Deep-MPC descends its plan: on the waypoints (preconditioned, the default) or on
    /// the actions (Eq. 7.2 verbatim).
    #[arg(long, value_enum)]
    pub mpc_descent: Option<DescentChoice>,
    /// The trial and options shared with the other benchmarks.
    #[command(flatten)]
    pub trial: TrialArgs,
    /// JSON report.
    #[arg(long)]
    pub out: PathBuf,
    /// PNG of the hand-gripper distance over one trial for every controller.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Which trial to plot (0-based).
    #[arg(long, default_value_t = 0)]
    pub plot_trial: usize,
}

/// The coordinates Deep-MPC's plan is descended in (`PlanDescent`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DescentChoice {
    /// On the cumulative displacements, nominal Hessian 2 I.
    Waypoints,
    /// On the actions, Eq. 7.2 verbatim, step eta / kappa(H).
    Actions,
}

/// How the velocity-aware rollout continues the hand (`HandRollout`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum HandRolloutChoice {
    /// The model's own predictions.
    Predicted,
    /// The observed displacement, held.
    Constant,
}

/// Options of `handover bench transition-models`.
#[derive(Debug, Args)]
pub struct TransitionModelsArgs {
    /// Transitions to learn from (the thesis collected 2,000).
    #[arg(long, default_value_t = 2000)]
    pub transitions: usize,
    /// Held-out transitions, from other trials.
    #[arg(long, default_value_t = 200)]
    pub held_out: usize,
    /// Seed of the first trial the transitions come from.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The trial options.
    #[command(flatten)]
    pub trial: TrialArgs,
    /// The PNG plot.
    #[arg(long)]
    pub out: PathBuf,
    /// The curves as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Runs a bench command.
pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Handover(args) => handover(&args),
        BenchCommand::TransitionModels(args) => transition_models(&args),
        BenchCommand::Service(args) => super::bench_service::run(&args),
        BenchCommand::Detect(args) => super::bench_detect::run(&args),
    }
}

/// A ratio of mean handover times and whether it meets its goal.
#[derive(Debug, Clone, Serialize)]
pub struct Ratio {
    /// The controller in the numerator.
    pub controller: String,
    /// The baseline in the denominator.
    pub baseline: String,
    /// Mean handover time of the controller, s.
    pub controller_mean_s: f64,
    /// Mean handover time of the baseline, s.
    pub baseline_mean_s: f64,
    /// `controller_mean_s / baseline_mean_s`.
    pub ratio: f64,
    /// Mean over the (shared) trials of controller time minus baseline time, s.
    pub paired_mean_difference_s: f64,
    /// Standard error of that mean, s.
    pub paired_standard_error_s: f64,
    /// Trials where the controller released earlier / later than the baseline.
    pub controller_faster: usize,
    /// Trials where the baseline released earlier.
    pub baseline_faster: usize,
    /// The goal: the ratio at most this; none for the `known-dynamics`
    /// reference, which shows the headroom.
    pub goal_at_most: Option<f64>,
    /// Whether the goal is met.
    pub met: Option<bool>,
}

/// The JSON report of `bench handover`.
#[derive(Debug, Serialize)]
pub struct HandoverReport {
    /// `handover-bench`.
    pub format: &'static str,
    /// 1.
    pub version: u32,
    /// The trial configuration.
    pub config: TrialConfig,
    /// The speed cap, m/s.
    pub speed_cap_m_s: f64,
    /// First evaluation seed.
    pub seed: u64,
    /// Evaluation trials per controller.
    pub trials: usize,
    /// The PI gain search, when `pi-tuned` ran.
    pub pi_tuning: Option<PiSearchResult>,
    /// The Deep-MPC search, when `deep-mpc-velocity-tuned` ran.
    pub mpc_tuning: Option<MpcSearchResult>,
    /// One entry per controller.
    pub controllers: Vec<SessionResult>,
    /// Mean-time ratios: Deep-MPC against the thesis-style PI (goal 0.7, the
    /// thesis' 7 s / 10 s) and against the tuned PI (goal 1.0).
    pub ratios: Vec<Ratio>,
}

fn handover(args: &HandoverBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.trials > 0, "--trials must be at least 1");
    let config = args.trial.config()?;
    let mpc = deep_mpc_config(args, &config, DeepMpcConfig::default());
    let seeds: Vec<u64> = (0..args.trials as u64).map(|i| args.seed + i).collect();
    let mut kinds: Vec<ControllerKind> = Vec::new();
    for k in &args.controller {
        if !kinds.contains(k) {
            kinds.push(*k);
        }
    }
    let mut pi_tuning = None;
    let mut mpc_tuning = None;
    let tuned = [ControllerKind::PiTuned, ControllerKind::DeepMpcVelocityTuned];
    if kinds.iter().any(|k| tuned.contains(k)) {
        anyhow::ensure!(args.tuning_trials > 0, "--tuning-trials must be at least 1 for the tuned controllers");
        let first = args.tuning_seed.unwrap_or(args.seed.wrapping_add(1_000_000));
        let tuning: Vec<u64> = (0..args.tuning_trials as u64).map(|i| first.wrapping_add(i)).collect();
        let eval: HashSet<u64> = seeds.iter().copied().collect();
        anyhow::ensure!(
            tuning.iter().all(|s| !eval.contains(s)),
            "tuning trials (seeds {first}..) overlap the evaluation trials (seeds {}..{}): pick another --tuning-seed",
            args.seed,
            args.seed + args.trials as u64
        );
        let seeds_text = format!("{} trials (seeds {first}..{})", tuning.len(), first + tuning.len() as u64);
        if kinds.contains(&ControllerKind::PiTuned) {
            println!("tuning PI gains on {seeds_text} ...");
            let result = tune_pi(&PiSearch::new(tuning.clone()), &config)?;
            println!(
                "  best: kp {:.2} /s, ki {:.3} /s^2: mean {:.2} s on the tuning trials ({} candidates)",
                result.best.kp_per_s,
                result.best.ki_per_s2,
                result.best.mean_handover_time_s,
                result.candidates.len()
            );
            pi_tuning = Some(result);
        }
        if kinds.contains(&ControllerKind::DeepMpcVelocityTuned) {
            println!("tuning Deep-MPC (velocity-aware) on {seeds_text} ...");
            let base = deep_mpc_config(args, &config, DeepMpcConfig::velocity_aware());
            let result = tune_deep_mpc(&MpcSearch::new(tuning), &base, &config)?;
            println!(
                "  best: P gain {:.2} /s, trust radius {:.2}: mean {:.2} s on the tuning trials ({} candidates)",
                result.best.p_gain_per_s,
                result.best.trust_radius,
                result.best.mean_handover_time_s,
                result.candidates.len()
            );
            mpc_tuning = Some(result);
        }
    }
    let traced = args.plot.as_ref().map(|_| args.plot_trial.min(args.trials - 1));
    let mut sessions = Vec::new();
    for kind in &kinds {
        let spec = match kind {
            ControllerKind::DeepMpc => ControllerSpec::DeepMpc(mpc.clone()),
            ControllerKind::DeepMpcVelocity => {
                ControllerSpec::DeepMpc(deep_mpc_config(args, &config, DeepMpcConfig::velocity_aware()))
            }
            ControllerKind::Pi => ControllerSpec::Pi(PiConfig {
                kp_per_s: args.pi_kp.unwrap_or(mpc.p_gain_per_s),
                ki_per_s2: args.pi_ki,
                ..PiConfig::default()
            }),
            ControllerKind::PiTuned => {
                let best = pi_tuning.as_ref().map(|t| t.best).context("PI tuning ran")?;
                ControllerSpec::Pi(PiConfig {
                    kp_per_s: best.kp_per_s,
                    ki_per_s2: best.ki_per_s2,
                    ..PiConfig::default()
                })
            }
            ControllerKind::DeepMpcVelocityTuned => {
                let best = mpc_tuning.as_ref().map(|t| t.best).context("Deep-MPC tuning ran")?;
                ControllerSpec::DeepMpc(DeepMpcConfig {
                    p_gain_per_s: best.p_gain_per_s,
                    trust_radius: best.trust_radius,
                    ..deep_mpc_config(args, &config, DeepMpcConfig::velocity_aware())
                })
            }
            ControllerKind::KnownDynamics => ControllerSpec::KnownDynamics,
        };
        let fresh = args.fresh_model && matches!(spec, ControllerSpec::DeepMpc(_));
        sessions.push(run_session(kind.name(), &spec, &config, &seeds, fresh, Recording::default(), traced)?);
    }
    let ratios = ratios(&sessions, args.pi_kp.is_none_or(|kp| kp == mpc.p_gain_per_s), config.timeout_s);
    print_table(&sessions, &config);
    for r in &ratios {
        let goal = match (r.goal_at_most, r.met) {
            (Some(goal), Some(met)) => format!("goal <= {goal:.2}: {}", if met { "met" } else { "NOT met" }),
            _ => "the headroom, no goal".to_string(),
        };
        println!(
            "{} / {}: {:.2} s / {:.2} s = {:.3} ({goal}); paired difference {:+.3} +- {:.3} s, faster in {} trials, slower in {}",
            r.controller,
            r.baseline,
            r.controller_mean_s,
            r.baseline_mean_s,
            r.ratio,
            r.paired_mean_difference_s,
            r.paired_standard_error_s,
            r.controller_faster,
            r.baseline_faster
        );
    }
    if let (Some(path), Some(k)) = (&args.plot, traced) {
        plot_distances(&sessions, &config, k, path)?;
        println!("distance plot of trial {k} (seed {}): {}", seeds[k], path.display());
    }
    let report = HandoverReport {
        format: "handover-bench",
        version: 1,
        config,
        speed_cap_m_s: config.speed_cap_m_s(),
        seed: args.seed,
        trials: args.trials,
        pi_tuning,
        mpc_tuning,
        controllers: sessions,
        ratios,
    };
    write_json(&args.out, &report)?;
    println!("report: {}", args.out.display());
    Ok(())
}

/// Deep-MPC's configuration for these trials: `base` with the command line's
/// overrides, and a distrust threshold above the detection-noise floor.
///
/// The controller's default `distrust_error_m` (1 cm) assumes exact
/// observations. With detection noise `sigma` per axis on both ends of a
/// transition, even a perfect model's one-step error has an RMS of
/// `sqrt(6) sigma` (12 mm at 5 mm), so the model would never earn any trust and
/// Deep-MPC would stay its P initialiser forever. **(decision)** The threshold
/// is 2.5 times that floor (a perfect model gets confidence 0.6), at least 1 cm.
pub fn deep_mpc_config(args: &HandoverBenchArgs, config: &TrialConfig, base: DeepMpcConfig) -> DeepMpcConfig {
    let floor = 6f64.sqrt() * config.perception.noise_m;
    DeepMpcConfig {
        p_gain_per_s: args.mpc_p_gain.unwrap_or(base.p_gain_per_s),
        trust_radius: args.mpc_trust_radius.unwrap_or(base.trust_radius),
        distrust_error_m: args.mpc_distrust_mm.map_or((2.5 * floor).max(base.distrust_error_m), |mm| mm / 1000.0),
        hand_rollout: match args.mpc_hand_rollout {
            None => base.hand_rollout,
            Some(HandRolloutChoice::Predicted) => HandRollout::Predicted,
            Some(HandRolloutChoice::Constant) => HandRollout::ConstantVelocity,
        },
        descent: match args.mpc_descent {
            None => base.descent,
            Some(DescentChoice::Waypoints) => PlanDescent::Waypoints,
            Some(DescentChoice::Actions) => PlanDescent::Actions,
        },
        ..base
    }
}

/// The thesis-style ratios (Deep-MPC variants over `pi`, goal 0.7; only when
/// `pi` has the P-initialiser's gain) and the fair ones (over `pi-tuned`, goal 1).
fn ratios(sessions: &[SessionResult], pi_is_thesis_style: bool, timeout_s: f64) -> Vec<Ratio> {
    let find = |name: &str| sessions.iter().find(|s| s.name == name);
    let mut out = Vec::new();
    for (baseline, goal) in [("pi", 0.7), ("pi-tuned", 1.0)] {
        if baseline == "pi" && !pi_is_thesis_style {
            continue;
        }
        let Some(b) = find(baseline) else { continue };
        for name in ["deep-mpc", "deep-mpc-velocity", "deep-mpc-velocity-tuned", "known-dynamics"] {
            if baseline == "pi" && name == "deep-mpc-velocity-tuned" {
                continue; // its P gain is not the thesis-style PI's
            }
            let goal = (name != "known-dynamics").then_some(goal);
            let Some(c) = find(name) else { continue };
            let ratio = c.summary.mean_handover_time_s / b.summary.mean_handover_time_s;
            let time = |t: &crate::handover_trials::TrialResult| t.handover_time_s.unwrap_or(timeout_s);
            let d: Vec<f64> = c.trials.iter().zip(&b.trials).map(|(x, y)| time(x) - time(y)).collect();
            let n = d.len().max(1) as f64;
            let mean = d.iter().sum::<f64>() / n;
            let var = d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
            out.push(Ratio {
                paired_mean_difference_s: mean,
                paired_standard_error_s: (var / n).sqrt(),
                controller_faster: d.iter().filter(|v| **v < -1e-9).count(),
                baseline_faster: d.iter().filter(|v| **v > 1e-9).count(),
                controller: name.into(),
                baseline: baseline.into(),
                controller_mean_s: c.summary.mean_handover_time_s,
                baseline_mean_s: b.summary.mean_handover_time_s,
                ratio,
                goal_at_most: goal,
                met: goal.map(|goal| if goal < 1.0 { ratio < goal } else { ratio <= goal }),
            });
        }
    }
    out
}

fn print_table(sessions: &[SessionResult], config: &TrialConfig) {
    println!(
        "speed band {} (cap {:.2} m/s), detection {:.1} Hz, latency {:.0} ms, noise {:.1} mm, miss rate {:.2}; \
         release after {:.1} s within {:.1} cm",
        config.speed_band,
        config.speed_cap_m_s(),
        config.perception.rate_hz,
        config.perception.latency_s * 1000.0,
        config.perception.noise_m * 1000.0,
        config.perception.miss_rate,
        config.handover.hold_time_s,
        config.handover.handover_distance_m * 100.0
    );
    println!(
        "{:<24} {:>6} {:>8} {:>10} {:>8} {:>7} {:>9} {:>9} {:>10} {:>10} {:>10}",
        "controller",
        "trials",
        "released",
        "mean t (s)",
        "median",
        "std",
        "ideal (s)",
        "path (m)",
        "peak m/s",
        "max m/s",
        "jerk m/s3"
    );
    for s in sessions {
        let m = &s.summary;
        println!(
            "{:<24} {:>6} {:>8} {:>10.2} {:>8.2} {:>7.2} {:>9.2} {:>9.3} {:>10.3} {:>10.3} {:>10.2}",
            s.name,
            m.trials,
            m.successes,
            m.mean_handover_time_s,
            m.median_handover_time_s,
            m.std_handover_time_s,
            m.mean_ideal_time_s,
            m.mean_path_length_m,
            m.mean_peak_speed_m_s,
            m.max_peak_speed_m_s,
            m.mean_rms_jerk_m_s3
        );
    }
}

fn plot_distances(sessions: &[SessionResult], config: &TrialConfig, trial: usize, path: &Path) -> anyhow::Result<()> {
    let mut series = Vec::new();
    for (i, s) in sessions.iter().enumerate() {
        let t = s.trials.get(trial).context("the plotted trial ran")?;
        let released = t.handover_time_s.map_or("no release".to_string(), |r| format!("released at {r:.2} s"));
        series.push(Series {
            label: format!("{} ({released})", s.name),
            points: t.trace.iter().map(|p| (p.t_s, p.distance_m * 100.0)).collect(),
            color: PALETTE[i % PALETTE.len()],
            width: 2,
        });
    }
    let seed = sessions.first().and_then(|s| s.trials.get(trial)).map_or(0, |t| t.seed);
    let plot = LinePlot {
        title: format!(
            "Hand-gripper distance, trial {trial} (seed {seed}), {} cap, RCV at {:.0} Hz",
            config.speed_band, config.perception.rate_hz
        ),
        x_label: "time (s)".into(),
        y_label: "true distance to the delivery point (cm)".into(),
        series,
        references: vec![ReferenceLine {
            y: config.handover.handover_distance_m * 100.0,
            label: format!("handover distance {:.1} cm", config.handover.handover_distance_m * 100.0),
        }],
        log_y: false,
    };
    write_png(&plot, path, 1000, 600)
}

fn transition_models(args: &TransitionModelsArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.transitions > 0 && args.held_out > 0, "need at least one transition and one held-out");
    let config = args.trial.config()?;
    let comparison = compare_transition_models(&config, args.transitions, args.held_out, args.seed)?;
    // A perfect model still errs by the detection noise of both ends of a transition.
    let floor_m = 6f64.sqrt() * config.perception.noise_m;
    print_model_summary(&comparison, floor_m);
    plot_models(&comparison, floor_m, &args.out)?;
    println!("plot: {}", args.out.display());
    if let Some(json) = &args.json {
        write_json(json, &comparison)?;
        println!("curves: {}", json.display());
    }
    Ok(())
}

fn print_model_summary(c: &ModelComparison, floor_m: f64) {
    // "Converged": within 1.5 x the noise floor (5 mm without noise).
    let threshold = if floor_m > 0.0 { 1.5 * floor_m } else { 0.005 };
    println!(
        "{} transitions, {} held out; errors in mm; the detection noise alone gives {:.1} mm",
        c.transitions,
        c.held_out,
        1000.0 * floor_m
    );
    println!(
        "{:<10} {:>14} {:>16} {:>18} {:>14} {:>22}",
        "model",
        "online 0-200",
        "online last 200",
        "held-out 0-200",
        "held-out end",
        format!("held-out < {:.1} mm at", 1000.0 * threshold)
    );
    for curve in &c.curves {
        let n = curve.online_error_m.len();
        let end = curve.held_out_rms_m.last().map_or(f64::NAN, |p| p.1);
        let early: Vec<f64> = curve.held_out_rms_m.iter().filter(|(k, _)| *k <= 200).map(|p| p.1).collect();
        let early = early.iter().sum::<f64>() / early.len().max(1) as f64;
        let reach = curve.transitions_to_reach(threshold).map_or("never".to_string(), |k| k.to_string());
        println!(
            "{:<10} {:>14.2} {:>16.2} {:>18.2} {:>14.2} {:>22}",
            curve.variant,
            1000.0 * curve.mean_online_error_m(0, 200),
            1000.0 * curve.mean_online_error_m(n.saturating_sub(200), n),
            1000.0 * early,
            1000.0 * end,
            reach
        );
    }
}

fn plot_models(c: &ModelComparison, floor_m: f64, path: &Path) -> anyhow::Result<()> {
    let mut series = Vec::new();
    for (i, curve) in c.curves.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        series.push(Series {
            label: format!("{}: held-out RMS error", curve.variant),
            points: curve.held_out_rms_m.iter().map(|&(n, e)| (n as f64, e * 1000.0)).collect(),
            color,
            width: 3,
        });
        let smooth = moving_average(&curve.online_error_m, 50);
        let faint = [color[0] / 2 + 127, color[1] / 2 + 127, color[2] / 2 + 127];
        series.push(Series {
            label: format!("{}: online error, mean of last 50", curve.variant),
            points: smooth.iter().enumerate().map(|(k, e)| ((k + 1) as f64, e * 1000.0)).collect(),
            color: faint,
            width: 1,
        });
    }
    let plot = LinePlot {
        title: format!("Transition models learning online (Fig. 7.5): {} transitions", c.transitions),
        x_label: "transitions learned from".into(),
        y_label: "prediction error (mm, log scale)".into(),
        series,
        references: if floor_m > 0.0 {
            vec![ReferenceLine {
                y: floor_m * 1000.0,
                label: format!("a perfect model's error under the detection noise ({:.1} mm)", floor_m * 1000.0),
            }]
        } else {
            Vec::new()
        },
        log_y: true,
    };
    write_png(&plot, path, 1000, 600)
}

fn write_json(path: &Path, value: &impl Serialize) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(value).context("serialising the report")?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
