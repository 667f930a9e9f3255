//! The HIL scenarios on a real CAN bus (vcan) and real iceoryx2 shared memory: the real adapter
//! binary (`gpmp run`) against `gpmp-hil drives` (simulated CiA 402 drives and the world) and
//! `gpmp-hil camera`, with `candump -L` recording the bus — all run by `gpmp-hil cell`,
//! natively where the kernel has vcan, else inside `hil/vm/gpmp-vm` (qemu, TCG). The release
//! binaries are built first; the scenarios run one at a time (each VM takes both cores).
//!
//! Each scenario reads what `gpmp-hil cell` left in `target/hil/test-<name>`: the summary
//! (the bus decoded from the candump log and checked, the true world at the end), the
//! adapter's log and the timing report.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, MutexGuard, OnceLock};

use serde_json::Value;

fn repo() -> PathBuf {
    let r = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    r.canonicalize().unwrap_or(r)
}

/// One scenario at a time — across threads and across test processes (a file lock): a VM run
/// uses both cores, and the scenarios' timing must not suffer from each other.
struct Serial {
    _thread: MutexGuard<'static, ()>,
    _file: std::fs::File,
}

fn serial() -> Serial {
    static LOCK: Mutex<()> = Mutex::new(());
    let thread = LOCK.lock().unwrap_or_else(|p| p.into_inner());
    let dir = repo().join("target/hil");
    std::fs::create_dir_all(&dir).unwrap();
    let file = std::fs::File::create(dir.join(".scenario.lock")).unwrap();
    file.lock().expect("locking target/hil/.scenario.lock");
    Serial {
        _thread: thread,
        _file: file,
    }
}

fn build_once() {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| {
        let st = Command::new(env!("CARGO"))
            .args([
                "build",
                "--release",
                "-p",
                "gpmp-adapter",
                "-p",
                "gpmp-hil",
                "--bins",
            ])
            .current_dir(repo())
            .status()
            .expect("cargo build");
        assert!(st.success(), "building the release binaries failed");
    });
}

/// Whether this kernel has vcan (vcan0 exists, or can be made).
fn native_vcan() -> bool {
    let up = |args: &[&str]| {
        Command::new("ip")
            .args(args)
            .output()
            .is_ok_and(|o| o.status.success())
    };
    up(&["link", "show", "vcan0"])
        || (up(&["link", "add", "dev", "vcan0", "type", "vcan"])
            && up(&["link", "set", "up", "vcan0"]))
}

/// What a run left behind.
struct Run {
    summary: Value,
    adapter_log: String,
    timing: String,
    emulated: bool,
}

/// Runs `gpmp-hil cell` on a three-object scene with `args`, into `target/hil/test-<name>`.
fn cell(name: &str, args: &[&str]) -> Run {
    build_once();
    let out = repo().join("target/hil").join(format!("test-{name}"));
    let _ = std::fs::remove_dir_all(&out);
    let mut cell_args: Vec<String> = [
        "cell",
        "--objects",
        "3",
        "--index",
        "0",
        "--seed",
        "1",
        "--timeout",
        "400",
        "--out",
    ]
    .map(String::from)
    .to_vec();
    cell_args.push(out.display().to_string());
    cell_args.extend(args.iter().map(|s| s.to_string()));
    let gpmp_hil = repo().join("target/release/gpmp-hil");
    let emulated = !native_vcan();
    let output = if emulated {
        Command::new(repo().join("hil/vm/gpmp-vm"))
            .arg("--")
            .arg(&gpmp_hil)
            .arg(&cell_args[0])
            .arg("--emulated")
            .args(&cell_args[1..])
            .current_dir(repo())
            .output()
    } else {
        Command::new(&gpmp_hil)
            .args(&cell_args)
            .current_dir(repo())
            .output()
    }
    .expect("running gpmp-hil cell");
    let text = String::from_utf8_lossy(&output.stdout).to_string()
        + &String::from_utf8_lossy(&output.stderr);
    let read = |f: &str| {
        std::fs::read_to_string(out.join(f))
            .unwrap_or_else(|e| panic!("{name}: no {f} ({e}); the run said:\n{text}"))
    };
    let summary: Value = serde_json::from_str(&read("summary.json")).unwrap();
    Run {
        summary,
        adapter_log: read("adapter.log"),
        timing: read("timing.md"),
        emulated,
    }
}

impl Run {
    fn complete(&self) -> bool {
        self.summary["complete"].as_bool() == Some(true)
    }

    fn halts(&self) -> Vec<Value> {
        self.summary["bus"]["halts"]
            .as_array()
            .cloned()
            .unwrap_or_default()
    }

    /// The bus obeyed CiA 402 (no violations: enabled before the first target, within the
    /// limits, nothing dropped by the recorder) and held its SYNC period.
    fn assert_clean_bus(&self, name: &str) {
        self.assert_clean_bus_across_restarts(name);
        // Held: no gap a drive's supervision would take for a lost master (the run's
        // heartbeat timeout).
        let sync = &self.summary["bus"]["sync"];
        assert!(
            sync["longest_ms"].as_f64().unwrap() < self.heartbeat_timeout_ms(),
            "{name}: {sync}"
        );
    }

    /// How long the run's adapter lets a drive be silent (ms).
    fn heartbeat_timeout_ms(&self) -> f64 {
        self.summary["heartbeat_timeout_ms"].as_f64().unwrap()
    }

    /// As [`Run::assert_clean_bus`], but the SYNC may stop while one master is gone and the
    /// next starts.
    fn assert_clean_bus_across_restarts(&self, name: &str) {
        let v = self.summary["violations"].as_array().unwrap();
        assert!(v.is_empty(), "{name}: {v:?}");
        let bus = &self.summary["bus"];
        assert_eq!(bus["dropped"].as_u64(), Some(0), "{name}");
        // Every answer of the drives went out: a silence on the bus is the scenario's.
        let w = &self.summary["world"];
        assert_eq!(w["drive_send_errors"].as_u64(), Some(0), "{name}: {w}");
        let drives = bus["drives"].as_array().unwrap();
        assert_eq!(drives.len(), 7, "{name}: six joints and the gripper");
        let mut moved = 0;
        for d in drives {
            let (s, e) = (
                d["started_at"].as_f64().unwrap(),
                d["enabled_at"].as_f64().unwrap(),
            );
            assert!(s <= e, "{name}: {d}");
            // A joint the task never turns (a wrist kept level) has no motion target.
            if let Some(t) = d["first_target_at"].as_f64() {
                assert!(e < t, "{name}: {d}");
                moved += 1;
            }
            assert_eq!(d["out_of_limits"].as_u64(), Some(0), "{name}: {d}");
            assert_eq!(d["moved_unenabled"].as_u64(), Some(0), "{name}: {d}");
        }
        assert!(
            moved >= 5,
            "{name}: only {moved} drives were moved: {drives:?}"
        );
        // The period's median and jitter are figures of the timing report (timing.md), not
        // asserted: on a shared machine (and in the VM, whose vCPUs the host deschedules) they
        // measure the host as much as the cycle. Asserted is what a drive acts on: SYNCs all
        // along, and no gap as long as the heartbeat timeout (`assert_clean_bus`).
        let sync = &bus["sync"];
        assert!(sync["count"].as_u64().unwrap() > 1000, "{name}: {sync}");
    }

    /// The task completed, the bus obeyed CiA 402 ([`Run::assert_clean_bus`]) and the true
    /// objects end singulated without a contact.
    fn assert_completed_clean_and_singulated(&self, name: &str) {
        assert!(self.complete(), "{name}: {}", self.adapter_log);
        self.assert_clean_bus(name);
        self.assert_world_singulated_without_collision(name);
    }

    /// The true objects end singulated, and nothing of the arm or its load met an object.
    fn assert_world_singulated_without_collision(&self, name: &str) {
        let w = &self.summary["world"];
        assert_eq!(w["singulated"].as_bool(), Some(true), "{name}: {w}");
        assert_eq!(w["collisions"].as_u64(), Some(0), "{name}: {w}");
        assert!(w["min_gap_m"].as_f64().unwrap() >= 0.05, "{name}: {w}");
        assert!(w["grasps"].as_u64().unwrap() >= 1, "{name}: {w}");
    }
}

/// The fault-free run, shared by the scenario that checks it and the one that reads its
/// timing.
fn clean_run() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| cell("singulation", &[]))
}

/// Scenario 1: the whole singulation task over real iceoryx2 and real vcan, camera process →
/// adapter → drives process → world → camera, until task-complete.
#[test]
fn singulation_over_vcan_completes_with_the_objects_singulated_and_a_clean_bus() {
    let _one = serial();
    let r = clean_run();
    assert!(r.complete(), "{}", r.adapter_log);
    let runs = r.summary["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 1);
    assert_eq!(runs[0]["exit"].as_i64(), Some(0));
    r.assert_clean_bus("singulation");
    r.assert_world_singulated_without_collision("singulation");
    assert!(r.halts().is_empty(), "{:?}", r.halts());
    assert!(
        !r.adapter_log.contains("frame rejected"),
        "{}",
        r.adapter_log
    );
}

/// Scenario 4: the CAN cycle's period and jitter and the frame-to-target latency, written to
/// a report that says whether the figures are emulated.
#[test]
fn the_timing_report_gives_the_cycle_and_frame_to_target_figures() {
    let _one = serial();
    let r = clean_run();
    let actions = r.summary["actions"].as_u64().unwrap() as usize;
    let f2t = r.summary["frame_to_target_ms"].as_array().unwrap();
    assert_eq!(f2t.len(), actions, "one figure per action");
    assert!(
        f2t.iter().all(|v| v.as_f64().is_some_and(|x| x > 0.0)),
        "{f2t:?}"
    );
    assert!(r.timing.contains("CAN cycle") && r.timing.contains("frame in → first target"));
    assert_eq!(
        r.timing.contains("**emulated**"),
        r.emulated,
        "{}",
        r.timing
    );
    println!("{}", r.timing);
}

/// The halt with a cause starting with `cause`.
fn halt_by<'a>(halts: &'a [Value], cause: &str) -> &'a Value {
    halts
        .iter()
        .find(|h| h["cause"].as_str().is_some_and(|c| c.starts_with(cause)))
        .unwrap_or_else(|| panic!("no halt by {cause:?}: {halts:?}"))
}

/// The adapter reported the halt and kept its belief: the objects and occluded cells it held
/// when it paused are what it held when the fault had cleared.
fn assert_paused_and_kept_belief(log: &str, fault: &str) {
    let halted = log
        .lines()
        .find(|l| l.contains("drives halted mid-motion"))
        .unwrap_or_else(|| panic!("no halt reported:\n{log}"));
    assert!(halted.contains(fault), "{halted}");
    let cleared = log
        .lines()
        .find(|l| l.contains("fault cleared"))
        .unwrap_or_else(|| panic!("no recovery reported:\n{log}"));
    let field = |l: &str, k: &str| {
        l.split_whitespace()
            .find_map(|w| w.strip_prefix(k)?.strip_prefix('=').map(str::to_string))
    };
    for k in ["objects", "occluded"] {
        assert_eq!(
            field(halted, k),
            field(cleared, k),
            "{k}: {halted} / {cleared}"
        );
        assert!(field(halted, k).is_some(), "{halted}");
    }
    assert_eq!(
        log.matches("first view").count(),
        1,
        "the belief was built again:\n{log}"
    );
}

impl Run {
    /// Counter `key` of the adapter's end-of-run line (the CAN cycle's counters).
    fn end_counter(&self, key: &str) -> u64 {
        let end = self
            .adapter_log
            .lines()
            .rfind(|l| l.contains("CAN cycle at the end of the run"))
            .unwrap_or_else(|| panic!("no end-of-run counters: {}", self.adapter_log));
        end.split_whitespace()
            .find_map(|w| w.strip_prefix(key)?.strip_prefix('=')?.parse().ok())
            .unwrap_or_else(|| panic!("no {key} in {end}"))
    }

    /// What the harness's operator asked (`gpmp ctl resume`), as (outcome, text).
    fn operator(&self) -> Vec<(String, String)> {
        self.summary["operator"]
            .as_array()
            .cloned()
            .unwrap_or_default()
            .iter()
            .map(|a| {
                (
                    a["outcome"].as_str().unwrap_or_default().to_string(),
                    a["text"].as_str().unwrap_or_default().to_string(),
                )
            })
            .collect()
    }
}

/// Scenario 2, EMCY: a drive raises EMCY mid-trajectory; every drive is in quick stop within
/// one cycle of it, the adapter reports it, keeps its belief, holds until the operator's
/// `gpmp ctl resume` (the fault reset on its edge), and then finishes.
#[test]
fn an_emcy_mid_motion_quick_stops_every_drive_within_a_cycle_and_holds_until_the_operator_resumes()
{
    let _one = serial();
    let r = cell("emcy", &["--drive-fault", "emcy:2@2"]);
    let halts = r.halts();
    let h = halt_by(&halts, "EMCY node 3");
    assert!(h["cycles_after"].as_u64().unwrap() <= 1, "{h}");
    assert_paused_and_kept_belief(&r.adapter_log, "emergency 0x8612");
    assert!(
        r.adapter_log.contains("until the operator decides"),
        "{}",
        r.adapter_log
    );
    // The operator's status named nothing halted; the task went on only after its resume,
    // which was answered done.
    let ops = r.operator();
    assert!(
        ops.iter()
            .any(|(o, t)| o == "done" && t.contains("no fault")),
        "{ops:?}"
    );
    assert_eq!(ops.last().map(|o| o.0.as_str()), Some("done"), "{ops:?}");
    let asked = r.adapter_log.find("command=resume outcome=Done").unwrap();
    let cleared = r.adapter_log.find("fault cleared").unwrap();
    assert!(asked < cleared, "{}", r.adapter_log);
    r.assert_completed_clean_and_singulated("emcy");
}

/// Scenario 2, following error: a joint is blocked mid-trajectory for 1.5 s; the drive reports
/// its following error (statusword bit 13, past the 0x6065 window for the 0x6066 time) and
/// every drive is in quick stop within one cycle of that report; the adapter names it, holds
/// until the operator's resume and then finishes.
#[test]
fn a_joint_blocked_mid_motion_reports_a_following_error_and_every_drive_stops_within_a_cycle() {
    let _one = serial();
    let r = cell("stuck", &["--drive-fault", "stuck:0@2+1.5"]);
    let halts = r.halts();
    let h = halt_by(&halts, "following error node 1");
    assert!(h["cycles_after"].as_u64().unwrap() <= 1, "{h}");
    assert_paused_and_kept_belief(&r.adapter_log, "following error");
    let ops = r.operator();
    assert_eq!(ops.last().map(|o| o.0.as_str()), Some("done"), "{ops:?}");
    r.assert_completed_clean_and_singulated("stuck");
}

/// Scenario 2, silence: a drive stops talking mid-trajectory for 12 s; the adapter halts every
/// drive once the heartbeat timeout (100 ms; 300 ms emulated) has passed; the operator's
/// resume, asked a second after the halt, is refused while the drive is silent and done once
/// it talks again. (In the VM a `gpmp ctl` takes 1–5 s from its start to its answer: the
/// silence outlasts that, so that the first resume meets it.)
#[test]
fn a_drive_gone_silent_mid_motion_halts_all_drives_and_a_resume_waits_for_it() {
    let _one = serial();
    let r = cell("silent", &["--drive-fault", "silent:4@2+12"]);
    let ops = r.operator();
    assert!(
        ops.iter()
            .any(|(o, t)| o == "refused" && t.contains("node 5: heartbeat lost")),
        "{ops:?}"
    );
    assert_eq!(ops.last().map(|o| o.0.as_str()), Some("done"), "{ops:?}");
    let halts = r.halts();
    let h = halt_by(&halts, "node 5 silent");
    let after = h["after_ms"].as_f64().unwrap();
    // The heartbeat timeout plus the cycle that reacts. Emulated, the cycle may also wake
    // one stop of the machine late (up to a 100 ms CFS period, see `cell`'s heartbeat timeout).
    let slack = if r.emulated { 120.0 } else { 10.0 };
    assert!(after <= r.heartbeat_timeout_ms() + 4.0 + slack, "{h}");
    assert!(after > r.heartbeat_timeout_ms(), "{h}");
    assert_paused_and_kept_belief(&r.adapter_log, "heartbeat");
    r.assert_completed_clean_and_singulated("silent");
}

/// Scenario 2, garbage: a burst of 500 frames of no drive's profile is counted and acted on
/// never — no halt, the task completes.
#[test]
fn a_burst_of_garbage_frames_is_counted_and_ignored() {
    let _one = serial();
    let r = cell("garbage", &["--drive-fault", "garbage@2:500"]);
    assert!(r.halts().is_empty(), "{:?}", r.halts());
    assert_eq!(r.summary["world"]["garbage_sent"].as_u64(), Some(500));
    // Every garbage frame is in a counter, on the recorded bus and in the adapter: an id of
    // no profile or a frame that does not parse (unknown, malformed), or a well-formed frame
    // of a node not on the bus (another node's, ignored).
    let bus = &r.summary["bus"];
    let on_bus = bus["unknown"].as_u64().unwrap() + bus["other_nodes"].as_u64().unwrap();
    assert_eq!(on_bus, 500, "{bus}");
    let count = |k: &str| r.end_counter(k);
    let counted = count("can_unknown") + count("can_malformed") + count("can_ignored");
    assert!(counted >= 500, "{}", r.adapter_log);
    let counted = r
        .adapter_log
        .lines()
        .filter(|l| l.contains(" action "))
        .any(|l| !l.contains("CAN 0 unknown 0 malformed"));
    assert!(
        counted,
        "the adapter counted no garbage:\n{}",
        r.adapter_log
    );
    r.assert_completed_clean_and_singulated("garbage");
}

/// Scenario 2, camera: the driver stalls for 8 s, drops every fifth frame and corrupts every
/// second; the adapter rejects the bad frames (naming why), waits out the stall, never halts
/// the drives, and completes.
#[test]
fn a_camera_that_stalls_drops_and_corrupts_frames_is_waited_out() {
    let _one = serial();
    let r = cell(
        "camera",
        &[
            "--camera-fault",
            "stall@4+8",
            "--camera-fault",
            "drop@0:5",
            "--camera-fault",
            "corrupt@0:2",
        ],
    );
    assert!(r.halts().is_empty(), "{:?}", r.halts());
    // Every rejection names one of the three corruptions (a wrong intrinsic, a repeated id, a
    // stale stamp); dropped frames leave gaps in the ids, which are no reason to reject.
    let rejected: Vec<&str> = r
        .adapter_log
        .lines()
        .filter(|l| l.contains("frame rejected"))
        .collect();
    assert!(!rejected.is_empty(), "{}", r.adapter_log);
    for l in &rejected {
        assert!(
            l.contains("not the configured camera")
                || l.contains("is not after the last frame's")
                || l.contains("ms old"),
            "a rejection for another reason: {l}"
        );
    }
    r.assert_completed_clean_and_singulated("camera");
}

/// Scenario 3: the adapter SIGKILLed 4 s into its first pick-and-place: every drive stops by
/// itself within its consumer heartbeat time of the adapter's last heartbeat (measured on the
/// candump log); the adapter started again resumes from its checkpoint (back to home along
/// the interrupted path) and completes the task.
#[test]
fn the_adapter_killed_mid_task_resumes_from_its_checkpoint_and_completes() {
    let _one = serial();
    let r = cell("restart", &["--kill-after", "4"]);
    let runs = r.summary["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2, "{runs:?}");
    assert_eq!(runs[0]["killed"].as_bool(), Some(true));
    // Killed, the adapter sent nothing more: each drive noticed its heartbeat gone within its
    // consumer time (0x1016) and one of its own cycles, reported it (EMCY 0x8130) and
    // quick-stopped by itself (the new adapter found them disabled and enabled them again:
    // no controlword CiA 402 refuses, checked with the bus). Emulated, a drive may see the
    // loss one stop of the machine late (see `cell`'s heartbeat timeout).
    let losses = r.summary["bus"]["master_losses"].as_array().unwrap();
    let timeout = r.summary["master_timeout_ms"].as_f64().unwrap();
    let slack = if r.emulated { 120.0 } else { 10.0 };
    let mut nodes: Vec<u64> = Vec::new();
    for l in losses.iter().take(7) {
        let after = l["after_ms"].as_f64().unwrap();
        assert!(after > timeout && after <= timeout + 4.0 + slack, "{l}");
        nodes.push(l["node"].as_u64().unwrap());
    }
    nodes.sort_unstable();
    assert_eq!(nodes, [1, 2, 3, 4, 5, 6, 7], "{losses:?}");
    assert!(
        r.adapter_log.contains("resumed from the checkpoint"),
        "{}",
        r.adapter_log
    );
    // Killed mid-motion, the arm stood on its path: the new adapter takes it home along it
    // before it updates its belief from a new look.
    let home = r
        .adapter_log
        .find("back to home along it")
        .unwrap_or_else(|| panic!("no way home: {}", r.adapter_log));
    let resumed = r.adapter_log.find("resumed from the checkpoint").unwrap();
    assert!(home < resumed, "{}", r.adapter_log);
    assert!(r.complete(), "{}", r.adapter_log);
    r.assert_world_singulated_without_collision("restart");
    r.assert_clean_bus_across_restarts("restart");
}

/// Scenario 5, drives powered after the computer: the drives' process starts 2 s after the
/// adapter's CAN cycle. The setup they do not answer is sent again with a growing wait and
/// named in the log; their boot-up sets them up, and the task completes as in scenario 1.
#[test]
fn drives_powered_after_the_adapter_are_set_up_when_they_boot_and_the_task_completes() {
    let _one = serial();
    let r = cell("late-drives", &["--drives-after", "2"]);
    assert!(
        r.adapter_log.contains("not answered, attempt 2"),
        "{}",
        r.adapter_log
    );
    assert!(
        r.adapter_log.contains("boot-up, set up again"),
        "{}",
        r.adapter_log
    );
    assert!(r.halts().is_empty(), "{:?}", r.halts());
    r.assert_completed_clean_and_singulated("late-drives");
}

/// Scenario 2, power cycle: the elbow's drive loses power for 1 s mid-motion
/// and boots again. Every drive halts; the rebooted one is set up again and the task
/// resumes and completes.
#[test]
fn a_drive_power_cycled_mid_motion_is_set_up_again_and_the_task_completes() {
    let _one = serial();
    let r = cell("power-cycle", &["--drive-fault", "power:2@2+1"]);
    assert!(
        r.adapter_log.contains("node 3: boot-up, set up again"),
        "{}",
        r.adapter_log
    );
    assert!(!r.halts().is_empty(), "the drives were halted");
    r.assert_completed_clean_and_singulated("power-cycle");
}

/// Scenario 2, the adapter's cable off (what the drives see of a master gone bus-off): the
/// adapter's own interface, joined to the bus by the kernel's CAN gateway, is taken down 2 s
/// into its first motion for 6 s, every other process staying on the bus. Each drive notices
/// the adapter's heartbeat gone within its consumer time (0x1016) and one of its cycles,
/// reports it (EMCY 0x8130, on the drives' side of the recorded bus) and stops by itself; the
/// adapter halts on the silence and counts the sends its interface refused, the operator's
/// resume is refused while the drives are not heard, and once the link is back the drives are
/// set up again and the task completes.
#[test]
fn the_adapters_link_cut_mid_motion_stops_every_drive_by_itself_and_the_task_completes_once_mended()
{
    let _one = serial();
    let r = cell("cut-link", &["--cut-link", "2+6"]);
    let cut = &r.summary["link_cut"];
    let cut_at = cut["cut_at"]
        .as_f64()
        .unwrap_or_else(|| panic!("never cut: {cut}"));
    let mended_at = cut["mended_at"]
        .as_f64()
        .unwrap_or_else(|| panic!("never mended: {cut}"));
    assert!(mended_at > cut_at + 5.0, "{cut}");
    let timeout = r.summary["master_timeout_ms"].as_f64().unwrap();
    let slack = if r.emulated { 120.0 } else { 10.0 };
    let losses = r.summary["bus"]["master_losses"].as_array().unwrap();
    let mut nodes: Vec<u64> = Vec::new();
    for l in losses {
        let at = l["at"].as_f64().unwrap();
        if at < cut_at || at > mended_at {
            continue;
        }
        let after = l["after_ms"].as_f64().unwrap();
        assert!(after > timeout && after <= timeout + 4.0 + slack, "{l}");
        nodes.push(l["node"].as_u64().unwrap());
    }
    nodes.sort_unstable();
    assert_eq!(nodes, [1, 2, 3, 4, 5, 6, 7], "{losses:?}");
    let ops = r.operator();
    assert!(
        ops.iter()
            .any(|(o, t)| o == "refused" && t.contains("heartbeat lost")),
        "{ops:?}"
    );
    assert_eq!(ops.last().map(|o| o.0.as_str()), Some("done"), "{ops:?}");
    // The adapter halted on the silence, and counted the sends its interface refused.
    assert!(
        r.adapter_log
            .contains("drives halted mid-motion: task paused fault=node"),
        "{}",
        r.adapter_log
    );
    assert!(
        r.adapter_log.contains("heartbeat lost"),
        "{}",
        r.adapter_log
    );
    assert!(r.end_counter("can_io_errors") > 0, "{}", r.adapter_log);
    assert!(r.complete(), "{}", r.adapter_log);
    r.assert_world_singulated_without_collision("cut-link");
    // The recorded bus is the drives' side: the adapter's frames stop there for the cut.
    r.assert_clean_bus_across_restarts("cut-link");
}

/// The setup value `setup_writes` gives as the drive's object holds it: the bits of an
/// INTEGER8/16/32 sign-extended (as python-canopen decodes them).
fn as_stored(index: u16, sub: u8, value: u32, size: u8) -> i64 {
    let signed = matches!(
        (index, sub),
        (0x6060, 0) | (0x60C2, 2) | (0x6007, 0) | (0x605A, 0) | (0x607D, _)
    );
    match (signed, size) {
        (true, 1) => value as u8 as i8 as i64,
        (true, 2) => value as u16 as i16 as i64,
        (true, _) => value as i32 as i64,
        (false, _) => value as i64,
    }
}

/// Scenario 6, an independent stack: the master against drives built on python-canopen (its
/// SDO server and NMT slave on gpmp's EDS, the CiA 402 state machine and the consumer
/// heartbeat written in the script from the standards). Every setup object is taken and
/// stored as written, no controlword is refused, every axis moves and the run ends with every
/// drive disabled; a master that then stops as a killed one would is noticed by every drive
/// within its consumer time, and each goes pre-operational. Needs Python with canopen and
/// python-can (hil/python/requirements.txt; `GPMP_PYTHON`, else python3); CI installs them and
/// sets `GPMP_REQUIRE_PYTHON=1`, so there a missing package fails the test.
#[test]
fn the_master_sets_up_enables_and_ends_drives_built_on_python_canopen() {
    let python = std::env::var("GPMP_PYTHON").unwrap_or_else(|_| "python3".into());
    let has = Command::new(&python)
        .args(["-c", "import canopen, can"])
        .status()
        .is_ok_and(|s| s.success());
    if !has {
        assert!(
            std::env::var("GPMP_REQUIRE_PYTHON").is_err(),
            "{python} has no canopen: pip install -r hil/python/requirements.txt"
        );
        eprintln!("skipped: {python} has no canopen (pip install -r hil/python/requirements.txt)");
        return;
    }
    let _one = serial();
    build_once();
    let out = repo().join("target/hil/test-canopen-peer");
    let _ = std::fs::remove_dir_all(&out);
    let script = repo().join("hil/python/check-master.sh");
    let emulated = !native_vcan();
    let mut cmd = if emulated {
        let mut c = Command::new(repo().join("hil/vm/gpmp-vm"));
        c.arg("--").arg("bash").arg(&script);
        c
    } else {
        let mut c = Command::new("bash");
        c.arg(&script);
        c
    };
    cmd.arg(&out);
    if emulated {
        cmd.arg("--emulated");
    }
    let output = cmd
        .env("GPMP_PYTHON", &python)
        .current_dir(repo())
        .output()
        .expect("running check-master.sh");
    let said = String::from_utf8_lossy(&output.stdout).to_string()
        + &String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{said}");
    let read = |f: &str| -> Value {
        let text =
            std::fs::read_to_string(out.join(f)).unwrap_or_else(|e| panic!("no {f} ({e}): {said}"));
        serde_json::from_str(&text).unwrap()
    };
    let (first, abandoned, drives) = (
        read("first.json"),
        read("abandoned.json"),
        read("drives.json"),
    );
    // How late the drives acted on SYNCs: a Python stack under emulation that falls behind
    // reports stale positions, and the master halts on a following error.
    let late = &drives["sync_late_ms"];
    for c in [&first, &abandoned] {
        assert_eq!(
            c["ready"].as_bool(),
            Some(true),
            "{c}; SYNCs acted on late: {late}"
        );
        assert!(c["halted_by"].is_null(), "{c}; SYNCs acted on late: {late}");
        assert_eq!(c["streamed"], c["samples"], "{c}");
        assert_eq!(c["malformed"].as_u64(), Some(0), "{c}");
    }
    assert_eq!(first["off"].as_bool(), Some(true), "{first}");
    let setup =
        gpmp_adapter::formats::config::Setup::read(&repo().join("adapter/robot.toml")).unwrap();
    let timeout = first["master_timeout_ms"].as_f64().unwrap();
    // The script polls every 2 ms natively, 10 ms emulated. Emulated, the interpreter's own
    // loop is what is slow (it woke 144 ms late once, on top of the 300 ms): this checks that
    // each drive was told to watch the master and noticed it gone; the timing of the drives'
    // reaction is scenario 3's, on the rig's own drives.
    let slack = if emulated { 500.0 } else { 20.0 };
    let drives = drives["drives"].as_array().unwrap();
    assert_eq!(drives.len(), setup.drives.len());
    for (d, cfg) in drives.iter().zip(&setup.drives) {
        assert_eq!(d["node"].as_u64(), Some(cfg.node.get() as u64));
        assert_eq!(d["refused"].as_array().map(Vec::len), Some(0), "{d}");
        let visited: Vec<&str> = d["visited"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(Value::as_str)
            .collect();
        assert!(visited.contains(&"operation_enabled"), "{d}");
        assert_eq!(d["state"].as_str(), Some("switch_on_disabled"), "{d}");
        assert_eq!(d["nmt"].as_str(), Some("PRE-OPERATIONAL"), "{d}");
        // Everything the master wrote to this node, as master-check reports it.
        let written: Vec<(u16, u8, u32, u8)> = first["setup"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|w| {
                let w: Vec<u64> = w.as_array()?.iter().filter_map(Value::as_u64).collect();
                (w[0] == cfg.node.get() as u64)
                    .then(|| (w[1] as u16, w[2] as u8, w[3] as u32, w[4] as u8))
            })
            .collect();
        assert_eq!(written.len(), 13, "node {}", cfg.node.get());
        for (index, sub, value, size) in written {
            let key = format!("{index:04X}:{sub:02X}");
            assert_eq!(
                d["objects"][&key].as_i64(),
                Some(as_stored(index, sub, value, size)),
                "node {}: {key}",
                cfg.node.get()
            );
        }
        // After each master's end: the orderly one and the abandoned one.
        let losses = d["master_losses_after_ms"].as_array().unwrap();
        assert_eq!(losses.len(), 2, "{d}");
        for l in losses {
            let after = l.as_f64().unwrap();
            assert!(after > timeout && after <= timeout + slack, "{d}");
        }
    }
}
