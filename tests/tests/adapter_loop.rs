//! The adapter's whole loop in one process: hil's world rendered and published over real
//! iceoryx2 shared memory, the adapter's run (pipeline, CAN cycle, checkpoints), and simulated
//! CiA 402 drives on an in-process CAN bus (this machine's kernel has no CAN; the HIL tests
//! run the same over vcan).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use gpmp_adapter::cmd::run::{run, Ended, Event, RunOptions};
use gpmp_adapter::formats::config::{Retry, Setup};
use gpmp_adapter::io::can_port::MemoryBus;
use gpmp_adapter::io::control_ipc::{request, Command as Control, Outcome, Reply};
use gpmp_core::canopen::cia402::State;
use gpmp_core::canopen::master::Fault;
use gpmp_hil::rig::sim_cell::SimCell;
use gpmp_hil::world::tabletop::{random_scene, Size};

fn setup(name: &str) -> Setup {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../adapter/robot.toml");
    let mut s = Setup::load(&path).unwrap_or_else(|p| panic!("{p:?}"));
    s.file.camera.service = format!("gpmp/test/loop/{name}/{}", std::process::id());
    s.file.run.control_service = format!("gpmp/test/loop/{name}/control/{}", std::process::id());
    s.checkpoint = std::env::temp_dir().join(format!("gpmp-loop-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&s.checkpoint);
    s.file.task.max_actions = 3;
    // This machine is itself a VM that loses a CPU for about 100 ms now and then (docs/hil.md):
    // supervised at the default 100 ms, a fault-free loop can halt on "heartbeat lost". When a
    // halt comes after the timeout is the master's unit tests' to check.
    s.file.can.heartbeat_timeout_ms = 300;
    s.master.heartbeat_timeout_us = 300_000;
    s
}

/// Forwards the adapter's events to the cell and keeps them for the test.
fn tee(to_cell: Sender<Event>) -> (Sender<Event>, Arc<Mutex<Vec<Event>>>) {
    let (tx, rx) = std::sync::mpsc::channel::<Event>();
    let kept = Arc::new(Mutex::new(Vec::new()));
    let k = kept.clone();
    std::thread::spawn(move || {
        for e in rx {
            let _ = to_cell.send(e.clone());
            k.lock().unwrap().push(e);
        }
    });
    (tx, kept)
}

struct Loop {
    cell: SimCell,
    bus: MemoryBus,
    opts: RunOptions,
    events: Arc<Mutex<Vec<Event>>>,
    /// One loop at a time: each runs a real-time CAN cycle and simulated drives whose timing
    /// two loops side by side on two cores disturb (a starved drive lags into a following
    /// error before the fault a test injects).
    _serial: std::sync::MutexGuard<'static, ()>,
}

fn start(setup: &Setup) -> Loop {
    static SERIAL: Mutex<()> = Mutex::new(());
    let serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let scene = random_scene(Size::Large, 6, 0, 1).unwrap();
    let bus = MemoryBus::new();
    let (cell, to_cell) = SimCell::start(scene, setup, Box::new(bus.port()), 7).unwrap();
    let (tx, events) = tee(to_cell);
    let mut opts = RunOptions::new(Arc::new(AtomicBool::new(false)));
    opts.events = Some(tx);
    opts.timeout = Duration::from_secs(30);
    Loop {
        cell,
        bus,
        opts,
        events,
        _serial: serial,
    }
}

/// Runs the adapter on its own thread.
fn spawn_run(l: &Loop, s: &Setup) -> std::thread::JoinHandle<anyhow::Result<Ended>> {
    let (s, opts, port) = (s.clone(), l.opts.clone(), l.bus.port());
    std::thread::spawn(move || run(&s, Box::new(port), &opts))
}

/// The run's end, waited for at most `secs`: past that, the run is asked to stop and the test
/// fails with what it was doing (its last events and the drives' states), not a hang.
fn join_within(
    l: &Loop,
    h: std::thread::JoinHandle<anyhow::Result<Ended>>,
    secs: u64,
) -> anyhow::Result<Ended> {
    let t0 = Instant::now();
    while !h.is_finished() && t0.elapsed() < Duration::from_secs(secs) {
        std::thread::sleep(Duration::from_millis(20));
    }
    if !h.is_finished() {
        l.opts.stop.store(true, Ordering::SeqCst);
        let events = l.events.lock().unwrap().clone();
        let drives: Vec<_> = (0..7).map(|i| l.cell.rack.drive(i)).collect();
        let _ = h.join();
        panic!(
            "the run had not ended after {secs} s; its last events {:?}; the drives {drives:?}",
            &events[events.len().saturating_sub(12)..]
        );
    }
    h.join().unwrap()
}

/// Waits until `f` holds for the events so far (at most `secs`).
fn wait_event(l: &Loop, secs: u64, f: impl Fn(&[Event]) -> bool) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(secs) {
        if f(&l.events.lock().unwrap()) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    false
}

/// Waits (at most a minute) until `n` events satisfy `f`.
fn wait_n(l: &Loop, n: usize, f: fn(&Event) -> bool) -> bool {
    wait_event(l, 60, |e| count(e, f) >= n)
}

/// The run's last counters.
fn last_counters(events: &[Event]) -> gpmp_adapter::cmd::run::Counters {
    events
        .iter()
        .rev()
        .find_map(|e| match e {
            Event::Counters(c) => Some(*c),
            _ => None,
        })
        .expect("the run reports its counters")
}

fn count(events: &[Event], f: impl Fn(&Event) -> bool) -> usize {
    events.iter().filter(|e| f(e)).count()
}

/// Waits until every drive but `except` is in quick stop, or past it (the default 0x605A ends
/// a quick stop in switch on disabled); the time it took.
fn all_quick_stopped(l: &Loop, except: Option<usize>) -> Option<Duration> {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(2) {
        let all = (0..7).filter(|&i| Some(i) != except).all(|i| {
            matches!(
                l.cell.rack.drive(i),
                Some((State::QuickStopActive | State::SwitchOnDisabled, _, _))
            )
        });
        if all {
            return Some(t0.elapsed());
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    None
}

#[test]
fn the_task_runs_from_frames_to_drive_targets_and_the_world_follows() {
    let s = setup("run");
    let l = start(&s);
    // Another node on the bus sends garbage all along: unknown ids, bad lengths, frames for
    // nodes that are not ours, an extended-id frame now and then.
    let stop_noise = Arc::new(AtomicBool::new(false));
    let noise = {
        let (stop, mut port) = (stop_noise.clone(), l.bus.port());
        std::thread::spawn(move || {
            use gpmp_adapter::io::can_port::CanPort;
            use gpmp_core::canopen::wire::CanFrame;
            let mut n = 0u64;
            while !stop.load(Ordering::SeqCst) {
                let f = match n % 4 {
                    0 => CanFrame::new(0x3A5, &[1, 2, 3]),
                    1 => CanFrame::new(0x181, &[0xFF; 3]),
                    2 => CanFrame::new(0x18F, &[0x37, 0, 0, 0, 0, 0]),
                    _ => CanFrame::new(0x701, &[0x42]),
                }
                .unwrap();
                let _ = port.send(&f);
                if n.is_multiple_of(16) {
                    let _ = port.send_foreign("extended id");
                }
                n += 1;
                std::thread::sleep(Duration::from_millis(3));
            }
            n
        })
    };
    let ended = run(&s, Box::new(l.bus.port()), &l.opts).unwrap();
    stop_noise.store(true, Ordering::SeqCst);
    let sent_noise = noise.join().unwrap();
    let events = l.events.lock().unwrap().clone();
    let executed: Vec<bool> = events
        .iter()
        .filter_map(|e| match e {
            Event::Executed { held, .. } => Some(*held),
            _ => None,
        })
        .collect();
    let closed: Vec<f32> = events
        .iter()
        .filter_map(|e| match e {
            Event::Executed { closed_on, .. } => closed_on.map(|c| c.width),
            _ => None,
        })
        .collect();
    let latencies: Vec<f64> = events
        .iter()
        .filter_map(|e| match e {
            Event::Streaming {
                plan_to_queue_ms, ..
            } => Some(*plan_to_queue_ms),
            _ => None,
        })
        .collect();
    let counters = last_counters(&events);
    println!("ended {ended:?}; held {executed:?}; planning → trajectory queued {latencies:?} ms; {sent_noise} garbage frames sent; {counters:?}");
    println!(
        "CAN cycle wake-up lateness (in-process bus): median {} µs, p99 {} µs, max {} µs",
        counters.cycle_late_us[0], counters.cycle_late_us[1], counters.cycle_late_us[2]
    );
    // Every garbage frame was counted, none acted on (the run went on undisturbed).
    let garbage = counters.can_unknown + counters.can_malformed + counters.can_ignored;
    assert!(garbage >= sent_noise * 9 / 10, "{garbage} of {sent_noise}");
    assert!(counters.can_foreign >= sent_noise / 16 * 9 / 10);
    assert_eq!(
        counters.clamped, 0,
        "the planner's trajectories needed no clamping"
    );
    assert!(
        matches!(ended, Ended::Cap { actions: 3 } | Ended::Complete { .. }),
        "{ended:?}"
    );
    assert!(
        !executed.is_empty() && executed.iter().all(|&h| h),
        "{executed:?}"
    );
    assert!(
        events.iter().all(|e| !matches!(e, Event::Halted(_))),
        "{events:?}"
    );
    let log = l.cell.log.lock().unwrap().clone();
    assert_eq!(log.moved, executed.len());
    assert_eq!(log.picks_of_nothing, 0);
    // Every hold reports where the true object stopped the jaws (to the drive's counts and
    // the TPDO's lag, 1 mm), which the state update bounds the put-down object's fit with.
    println!(
        "jaws stopped at {closed:?} m, on true objects {:?} m wide",
        log.jaw_stops
    );
    assert_eq!(closed.len(), executed.len());
    for (c, t) in closed.iter().zip(&log.jaw_stops) {
        assert!((c - t).abs() <= 1e-3, "closed at {c}, the object {t} wide");
    }
    // Every drive ended disabled (the end of a run quick-stops and then disables them), and
    // none was sent a controlword it had to refuse.
    for i in 0..7 {
        let (state, _, _) = l.cell.rack.drive(i).unwrap();
        assert_eq!(state, State::SwitchOnDisabled, "drive {i}");
        assert_eq!(l.cell.rack.refused(i), Some(0), "drive {i}");
    }
    let _ = std::fs::remove_dir_all(&s.checkpoint);
}

/// `gpmp ctl <command>` to the loop's run.
fn ctl(s: &Setup, c: Control) -> Reply {
    request(&s.file.run.control_service, c, Duration::from_secs(30)).unwrap()
}

/// A fault halts every drive and the task until a decision: an EMCY waits for the operator
/// (no resume of its own, `status` names it), whose resume continues the task; a drive gone
/// silent is resumed by the fault policy (`heartbeat_lost`: once, after 0.3 s) — refused while
/// the drive stays silent, and then left to the operator, whose resume is refused too until
/// the drive talks again.
#[test]
fn drive_faults_halt_every_drive_until_a_resume_the_cause_allows() {
    let mut s = setup("faults");
    s.file.faults.auto_resume.heartbeat_lost = Some(Retry {
        retries: 1,
        after_ms: 300,
        backoff: 2.0,
    });
    let l = start(&s);
    let h = spawn_run(&l, &s);
    // An emergency from the elbow drive while the arm moves.
    assert!(wait_n(&l, 1, |e| matches!(e, Event::Streaming { .. })));
    std::thread::sleep(Duration::from_millis(800));
    l.cell.rack.inject(2, |i| i.emcy = Some(0x2310));
    let emcy_stop = all_quick_stopped(&l, Some(2));
    assert!(wait_event(&l, 5, |e| e.iter().any(|e| matches!(
        e,
        Event::Halted(Fault::Emcy {
            node: 3,
            code: 0x2310
        })
    ))));
    // Nothing resumes it by itself.
    std::thread::sleep(Duration::from_secs(2));
    let status = ctl(&s, Control::Status);
    assert!(status.text.contains("emergency 0x2310"), "{status:?}");
    assert!(matches!(l.cell.rack.drive(2), Some((State::Fault, _, _))));
    let r = ctl(&s, Control::Resume);
    assert_eq!(r.outcome, Outcome::Done, "{r:?}");
    // Then the wrist's drive falls silent during a later motion.
    assert!(wait_n(&l, 2, |e| matches!(e, Event::Streaming { .. })));
    std::thread::sleep(Duration::from_millis(800));
    l.cell.rack.inject(4, |i| i.silent = true);
    let silent_stop = all_quick_stopped(&l, Some(4));
    assert!(wait_event(&l, 5, |e| e.iter().any(|e| matches!(
        e,
        Event::Halted(Fault::HeartbeatLost { node: 5 })
    ))));
    // The policy's one resume comes after 0.3 s and is refused; the operator's is too.
    std::thread::sleep(Duration::from_millis(1000));
    let r = ctl(&s, Control::Resume);
    assert_eq!(r.outcome, Outcome::Refused, "{r:?}");
    assert!(r.text.contains("node 5: heartbeat lost"), "{r:?}");
    let status = ctl(&s, Control::Status);
    assert!(status.text.contains("heartbeat_lost 1"), "{status:?}");
    let streaming = count(&l.events.lock().unwrap(), |e| {
        matches!(e, Event::Streaming { .. })
    });
    assert_eq!(streaming, 2, "the task stayed paused");
    l.cell.rack.inject(4, |i| i.silent = false);
    std::thread::sleep(Duration::from_millis(200));
    let r = ctl(&s, Control::Resume);
    assert_eq!(r.outcome, Outcome::Done, "{r:?}");
    let ended = join_within(&l, h, 300).unwrap();
    let events = l.events.lock().unwrap().clone();
    println!(
        "ended {ended:?}; quick stop of the other drives {emcy_stop:?} after the EMCY, {silent_stop:?} after the silence (heartbeat timeout {} ms)",
        s.file.can.heartbeat_timeout_ms
    );
    assert!(emcy_stop.is_some() && silent_stop.is_some());
    assert!(
        matches!(ended, Ended::Cap { .. } | Ended::Complete { .. }),
        "{ended:?}"
    );
    // Both interrupted actions were looked at again; the task went on to the cap.
    assert!(count(&events, |e| matches!(e, Event::Executed { .. })) >= 1);
    assert_eq!(l.cell.log.lock().unwrap().picks_of_nothing, 0);
    // The drives refused no controlword the master sent them.
    for i in 0..7 {
        assert_eq!(l.cell.rack.refused(i), Some(0), "drive {i}");
    }
    let _ = std::fs::remove_dir_all(&s.checkpoint);
}

/// `gpmp ctl home` after a halt: the arm goes back home along its path and the run ends
/// there, checkpointed; `stop` ends a run that is not halted.
#[test]
fn home_ends_a_halted_run_at_home_and_stop_ends_a_running_one() {
    let s = setup("home");
    let l = start(&s);
    let h = spawn_run(&l, &s);
    assert!(wait_n(&l, 1, |e| matches!(e, Event::Streaming { .. })));
    let r = ctl(&s, Control::Resume);
    assert_eq!(r.outcome, Outcome::Refused, "nothing is halted: {r:?}");
    std::thread::sleep(Duration::from_millis(800));
    l.cell.rack.inject(1, |i| i.emcy = Some(0x2310));
    assert!(wait_event(&l, 5, |e| e.iter().any(|e| matches!(
        e,
        Event::Halted(Fault::Emcy { node: 2, .. })
    ))));
    let r = ctl(&s, Control::Home);
    assert_eq!(r.outcome, Outcome::Done, "{r:?}");
    let ended = join_within(&l, h, 300).unwrap();
    assert!(matches!(ended, Ended::Stopped { .. }), "{ended:?}");
    assert!(wait_event(&l, 1, |e| e
        .iter()
        .any(|e| matches!(e, Event::Returning { .. }))));
    let _ = std::fs::remove_dir_all(&s.checkpoint);
    drop(l);
    let l = start(&s);
    let h = spawn_run(&l, &s);
    assert!(wait_n(&l, 1, |e| matches!(e, Event::Started { .. })));
    let r = ctl(&s, Control::Stop);
    assert_eq!(r.outcome, Outcome::Done, "{r:?}");
    let ended = join_within(&l, h, 300).unwrap();
    assert!(matches!(ended, Ended::Stopped { .. }), "{ended:?}");
    let _ = std::fs::remove_dir_all(&s.checkpoint);
}

#[test]
fn a_stopped_adapter_checkpoints_and_a_restarted_one_resumes_the_task() {
    let s = setup("restart");
    let l = start(&s);
    let h = spawn_run(&l, &s);
    assert!(wait_n(&l, 1, |e| matches!(e, Event::Executed { .. })));
    assert!(wait_n(&l, 2, |e| matches!(e, Event::Streaming { .. })));
    std::thread::sleep(Duration::from_millis(1500));
    // SIGINT/SIGTERM set this flag.
    l.opts.stop.store(true, Ordering::SeqCst);
    let ended = join_within(&l, h, 120).unwrap();
    assert_eq!(ended, Ended::Stopped { actions: 1 });
    assert!(all_quick_stopped(&l, None).is_some());
    let ck = gpmp_adapter::formats::checkpoint::Checkpoint::new(&s)
        .load()
        .unwrap();
    assert_eq!(ck.state.actions, 1);
    assert!(
        ck.state.in_flight.is_some(),
        "the interrupted action is in the checkpoint"
    );
    let known_before = ck.state.known.len();
    // A new adapter on the same drives, the arm where the first one left it.
    l.opts.stop.store(false, Ordering::SeqCst);
    let ended = join_within(&l, spawn_run(&l, &s), 300).unwrap();
    let events = l.events.lock().unwrap().clone();
    println!("resumed: {ended:?}; {known_before} objects known at the stop");
    assert!(events
        .iter()
        .any(|e| matches!(e, Event::Started { resumed: true, .. })));
    // It was stopped mid-motion: the restarted adapter took the arm home along its path.
    assert!(events.iter().any(|e| matches!(e, Event::Returning { .. })));
    assert!(
        matches!(ended, Ended::Cap { actions: 3 } | Ended::Complete { .. }),
        "{ended:?}"
    );
    let _ = std::fs::remove_dir_all(&s.checkpoint);
}

#[test]
fn a_camera_that_stalls_or_vanishes_is_waited_out_and_the_task_goes_on() {
    use gpmp_hil::rig::sim_cell::CameraMode;
    let s = setup("camera");
    let l = start(&s);
    let h = spawn_run(&l, &s);
    // Once the first action is under way the driver dies; the adapter waits for it.
    assert!(wait_n(&l, 1, |e| matches!(e, Event::Streaming { .. })));
    *l.cell.camera_mode.lock().unwrap() = CameraMode::Gone;
    assert!(wait_n(&l, 1, |e| matches!(e, Event::Executed { .. })));
    std::thread::sleep(Duration::from_millis(1500));
    let updates = |l: &Loop| {
        count(&l.events.lock().unwrap(), |e| {
            matches!(e, Event::Updated(_))
        })
    };
    assert_eq!(updates(&l), 0, "an update without a frame");
    // It restarts, then stalls for a while during the next action.
    *l.cell.camera_mode.lock().unwrap() = CameraMode::Running;
    assert!(wait_n(&l, 2, |e| matches!(e, Event::Streaming { .. })));
    *l.cell.camera_mode.lock().unwrap() = CameraMode::Stalled;
    assert!(wait_n(&l, 2, |e| matches!(e, Event::Executed { .. })));
    std::thread::sleep(Duration::from_millis(1000));
    assert_eq!(updates(&l), 1);
    *l.cell.camera_mode.lock().unwrap() = CameraMode::Running;
    let ended = join_within(&l, h, 300).unwrap();
    let events = l.events.lock().unwrap().clone();
    let c = last_counters(&events);
    println!("ended {ended:?}; {c:?}");
    assert!(
        matches!(ended, Ended::Cap { actions: 3 } | Ended::Complete { .. }),
        "{ended:?}"
    );
    assert!(c.publisher_restarts >= 1, "{c:?}");
    assert_eq!(l.cell.log.lock().unwrap().picks_of_nothing, 0);
    let _ = std::fs::remove_dir_all(&s.checkpoint);
}
