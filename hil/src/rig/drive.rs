//! Simulated CiA 402 drives: the arm's joints and the gripper as CANopen nodes on a
//! [`CanPort`] — NMT, the SDO objects the adapter sets up, the CiA 402 state machine, cyclic
//! synchronous position under a velocity and an acceleration bound (braking in time for the
//! target, quick stop braking at the same rate), a TPDO per SYNC, heartbeats, and an EMCY on a
//! target outside the drive's range. Faults are injected through [`Injected`]. The codec and
//! the state machine's transitions are core's, the same the adapter's master uses.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use gpmp_adapter::io::can_port::{CanPort, Received};
use gpmp_core::canopen::cia402::{next_state, State, MODE_CSP};
use gpmp_core::canopen::wire::{CanFrame, Message, NmtCommand, NmtState, NodeId};

/// CiA 402 EMCY code "position reference limit".
pub const EMCY_REFERENCE_LIMIT: u16 = 0x8612;
/// CiA 301 SDO abort "object does not exist".
const ABORT_NO_OBJECT: u32 = 0x0602_0000;

/// What one simulated drive is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveSpec {
    /// Node id.
    pub node: NodeId,
    /// Range (counts).
    pub lower: i32,
    /// Range (counts).
    pub upper: i32,
    /// Largest speed (counts/s).
    pub max_velocity: f32,
    /// Largest acceleration (counts/s²).
    pub max_acceleration: f32,
    /// Deceleration of a quick stop (counts/s², as object 0x6085): much harder than a move.
    pub quick_stop_deceleration: f32,
    /// Where it stands at power-up (counts).
    pub start: i32,
}

/// Faults and world contact, set from outside while the drives run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Injected {
    /// The drive sends nothing (a cut cable, a dead node).
    pub silent: bool,
    /// Raise this EMCY once and go to fault.
    pub emcy: Option<u16>,
    /// The position cannot go below this (the gripper's jaws on an object, counts).
    pub stop_below: Option<i32>,
    /// The drive no longer follows its targets (a blocked joint).
    pub stuck: bool,
    /// Power the drive up again once: everything it was told is lost (mode, heartbeat,
    /// CiA 402 state), its encoder keeps the position, and it announces its boot-up.
    pub reboot: bool,
}

/// One drive's live state.
#[derive(Clone, Debug)]
pub struct SimDrive {
    /// Its spec.
    pub spec: DriveSpec,
    /// NMT state.
    pub nmt: NmtState,
    /// CiA 402 state.
    pub state: State,
    /// Position (counts).
    pub position: f32,
    /// Velocity (counts/s).
    pub velocity: f32,
    mode: i8,
    heartbeat_ms: u16,
    last_heartbeat: Option<Instant>,
    control: u16,
    target: i32,
    /// The target of the cycle before.
    last_target: i32,
    /// Cycles it has not changed.
    still_cycles: u32,
    /// Targets taken (for reports).
    pub targets_taken: u64,
}

impl SimDrive {
    /// A drive at power-up: pre-operational after its boot-up message, switch on disabled.
    pub fn new(spec: DriveSpec) -> Self {
        Self {
            spec,
            nmt: NmtState::PreOperational,
            state: State::SwitchOnDisabled,
            position: spec.start as f32,
            velocity: 0.0,
            mode: 0,
            heartbeat_ms: 0,
            last_heartbeat: None,
            control: 0,
            target: spec.start,
            last_target: spec.start,
            still_cycles: 0,
            targets_taken: 0,
        }
    }

    /// One cycle towards `target` (counts): the speed it asks for, within the speed limit and
    /// what the acceleration limit allows from the last cycle's; a target that stands still
    /// (the end of a move, a step) is braked for in time and not overshot. Jaws meeting an
    /// object (`stop_below`) stop there, unless already past it.
    fn follow(&mut self, target: f32, cycle: f32, stop_below: Option<i32>) {
        let (vmax, a) = (self.spec.max_velocity, self.spec.max_acceleration);
        // A target held for a cycle or two is a late master (a starved cycle holds its last
        // targets, as do slow ramps that round to the same count), not a stop: braking for it
        // made the drive lag into a following error once the targets moved on. Three cycles:
        // a stop.
        if self.target == self.last_target {
            self.still_cycles = self.still_cycles.saturating_add(1);
        } else {
            self.still_cycles = 0;
        }
        self.last_target = self.target;
        let still = self.still_cycles >= 3;
        let e = target - self.position;
        let mut wanted = (e / cycle).clamp(-vmax, vmax);
        if still {
            // The fastest speed from which braking at `a`, one cycle at a time, stops within
            // |e|: v with v·dt + (v − a·dt)·dt + … ≤ |e|.
            let adt = a * cycle;
            let brake = adt * (-0.5 + (0.25 + 2.0 * e.abs() / (adt * cycle)).sqrt());
            wanted = wanted.clamp(-brake, brake);
        }
        let dv = a * cycle;
        let v = wanted.clamp(self.velocity - dv, self.velocity + dv);
        let mut to = self.position + v * cycle;
        if still && (to - target) * e > 0.0 {
            to = target;
        }
        self.velocity = (to - self.position) / cycle;
        if let Some(b) = stop_below {
            if to < b as f32 && self.position >= b as f32 {
                to = b as f32;
                self.velocity = 0.0;
            }
        }
        self.position = to;
    }

    fn tpdo(&self) -> Message {
        Message::Actual {
            node: self.spec.node,
            status: self.state.status(),
            position: self.position.round() as i32,
        }
    }

    /// Powered up again where it stands: [`SimDrive::new`] at its position, and the boot-up
    /// message.
    fn power_up(&mut self, out: &mut Vec<Message>) {
        let spec = DriveSpec {
            start: self.position.round() as i32,
            ..self.spec
        };
        *self = SimDrive::new(spec);
        out.push(Message::Heartbeat {
            node: spec.node,
            state: NmtState::BootUp,
        });
    }

    fn fault(&mut self, code: u16, out: &mut Vec<Message>) {
        self.state = State::Fault;
        out.push(Message::Emcy {
            node: self.spec.node,
            code,
            register: 0x01,
            vendor: [0; 5],
        });
    }

    /// Takes one message off the bus; the answers go to `out`.
    pub fn on_message(&mut self, m: &Message, inj: &Injected, cycle: f32, out: &mut Vec<Message>) {
        let me = self.spec.node;
        match *m {
            Message::Nmt { command, node } if node.is_none() || node == Some(me) => {
                self.nmt = match command {
                    NmtCommand::Start => NmtState::Operational,
                    NmtCommand::Stop => NmtState::Stopped,
                    NmtCommand::EnterPreOperational => NmtState::PreOperational,
                    NmtCommand::ResetNode | NmtCommand::ResetCommunication => {
                        out.push(Message::Heartbeat {
                            node: me,
                            state: NmtState::BootUp,
                        });
                        NmtState::PreOperational
                    }
                };
            }
            Message::SdoWrite {
                node,
                index,
                sub,
                value,
                ..
            } if node == me && self.nmt != NmtState::Stopped => {
                let ok = match (index, sub) {
                    (0x6060, 0) => {
                        self.mode = value as u8 as i8;
                        true
                    }
                    (0x1017, 0) => {
                        self.heartbeat_ms = value as u16;
                        true
                    }
                    (0x60C2, 1) | (0x60C2, 2) => true,
                    _ => false,
                };
                out.push(Message::SdoReply {
                    node: me,
                    index,
                    sub,
                    abort: (!ok).then_some(ABORT_NO_OBJECT),
                });
            }
            Message::Target {
                node,
                control,
                position,
            } if node == me && self.nmt == NmtState::Operational => {
                self.control = control;
                self.target = position;
            }
            Message::Sync { .. } if self.nmt == NmtState::Operational => {
                self.state = next_state(self.state, self.control);
                let following =
                    self.state == State::OperationEnabled && self.mode == MODE_CSP && !inj.stuck;
                if following && (self.target < self.spec.lower || self.target > self.spec.upper) {
                    self.fault(EMCY_REFERENCE_LIMIT, out);
                    self.velocity = 0.0;
                } else if following {
                    self.follow(self.target as f32, cycle, inj.stop_below);
                    self.targets_taken += 1;
                } else if self.state == State::QuickStopActive {
                    // Brakes to a stop where it is going.
                    let v = self.velocity;
                    let dv = self.spec.quick_stop_deceleration * cycle;
                    self.velocity = v.signum() * (v.abs() - dv).max(0.0);
                    self.position += self.velocity * cycle;
                } else {
                    // Disabled or in fault: the brake holds it.
                    self.velocity = 0.0;
                }
                out.push(self.tpdo());
            }
            _ => {}
        }
    }

    /// Heartbeat due at `now`, if any.
    pub fn tick(&mut self, now: Instant, out: &mut Vec<Message>) {
        if self.heartbeat_ms == 0 {
            return;
        }
        let due = self
            .last_heartbeat
            .is_none_or(|t| now - t >= Duration::from_millis(self.heartbeat_ms as u64));
        if due {
            self.last_heartbeat = Some(now);
            out.push(Message::Heartbeat {
                node: self.spec.node,
                state: self.nmt,
            });
        }
    }
}

/// The guard of `m` if it is free now (a poisoned one too: its holder's writes are whole).
fn try_lock<T>(m: &Mutex<T>) -> Option<std::sync::MutexGuard<'_, T>> {
    match m.try_lock() {
        Ok(g) => Some(g),
        Err(std::sync::TryLockError::Poisoned(p)) => Some(p.into_inner()),
        Err(std::sync::TryLockError::WouldBlock) => None,
    }
}

/// A rack of drives on one port, run by a thread.
pub struct Rack {
    /// The drives as the thread last published them (read their state; they are stepped by
    /// the thread).
    pub drives: Arc<Mutex<Vec<SimDrive>>>,
    /// Faults to inject, one per drive.
    pub injected: Arc<Mutex<Vec<Injected>>>,
    /// Frames taken off the bus that were not this profile's.
    pub foreign: Arc<AtomicU64>,
    /// Frames the interface refused to send (each a drive's answer the bus never carried).
    pub send_errors: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Rack {
    /// Starts `specs` on `port`; `cycle` is the SYNC period the drives assume for their speed
    /// bound (s).
    pub fn start(port: Box<dyn CanPort>, specs: &[DriveSpec], cycle: f32) -> Rack {
        Self::start_with_priority(port, specs, cycle, 0)
    }

    /// [`Rack::start`] with the drives' thread SCHED_FIFO at `priority` (1–99; 0: normal) —
    /// real drives have processors of their own; a simulated one must not lag behind the bus.
    /// If the system refuses, the thread runs at normal priority.
    pub fn start_with_priority(
        mut port: Box<dyn CanPort>,
        specs: &[DriveSpec],
        cycle: f32,
        priority: i32,
    ) -> Rack {
        let mut local: Vec<SimDrive> = specs.iter().map(|s| SimDrive::new(*s)).collect();
        let drives = Arc::new(Mutex::new(local.clone()));
        let injected = Arc::new(Mutex::new(vec![Injected::default(); specs.len()]));
        let foreign = Arc::new(AtomicU64::new(0));
        let send_errors = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (d, inj, fo, se, st) = (
            drives.clone(),
            injected.clone(),
            foreign.clone(),
            send_errors.clone(),
            stop.clone(),
        );
        let thread = std::thread::Builder::new()
            .name("hil-drives".into())
            .spawn(move || {
                if priority > 0 {
                    if let Err(e) =
                        gpmp_adapter::io::realtime::make_current_thread_realtime(priority)
                    {
                        eprintln!("hil drives: normal priority ({e})");
                    }
                }
                let mut out = Vec::new();
                // Boot-up messages.
                for dr in &local {
                    let _ = port.send(
                        &Message::Heartbeat {
                            node: dr.spec.node,
                            state: NmtState::BootUp,
                        }
                        .emit(),
                    );
                }
                // The drives are this thread's; the shared copies are only tried, never waited
                // for: whoever reads or injects runs at normal priority, and a holder preempted
                // must not silence the drives (they go on with the faults last taken in).
                let mut injs = vec![Injected::default(); local.len()];
                while !st.load(Ordering::SeqCst) {
                    let mut got = false;
                    if let Some(mut shared) = try_lock(&inj) {
                        injs.clone_from(&shared);
                        // An EMCY and a reboot happen once: taken in here.
                        shared.iter_mut().for_each(|i| {
                            i.emcy = None;
                            i.reboot = false;
                        });
                    }
                    while let Ok(Some(r)) = port.recv() {
                        got = true;
                        let f: CanFrame = match r {
                            Received::Frame(f) => f,
                            Received::Foreign(_) => {
                                fo.fetch_add(1, Ordering::Relaxed);
                                continue;
                            }
                        };
                        let Ok(m) = Message::parse(&f) else {
                            fo.fetch_add(1, Ordering::Relaxed);
                            continue;
                        };
                        for (dr, i) in local.iter_mut().zip(&injs) {
                            let mut o = Vec::new();
                            dr.on_message(&m, i, cycle, &mut o);
                            if !i.silent {
                                out.extend(o);
                            }
                        }
                    }
                    let now = Instant::now();
                    for (dr, i) in local.iter_mut().zip(injs.iter_mut()) {
                        let mut o = Vec::new();
                        if std::mem::take(&mut i.reboot) {
                            dr.power_up(&mut o);
                        }
                        if let Some(code) = i.emcy.take() {
                            dr.fault(code, &mut o);
                        }
                        dr.tick(now, &mut o);
                        if !i.silent {
                            out.extend(o);
                        }
                    }
                    for m in out.drain(..) {
                        if port.send(&m.emit()).is_err() {
                            se.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    if let Some(mut shared) = try_lock(&d) {
                        shared.clone_from(&local);
                    }
                    if !got {
                        std::thread::sleep(Duration::from_micros(200));
                    }
                }
            })
            .ok();
        Rack {
            drives,
            injected,
            foreign,
            send_errors,
            stop,
            thread,
        }
    }

    /// Sets drive `i`'s injected faults.
    pub fn inject(&self, i: usize, f: impl FnOnce(&mut Injected)) {
        if let Some(x) = self
            .injected
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get_mut(i)
        {
            f(x);
        }
    }

    /// Drive `i`'s state and position (counts).
    pub fn drive(&self, i: usize) -> Option<(State, NmtState, f32)> {
        self.drives
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(i)
            .map(|d| (d.state, d.nmt, d.position))
    }
}

impl Drop for Rack {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The drives a setup's axes describe, standing at `start` (one position per axis, in units).
pub fn specs_for(setup: &gpmp_adapter::formats::config::Setup, start: &[f32]) -> Vec<DriveSpec> {
    setup
        .axes
        .iter()
        .zip(&setup.drives)
        .zip(start)
        .map(|((a, d), &s)| {
            let (lower, upper) = a.count_limits();
            DriveSpec {
                node: d.node,
                lower,
                upper,
                // A little above the limit the adapter clamps to, so a clamped target is followed.
                max_velocity: 1.05 * a.limit.velocity * a.counts_per_unit,
                // The planner's trajectories accelerate at twice the speed limit per second, the
                // gripper's moves start at full speed: reaching full speed in 0.1 s, the drives
                // follow the first exactly and lag the second by a twentieth of its speed.
                max_acceleration: 10.0 * a.limit.velocity * a.counts_per_unit,
                // From full speed to rest in 25 ms (0.039 rad at the UR5e's 3.14 rad/s): the arm stays
                // within the adapter's 0.05 rad of the path it was on.
                quick_stop_deceleration: 40.0 * a.limit.velocity * a.counts_per_unit,
                start: (s * a.counts_per_unit).round() as i32,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use gpmp_core::canopen::cia402::Command;

    const CYCLE: f32 = 0.004;
    /// 1 rad/s and 10 rad/s² at 83 443 counts per radian, as the reference arm's joints.
    const VMAX: f32 = 83_443.0;
    const AMAX: f32 = 834_430.0;

    fn enabled() -> SimDrive {
        let mut d = SimDrive::new(DriveSpec {
            node: NodeId::new(1).unwrap(),
            lower: -1_000_000,
            upper: 1_000_000,
            max_velocity: VMAX,
            max_acceleration: AMAX,
            quick_stop_deceleration: 4.0 * AMAX,
            start: 0,
        });
        d.nmt = NmtState::Operational;
        d.state = State::OperationEnabled;
        d.mode = MODE_CSP;
        d.control = Command::EnableOperation.controlword();
        d
    }

    /// One cycle with `target`; the position after it.
    fn cycle(d: &mut SimDrive, target: i32, control: Command) -> f32 {
        let mut out = Vec::new();
        let inj = Injected::default();
        let node = d.spec.node;
        let t = Message::Target {
            node,
            control: control.controlword(),
            position: target,
        };
        d.on_message(&t, &inj, CYCLE, &mut out);
        d.on_message(&Message::Sync { counter: None }, &inj, CYCLE, &mut out);
        d.position
    }

    #[test]
    fn a_step_is_followed_within_the_speed_and_acceleration_limits_without_overshoot() {
        let mut d = enabled();
        let (mut v0, mut p0) = (0.0f32, 0.0f32);
        let mut arrived = None;
        // Speeds from f32 positions of 10^5 counts carry a few counts/s of rounding.
        let tol = 1e-4 * VMAX;
        for k in 0..600 {
            let p = cycle(&mut d, 100_000, Command::EnableOperation);
            let v = (p - p0) / CYCLE;
            assert!(v.abs() <= VMAX + tol, "cycle {k}: {v} counts/s");
            // The cycle that lands on the target takes up what rounding to whole cycles left.
            let landing = p == 100_000.0 && p0 < 100_000.0;
            let dv = if landing {
                1.2 * AMAX * CYCLE
            } else {
                AMAX * CYCLE
            };
            assert!((v - v0).abs() <= dv + tol, "cycle {k}: {v0} → {v}");
            assert!(p <= 100_000.0, "cycle {k}: overshot to {p}");
            if p == 100_000.0 && arrived.is_none() {
                arrived = Some(k);
            }
            (v0, p0) = (v, p);
        }
        // 0.1 s to full speed, 0.1 s to stop, 1.1 s between: 1.3 s, 325 cycles.
        let k = arrived.expect("never arrived");
        assert!((320..=335).contains(&k), "arrived after {k} cycles");
        assert_eq!(cycle(&mut d, 100_000, Command::EnableOperation), 100_000.0);
    }

    #[test]
    fn a_trajectory_within_the_limits_is_followed_exactly_and_quick_stop_brakes() {
        let mut d = enabled();
        // The planner's profile: 2 rad/s² up to 0.9 rad/s.
        let mut target = 0.0f32;
        let mut v = 0.0f32;
        for _ in 0..200 {
            v = (v + 0.2 * AMAX * CYCLE).min(0.9 * VMAX);
            target += v * CYCLE;
            let p = cycle(&mut d, target.round() as i32, Command::EnableOperation);
            assert!((p - target.round()).abs() < 0.5, "{p} behind {target}");
        }
        // Quick stop at 0.9 rad/s: brakes at the quick-stop deceleration, then holds.
        let p0 = d.position;
        let mut last = p0;
        let mut speeds = Vec::new();
        for _ in 0..100 {
            let p = cycle(&mut d, target.round() as i32, Command::QuickStop);
            speeds.push((p - last) / CYCLE);
            last = p;
        }
        assert_eq!(d.state, State::QuickStopActive);
        let tol = 1e-4 * VMAX;
        assert!(speeds
            .windows(2)
            .all(|w| w[1] <= w[0] + tol && w[0] - w[1] <= 4.0 * AMAX * CYCLE + tol));
        assert_eq!(*speeds.last().unwrap(), 0.0);
        // 0.9 rad/s braked at 40 rad/s²: 0.0101 rad, 845 counts (less half a cycle's worth,
        // 150 counts: each cycle brakes before it moves).
        let run = last - p0;
        assert!((650.0..=850.0).contains(&run), "stopped {run} counts on");
    }
}
