//! `robot.toml`: the one file that describes a robot cell to the adapter — camera, workspace,
//! task, arm (URDF), CAN bus and drives, checkpoint — and its validation. [`Setup::load`]
//! reads and checks it whole and names every bad field (`can.joint[2].node: …`), so
//! `gpmp check-config` reports them all at once rather than the first.

use std::path::{Path, PathBuf};

use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::grid::GridSpec;
use gpmp_core::canopen::cia402::QuickStopOption;
use gpmp_core::canopen::joint_guard::JointLimit;
use gpmp_core::canopen::master::{
    interpolation_period, DriveConfig, FaultKind, MasterConfig, ABORT_CONNECTION_QUICK_STOP,
    MAX_DRIVES,
};
use gpmp_core::canopen::wire::{frame_bits, NodeId};
use gpmp_core::geometry::math::{Point3, Pose, Vec3};
use gpmp_core::motion::kinematics::{Chain, MAX_JOINTS};
use gpmp_core::motion::pickplace::ArmSetup;
use gpmp_core::task::singulation::Singulation;
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use gpmp_core::capacity::CELLS;

/// The file as written.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// The depth camera.
    pub camera: CameraSection,
    /// The task space.
    pub workspace: WorkspaceSection,
    /// The task.
    pub task: TaskSection,
    /// The arm.
    pub robot: RobotSection,
    /// The CAN bus and its drives.
    pub can: CanSection,
    /// Checkpoints and logs.
    #[serde(default)]
    pub run: RunSection,
    /// What happens after a fault.
    #[serde(default)]
    pub faults: FaultsSection,
}

/// `[camera]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// The iceoryx2 service the driver publishes on.
    #[serde(default = "default_service")]
    pub service: String,
    /// Intrinsics, ROS camera_info YAML (relative to the config file).
    pub camera_info: PathBuf,
    /// The optical frame in the world: x, y, z, qx, qy, qz, qw.
    pub pose: [f32; 7],
    /// Frames older than this are stale (ms).
    #[serde(default = "default_max_age_ms")]
    pub max_age_ms: u32,
    /// The planner traces one ray per this many pixels each way.
    #[serde(default = "default_decimation")]
    pub planner_decimation: u16,
}

/// `[workspace]`: the task space above the table; its bottom face is the table top.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceSection {
    /// Lower corner (m).
    pub origin: [f32; 3],
    /// Extent (m).
    pub size: [f32; 3],
    /// Voxel edge (m).
    pub voxel: f32,
}

/// `[task]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSection {
    /// `singulation` (3.7).
    pub kind: String,
    /// e_s: the distance every object must keep from every other (m).
    #[serde(default = "default_separation")]
    pub separation: f32,
    /// What perception may be off by (m): the planner keeps the objects it sees
    /// `separation + fit_margin` apart, so that the true objects end `separation` apart.
    #[serde(default = "default_fit_margin")]
    pub fit_margin: f32,
    /// β of Eq. 3.16.
    #[serde(default = "default_beta")]
    pub beta: f32,
    /// V_max_unknown (voxels).
    #[serde(default = "default_max_unknown")]
    pub max_unknown: u32,
    /// Actions after which the task stops unsolved.
    #[serde(default = "default_max_actions")]
    pub max_actions: u32,
    /// Seed of every random choice (RANSAC, ties, RRT): a run replays from it.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

/// `[robot]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// The arm's URDF (relative to the config file).
    pub urdf: PathBuf,
    /// The chain's root link (the URDF's root if absent).
    #[serde(default)]
    pub base_link: Option<String>,
    /// The tool centre point's link.
    pub tool_link: String,
    /// The base link in the world: x, y, z, qx, qy, qz, qw.
    pub base_pose: [f32; 7],
    /// Where each pick-and-place starts and ends (rad, one per joint).
    pub home: Vec<f32>,
    /// The gripper's largest opening (m).
    pub max_opening: f32,
}

/// `[can]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanSection {
    /// The SocketCAN interface.
    pub interface: String,
    /// The bus bitrate the interface was brought up with (bit/s); the adapter checks the
    /// cycle's frames fit in it (it does not set it: `ip link set can0 type can bitrate …`).
    #[serde(default = "default_bitrate")]
    pub bitrate: u32,
    /// SYNC period (ms).
    #[serde(default = "default_cycle_ms")]
    pub cycle_ms: f32,
    /// Heartbeat each drive produces (ms).
    #[serde(default = "default_heartbeat_ms")]
    pub heartbeat_ms: u16,
    /// A drive silent this long is lost (ms).
    #[serde(default = "default_heartbeat_timeout_ms")]
    pub heartbeat_timeout_ms: u32,
    /// Following error that faults a joint (rad).
    #[serde(default = "default_following_error")]
    pub following_error_rad: f32,
    /// Cycles a drive's reported position may lag the targets sent (1–64): its following
    /// error is taken against that many recent targets.
    #[serde(default = "default_target_lag_cycles")]
    pub target_lag_cycles: u8,
    /// SCHED_FIFO priority of the cycle's thread (1–99; 0: normal scheduling).
    #[serde(default = "default_realtime_priority")]
    pub realtime_priority: i32,
    /// The adapter's own node id (1–127, no drive's): the COB-ID of its heartbeat.
    #[serde(default = "default_master_node")]
    pub master_node: u8,
    /// The adapter's heartbeat period (ms).
    #[serde(default = "default_heartbeat_ms")]
    pub master_heartbeat_ms: u16,
    /// How long the drives wait for the adapter's heartbeat before they stop by themselves
    /// (ms, written to each drive's 0x1016:01).
    #[serde(default = "default_master_timeout_ms")]
    pub master_timeout_ms: u16,
    /// How a drive ends a quick stop (0x605A): 0–4 end in switch on disabled, 5–8 stay in
    /// quick stop active. CiA 402's default, 2: brake on the quick-stop ramp, then disable.
    #[serde(default = "default_quick_stop_option")]
    pub quick_stop_option: i16,
    /// What a drive does when it loses the adapter (0x6007): 0 nothing, 1 fault, 2 disable
    /// voltage, 3 quick stop.
    #[serde(default = "default_abort_connection_option")]
    pub abort_connection_option: i16,
    /// The NMT state a drive goes to on a communication error (0x1029:01): 0
    /// pre-operational, 1 no change, 2 stopped.
    #[serde(default)]
    pub comm_error_behaviour: u8,
    /// How long a drive tolerates more than its following error before it reports it (ms,
    /// 0x6066).
    #[serde(default = "default_following_error_time_ms")]
    pub following_error_time_ms: u16,
    /// The joints' quick-stop deceleration (rad/s², 0x6085).
    #[serde(default = "default_quick_stop_deceleration")]
    pub quick_stop_deceleration_rad_s2: f32,
    /// One per arm joint, base to tool, named as in the URDF.
    pub joint: Vec<JointDrive>,
    /// The gripper's drive.
    pub gripper: GripperDrive,
}

/// `[[can.joint]]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointDrive {
    /// The URDF joint.
    pub name: String,
    /// CANopen node id (1–127).
    pub node: u8,
    /// Position units: counts per radian at the joint.
    pub counts_per_rad: f32,
}

/// `[can.gripper]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperDrive {
    /// CANopen node id (1–127).
    pub node: u8,
    /// Position units: counts per metre of jaw opening.
    pub counts_per_m: f32,
    /// Jaw speed (m/s).
    #[serde(default = "default_jaw_speed")]
    pub speed: f32,
    /// The jaws are told to close this far past the object's width (m), and find nothing
    /// between them when they end up more than half of it past the width.
    #[serde(default = "default_squeeze")]
    pub squeeze: f32,
    /// Following error that faults the gripper (m); more than `squeeze`.
    #[serde(default = "default_gripper_following")]
    pub following_error_m: f32,
    /// The jaws' quick-stop deceleration (m/s², 0x6085).
    #[serde(default = "default_gripper_quick_stop_deceleration")]
    pub quick_stop_deceleration_m_s2: f32,
}

/// `[faults]`: what ends a halt. By default only the operator does (`gpmp ctl resume`);
/// a kind listed under `[faults.auto_resume]` is resumed by the adapter itself, a few times.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultsSection {
    /// The fault kinds the adapter resumes on its own.
    #[serde(default)]
    pub auto_resume: AutoResumeSection,
}

/// `[faults.auto_resume]`: one entry per fault kind that may end without the operator.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AutoResumeSection {
    /// A drive's emergency.
    pub emcy: Option<Retry>,
    /// A drive silent past the heartbeat timeout (a blip on the bus).
    pub heartbeat_lost: Option<Retry>,
    /// A following error.
    pub following_error: Option<Retry>,
    /// A drive that reports a fault in its statusword.
    pub drive_fault: Option<Retry>,
    /// A drive that left operation enabled by itself.
    pub not_enabled: Option<Retry>,
    /// A drive that left NMT operational (rebooted).
    pub left_operational: Option<Retry>,
}

/// How often and after how long a halt of one kind is resumed by the adapter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Retry {
    /// Resumes of this kind in one run at most; the next halt of it waits for the operator.
    pub retries: u32,
    /// The wait before the first resume (ms); each further one waits `backoff` times longer.
    #[serde(default = "default_retry_after_ms")]
    pub after_ms: u32,
    /// The factor the wait grows by (≥ 1).
    #[serde(default = "default_retry_backoff")]
    pub backoff: f32,
}

impl AutoResumeSection {
    /// The policy of a fault kind (none for an operator's stop or a refused setup).
    pub fn of(&self, kind: FaultKind) -> Option<Retry> {
        match kind {
            FaultKind::Emcy => self.emcy,
            FaultKind::HeartbeatLost => self.heartbeat_lost,
            FaultKind::FollowingError => self.following_error,
            FaultKind::DriveFault => self.drive_fault,
            FaultKind::NotEnabled => self.not_enabled,
            FaultKind::LeftOperational => self.left_operational,
            FaultKind::Requested | FaultKind::Setup => None,
        }
    }

    fn entries(&self) -> [(&'static str, Option<Retry>); 6] {
        [
            ("emcy", self.emcy),
            ("heartbeat_lost", self.heartbeat_lost),
            ("following_error", self.following_error),
            ("drive_fault", self.drive_fault),
            ("not_enabled", self.not_enabled),
            ("left_operational", self.left_operational),
        ]
    }
}

/// `[run]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// Directory of the checkpoint (relative to the config file).
    #[serde(default = "default_checkpoint")]
    pub checkpoint: PathBuf,
    /// The iceoryx2 request-response service the operator's `gpmp ctl` talks to.
    #[serde(default = "default_control_service")]
    pub control_service: String,
}

impl Default for RunSection {
    fn default() -> Self {
        Self {
            checkpoint: default_checkpoint(),
            control_service: default_control_service(),
        }
    }
}

fn default_service() -> String {
    crate::io::frame_ipc::SERVICE_NAME.into()
}
fn default_max_age_ms() -> u32 {
    500
}
fn default_decimation() -> u16 {
    4
}
fn default_separation() -> f32 {
    Singulation::default().e_s
}
/// The fits of the perception report are off by a few millimetres (its centre and size
/// errors); 1 cm covers them.
fn default_fit_margin() -> f32 {
    0.01
}
fn default_beta() -> f32 {
    Singulation::default().beta
}
fn default_max_unknown() -> u32 {
    Singulation::default().v_max_unknown
}
fn default_max_actions() -> u32 {
    100
}
fn default_seed() -> u64 {
    1
}
fn default_bitrate() -> u32 {
    1_000_000
}
fn default_cycle_ms() -> f32 {
    4.0
}
fn default_target_lag_cycles() -> u8 {
    gpmp_core::canopen::master::TARGET_LAG as u8
}

fn default_heartbeat_ms() -> u16 {
    20
}
fn default_heartbeat_timeout_ms() -> u32 {
    100
}
fn default_following_error() -> f32 {
    0.05
}
fn default_realtime_priority() -> i32 {
    80
}
fn default_master_node() -> u8 {
    MasterConfig::default().node
}
fn default_master_timeout_ms() -> u16 {
    MasterConfig::default().master_timeout_ms
}
fn default_quick_stop_option() -> i16 {
    QuickStopOption::DEFAULT.code()
}
fn default_abort_connection_option() -> i16 {
    ABORT_CONNECTION_QUICK_STOP
}
fn default_following_error_time_ms() -> u16 {
    20
}
/// From the UR5e's 3.14 rad/s to rest in 25 ms (0.04 rad on).
fn default_quick_stop_deceleration() -> f32 {
    125.0
}
/// From 0.1 m/s to rest in 25 ms.
fn default_gripper_quick_stop_deceleration() -> f32 {
    4.0
}
fn default_retry_after_ms() -> u32 {
    500
}
fn default_retry_backoff() -> f32 {
    2.0
}
fn default_control_service() -> String {
    crate::io::control_ipc::SERVICE_NAME.into()
}
/// How far below where the jaws stand the gripper's target is sent at most (m): the squeeze,
/// or where more, how far the jaws move over the master's target lag — so that closing jaws
/// are not held back, and jaws an object stops press on it with that error and no following
/// error.
pub fn grip_lead(can: &CanSection) -> f32 {
    let g = &can.gripper;
    let lag_s = can.target_lag_cycles as f32 * can.cycle_ms * 1e-3;
    g.squeeze.max(g.speed * lag_s)
}

fn default_jaw_speed() -> f32 {
    0.1
}
fn default_squeeze() -> f32 {
    0.01
}
fn default_gripper_following() -> f32 {
    0.02
}
fn default_checkpoint() -> PathBuf {
    PathBuf::from("gpmp-state")
}

/// One bad field.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Problem {
    /// Dotted path of the field (`can.joint[2].node`).
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

/// One axis the adapter streams: an arm joint or the gripper.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Axis {
    /// Limits (rad or m; rad/s or m/s).
    pub limit: JointLimit,
    /// Drive counts per unit.
    pub counts_per_unit: f32,
}

impl Axis {
    /// The limits in drive counts, rounded outwards (what a target on the bus may be).
    pub fn count_limits(&self) -> (i32, i32) {
        (
            (self.limit.lower * self.counts_per_unit).floor() as i32,
            (self.limit.upper * self.counts_per_unit).ceil() as i32,
        )
    }
}

/// A checked configuration, ready to run.
#[derive(Clone, Debug)]
pub struct Setup {
    /// The file as read.
    pub file: RobotConfig,
    /// The depth camera (full resolution).
    pub camera: Camera,
    /// The camera the planner traces (decimated).
    pub planner_camera: Camera,
    /// The task space.
    pub grid: GridSpec,
    /// The task, as the planner runs it on the objects it sees: its e_s is `task.separation`
    /// plus `task.fit_margin`.
    pub task: Singulation,
    /// The arm.
    pub arm: ArmSetup,
    /// Axes in drive order: the arm's joints, then the gripper.
    pub axes: Vec<Axis>,
    /// The bus.
    pub master: MasterConfig,
    /// Drives in axis order.
    pub drives: Vec<DriveConfig>,
    /// Checkpoint directory, resolved.
    pub checkpoint: PathBuf,
}

fn pose_of(field: &str, v: &[f32; 7], problems: &mut Vec<Problem>) -> Pose {
    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
    if v.iter().any(|x| !x.is_finite()) {
        problems.push(problem(field, "every number must be finite"));
        return Pose::identity();
    }
    if (q.norm() - 1.0).abs() > 1e-3 {
        problems.push(problem(
            field,
            &format!(
                "the quaternion (qx, qy, qz, qw) must have unit length (norm {:.4})",
                q.norm()
            ),
        ));
        return Pose::identity();
    }
    Pose::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(q),
    )
}

fn problem(field: &str, message: &str) -> Problem {
    Problem {
        field: field.into(),
        message: message.into(),
    }
}

impl Setup {
    /// Reads and checks `path`; on failure every problem found, each naming its field.
    pub fn load(path: &Path) -> Result<Setup, Vec<Problem>> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| vec![problem(&path.display().to_string(), &format!("{e}"))])?;
        let file: RobotConfig = toml::from_str(&text).map_err(|e| {
            // toml names the key and the line; keep its message whole.
            vec![problem(
                &path.display().to_string(),
                e.to_string().trim_end(),
            )]
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Setup::check(file, dir)
    }

    /// [`Setup::load`] with the problems as one error, each on a line of its own.
    pub fn read(path: &Path) -> anyhow::Result<Setup> {
        Setup::load(path).map_err(|problems| {
            let list: Vec<String> = problems.iter().map(|p| p.to_string()).collect();
            anyhow::anyhow!("{}:\n  {}", path.display(), list.join("\n  "))
        })
    }

    /// Checks a parsed file; relative paths are taken from `dir`.
    pub fn check(file: RobotConfig, dir: &Path) -> Result<Setup, Vec<Problem>> {
        let mut p = Vec::new();
        let resolve = |f: &Path| {
            if f.is_absolute() {
                f.to_path_buf()
            } else {
                dir.join(f)
            }
        };
        // Each section is checked whatever the others found, so that every problem is named.
        let (camera, planner_camera) = check_camera(&file.camera, &resolve, &mut p);
        let grid = check_workspace(&file.workspace, planner_camera, &mut p);
        let task = check_task(&file.task, &mut p);
        let (chain, names, home, radii) = check_robot(&file.robot, &resolve, &mut p);
        check_can(&file.can, chain.as_ref(), &names, &mut p);
        check_faults(&file.faults, &mut p);
        if file.run.control_service.is_empty() {
            p.push(problem("run.control_service", "must not be empty"));
        }
        let (r, can, g) = (&file.robot, &file.can, &file.can.gripper);
        let (Some(chain), Some(grid), Some(camera), Some(planner_camera), true) =
            (chain, grid, camera, planner_camera, p.is_empty())
        else {
            return Err(p);
        };
        let node = |n: u8| NodeId::new(n).map_err(|_| vec![problem("can", "node id")]);
        let mut axes: Vec<Axis> = chain
            .joints()
            .iter()
            .zip(&can.joint)
            .map(|(j, d)| Axis {
                limit: JointLimit {
                    lower: j.lower,
                    upper: j.upper,
                    velocity: j.max_velocity,
                },
                counts_per_unit: d.counts_per_rad,
            })
            .collect();
        axes.push(Axis {
            limit: JointLimit {
                lower: 0.0,
                upper: r.max_opening,
                velocity: g.speed,
            },
            counts_per_unit: g.counts_per_m,
        });
        let mut drives: Vec<DriveConfig> = can
            .joint
            .iter()
            .zip(&axes)
            .map(|(j, a)| {
                let (lo, hi) = a.count_limits();
                Ok(DriveConfig {
                    node: node(j.node)?,
                    following_error: (can.following_error_rad * j.counts_per_rad).max(1.0) as u32,
                    grip_lead: 0,
                    following_error_time_ms: can.following_error_time_ms,
                    position_limits: [lo, hi],
                    quick_stop_deceleration: (can.quick_stop_deceleration_rad_s2 * j.counts_per_rad)
                        .round() as u32,
                })
            })
            .collect::<Result<_, Vec<Problem>>>()?;
        let (lo, hi) = axes[axes.len() - 1].count_limits();
        drives.push(DriveConfig {
            node: node(g.node)?,
            following_error: (g.following_error_m * g.counts_per_m).max(1.0) as u32,
            grip_lead: (grip_lead(can) * g.counts_per_m).ceil().max(1.0) as u32,
            following_error_time_ms: can.following_error_time_ms,
            position_limits: [lo, hi],
            quick_stop_deceleration: (g.quick_stop_deceleration_m_s2 * g.counts_per_m).round()
                as u32,
        });
        let mut arm = ArmSetup::new(chain, home, grid.aabb().min.z);
        arm.grasp.max_opening = r.max_opening;
        // One capsule per link and the gripper body: the URDF's, in place of the default.
        let n = radii.len().min(arm.shape.radii.len());
        arm.shape.radii = [0.0; MAX_JOINTS + 1];
        arm.shape.radii[..n].copy_from_slice(&radii[..n]);
        let master = MasterConfig {
            cycle_us: (can.cycle_ms * 1000.0).round() as u32,
            heartbeat_ms: can.heartbeat_ms,
            heartbeat_timeout_us: can.heartbeat_timeout_ms * 1000,
            sdo_timeout_us: 200_000,
            target_lag: can.target_lag_cycles,
            node: can.master_node,
            master_heartbeat_ms: can.master_heartbeat_ms,
            master_timeout_ms: can.master_timeout_ms,
            quick_stop: QuickStopOption::new(can.quick_stop_option)
                .unwrap_or(QuickStopOption::DEFAULT),
            abort_connection: can.abort_connection_option,
            comm_error: can.comm_error_behaviour,
        };
        Ok(Setup {
            checkpoint: resolve(&file.run.checkpoint),
            camera,
            planner_camera,
            grid,
            task,
            arm,
            axes,
            master,
            drives,
            file,
        })
    }
}

/// `[faults]`: each automatic resume a bounded number of tries with a growing wait.
fn check_faults(f: &FaultsSection, p: &mut Vec<Problem>) {
    for (name, r) in f.auto_resume.entries() {
        let Some(r) = r else { continue };
        let field = |k: &str| format!("faults.auto_resume.{name}.{k}");
        if !(1..=100).contains(&r.retries) {
            p.push(problem(&field("retries"), "must be 1 to 100"));
        }
        if !(10..=600_000).contains(&r.after_ms) {
            p.push(problem(&field("after_ms"), "must be 10 ms to 10 min"));
        }
        if !(r.backoff.is_finite() && (1.0..=10.0).contains(&r.backoff)) {
            p.push(problem(&field("backoff"), "must be 1 to 10"));
        }
    }
}

/// `[camera]`: the depth camera and the planner's decimated one.
fn check_camera(
    cam: &CameraSection,
    resolve: &impl Fn(&Path) -> PathBuf,
    p: &mut Vec<Problem>,
) -> (Option<Camera>, Option<Camera>) {
    if cam.service.is_empty() {
        p.push(problem("camera.service", "must not be empty"));
    }
    let cam_pose = pose_of("camera.pose", &cam.pose, p);
    let intrinsics = match crate::formats::camera_info::read(&resolve(&cam.camera_info)) {
        Ok(k) => Some(k),
        Err(e) => {
            p.push(problem("camera.camera_info", &format!("{e:#}")));
            None
        }
    };
    if cam.max_age_ms == 0 {
        p.push(problem("camera.max_age_ms", "must be > 0"));
    }
    let camera = intrinsics.and_then(|k| match Camera::new(k, cam_pose) {
        Ok(c) => Some(c),
        Err(e) => {
            p.push(problem("camera.camera_info", &format!("{e}")));
            None
        }
    });
    let planner_camera = camera.and_then(|c| {
        let d = cam.planner_decimation;
        let k: Intrinsics = c.intrinsics.decimated(d.max(1));
        let rays = k.width as usize * k.height as usize;
        if d == 0 || rays > gpmp_core::capacity::RAYS {
            p.push(problem(
                "camera.planner_decimation",
                &format!(
                    "{d} leaves {rays} planner rays; at most {} fit (decimate more)",
                    gpmp_core::capacity::RAYS
                ),
            ));
            None
        } else {
            Some(Camera {
                intrinsics: k,
                pose: c.pose,
            })
        }
    });
    (camera, planner_camera)
}

/// `[workspace]`: the grid, within the belief's capacity and seen whole by the camera.
fn check_workspace(
    ws: &WorkspaceSection,
    planner_camera: Option<Camera>,
    p: &mut Vec<Problem>,
) -> Option<GridSpec> {
    let grid = if ws.origin.iter().chain(&ws.size).any(|x| !x.is_finite()) {
        p.push(problem("workspace", "origin and size must be finite"));
        None
    } else if ws.size.iter().any(|&s| s <= 0.0) {
        p.push(problem("workspace.size", "every extent must be > 0"));
        None
    } else if !(ws.voxel.is_finite() && ws.voxel > 0.0) {
        p.push(problem("workspace.voxel", "must be a positive length"));
        None
    } else {
        match GridSpec::covering(
            Point3::new(ws.origin[0], ws.origin[1], ws.origin[2]),
            Vec3::new(ws.size[0], ws.size[1], ws.size[2]),
            ws.voxel,
        ) {
            Ok(g) if g.cells() > CELLS => {
                p.push(problem(
                    "workspace.voxel",
                    &format!(
                        "{} voxels, more than the belief's {CELLS}: use larger voxels or a smaller space",
                        g.cells()
                    ),
                ));
                None
            }
            Ok(g) => Some(g),
            Err(e) => {
                p.push(problem("workspace", &format!("{e}")));
                None
            }
        }
    };
    if let (Some(g), Some(c)) = (grid, planner_camera) {
        let mut b = gpmp_core::belief::Belief::<CELLS>::unseen(g).ok();
        if let Some(b) = b.as_mut() {
            b.observe(&c, &gpmp_core::geometry::object::ObjectSet::new());
            if b.occluded_count() > 0 {
                p.push(problem(
                    "camera.pose",
                    &format!(
                        "{} voxels of the empty workspace are never crossed by a camera ray: the camera does not see all of it",
                        b.occluded_count()
                    ),
                ));
            }
        }
    }
    grid
}

/// `[task]`: the singulation task, its distance widened by the fit margin.
fn check_task(t: &TaskSection, p: &mut Vec<Problem>) -> Singulation {
    if t.kind != "singulation" {
        p.push(problem(
            "task.kind",
            &format!("'{}' is not a task this adapter runs (singulation)", t.kind),
        ));
    }
    if !(t.separation.is_finite() && t.separation > 0.0) {
        p.push(problem(
            "task.separation",
            "must be a positive distance (m)",
        ));
    }
    if !(t.fit_margin.is_finite() && t.fit_margin >= 0.0) {
        p.push(problem("task.fit_margin", "must be a distance ≥ 0 (m)"));
    }
    if !(t.beta.is_finite() && t.beta >= 0.0) {
        p.push(problem("task.beta", "must be finite and ≥ 0"));
    }
    if t.max_actions == 0 {
        p.push(problem("task.max_actions", "must be > 0"));
    }
    Singulation {
        e_s: t.separation + t.fit_margin.max(0.0),
        beta: t.beta,
        v_max_unknown: t.max_unknown,
    }
}

/// The arm as the URDF gives it: its chain, its actuated joints' names, home (checked against
/// the chain's limits) and the capsule radii of its collision model.
type RobotChecked = (Option<Chain>, Vec<String>, [f32; MAX_JOINTS], Vec<f32>);

/// `[robot]`: the arm's chain from the URDF, its joint names, home within its limits, and its
/// collision capsules from the URDF's `<collision>` geometry.
fn check_robot(
    r: &RobotSection,
    resolve: &impl Fn(&Path) -> PathBuf,
    p: &mut Vec<Problem>,
) -> RobotChecked {
    let base_pose = pose_of("robot.base_pose", &r.base_pose, p);
    let (chain, names) = match crate::formats::urdf::read(
        &resolve(&r.urdf),
        r.base_link.as_deref(),
        &r.tool_link,
        base_pose,
    ) {
        Ok((c, n)) => (Some(c), n),
        Err(e) => {
            p.push(problem("robot.urdf", &format!("{e:#}")));
            (None, Vec::new())
        }
    };
    let radii = match &chain {
        Some(_) => crate::formats::urdf::read_capsule_radii(
            &resolve(&r.urdf),
            r.base_link.as_deref(),
            &r.tool_link,
        )
        .unwrap_or_else(|e| {
            p.push(problem("robot.urdf", &format!("collision model: {e:#}")));
            Vec::new()
        }),
        None => Vec::new(),
    };
    if !(r.max_opening.is_finite() && r.max_opening > 0.0) {
        p.push(problem("robot.max_opening", "must be a positive width (m)"));
    }
    let mut home = [0.0; MAX_JOINTS];
    if let Some(c) = &chain {
        if r.home.len() != c.dof() {
            p.push(problem(
                "robot.home",
                &format!("{} values for a chain of {} joints", r.home.len(), c.dof()),
            ));
        } else {
            for (i, (q, j)) in r.home.iter().zip(c.joints()).enumerate() {
                if !(q.is_finite() && *q >= j.lower && *q <= j.upper) {
                    p.push(problem(
                        &format!("robot.home[{i}]"),
                        &format!(
                            "{q} is outside the joint's limits [{}, {}]",
                            j.lower, j.upper
                        ),
                    ));
                }
                home[i] = *q;
            }
        }
    }
    (chain, names, home, radii)
}

/// `[can]`: the bus, the cycle and its load, and one drive per joint of `chain` (named as
/// the URDF names them) and the gripper, each a distinct node id.
fn check_can(can: &CanSection, chain: Option<&Chain>, names: &[String], p: &mut Vec<Problem>) {
    if can.interface.is_empty() || can.interface.len() > 15 {
        p.push(problem(
            "can.interface",
            "must name a network interface (1–15 characters)",
        ));
    }
    if !(can.cycle_ms.is_finite() && can.cycle_ms >= 0.5 && can.cycle_ms <= 100.0) {
        p.push(problem("can.cycle_ms", "must be between 0.5 and 100 ms"));
    } else if interpolation_period((can.cycle_ms * 1000.0).round() as u32).is_none() {
        p.push(problem(
            "can.cycle_ms",
            "must be a whole number (1 to 255) of ms, 0.1 ms, 0.01 ms or µs: the drives' interpolation period (0x60C2) is one",
        ));
    }
    if can.heartbeat_ms == 0 {
        p.push(problem("can.heartbeat_ms", "must be > 0"));
    }
    if !(1..=gpmp_core::canopen::master::MAX_TARGET_LAG).contains(&(can.target_lag_cycles as usize))
    {
        p.push(problem(
            "can.target_lag_cycles",
            &format!(
                "must be 1 to {}",
                gpmp_core::canopen::master::MAX_TARGET_LAG
            ),
        ));
    }
    if (can.heartbeat_timeout_ms as f32) < 2.0 * can.heartbeat_ms as f32 {
        p.push(problem(
            "can.heartbeat_timeout_ms",
            &format!(
                "must be at least twice the heartbeat ({} ms), or one late heartbeat faults the bus",
                can.heartbeat_ms
            ),
        ));
    }
    if !(0..=99).contains(&can.realtime_priority) {
        p.push(problem(
            "can.realtime_priority",
            "must be 0 (normal scheduling) or a SCHED_FIFO priority 1–99",
        ));
    }
    if !(can.following_error_rad.is_finite() && can.following_error_rad > 0.0) {
        p.push(problem("can.following_error_rad", "must be > 0"));
    }
    if let Some(c) = &chain {
        if can.joint.len() != c.dof() {
            p.push(problem(
                "can.joint",
                &format!(
                    "{} drives for the URDF chain's {} joints ({})",
                    can.joint.len(),
                    c.dof(),
                    names.join(", ")
                ),
            ));
        }
    }
    let mut nodes: Vec<(String, u8)> = Vec::new();
    let mut node_ok = |field: String, n: u8, p: &mut Vec<Problem>| {
        if NodeId::new(n).is_err() {
            p.push(problem(&field, &format!("{n} is not a node id (1–127)")));
        } else if let Some((other, _)) = nodes.iter().find(|(_, m)| *m == n) {
            p.push(problem(&field, &format!("node {n} is already {other}'s")));
        } else {
            nodes.push((field, n));
        }
    };
    for (i, j) in can.joint.iter().enumerate() {
        node_ok(format!("can.joint[{i}].node"), j.node, p);
        if !(j.counts_per_rad.is_finite() && j.counts_per_rad > 0.0) {
            p.push(problem(
                &format!("can.joint[{i}].counts_per_rad"),
                "must be > 0",
            ));
        }
        if let Some(want) = names.get(i) {
            if &j.name != want {
                p.push(problem(
                    &format!("can.joint[{i}].name"),
                    &format!("'{}' is not the URDF chain's joint {i} ('{want}')", j.name),
                ));
            }
        }
    }
    let g = &can.gripper;
    node_ok("can.gripper.node".into(), g.node, p);
    node_ok("can.master_node".into(), can.master_node, p);
    if can.master_heartbeat_ms == 0 {
        p.push(problem("can.master_heartbeat_ms", "must be > 0"));
    }
    if (can.master_timeout_ms as f32) < 2.0 * can.master_heartbeat_ms as f32 {
        p.push(problem(
            "can.master_timeout_ms",
            &format!(
                "must be at least twice the adapter's heartbeat ({} ms), or one late heartbeat stops the drives",
                can.master_heartbeat_ms
            ),
        ));
    }
    if QuickStopOption::new(can.quick_stop_option).is_none() {
        p.push(problem(
            "can.quick_stop_option",
            "must be a CiA 402 quick-stop option code, 0 to 8",
        ));
    }
    if !(0..=3).contains(&can.abort_connection_option) {
        p.push(problem(
            "can.abort_connection_option",
            "must be 0 (nothing), 1 (fault), 2 (disable voltage) or 3 (quick stop)",
        ));
    }
    if can.comm_error_behaviour > 2 {
        p.push(problem(
            "can.comm_error_behaviour",
            "must be 0 (pre-operational), 1 (no change) or 2 (stopped)",
        ));
    }
    let decel_ok = |x: f32| x.is_finite() && x > 0.0;
    if !decel_ok(can.quick_stop_deceleration_rad_s2) {
        p.push(problem("can.quick_stop_deceleration_rad_s2", "must be > 0"));
    }
    if !decel_ok(g.quick_stop_deceleration_m_s2) {
        p.push(problem(
            "can.gripper.quick_stop_deceleration_m_s2",
            "must be > 0",
        ));
    }
    if !(g.counts_per_m.is_finite() && g.counts_per_m > 0.0) {
        p.push(problem("can.gripper.counts_per_m", "must be > 0"));
    }
    if !(g.speed.is_finite() && g.speed > 0.0) {
        p.push(problem("can.gripper.speed", "must be > 0"));
    }
    if !(g.squeeze.is_finite() && g.squeeze > 0.0) {
        p.push(problem("can.gripper.squeeze", "must be > 0"));
    }
    if g.following_error_m.is_finite()
        && g.following_error_m > g.squeeze
        && grip_lead(can) >= g.following_error_m
    {
        p.push(problem(
            "can.gripper.following_error_m",
            &format!(
                "must be more than the grip lead, {:.4} m: the squeeze or, if more, how far the jaws move in can.target_lag_cycles cycles at can.gripper.speed",
                grip_lead(can)
            ),
        ));
    }
    if !(g.following_error_m.is_finite() && g.following_error_m > g.squeeze) {
        p.push(problem(
            "can.gripper.following_error_m",
            "must be more than can.gripper.squeeze (the jaws stop on the object that far short of their target)",
        ));
    }
    let drives_n = can.joint.len() + 1;
    if drives_n > MAX_DRIVES {
        p.push(problem(
            "can.joint",
            &format!("{drives_n} drives with the gripper; at most {MAX_DRIVES}"),
        ));
    }
    // Bus load of one cycle: an RPDO and a TPDO per drive, SYNC; heartbeats.
    if can.cycle_ms > 0.0 && can.heartbeat_ms > 0 && can.bitrate > 0 {
        let per_cycle = drives_n as f32 * 2.0 * frame_bits(6) as f32 + frame_bits(0) as f32;
        let heartbeats = drives_n as f32 * frame_bits(1) as f32 / can.heartbeat_ms as f32;
        let load = (per_cycle / can.cycle_ms + heartbeats) * 1000.0 / can.bitrate as f32;
        if load > 0.7 {
            p.push(problem(
                "can.cycle_ms",
                &format!(
                    "the cycle's frames take {:.0} % of a {} bit/s bus (at most 70 %): lengthen the cycle or raise the bitrate",
                    load * 100.0,
                    can.bitrate
                ),
            ));
        }
    } else if can.bitrate == 0 {
        p.push(problem("can.bitrate", "must be > 0"));
    }
}
