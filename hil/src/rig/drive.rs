//! Simulated CiA 402 drives: the arm's joints and the gripper as CANopen nodes on a
//! [`CanPort`], strict where the standards are:
//!
//! - CiA 301: NMT (a reset gives back the power-up values and a boot-up), expedited SDO
//!   download and upload of the objects in [`Dictionary`] (a value out of an object's range is
//!   aborted, an unknown object too), heartbeat production (0x1017), the consumer heartbeat
//!   of the master (0x1016:01: watched from its first heartbeat; when it stops, EMCY 0x8130 and
//!   the NMT state 0x1029:01 says).
//! - CiA 402: the state machine of [`next_state`] — a controlword that is no transition from
//!   the drive's state is refused (the drive stays, sets the warning bit and counts it), a
//!   fault is left on bit 7's rising edge only, a quick stop ends as 0x605A says (braking at
//!   0x6085), the master's loss acted on as 0x6007 says, targets held to the software position
//!   limits 0x607D (statusword bit 11), the following error reported (bit 13) past the window
//!   0x6065 for longer than 0x6066.
//! - Cyclic synchronous position under a velocity and an acceleration bound (braking in time
//!   for the target), a TPDO per SYNC, an EMCY on a target outside the drive's hardware range.
//!
//! Faults are injected through [`Injected`]. The codec and the state machine's transitions are
//! core's.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use gpmp_adapter::io::can_port::{CanPort, Received};
use gpmp_core::canopen::cia402::{
    next_state, QuickStopOption, State, MODE_CSP, STATUS_FOLLOWING_ERROR, STATUS_WARNING,
};
use gpmp_core::canopen::wire::{CanFrame, Message, NmtCommand, NmtState, NodeId};

/// CiA 402 EMCY code "position reference limit".
pub const EMCY_REFERENCE_LIMIT: u16 = 0x8612;
/// CiA 301 EMCY code "life guard error or heartbeat error" (the master's heartbeat lost).
pub const EMCY_HEARTBEAT: u16 = 0x8130;
/// CiA 301 SDO abort "object does not exist in the object dictionary".
const ABORT_NO_OBJECT: u32 = 0x0602_0000;
/// CiA 301 SDO abort "value range of parameter exceeded".
const ABORT_RANGE: u32 = 0x0609_0030;
/// CiA 301 SDO abort "data type does not match, length of service parameter does not match".
const ABORT_LENGTH: u32 = 0x0607_0010;
/// Statusword bit 11: internal limit active (a target held to 0x607D).
const STATUS_INTERNAL_LIMIT: u16 = 1 << 11;

/// The objects a drive's dictionary holds beyond the PDOs, at their power-up values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dictionary {
    /// 0x6060 modes of operation.
    pub mode: i8,
    /// 0x1017 producer heartbeat time (ms; 0: none).
    pub heartbeat_ms: u16,
    /// 0x60C2:01 and :02, the interpolation time period.
    pub interpolation: (u8, i8),
    /// 0x1016:01: the consumer heartbeat's node (bits 16–23) and time (ms; 0: not watched).
    pub consumer: u32,
    /// 0x6007 abort connection option code.
    pub abort_connection: i16,
    /// 0x1029:01 error behaviour on a communication error.
    pub comm_error: u8,
    /// 0x605A quick-stop option code.
    pub quick_stop: QuickStopOption,
    /// 0x6085 quick-stop deceleration (counts/s²).
    pub quick_stop_deceleration: u32,
    /// 0x6065 following-error window (counts; 0xFFFFFFFF: off).
    pub following_window: u32,
    /// 0x6066 following-error time out (ms).
    pub following_time_ms: u16,
    /// 0x607D:01 and :02 software position limits (counts).
    pub limits: [i32; 2],
}

impl Dictionary {
    /// The power-up values (CiA 301 and 402's defaults where they give one) of a drive whose
    /// hardware spans `spec`.
    fn new(spec: &DriveSpec) -> Self {
        Self {
            mode: 0,
            heartbeat_ms: 0,
            interpolation: (1, -3),
            consumer: 0,
            // CiA 402's default: fault signal.
            abort_connection: 1,
            comm_error: 0,
            quick_stop: QuickStopOption::DEFAULT,
            quick_stop_deceleration: spec.quick_stop_deceleration as u32,
            following_window: u32::MAX,
            following_time_ms: 0,
            limits: [spec.lower, spec.upper],
        }
    }

    /// Object `index`:`sub` as (value, size in bytes), if it has it.
    fn read(&self, index: u16, sub: u8) -> Option<(u32, u8)> {
        Some(match (index, sub) {
            (0x6060, 0) => (self.mode as u8 as u32, 1),
            (0x1017, 0) => (self.heartbeat_ms as u32, 2),
            (0x60C2, 1) => (self.interpolation.0 as u32, 1),
            (0x60C2, 2) => (self.interpolation.1 as u8 as u32, 1),
            (0x1016, 1) => (self.consumer, 4),
            (0x6007, 0) => (self.abort_connection as u16 as u32, 2),
            (0x1029, 1) => (self.comm_error as u32, 1),
            (0x605A, 0) => (self.quick_stop.code() as u16 as u32, 2),
            (0x6085, 0) => (self.quick_stop_deceleration, 4),
            (0x6065, 0) => (self.following_window, 4),
            (0x6066, 0) => (self.following_time_ms as u32, 2),
            (0x607D, 1) => (self.limits[0] as u32, 4),
            (0x607D, 2) => (self.limits[1] as u32, 4),
            _ => return None,
        })
    }

    /// Writes `value` (`size` bytes) to `index`:`sub`; the SDO abort code when refused.
    fn write(&mut self, index: u16, sub: u8, value: u32, size: u8) -> Result<(), u32> {
        let (_, want) = self.read(index, sub).ok_or(ABORT_NO_OBJECT)?;
        if size != want {
            return Err(ABORT_LENGTH);
        }
        match (index, sub) {
            (0x6060, 0) => self.mode = value as u8 as i8,
            (0x1017, 0) => self.heartbeat_ms = value as u16,
            (0x60C2, 1) => self.interpolation.0 = value as u8,
            (0x60C2, 2) => self.interpolation.1 = value as u8 as i8,
            (0x1016, 1) => self.consumer = value,
            (0x6007, 0) => {
                let v = value as u16 as i16;
                if !(0..=3).contains(&v) {
                    return Err(ABORT_RANGE);
                }
                self.abort_connection = v;
            }
            (0x1029, 1) => {
                if value > 2 {
                    return Err(ABORT_RANGE);
                }
                self.comm_error = value as u8;
            }
            (0x605A, 0) => {
                self.quick_stop = QuickStopOption::new(value as u16 as i16).ok_or(ABORT_RANGE)?
            }
            (0x6085, 0) => self.quick_stop_deceleration = value,
            (0x6065, 0) => self.following_window = value,
            (0x6066, 0) => self.following_time_ms = value as u16,
            (0x607D, 1) => self.limits[0] = value as i32,
            (0x607D, 2) => self.limits[1] = value as i32,
            _ => return Err(ABORT_NO_OBJECT),
        }
        Ok(())
    }
}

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
    /// Its objects.
    pub dictionary: Dictionary,
    last_heartbeat: Option<Instant>,
    /// When the master's heartbeat was last heard (watched from the first one on).
    master_heard: Option<Instant>,
    /// The controlword last received, and the one the last SYNC acted on (a fault reset is
    /// bit 7's edge between them).
    control: u16,
    previous_control: u16,
    /// Controlwords it refused (no transition from its state).
    pub refused: u64,
    /// Times it acted on a lost master heartbeat.
    pub master_losses: u64,
    /// The last controlword was refused: the statusword's warning bit.
    warning: bool,
    /// The last target was held to the software limits: statusword bit 11.
    limited: bool,
    /// Since when its following error is past the window.
    following_since: Option<f32>,
    /// Seconds of SYNC cycles it has run (the following-error clock).
    clock: f32,
    /// When the last SYNC came: without SYNC the drive brakes a quick stop on its own clock.
    last_sync: Option<Instant>,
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
            dictionary: Dictionary::new(&spec),
            last_heartbeat: None,
            master_heard: None,
            control: 0,
            previous_control: 0,
            refused: 0,
            master_losses: 0,
            warning: false,
            limited: false,
            following_since: None,
            clock: 0.0,
            last_sync: None,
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
        let mut status = self.state.status();
        if self.warning {
            status |= STATUS_WARNING;
        }
        if self.limited {
            status |= STATUS_INTERNAL_LIMIT;
        }
        let window = self.dictionary.following_window;
        let late = self
            .following_since
            .is_some_and(|t| self.clock - t >= self.dictionary.following_time_ms as f32 / 1000.0);
        if window != u32::MAX && late {
            status |= STATUS_FOLLOWING_ERROR;
        }
        Message::Actual {
            node: self.spec.node,
            status,
            position: self.position.round() as i32,
        }
    }

    /// Powered up again where it stands: [`SimDrive::new`] at its position, and the boot-up
    /// message (what NMT reset node does too).
    fn power_up(&mut self, out: &mut Vec<Message>) {
        let spec = DriveSpec {
            start: self.position.round() as i32,
            ..self.spec
        };
        let (refused, losses) = (self.refused, self.master_losses);
        *self = SimDrive::new(spec);
        (self.refused, self.master_losses) = (refused, losses);
        out.push(Message::Heartbeat {
            node: spec.node,
            state: NmtState::BootUp,
        });
    }

    /// NMT reset communication: the communication objects (0x1000–0x1FFF) back to their
    /// power-up values, and the boot-up message; the drive's own state stays.
    fn reset_communication(&mut self, out: &mut Vec<Message>) {
        let fresh = Dictionary::new(&self.spec);
        self.dictionary.heartbeat_ms = fresh.heartbeat_ms;
        self.dictionary.consumer = fresh.consumer;
        self.dictionary.comm_error = fresh.comm_error;
        self.last_heartbeat = None;
        self.master_heard = None;
        self.nmt = NmtState::PreOperational;
        out.push(Message::Heartbeat {
            node: self.spec.node,
            state: NmtState::BootUp,
        });
    }

    /// The consumer heartbeat: the node and time (ms) of 0x1016:01, when set.
    fn watched(&self) -> Option<(u8, u64)> {
        let c = self.dictionary.consumer;
        let (node, ms) = (((c >> 16) & 0x7F) as u8, (c & 0xFFFF) as u64);
        (node != 0 && ms != 0).then_some((node, ms))
    }

    /// The master's heartbeat was not heard in time: EMCY 0x8130, the NMT state 0x1029:01
    /// says, the drive what 0x6007 says (CiA 301 7.2.8.3.2.2, CiA 402 0x6007).
    fn master_lost(&mut self, out: &mut Vec<Message>) {
        self.master_heard = None;
        self.master_losses += 1;
        out.push(Message::Emcy {
            node: self.spec.node,
            code: EMCY_HEARTBEAT,
            register: 0x10,
            vendor: [0; 5],
        });
        let quick_stop = gpmp_core::canopen::cia402::Command::QuickStop.controlword();
        match self.dictionary.abort_connection {
            1 => self.state = State::Fault,
            2 => self.state = State::SwitchOnDisabled,
            3 => {
                let option = self.dictionary.quick_stop;
                self.state = next_state(self.state, self.previous_control, quick_stop, option)
                    .unwrap_or(self.state);
                // The controlword in force is the master's no longer.
                self.control = quick_stop;
                self.previous_control = quick_stop;
            }
            _ => {}
        }
        match self.dictionary.comm_error {
            0 if self.nmt == NmtState::Operational => self.nmt = NmtState::PreOperational,
            2 => self.nmt = NmtState::Stopped,
            _ => {}
        }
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

    /// Takes one message off the bus at `now`; the answers go to `out`.
    pub fn on_message(
        &mut self,
        now: Instant,
        m: &Message,
        inj: &Injected,
        cycle: f32,
        out: &mut Vec<Message>,
    ) {
        let me = self.spec.node;
        match *m {
            Message::Nmt { command, node } if node.is_none() || node == Some(me) => match command {
                NmtCommand::Start => self.nmt = NmtState::Operational,
                NmtCommand::Stop => self.nmt = NmtState::Stopped,
                NmtCommand::EnterPreOperational => self.nmt = NmtState::PreOperational,
                NmtCommand::ResetNode => self.power_up(out),
                NmtCommand::ResetCommunication => self.reset_communication(out),
            },
            Message::Heartbeat { node, .. }
                if self.watched().is_some_and(|(n, _)| n == node.get()) =>
            {
                self.master_heard = Some(now);
            }
            Message::SdoWrite {
                node,
                index,
                sub,
                value,
                size,
            } if node == me && self.nmt != NmtState::Stopped => {
                let abort = self.dictionary.write(index, sub, value, size).err();
                out.push(Message::SdoReply {
                    node: me,
                    index,
                    sub,
                    abort,
                });
            }
            Message::SdoRead { node, index, sub }
                if node == me && self.nmt != NmtState::Stopped =>
            {
                out.push(match self.dictionary.read(index, sub) {
                    Some((value, size)) => Message::SdoUploaded {
                        node: me,
                        index,
                        sub,
                        value,
                        size,
                    },
                    None => Message::SdoReply {
                        node: me,
                        index,
                        sub,
                        abort: Some(ABORT_NO_OBJECT),
                    },
                });
            }
            Message::Target {
                node,
                control,
                position,
            } if node == me && self.nmt == NmtState::Operational => {
                // Both take effect at the next SYNC (a synchronous RPDO).
                self.control = control;
                let [lo, hi] = self.dictionary.limits;
                self.limited = position < lo || position > hi;
                self.target = position.clamp(lo, hi.max(lo));
            }
            Message::Sync { .. } if self.nmt == NmtState::Operational => {
                self.last_sync = Some(now);
                self.clock += cycle;
                let option = self.dictionary.quick_stop;
                match next_state(self.state, self.previous_control, self.control, option) {
                    Ok(s) => {
                        self.state = s;
                        self.warning = false;
                    }
                    Err(_) => {
                        if !self.warning {
                            self.refused += 1;
                        }
                        self.warning = true;
                    }
                }
                self.previous_control = self.control;
                let following = self.state == State::OperationEnabled
                    && self.dictionary.mode == MODE_CSP
                    && !inj.stuck;
                if following && (self.target < self.spec.lower || self.target > self.spec.upper) {
                    self.fault(EMCY_REFERENCE_LIMIT, out);
                    self.velocity = 0.0;
                } else if following {
                    self.follow(self.target as f32, cycle, inj.stop_below);
                    self.targets_taken += 1;
                } else if self.state == State::QuickStopActive {
                    self.brake(cycle);
                } else {
                    // Disabled or in fault: the brake holds it.
                    self.velocity = 0.0;
                }
                let error = (self.target as f32 - self.position).abs();
                let enabled = self.state == State::OperationEnabled;
                if enabled && error > self.dictionary.following_window as f32 {
                    self.following_since.get_or_insert(self.clock);
                } else {
                    self.following_since = None;
                }
                out.push(self.tpdo());
            }
            _ => {}
        }
    }

    /// One cycle of a quick stop: brakes to a stop where it is going, at 0x6085 (option 0: no
    /// braking, the drive function is off at once); transition 12 under options 0–4 once
    /// stopped.
    fn brake(&mut self, cycle: f32) {
        let option = self.dictionary.quick_stop;
        let v = self.velocity;
        let dv = self.dictionary.quick_stop_deceleration as f32 * cycle;
        self.velocity = if option.brakes() {
            v.signum() * (v.abs() - dv).max(0.0)
        } else {
            0.0
        };
        self.position += self.velocity * cycle;
        if self.velocity == 0.0 && !option.stays_in_quick_stop() {
            self.state = State::SwitchOnDisabled;
        }
    }

    /// What is due at `now` (`cycle` the SYNC period): the master's heartbeat overdue, a quick
    /// stop braked on the drive's own clock while no SYNC comes, its own heartbeat.
    pub fn tick(&mut self, now: Instant, cycle: f32, out: &mut Vec<Message>) {
        if let (Some((_, ms)), Some(t)) = (self.watched(), self.master_heard) {
            if now - t > Duration::from_millis(ms) {
                self.master_lost(out);
            }
        }
        let period = Duration::from_secs_f32(cycle);
        if self.state == State::QuickStopActive
            && self.last_sync.is_none_or(|t| now - t > 2 * period)
        {
            self.last_sync = Some(now);
            self.brake(cycle);
        }
        let hb = self.dictionary.heartbeat_ms;
        if hb == 0 {
            return;
        }
        let due = self
            .last_heartbeat
            .is_none_or(|t| now - t >= Duration::from_millis(hb as u64));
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
                        let now = Instant::now();
                        for (dr, i) in local.iter_mut().zip(&injs) {
                            let mut o = Vec::new();
                            dr.on_message(now, &m, i, cycle, &mut o);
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
                        dr.tick(now, cycle, &mut o);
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

    /// Controlwords drive `i` refused so far (no transition from its state).
    pub fn refused(&self, i: usize) -> Option<u64> {
        self.drives
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(i)
            .map(|d| d.refused)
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
        d.dictionary.mode = MODE_CSP;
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
        let now = Instant::now();
        d.on_message(now, &t, &inj, CYCLE, &mut out);
        d.on_message(now, &Message::Sync { counter: None }, &inj, CYCLE, &mut out);
        d.position
    }

    /// The master's heartbeat watched (0x1016) from its first beat: when it stops for longer
    /// than the consumer time, the drive reports EMCY 0x8130, quick-stops as 0x6007 = 3 says,
    /// brakes on its own clock without SYNC, ends disabled (0x605A = 2) and goes
    /// pre-operational (0x1029 = 0).
    #[test]
    fn a_drive_that_loses_the_masters_heartbeat_quick_stops_by_itself() {
        let mut d = enabled();
        let (mut out, inj) = (Vec::new(), Injected::default());
        let t0 = Instant::now();
        let node = d.spec.node;
        let sdo = |d: &mut SimDrive, index: u16, sub: u8, value: u32, size: u8| {
            let mut o = Vec::new();
            let w = Message::SdoWrite {
                node,
                index,
                sub,
                value,
                size,
            };
            d.on_message(t0, &w, &inj, CYCLE, &mut o);
            assert_eq!(
                o,
                [Message::SdoReply {
                    node,
                    index,
                    sub,
                    abort: None
                }]
            );
        };
        sdo(&mut d, 0x1016, 1, (127 << 16) | 100, 4);
        sdo(&mut d, 0x6007, 0, 3, 2);
        // A value out of 0x605A's range is refused; an unknown object too.
        let mut o = Vec::new();
        let bad = Message::SdoWrite {
            node,
            index: 0x605A,
            sub: 0,
            value: 9,
            size: 2,
        };
        d.on_message(t0, &bad, &inj, CYCLE, &mut o);
        assert!(matches!(
            o[..],
            [Message::SdoReply {
                abort: Some(ABORT_RANGE),
                ..
            }]
        ));
        // Not watched before the first heartbeat.
        d.tick(t0 + Duration::from_secs(1), CYCLE, &mut out);
        assert!(out.is_empty() && d.state == State::OperationEnabled);
        let beat = Message::Heartbeat {
            node: NodeId::new(127).unwrap(),
            state: NmtState::Operational,
        };
        d.velocity = 0.5 * VMAX;
        d.on_message(t0, &beat, &inj, CYCLE, &mut out);
        d.tick(t0 + Duration::from_millis(90), CYCLE, &mut out);
        assert!(out.is_empty());
        d.tick(t0 + Duration::from_millis(101), CYCLE, &mut out);
        assert!(out.iter().any(|m| matches!(
            m,
            Message::Emcy {
                code: EMCY_HEARTBEAT,
                ..
            }
        )));
        assert_eq!(d.state, State::QuickStopActive);
        assert_eq!(d.nmt, NmtState::PreOperational);
        assert_eq!(d.master_losses, 1);
        // No SYNC comes: it brakes on its own clock and ends in switch on disabled.
        let mut t = t0 + Duration::from_millis(101);
        for _ in 0..200 {
            t += Duration::from_millis(4);
            d.tick(t, CYCLE, &mut out);
        }
        assert_eq!(d.velocity, 0.0);
        assert_eq!(d.state, State::SwitchOnDisabled);
        // Once: the watch starts again only with the next heartbeat.
        assert_eq!(d.master_losses, 1);
    }

    #[test]
    fn commands_the_state_machine_refuses_are_counted_and_a_fault_resets_on_the_edge_only() {
        let mut d = enabled();
        d.state = State::SwitchOnDisabled;
        let pos = d.position as i32;
        cycle(&mut d, pos, Command::EnableOperation);
        assert_eq!((d.state, d.refused), (State::SwitchOnDisabled, 1));
        // The warning bit is set while it refuses.
        assert_ne!(
            match d.tpdo() {
                Message::Actual { status, .. } => status & STATUS_WARNING,
                _ => 0,
            },
            0
        );
        d.state = State::Fault;
        cycle(&mut d, pos, Command::FaultReset);
        assert_eq!(d.state, State::SwitchOnDisabled);
        d.state = State::Fault;
        // Held high: no new edge.
        cycle(&mut d, pos, Command::FaultReset);
        assert_eq!(d.state, State::Fault);
        cycle(&mut d, pos, Command::DisableVoltage);
        cycle(&mut d, pos, Command::FaultReset);
        assert_eq!(d.state, State::SwitchOnDisabled);
        // Targets beyond the software limits are held to them (statusword bit 11).
        d.dictionary.limits = [-1000, 1000];
        for c in [
            Command::Shutdown,
            Command::SwitchOn,
            Command::EnableOperation,
        ] {
            cycle(&mut d, 0, c);
        }
        assert_eq!(d.state, State::OperationEnabled);
        for _ in 0..200 {
            cycle(&mut d, 5000, Command::EnableOperation);
        }
        assert_eq!(d.position, 1000.0);
        assert!(
            matches!(d.tpdo(), Message::Actual { status, .. } if status & STATUS_INTERNAL_LIMIT != 0)
        );
    }

    /// A drive whose target runs away from it (a blocked joint) reports the following error
    /// (statusword bit 13) once it has been past 0x6065 for 0x6066, not before.
    #[test]
    fn a_following_error_is_reported_past_the_window_for_longer_than_the_time() {
        let mut d = enabled();
        d.dictionary.following_window = 1000;
        d.dictionary.following_time_ms = 20;
        let inj = Injected {
            stuck: true,
            ..Injected::default()
        };
        let (node, now) = (d.spec.node, Instant::now());
        let bit = |d: &SimDrive| match d.tpdo() {
            Message::Actual { status, .. } => status & STATUS_FOLLOWING_ERROR != 0,
            _ => false,
        };
        let mut reported_at = None;
        for k in 0..20 {
            let mut out = Vec::new();
            let t = Message::Target {
                node,
                control: Command::EnableOperation.controlword(),
                position: 600 * k,
            };
            d.on_message(now, &t, &inj, CYCLE, &mut out);
            d.on_message(now, &Message::Sync { counter: None }, &inj, CYCLE, &mut out);
            if bit(&d) && reported_at.is_none() {
                reported_at = Some(k);
            }
        }
        // Past 1000 counts from cycle 2 on (1200), 20 ms = 5 cycles later.
        assert_eq!(reported_at, Some(7));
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
        // Under the default option (2) the stopped drive ends in switch on disabled.
        assert_eq!(d.state, State::SwitchOnDisabled);
        assert_eq!(d.refused, 0);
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
