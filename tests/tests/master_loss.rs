//! How a run ends on the bus: an adapter that ends (or panics, unwinding) quick-stops and then
//! disables every drive before SYNC stops; one that dies without a word (killed) leaves the
//! drives to notice its heartbeat gone — each reports EMCY 0x8130 and quick-stops by itself,
//! as the setup told it (0x1016, 0x6007 = quick stop, 0x605A = 2: then disabled); and a bus
//! that goes off (the adapter's controller bus-off, a cut cable) stops both sides: the master
//! halts on the silence, the drives stop without its heartbeat, and once the bus is back a
//! resume sets them up and enables them again. The drives are hil's strict simulated ones on
//! an in-process bus; every frame is recorded and decoded with core's codec.

mod common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::{eager_drives, setup, Recorder};
use gpmp_adapter::io::bus_cycle::Bus;
use gpmp_adapter::io::can_port::{CanPort, MemoryBus, MemoryPort, Received};
use gpmp_core::canopen::cia402::{Command, State};
use gpmp_core::canopen::master::Fault;
use gpmp_core::canopen::master::{Master, Phase};
use gpmp_core::canopen::wire::{CanFrame, Message, NmtState};
use gpmp_hil::rig::drive::{Rack, EMCY_HEARTBEAT};

/// The adapter's end of the bus behind a switch: while `off`, nothing it sends reaches the
/// bus (each send fails, as on a controller gone bus-off) and nothing reaches it.
struct Cuttable {
    port: MemoryPort,
    off: Arc<AtomicBool>,
}

impl CanPort for Cuttable {
    fn send(&mut self, f: &CanFrame) -> std::io::Result<()> {
        if self.off.load(Ordering::SeqCst) {
            return Err(std::io::Error::other("bus-off"));
        }
        self.port.send(f)
    }

    fn recv(&mut self) -> std::io::Result<Option<Received>> {
        if self.off.load(Ordering::SeqCst) {
            while self.port.recv()?.is_some() {}
            return Ok(None);
        }
        self.port.recv()
    }
}

/// Drives on a bus, enabled by a running cycle.
fn enabled() -> (MemoryBus, Rack, Recorder, Bus, usize) {
    let (bus, rack, recorder, cycle, n, _) = enabled_behind_a_switch();
    (bus, rack, recorder, cycle, n)
}

/// [`enabled`], the cycle's port behind a switch.
fn enabled_behind_a_switch() -> (MemoryBus, Rack, Recorder, Bus, usize, Arc<AtomicBool>) {
    let s = setup();
    let bus = MemoryBus::new();
    let rack = eager_drives(&s, &bus);
    let recorder = Recorder::start(&bus);
    let master = Master::new(s.master, &s.drives).unwrap();
    let off = Arc::new(AtomicBool::new(false));
    let port = Cuttable {
        port: bus.port(),
        off: off.clone(),
    };
    let cycle = Bus::start(Box::new(port), master, s.axes.clone());
    let (ok, st) = cycle.wait_for(Duration::from_secs(10), |st| st.phase == Some(Phase::Ready));
    assert!(ok, "the drives were not enabled: {st:?}");
    (bus, rack, recorder, cycle, s.drives.len(), off)
}

/// Waits up to `limit` until every drive is in `state`.
fn all_in(rack: &Rack, n: usize, state: State, limit: Duration) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if (0..n).all(|i| rack.drive(i).is_some_and(|d| d.0 == state)) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    false
}

/// The controlwords sent to node `node`, in bus order, each run of the same one once.
fn controlwords(frames: &[CanFrame], node: u8) -> Vec<u16> {
    let mut v: Vec<u16> = Vec::new();
    for f in frames {
        if let Ok(Message::Target {
            node: n, control, ..
        }) = Message::parse(f)
        {
            if n.get() == node && v.last() != Some(&control) {
                v.push(control);
            }
        }
    }
    v
}

#[test]
fn an_adapter_that_panics_quick_stops_and_disables_every_drive_before_sync_ends() {
    let (_bus, rack, recorder, cycle, n) = enabled();
    // A panic on the thread that owns the cycle: unwinding drops it.
    let r = std::thread::spawn(move || {
        let _owned = cycle;
        panic!("a bug in the pipeline");
    })
    .join();
    assert!(r.is_err());
    assert!(all_in(
        &rack,
        n,
        State::SwitchOnDisabled,
        Duration::from_secs(2)
    ));
    let frames = recorder.finish();
    let end = controlwords(&frames, 1);
    assert_eq!(
        end[end.len() - 2..],
        [
            Command::QuickStop.controlword(),
            Command::DisableVoltage.controlword()
        ],
        "{end:?}"
    );
    // The last SYNC comes after the last disable voltage.
    let last = |f: &dyn Fn(&Message) -> bool| {
        frames
            .iter()
            .rposition(|x| Message::parse(x).as_ref().is_ok_and(f))
            .unwrap()
    };
    let disabled = last(&|m| matches!(m, Message::Target { control: 0, .. }));
    let sync = last(&|m| matches!(m, Message::Sync { .. }));
    assert!(disabled < sync);
    for i in 0..n {
        assert_eq!(
            rack.drive(i).unwrap().0,
            State::SwitchOnDisabled,
            "drive {i}"
        );
    }
}

#[test]
fn drives_whose_adapter_dies_report_it_and_quick_stop_by_themselves() {
    let (_bus, rack, recorder, cycle, n) = enabled();
    cycle.abandon();
    // The consumer time is 100 ms; well within a second every drive has acted.
    assert!(all_in(
        &rack,
        n,
        State::SwitchOnDisabled,
        Duration::from_secs(2)
    ));
    let frames = recorder.finish();
    let reported: Vec<u8> = frames
        .iter()
        .filter_map(|f| match Message::parse(f) {
            Ok(Message::Emcy { node, code, .. }) if code == EMCY_HEARTBEAT => Some(node.get()),
            _ => None,
        })
        .collect();
    assert_eq!(reported.len(), n, "{reported:?}");
    // No drive was sent disable voltage: each stopped on its own.
    for node in 1..=n as u8 {
        assert!(!controlwords(&frames, node).contains(&0), "node {node}");
    }
    // And went pre-operational (0x1029:01 = 0).
    for i in 0..n {
        assert_eq!(
            rack.drive(i).unwrap().1,
            NmtState::PreOperational,
            "drive {i}"
        );
    }
}

#[test]
fn a_bus_gone_off_stops_both_sides_and_a_resume_once_it_is_back_sets_the_drives_up_again() {
    let (_bus, rack, recorder, cycle, n, off) = enabled_behind_a_switch();
    off.store(true, Ordering::SeqCst);
    // The master hears no drive: halted on the first silent one. The drives hear no master:
    // each stops by itself and goes pre-operational.
    let (halted, st) = cycle.wait_for(Duration::from_secs(3), |st| {
        matches!(st.halted_by, Some(Fault::HeartbeatLost { .. }))
    });
    assert!(halted, "{st:?}");
    assert!(all_in(
        &rack,
        n,
        State::SwitchOnDisabled,
        Duration::from_secs(2)
    ));
    assert!((0..n).all(|i| rack.drive(i).unwrap().1 == NmtState::PreOperational));
    assert!(cycle.status().io_errors > 0, "the failed sends are counted");
    // Refused while the bus is still off.
    let refused = cycle.resume(Duration::from_secs(1)).unwrap_err();
    assert!(refused.contains("heartbeat lost"), "{refused}");
    off.store(false, Ordering::SeqCst);
    // Back: once every drive is heard again the resume is taken, the drives (pre-operational
    // now) are set up, started and enabled.
    let t0 = Instant::now();
    while cycle.resume(Duration::from_secs(1)).is_err() {
        assert!(t0.elapsed() < Duration::from_secs(5), "never resumed");
        std::thread::sleep(Duration::from_millis(50));
    }
    let (ok, st) = cycle.wait_for(Duration::from_secs(5), |st| st.phase == Some(Phase::Ready));
    assert!(ok, "{st:?}");
    assert!(all_in(
        &rack,
        n,
        State::OperationEnabled,
        Duration::from_secs(1)
    ));
    assert!((0..n).all(|i| rack.refused(i) == Some(0)));
    drop(cycle);
    let frames = recorder.finish();
    let losses = frames
        .iter()
        .filter(|f| {
            matches!(Message::parse(f), Ok(Message::Emcy { code, .. }) if code == EMCY_HEARTBEAT)
        })
        .count();
    assert!(losses >= n, "each drive reported the master gone: {losses}");
}
