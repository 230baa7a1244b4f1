//! Command-line interface of the `handover` binary.

pub mod bench;
pub mod bench_detect;
pub mod bench_service;
pub mod dataset;
pub mod demo;
pub mod detect;
pub mod grasp;
pub mod serve;
pub mod sim;
pub mod sim_xarm;
pub mod transcribe;

use clap::{Parser, Subcommand};

/// The assistive handover robot: fetches items and hands them to people with
/// limited mobility.
#[derive(Debug, Parser)]
#[command(name = "handover", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Top-level commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the service: HTTP and gRPC on loopback, the task worker on the arm, SQLite under ./data.
    Serve(serve::ServeArgs),
    /// Print the transcript of a WAV file (checks the speech model from a terminal).
    Transcribe(transcribe::TranscribeArgs),
    /// Manage user accounts (the first admin is created here).
    Users {
        /// Which user tool.
        #[command(subcommand)]
        command: serve::UsersCommand,
    },
    /// The simulated robot cell: make and render scenes.
    Sim {
        /// Which simulator tool.
        #[command(subcommand)]
        command: sim::SimCommand,
    },
    /// Find objects in an RGB-D frame folder as fully oriented 3D boxes (RCV).
    Detect(detect::DetectArgs),
    /// Measure the system on simulated data.
    Eval {
        /// What to measure.
        #[command(subcommand)]
        command: EvalCommand,
    },
    /// 6-DoF grasps for a requested object in a frame folder (RCV, then GoalGrasp).
    Grasp(grasp::GraspArgs),
    /// Label a folder of frames with RCV's 3D boxes (RCV as a 3D annotator, thesis 5.3.4).
    Annotate(detect::AnnotateArgs),
    /// Training data for the two 2D detectors (YOLO format plus COCO JSON).
    Dataset {
        /// Which dataset tool.
        #[command(subcommand)]
        command: dataset::DatasetCommand,
    },
    /// Benchmarks of the handover motion in the simulator (Deep-MPC vs PI, Fig. 7.5).
    Bench {
        /// Which benchmark.
        #[command(subcommand)]
        command: bench::BenchCommand,
    },
}

/// Evaluations.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// 3D detection: per-class AP at 3D IoU 0.15/0.25/0.5, mean IoU, orientation error, convergence.
    Detect(detect::EvalDetectArgs),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Serve(args) => serve::serve(&args),
        Command::Users { command } => serve::users(&command),
        Command::Transcribe(args) => transcribe::run(&args),
        Command::Sim { command } => sim::run(command),
        Command::Detect(args) => detect::detect(&args),
        Command::Eval { command: EvalCommand::Detect(args) } => detect::eval_detect(&args),
        Command::Annotate(args) => detect::annotate(&args),
        Command::Grasp(args) => grasp::grasp(&args),
        Command::Dataset { command } => dataset::run(command),
        Command::Bench { command } => bench::run(command),
    }
}
