//! Transitions for the model to learn from, with the detection noise of the
//! hand taken out afterwards by a fixed-lag smoother (**decision**, beyond
//! Algorithm 5, which stores the raw observations).
//!
//! # Why
//!
//! The state `s = p_hand - p_gripper` carries the hand detector's noise (about
//! 5 mm per axis from RCV); the gripper's position and the executed action come
//! from the arm's own kinematics and are exact. A raw transition `(s, a, s')`
//! therefore has the same noise `n` in its input `s` and, negated, in its
//! residual target `s' - s`. Least squares on such pairs (errors in variables)
//! learns that the observed state *falls back by itself*: close to the hand,
//! where the true states spread over a centimetre or two, the best prediction
//! of the next observation undoes most of the current one's noise. The model
//! then credits part of every observed error to that spurious mean reversion,
//! and on-policy, where the actions are a function of the noisy state, it cannot
//! tell that reversion apart from the effect of its own action. Measured after
//! 50 handovers in the benchmark: action Jacobians with diagonal entries of
//! 0.75-1.3 instead of 1 and cross terms up to 0.34, hand-displacement
//! Jacobians of 0.1-1.2 instead of 1; more training made them worse, and a
//! planner that trusted them fully took 10 s per handover instead of 2.
//!
//! # How
//!
//! Learning happens after the fact, so the hand's detections around a step are
//! all known by the time its transition is stored, `lag` observations later.
//! Each hand position is replaced by the value at its own time of the
//! least-squares line through the detections within `lag` of it (fewer at the
//! ends of a handover), and the states are rebuilt from the exact gripper
//! positions: `s~ = p~_hand - p_gripper`. The action, the interval and the
//! hand-displacement input are kept as observed: they are what the controller
//! will have at planning time. With a lag of 2 (five detections, about 0.7 s at
//! 7 Hz), the position noise drops by `sqrt(5)` and the noise of the hand's
//! step `p~'_hand - p~_hand` by about five times, and a line follows the
//! hand's smooth motion with a bias of a few tenths of a millimetre.
//!
//! The controller still plans from the raw latest observation: no filter lag
//! enters the loop.

use nalgebra::{Point3, Vector3};

use super::transition_buffer::Transition;

/// One observation in a run of consecutive control steps.
#[derive(Debug, Clone, Copy)]
struct TrackPoint {
    /// Seconds since the run began.
    time_s: f64,
    /// The observed hand position (state plus gripper), robot base frame.
    hand: Vector3<f64>,
    /// The gripper's position, exact.
    gripper: Vector3<f64>,
    /// The transition that leaves this point, once its outcome is known.
    outgoing: Option<Transition>,
}

/// Turns the observed transitions of consecutive control steps into denoised
/// ones, `lag` observations later (module docs).
#[derive(Debug, Clone)]
pub struct TransitionDenoiser {
    lag: usize,
    /// The current run, oldest first; only the points still needed are kept.
    track: Vec<TrackPoint>,
    /// Index in `track` of the next transition to emit.
    next_to_emit: usize,
}

impl TransitionDenoiser {
    /// A denoiser that smooths over `lag` observations on each side; 0 passes the
    /// transitions through unchanged.
    pub fn new(lag: usize) -> Self {
        TransitionDenoiser { lag, track: Vec::new(), next_to_emit: 0 }
    }

    /// Records that `transition` happened with the gripper at `gripper` before
    /// and at `next_gripper` after it, and writes to `out` every transition
    /// whose smoothing window is now complete. A transition that does not start
    /// where the previous one ended begins a new run (the old run's remaining
    /// transitions are emitted first, smoothed over what it has).
    pub fn push(
        &mut self,
        transition: &Transition,
        gripper: &Point3<f64>,
        next_gripper: &Point3<f64>,
        out: &mut Vec<Transition>,
    ) {
        if self.lag == 0 {
            out.push(*transition);
            return;
        }
        let hand = transition.state + gripper.coords;
        let continues = self.track.last().is_some_and(|last| {
            last.outgoing.is_none() && last.gripper == gripper.coords && (last.hand - hand).norm() < 1e-12
        });
        if !continues {
            self.flush(out);
            self.track.push(TrackPoint { time_s: 0.0, hand, gripper: gripper.coords, outgoing: None });
        }
        let last = self.track.len() - 1;
        let time_s = self.track[last].time_s + transition.dt;
        self.track[last].outgoing = Some(*transition);
        self.track.push(TrackPoint {
            time_s,
            hand: transition.next_state + next_gripper.coords,
            gripper: next_gripper.coords,
            outgoing: None,
        });
        // Transition i needs the points up to i + 1 + lag.
        while self.next_to_emit + 1 + self.lag < self.track.len() {
            out.push(self.smoothed(self.next_to_emit));
            self.next_to_emit += 1;
        }
        self.forget_unneeded();
    }

    /// Emits the current run's remaining transitions, smoothed over the
    /// observations it has, and ends the run (a handover ended, or the
    /// controller lost the thread).
    pub fn flush(&mut self, out: &mut Vec<Transition>) {
        while self.next_to_emit + 1 < self.track.len() {
            out.push(self.smoothed(self.next_to_emit));
            self.next_to_emit += 1;
        }
        self.track.clear();
        self.next_to_emit = 0;
    }

    /// Transition `i` of the track with both ends' hand positions smoothed.
    fn smoothed(&self, i: usize) -> Transition {
        let raw = self.track[i].outgoing.expect("a transition leaves every point but the last");
        let (from, to) = (self.smoothed_hand(i), self.smoothed_hand(i + 1));
        Transition {
            state: from - self.track[i].gripper,
            next_state: to - self.track[i + 1].gripper,
            ..raw
        }
    }

    /// The least-squares line through the hand positions within `lag` of point
    /// `i`, at point `i`'s time.
    fn smoothed_hand(&self, i: usize) -> Vector3<f64> {
        let window = &self.track[i.saturating_sub(self.lag)..(i + self.lag + 1).min(self.track.len())];
        let n = window.len() as f64;
        let t_mean = window.iter().map(|p| p.time_s).sum::<f64>() / n;
        let h_mean = window.iter().map(|p| p.hand).sum::<Vector3<f64>>() / n;
        let stt: f64 = window.iter().map(|p| (p.time_s - t_mean).powi(2)).sum();
        if stt <= 0.0 {
            return h_mean;
        }
        let slope = window.iter().map(|p| (p.hand - h_mean) * (p.time_s - t_mean)).sum::<Vector3<f64>>() / stt;
        h_mean + slope * (self.track[i].time_s - t_mean)
    }

    /// Drops the points no later smoothing reads.
    fn forget_unneeded(&mut self) {
        let keep_from = self.next_to_emit.saturating_sub(self.lag);
        if keep_from > 0 {
            self.track.drain(..keep_from);
            self.next_to_emit -= keep_from;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// One simulated step: the raw transition, the gripper before and after it,
    /// and the true state before it.
    struct Step {
        raw: Transition,
        gripper: Point3<f64>,
        next_gripper: Point3<f64>,
        true_state: Vector3<f64>,
    }

    /// A hand moving at constant velocity, a gripper stepping towards it, seen
    /// with `noise_m` per axis.
    fn run(steps: usize, noise_m: f64, seed: u64) -> Vec<Step> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, noise_m).expect("valid");
        let velocity = Vector3::new(0.08, -0.05, 0.02);
        let dt = 1.0 / 7.0;
        let hand_at = |k: usize| Vector3::new(0.4, -0.2, 0.3) + velocity * (k as f64 * dt);
        let mut noisy = |v: Vector3<f64>| v + Vector3::from_fn(|_, _| normal.sample(&mut rng));
        let mut gripper = Point3::new(0.3, 0.0, 0.35);
        let mut observed = noisy(hand_at(0));
        let mut out = Vec::new();
        for k in 0..steps {
            let action = 0.5 * (observed - gripper.coords);
            let next_gripper = gripper + action;
            let next_observed = noisy(hand_at(k + 1));
            let t = Transition {
                state: observed - gripper.coords,
                action,
                dt,
                next_state: next_observed - next_gripper.coords,
                hand_displacement: velocity * dt,
            };
            out.push(Step { raw: t, gripper, next_gripper, true_state: hand_at(k) - gripper.coords });
            gripper = next_gripper;
            observed = next_observed;
        }
        out
    }

    fn denoise(lag: usize, steps: &[Step]) -> Vec<Transition> {
        let mut denoiser = TransitionDenoiser::new(lag);
        let mut out = Vec::new();
        for step in steps {
            denoiser.push(&step.raw, &step.gripper, &step.next_gripper, &mut out);
        }
        denoiser.flush(&mut out);
        out
    }

    #[test]
    fn without_noise_a_straight_hand_path_is_kept_exactly_and_every_transition_comes_out_once_in_order() {
        let raw = run(12, 0.0, 1);
        let out = denoise(2, &raw);
        assert_eq!(out.len(), raw.len());
        for (step, d) in raw.iter().zip(&out) {
            let t = &step.raw;
            assert!((t.state - d.state).norm() < 1e-12 && (t.next_state - d.next_state).norm() < 1e-12);
            assert_eq!((t.action, t.dt, t.hand_displacement), (d.action, d.dt, d.hand_displacement));
        }
    }

    #[test]
    fn the_lag_is_how_many_observations_a_transition_waits_for() {
        let raw = run(6, 0.005, 2);
        let mut denoiser = TransitionDenoiser::new(2);
        let mut out = Vec::new();
        let mut emitted = Vec::new();
        for step in &raw {
            denoiser.push(&step.raw, &step.gripper, &step.next_gripper, &mut out);
            emitted.push(out.len());
        }
        // Transition i is complete once point i + 3 exists, i.e. after push i + 2.
        assert_eq!(emitted, vec![0, 0, 1, 2, 3, 4]);
        denoiser.flush(&mut out);
        assert_eq!(out.len(), 6);
        let mut passthrough = TransitionDenoiser::new(0);
        let mut direct = Vec::new();
        passthrough.push(&raw[0].raw, &raw[0].gripper, &raw[0].next_gripper, &mut direct);
        assert_eq!(direct, vec![raw[0].raw]);
    }

    #[test]
    fn smoothing_cuts_the_state_noise_and_the_noise_of_the_hands_step() {
        let raw = run(400, 0.005, 3);
        let out = denoise(2, &raw);
        let rms = |xs: Vec<f64>| (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
        let state_error =
            |ts: &[Transition]| rms(ts.iter().zip(&raw).map(|(t, r)| (t.state - r.true_state).norm()).collect());
        let raw_only: Vec<Transition> = raw.iter().map(|r| r.raw).collect();
        let (before, after) = (state_error(&raw_only), state_error(&out));
        // 5 mm per axis: 8.7 mm in 3D raw; sqrt(5) less at the centre of a
        // five-point line, a little more at the ends of the run.
        assert!((before - 0.0087).abs() < 0.001, "raw {before}");
        assert!(after < before / 2.0, "smoothed {after} against raw {before}");
        // The hand's step, s' - s + a, against the true one (velocity x dt).
        let step_error = |ts: &[Transition]| rms(ts.iter().map(|t| (t.hand_motion() - t.hand_displacement).norm()).collect());
        let (before, after) = (step_error(&raw_only), step_error(&out));
        assert!(after < before / 4.0, "hand step noise {after} against {before}");
    }

    #[test]
    fn a_transition_that_does_not_continue_the_run_starts_a_new_one() {
        let first = run(5, 0.0, 4);
        let mut second = run(5, 0.0, 5);
        // Move the second run so that it cannot be mistaken for a continuation.
        let shift = Vector3::new(0.0, 0.1, 0.0);
        for step in &mut second {
            step.gripper += shift;
            step.next_gripper += shift;
            step.raw.state -= shift;
            step.raw.next_state -= shift;
        }
        let mut denoiser = TransitionDenoiser::new(2);
        let mut out = Vec::new();
        for step in first.iter().chain(&second) {
            denoiser.push(&step.raw, &step.gripper, &step.next_gripper, &mut out);
        }
        denoiser.flush(&mut out);
        assert_eq!(out.len(), 10);
        // Noise-free straight paths come out unchanged only if no window
        // straddled the two runs.
        for (step, d) in first.iter().chain(&second).zip(&out) {
            assert!((step.raw.state - d.state).norm() < 1e-12, "{} vs {}", step.raw.state, d.state);
        }
    }
}
