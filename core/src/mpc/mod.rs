//! Anticipatory handover control: Deep-MPC (thesis chapter 7) and its PI baseline.
//!
//! The robot tracks the person's hand, `s = p_hand - p_gripper` in the robot base
//! frame (SPEC 3: relative to the gripper so that the robot's action can change
//! it), by commanding gripper displacements `a`, so a still hand gives
//! `s' = s - a`.
//!
//! | thesis | module |
//! |---|---|
//! | 7.2.2, Fig. 7.2, Eqs. 7.4-7.7: the transition model (residual and direct) | [`transition_model`] |
//! | Alg. 5, Fig. 7.3: the experience buffer `D` | [`transition_buffer`] |
//! | beyond Alg. 5: the buffer's transitions with the detection noise smoothed out | [`transition_denoising`] |
//! | 7.2.1, 7.2.3, Alg. 5, Eqs. 7.2-7.3, Table 7.1: Deep-MPC | [`deep_mpc`] |
//! | 7.3.3, Table 7.2: the PI controller baseline | [`pi_controller`] |
//! | the loop both run in, and the limits on every action | [`controller`] |
//!
//! Every controller implements [`HandoverController`]: the caller passes the latest
//! [`Observation`] and the [`ActionLimits`] (the user's speed band and the
//! workspace box), commands the displacement it gets back, and reports what the
//! arm did with [`HandoverController::observe_transition`].

pub mod controller;
pub mod deep_mpc;
pub mod pi_controller;
pub mod transition_buffer;
pub mod transition_denoising;
pub mod transition_model;

pub use controller::{ActionLimits, HandoverController, MpcConfigError, Observation, WorkspaceBox};
pub use deep_mpc::{DeepMpc, DeepMpcConfig, HandRollout, PlanDescent};
pub use pi_controller::{PiConfig, PiController};
pub use transition_buffer::{Transition, TransitionBuffer};
pub use transition_denoising::TransitionDenoiser;
pub use transition_model::{
    Adam, InputGradient, Mlp, MlpBatchTape, ModelTape, TransitionModel, TransitionModelConfig, TransitionScales,
    TransitionVariant,
};
