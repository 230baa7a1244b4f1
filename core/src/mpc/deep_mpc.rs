//! Deep-MPC, the anticipatory handover controller of thesis 7.2 (Algorithm 5,
//! Eqs. 7.2-7.3, Table 7.1), learning its transition model fully online.
//!
//! # One control step
//!
//! 1. From the observed state `s_0` roll out `H` steps through the learned model
//!    `T`: each step's initial action is the proportional controller's
//!    `a_h = P(s_h) = kp * dt * (s_h - s_goal)`, then `s_{h+1} = T(s_h, a_h, dt)`.
//! 2. For `epochs` epochs, descend the cost `sum_{h=1..H} ||s_h - s_goal||^2` with
//!    respect to all `H` actions, back-propagating through the whole rollout (so
//!    `a_h` is moved only by the losses after it, Eq. 7.2), then roll out again.
//! 3. Command only the first action (receding horizon).
//! 4. When the outcome is reported, store `(s, a, dt, s')` in the buffer; every `k`
//!    transitions, take gradient steps on the model over minibatches (Eq. 7.7).
//!
//! # Sign of the proportional controller
//!
//! `s` is the hand relative to the gripper and `a` moves the gripper, so a still
//! hand gives `s' = s - a`. To shrink the error `s - s_goal`, the gripper must move
//! *along* it: `P(s) = +kp * dt * (s - s_goal)` (not `kp * (s_goal - s)`, which
//! would be right for an action that moves the hand).
//!
//! # Making eta = 0.75 stable
//!
//! Two descents are implemented ([`PlanDescent`]); the default is the
//! preconditioned one, on the waypoints (below). First, Eq. 7.2 verbatim
//! ([`PlanDescent::Actions`]):
//!
//! Gradient descent on the actions is stable only if eta times the cost's
//! curvature is below 2, and that curvature depends on units and on `H`. Here the
//! cost is divided by `kappa(H) = 1 / (2 sin^2(pi / (4H + 2)))`, the largest
//! eigenvalue of its Hessian with respect to the actions under the nominal
//! dynamics `s' = s - a` (the Hessian is `2 min(H - i, H - j)`, whose spectrum is
//! known in closed form; kappa(5) = 24.7). The descent step is then
//! `a <- a - (eta / kappa) * grad`: on a model with the nominal gain, eta = 0.75
//! shrinks the stiffest error mode by a factor 0.25 per epoch, whatever the
//! units, and a learned gain up to `sqrt(2 / 0.75) = 1.6` times the nominal one
//! stays stable. After each step every action is projected back onto the speed
//! ball `|a| <= max_speed * dt` (projected gradient descent), so the plan is
//! always feasible and a wrong early model cannot make it blow up. The model's
//! inputs are scaled to order one (see `transition_model`), so its gradients
//! are of order one too.
//!
//! # Velocity-aware variant
//!
//! The model also takes the hand's last displacement `d`. In the rollout, `d_0` is
//! the observed one (in the benchmark a least-squares fit over the last five
//! detections). Later ones are, by default, `d_0` again
//! ([`HandRollout::ConstantVelocity`], decision): the hand is extrapolated at
//! constant velocity. The alternative, [`HandRollout::Predicted`], feeds the
//! model its own prediction of hand motion, `d_{h+1} = s_{h+1} - s_h + a_h`, and
//! back-propagates through it; that differences two noisy predictions and feeds
//! the result back as an input, and the optimiser exploits it: on the tuning
//! seeds `deep-mpc-velocity` took 2.54 / 2.45 s with it and 2.36 / 2.31 s with the
//! constant-velocity rollout (both with the waypoint descent; 2.39 / 2.39 s for
//! the previous defaults, `Actions` and `Predicted`).
//!
//! # Guarding against a young model (decision)
//!
//! Algorithm 5 verbatim trusts the model from its first update. Learned in closed
//! loop, that model has seen actions that all point at the hand, so its action
//! Jacobian is poorly determined, and the optimiser can exploit a wrong one. In
//! the tests below, unguarded, the velocity-aware controller drove the gripper
//! metres away from a wandering hand on two seeds out of eight, and on a still
//! hand the plain one backed off 2.4-3.6 cm after reaching it, on every seed.
//! Two guards, both off with infinite parameters:
//!
//! - **trust region**: each optimised action stays within
//!   `trust_radius * confidence * max_step` of its proportional initialisation.
//!   With `trust_radius < 1` and a still hand far away, every action still
//!   closes the distance, so the controller cannot run away;
//! - **confidence** `= 1 - e / distrust_error_m` (clamped to 0..1), `e` being the
//!   larger of the model's RMS error on its last training minibatch and its
//!   smoothed error on the newest transitions before learning from them. An
//!   untrained model gets zero confidence: Deep-MPC then is its P initialiser.
//!
//! Measured on a hand wandering on a Lissajous curve (10 cm amplitude, 4-6 s
//! periods), RMS distance over steps 800-1200, seeds 0-7: PI 4.0 cm, P alone
//! 3.9 cm, Deep-MPC 3.7-3.9 cm, velocity-aware Deep-MPC 2.4-2.6 cm (Eq. 7.2
//! verbatim and the predicted hand rollout; seed 0 with the defaults: 2.6 cm). Looser
//! guards track better once the model is good (`distrust_error_m` = 0.02 m: 1.7
//! cm, seed 0) but let a young model move the gripper off a still hand by 1 cm
//! (with the default, 2.5 mm for the plain model and 9 mm for the
//! velocity-aware one).
//!
//! Plain gradient descent (Eq. 7.2) with 5 epochs does not reach the optimum of a
//! well-conditioned plan: from 3 cm, a learned model's plan leaves 1.1 cm, where
//! P leaves 1.5 cm, 50 epochs 0.4 cm and the optimum nothing. The cost's Hessian has
//! condition number 45 at `H = 5`: eta / kappa is right for the stiffest mode and
//! about 45 times too small for the softest.
//!
//! # Preconditioned descent (decision, the default)
//!
//! [`PlanDescent::Waypoints`] descends the same cost on the planned gripper
//! waypoints `w_h = a_0 + ... + a_h` instead: under the nominal dynamics
//! `s_{h+1} = s_0 - w_h`, so the cost's Hessian with respect to the waypoints is
//! exactly `2 I`, whatever `H`, and the gradient is
//! `dJ/dw_h = dJ/da_h - dJ/da_{h+1}` (the same back-propagated action gradients,
//! differenced). The step is `w <- w - (eta / 2) dJ/dw`, in metres per metre:
//! with eta = 0.75 *every* error mode shrinks by `1 - eta = 0.25` per epoch, so 5
//! epochs reach the model's optimum to 0.1 %, and a learned action gain `g`
//! times the nominal one stays stable while `eta g^2 < 2` (`g < 1.63`), the same
//! bound as above (tested on a network set to `s' = s - g a`). The speed ball and
//! trust region are applied to the actions after each step, as before. It departs
//! from Eq. 7.2's coordinates, not from its cost or its eta; `Actions` keeps the
//! verbatim form.
//!
//! Measured in `handover bench handover` (tuning seeds 2,000,000 and 4,000,000,
//! 50 trials each, not the evaluation seeds): mean handover time of `deep-mpc`
//! 2.44 / 2.43 s with `Actions`, 2.38 / 2.36 s with `Waypoints`.
//!
//! # What limits Deep-MPC in the benchmark (measured, tuning seeds)
//!
//! Trusting the learned model more makes the handover *slower*: with the trust
//! region removed (`trust_radius` infinite) `deep-mpc` took 3.1 s and the
//! velocity-aware one 5.9 s (P alone, gain 3: 2.59 s; gain 7: 2.19 s). Learned in
//! closed loop from observations with 5 mm noise, the model's action Jacobian
//! near the hand is `-I` with cross-axis errors up to 0.3, and the actions it was
//! learned from are a deterministic function of the noisy state, so the split
//! between the state's and the action's effect is poorly identified; far from
//! the hand every recorded action is a capped step straight at it. Tried and not
//! kept (no gain on the tuning seeds): exploration noise on the actions (2-8 mm),
//! a model without the state input, and discounting the noise floor from the
//! confidence.
//!
//! # Learning from denoised transitions (decision, the default)
//!
//! Algorithm 5 stores the raw observed transitions. Their state and their
//! residual target carry the same detection noise, so the model learns a
//! spurious mean reversion and, on-policy, mixes it up with the effect of its
//! own action (`transition_denoising` explains and measures it). By default
//! ([`DeepMpcConfig::denoising_lag`] = 2) each transition is stored two
//! observations late, with the hand's detections around it smoothed by a
//! least-squares line over five detections; the plan itself still starts from
//! the raw latest observation. Measured after 50 handovers (velocity-aware,
//! tuning seeds 1,000,000-1,000,049):
//!
//! - the learned action Jacobian's diagonal went from 0.75-1.28 to 0.84-1.24
//!   and its largest cross term from 0.34 to 0.19 (the truth: -I, no cross
//!   terms); its state Jacobian's error from up to 0.10 to 0.03;
//! - a planner that trusts the model fully (no trust region, full confidence)
//!   took 2.58 s per handover instead of 10.1 s (the exact dynamics: 2.09 s),
//!   still too slow to be the default, so the guards stay;
//! - with the defaults, `deep-mpc` took 2.31 / 2.36 s instead of 2.37 / 2.39 s
//!   on the two tuning sets (seeds 1,000,000 and 2,000,000); the velocity-aware
//!   variant hardly changed (2.30 / 2.35 s against 2.30 / 2.36 s).
//!
//! Tried and not kept: exploration noise on top of the denoising (10-30 % of a
//! step: 2.37-2.96 s instead of 2.30 s), more Adam steps per update (2.41 s
//! with 100), and smaller networks (16 and 32 units: 2.44 / 2.57 s and
//! 2.37 / 2.38 s).
//!
//! # Other decisions
//!
//! - **(decision)** Algorithm 5's "for every k steps do a gradient step" is
//!   implemented as `gradient_steps_per_update` Adam steps every `k` transitions.
//!   The default is `k` steps every `k` transitions (on average one per control
//!   step). With a single Adam step at beta = 0.001 every 20 control steps, the
//!   300-400 steps the residual model needs to predict a still hand to 2 mm
//!   (`transition_model` tests) would take about 20 minutes of control at 6 Hz.
//! - The planning interval is the last observation's `dt`, and the workspace
//!   box is applied to the executed action only, not inside the plan.
//! - [`HandoverController::reset`] starts a new handover but keeps the model and
//!   the buffer: learning carries over from one handover to the next;
//!   [`DeepMpc::forget`] starts learning from scratch.

use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::controller::{ActionLimits, HandoverController, MpcConfigError, Observation, clamp_norm};
use super::transition_buffer::{Transition, TransitionBuffer};
use super::transition_denoising::TransitionDenoiser;
use super::transition_model::{ModelTape, TransitionModel, TransitionModelConfig};

/// Parameters of [`DeepMpc`]; the defaults are Table 7.1's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeepMpcConfig {
    /// The state to reach, `s_goal` (hand relative to gripper), metres; zero puts
    /// the gripper on the hand.
    pub goal: Vector3<f64>,
    /// Planning horizon `H` (Table 7.1: 5).
    pub horizon: usize,
    /// Gradient steps on the actions per control step (Table 7.1: 5).
    pub epochs: usize,
    /// Action step size eta on the curvature-normalised cost (Table 7.1: 0.75).
    pub action_learning_rate: f64,
    /// Gain of the proportional initialiser, 1/s (3 /s: half the error per step
    /// at 6 Hz).
    pub p_gain_per_s: f64,
    /// How far the optimised actions may move from their proportional
    /// initialisation, as a fraction of the max step (module docs); infinite
    /// gives Algorithm 5 without this guard.
    pub trust_radius: f64,
    /// The smoothed one-step prediction error, metres, at which the model gets no
    /// trust at all (module docs); infinite trusts it from the start.
    pub distrust_error_m: f64,
    /// The transition model, with its learning rate beta (Table 7.1: 0.001).
    pub model: TransitionModelConfig,
    /// `k`: transitions between model updates (Table 7.1: 20).
    pub update_every: usize,
    /// Adam steps per model update (default 20, see the module docs).
    pub gradient_steps_per_update: usize,
    /// Transitions per minibatch.
    pub batch_size: usize,
    /// Transitions the buffer keeps (2000, the size of the thesis' Fig. 7.5 data).
    pub buffer_capacity: usize,
    /// Seed of the minibatch sampling.
    pub seed: u64,
    /// The coordinates the plan is descended in (module docs, "Preconditioned
    /// descent"): Eq. 7.2 verbatim on the actions, or on the planned waypoints.
    #[serde(default)]
    pub descent: PlanDescent,
    /// How the velocity-aware rollout continues the hand's motion (module docs,
    /// "Velocity-aware variant"); ignored by the plain model.
    #[serde(default)]
    pub hand_rollout: HandRollout,
    /// Observations on each side over which the hand's detections are smoothed
    /// before a transition is learned from (`transition_denoising`; 2, five
    /// detections); 0 learns from the raw observations, as Algorithm 5 does.
    #[serde(default = "default_denoising_lag")]
    pub denoising_lag: usize,
}

fn default_denoising_lag() -> usize {
    2
}

/// The hand displacements `d_1..d_{H-1}` fed to a velocity-aware model along the
/// rollout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HandRollout {
    /// The model's own prediction of hand motion, `d_{h+1} = s_{h+1} - s_h + a_h`,
    /// differentiated through.
    Predicted,
    /// The observed `d_0` held over the horizon (a constant-velocity hand): the
    /// model's one-step errors are not fed back into its next input.
    #[default]
    ConstantVelocity,
}

/// Which coordinates the gradient descent on the plan moves (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanDescent {
    /// Eq. 7.2 verbatim: `a <- a - (eta / kappa(H)) * dJ/da`.
    Actions,
    /// On the cumulative displacements `w_h = a_0 + ... + a_h`:
    /// `w <- w - (eta / 2) * dJ/dw`, whose nominal Hessian is `2 I`.
    #[default]
    Waypoints,
}

impl Default for DeepMpcConfig {
    fn default() -> Self {
        DeepMpcConfig {
            goal: Vector3::zeros(),
            horizon: 5,
            epochs: 5,
            action_learning_rate: 0.75,
            p_gain_per_s: 3.0,
            trust_radius: 0.5,
            distrust_error_m: 0.01,
            model: TransitionModelConfig::default(),
            update_every: 20,
            gradient_steps_per_update: 20,
            batch_size: 32,
            buffer_capacity: 2000,
            seed: 0,
            descent: PlanDescent::Waypoints,
            hand_rollout: HandRollout::ConstantVelocity,
            denoising_lag: default_denoising_lag(),
        }
    }
}

impl DeepMpcConfig {
    /// The defaults with the velocity-aware model.
    pub fn velocity_aware() -> Self {
        let mut c = DeepMpcConfig::default();
        c.model.velocity_aware = true;
        c
    }

    /// `Err` naming the first parameter out of range.
    pub fn validate(&self) -> Result<(), MpcConfigError> {
        let bad = |m: &str| Err(MpcConfigError::Invalid(m.into()));
        if self.horizon == 0 {
            return bad("horizon must be at least 1");
        }
        if !(self.action_learning_rate.is_finite() && self.action_learning_rate >= 0.0) {
            return bad("action learning rate must be finite and non-negative");
        }
        if !(self.p_gain_per_s.is_finite() && self.p_gain_per_s >= 0.0) {
            return bad("P gain must be finite and non-negative");
        }
        if self.trust_radius.is_nan() || self.trust_radius < 0.0 {
            return bad("trust radius must be non-negative");
        }
        if self.distrust_error_m.is_nan() || self.distrust_error_m <= 0.0 {
            return bad("distrust error must be positive");
        }
        if self.update_every == 0 || self.batch_size == 0 || self.buffer_capacity == 0 {
            return bad("update interval, batch size and buffer capacity must be at least 1");
        }
        if !self.goal.iter().all(|v| v.is_finite()) {
            return bad("goal must be finite");
        }
        self.model.validate()
    }
}

/// `kappa(H)`: the largest eigenvalue of the Hessian of `sum_h ||s_h||^2` with
/// respect to `H` actions under `s' = s - a` (module docs).
pub fn nominal_curvature(horizon: usize) -> f64 {
    let x = (std::f64::consts::PI / (4.0 * horizon as f64 + 2.0)).sin();
    1.0 / (2.0 * x * x)
}

/// Weight of the newest transition in the smoothed prediction error (a time
/// constant of five steps).
const ERROR_SMOOTHING: f64 = 0.2;

/// What `act` remembers until the outcome is reported.
#[derive(Debug, Clone, Copy)]
struct Pending {
    state: Vector3<f64>,
    gripper: Point3<f64>,
    hand_displacement: Vector3<f64>,
}

/// The Deep-MPC controller (module docs).
#[derive(Debug, Clone)]
pub struct DeepMpc {
    config: DeepMpcConfig,
    model: TransitionModel,
    buffer: TransitionBuffer,
    denoiser: TransitionDenoiser,
    /// Denoised transitions on their way into the buffer.
    denoised: Vec<Transition>,
    rng: ChaCha8Rng,
    tapes: Vec<ModelTape>,
    /// The rollout: `states[0..=H]`, `actions[0..H]`, hand displacements `[0..=H]`.
    states: Vec<Vector3<f64>>,
    actions: Vec<Vector3<f64>>,
    initial_actions: Vec<Vector3<f64>>,
    hand: Vec<Vector3<f64>>,
    grad_states: Vec<Vector3<f64>>,
    grad_hand: Vec<Vector3<f64>>,
    grad_actions: Vec<Vector3<f64>>,
    pending: Option<Pending>,
    hand_estimate: Option<Vector3<f64>>,
    /// Smoothed one-step prediction error of the model on what really happened, m.
    prediction_error: f64,
    /// RMS prediction error on the last training minibatch, m.
    training_error: f64,
    transitions_seen: u64,
    last_model_loss: Option<f64>,
}

impl DeepMpc {
    /// A controller with an untrained model and an empty buffer.
    pub fn new(config: DeepMpcConfig) -> Result<Self, MpcConfigError> {
        config.validate()?;
        let model = TransitionModel::new(config.model.clone())?;
        let h = config.horizon;
        Ok(DeepMpc {
            tapes: (0..h).map(|_| model.new_tape()).collect(),
            states: vec![Vector3::zeros(); h + 1],
            actions: vec![Vector3::zeros(); h],
            initial_actions: vec![Vector3::zeros(); h],
            hand: vec![Vector3::zeros(); h + 1],
            grad_states: vec![Vector3::zeros(); h + 1],
            grad_hand: vec![Vector3::zeros(); h + 1],
            grad_actions: vec![Vector3::zeros(); h],
            buffer: TransitionBuffer::new(config.buffer_capacity),
            denoiser: TransitionDenoiser::new(config.denoising_lag),
            denoised: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            model,
            config,
            pending: None,
            hand_estimate: None,
            prediction_error: f64::INFINITY,
            training_error: f64::INFINITY,
            transitions_seen: 0,
            last_model_loss: None,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DeepMpcConfig {
        &self.config
    }

    /// The learned transition model.
    pub fn model(&self) -> &TransitionModel {
        &self.model
    }

    /// The experience buffer.
    pub fn buffer(&self) -> &TransitionBuffer {
        &self.buffer
    }

    /// Transitions learned from (stored in the buffer) since construction or
    /// [`DeepMpc::forget`]; with denoising, the newest `denoising_lag` of a
    /// handover join when the detections after them arrive, or at
    /// [`HandoverController::reset`].
    pub fn transitions_seen(&self) -> u64 {
        self.transitions_seen
    }

    /// The minibatch loss of the last model update (scaled units), if any.
    pub fn last_model_loss(&self) -> Option<f64> {
        self.last_model_loss
    }

    /// How far the optimiser may currently leave the proportional plan, from 0
    /// (not at all: the model has not yet predicted well) to 1 (the full
    /// [`DeepMpcConfig::trust_radius`]): `1 - e / distrust_error_m`, clamped, with
    /// `e` the larger of the model's RMS error on its last minibatch and its
    /// smoothed error on the newest transitions (module docs).
    pub fn confidence(&self) -> f64 {
        if self.config.distrust_error_m.is_infinite() {
            return 1.0;
        }
        let e = self.prediction_error.max(self.training_error);
        if e.is_finite() { (1.0 - e / self.config.distrust_error_m).clamp(0.0, 1.0) } else { 0.0 }
    }

    /// The smoothed one-step prediction error on the transitions observed, metres
    /// (infinite before the first).
    pub fn prediction_error(&self) -> f64 {
        self.prediction_error
    }

    /// The last optimised plan: `H` gripper displacements, metres (before the
    /// workspace clamp of the first).
    pub fn planned_actions(&self) -> &[Vector3<f64>] {
        &self.actions
    }

    /// The states the model predicts along the last plan, `s_0` first, metres.
    pub fn predicted_states(&self) -> &[Vector3<f64>] {
        &self.states
    }

    /// Moves the goal state.
    pub fn set_goal(&mut self, goal: Vector3<f64>) {
        self.config.goal = goal;
    }

    /// Forgets everything learned: a fresh model and an empty buffer.
    pub fn forget(&mut self) {
        self.model.reinitialise();
        self.buffer.clear();
        self.denoiser = TransitionDenoiser::new(self.config.denoising_lag);
        self.rng = ChaCha8Rng::seed_from_u64(self.config.seed);
        self.transitions_seen = 0;
        self.last_model_loss = None;
        self.prediction_error = f64::INFINITY;
        self.training_error = f64::INFINITY;
        self.reset();
    }

    /// The hand displacement fed to the model's next step (module docs).
    fn next_hand(&self, s: &Vector3<f64>, a: &Vector3<f64>, next: &Vector3<f64>) -> Vector3<f64> {
        match self.config.hand_rollout {
            HandRollout::Predicted => next - s + a,
            HandRollout::ConstantVelocity => self.hand[0],
        }
    }

    /// Rolls out the current `actions` from `states[0]`, `hand[0]`.
    fn rollout(&mut self, dt: f64) -> f64 {
        let mut cost = 0.0;
        for h in 0..self.config.horizon {
            let (s, a, d) = (self.states[h], self.actions[h], self.hand[h]);
            let next = self.model.forward(&mut self.tapes[h], &s, &a, dt, &d);
            self.states[h + 1] = next;
            self.hand[h + 1] = self.next_hand(&s, &a, &next);
            cost += (next - self.config.goal).norm_squared();
        }
        cost
    }

    /// The gradient of the rollout cost `sum_{h=1..H} ||s_h - goal||^2` with
    /// respect to each action, into `grad_actions`, for the last rollout.
    fn backward(&mut self) {
        let horizon = self.config.horizon;
        self.grad_hand.fill(Vector3::zeros());
        self.grad_actions.fill(Vector3::zeros());
        self.grad_states[0] = Vector3::zeros();
        for h in 1..=horizon {
            self.grad_states[h] = 2.0 * (self.states[h] - self.config.goal);
        }
        for h in (0..horizon).rev() {
            // d_{h+1} = s_{h+1} - s_h + a_h, consumed by step h + 1 (already done).
            if h + 1 < horizon && self.config.hand_rollout == HandRollout::Predicted {
                let g = self.grad_hand[h + 1];
                self.grad_states[h + 1] += g;
                self.grad_states[h] -= g;
                self.grad_actions[h] += g;
            }
            let up = self.grad_states[h + 1];
            let ig = self.model.backward(&mut self.tapes[h], &up);
            self.grad_states[h] += ig.state;
            self.grad_actions[h] += ig.action;
            self.grad_hand[h] += ig.hand_displacement;
        }
    }

    /// Optimises the plan from `s0` with hand displacement `d0` over steps of `dt`
    /// seconds and at most `max_step` metres; returns the final predicted cost.
    fn optimise(&mut self, s0: Vector3<f64>, d0: Vector3<f64>, dt: f64, max_step: f64) -> f64 {
        let goal = self.config.goal;
        let kp = self.config.p_gain_per_s * dt;
        self.states[0] = s0;
        self.hand[0] = d0;
        // Initial actions from P along the model's own rollout (Alg. 5).
        let mut cost = 0.0;
        for h in 0..self.config.horizon {
            let s = self.states[h];
            let a = clamp_norm(&(kp * (s - goal)), max_step);
            let next = self.model.forward(&mut self.tapes[h], &s, &a, dt, &self.hand[h]);
            self.actions[h] = a;
            self.states[h + 1] = next;
            self.hand[h + 1] = self.next_hand(&s, &a, &next);
            cost += (next - goal).norm_squared();
        }
        self.initial_actions.copy_from_slice(&self.actions);
        let confidence = self.confidence();
        let trust = if confidence > 0.0 { self.config.trust_radius * confidence * max_step } else { 0.0 };
        if trust == 0.0 || self.config.action_learning_rate == 0.0 {
            // Nothing can move: the plan is the proportional one.
            return cost;
        }
        let eta = self.config.action_learning_rate;
        for _ in 0..self.config.epochs {
            self.backward();
            match self.config.descent {
                PlanDescent::Actions => {
                    let step = eta / nominal_curvature(self.config.horizon);
                    for (a, g) in self.actions.iter_mut().zip(&self.grad_actions) {
                        *a -= step * g;
                    }
                }
                PlanDescent::Waypoints => {
                    // a_h = w_h - w_{h-1}, so dJ/dw_h = dJ/da_h - dJ/da_{h+1}, and
                    // the step on w_h moves a_h by -(eta/2)(g_w[h] - g_w[h-1]).
                    let step = 0.5 * eta;
                    let g = &self.grad_actions;
                    let horizon = g.len();
                    let g_w = |h: usize| if h + 1 < horizon { g[h] - g[h + 1] } else { g[h] };
                    let mut previous = Vector3::zeros();
                    for (h, a) in self.actions.iter_mut().enumerate() {
                        let current = g_w(h);
                        *a -= step * (current - previous);
                        previous = current;
                    }
                }
            }
            for (a, a_p) in self.actions.iter_mut().zip(&self.initial_actions) {
                let moved = a_p + clamp_norm(&(*a - a_p), trust);
                *a = clamp_norm(&moved, max_step);
            }
            cost = self.rollout(dt);
        }
        cost
    }

    /// The cost of the rollout of `actions` (metres, `H` of them) from `s0`, and its
    /// gradient with respect to each action. For checking and diagnostics; leaves
    /// that rollout as the current plan.
    pub fn rollout_cost_gradient(
        &mut self,
        s0: &Vector3<f64>,
        d0: &Vector3<f64>,
        dt: f64,
        actions: &[Vector3<f64>],
    ) -> (f64, Vec<Vector3<f64>>) {
        assert_eq!(actions.len(), self.config.horizon, "one action per horizon step");
        self.states[0] = *s0;
        self.hand[0] = *d0;
        self.actions.copy_from_slice(actions);
        let cost = self.rollout(dt);
        self.backward();
        (cost, self.grad_actions.clone())
    }

    fn update_model(&mut self) {
        let mut batch = Vec::with_capacity(self.config.batch_size);
        for _ in 0..self.config.gradient_steps_per_update {
            self.buffer.sample_into(&mut self.rng, self.config.batch_size, &mut batch);
            let loss = self.model.train_step(batch.iter().copied());
            self.last_model_loss = Some(loss);
            self.training_error = self.model.loss_as_rms_m(loss);
        }
    }
}

impl DeepMpc {
    /// Learns from the denoised transitions waiting in `denoised`: into the
    /// buffer, and a model update every `k` of them. The list keeps its
    /// capacity for the next step.
    fn learn_from_denoised(&mut self) {
        let mut ready = std::mem::take(&mut self.denoised);
        for t in ready.drain(..) {
            self.buffer.push(t);
            self.transitions_seen += 1;
            if self.transitions_seen % self.config.update_every as u64 == 0 {
                self.update_model();
            }
        }
        self.denoised = ready;
    }
}

impl HandoverController for DeepMpc {
    fn reset(&mut self) {
        self.pending = None;
        self.hand_estimate = None;
        self.denoiser.flush(&mut self.denoised);
        self.learn_from_denoised();
    }

    fn act(&mut self, observation: &Observation, limits: &ActionLimits) -> Vector3<f64> {
        if !observation.is_valid() {
            self.pending = None;
            return Vector3::zeros();
        }
        let dt = observation.dt;
        let max_step = limits.max_step_m(dt);
        let s0 = observation.relative_position;
        let d0 = observation.last_hand_displacement.or(self.hand_estimate).unwrap_or_else(Vector3::zeros);
        self.pending = Some(Pending { state: s0, gripper: observation.gripper_position, hand_displacement: d0 });
        if max_step <= 0.0 {
            return Vector3::zeros();
        }
        self.optimise(s0, d0, dt, max_step);
        limits.clamp(&self.actions[0], &observation.gripper_position, dt)
    }

    fn observe_transition(&mut self, executed_displacement: &Vector3<f64>, next: &Observation) {
        let Some(p) = self.pending.take() else { return };
        if !next.is_valid() || !executed_displacement.iter().all(|v| v.is_finite()) {
            self.hand_estimate = None;
            return;
        }
        let t = Transition {
            state: p.state,
            action: *executed_displacement,
            dt: next.dt,
            next_state: next.relative_position,
            hand_displacement: p.hand_displacement,
        };
        self.hand_estimate = Some(t.hand_motion());
        let predicted = self.model.forward(&mut self.tapes[0], &t.state, &t.action, t.dt, &t.hand_displacement);
        let error = (predicted - t.next_state).norm();
        self.prediction_error = if self.prediction_error.is_finite() {
            self.prediction_error + ERROR_SMOOTHING * (error - self.prediction_error)
        } else {
            error
        };
        self.denoiser.push(&t, &p.gripper, &next.gripper_position, &mut self.denoised);
        self.learn_from_denoised();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mpc::controller::test_loop::run_loop;
    use crate::mpc::transition_model::TransitionVariant;

    #[test]
    fn nominal_curvature_is_the_top_eigenvalue_of_the_rollout_hessian() {
        // Hand-computed: H = 1 gives 2 (cost ||s - a||^2); H = 2 gives 2 * 2.618.
        assert!((nominal_curvature(1) - 2.0).abs() < 1e-12);
        assert!((nominal_curvature(2) - (3.0 + 5f64.sqrt())).abs() < 1e-12);
        // Power iteration on 2 min(H - i, H - j) for H = 5.
        let h = 5;
        let mut v = vec![1.0; h];
        let mut lambda = 0.0;
        for _ in 0..200 {
            let w: Vec<f64> = (0..h).map(|i| (0..h).map(|j| 2.0 * (h - i.max(j)) as f64 * v[j]).sum()).collect();
            lambda = w.iter().map(|x| x * x).sum::<f64>().sqrt();
            v = w.iter().map(|x| x / lambda).collect();
        }
        assert!((nominal_curvature(h) - lambda).abs() < 1e-9, "{} vs {lambda}", nominal_curvature(h));
    }

    fn check_rollout_gradient(config: DeepMpcConfig) {
        let mut mpc = DeepMpc::new(config).expect("valid config");
        // A random network: the untrained one has a zero action Jacobian.
        crate::mpc::transition_model::tests::randomise(mpc.model.mlp_mut(), 3);
        let s0 = Vector3::new(0.3, -0.15, 0.2);
        let d0 = Vector3::new(0.01, 0.004, -0.006);
        let dt = 0.17;
        let actions: Vec<Vector3<f64>> =
            (0..5).map(|h| Vector3::new(0.02 - 0.003 * h as f64, -0.01, 0.015 + 0.002 * h as f64)).collect();
        let (_, grad) = mpc.rollout_cost_gradient(&s0, &d0, dt, &actions);
        let eps = 1e-7;
        for h in 0..5 {
            for i in 0..3 {
                let mut plus = actions.clone();
                plus[h][i] += eps;
                let mut minus = actions.clone();
                minus[h][i] -= eps;
                let cp = mpc.rollout_cost_gradient(&s0, &d0, dt, &plus).0;
                let cm = mpc.rollout_cost_gradient(&s0, &d0, dt, &minus).0;
                let fd = (cp - cm) / (2.0 * eps);
                let g = grad[h][i];
                let rel = (g - fd).abs() / g.abs().max(fd.abs()).max(1e-8);
                assert!(rel < 1e-4, "action {h} axis {i}: analytic {g}, numeric {fd}");
            }
        }
        // The last action changes only the last loss; the first changes all of them.
        assert!(grad[0].norm() > 0.0 && grad[4].norm() > 0.0);
    }

    #[test]
    fn rollout_gradient_matches_finite_differences_residual() {
        check_rollout_gradient(DeepMpcConfig::default());
    }

    #[test]
    fn rollout_gradient_matches_finite_differences_direct() {
        let mut c = DeepMpcConfig::default();
        c.model.variant = TransitionVariant::Direct;
        check_rollout_gradient(c);
    }

    #[test]
    fn rollout_gradient_matches_finite_differences_velocity_aware() {
        check_rollout_gradient(DeepMpcConfig::velocity_aware());
        check_rollout_gradient(DeepMpcConfig {
            hand_rollout: HandRollout::ConstantVelocity,
            ..DeepMpcConfig::velocity_aware()
        });
    }

    #[test]
    fn deep_mpc_reaches_a_still_hand_learning_from_scratch_and_never_speeds() {
        let limits = ActionLimits::speed_only(0.25); // 4.2 cm per step at 6 Hz
        let s0 = Vector3::new(0.4, -0.2, 0.3); // 0.54 m: at least 13 steps
        let mut mpc = DeepMpc::new(DeepMpcConfig::default()).expect("valid config");
        let d = run_loop(&mut mpc, s0, 300, &limits, |_| Vector3::zeros());
        let reached = d.iter().position(|&x| x < 0.005).expect("reaches within 5 mm");
        // 0.54 m at 4.2 cm per step takes at least 13 steps.
        assert!(reached < 20, "reached after {reached} steps");
        // And stays there while the model keeps learning.
        let worst_after = d[reached..].iter().cloned().fold(0.0, f64::max);
        assert!(worst_after < 0.005, "drifted to {worst_after} m");
        // The last two wait for the detections after them (denoising lag 2) ...
        assert_eq!(mpc.transitions_seen(), 298);
        assert!(mpc.last_model_loss().is_some());
        // ... and are learned from, smoothed over what there is, when the handover ends.
        mpc.reset();
        assert_eq!(mpc.transitions_seen(), 300);
        assert_eq!(mpc.buffer().len(), 300);
    }

    #[test]
    fn untrained_deep_mpc_is_its_proportional_initialiser() {
        let limits = ActionLimits::speed_only(0.25);
        let mut mpc = DeepMpc::new(DeepMpcConfig::default()).expect("valid config");
        assert_eq!(mpc.confidence(), 0.0);
        let dt = 1.0 / 6.0;
        for s in [Vector3::new(0.4, -0.2, 0.3), Vector3::new(0.02, 0.01, -0.01)] {
            let a = mpc.act(&Observation::new(s, Point3::origin(), dt), &limits);
            let p = clamp_norm(&(3.0 * dt * s), 0.25 * dt);
            assert!((a - p).norm() < 1e-12, "{a} vs P's {p}");
        }
    }

    /// A hand wandering on a Lissajous curve: 10, 8 and 5 cm amplitudes, 6, 4 and
    /// 5 s periods, up to 12 cm/s; its displacement during step `k` at 6 Hz.
    pub(crate) fn wandering_hand(k: usize) -> Vector3<f64> {
        use std::f64::consts::TAU;
        let p = |t: f64| {
            Vector3::new(0.1 * (TAU * t / 6.0).sin(), 0.08 * (TAU * t / 4.0).sin(), 0.05 * (TAU * t / 5.0).cos())
        };
        let t = k as f64 / 6.0;
        p(t + 1.0 / 6.0) - p(t)
    }

    fn rms(x: &[f64]) -> f64 {
        (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
    }

    #[test]
    fn velocity_aware_deep_mpc_tracks_a_wandering_hand_better_than_p_and_pi() {
        let limits = ActionLimits::speed_only(0.25);
        let s0 = Vector3::new(0.4, -0.2, 0.3);
        let steps = 1200;
        let mut va = DeepMpc::new(DeepMpcConfig::velocity_aware()).expect("valid config");
        let d_va = run_loop(&mut va, s0, steps, &limits, wandering_hand);
        let mut p_only = DeepMpc::new(DeepMpcConfig { trust_radius: 0.0, ..DeepMpcConfig::default() }).expect("valid");
        let d_p = run_loop(&mut p_only, s0, steps, &limits, wandering_hand);
        let mut pi = crate::mpc::PiController::new(crate::mpc::PiConfig::default()).expect("valid gains");
        let d_pi = run_loop(&mut pi, s0, steps, &limits, wandering_hand);
        let (e_va, e_p, e_pi) = (rms(&d_va[800..]), rms(&d_p[800..]), rms(&d_pi[800..]));
        eprintln!("RMS distance, steps 800-1200: velocity-aware {e_va:.4}, P {e_p:.4}, PI {e_pi:.4}");
        assert!(e_va < 0.8 * e_p, "velocity-aware {e_va} vs P {e_p}");
        assert!(e_va < 0.8 * e_pi, "velocity-aware {e_va} vs PI {e_pi}");
        assert!(va.confidence() > 0.0, "the model earned some trust");
    }

    fn with_seed(mut config: DeepMpcConfig, seed: u64) -> DeepMpcConfig {
        config.seed = seed;
        config.model.seed = seed;
        config
    }

    fn unguarded(config: DeepMpcConfig) -> DeepMpcConfig {
        DeepMpcConfig { trust_radius: f64::INFINITY, distrust_error_m: f64::INFINITY, ..config }
    }

    #[test]
    fn guards_prevent_the_runaway_of_a_young_velocity_aware_model() {
        // Algorithm 5 verbatim (descent on the actions, the model's own hand
        // predictions along the rollout) ran the gripper metres away from this hand
        // on some seeds (5.8 m with seed 4, 1.8 m with seed 5); with the default
        // waypoint descent and constant-velocity rollout, unguarded, still half a
        // metre; guarded, never.
        let limits = ActionLimits::speed_only(0.25);
        let s0 = Vector3::new(0.4, -0.2, 0.3);
        let verbatim = DeepMpcConfig {
            descent: PlanDescent::Actions,
            hand_rollout: HandRollout::Predicted,
            ..DeepMpcConfig::velocity_aware()
        };
        let mut worst_unguarded: f64 = 0.0;
        let mut worst_unguarded_defaults: f64 = 0.0;
        for seed in 0..8 {
            let mut mpc = DeepMpc::new(unguarded(with_seed(verbatim.clone(), seed))).expect("valid");
            let d = run_loop(&mut mpc, s0, 300, &limits, wandering_hand);
            worst_unguarded = d.into_iter().fold(worst_unguarded, f64::max);
            let mut mpc = DeepMpc::new(unguarded(with_seed(DeepMpcConfig::velocity_aware(), seed))).expect("valid");
            let d = run_loop(&mut mpc, s0, 300, &limits, wandering_hand);
            worst_unguarded_defaults = d[30..].iter().cloned().fold(worst_unguarded_defaults, f64::max);
            let mut mpc = DeepMpc::new(with_seed(DeepMpcConfig::velocity_aware(), seed)).expect("valid");
            let d = run_loop(&mut mpc, s0, 300, &limits, wandering_hand);
            let worst_guarded = d[30..].iter().cloned().fold(0.0, f64::max);
            assert!(worst_guarded < 0.1, "seed {seed}: guarded controller {worst_guarded} m from the hand");
        }
        assert!(worst_unguarded > 1.0, "the failure guarded against still reproduces: {worst_unguarded}");
        assert!(worst_unguarded_defaults > 0.2, "the guards are still needed: {worst_unguarded_defaults}");
    }

    #[test]
    fn guards_stop_a_young_model_backing_off_a_still_hand() {
        // Unguarded, the first model update (step 20) made the gripper back off
        // 2.4-3.6 cm from a hand it had reached, on every seed.
        let limits = ActionLimits::speed_only(0.25);
        let s0 = Vector3::new(0.4, -0.2, 0.3);
        for seed in 0..4 {
            let mut mpc = DeepMpc::new(unguarded(with_seed(DeepMpcConfig::default(), seed))).expect("valid");
            let d = run_loop(&mut mpc, s0, 120, &limits, |_| Vector3::zeros());
            let backed_off = d[20..].iter().cloned().fold(0.0, f64::max);
            let mut mpc = DeepMpc::new(with_seed(DeepMpcConfig::default(), seed)).expect("valid");
            let d = run_loop(&mut mpc, s0, 120, &limits, |_| Vector3::zeros());
            let guarded = d[20..].iter().cloned().fold(0.0, f64::max);
            assert!(backed_off > 0.02, "seed {seed}: the unguarded failure still reproduces ({backed_off} m)");
            assert!(guarded < 0.01, "seed {seed}: guarded {guarded} m");
        }
    }

    #[test]
    fn learned_deep_mpc_closes_the_last_centimetres_faster_than_p() {
        let limits = ActionLimits::speed_only(0.25);
        let mut mpc = DeepMpc::new(DeepMpcConfig::default()).expect("valid config");
        // Learn on a few still-hand handovers from different directions.
        for k in 0..6 {
            let angle = k as f64;
            let s0 = Vector3::new(0.4 * angle.cos(), 0.4 * angle.sin(), 0.2 - 0.07 * angle);
            mpc.reset();
            run_loop(&mut mpc, s0, 60, &limits, |_| Vector3::zeros());
        }
        assert!(mpc.confidence() > 0.5, "confidence {}", mpc.confidence());
        // P halves a 3 cm error; the optimised plan does better.
        let s = Vector3::new(0.02, -0.015, 0.015);
        mpc.reset();
        let a = mpc.act(&Observation::new(s, Point3::new(0.2, 0.0, 0.3), 1.0 / 6.0), &limits);
        eprintln!("remaining {:.4} m of {:.4} (P leaves {:.4})", (s - a).norm(), s.norm(), 0.5 * s.norm());
        // Measured: 0.34 of what P leaves with the waypoint descent (the trust region
        // binds), 0.74 with Eq. 7.2 verbatim; the optimum leaves almost nothing.
        assert!((s - a).norm() < 0.85 * 0.5 * s.norm(), "remaining {} of {}", (s - a).norm(), s.norm());
    }

    /// Sets a residual, non-velocity-aware model's network to the exact map
    /// `s' = s - gain * a` (ReLU pairs `relu(x) - relu(-x) = x` carry the action
    /// through the hidden layers).
    fn set_linear_dynamics(mpc: &mut DeepMpc, gain: f64) {
        let hidden = mpc.config.model.hidden.clone();
        let mlp = mpc.model.mlp_mut();
        let mut sizes = vec![mlp.n_inputs()];
        sizes.extend(hidden);
        sizes.push(3);
        assert!(sizes[1..sizes.len() - 1].iter().all(|&n| n >= 6), "room for three ReLU pairs");
        let params = mlp.params_mut();
        params.fill(0.0);
        let mut offset = 0;
        let last = sizes.len() - 2;
        for (l, pair) in sizes.windows(2).enumerate() {
            let (n_in, n_out) = (pair[0], pair[1]);
            let w = |i: usize, o: usize| offset + i * n_out + o;
            for axis in 0..3 {
                if l == 0 {
                    // Input 3 + axis is the scaled action.
                    params[w(3 + axis, 2 * axis)] = 1.0;
                    params[w(3 + axis, 2 * axis + 1)] = -1.0;
                } else if l < last {
                    params[w(2 * axis, 2 * axis)] = 1.0;
                    params[w(2 * axis + 1, 2 * axis + 1)] = 1.0;
                } else {
                    params[w(2 * axis, axis)] = -gain;
                    params[w(2 * axis + 1, axis)] = gain;
                }
            }
            offset += n_in * n_out + n_out;
        }
    }

    fn known_dynamics_mpc(descent: PlanDescent, gain: f64) -> DeepMpc {
        let mut mpc = DeepMpc::new(unguarded(DeepMpcConfig { descent, ..DeepMpcConfig::default() })).expect("valid");
        set_linear_dynamics(&mut mpc, gain);
        let s = Vector3::new(0.1, -0.2, 0.3);
        let a = Vector3::new(0.01, 0.02, -0.03);
        let predicted = mpc.model.predict(&s, &a, 1.0 / 6.0, &Vector3::zeros());
        assert!((predicted - (s - gain * a)).norm() < 1e-12, "the network is the linear map: {predicted}");
        mpc
    }

    /// The first action's remaining error from `s`, as a fraction of what the
    /// model's own optimum (`a_0 = s / gain`, then nothing) leaves: zero.
    fn remaining_after_first_action(mpc: &mut DeepMpc, s: Vector3<f64>, gain: f64) -> f64 {
        let limits = ActionLimits::speed_only(0.25);
        let a = mpc.act(&Observation::new(s, Point3::new(0.2, 0.0, 0.3), 1.0 / 6.0), &limits);
        (s - gain * a).norm() / s.norm()
    }

    #[test]
    fn waypoint_descent_reaches_the_models_optimum_in_five_epochs_where_action_descent_does_not() {
        // 2.9 cm: one step at the cap (4.2 cm) closes it, so the optimum leaves nothing.
        let s = Vector3::new(0.02, -0.015, 0.015);
        let mut w = known_dynamics_mpc(PlanDescent::Waypoints, 1.0);
        let mut a = known_dynamics_mpc(PlanDescent::Actions, 1.0);
        let (rw, ra) = (remaining_after_first_action(&mut w, s, 1.0), remaining_after_first_action(&mut a, s, 1.0));
        eprintln!("left after the first action: waypoints {rw:.4}, actions {ra:.4} (P: 0.5)");
        // Every waypoint error mode shrinks by 1 - eta = 0.25 per epoch: 0.25^5 < 0.001.
        assert!(rw < 2e-3, "waypoint descent leaves {rw}");
        assert!(ra > 0.1, "Eq. 7.2 verbatim is slow on the soft modes: {ra}");
        // The whole plan is the optimum: everything in the first step, then stay.
        for later in &w.planned_actions()[1..] {
            assert!(later.norm() < 1e-3 * s.norm(), "later action {later}");
        }
    }

    #[test]
    fn waypoint_descent_is_stable_for_learned_gains_up_to_the_stated_bound() {
        // The step is stable while eta * gain^2 < 2, i.e. gain < 1.63 at eta = 0.75;
        // each epoch multiplies the waypoint error by |1 - eta * gain^2|.
        let s = Vector3::new(0.02, -0.015, 0.015);
        for gain in [0.8, 1.0, 1.3, 1.55] {
            let mut mpc = known_dynamics_mpc(PlanDescent::Waypoints, gain);
            let left = remaining_after_first_action(&mut mpc, s, gain);
            let factor: f64 = (1.0 - 0.75 * gain * gain).abs();
            let bound = factor.powi(5).max(1e-3);
            eprintln!("gain {gain}: left {left:.4}, contraction bound {bound:.4}");
            assert!(left <= 1.5 * bound + 1e-3, "gain {gain}: left {left} (bound {bound})");
            assert!(mpc.planned_actions().iter().all(|a| a.norm() <= 0.25 / 6.0 + 1e-12));
        }
    }

    #[test]
    fn invalid_observation_commands_no_motion_and_records_nothing() {
        let limits = ActionLimits::speed_only(0.25);
        let mut mpc = DeepMpc::new(DeepMpcConfig::default()).expect("valid config");
        let mut o = Observation::new(Vector3::new(0.1, 0.0, 0.0), Point3::origin(), 0.1);
        o.relative_position.x = f64::NAN;
        assert_eq!(mpc.act(&o, &limits), Vector3::zeros());
        mpc.observe_transition(&Vector3::zeros(), &Observation::new(Vector3::zeros(), Point3::origin(), 0.1));
        assert_eq!(mpc.buffer().len(), 0);
        assert!(DeepMpc::new(DeepMpcConfig { horizon: 0, ..DeepMpcConfig::default() }).is_err());
    }
}
