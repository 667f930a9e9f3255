//! `gpmp-hil cell`: the whole loop as separate processes on a CAN interface — `gpmp-hil
//! drives` (the simulated CiA 402 drives and the world), `gpmp-hil camera` (frames over
//! iceoryx2), `candump -L` recording the bus, and the real adapter `gpmp run` — until the
//! adapter ends or a time limit. It can kill the adapter mid-task and start it again (it
//! resumes from its checkpoint), or cut its link to the bus for a while
//! ([`can_gateway`](crate::rig::can_gateway)). It plays the operator: each halt the adapter
//! leaves to the operator is answered with `gpmp ctl resume` after a wait, again while it is
//! refused.
//! Everything lands in one folder: the config used, each process's log, the candump log, the
//! world's report, the bus's check and a summary.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use gpmp_adapter::formats::config::Setup;
use serde::Serialize;

use crate::rig::bus_log::{self, AxisCheck, BusReport};
use crate::rig::can_gateway::{Gateway, LinkCut};

/// Options of `gpmp-hil cell`.
#[derive(Clone, Debug)]
pub struct CellOptions {
    /// The robot's config to start from (its CAN interface, frame age, action cap and
    /// checkpoint are set for the run).
    pub config: PathBuf,
    /// The scene, as `gpmp-hil drives`/`camera` arguments.
    pub scene_args: Vec<String>,
    /// The output folder.
    pub out: PathBuf,
    /// CAN interface.
    pub can: String,
    /// Running under emulation (the VM): frames may be 30 s old, the camera renders at 2 Hz.
    pub emulated: bool,
    /// Action cap.
    pub max_actions: u32,
    /// Faults for the drives process (`--fault` of `gpmp-hil drives`).
    pub drive_faults: Vec<String>,
    /// Faults for the camera process.
    pub camera_faults: Vec<String>,
    /// SIGKILL the adapter this long after its first motion began, then start it again.
    pub kill_after: Option<f32>,
    /// Start the drives this long after the adapter's CAN cycle started (s; drives powered
    /// after the computer), instead of before the adapter.
    pub drives_after: Option<f32>,
    /// Put the adapter on its own interface joined to the bus by a gateway, and cut that
    /// link this long after its first motion began, for this long (its cable off).
    pub cut_link: Option<LinkCut>,
    /// Give up after this long (s).
    pub timeout: f32,
    /// The operator answers a halt left to it with `gpmp ctl resume` this long after the
    /// adapter reports it, and again as long after each refusal (`None`: no operator).
    pub operator_resume_after: Option<f32>,
}

/// One request of the harness's operator and its answer.
#[derive(Clone, Debug, Serialize)]
pub struct OperatorAction {
    /// Seconds into the run.
    pub at: f64,
    /// `gpmp ctl …`.
    pub command: String,
    /// `done`, `refused` or `failed` (no answer, no run).
    pub outcome: String,
    /// What `gpmp ctl` printed.
    pub text: String,
}

/// One run of the adapter.
#[derive(Clone, Debug, Serialize)]
pub struct AdapterRun {
    /// Its exit code (`None`: killed by a signal).
    pub exit: Option<i32>,
    /// Whether this harness killed it.
    pub killed: bool,
    /// How it said it ended (`Complete { actions: 3 }`, …), if it did.
    pub ended: Option<String>,
    /// Seconds it ran.
    pub seconds: f64,
}

/// What `gpmp-hil cell` writes to `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct CellSummary {
    /// The task completed (the last run said so).
    pub complete: bool,
    /// Actions the last run reported.
    pub actions: Option<u32>,
    /// Each adapter run.
    pub runs: Vec<AdapterRun>,
    /// Wall time (s).
    pub seconds: f64,
    /// Under emulation (figures are the VM's, not the machine's).
    pub emulated: bool,
    /// The run's heartbeat timeout (ms): how long the adapter lets a drive be silent.
    pub heartbeat_timeout_ms: f64,
    /// How long the drives let the adapter's heartbeat be silent (ms, their 0x1016).
    pub master_timeout_ms: f64,
    /// Frame in → first target out of each action (ms), from the adapter's log.
    pub frame_to_target_ms: Vec<f64>,
    /// The bus, checked.
    pub bus: BusReport,
    /// CiA 402 and limit violations on the bus.
    pub violations: Vec<String>,
    /// The world at the end, as the drives process reported it.
    pub world: Option<WorldCheck>,
    /// What the harness's operator asked, in order.
    pub operator: Vec<OperatorAction>,
    /// When the adapter's link was cut and mended, if it was.
    pub link_cut: Option<CutLink>,
}

/// When the adapter's link to the bus was cut and mended, on the candump log's clock (s since
/// the Unix epoch).
#[derive(Clone, Debug, Serialize)]
pub struct CutLink {
    /// Cut.
    pub cut_at: f64,
    /// Mended (`None`: the run ended first).
    pub mended_at: Option<f64>,
}

fn epoch_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The true world at the end of a run.
#[derive(Clone, Debug, Serialize)]
pub struct WorldCheck {
    /// Grasps that took an object.
    pub grasps: usize,
    /// World steps with the arm or its load in contact with another true object.
    pub collisions: usize,
    /// Those contacts, run by run.
    pub contacts: Vec<crate::world::physics::Contact>,
    /// The least distance between two true objects (m; infinite for fewer than two).
    pub min_gap_m: f32,
    /// Every true object at least e_s from every other.
    pub singulated: bool,
    /// The drives' frames their interface refused to send (the rig's fault, not the adapter's).
    pub drive_send_errors: u64,
    /// Garbage frames injected.
    pub garbage_sent: usize,
}

fn world_check(path: &Path, setup: &Setup) -> Result<WorldCheck> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the world report {}", path.display()))?;
    let w: crate::rig::drives_process::WorldReport = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a world report", path.display()))?;
    let o = &w.objects;
    let mut gap = f32::INFINITY;
    for i in 0..o.len() {
        for j in i + 1..o.len() {
            gap = gap.min(gpmp_core::geometry::object::object_distance(
                o.get(i),
                o.get(j),
            ));
        }
    }
    Ok(WorldCheck {
        grasps: w.grasps,
        collisions: w.collisions,
        contacts: w.contacts,
        min_gap_m: gap,
        // The true objects against the task's own e_s (the planner kept its fits farther).
        singulated: gpmp_core::task::singulation::Singulation {
            e_s: setup.file.task.separation,
            ..setup.task
        }
        .singulated(o),
        drive_send_errors: w.drive_send_errors,
        garbage_sent: w.garbage_sent,
    })
}

/// The config of a run, written to `out` and checked: `base` with absolute paths, the
/// interface, the frame age, the cap and a checkpoint folder in `out`.
/// The run's config: `o.config` with the adapter on `adapter_can`, the run's checkpoint and
/// action cap, and the emulated timeouts where emulated.
fn write_config(o: &CellOptions, adapter_can: &str) -> Result<(PathBuf, Setup)> {
    let text = std::fs::read_to_string(&o.config)
        .with_context(|| format!("reading {}", o.config.display()))?;
    let mut doc: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}: not TOML", o.config.display()))?;
    let dir = o
        .config
        .canonicalize()?
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let table = |doc: &mut toml::Table, k: &str| -> Result<toml::Table> {
        match doc.get(k) {
            Some(toml::Value::Table(t)) => Ok(t.clone()),
            _ => bail!("{}: no [{k}] table", o.config.display()),
        }
    };
    let absolute = |t: &mut toml::Table, k: &str| {
        if let Some(toml::Value::String(p)) = t.get(k) {
            let p = dir.join(p);
            t.insert(k.into(), toml::Value::String(p.display().to_string()));
        }
    };
    let mut camera = table(&mut doc, "camera")?;
    absolute(&mut camera, "camera_info");
    if o.emulated {
        // The emulated camera stamps a frame when it starts rendering it and renders one in
        // several seconds (13 frames in 110 s in one run): a frame is taken up to two renders
        // after its stamp. The stale frames the camera scenario injects are 60 s old.
        camera.insert("max_age_ms".into(), toml::Value::Integer(30_000));
    }
    let mut robot = table(&mut doc, "robot")?;
    absolute(&mut robot, "urdf");
    let mut can = table(&mut doc, "can")?;
    can.insert(
        "interface".into(),
        toml::Value::String(adapter_can.to_string()),
    );
    if o.emulated {
        // The machine running the VM is itself a guest that loses its CPUs for up to a CFS
        // period (100 ms) at a time: the emulated bus then stops whole — the master's SYNC
        // and the drives' answers alike (SYNC gaps of 103–105 ms in candump logs). A
        // supervision that takes such a stop for a lost drive tests the machine, not the
        // adapter; three periods keep it above any one stop.
        can.insert(
            "heartbeat_timeout_ms".into(),
            toml::Value::Integer(EMULATED_HEARTBEAT_TIMEOUT_MS),
        );
        // Such a stop also delays the frames a stopped CPU had queued: a drive's TPDO reached
        // the master 140 ms after its kernel stamp, judged against targets sent since. The
        // master takes a report as answering any of the last 40 targets (160 ms) here.
        can.insert("target_lag_cycles".into(), toml::Value::Integer(40));
        // The drives watch the adapter's heartbeat through the same stops.
        can.insert(
            "master_timeout_ms".into(),
            toml::Value::Integer(EMULATED_HEARTBEAT_TIMEOUT_MS),
        );
    }
    let mut task = table(&mut doc, "task")?;
    task.insert(
        "max_actions".into(),
        toml::Value::Integer(o.max_actions.into()),
    );
    let mut run = toml::Table::new();
    let state = std::path::absolute(o.out.join("state"))?;
    run.insert(
        "checkpoint".into(),
        toml::Value::String(state.display().to_string()),
    );
    doc.insert("camera".into(), toml::Value::Table(camera));
    doc.insert("robot".into(), toml::Value::Table(robot));
    doc.insert("can".into(), toml::Value::Table(can));
    doc.insert("task".into(), toml::Value::Table(task));
    doc.insert("run".into(), toml::Value::Table(run));
    let path = o.out.join("robot.toml");
    std::fs::write(
        &path,
        format!(
            "# Written by gpmp-hil cell from {}\n{}",
            o.config.display(),
            toml::to_string(&doc)?
        ),
    )?;
    let setup = Setup::read(&path).context("the run's config")?;
    Ok((path, setup))
}

/// The heartbeat timeout of an emulated run (ms).
pub const EMULATED_HEARTBEAT_TIMEOUT_MS: i64 = 300;

fn log_file(out: &Path, name: &str) -> Result<std::fs::File> {
    std::fs::File::create(out.join(name)).with_context(|| format!("creating {name}"))
}

/// SIGTERM (the processes checkpoint, report and flush on it).
fn terminate(child: &Child) {
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
}

/// Waits up to `limit` for `child`, then kills it.
fn reap(child: &mut Child, limit: Duration) -> Option<i32> {
    let t0 = Instant::now();
    loop {
        if let Ok(Some(st)) = child.try_wait() {
            return st.code();
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            return child.wait().ok().and_then(|s| s.code());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn strip_ansi(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut esc = false;
    for c in s.chars() {
        match (esc, c) {
            (false, '\x1b') => esc = true,
            (true, c) if c.is_ascii_alphabetic() => esc = false,
            (true, _) => {}
            (false, c) => out.push(c),
        }
    }
    out
}

/// The `key=value` field of a log line.
fn field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
}

/// What a line of the adapter's log tells the harness: how the run ended (the line `gpmp run`
/// prints last: `Complete { actions: 3 }`, …), and an action's frame-to-target time.
fn read_line(line: &str, ended: &mut Option<String>, frame_to_target: &mut Vec<f64>) {
    if ["Complete {", "Stopped {", "Cap {", "Stuck {"]
        .iter()
        .any(|k| line.starts_with(k))
    {
        *ended = Some(line.to_string());
    }
    if let Some(v) = field(line, "frame_to_target_ms").and_then(|v| v.parse().ok()) {
        frame_to_target.push(v);
    }
}

/// Starts the adapter; its output goes to `log` and to this process's stdout, line by line,
/// and to `lines`.
fn start_adapter(
    bin: &Path,
    config: &Path,
    fresh: bool,
    log: std::fs::File,
    lines: mpsc::Sender<String>,
) -> Result<Child> {
    let mut cmd = Command::new(bin.join("gpmp"));
    cmd.args(["run", "--config"]).arg(config);
    if fresh {
        cmd.arg("--fresh");
    }
    let mut child = cmd
        .env("NO_COLOR", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .context("starting gpmp run")?;
    let log = std::sync::Arc::new(std::sync::Mutex::new(log));
    for pipe in [
        child
            .stdout
            .take()
            .map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
        child
            .stderr
            .take()
            .map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
    ]
    .into_iter()
    .flatten()
    {
        let (log, lines) = (log.clone(), lines.clone());
        std::thread::spawn(move || {
            for line in BufReader::new(pipe).lines().map_while(|l| l.ok()) {
                let line = strip_ansi(&line);
                if let Ok(mut f) = log.lock() {
                    let _ = writeln!(f, "{line}");
                }
                println!("  adapter | {line}");
                let _ = lines.send(line);
            }
        });
    }
    Ok(child)
}

/// `gpmp ctl <command>` on `config`'s run, in a thread: its outcome comes on the channel.
fn operator_ctl(
    bin: &Path,
    config: &Path,
    command: &'static str,
    t0: Instant,
    tx: mpsc::Sender<OperatorAction>,
) {
    let mut cmd = Command::new(bin.join("gpmp"));
    cmd.args(["ctl", command, "--timeout", "30", "--config"])
        .arg(config);
    std::thread::spawn(move || {
        let at = t0.elapsed().as_secs_f64();
        let (outcome, text) = match cmd.output() {
            Ok(o) => {
                let text = String::from_utf8_lossy(&o.stdout).trim().to_string()
                    + String::from_utf8_lossy(&o.stderr).trim();
                let outcome = if o.status.success() {
                    "done"
                } else if text.contains("refused") {
                    "refused"
                } else {
                    "failed"
                };
                (outcome.to_string(), text)
            }
            Err(e) => ("failed".to_string(), format!("gpmp ctl: {e}")),
        };
        println!("cell: operator: gpmp ctl {command} → {outcome}: {text}");
        let _ = tx.send(OperatorAction {
            at,
            command: command.into(),
            outcome,
            text,
        });
    });
}

/// Tries the harness's operator makes on one halt at most.
const OPERATOR_TRIES: usize = 30;

/// Runs the cell; the summary is also written to `out/summary.json`.
pub fn run(o: &CellOptions) -> Result<CellSummary> {
    // Long by design: the processes' lives in order (drives, camera, recorder, the adapter and
    // its restart), each started, watched and ended here so that none outlives a failure.
    let t0 = Instant::now();
    if !Path::new("/sys/class/net").join(&o.can).exists() {
        bail!(
            "no network interface {}: bring a CAN interface up (ip link add dev vcan0 type vcan && ip link set up vcan0), or run hil/run-cell.sh, which does, in a VM where the kernel has no vcan",
            o.can
        );
    }
    std::fs::create_dir_all(&o.out)?;
    let _ = std::fs::remove_dir_all(o.out.join("state"));
    let mut gateway = match o.cut_link {
        Some(_) => Some(Gateway::new(&o.can)?),
        None => None,
    };
    let adapter_can = gateway
        .as_ref()
        .map_or(o.can.as_str(), |g| g.master())
        .to_string();
    let (config, setup) = write_config(o, &adapter_can)?;
    let bin = std::env::current_exe()?
        .parent()
        .map(Path::to_path_buf)
        .ok_or_else(|| anyhow!("no folder of this binary"))?;
    if !bin.join("gpmp").is_file() {
        bail!(
            "{} not found: build it (cargo build --release -p gpmp-adapter)",
            bin.join("gpmp").display()
        );
    }
    // The recorder must see every frame: real-time priority where allowed, a large receive
    // buffer, and drops reported (DROPCOUNT lines) so that a gap in the log is known.
    let rt = Command::new("chrt")
        .args(["-f", "60", "true"])
        .status()
        .is_ok_and(|s| s.success());
    let mut dump = if rt {
        let mut c = Command::new("chrt");
        c.args(["-f", "60", "candump"]);
        c
    } else {
        Command::new("candump")
    };
    // Written to the local temporary folder first (in the VM a tmpfs: the out folder is the
    // host's over 9p, whose slow writes stalled candump until its socket overflowed).
    let dump_tmp = std::env::temp_dir().join(format!("gpmp-cell-{}.candump", std::process::id()));
    let mut dump = dump
        .args(["-L", "-d", "-r", "8388608", &o.can])
        .stdout(std::fs::File::create(&dump_tmp).context("creating the candump log")?)
        .stderr(log_file(&o.out, "candump.err")?)
        .spawn()
        .context("starting candump (Debian's can-utils)")?;
    std::thread::sleep(Duration::from_millis(300));
    let hil = |sub: &str, extra: Vec<String>, log: &str| -> Result<Child> {
        Command::new(bin.join("gpmp-hil"))
            .arg(sub)
            .arg("--config")
            .arg(&config)
            .args(&o.scene_args)
            .args(extra)
            .stdout(log_file(&o.out, log)?)
            .stderr(log_file(&o.out, log)?)
            .spawn()
            .with_context(|| format!("starting gpmp-hil {sub}"))
    };
    let mut drive_args = vec![
        "--can".to_string(),
        o.can.clone(),
        "--report".into(),
        o.out.join("world.json").display().to_string(),
    ];
    for f in &o.drive_faults {
        drive_args.extend(["--fault".to_string(), f.clone()]);
    }
    let mut drives = match o.drives_after {
        None => Some(hil("drives", drive_args.clone(), "drives.log")?),
        Some(_) => None,
    };
    let rate = if o.emulated { "2" } else { "30" };
    let mut camera_args = vec!["--rate".to_string(), rate.into()];
    for f in &o.camera_faults {
        camera_args.extend(["--fault".to_string(), f.clone()]);
    }
    let mut camera = hil("camera", camera_args, "camera.log")?;
    println!(
        "cell: drives, camera and candump on {} (outputs in {}); starting gpmp run",
        o.can,
        o.out.display()
    );
    let limit = Duration::from_secs_f32(o.timeout);
    let log = log_file(&o.out, "adapter.log")?;
    let (tx, rx) = mpsc::channel();
    let mut runs = Vec::new();
    let mut kill_at: Option<Instant> = None;
    let mut killed_once = false;
    let (mut cut_at, mut mend_at): (Option<Instant>, Option<Instant>) = (None, None);
    let mut link_cut: Option<CutLink> = None;
    let mut started = Instant::now();
    let mut adapter = start_adapter(&bin, &config, true, log.try_clone()?, tx.clone())?;
    let mut drives_at: Option<Instant> = None;
    let mut frame_to_target = Vec::new();
    let mut ended: Option<String> = None;
    let mut timed_out = false;
    // The operator: when it next asks, how often it asked about this halt, what it got.
    let (op_tx, op_rx) = mpsc::channel::<OperatorAction>();
    let mut operator_at: Option<Instant> = None;
    let mut operator_busy = false;
    let mut operator_tries = 0;
    let mut operator = Vec::new();
    let mut asked_status = false;
    // Until the (last) adapter run ends by itself or is stopped at the time limit.
    let exit = loop {
        if drives.is_none() && drives_at.is_some_and(|t| Instant::now() >= t) {
            println!("cell: starting the drives after the adapter");
            drives = Some(hil("drives", drive_args.clone(), "drives.log")?);
        }
        while let Ok(line) = rx.try_recv() {
            if let (Some(s), None, None) = (o.drives_after, &drives, drives_at) {
                if line.contains("CAN cycle runs") {
                    drives_at = Some(Instant::now() + Duration::from_secs_f32(s));
                }
            }
            if line.contains("moving: the pick-and-place") && !killed_once && kill_at.is_none() {
                kill_at = o
                    .kill_after
                    .map(|s| Instant::now() + Duration::from_secs_f32(s));
            }
            if line.contains("moving: the pick-and-place") && link_cut.is_none() && cut_at.is_none()
            {
                cut_at = o
                    .cut_link
                    .map(|c| Instant::now() + Duration::from_secs_f32(c.at));
            }
            if let Some(s) = o.operator_resume_after {
                if line.contains("until the operator decides") {
                    operator_at = Some(Instant::now() + Duration::from_secs_f32(s));
                    operator_tries = 0;
                }
                // The operator looks once the drives are up: `status` answered, and the
                // client's first start (slow in the VM) behind it.
                if line.contains("drives enabled") && !asked_status {
                    asked_status = true;
                    operator_ctl(&bin, &config, "status", t0, op_tx.clone());
                }
            }
            read_line(&line, &mut ended, &mut frame_to_target);
        }
        while let Ok(a) = op_rx.try_recv() {
            if a.command == "status" {
                operator.push(a);
                continue;
            }
            operator_busy = false;
            if a.outcome != "done" && operator_tries < OPERATOR_TRIES {
                operator_at = o
                    .operator_resume_after
                    .map(|s| Instant::now() + Duration::from_secs_f32(s));
            }
            operator.push(a);
        }
        if !operator_busy && operator_at.is_some_and(|t| Instant::now() >= t) {
            operator_at = None;
            operator_busy = true;
            operator_tries += 1;
            operator_ctl(&bin, &config, "resume", t0, op_tx.clone());
        }
        if let Ok(Some(st)) = adapter.try_wait() {
            break st.code();
        }
        if let (Some(g), Some(c)) = (&mut gateway, o.cut_link) {
            if cut_at.is_some_and(|t| Instant::now() >= t) {
                let at = epoch_now();
                g.cut()?;
                println!(
                    "cell: the adapter's link to the bus cut for {:.1} s",
                    c.secs
                );
                link_cut = Some(CutLink {
                    cut_at: at,
                    mended_at: None,
                });
                cut_at = None;
                mend_at = Some(Instant::now() + Duration::from_secs_f32(c.secs));
            }
            if mend_at.is_some_and(|t| Instant::now() >= t) {
                g.mend()?;
                println!("cell: the adapter's link to the bus mended");
                if let Some(l) = &mut link_cut {
                    l.mended_at = Some(epoch_now());
                }
                mend_at = None;
            }
        }
        if kill_at.is_some_and(|k| Instant::now() >= k) {
            println!("cell: killing gpmp run (SIGKILL) mid-task; starting it again");
            let _ = adapter.kill();
            let st = adapter.wait()?;
            runs.push(AdapterRun {
                exit: st.code(),
                killed: true,
                ended: None,
                seconds: started.elapsed().as_secs_f64(),
            });
            kill_at = None;
            killed_once = true;
            let mut l = log.try_clone()?;
            writeln!(l, "--- cell: killed here (SIGKILL); started again")?;
            started = Instant::now();
            adapter = start_adapter(&bin, &config, false, log.try_clone()?, tx.clone())?;
        }
        if t0.elapsed() > limit {
            println!(
                "cell: time limit ({:.0} s) reached; stopping gpmp run",
                o.timeout
            );
            timed_out = true;
            terminate(&adapter);
            break reap(&mut adapter, Duration::from_secs(30));
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    // Let the reader threads hand over the last lines.
    std::thread::sleep(Duration::from_millis(300));
    while let Ok(line) = rx.try_recv() {
        read_line(&line, &mut ended, &mut frame_to_target);
    }
    runs.push(AdapterRun {
        exit,
        killed: false,
        ended: ended.take(),
        seconds: started.elapsed().as_secs_f64(),
    });
    terminate(&camera);
    if let Some(d) = &drives {
        terminate(d);
    }
    reap(&mut camera, Duration::from_secs(20));
    if let Some(d) = &mut drives {
        reap(d, Duration::from_secs(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    terminate(&dump);
    reap(&mut dump, Duration::from_secs(10));
    let text = std::fs::read_to_string(&dump_tmp).context("reading the candump log")?;
    std::fs::write(o.out.join("candump.log"), &text).context("keeping the candump log")?;
    let _ = std::fs::remove_file(&dump_tmp);
    let log = bus_log::parse(&text)?;
    let axes: Vec<AxisCheck> = setup
        .drives
        .iter()
        .zip(&setup.axes)
        .map(|(d, a)| {
            let (lo, hi) = a.count_limits();
            AxisCheck {
                node: d.node.get(),
                lo,
                hi,
            }
        })
        .collect();
    let bus = bus_log::check(
        &log,
        &axes,
        setup.master.cycle_us as f64 * 1e-3,
        setup.master.heartbeat_timeout_us as f64 * 1e-3,
        setup.master.node,
    );
    while let Ok(a) = op_rx.try_recv() {
        operator.push(a);
    }
    let last = runs.last().and_then(|r| r.ended.clone());
    let actions = last.as_deref().and_then(|e| {
        e.split(|c: char| !c.is_ascii_digit())
            .find(|s| !s.is_empty())
            .and_then(|s| s.parse().ok())
    });
    let world = world_check(&o.out.join("world.json"), &setup);
    if let Err(e) = &world {
        println!("cell: {e:#}");
    }
    let summary = CellSummary {
        world: world.ok(),
        complete: !timed_out && last.as_deref().is_some_and(|e| e.starts_with("Complete")),
        actions,
        runs,
        seconds: t0.elapsed().as_secs_f64(),
        emulated: o.emulated,
        heartbeat_timeout_ms: setup.master.heartbeat_timeout_us as f64 * 1e-3,
        master_timeout_ms: setup.master.master_timeout_ms as f64,
        frame_to_target_ms: frame_to_target,
        violations: bus.violations(),
        bus,
        operator,
        link_cut,
    };
    std::fs::write(
        o.out.join("summary.json"),
        serde_json::to_vec_pretty(&summary)?,
    )?;
    std::fs::write(o.out.join("timing.md"), timing_report(&summary))?;
    Ok(summary)
}

/// The timing figures of a run as Markdown.
pub fn timing_report(s: &CellSummary) -> String {
    let mut f: Vec<f64> = s
        .frame_to_target_ms
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    f.sort_by(f64::total_cmp);
    let med = crate::report::stats::percentile(&f, 0.5);
    let where_ = if s.emulated {
        "**emulated**: measured inside the qemu TCG VM (no KVM), which runs code about 20× slower than this machine and wakes timers late — these are not the robot's figures"
    } else {
        "measured on this machine's kernel (native vcan)"
    };
    let y = &s.bus.sync;
    format!(
        "# HIL timing\n\n{where_}.\n\n| what | figure |\n|---|---|\n\
         | CAN cycle (SYNC on the bus, {} frames) | nominal {:.1} ms, median {:.3} ms |\n\
         | SYNC jitter: |interval − nominal| | p99 {:.3} ms, max {:.3} ms (longest interval {:.3} ms) |\n\
         | frame in → first target out, per action ({} actions) | median {:.1} ms; all: {} |\n\
         | halts (every drive in quick stop) | {} |\n",
        y.count,
        y.nominal_ms,
        y.median_ms,
        y.jitter_p99_ms,
        y.jitter_max_ms,
        y.longest_ms,
        f.len(),
        med,
        s.frame_to_target_ms
            .iter()
            .map(|v| format!("{v:.0}"))
            .collect::<Vec<_>>()
            .join(", "),
        if s.bus.halts.is_empty() {
            "none".to_string()
        } else {
            s.bus
                .halts
                .iter()
                .map(|h| format!("{} → {:.1} ms, {} cycles", h.cause, h.after_ms, h.cycles_after))
                .collect::<Vec<_>>()
                .join("; ")
        }
    )
}
