//! The controllers the trials compare, sessions of trials, and the search for
//! fair PI gains.
//!
//! - `deep-mpc`: Deep-MPC with Table 7.1's parameters and the residual model;
//! - `deep-mpc-velocity`: the same with the velocity-aware model;
//! - `pi`: the thesis-style baseline, a PI controller whose proportional gain is
//!   Deep-MPC's own proportional initialiser's (3 /s), `ki` 0.5 /s^2;
//! - `pi-tuned`: PI with the gains that gave the shortest mean handover time on
//!   separate tuning trials (other seeds), by a grid search with one refinement;
//! - `deep-mpc-velocity-tuned`: the velocity-aware Deep-MPC with its
//!   proportional initialiser's gain and its trust radius chosen the same way,
//!   on the same tuning trials, so that both sides of the fair comparison are
//!   tuned;
//! - `known-dynamics`: not a contender but the headroom: the controller that
//!   Deep-MPC's own cost gives with the *exact* dynamics `s' = s - a + d`
//!   instead of a learned model, [`KnownDynamics`].
//!
//! A session runs one controller over many trials, in order; Deep-MPC keeps what
//! it learned from one handover to the next (it learns online from scratch at
//! the first), unless each trial is asked to start from a fresh model.

use std::thread;

use handover_core::mpc::{
    ActionLimits, DeepMpc, DeepMpcConfig, HandoverController, Observation, PiConfig, PiController,
};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::trial::{Recording, TrialConfig, TrialResult, run_trial};

/// Which controller, by its command-line name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Deep-MPC, residual transition model (Table 7.1).
    DeepMpc,
    /// Deep-MPC with the velocity-aware transition model.
    DeepMpcVelocity,
    /// PI with the gain of Deep-MPC's proportional initialiser.
    Pi,
    /// PI with gains tuned on separate trials.
    PiTuned,
    /// The velocity-aware Deep-MPC with its P gain and trust radius tuned on the same trials.
    DeepMpcVelocityTuned,
    /// The reference that knows the dynamics (headroom, not a contender).
    KnownDynamics,
}

impl ControllerKind {
    /// The command-line name.
    pub fn name(&self) -> &'static str {
        match self {
            ControllerKind::DeepMpc => "deep-mpc",
            ControllerKind::DeepMpcVelocity => "deep-mpc-velocity",
            ControllerKind::Pi => "pi",
            ControllerKind::PiTuned => "pi-tuned",
            ControllerKind::DeepMpcVelocityTuned => "deep-mpc-velocity-tuned",
            ControllerKind::KnownDynamics => "known-dynamics",
        }
    }
}

/// A fully specified controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", content = "config", rename_all = "snake_case")]
pub enum ControllerSpec {
    /// Deep-MPC with this configuration.
    DeepMpc(DeepMpcConfig),
    /// PI with these gains.
    Pi(PiConfig),
    /// The exact-dynamics reference.
    KnownDynamics,
}

impl ControllerSpec {
    /// The thesis-style PI baseline: Deep-MPC's P-initialiser gain, the default integral gain.
    pub fn thesis_pi(mpc: &DeepMpcConfig) -> Self {
        ControllerSpec::Pi(PiConfig { kp_per_s: mpc.p_gain_per_s, ..PiConfig::default() })
    }

    /// A new controller with nothing learned.
    pub fn build(&self) -> anyhow::Result<Box<dyn HandoverController + Send>> {
        Ok(match self {
            ControllerSpec::DeepMpc(c) => Box::new(DeepMpc::new(c.clone())?),
            ControllerSpec::Pi(c) => Box::new(PiController::new(*c)?),
            ControllerSpec::KnownDynamics => Box::new(KnownDynamics),
        })
    }
}

/// What Deep-MPC would do if its model were exact: under `s' = s - a + d`, the
/// plan cost `sum_h ||s_h||^2` is smallest when the first action takes the whole
/// observed error and the hand's coming step at once, `a = s + d` (with the
/// hand's last displacement `d` as the coming one, as the velocity-aware rollout
/// assumes), within the limits. Measured: the same handover times as Deep-MPC
/// with its network set to the exact map, at H = 1 to 8.
///
/// It is given what no learning controller is (the dynamics), so it is not a
/// contender: it shows how much faster than PI any controller could be in
/// these trials.
#[derive(Debug, Clone, Copy, Default)]
pub struct KnownDynamics;

impl HandoverController for KnownDynamics {
    fn reset(&mut self) {}

    fn act(&mut self, observation: &Observation, limits: &ActionLimits) -> Vector3<f64> {
        if !observation.is_valid() {
            return Vector3::zeros();
        }
        let d = observation.last_hand_displacement.unwrap_or_else(Vector3::zeros);
        limits.clamp(&(observation.relative_position + d), &observation.gripper_position, observation.dt)
    }

    fn observe_transition(&mut self, _executed_displacement: &Vector3<f64>, _next: &Observation) {}
}

/// Handover-time statistics of a session.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Trials run.
    pub trials: usize,
    /// Trials that released before the timeout.
    pub successes: usize,
    /// Mean handover time, seconds, a failed trial counted at the timeout.
    pub mean_handover_time_s: f64,
    /// Median handover time (failures at the timeout), seconds.
    pub median_handover_time_s: f64,
    /// Standard deviation of the handover time (failures at the timeout), seconds.
    pub std_handover_time_s: f64,
    /// Mean of the trials' ideal times (see `trial`), seconds.
    pub mean_ideal_time_s: f64,
    /// Mean path length, metres.
    pub mean_path_length_m: f64,
    /// Mean of the trials' peak speeds, m/s.
    pub mean_peak_speed_m_s: f64,
    /// Highest speed in any trial, m/s.
    pub max_peak_speed_m_s: f64,
    /// Mean of the trials' RMS jerk, m/s^3.
    pub mean_rms_jerk_m_s3: f64,
    /// Mean true distance at release over the successful trials, metres.
    pub mean_distance_at_release_m: f64,
}

impl Summary {
    /// The statistics of `trials`, failures counted at `timeout_s`.
    pub fn of(trials: &[TrialResult], timeout_s: f64) -> Self {
        let n = trials.len().max(1) as f64;
        let mut times: Vec<f64> = trials.iter().map(|t| t.handover_time_s.unwrap_or(timeout_s)).collect();
        times.sort_by(f64::total_cmp);
        let mean = times.iter().sum::<f64>() / n;
        let median = match times.len() {
            0 => 0.0,
            k if k % 2 == 1 => times[k / 2],
            k => 0.5 * (times[k / 2 - 1] + times[k / 2]),
        };
        let var = times.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        let released: Vec<f64> = trials.iter().filter_map(|t| t.distance_at_release_m).collect();
        Summary {
            trials: trials.len(),
            successes: trials.iter().filter(|t| t.success).count(),
            mean_handover_time_s: mean,
            median_handover_time_s: median,
            std_handover_time_s: var.sqrt(),
            mean_ideal_time_s: trials.iter().map(|t| t.ideal_time_s).sum::<f64>() / n,
            mean_path_length_m: trials.iter().map(|t| t.path_length_m).sum::<f64>() / n,
            mean_peak_speed_m_s: trials.iter().map(|t| t.peak_speed_m_s).sum::<f64>() / n,
            max_peak_speed_m_s: trials.iter().map(|t| t.peak_speed_m_s).fold(0.0, f64::max),
            mean_rms_jerk_m_s3: trials.iter().map(|t| t.rms_jerk_m_s3).sum::<f64>() / n,
            mean_distance_at_release_m: released.iter().sum::<f64>() / released.len().max(1) as f64,
        }
    }
}

/// One controller's trials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionResult {
    /// The controller's name.
    pub name: String,
    /// Its parameters.
    pub controller: ControllerSpec,
    /// Whether every trial started from a fresh controller.
    pub fresh_model_per_trial: bool,
    /// The statistics.
    pub summary: Summary,
    /// Each trial.
    pub trials: Vec<TrialResult>,
}

/// Runs `spec` over the trials `seeds`, in order (module docs), keeping the
/// trace of trial number `traced_trial` (besides what `recording` asks for).
pub fn run_session(
    name: &str,
    spec: &ControllerSpec,
    config: &TrialConfig,
    seeds: &[u64],
    fresh_model_per_trial: bool,
    recording: Recording,
    traced_trial: Option<usize>,
) -> anyhow::Result<SessionResult> {
    let mut controller = spec.build()?;
    let mut trials = Vec::with_capacity(seeds.len());
    for (i, &seed) in seeds.iter().enumerate() {
        if fresh_model_per_trial {
            controller = spec.build()?;
        }
        let recording = Recording { trace: recording.trace || traced_trial == Some(i), ..recording };
        trials.push(run_trial(controller.as_mut(), config, seed, recording)?);
    }
    Ok(SessionResult {
        name: name.to_string(),
        controller: spec.clone(),
        fresh_model_per_trial,
        summary: Summary::of(&trials, config.timeout_s),
        trials,
    })
}

/// The PI gain search: a grid, then a finer grid around the best point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PiSearch {
    /// Proportional gains tried first, 1/s.
    pub kp_grid: Vec<f64>,
    /// Integral gains tried first, 1/s^2.
    pub ki_grid: Vec<f64>,
    /// The tuning trials (disjoint from the evaluation trials).
    pub tuning_seeds: Vec<u64>,
}

impl PiSearch {
    /// The default grid, over `tuning_seeds`: kp 1-12 /s, ki 0-4 /s^2.
    pub fn new(tuning_seeds: Vec<u64>) -> Self {
        PiSearch {
            kp_grid: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0],
            ki_grid: vec![0.0, 0.5, 1.0, 2.0, 4.0],
            tuning_seeds,
        }
    }
}

/// One point of the search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PiCandidate {
    /// Proportional gain, 1/s.
    pub kp_per_s: f64,
    /// Integral gain, 1/s^2.
    pub ki_per_s2: f64,
    /// Mean handover time on the tuning trials (failures at the timeout), seconds.
    pub mean_handover_time_s: f64,
    /// Tuning trials that released.
    pub successes: usize,
}

/// The outcome of the search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PiSearchResult {
    /// The gains with the shortest mean time.
    pub best: PiCandidate,
    /// Every point tried, in order.
    pub candidates: Vec<PiCandidate>,
    /// The tuning trials' seeds: first and count.
    pub tuning_seed_first: u64,
    /// How many tuning trials.
    pub tuning_trials: usize,
}

fn evaluate_pi(kp: f64, ki: f64, config: &TrialConfig, seeds: &[u64]) -> anyhow::Result<PiCandidate> {
    let spec = ControllerSpec::Pi(PiConfig { kp_per_s: kp, ki_per_s2: ki, ..PiConfig::default() });
    let session = run_session("pi-candidate", &spec, config, seeds, false, Recording::default(), None)?;
    Ok(PiCandidate {
        kp_per_s: kp,
        ki_per_s2: ki,
        mean_handover_time_s: session.summary.mean_handover_time_s,
        successes: session.summary.successes,
    })
}

/// `f` of every item, on all cores, in order.
fn parallel_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> anyhow::Result<R> + Sync) -> anyhow::Result<Vec<R>> {
    let workers = thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, items.len().max(1));
    let chunk = items.len().div_ceil(workers).max(1);
    let f = &f;
    thread::scope(|scope| {
        let handles: Vec<_> =
            items.chunks(chunk).map(|part| scope.spawn(move || part.iter().map(f).collect::<Vec<_>>())).collect();
        let mut out = Vec::with_capacity(items.len());
        for h in handles {
            let part = h.join().map_err(|_| anyhow::anyhow!("a tuning worker panicked"))?;
            for r in part {
                out.push(r?);
            }
        }
        Ok(out)
    })
}

/// Evaluates the PI gains `points` on the tuning trials.
fn evaluate_all(points: &[(f64, f64)], config: &TrialConfig, seeds: &[u64]) -> anyhow::Result<Vec<PiCandidate>> {
    parallel_map(points, |&(kp, ki)| evaluate_pi(kp, ki, config, seeds))
}

fn best_of(candidates: &[PiCandidate]) -> Option<PiCandidate> {
    candidates.iter().copied().min_by(|a, b| a.mean_handover_time_s.total_cmp(&b.mean_handover_time_s))
}

/// Searches PI gains for the shortest mean handover time on the tuning trials:
/// the grid, then a 5 x 5 grid at a quarter of the grid's finest spacing around
/// its best point.
pub fn tune_pi(search: &PiSearch, config: &TrialConfig) -> anyhow::Result<PiSearchResult> {
    anyhow::ensure!(!search.tuning_seeds.is_empty(), "PI tuning needs at least one tuning trial");
    let grid: Vec<(f64, f64)> =
        search.kp_grid.iter().flat_map(|&kp| search.ki_grid.iter().map(move |&ki| (kp, ki))).collect();
    anyhow::ensure!(!grid.is_empty(), "PI tuning needs a non-empty grid");
    let mut candidates = evaluate_all(&grid, config, &search.tuning_seeds)?;
    let coarse = best_of(&candidates).ok_or_else(|| anyhow::anyhow!("no PI candidate"))?;
    let min_spacing = |grid: &[f64]| {
        let mut sorted = grid.to_vec();
        sorted.sort_by(f64::total_cmp);
        let d = sorted.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).fold(f64::INFINITY, f64::min);
        if d.is_finite() { d } else { 1.0 }
    };
    let (dkp, dki) = (0.25 * min_spacing(&search.kp_grid), 0.25 * min_spacing(&search.ki_grid));
    let mut fine = Vec::new();
    for i in -2..=2 {
        for j in -2..=2 {
            let (kp, ki) = (coarse.kp_per_s + f64::from(i) * dkp, coarse.ki_per_s2 + f64::from(j) * dki);
            if kp > 0.0 && ki >= 0.0 && (i, j) != (0, 0) {
                fine.push((kp, ki));
            }
        }
    }
    candidates.extend(evaluate_all(&fine, config, &search.tuning_seeds)?);
    let best = best_of(&candidates).ok_or_else(|| anyhow::anyhow!("no PI candidate"))?;
    Ok(PiSearchResult {
        best,
        candidates,
        tuning_seed_first: search.tuning_seeds[0],
        tuning_trials: search.tuning_seeds.len(),
    })
}

/// The Deep-MPC search, for a comparison in which both sides are tuned: the
/// proportional initialiser's gain and the trust radius, on the same tuning
/// trials as the PI search (Table 7.1's other parameters kept).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpcSearch {
    /// Gains of the proportional initialiser tried, 1/s.
    pub p_gains: Vec<f64>,
    /// Trust radii tried.
    pub trust_radii: Vec<f64>,
    /// The tuning trials.
    pub tuning_seeds: Vec<u64>,
}

impl MpcSearch {
    /// The default grid over `tuning_seeds`: gains 3-12 /s, trust radii 0.5-2.
    pub fn new(tuning_seeds: Vec<u64>) -> Self {
        MpcSearch {
            p_gains: vec![3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0],
            trust_radii: vec![0.5, 1.0, 2.0],
            tuning_seeds,
        }
    }
}

/// One point of the Deep-MPC search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MpcCandidate {
    /// Gain of the proportional initialiser, 1/s.
    pub p_gain_per_s: f64,
    /// Trust radius.
    pub trust_radius: f64,
    /// Mean handover time on the tuning trials (failures at the timeout), seconds.
    pub mean_handover_time_s: f64,
    /// Tuning trials that released.
    pub successes: usize,
}

/// The outcome of the Deep-MPC search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpcSearchResult {
    /// The configuration with the shortest mean time.
    pub best: MpcCandidate,
    /// Every point tried.
    pub candidates: Vec<MpcCandidate>,
}

/// Searches `search`'s grid around `base` for the shortest mean handover time
/// on the tuning trials; each candidate learns from scratch over the tuning
/// session, as in the evaluation.
pub fn tune_deep_mpc(
    search: &MpcSearch,
    base: &DeepMpcConfig,
    config: &TrialConfig,
) -> anyhow::Result<MpcSearchResult> {
    anyhow::ensure!(!search.tuning_seeds.is_empty(), "Deep-MPC tuning needs at least one tuning trial");
    let grid: Vec<(f64, f64)> =
        search.p_gains.iter().flat_map(|&g| search.trust_radii.iter().map(move |&r| (g, r))).collect();
    anyhow::ensure!(!grid.is_empty(), "Deep-MPC tuning needs a non-empty grid");
    let candidates = parallel_map(&grid, |&(g, r)| {
        let spec = ControllerSpec::DeepMpc(DeepMpcConfig { p_gain_per_s: g, trust_radius: r, ..base.clone() });
        let session =
            run_session("deep-mpc-candidate", &spec, config, &search.tuning_seeds, false, Recording::default(), None)?;
        Ok(MpcCandidate {
            p_gain_per_s: g,
            trust_radius: r,
            mean_handover_time_s: session.summary.mean_handover_time_s,
            successes: session.summary.successes,
        })
    })?;
    let best = candidates
        .iter()
        .copied()
        .min_by(|a, b| a.mean_handover_time_s.total_cmp(&b.mean_handover_time_s))
        .ok_or_else(|| anyhow::anyhow!("no Deep-MPC candidate"))?;
    Ok(MpcSearchResult { best, candidates })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn the_known_dynamics_reference_takes_the_error_and_the_hands_step_at_once_within_the_cap() {
        let limits = ActionLimits::speed_only(0.25);
        let gripper = Point3::new(0.4, -0.2, 0.3);
        let mut reference = KnownDynamics;
        // 2 cm off, the hand moving 1 cm per step along x: a = s + d = (3, 0, 0) cm.
        let mut observation = Observation::new(Vector3::new(0.02, 0.0, 0.0), gripper, 1.0 / 7.0);
        observation.last_hand_displacement = Some(Vector3::new(0.01, 0.0, 0.0));
        let a = reference.act(&observation, &limits);
        assert!((a - Vector3::new(0.03, 0.0, 0.0)).norm() < 1e-12, "{a}");
        // 30 cm away: one step at the cap (0.25 m/s x 1/7 s) straight at it.
        let far = Observation::new(Vector3::new(0.0, 0.3, 0.0), gripper, 1.0 / 7.0);
        let a = reference.act(&far, &limits);
        assert!((a - Vector3::new(0.0, 0.25 / 7.0, 0.0)).norm() < 1e-12, "{a}");
        let invalid = Observation::new(Vector3::new(f64::NAN, 0.0, 0.0), gripper, 1.0 / 7.0);
        assert_eq!(reference.act(&invalid, &limits), Vector3::zeros());
    }
}
