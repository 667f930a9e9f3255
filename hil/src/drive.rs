//! Simulated CiA 402 drives: the arm's joints and the gripper as CANopen nodes on a
//! [`CanPort`] — NMT, the SDO objects the adapter sets up, the CiA 402 state machine, cyclic
//! synchronous position under a velocity bound, a TPDO per SYNC, heartbeats, and an EMCY on a
//! target outside the drive's range. Faults are injected through [`Injected`]. The codec and
//! the state machine's transitions are core's, the same the adapter's master uses.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use gpmp_adapter::can_port::{CanPort, Received};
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
    mode: i8,
    heartbeat_ms: u16,
    last_heartbeat: Option<Instant>,
    control: u16,
    target: i32,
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
            mode: 0,
            heartbeat_ms: 0,
            last_heartbeat: None,
            control: 0,
            target: spec.start,
            targets_taken: 0,
        }
    }

    fn tpdo(&self) -> Message {
        Message::Actual {
            node: self.spec.node,
            status: self.state.status(),
            position: self.position.round() as i32,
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
                    (0x60C2, 1) => true,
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
                if self.state == State::OperationEnabled && self.mode == MODE_CSP && !inj.stuck {
                    if self.target < self.spec.lower || self.target > self.spec.upper {
                        self.fault(EMCY_REFERENCE_LIMIT, out);
                    } else {
                        let step = self.spec.max_velocity * cycle;
                        let mut to =
                            self.position + (self.target as f32 - self.position).clamp(-step, step);
                        if let Some(b) = inj.stop_below {
                            // Jaws meeting an object stop there, unless already past it.
                            if to < b as f32 && self.position >= b as f32 {
                                to = b as f32;
                            }
                        }
                        self.position = to;
                        self.targets_taken += 1;
                    }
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

/// A rack of drives on one port, run by a thread.
pub struct Rack {
    /// The drives (read their state; they are stepped by the thread).
    pub drives: Arc<Mutex<Vec<SimDrive>>>,
    /// Faults to inject, one per drive.
    pub injected: Arc<Mutex<Vec<Injected>>>,
    /// Frames taken off the bus that were not this profile's.
    pub foreign: Arc<Mutex<u64>>,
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
        let drives = Arc::new(Mutex::new(
            specs.iter().map(|s| SimDrive::new(*s)).collect::<Vec<_>>(),
        ));
        let injected = Arc::new(Mutex::new(vec![Injected::default(); specs.len()]));
        let foreign = Arc::new(Mutex::new(0u64));
        let stop = Arc::new(AtomicBool::new(false));
        let (d, inj, fo, st) = (
            drives.clone(),
            injected.clone(),
            foreign.clone(),
            stop.clone(),
        );
        let thread = std::thread::Builder::new()
            .name("hil-drives".into())
            .spawn(move || {
                if priority > 0 {
                    if let Err(e) = gpmp_adapter::realtime::make_current_thread_realtime(priority) {
                        eprintln!("hil drives: normal priority ({e})");
                    }
                }
                let mut out = Vec::new();
                // Boot-up messages.
                for dr in d.lock().unwrap_or_else(|p| p.into_inner()).iter() {
                    let _ = port.send(
                        &Message::Heartbeat {
                            node: dr.spec.node,
                            state: NmtState::BootUp,
                        }
                        .emit(),
                    );
                }
                let mut injs: Vec<Injected> = Vec::new();
                while !st.load(Ordering::SeqCst) {
                    let mut got = false;
                    // The injected faults as they stand for this batch of frames.
                    injs.clone_from(&inj.lock().unwrap_or_else(|p| p.into_inner()));
                    while let Ok(Some(r)) = port.recv() {
                        got = true;
                        let f: CanFrame = match r {
                            Received::Frame(f) => f,
                            Received::Foreign(_) => {
                                *fo.lock().unwrap_or_else(|p| p.into_inner()) += 1;
                                continue;
                            }
                        };
                        let Ok(m) = Message::parse(&f) else {
                            *fo.lock().unwrap_or_else(|p| p.into_inner()) += 1;
                            continue;
                        };
                        let mut ds = d.lock().unwrap_or_else(|p| p.into_inner());
                        for (dr, i) in ds.iter_mut().zip(&injs) {
                            let mut o = Vec::new();
                            dr.on_message(&m, i, cycle, &mut o);
                            if !i.silent {
                                out.extend(o);
                            }
                        }
                    }
                    {
                        let mut ds = d.lock().unwrap_or_else(|p| p.into_inner());
                        let mut injs = inj.lock().unwrap_or_else(|p| p.into_inner());
                        let now = Instant::now();
                        for (dr, i) in ds.iter_mut().zip(injs.iter_mut()) {
                            let mut o = Vec::new();
                            if let Some(code) = i.emcy.take() {
                                dr.fault(code, &mut o);
                            }
                            dr.tick(now, &mut o);
                            if !i.silent {
                                out.extend(o);
                            }
                        }
                    }
                    for m in out.drain(..) {
                        let _ = port.send(&m.emit());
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
pub fn specs_for(setup: &gpmp_adapter::config::Setup, start: &[f32]) -> Vec<DriveSpec> {
    setup
        .axes
        .iter()
        .zip(&setup.drives)
        .zip(start)
        .map(|((a, d), &s)| DriveSpec {
            node: d.node,
            lower: (a.limit.lower * a.counts_per_unit).floor() as i32,
            upper: (a.limit.upper * a.counts_per_unit).ceil() as i32,
            // A little above the limit the adapter clamps to, so a clamped target is followed.
            max_velocity: 1.05 * a.limit.velocity * a.counts_per_unit,
            start: (s * a.counts_per_unit).round() as i32,
        })
        .collect()
}
