//! `handover sim demo`: the simulated cell fetches the target object and puts
//! it on the handover platform, rendering every stage.
//!
//! Until GoalGrasp is wired in, the grasp is chosen by trying top-down grasps
//! around the target's ground-truth box and keeping the first that the
//! simulator's physical grasp rule says holds and the arm can reach. The arm,
//! gripper and camera are driven only through their traits, as the service
//! will drive real hardware.

use anyhow::{Context, bail};
use clap::Args;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use crate::cli::grasp::raised;
use robot_io::arm::{Arm, Gripper, MotionLimits};
use robot_io::sim::cell::SimCell;
use robot_io::sim::collision::ObjectShape;
use robot_io::sim::grasp_rule::GraspRule;
use robot_io::sim::gripper::XARM_GRIPPER;
use robot_io::sim::kinematics::XArm7Kinematics;
use robot_io::sim::scene::{Scene, Surface};
use robot_io::sim::scene_folder::write_scene_folder;
use robot_io::sim::scene_generator::{SceneRequest, TARGET_ID, generate};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Options of `handover sim demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Seed of the scene.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Number of objects on the table.
    #[arg(long, default_value_t = 5)]
    pub objects: usize,
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
}

/// The handover platform of the demo cell: a tray on the patient's side of the table.
pub fn demo_platform() -> Surface {
    Surface { center: [0.40, -0.37], size: [0.16, 0.16], height: 0.05, color: [90, 140, 200] }
}

#[derive(Debug, Serialize)]
struct Stage {
    name: String,
    time_s: f64,
    tcp_position_m: [f64; 3],
    holding: Option<u16>,
}

#[derive(Debug, Serialize)]
struct Summary {
    seed: u64,
    target_class: String,
    grasp_yaw_deg: f64,
    closing_width_m: Option<f64>,
    stages: Vec<Stage>,
    final_target_position_m: [f64; 3],
    on_platform: bool,
    total_time_s: f64,
}

/// A downward grasp: TCP z along -z of the base, fingers closing along `yaw`.
fn top_down(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    let approach = -Vector3::z();
    let closing = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let across = closing.cross(&approach);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[across, closing, approach]));
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_rotation_matrix(&rotation))
}

/// Tries top-down grasps every 15 degrees of yaw; returns the first that holds and is reachable.
fn choose_grasp(scene: &Scene, id: u16) -> anyhow::Result<(Isometry3<f64>, f64, f64)> {
    let object = scene.object(id).context("no target in the scene")?;
    let shape = ObjectShape::new(object);
    let corners = object.box_in_base().corners();
    let top = corners.iter().map(|c| c.z).fold(f64::NEG_INFINITY, f64::max);
    let bottom = shape.lowest_point_z();
    let c = object.base_from_object.translation.vector;
    // Fingertips 2.5 cm below the top, but at least 5 mm above the table.
    let tip_z = (top - 0.025).max(bottom + 0.005);
    let tcp_z = tip_z + XARM_GRIPPER.tcp_to_tip_m;
    let rule = GraspRule::default();
    let kinematics = XArm7Kinematics::new();
    let home = robot_io::sim::arm::HOME_JOINTS;
    let mut reasons = Vec::new();
    // Closing directions: the box's horizontal edges first, then every 15 degrees.
    let rotation = object.base_from_object.rotation.to_rotation_matrix();
    let mut yaws: Vec<f64> = (0..3)
        .map(|i| rotation.matrix().column(i).into_owned())
        .filter(|axis| axis.z.abs() < 0.7)
        .map(|axis| axis.y.atan2(axis.x))
        .collect();
    yaws.extend((0..12).map(|step| f64::from(step) * 15f64.to_radians()));
    let half_extent = object.size.max() / 2.0;
    for yaw in yaws {
        // Along the fingers' width (perpendicular to closing): the centre, then off-centre.
        let along = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
        for offset in [0.0, 0.3, -0.3, 0.55, -0.55] {
            let p = c + along * offset * half_extent;
            let pose = top_down(p.x, p.y, tcp_z, yaw);
            let outcome = rule.evaluate(scene, id, &pose, XARM_GRIPPER.stroke_m)?;
            if !outcome.holds {
                if offset == 0.0 {
                    reasons.push(format!("{:.0} deg: {}", yaw.to_degrees(), outcome.failure.map(|f| f.to_string()).unwrap_or_default()));
                }
                continue;
            }
            if kinematics.inverse(&pose, &home).is_err() || kinematics.inverse(&raised(&pose, 0.12), &home).is_err() {
                reasons.push(format!("{:.0} deg: out of the arm's reach", yaw.to_degrees()));
                continue;
            }
            return Ok((pose, yaw, outcome.closing_width_m.unwrap_or(0.0)));
        }
    }
    bail!("no top-down grasp of {} holds: {}", object.class.name(), reasons.join("; "))
}

/// Runs the demo.
pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    let request = SceneRequest { platform: Some(demo_platform()), ..SceneRequest::new(args.seed, args.objects) };
    let generated = generate(&request)?;
    let scene = generated.scene;
    let target = scene.object(TARGET_ID).context("target")?.clone();
    println!("[1/9] scene: {} objects; fetching the {} (object {TARGET_ID})", scene.objects.len(), target.class.name());
    let (grasp, yaw, closing) = choose_grasp(&scene, TARGET_ID)?;
    println!("      grasp: top-down, fingers closing at {:.0} deg, expected width {:.1} mm", yaw.to_degrees(), closing * 1000.0);

    let cell = SimCell::new(scene, args.seed);
    let (mut arm, mut gripper) = (cell.arm(), cell.gripper());
    let limits = MotionLimits::DEFAULT_HANDOVER;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mut stages = Vec::new();
    let mut pictures = Vec::new();
    let mut record = |name: &str, cell: &SimCell, arm: &mut dyn Arm| -> anyhow::Result<()> {
        let index = stages.len();
        let dir = args.out.join(format!("{index:02}_{name}"));
        let rendered = cell.render_now();
        write_scene_folder(&dir, &cell.scene_now(), &rendered)?;
        pictures.push(rendered.frame.color.clone());
        let tcp = arm.tool_pose()?.translation.vector;
        stages.push(Stage { name: name.into(), time_s: cell.clock().now(), tcp_position_m: tcp.into(), holding: cell.held_object().map(|h| h.id) });
        Ok(())
    };
    let go = |arm: &mut dyn Arm, pose: &Isometry3<f64>, what: &str| -> anyhow::Result<()> {
        arm.move_to(pose, &limits).with_context(|| format!("moving to {what}"))?;
        cell.settle();
        Ok(())
    };

    record("start", &cell, &mut arm)?;
    go(&mut arm, &raised(&grasp, 0.10), "the pre-grasp pose")?;
    println!("[2/9] above the {} at t = {:.2} s", target.class.name(), cell.clock().now());
    record("pre_grasp", &cell, &mut arm)?;
    go(&mut arm, &grasp, "the grasp pose")?;
    println!("[3/9] at the grasp pose at t = {:.2} s", cell.clock().now());
    record("grasp", &cell, &mut arm)?;
    gripper.close_to(0.0)?;
    cell.settle();
    let verdict = cell.last_grasp();
    match (cell.held_object(), &verdict) {
        (Some(held), _) => println!("[4/9] holding object {} at t = {:.2} s", held.id, cell.clock().now()),
        (None, Some((id, outcome))) => bail!("the grasp did not hold object {id}: {:?}", outcome.failure),
        (None, None) => bail!("no object between the fingers"),
    }
    record("closed", &cell, &mut arm)?;
    let lift = raised(&grasp, 0.12);
    go(&mut arm, &lift, "the lift pose")?;
    println!("[5/9] lifted at t = {:.2} s", cell.clock().now());
    record("lifted", &cell, &mut arm)?;

    // Above the platform, keeping the orientation; then down until the object is 5 mm above it.
    let platform = demo_platform();
    let held_scene = cell.scene_now();
    let held_lowest = ObjectShape::new(held_scene.object(TARGET_ID).context("held target")?).lowest_point_z();
    let tcp_above_lowest = lift.translation.z - held_lowest;
    let over = Isometry3::from_parts(Translation3::new(platform.center[0], platform.center[1], lift.translation.z), lift.rotation);
    go(&mut arm, &over, "above the platform")?;
    println!("[6/9] over the platform at t = {:.2} s", cell.clock().now());
    record("over_platform", &cell, &mut arm)?;
    let place = Isometry3::from_parts(
        Translation3::new(platform.center[0], platform.center[1], platform.height + 0.005 + tcp_above_lowest),
        lift.rotation,
    );
    go(&mut arm, &place, "the place pose")?;
    gripper.open()?;
    cell.settle();
    println!("[7/9] released at t = {:.2} s", cell.clock().now());
    record("released", &cell, &mut arm)?;
    go(&mut arm, &raised(&place, 0.1), "the retreat pose")?;
    let home = cell.arm().home_pose();
    go(&mut arm, &home, "home")?;
    println!("[8/9] back home at t = {:.2} s", cell.clock().now());
    record("home", &cell, &mut arm)?;

    let final_scene = cell.scene_now();
    let placed = final_scene.object(TARGET_ID).context("target")?;
    let p = placed.base_from_object.translation.vector;
    let on_platform = platform.covers(p.x, p.y) && (ObjectShape::new(placed).lowest_point_z() - platform.height).abs() < 1e-6;
    let summary = Summary {
        seed: args.seed,
        target_class: target.class.name().into(),
        grasp_yaw_deg: yaw.to_degrees(),
        closing_width_m: verdict.and_then(|(_, o)| o.closing_width_m),
        stages,
        final_target_position_m: p.into(),
        on_platform,
        total_time_s: cell.clock().now(),
    };
    let summary_path = args.out.join("summary.json");
    write_json(&summary_path, &summary)?;
    let storyboard_path = args.out.join("storyboard.png");
    storyboard(&pictures).save(&storyboard_path).with_context(|| format!("writing {}", storyboard_path.display()))?;
    println!(
        "[9/9] the {} is {} the platform; {:.1} s of simulated time; frames and summary in {}",
        target.class.name(),
        if on_platform { "on" } else { "NOT on" },
        summary.total_time_s,
        args.out.display()
    );
    if !on_platform {
        bail!("the object did not end up on the platform");
    }
    Ok(())
}

/// The stages side by side at half size, four to a row.
fn storyboard(pictures: &[image::RgbImage]) -> image::RgbImage {
    let Some(first) = pictures.first() else { return image::RgbImage::new(1, 1) };
    let (w, h) = (first.width() / 2, first.height() / 2);
    let columns = 4u32;
    let rows = (pictures.len() as u32).div_ceil(columns);
    let mut sheet = image::RgbImage::from_pixel(columns * w, rows * h, image::Rgb([255, 255, 255]));
    for (i, picture) in pictures.iter().enumerate() {
        let small = image::imageops::resize(picture, w, h, image::imageops::FilterType::Triangle);
        let (x, y) = ((i as u32 % columns) * w, (i as u32 / columns) * h);
        image::imageops::overlay(&mut sheet, &small, i64::from(x), i64::from(y));
    }
    sheet
}

fn write_json(path: &Path, value: &impl Serialize) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}
