//! The CANopen master of the arm's drives as a pure state machine over timestamps: it takes
//! the frames the bus delivered and the time, and gives the frames to send this cycle.
//!
//! - **Setup.** Each drive is written its setup over SDO ([`setup_writes`]: CSP mode, its
//!   heartbeat, the interpolation period, the master's heartbeat to watch (0x1016) and what to
//!   do when it stops (0x6007, 0x1029), the quick-stop option and ramp, the following-error
//!   window and time, the software position limits), and every object is read back and
//!   compared. Then NMT start, and each drive is walked through CiA 402 from the state it
//!   reports to operation enabled (a fault reset is the rising edge of controlword bit 7).
//! - **Master loss.** The master produces its own heartbeat every cycle it runs; a drive that
//!   stops hearing it acts on its own, as 0x6007 says (quick stop).
//! - **Supervision.** An EMCY, a heartbeat silent past its timeout, a following error above its
//!   threshold, the statusword's fault bit or a drive leaving NMT operational halts every drive
//!   in quick stop in the same cycle. The drives stay halted until [`Master::resume`], which is
//!   refused while the cause is still there; whoever calls it decides (the adapter asks its
//!   operator or its fault policy).
//! - **NMT master.** A node's boot-up sets it up again; a setup write left unanswered (a drive
//!   not powered yet) is sent again with a growing wait; a node is held to its heartbeat only
//!   once it was set up to produce one.
//! - **End.** [`Master::shut_down`] quick-stops and then disables every drive (disable voltage);
//!   [`Master::is_off`] says when they all report it.
//!
//! What it decided on its own is queued as [`Event`]s for the log. The adapter owns the socket
//! and the clock; the tests drive this with simulated time.

use super::cia402::{
    towards_enabled, Command, QuickStopOption, State, MODE_CSP, STATUS_FAULT,
    STATUS_FOLLOWING_ERROR,
};
use super::wire::{CanFrame, Message, NmtCommand, NmtState, NodeId, WireError};

/// Drives one master handles (six joints and a gripper, and one to spare).
pub const MAX_DRIVES: usize = 8;
/// Frames one cycle may send: an NMT command, one SDO and one RPDO per drive, the master's
/// heartbeat, SYNC.
pub const MAX_OUT: usize = 2 * MAX_DRIVES + 3;

/// Frames to send in one cycle.
pub type Outbox = heapless::Vec<CanFrame, MAX_OUT>;

/// Timing and thresholds of the bus (all times in microseconds).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MasterConfig {
    /// The SYNC period (µs).
    pub cycle_us: u32,
    /// The heartbeat each drive is set up to produce (ms, object 0x1017).
    pub heartbeat_ms: u16,
    /// A drive not heard (heartbeat or TPDO) for this long is lost (µs).
    pub heartbeat_timeout_us: u32,
    /// How long the first attempt of a setup write waits for its answer before it is sent
    /// again (µs); each further attempt waits twice as long, up to 2^[`SETUP_BACKOFF_DOUBLINGS`]
    /// times this.
    pub sdo_timeout_us: u32,
    /// Cycles a drive's reported position may lag the targets sent, 1 to [`MAX_TARGET_LAG`]:
    /// the following error is the position's distance to the nearest of that many targets.
    pub target_lag: u8,
    /// The master's own node id (1–127, no drive's): its heartbeat's COB-ID is 0x700 + this.
    pub node: u8,
    /// The master's heartbeat period (ms).
    pub master_heartbeat_ms: u16,
    /// How long each drive waits for the master's heartbeat before it acts on its own (ms,
    /// its consumer heartbeat time 0x1016:01); more than `master_heartbeat_ms`.
    pub master_timeout_ms: u16,
    /// How the drives end a quick stop (0x605A).
    pub quick_stop: QuickStopOption,
    /// What a drive does when it loses the master (0x6007: 0 nothing, 1 fault, 2 disable
    /// voltage, 3 quick stop).
    pub abort_connection: i16,
    /// The NMT state a drive goes to on a communication error such as a lost master heartbeat
    /// (0x1029:01: 0 pre-operational, 1 no change, 2 stopped).
    pub comm_error: u8,
}

impl Default for MasterConfig {
    fn default() -> Self {
        Self {
            cycle_us: 4_000,
            heartbeat_ms: 20,
            heartbeat_timeout_us: 100_000,
            sdo_timeout_us: 200_000,
            target_lag: TARGET_LAG as u8,
            node: 127,
            master_heartbeat_ms: 20,
            master_timeout_ms: 100,
            quick_stop: QuickStopOption::DEFAULT,
            abort_connection: ABORT_CONNECTION_QUICK_STOP,
            comm_error: 0,
        }
    }
}

/// 0x6007's "quick stop" (CiA 402): what a drive that loses its master should do.
pub const ABORT_CONNECTION_QUICK_STOP: i16 = 3;

/// One drive as the master knows it.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DriveConfig {
    /// Its node id.
    pub node: NodeId,
    /// Largest |target − actual| tolerated (counts).
    pub following_error: u32,
    /// For a gripper's drive (0: none): how far below where its jaws stand a target is sent at
    /// most (counts; closing lowers the position). Jaws that an object stops press on it with
    /// this much error and no more — the force limit of a gripper's own grip — instead of
    /// running into the following error while the planned target closes on past the object
    /// (an object wider than it was seen). Less than `following_error`.
    pub grip_lead: u32,
    /// How long the drive tolerates more than `following_error` before it reports it (ms,
    /// 0x6066).
    pub following_error_time_ms: u16,
    /// Its software position limits, lowest and highest (counts, 0x607D).
    pub position_limits: [i32; 2],
    /// The deceleration of its quick stop (counts/s², 0x6085).
    pub quick_stop_deceleration: u32,
}

/// Why the drives were halted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// The adapter asked for it (a signal, an error of its own).
    Requested,
    /// A drive sent an emergency.
    Emcy {
        /// The drive.
        node: u8,
        /// Its error code.
        code: u16,
    },
    /// A drive was not heard within the heartbeat timeout.
    HeartbeatLost {
        /// The drive.
        node: u8,
    },
    /// A drive's position fell too far behind its target.
    FollowingError {
        /// The drive.
        node: u8,
        /// |target − actual| (counts).
        error: u32,
    },
    /// A drive's statusword reports a fault.
    DriveFault {
        /// The drive.
        node: u8,
        /// The statusword.
        status: u16,
    },
    /// A drive left operation enabled by itself while targets were streamed.
    NotEnabled {
        /// The drive.
        node: u8,
        /// The statusword.
        status: u16,
    },
    /// A drive left NMT operational (rebooted, stopped).
    LeftOperational {
        /// The drive.
        node: u8,
    },
    /// A drive refused its setup (an unanswered one is sent again instead, [`Event::SetupRetry`]).
    Setup {
        /// The drive.
        node: u8,
        /// Object written or read back.
        index: u16,
        /// Its sub-index.
        sub: u8,
        /// The SDO abort code.
        abort: u32,
    },
    /// A setup object read back is not what was written (the drive limited or ignored it).
    SetupMismatch {
        /// The drive.
        node: u8,
        /// Object.
        index: u16,
        /// Its sub-index.
        sub: u8,
        /// Written.
        wrote: u32,
        /// Read back.
        read: u32,
    },
    /// A drive stays in fault after its fault resets.
    ResetFailed {
        /// The drive.
        node: u8,
        /// The statusword.
        status: u16,
    },
}

/// What kind of fault, for a policy that treats kinds differently (which may resume on their
/// own, how often).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum FaultKind {
    /// [`Fault::Requested`].
    Requested,
    /// [`Fault::Emcy`].
    Emcy,
    /// [`Fault::HeartbeatLost`].
    HeartbeatLost,
    /// [`Fault::FollowingError`].
    FollowingError,
    /// [`Fault::DriveFault`] and [`Fault::ResetFailed`].
    DriveFault,
    /// [`Fault::NotEnabled`].
    NotEnabled,
    /// [`Fault::LeftOperational`].
    LeftOperational,
    /// [`Fault::Setup`] and [`Fault::SetupMismatch`].
    Setup,
}

impl Fault {
    /// Its kind.
    pub fn kind(&self) -> FaultKind {
        match self {
            Fault::Requested => FaultKind::Requested,
            Fault::Emcy { .. } => FaultKind::Emcy,
            Fault::HeartbeatLost { .. } => FaultKind::HeartbeatLost,
            Fault::FollowingError { .. } => FaultKind::FollowingError,
            Fault::DriveFault { .. } | Fault::ResetFailed { .. } => FaultKind::DriveFault,
            Fault::NotEnabled { .. } => FaultKind::NotEnabled,
            Fault::LeftOperational { .. } => FaultKind::LeftOperational,
            Fault::Setup { .. } | Fault::SetupMismatch { .. } => FaultKind::Setup,
        }
    }
}

impl core::fmt::Display for Fault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Fault::Requested => write!(f, "quick stop requested"),
            Fault::Emcy { node, code } => write!(f, "node {node}: emergency 0x{code:04X}"),
            Fault::HeartbeatLost { node } => write!(f, "node {node}: heartbeat lost"),
            Fault::FollowingError { node, error } => {
                write!(f, "node {node}: following error of {error} counts")
            }
            Fault::DriveFault { node, status } => {
                write!(f, "node {node}: drive fault (statusword 0x{status:04X})")
            }
            Fault::NotEnabled { node, status } => {
                write!(
                    f,
                    "node {node}: left operation enabled (statusword 0x{status:04X})"
                )
            }
            Fault::LeftOperational { node } => write!(f, "node {node}: left NMT operational"),
            Fault::Setup {
                node,
                index,
                sub,
                abort,
            } => write!(
                f,
                "node {node}: setup of 0x{index:04X}:{sub:02X} aborted (0x{abort:08X})"
            ),
            Fault::SetupMismatch {
                node,
                index,
                sub,
                wrote,
                read,
            } => write!(
                f,
                "node {node}: 0x{index:04X}:{sub:02X} reads back 0x{read:X}, 0x{wrote:X} was written"
            ),
            Fault::ResetFailed { node, status } => write!(
                f,
                "node {node}: still in fault after {FAULT_RESETS} fault resets (statusword 0x{status:04X})"
            ),
        }
    }
}

impl core::error::Error for Fault {}

/// Something the master did on its own that the log should name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// A node announced its boot-up: its setup starts again.
    BootUp {
        /// The node.
        node: u8,
    },
    /// A setup write was not answered in time and is sent again.
    SetupRetry {
        /// The node.
        node: u8,
        /// Object written.
        index: u16,
        /// Which attempt this is (2 for the first retry).
        attempt: u32,
        /// How long this attempt waits for its answer (µs).
        wait_us: u64,
    },
    /// Every drive was set up and NMT start was sent.
    Started,
}

impl core::fmt::Display for Event {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Event::BootUp { node } => write!(f, "node {node}: boot-up, set up again"),
            Event::SetupRetry {
                node,
                index,
                attempt,
                wait_us,
            } => write!(
                f,
                "node {node}: setup of 0x{index:04X} not answered, attempt {attempt} waits {} ms",
                wait_us / 1000
            ),
            Event::Started => write!(f, "every drive set up, NMT start sent"),
        }
    }
}

/// Events a master keeps until they are taken ([`Master::take_event`]); beyond, the oldest
/// are dropped and counted ([`Counters::events_dropped`]).
pub const MAX_EVENTS: usize = 16;

/// The longest wait for one setup answer: the SDO timeout doubles with each unanswered
/// attempt of the same write up to this many times.
pub const SETUP_BACKOFF_DOUBLINGS: u32 = 3;

/// Where the master is with its drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Writing each drive's setup over SDO.
    Configuring,
    /// NMT start sent; walking the drives to operation enabled.
    Enabling,
    /// Every drive in operation enabled: targets are streamed.
    Ready,
    /// Every drive held in quick stop until [`Master::resume`].
    Halted,
    /// Ending ([`Master::shut_down`]): quick stop, then disable voltage, to every drive.
    Stopping,
}

/// Rising edges of controlword bit 7 a drive in fault is sent while it is enabled before the
/// master gives up on it ([`Fault::ResetFailed`]).
pub const FAULT_RESETS: u8 = 3;

/// Frames received and what became of them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Frames taken in.
    pub received: u64,
    /// Frames acted on: a TPDO, heartbeat, EMCY or SDO answer of one of its drives. Every
    /// frame received is counted once, here or as unknown, malformed or ignored.
    pub accepted: u64,
    /// Frames with an id this profile does not use.
    pub unknown: u64,
    /// Frames of a known id that did not parse (length, codes, node 0).
    pub malformed: u64,
    /// Well-formed frames not addressed to this master (another node's traffic, unknown nodes).
    pub ignored: u64,
    /// Emergencies received.
    pub emcy: u64,
    /// Cycles run.
    pub cycles: u64,
    /// Setup writes sent again after no answer.
    pub setup_retries: u64,
    /// Boot-up messages received.
    pub boot_ups: u64,
    /// Events dropped because nobody took them.
    pub events_dropped: u64,
}

/// The SYNC period as CiA 402's interpolation time period (0x60C2): `value` × 10^`index` s,
/// `value` an UNSIGNED8 and `index` an INTEGER8 — the coarsest unit from the millisecond to
/// the microsecond that gives `cycle_us` exactly; `None` when none does (1234 µs, say).
///
/// ```
/// use gpmp_core::canopen::master::interpolation_period;
/// assert_eq!(interpolation_period(4_000), Some((4, -3)));
/// assert_eq!(interpolation_period(2_500), Some((25, -4)));
/// assert_eq!(interpolation_period(1_234), None);
/// ```
pub fn interpolation_period(cycle_us: u32) -> Option<(u8, i8)> {
    [(1000, -3), (100, -4), (10, -5), (1, -6)]
        .into_iter()
        .find_map(|(unit, index)| {
            let value = u8::try_from(cycle_us / unit).ok()?;
            (cycle_us % unit == 0 && value > 0).then_some((value, index))
        })
}

/// Objects one drive's setup writes at most.
pub const MAX_SETUP: usize = 16;

/// A drive's setup: (index, sub, value, size in bytes), in the order written.
pub type SetupWrites = heapless::Vec<(u16, u8, u32, u8), MAX_SETUP>;

/// The setup `drive` gets over SDO, each object written and then read back: (index, sub,
/// value, size in bytes). The configuration was checked by [`Master::new`]: a cycle
/// [`interpolation_period`] cannot express is refused there.
///
/// ```
/// use gpmp_core::canopen::master::{setup_writes, DriveConfig, MasterConfig};
/// use gpmp_core::canopen::wire::NodeId;
/// let drive = DriveConfig {
///     node: NodeId::new(1).unwrap(),
///     following_error: 4000,
///     grip_lead: 0,
///     following_error_time_ms: 20,
///     position_limits: [-500_000, 500_000],
///     quick_stop_deceleration: 10_000_000,
/// };
/// let w = setup_writes(&MasterConfig::default(), &drive);
/// // The master's heartbeat (node 127, 100 ms) is what the drive watches.
/// assert!(w.contains(&(0x1016, 1, (127 << 16) | 100, 4)));
/// // The software position limits, as the INTEGER32s' bits.
/// assert!(w.contains(&(0x607D, 1, (-500_000i32) as u32, 4)));
/// ```
pub fn setup_writes(cfg: &MasterConfig, drive: &DriveConfig) -> SetupWrites {
    let (period, exponent) = interpolation_period(cfg.cycle_us).unwrap_or((1, -3));
    let list = [
        // Mode of operation: cyclic synchronous position.
        (0x6060, 0, MODE_CSP as u8 as u32, 1),
        // Heartbeat producer time (ms).
        (0x1017, 0, cfg.heartbeat_ms as u32, 2),
        // Interpolation time period: the SYNC period, value and exponent.
        (0x60C2, 1, period as u32, 1),
        (0x60C2, 2, exponent as u8 as u32, 1),
        // Consumer heartbeat time: the master's node id and how long it may be silent.
        (
            0x1016,
            1,
            ((cfg.node as u32) << 16) | cfg.master_timeout_ms as u32,
            4,
        ),
        // Abort connection option code: what to do without the master.
        (0x6007, 0, cfg.abort_connection as u16 as u32, 2),
        // Error behaviour on a communication error.
        (0x1029, 1, cfg.comm_error as u32, 1),
        // Quick-stop option code and deceleration.
        (0x605A, 0, cfg.quick_stop.code() as u16 as u32, 2),
        (0x6085, 0, drive.quick_stop_deceleration, 4),
        // Following-error window and time out.
        (0x6065, 0, drive.following_error, 4),
        (0x6066, 0, drive.following_error_time_ms as u32, 2),
        // Software position limits.
        (0x607D, 1, drive.position_limits[0] as u32, 4),
        (0x607D, 2, drive.position_limits[1] as u32, 4),
    ];
    let mut v = SetupWrites::new();
    // 13 entries, MAX_SETUP room.
    let _ = v.extend_from_slice(&list);
    v
}

/// Cycles a drive's reported position lags the targets sent on a bus that delivers in time
/// (the RPDO reaches it, it acts on the next SYNC, the TPDO comes back): the default
/// [`MasterConfig::target_lag`].
pub const TARGET_LAG: usize = 4;

/// The largest [`MasterConfig::target_lag`].
pub const MAX_TARGET_LAG: usize = 64;

#[derive(Clone, Debug)]
struct Drive {
    cfg: DriveConfig,
    status: Option<u16>,
    actual: i32,
    /// The last targets sent, newest first.
    recent: [i32; MAX_TARGET_LAG],
    /// `recent` as it stood when `actual` came in: the targets that position answers. A drive
    /// that paused its reports is judged on what it was following then, not on targets sent
    /// since (its silence is the heartbeat timeout's to judge).
    answered: [i32; MAX_TARGET_LAG],
    last_heard: u64,
    nmt: Option<NmtState>,
    /// Its setup ([`setup_writes`]).
    writes: SetupWrites,
    /// Next setup step: writes first, then each object read back; twice `writes.len()` when
    /// done.
    setup: usize,
    /// When the outstanding SDO was sent.
    sdo_sent: Option<u64>,
    /// Attempts of the current setup write that went unanswered.
    unanswered: u32,
    /// The last controlword sent (a fault reset needs bit 7 low before it).
    control: u16,
    /// Rising edges of bit 7 sent while enabling it.
    resets: u8,
    /// The position it reported the report before (for [`Phase::Stopping`]: at rest).
    previous_actual: i32,
}

impl Drive {
    fn state(&self) -> Option<State> {
        self.status.and_then(State::from_status)
    }

    /// `position` held to the drive's software limits (0x607D): no target leaves them,
    /// whatever the caller asks or the drive reports. The drive would clamp it too, but to a
    /// limit it then moves to, where the master would believe it holds.
    fn within_limits(&self, position: i32) -> i32 {
        let [lo, hi] = self.cfg.position_limits;
        position.clamp(lo, hi)
    }

    fn setup_done(&self) -> bool {
        self.setup >= 2 * self.writes.len()
    }

    /// The SDO of the current setup step: a write, or a read back of the object written.
    fn setup_step(&self) -> Option<(bool, (u16, u8, u32, u8))> {
        let n = self.writes.len();
        match self.setup {
            i if i < n => Some((true, self.writes[i])),
            i if i < 2 * n => Some((false, self.writes[i - n])),
            _ => None,
        }
    }

    /// Forgets what the drive was told (it booted, or is set up afresh).
    fn restart_setup(&mut self) {
        self.setup = 0;
        self.sdo_sent = None;
        self.unanswered = 0;
        self.status = None;
    }
}

/// The master of up to [`MAX_DRIVES`] drives.
#[derive(Clone, Debug)]
pub struct Master {
    cfg: MasterConfig,
    drives: heapless::Vec<Drive, MAX_DRIVES>,
    phase: Phase,
    halted_by: Option<Fault>,
    /// A fault seen since the last cycle, to act on in the next.
    pending: Option<Fault>,
    started: bool,
    counters: Counters,
    events: heapless::Deque<Event, MAX_EVENTS>,
    /// When the master's heartbeat was last sent.
    heartbeat_sent: Option<u64>,
}

/// Why a master cannot be made or a call cannot be honoured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MasterError {
    /// No drives, or more than [`MAX_DRIVES`].
    DriveCount(usize),
    /// Two drives share a node id.
    DuplicateNode(u8),
    /// A cycle, timeout or threshold of zero, or a master heartbeat the drives would time out
    /// on (their timeout not above its period).
    BadTiming,
    /// The master's node id is out of 1–127 or a drive's.
    BadMasterNode(u8),
    /// An option code CiA 402 / 301 does not define: (object, value).
    BadOption(u16, i16),
    /// A drive's position limits are empty (lowest above highest).
    BadLimits(u8),
    /// A cycle the drives' interpolation period (0x60C2) cannot give exactly (µs).
    CycleNotExpressible(u32),
    /// Targets given for a different number of drives.
    TargetCount {
        /// Drives.
        expected: usize,
        /// Targets given.
        got: usize,
    },
    /// Resume refused: the cause of the halt is still there.
    StillFaulted(Fault),
    /// Resume refused: the master was shut down.
    ShutDown,
}

impl core::fmt::Display for MasterError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            MasterError::DriveCount(n) => write!(f, "{n} drives (1 to {MAX_DRIVES} supported)"),
            MasterError::DuplicateNode(n) => write!(f, "node id {n} is given to two drives"),
            MasterError::BadMasterNode(n) => write!(
                f,
                "the master's node id {n} is not 1 to 127, or is a drive's"
            ),
            MasterError::BadOption(index, v) => {
                write!(f, "{v} is no option code of object 0x{index:04X}")
            }
            MasterError::BadLimits(n) => {
                write!(
                    f,
                    "node {n}: the lowest position limit is above the highest"
                )
            }
            MasterError::CycleNotExpressible(us) => write!(
                f,
                "a cycle of {us} µs is no whole number (1 to 255) of ms, 100 µs, 10 µs or µs, \
                 as the drives' interpolation period 0x60C2 needs"
            ),
            MasterError::BadTiming => write!(
                f,
                "cycle, timeouts and thresholds must be > 0, the target lag 1 to {MAX_TARGET_LAG}, \
                 and the drives' timeout for the master's heartbeat above its period"
            ),
            MasterError::TargetCount { expected, got } => {
                write!(f, "{got} targets for {expected} drives")
            }
            MasterError::StillFaulted(c) => write!(f, "cannot resume: {c}"),
            MasterError::ShutDown => write!(f, "cannot resume: the master was shut down"),
        }
    }
}

impl core::error::Error for MasterError {}

impl Master {
    /// A master of `drives`, in this order (the order of the targets).
    pub fn new(cfg: MasterConfig, drives: &[DriveConfig]) -> Result<Self, MasterError> {
        if drives.is_empty() || drives.len() > MAX_DRIVES {
            return Err(MasterError::DriveCount(drives.len()));
        }
        if cfg.cycle_us != 0 && interpolation_period(cfg.cycle_us).is_none() {
            return Err(MasterError::CycleNotExpressible(cfg.cycle_us));
        }
        if cfg.cycle_us == 0
            || cfg.heartbeat_ms == 0
            || cfg.heartbeat_timeout_us == 0
            || cfg.sdo_timeout_us == 0
            || !(1..=MAX_TARGET_LAG).contains(&(cfg.target_lag as usize))
            || drives.iter().any(|d| d.following_error == 0)
            || cfg.master_heartbeat_ms == 0
            || cfg.master_timeout_ms <= cfg.master_heartbeat_ms
        {
            return Err(MasterError::BadTiming);
        }
        if !(1..=127).contains(&cfg.node) || drives.iter().any(|d| d.node.get() == cfg.node) {
            return Err(MasterError::BadMasterNode(cfg.node));
        }
        if !(0..=3).contains(&cfg.abort_connection) {
            return Err(MasterError::BadOption(0x6007, cfg.abort_connection));
        }
        if cfg.comm_error > 2 {
            return Err(MasterError::BadOption(0x1029, cfg.comm_error as i16));
        }
        let mut v = heapless::Vec::new();
        for (i, d) in drives.iter().enumerate() {
            if drives[..i].iter().any(|e| e.node == d.node) {
                return Err(MasterError::DuplicateNode(d.node.get()));
            }
            if d.position_limits[0] > d.position_limits[1] {
                return Err(MasterError::BadLimits(d.node.get()));
            }
            // drives.len() ≤ MAX_DRIVES was checked above.
            let _ = v.push(Drive {
                cfg: *d,
                status: None,
                actual: 0,
                recent: [0; MAX_TARGET_LAG],
                answered: [0; MAX_TARGET_LAG],
                last_heard: 0,
                nmt: None,
                writes: setup_writes(&cfg, d),
                setup: 0,
                sdo_sent: None,
                unanswered: 0,
                control: 0,
                resets: 0,
                previous_actual: 0,
            });
        }
        Ok(Self {
            cfg,
            drives: v,
            phase: Phase::Configuring,
            halted_by: None,
            pending: None,
            started: false,
            counters: Counters::default(),
            events: heapless::Deque::new(),
            heartbeat_sent: None,
        })
    }

    /// The oldest event not taken yet.
    pub fn take_event(&mut self) -> Option<Event> {
        self.events.pop_front()
    }

    fn record(&mut self, e: Event) {
        if self.events.is_full() {
            self.events.pop_front();
            self.counters.events_dropped += 1;
        }
        // Room was made above.
        let _ = self.events.push_back(e);
    }

    /// Where the master is.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The fault that halted the drives, while halted.
    pub fn halted_by(&self) -> Option<Fault> {
        self.halted_by
    }

    /// Counters of frames and cycles.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The cycle period (µs).
    pub fn cycle_us(&self) -> u32 {
        self.cfg.cycle_us
    }

    /// Drives handled.
    pub fn drives(&self) -> usize {
        self.drives.len()
    }

    /// Drive `i`'s last reported position (counts) and CiA 402 state, once it has reported.
    pub fn actual(&self, i: usize) -> Option<(i32, State)> {
        let d = self.drives.get(i)?;
        Some((d.actual, d.state()?))
    }

    /// Whether targets are being streamed.
    pub fn ready(&self) -> bool {
        self.phase == Phase::Ready
    }

    /// The quick-stop option the drives were set up with.
    pub fn quick_stop_option(&self) -> QuickStopOption {
        self.cfg.quick_stop
    }

    /// Halts every drive in quick stop from the next cycle on (a signal, the adapter's own
    /// error).
    pub fn halt(&mut self, why: Fault) {
        self.pending.get_or_insert(why);
    }

    /// Ends: every drive is quick-stopped, and once it stands (in quick stop active at rest, or
    /// already switch on disabled) it is sent disable voltage. Nothing it does afterwards
    /// starts them again.
    pub fn shut_down(&mut self) {
        self.phase = Phase::Stopping;
        self.pending = None;
    }

    /// Whether every drive that has reported is disabled (switch on disabled, or in fault),
    /// after [`Master::shut_down`].
    pub fn is_off(&self) -> bool {
        self.phase == Phase::Stopping
            && self.drives.iter().all(|d| {
                matches!(
                    d.state(),
                    None | Some(State::SwitchOnDisabled | State::Fault | State::NotReadyToSwitchOn)
                )
            })
    }

    /// Takes in one received frame: a TPDO, heartbeat or EMCY of one of its drives, an SDO
    /// answer; anything else is counted and ignored. A fault it shows halts the drives in the
    /// next cycle.
    pub fn on_frame(&mut self, now_us: u64, frame: &CanFrame) {
        self.counters.received += 1;
        match Message::parse(frame) {
            Ok(m) => self.on_message(now_us, &m),
            Err(WireError::UnknownId(_)) => self.counters.unknown += 1,
            Err(_) => self.counters.malformed += 1,
        }
    }

    fn drive_of(&mut self, node: NodeId) -> Option<&mut Drive> {
        self.drives.iter_mut().find(|d| d.cfg.node == node)
    }

    fn on_message(&mut self, now: u64, m: &Message) {
        let node = match *m {
            Message::Emcy { node, .. }
            | Message::Heartbeat { node, .. }
            | Message::Actual { node, .. }
            | Message::SdoReply { node, .. }
            | Message::SdoUploaded { node, .. } => node,
            _ => {
                self.counters.ignored += 1;
                return;
            }
        };
        let phase = self.phase;
        let Some(d) = self.drive_of(node) else {
            self.counters.ignored += 1;
            return;
        };
        let n = node.get();
        let mut fault = None;
        match *m {
            Message::Emcy { code, .. } => {
                self.counters.emcy += 1;
                // 0x0000 is "error reset": the drive reports its error gone.
                if code != 0 {
                    fault = Some(Fault::Emcy { node: n, code });
                }
            }
            Message::Heartbeat {
                state: NmtState::BootUp,
                ..
            } => {
                // Powered up (again): whatever it was told before is gone, and its setup
                // starts over. While targets stream, that drive has left operational: a
                // fault. Before, nothing moves yet: it is set up and started again.
                d.nmt = Some(NmtState::BootUp);
                d.last_heard = now;
                d.restart_setup();
                self.counters.boot_ups += 1;
                match phase {
                    Phase::Ready => fault = Some(Fault::LeftOperational { node: n }),
                    Phase::Enabling => self.phase = Phase::Configuring,
                    Phase::Configuring | Phase::Halted | Phase::Stopping => {}
                }
                self.record(Event::BootUp { node: n });
            }
            Message::Heartbeat { state, .. } => {
                d.last_heard = now;
                let was = d.nmt.replace(state);
                // Only once this master started them: before, the drives may still be
                // operational from a master before it (the adapter restarted), and its own
                // "enter pre-operational" takes them out.
                let started = matches!(phase, Phase::Enabling | Phase::Ready);
                if started && was == Some(NmtState::Operational) && state != NmtState::Operational {
                    fault = Some(Fault::LeftOperational { node: n });
                }
            }
            Message::Actual {
                status, position, ..
            } => {
                d.last_heard = now;
                d.status = Some(status);
                d.previous_actual = d.actual;
                d.actual = position;
                d.answered = d.recent;
                // While enabling, a drive in fault is what the fault resets are for.
                if status & STATUS_FAULT != 0 && phase != Phase::Enabling {
                    fault = Some(Fault::DriveFault { node: n, status });
                } else if phase == Phase::Ready && status & STATUS_FOLLOWING_ERROR != 0 {
                    // The drive's own following-error window (0x6065) was exceeded: the
                    // error as the drive measures it, from the latest target.
                    fault = Some(Fault::FollowingError {
                        node: n,
                        error: following_error(&d.recent[..1], position),
                    });
                } else if phase == Phase::Ready
                    && State::from_status(status) != Some(State::OperationEnabled)
                {
                    fault = Some(Fault::NotEnabled { node: n, status });
                }
            }
            Message::SdoReply {
                index, sub, abort, ..
            } => {
                let Some((write, (want, want_sub, _, _))) = d.setup_step() else {
                    self.counters.ignored += 1;
                    return;
                };
                // A write's confirmation, or either step's abort.
                if d.sdo_sent.is_none()
                    || index != want
                    || sub != want_sub
                    || (abort.is_none() && !write)
                {
                    self.counters.ignored += 1;
                    return;
                }
                d.last_heard = now;
                d.sdo_sent = None;
                d.unanswered = 0;
                match abort {
                    None => d.setup += 1,
                    Some(code) => {
                        fault = Some(Fault::Setup {
                            node: n,
                            index,
                            sub,
                            abort: code,
                        })
                    }
                }
            }
            Message::SdoUploaded {
                index, sub, value, ..
            } => {
                let Some((false, (want, want_sub, wrote, size))) = d.setup_step() else {
                    self.counters.ignored += 1;
                    return;
                };
                if d.sdo_sent.is_none() || index != want || sub != want_sub {
                    self.counters.ignored += 1;
                    return;
                }
                d.last_heard = now;
                d.sdo_sent = None;
                d.unanswered = 0;
                let mask = if size >= 4 {
                    u32::MAX
                } else {
                    (1u32 << (8 * size)) - 1
                };
                if value & mask == wrote & mask {
                    d.setup += 1;
                } else {
                    fault = Some(Fault::SetupMismatch {
                        node: n,
                        index,
                        sub,
                        wrote,
                        read: value,
                    });
                }
            }
            _ => {}
        }
        self.counters.accepted += 1;
        if let Some(f) = fault {
            self.pending.get_or_insert(f);
        }
    }

    /// One cycle at `now_us`: supervision, then the frames to send — setup, NMT start, one
    /// RPDO per drive (its controlword, and `targets[i]` when ready, else the position it
    /// holds), SYNC. `targets` is ignored unless every drive is enabled.
    pub fn cycle(
        &mut self,
        now_us: u64,
        targets: Option<&[i32]>,
        out: &mut Outbox,
    ) -> Result<(), MasterError> {
        out.clear();
        if let Some(t) = targets {
            if t.len() != self.drives.len() {
                return Err(MasterError::TargetCount {
                    expected: self.drives.len(),
                    got: t.len(),
                });
            }
        }
        self.counters.cycles += 1;
        if !self.started {
            self.started = true;
            for d in self.drives.iter_mut() {
                d.last_heard = now_us;
            }
            // Whatever state the drives are in, SDO works in pre-operational.
            push(
                out,
                Message::Nmt {
                    command: NmtCommand::EnterPreOperational,
                    node: None,
                },
            );
        }
        let due = self.heartbeat_sent.is_none_or(|t| {
            now_us.saturating_sub(t) + self.cfg.cycle_us as u64 / 2
                >= self.cfg.master_heartbeat_ms as u64 * 1000
        });
        if due {
            self.heartbeat_sent = Some(now_us);
            if let Ok(node) = NodeId::new(self.cfg.node) {
                push(
                    out,
                    Message::Heartbeat {
                        node,
                        state: NmtState::Operational,
                    },
                );
            }
        }
        if self.phase == Phase::Stopping {
            self.stop_drives(out);
            push(out, Message::Sync { counter: None });
            return Ok(());
        }
        self.supervise(now_us);
        if let Some(f) = self.pending.take() {
            if self.phase != Phase::Halted {
                self.halted_by = Some(f);
                self.phase = Phase::Halted;
            }
        }
        match self.phase {
            Phase::Configuring => self.configure(now_us, out),
            Phase::Enabling
                if self
                    .drives
                    .iter()
                    .all(|d| d.state() == Some(State::OperationEnabled)) =>
            {
                self.phase = Phase::Ready;
                // Hold where they stand until targets come: drives found already enabled
                // (a restarted master) were never sent a hold to remember.
                for d in self.drives.iter_mut() {
                    d.recent = [d.actual; MAX_TARGET_LAG];
                    d.answered = d.recent;
                }
            }
            Phase::Enabling => {
                if let Some(f) = self.resets_exhausted() {
                    self.halted_by = Some(f);
                    self.phase = Phase::Halted;
                }
            }
            _ => {}
        }
        let option = self.cfg.quick_stop;
        if matches!(self.phase, Phase::Enabling | Phase::Ready | Phase::Halted) {
            for (i, d) in self.drives.iter_mut().enumerate() {
                // A drive that has not reported yet is sent nothing: there is no position to
                // hold.
                let Some(state) = d.state() else { continue };
                let (command, position) = match self.phase {
                    Phase::Ready => (
                        Command::EnableOperation,
                        gripping(
                            targets.map_or(d.recent[0], |t| t[i]),
                            d.actual,
                            d.cfg.grip_lead,
                        ),
                    ),
                    Phase::Halted => (Command::QuickStop, d.actual),
                    // One step towards operation enabled from the state it reports; a drive
                    // that is there, or on its way by itself, is held as it is.
                    _ => (
                        towards_enabled(state, true, option).unwrap_or(
                            if state == State::OperationEnabled {
                                Command::EnableOperation
                            } else {
                                Command::QuickStop
                            },
                        ),
                        d.actual,
                    ),
                };
                let control = if command == Command::FaultReset {
                    // The reset is bit 7's rising edge: low first if it was high.
                    if d.control & 0x80 != 0 {
                        0x0000
                    } else {
                        d.resets = d.resets.saturating_add(1);
                        command.controlword()
                    }
                } else {
                    command.controlword()
                };
                d.control = control;
                let position = d.within_limits(position);
                d.recent.copy_within(0..MAX_TARGET_LAG - 1, 1);
                d.recent[0] = position;
                push(
                    out,
                    Message::Target {
                        node: d.cfg.node,
                        control,
                        position,
                    },
                );
            }
        }
        push(out, Message::Sync { counter: None });
        Ok(())
    }

    /// Heartbeats and following errors overdue at `now`. A node is held to its heartbeat
    /// once its setup (which tells it to produce one) is done.
    fn supervise(&mut self, now: u64) {
        let cfg = self.cfg;
        let lag = cfg.target_lag as usize;
        for d in &self.drives {
            let n = d.cfg.node.get();
            let fault = if d.setup_done()
                && now.saturating_sub(d.last_heard) > cfg.heartbeat_timeout_us as u64
            {
                Some(Fault::HeartbeatLost { node: n })
            } else {
                let error = following_error(&d.answered[..lag], d.actual);
                (self.phase == Phase::Ready && error > d.cfg.following_error)
                    .then_some(Fault::FollowingError { node: n, error })
            };
            if let Some(f) = fault {
                self.pending.get_or_insert(f);
            }
        }
    }

    /// A drive still in fault after [`FAULT_RESETS`] resets, while enabling.
    fn resets_exhausted(&self) -> Option<Fault> {
        self.drives.iter().find_map(|d| {
            let status = d.status?;
            (d.state() == Some(State::Fault) && d.resets > FAULT_RESETS && d.control & 0x80 == 0)
                .then_some(Fault::ResetFailed {
                    node: d.cfg.node.get(),
                    status,
                })
        })
    }

    /// One cycle of the end: quick stop to each drive until it stands (in quick stop active
    /// and at rest, or already disabled), then disable voltage.
    fn stop_drives(&mut self, out: &mut Outbox) {
        for d in self.drives.iter_mut() {
            let Some(state) = d.state() else { continue };
            let stands = match state {
                State::QuickStopActive => d.actual == d.previous_actual,
                State::OperationEnabled => false,
                _ => true,
            };
            let command = if stands {
                Command::DisableVoltage
            } else {
                Command::QuickStop
            };
            d.control = command.controlword();
            push(
                out,
                Message::Target {
                    node: d.cfg.node,
                    control: d.control,
                    position: d.within_limits(d.actual),
                },
            );
        }
    }

    /// Sends each drive its next setup step (a write, or a read back of one), or the same
    /// again when its answer is overdue (each unanswered attempt doubles the wait,
    /// [`SETUP_BACKOFF_DOUBLINGS`] times at most); all done: NMT start.
    fn configure(&mut self, now: u64, out: &mut Outbox) {
        let timeout = self.cfg.sdo_timeout_us as u64;
        let wait = |unanswered: u32| timeout << unanswered.min(SETUP_BACKOFF_DOUBLINGS);
        let mut retries: heapless::Vec<Event, MAX_DRIVES> = heapless::Vec::new();
        for d in self.drives.iter_mut() {
            let step = d.setup_step();
            if let Some(t) = d.sdo_sent {
                if now.saturating_sub(t) <= wait(d.unanswered) {
                    continue;
                }
                d.unanswered += 1;
                if let Some((_, (index, ..))) = step {
                    // One per drive at most, and there are at most MAX_DRIVES.
                    let _ = retries.push(Event::SetupRetry {
                        node: d.cfg.node.get(),
                        index,
                        attempt: d.unanswered + 1,
                        wait_us: wait(d.unanswered),
                    });
                }
            }
            if let Some((write, (index, sub, value, size))) = step {
                d.sdo_sent = Some(now);
                let node = d.cfg.node;
                push(
                    out,
                    if write {
                        Message::SdoWrite {
                            node,
                            index,
                            sub,
                            value,
                            size,
                        }
                    } else {
                        Message::SdoRead { node, index, sub }
                    },
                );
            }
        }
        if self.drives.iter().all(Drive::setup_done) {
            push(
                out,
                Message::Nmt {
                    command: NmtCommand::Start,
                    node: None,
                },
            );
            // What they said before the start no longer tells.
            for d in self.drives.iter_mut() {
                d.nmt = None;
                d.resets = 0;
            }
            self.phase = Phase::Enabling;
            self.record(Event::Started);
        }
        self.counters.setup_retries += retries.len() as u64;
        for e in retries {
            self.record(e);
        }
    }

    /// Leaves the halt: the drives are walked back to operation enabled from the states they
    /// report (fault reset where needed, [`FAULT_RESETS`] at most), holding where they stand;
    /// a node no longer NMT operational (it booted, or went pre-operational on a
    /// communication error as its 0x1029 says) is set up and started again first. Refused
    /// while a drive that was set up is silent (one that booted since produces no heartbeat
    /// until its setup tells it to), and after [`Master::shut_down`].
    pub fn resume(&mut self, now_us: u64) -> Result<(), MasterError> {
        match self.phase {
            Phase::Halted => {}
            Phase::Stopping => return Err(MasterError::ShutDown),
            _ => return Ok(()),
        }
        for d in &self.drives {
            let n = d.cfg.node.get();
            if d.setup_done()
                && now_us.saturating_sub(d.last_heard) > self.cfg.heartbeat_timeout_us as u64
            {
                return Err(MasterError::StillFaulted(Fault::HeartbeatLost { node: n }));
            }
        }
        for d in self.drives.iter_mut() {
            if d.setup_done() && d.nmt.is_some_and(|s| s != NmtState::Operational) {
                d.restart_setup();
            }
        }
        self.pending = None;
        self.halted_by = None;
        self.phase = if self.drives.iter().all(Drive::setup_done) {
            Phase::Enabling
        } else {
            Phase::Configuring
        };
        for d in self.drives.iter_mut() {
            d.recent = [d.actual; MAX_TARGET_LAG];
            d.answered = d.recent;
            d.sdo_sent = None;
            d.unanswered = 0;
            d.resets = 0;
        }
        Ok(())
    }
}

/// `target`, or — for a gripper (`lead` > 0) closing past where its jaws stand at `actual` —
/// `lead` below them.
fn gripping(target: i32, actual: i32, lead: u32) -> i32 {
    if lead == 0 {
        return target;
    }
    let floor = (actual as i64 - lead as i64).max(i32::MIN as i64) as i32;
    target.max(floor)
}

/// |actual − target| for the nearest of the recent targets (counts, saturated).
fn following_error(recent: &[i32], actual: i32) -> u32 {
    recent
        .iter()
        .map(|&t| (t as i64 - actual as i64).unsigned_abs())
        .min()
        .unwrap_or(0)
        .min(u32::MAX as u64) as u32
}

fn push(out: &mut Outbox, m: Message) {
    // MAX_OUT holds a cycle's worst case; a full outbox drops the extra frame, never panics.
    let _ = out.push(m.emit());
}

#[cfg(test)]
mod tests {
    use super::super::cia402::next_state;
    use super::*;

    /// In-process drives answering the master: SDO writes kept and read back, NMT followed,
    /// CiA 402's state machine stepped by each controlword as a strict drive does (refused
    /// commands counted), a quick stop ended as the option says, targets taken at once.
    struct Bench {
        master: Master,
        status: [State; 2],
        /// The last controlword each drive took.
        control: [u16; 2],
        /// Controlwords a drive refused (no transition from its state).
        refused: u32,
        /// Each drive's dictionary as written: (index, sub, value).
        dictionary: [heapless::Vec<(u16, u8, u32), 16>; 2],
        /// A drive that reads this object back as this value (it limited the write).
        limits_write: Option<(usize, u16, u8, u32)>,
        /// A fault no reset clears.
        sticky_fault: [bool; 2],
        nmt: [NmtState; 2],
        position: [i32; 2],
        silent: [bool; 2],
        stuck: [bool; 2],
        /// Below this a drive cannot go (jaws on an object).
        floor: [i32; 2],
        now: u64,
        out: Outbox,
        sent: heapless::Vec<CanFrame, 64>,
    }

    fn node(n: u8) -> NodeId {
        NodeId::new(n).unwrap()
    }

    /// The bench's two drives.
    fn two_drives() -> [DriveConfig; 2] {
        [1, 2].map(|n| DriveConfig {
            grip_lead: 0,
            node: node(n),
            following_error: 1000,
            following_error_time_ms: 20,
            position_limits: [-100_000, 100_000],
            quick_stop_deceleration: 1_000_000,
        })
    }

    /// The setup objects each of the bench's drives gets.
    fn bench_setup_len() -> usize {
        setup_writes(&MasterConfig::default(), &two_drives()[0]).len()
    }

    impl Bench {
        fn new() -> Self {
            Self {
                master: Master::new(MasterConfig::default(), &two_drives()).unwrap(),
                status: [State::SwitchOnDisabled; 2],
                control: [0; 2],
                refused: 0,
                dictionary: [heapless::Vec::new(), heapless::Vec::new()],
                limits_write: None,
                sticky_fault: [false; 2],
                nmt: [NmtState::PreOperational; 2],
                position: [100, -50],
                silent: [false; 2],
                stuck: [false; 2],
                floor: [i32::MIN; 2],
                now: 0,
                out: Outbox::new(),
                sent: heapless::Vec::new(),
            }
        }

        /// One cycle: the master sends, the drives act and answer.
        fn step(&mut self, targets: Option<&[i32]>) {
            self.master.cycle(self.now, targets, &mut self.out).unwrap();
            self.sent.clear();
            let mut replies: heapless::Vec<Message, 16> = heapless::Vec::new();
            for f in &self.out {
                self.sent.push(*f).unwrap();
                match Message::parse(f).unwrap() {
                    Message::SdoWrite {
                        node,
                        index,
                        sub,
                        value,
                        ..
                    } => {
                        let i = node.get() as usize - 1;
                        let kept = match self.limits_write {
                            Some((j, x, y, v)) if (j, x, y) == (i, index, sub) => v,
                            _ => value,
                        };
                        let d = &mut self.dictionary[i];
                        d.retain(|&(x, y, _)| (x, y) != (index, sub));
                        d.push((index, sub, kept)).unwrap();
                        replies
                            .push(Message::SdoReply {
                                node,
                                index,
                                sub,
                                abort: None,
                            })
                            .unwrap();
                    }
                    Message::SdoRead { node, index, sub } => {
                        let i = node.get() as usize - 1;
                        let size = setup_writes(&MasterConfig::default(), &two_drives()[i])
                            .iter()
                            .find(|w| (w.0, w.1) == (index, sub))
                            .map_or(4, |w| w.3);
                        let value = self.dictionary[i]
                            .iter()
                            .find(|&&(x, y, _)| (x, y) == (index, sub))
                            .map(|&(_, _, v)| v);
                        replies
                            .push(match value {
                                Some(value) => Message::SdoUploaded {
                                    node,
                                    index,
                                    sub,
                                    value,
                                    size,
                                },
                                None => Message::SdoReply {
                                    node,
                                    index,
                                    sub,
                                    abort: Some(0x0602_0000),
                                },
                            })
                            .unwrap();
                    }
                    Message::Nmt {
                        command: NmtCommand::Start,
                        ..
                    } => self.nmt = [NmtState::Operational; 2],
                    Message::Nmt {
                        command: NmtCommand::EnterPreOperational,
                        ..
                    } => self.nmt = [NmtState::PreOperational; 2],
                    Message::Target {
                        node,
                        control,
                        position,
                    } => {
                        let i = node.get() as usize - 1;
                        // RPDOs are taken only in NMT operational.
                        if self.nmt[i] != NmtState::Operational {
                            continue;
                        }
                        let option = self.master.quick_stop_option();
                        match next_state(self.status[i], self.control[i], control, option) {
                            Ok(s) => self.status[i] = s,
                            Err(_) => self.refused += 1,
                        }
                        if self.sticky_fault[i] {
                            self.status[i] = State::Fault;
                        }
                        // These drives stand still in a quick stop: it ends at once.
                        if self.status[i] == State::QuickStopActive && !option.stays_in_quick_stop()
                        {
                            self.status[i] = State::SwitchOnDisabled;
                        }
                        self.control[i] = control;
                        if self.status[i] == State::OperationEnabled && !self.stuck[i] {
                            self.position[i] = position.max(self.floor[i]);
                        }
                    }
                    Message::Sync { .. } => {
                        for i in 0..2 {
                            if self.nmt[i] == NmtState::Operational {
                                replies
                                    .push(Message::Actual {
                                        node: node(i as u8 + 1),
                                        status: self.status[i].status(),
                                        position: self.position[i],
                                    })
                                    .unwrap();
                            }
                            replies
                                .push(Message::Heartbeat {
                                    node: node(i as u8 + 1),
                                    state: self.nmt[i],
                                })
                                .unwrap();
                        }
                    }
                    _ => {}
                }
            }
            self.now += 4_000;
            for m in replies {
                let n = match m {
                    Message::Actual { node, .. }
                    | Message::Heartbeat { node, .. }
                    | Message::SdoReply { node, .. }
                    | Message::SdoUploaded { node, .. } => node.get() as usize - 1,
                    _ => 0,
                };
                if !self.silent[n] {
                    self.master.on_frame(self.now - 2_000, &m.emit());
                }
            }
        }

        /// Drive `n` raises emergency `code`.
        fn emcy(&mut self, n: u8, code: u16) {
            let m = Message::Emcy {
                node: node(n),
                code,
                register: 0x01,
                vendor: [0; 5],
            };
            self.master.on_frame(self.now, &m.emit());
        }

        fn ready(&mut self) {
            for _ in 0..40 {
                self.step(None);
            }
            assert_eq!(self.master.phase(), Phase::Ready);
            assert_eq!(self.refused, 0, "a drive refused a controlword");
        }

        /// The controlwords this cycle sent, by node.
        fn controls(&self) -> heapless::Vec<(u8, u16), 8> {
            self.sent
                .iter()
                .filter_map(|f| match Message::parse(f) {
                    Ok(Message::Target { node, control, .. }) => Some((node.get(), control)),
                    _ => None,
                })
                .collect()
        }

        /// Whether this cycle sent quick stop to every drive.
        fn quick_stop_to_all(&self) -> bool {
            let qs = self
                .sent
                .iter()
                .filter_map(|f| match Message::parse(f) {
                    Ok(Message::Target { control, .. }) => {
                        Some(control == Command::QuickStop.controlword())
                    }
                    _ => None,
                })
                .collect::<heapless::Vec<bool, 8>>();
            qs.len() == 2 && qs.iter().all(|&q| q)
        }
    }

    #[test]
    fn drives_are_set_up_started_and_enabled_then_follow_targets() {
        let mut b = Bench::new();
        b.ready();
        // Enabled without moving: they held where they were.
        assert_eq!(b.position, [100, -50]);
        b.step(Some(&[110, -40]));
        assert_eq!(b.position, [110, -40]);
        // Every cycle ends with SYNC.
        assert_eq!(b.sent.last().unwrap().id(), 0x080);
        assert_eq!(b.master.counters().malformed, 0);
    }

    /// The adapter killed and started again: its new master finds the drives operational and
    /// enabled (a heartbeat of before its first frame arrives first), takes them to
    /// pre-operational for the setup and enables them again — no fault.
    #[test]
    fn a_new_master_takes_over_drives_a_killed_one_left_operational() {
        let mut b = Bench::new();
        b.ready();
        b.step(Some(&[120, -30]));
        b.master = Master::new(MasterConfig::default(), &two_drives()).unwrap();
        for n in [1, 2] {
            let hb = Message::Heartbeat {
                node: node(n),
                state: NmtState::Operational,
            };
            b.master.on_frame(b.now, &hb.emit());
        }
        for _ in 0..40 {
            b.step(None);
        }
        assert_eq!(b.master.halted_by(), None);
        assert_eq!(b.master.phase(), Phase::Ready);
        assert_eq!(
            b.position,
            [120, -30],
            "held where the first master left them"
        );
        // Leaving operational after this master started them is still a fault.
        b.nmt[1] = NmtState::PreOperational;
        b.step(None);
        b.step(None);
        assert_eq!(
            b.master.halted_by(),
            Some(Fault::LeftOperational { node: 2 })
        );
    }

    #[test]
    fn targets_are_not_sent_before_every_drive_is_enabled() {
        let mut b = Bench::new();
        for _ in 0..3 {
            b.step(Some(&[5_000, 5_000]));
        }
        assert_eq!(b.position, [100, -50]);
        assert_ne!(b.master.phase(), Phase::Ready);
    }

    /// Each fault halts in the first cycle the master can know of it — the cycle right after
    /// the drive's report arrives (its report of a changed state comes with the SYNC of the
    /// cycle after the change), the first cycle past the heartbeat timeout, the first cycle
    /// after every target the drive may still be acting on is too far off — with quick stop to
    /// every drive and the fault named.
    #[test]
    fn each_fault_quick_stops_every_drive_in_the_next_cycle() {
        type Inject = fn(&mut Bench);
        type Cause = fn(&Fault) -> bool;
        let hold: [i32; 2] = [100, -50];
        let away: [i32; 2] = [5_000, -50];
        // (name, what the drives do, targets meanwhile, cycles to the halt, the cause)
        let faults: [(&str, Inject, [i32; 2], usize, Cause); 5] = [
            (
                "emcy",
                |b| b.emcy(2, 0x8611),
                hold,
                1,
                |f| {
                    *f == Fault::Emcy {
                        node: 2,
                        code: 0x8611,
                    }
                },
            ),
            (
                "status fault bit",
                |b| b.status[0] = State::Fault,
                hold,
                2,
                |f| matches!(f, Fault::DriveFault { node: 1, .. }),
            ),
            (
                "following error",
                |b| b.stuck[0] = true,
                away,
                TARGET_LAG + 1,
                |f| matches!(f, Fault::FollowingError { node: 1, .. }),
            ),
            (
                "left operation enabled",
                |b| b.status[1] = State::SwitchOnDisabled,
                hold,
                2,
                |f| matches!(f, Fault::NotEnabled { node: 2, .. }),
            ),
            (
                "left operational",
                |b| b.nmt[1] = NmtState::PreOperational,
                hold,
                2,
                |f| *f == Fault::LeftOperational { node: 2 },
            ),
        ];
        for (name, inject, targets, cycles, cause) in faults {
            let mut b = Bench::new();
            b.ready();
            inject(&mut b);
            for k in 1..=cycles {
                assert_ne!(
                    b.master.phase(),
                    Phase::Halted,
                    "{name}: halted before cycle {k}"
                );
                b.step(Some(&targets));
            }
            assert_eq!(b.master.phase(), Phase::Halted, "{name}");
            assert!(b.quick_stop_to_all(), "{name}: {:?}", b.sent);
            let by = b.master.halted_by();
            assert!(by.as_ref().is_some_and(cause), "{name}: halted by {by:?}");
            // Targets are ignored while halted: the drives hold.
            let held = b.position;
            b.step(Some(&[9_000, 9_000]));
            assert!(b.position == held || b.status.contains(&State::QuickStopActive));
        }
        // A silent drive: the halt comes in the first cycle past the heartbeat timeout after
        // its last frame.
        let mut b = Bench::new();
        b.ready();
        let last_heard = b.now - 2_000;
        let timeout = MasterConfig::default().heartbeat_timeout_us as u64;
        b.silent[1] = true;
        let mut halt_at = None;
        for _ in 0..40 {
            let at = b.now;
            b.step(Some(&hold));
            if b.master.phase() == Phase::Halted {
                halt_at = Some(at);
                break;
            }
        }
        let at = halt_at.expect("a silent drive halts the bus");
        assert!(b.quick_stop_to_all(), "{:?}", b.sent);
        assert_eq!(b.master.halted_by(), Some(Fault::HeartbeatLost { node: 2 }));
        let after = at - last_heard;
        assert!(
            after >= timeout && after < timeout + 4_000,
            "halt {after} µs after the last frame, timeout {timeout} µs"
        );
    }

    #[test]
    fn a_drive_that_lags_a_few_cycles_behind_a_moving_target_is_no_following_error() {
        let mut b = Bench::new();
        b.ready();
        // Targets ramp by 900 counts a cycle (under the 1000-count threshold each, far over it
        // in three); the drive reports the target of three cycles ago.
        let mut history = [100i32; TARGET_LAG];
        for k in 1..40 {
            let t = 100 + 900 * k;
            b.master.cycle(b.now, Some(&[t, -50]), &mut b.out).unwrap();
            history.copy_within(0..TARGET_LAG - 1, 1);
            history[0] = t;
            b.now += 4_000;
            for (i, pos) in [(1u8, history[TARGET_LAG - 1]), (2, -50)] {
                let m = Message::Actual {
                    node: node(i),
                    status: State::OperationEnabled.status(),
                    position: pos,
                };
                b.master.on_frame(b.now, &m.emit());
                let hb = Message::Heartbeat {
                    node: node(i),
                    state: NmtState::Operational,
                };
                b.master.on_frame(b.now, &hb.emit());
            }
        }
        assert_eq!(b.master.phase(), Phase::Ready, "{:?}", b.master.halted_by());
        // The drive's own following-error bit is a fault whatever the master computes, and
        // the error named is the drive's: from the latest target (three cycles of the ramp).
        let m = Message::Actual {
            node: node(1),
            status: State::OperationEnabled.status() | STATUS_FOLLOWING_ERROR,
            position: history[TARGET_LAG - 1],
        };
        b.master.on_frame(b.now, &m.emit());
        b.master.cycle(b.now, None, &mut b.out).unwrap();
        assert_eq!(
            b.master.halted_by(),
            Some(Fault::FollowingError {
                node: 1,
                error: 900 * (TARGET_LAG as u32 - 1)
            })
        );
    }

    #[test]
    fn a_drive_whose_reports_pause_is_judged_on_what_it_was_following() {
        let mut b = Bench::new();
        b.ready();
        // The targets ramp 500 counts a cycle and the drive follows; then its reports stop for
        // ten cycles (well inside the heartbeat timeout) while the targets go on.
        let mut t = 100;
        for k in 0..30 {
            b.silent[0] = (10..20).contains(&k);
            t += 500;
            b.step(Some(&[t, -50]));
            assert_eq!(
                b.master.phase(),
                Phase::Ready,
                "cycle {k}: {:?}",
                b.master.halted_by()
            );
        }
        // A drive that does lag is still caught, at its next report.
        b.stuck[0] = true;
        for _ in 0..8 {
            t += 500;
            b.step(Some(&[t, -50]));
        }
        assert!(matches!(
            b.master.halted_by(),
            Some(Fault::FollowingError { node: 1, .. })
        ));
    }

    #[test]
    fn a_fault_is_acted_on_in_the_cycle_right_after_it_arrives() {
        let mut b = Bench::new();
        b.ready();
        b.emcy(1, 0x2310);
        b.step(Some(&[120, -50]));
        assert!(b.quick_stop_to_all());
        assert_eq!(
            b.master.halted_by(),
            Some(Fault::Emcy {
                node: 1,
                code: 0x2310
            })
        );
        // No target of the halted cycle moved a drive.
        assert_eq!(b.position, [100, -50]);
    }

    #[test]
    fn resume_waits_until_the_cause_is_gone_and_re_enables_in_place() {
        let mut b = Bench::new();
        b.ready();
        b.silent[0] = true;
        for _ in 0..40 {
            b.step(None);
        }
        assert_eq!(b.master.phase(), Phase::Halted);
        assert!(matches!(
            b.master.resume(b.now),
            Err(MasterError::StillFaulted(Fault::HeartbeatLost { node: 1 }))
        ));
        b.silent[0] = false;
        b.step(None);
        b.master.resume(b.now).unwrap();
        for _ in 0..10 {
            b.step(None);
        }
        assert_eq!(b.master.phase(), Phase::Ready);
        assert_eq!(b.refused, 0);
        assert_eq!(b.position, [100, -50]);
        b.step(Some(&[101, -49]));
        assert_eq!(b.position, [101, -49]);
    }

    /// After a halt the drives are walked up from the state they report: under the default
    /// option (2) a quick stop ends in switch on disabled, and the way back is shutdown, switch
    /// on, enable operation; under 5–8 they stay in quick stop active and enable operation
    /// (transition 16) takes them back. No drive is ever sent a command it must refuse.
    #[test]
    fn resume_walks_each_drive_up_from_the_state_its_quick_stop_ended_in() {
        for (option, walk) in [
            (QuickStopOption::DEFAULT, &[0x0006u16, 0x0007, 0x000F][..]),
            (QuickStopOption::new(6).unwrap(), &[0x000F][..]),
        ] {
            let mut b = Bench::new();
            let cfg = MasterConfig {
                quick_stop: option,
                ..MasterConfig::default()
            };
            b.master = Master::new(cfg, &two_drives()).unwrap();
            b.ready();
            b.emcy(1, 0x2310);
            b.emcy(1, 0x0000);
            for _ in 0..5 {
                b.step(None);
            }
            let stopped = if option.stays_in_quick_stop() {
                State::QuickStopActive
            } else {
                State::SwitchOnDisabled
            };
            assert_eq!(b.status, [stopped; 2], "{option:?}");
            b.master.resume(b.now).unwrap();
            let mut sent: heapless::Vec<u16, 16> = heapless::Vec::new();
            for _ in 0..10 {
                b.step(None);
                let c = b.controls()[0].1;
                if sent.last() != Some(&c) {
                    sent.push(c).unwrap();
                }
            }
            assert_eq!(&sent[..], walk, "{option:?}");
            assert_eq!(b.master.phase(), Phase::Ready);
            assert_eq!(b.refused, 0, "{option:?}");
        }
    }

    /// A drive in fault gets a fault reset as bit 7's rising edge — low again before each
    /// new try — and one whose fault stays is given up on after [`FAULT_RESETS`] edges.
    #[test]
    fn a_fault_is_reset_on_the_rising_edge_and_one_that_stays_halts_again() {
        let mut b = Bench::new();
        b.ready();
        b.status[1] = State::Fault;
        b.step(None);
        b.step(None);
        assert!(matches!(
            b.master.halted_by(),
            Some(Fault::DriveFault { node: 2, .. })
        ));
        b.master.resume(b.now).unwrap();
        for _ in 0..10 {
            b.step(None);
        }
        assert_eq!(b.master.phase(), Phase::Ready, "{:?}", b.master.halted_by());
        // Now one no reset clears.
        b.sticky_fault[1] = true;
        b.status[1] = State::Fault;
        b.step(None);
        b.step(None);
        assert_eq!(b.master.phase(), Phase::Halted);
        b.master.resume(b.now).unwrap();
        let mut controls: heapless::Vec<u16, 64> = heapless::Vec::new();
        for _ in 0..30 {
            b.step(None);
            if let Some(&(_, c)) = b.controls().iter().find(|(n, _)| *n == 2) {
                controls.push(c).unwrap();
            }
            if b.master.phase() == Phase::Halted {
                break;
            }
        }
        assert!(matches!(
            b.master.halted_by(),
            Some(Fault::ResetFailed { node: 2, .. })
        ));
        let edges = controls
            .windows(2)
            .filter(|w| w[0] & 0x80 == 0 && w[1] & 0x80 != 0)
            .count();
        assert_eq!(edges, FAULT_RESETS as usize, "{controls:?}");
        // Never held high for two cycles in a row.
        assert!(controls.windows(2).all(|w| w[0] & w[1] & 0x80 == 0));
    }

    #[test]
    fn every_setup_object_is_read_back_and_one_the_drive_limited_halts() {
        let mut b = Bench::new();
        b.ready();
        let (cfg, drives) = (MasterConfig::default(), two_drives());
        for (i, d) in drives.iter().enumerate() {
            for &(index, sub, value, _) in &setup_writes(&cfg, d) {
                assert!(
                    b.dictionary[i].contains(&(index, sub, value)),
                    "node {}: 0x{index:04X}:{sub}",
                    i + 1
                );
            }
        }
        // A drive that keeps a narrower limit than written.
        let mut b = Bench::new();
        b.limits_write = Some((1, 0x607D, 2, 50_000));
        for _ in 0..40 {
            b.step(None);
        }
        assert_eq!(
            b.master.halted_by(),
            Some(Fault::SetupMismatch {
                node: 2,
                index: 0x607D,
                sub: 2,
                wrote: 100_000,
                read: 50_000
            })
        );
    }

    #[test]
    fn the_master_produces_its_heartbeat_every_period_from_its_first_cycle() {
        let mut b = Bench::new();
        let cfg = MasterConfig::default();
        let mut at: heapless::Vec<u64, 32> = heapless::Vec::new();
        for _ in 0..100 {
            let now = b.now;
            b.step(None);
            let beat = b
                .sent
                .iter()
                .any(|f| f.id() == 0x700 + cfg.node as u16 && f.data() == [0x05]);
            if beat {
                at.push(now).unwrap();
            }
        }
        assert_eq!(at[0], 0);
        assert!(at
            .windows(2)
            .all(|w| w[1] - w[0] == cfg.master_heartbeat_ms as u64 * 1000));
        assert_eq!(at.len(), 20);
    }

    #[test]
    fn shut_down_quick_stops_then_disables_every_drive_and_nothing_restarts_them() {
        let mut b = Bench::new();
        b.ready();
        b.master.shut_down();
        let mut seen: heapless::Vec<u16, 8> = heapless::Vec::new();
        for _ in 0..10 {
            b.step(Some(&[500, 500]));
            let c = b.controls()[0].1;
            if seen.last() != Some(&c) {
                seen.push(c).unwrap();
            }
        }
        assert_eq!(
            &seen[..],
            [
                Command::QuickStop.controlword(),
                Command::DisableVoltage.controlword()
            ]
        );
        assert!(b.master.is_off());
        assert_eq!(b.status, [State::SwitchOnDisabled; 2]);
        assert_eq!(b.position, [100, -50]);
        assert_eq!(b.master.resume(b.now), Err(MasterError::ShutDown));
        assert_eq!(b.refused, 0);
    }

    /// The setup writes the last step sent to drive `n`.
    fn setup_writes_to(b: &Bench, n: u8) -> usize {
        b.sent
            .iter()
            .filter(|f| {
                matches!(Message::parse(f), Ok(Message::SdoWrite { node, .. }) if node.get() == n)
            })
            .count()
    }

    /// Runs `steps` cycles; the setup writes they sent to drive `n`.
    fn setup_writes_over(b: &mut Bench, n: u8, steps: usize) -> usize {
        (0..steps)
            .map(|_| {
                b.step(None);
                setup_writes_to(b, n)
            })
            .sum()
    }

    /// Drive `n` (index `n − 1`) powers up: boot-up, pre-operational, switch on disabled.
    fn boot(b: &mut Bench, n: u8) {
        let i = n as usize - 1;
        b.silent[i] = false;
        b.nmt[i] = NmtState::PreOperational;
        b.status[i] = State::SwitchOnDisabled;
        let m = Message::Heartbeat {
            node: node(n),
            state: NmtState::BootUp,
        };
        b.master.on_frame(b.now, &m.emit());
    }

    #[test]
    fn a_drive_powered_after_the_master_is_set_up_once_it_boots() {
        let mut b = Bench::new();
        // Drive 2 has no power for 2 s: its setup goes unanswered, and is sent again with a
        // growing wait (0.2, 0.4, 0.8, 1.6 s); nothing halts.
        b.silent[1] = true;
        let writes = setup_writes_over(&mut b, 2, 500);
        assert_eq!(b.master.phase(), Phase::Configuring);
        assert_eq!(b.master.halted_by(), None);
        assert_eq!(writes, 4, "attempts at 0, 0.2, 0.6 and 1.4 s");
        assert_eq!(b.master.counters().setup_retries, 3);
        let mut waits = heapless::Vec::<u64, 8>::new();
        while let Some(e) = b.master.take_event() {
            if let Event::SetupRetry {
                node: 2, wait_us, ..
            } = e
            {
                waits.push(wait_us).unwrap();
            }
        }
        assert_eq!(waits[..], [400_000, 800_000, 1_600_000]);
        boot(&mut b, 2);
        for _ in 0..40 {
            b.step(None);
        }
        assert_eq!(b.master.phase(), Phase::Ready);
        assert_eq!(b.master.counters().boot_ups, 1);
    }

    #[test]
    fn a_drive_that_boots_again_mid_run_halts_and_is_set_up_again_on_resume() {
        let mut b = Bench::new();
        b.ready();
        boot(&mut b, 2);
        b.step(None);
        assert_eq!(
            b.master.halted_by(),
            Some(Fault::LeftOperational { node: 2 })
        );
        // Held while halted: drive 1 in quick stop, drive 2 (no position reported since its
        // boot) sent nothing, and no setup until the operator resumes.
        let targets = |b: &Bench| {
            b.sent
                .iter()
                .filter_map(|f| match Message::parse(f) {
                    Ok(Message::Target { node, control, .. }) => Some((node.get(), control)),
                    _ => None,
                })
                .collect::<heapless::Vec<(u8, u16), 8>>()
        };
        // Rebooted, the drive produces no heartbeat until it is set up: the operator's resume,
        // long past the heartbeat timeout, is not refused for that.
        b.silent[1] = true;
        for _ in 0..100 {
            b.step(None);
            assert_eq!(targets(&b)[..], [(1, Command::QuickStop.controlword())]);
            assert_eq!(setup_writes_to(&b, 2), 0);
        }
        b.silent[1] = false;
        b.master.resume(b.now).unwrap();
        let writes = setup_writes_over(&mut b, 2, 40);
        assert_eq!(writes, bench_setup_len());
        assert_eq!(b.master.phase(), Phase::Ready);
        assert_eq!(b.master.halted_by(), None);
    }

    /// A drive that went pre-operational by itself (a communication error, 0x1029 = 0) is set
    /// up and started again by the resume, not refused.
    #[test]
    fn a_drive_that_left_operational_is_set_up_and_started_again_on_resume() {
        let mut b = Bench::new();
        b.ready();
        b.nmt[1] = NmtState::PreOperational;
        b.status[1] = State::SwitchOnDisabled;
        b.step(None);
        b.step(None);
        assert_eq!(
            b.master.halted_by(),
            Some(Fault::LeftOperational { node: 2 })
        );
        b.master.resume(b.now).unwrap();
        let writes = setup_writes_over(&mut b, 2, 40);
        assert_eq!(writes, bench_setup_len());
        assert_eq!(b.master.phase(), Phase::Ready);
        assert_eq!(b.nmt, [NmtState::Operational; 2]);
        assert_eq!(b.refused, 0);
    }

    #[test]
    fn a_boot_up_while_enabling_sets_that_drive_up_before_the_start() {
        let mut b = Bench::new();
        // Set up and started, not all enabled yet (the walk to operation enabled takes
        // cycles of its own).
        for _ in 0..40 {
            if b.master.phase() == Phase::Enabling {
                break;
            }
            b.step(None);
        }
        assert_eq!(b.master.phase(), Phase::Enabling);
        boot(&mut b, 1);
        let writes = setup_writes_over(&mut b, 1, 40);
        assert_eq!(writes, bench_setup_len());
        assert_eq!(b.master.phase(), Phase::Ready);
        assert_eq!(b.master.halted_by(), None);
    }

    #[test]
    fn a_refused_setup_halts_with_the_object_named() {
        let mut b = Bench::new();
        b.master.cycle(0, None, &mut b.out).unwrap();
        let abort = Message::SdoReply {
            node: node(2),
            index: 0x6060,
            sub: 0,
            abort: Some(0x0609_0030),
        };
        b.master.on_frame(1, &abort.emit());
        b.master.cycle(4_000, None, &mut b.out).unwrap();
        assert_eq!(
            b.master.halted_by(),
            Some(Fault::Setup {
                node: 2,
                index: 0x6060,
                sub: 0,
                abort: 0x0609_0030
            })
        );
    }

    #[test]
    fn foreign_unknown_and_malformed_frames_are_counted_and_change_nothing() {
        let mut b = Bench::new();
        b.ready();
        let before = b.master.phase();
        let frames = [
            CanFrame::new(0x383, &[1, 2]).unwrap(),    // unknown id
            CanFrame::new(0x181, &[1, 2, 3]).unwrap(), // TPDO of wrong length
            CanFrame::new(0x701, &[0x42]).unwrap(),    // undefined NMT state
            CanFrame::new(0x209, &[0; 6]).unwrap(),    // another master's RPDO
            CanFrame::new(0x189, &[0x37, 0, 0, 0, 0, 0]).unwrap(), // a node not ours
        ];
        for f in &frames {
            b.master.on_frame(b.now, f);
        }
        let c = b.master.counters();
        assert_eq!((c.unknown, c.malformed, c.ignored), (1, 2, 2));
        // Each frame once: these five, and every answer of the drives before them.
        assert_eq!(
            c.accepted + c.unknown + c.malformed + c.ignored,
            c.received,
            "{c:?}"
        );
        assert!(c.accepted > 0);
        b.step(Some(&[100, -50]));
        assert_eq!(b.master.phase(), before);
    }

    #[test]
    fn no_target_leaves_a_drives_position_limits_whatever_is_asked_or_reported() {
        let mut b = Bench::new();
        b.ready();
        let sent = |b: &Bench| -> heapless::Vec<i32, 8> {
            b.sent
                .iter()
                .filter_map(|f| match Message::parse(f) {
                    Ok(Message::Target { position, .. }) => Some(position),
                    _ => None,
                })
                .collect()
        };
        // Asked past both limits: sent at them.
        b.step(Some(&[250_000, -250_000]));
        assert_eq!(sent(&b).as_slice(), &[100_000, -100_000]);
        // Halted, a drive that reports itself past its limit is held at the limit.
        b.master.halt(Fault::Requested);
        b.master.on_frame(
            b.now,
            &Message::Actual {
                node: node(1),
                status: 0x0637,
                position: 123_456,
            }
            .emit(),
        );
        b.master.cycle(b.now, None, &mut b.out).unwrap();
        let held: heapless::Vec<i32, 8> = b
            .out
            .iter()
            .filter_map(|f| match Message::parse(f) {
                Ok(Message::Target { node, position, .. }) if node.get() == 1 => Some(position),
                _ => None,
            })
            .collect();
        assert_eq!(held.as_slice(), &[100_000]);
        // And so is it at the end of the run.
        b.master.shut_down();
        b.master.cycle(b.now, None, &mut b.out).unwrap();
        assert!(b.out.iter().all(|f| match Message::parse(f) {
            Ok(Message::Target { position, .. }) => (-100_000..=100_000).contains(&position),
            _ => true,
        }));
    }

    #[test]
    fn bad_setups_are_refused() {
        let d = two_drives()[0];
        let cfg = MasterConfig::default();
        assert_eq!(
            Master::new(cfg, &[]).err(),
            Some(MasterError::DriveCount(0))
        );
        assert_eq!(
            Master::new(cfg, &[d, d]).err(),
            Some(MasterError::DuplicateNode(1))
        );
        let zero = MasterConfig { cycle_us: 0, ..cfg };
        assert_eq!(Master::new(zero, &[d]).err(), Some(MasterError::BadTiming));
        let odd = MasterConfig {
            cycle_us: 1_234,
            ..cfg
        };
        assert_eq!(
            Master::new(odd, &[d]).err(),
            Some(MasterError::CycleNotExpressible(1_234))
        );
        for lag in [0, MAX_TARGET_LAG as u8 + 1] {
            let c = MasterConfig {
                target_lag: lag,
                ..cfg
            };
            assert_eq!(Master::new(c, &[d]).err(), Some(MasterError::BadTiming));
        }
        let deaf = MasterConfig {
            master_timeout_ms: cfg.master_heartbeat_ms,
            ..cfg
        };
        assert_eq!(Master::new(deaf, &[d]).err(), Some(MasterError::BadTiming));
        for n in [0, 128, 1] {
            let c = MasterConfig { node: n, ..cfg };
            assert_eq!(
                Master::new(c, &[d]).err(),
                Some(MasterError::BadMasterNode(n))
            );
        }
        let c = MasterConfig {
            abort_connection: 4,
            ..cfg
        };
        assert_eq!(
            Master::new(c, &[d]).err(),
            Some(MasterError::BadOption(0x6007, 4))
        );
        let inverted = DriveConfig {
            position_limits: [5, -5],
            ..d
        };
        assert_eq!(
            Master::new(cfg, &[inverted]).err(),
            Some(MasterError::BadLimits(1))
        );
        let mut m = Master::new(cfg, &[d]).unwrap();
        let mut out = Outbox::new();
        assert_eq!(
            m.cycle(0, Some(&[1, 2]), &mut out),
            Err(MasterError::TargetCount {
                expected: 1,
                got: 2
            })
        );
    }

    /// Jaws an object stops: with a grip lead the target stays that far below them (no
    /// following error, the jaws press with the lead), and they open again when the target
    /// does; without one the same closing is a following error.
    #[test]
    fn a_gripper_stopped_by_an_object_presses_on_it_with_its_lead() {
        let target_of = |b: &Bench| {
            b.sent.iter().find_map(|f| match Message::parse(f) {
                Ok(Message::Target { node, position, .. }) if node.get() == 1 => Some(position),
                _ => None,
            })
        };
        for lead in [300u32, 0] {
            let mut drives = two_drives();
            drives[0].grip_lead = lead;
            let mut b = Bench::new();
            b.master = Master::new(MasterConfig::default(), &drives).unwrap();
            b.ready();
            b.floor[0] = -500;
            let mut t = 100;
            for _ in 0..40 {
                t -= 100;
                b.step(Some(&[t, -50]));
            }
            if lead == 0 {
                assert!(matches!(
                    b.master.halted_by(),
                    Some(Fault::FollowingError { node: 1, .. })
                ));
                continue;
            }
            assert_eq!(b.master.phase(), Phase::Ready, "{:?}", b.master.halted_by());
            assert_eq!(b.position[0], -500);
            assert_eq!(target_of(&b), Some(-500 - lead as i32));
            // Opening is not held back.
            for _ in 0..5 {
                b.step(Some(&[400, -50]));
            }
            assert_eq!(b.position[0], 400);
            assert_eq!(b.master.phase(), Phase::Ready);
        }
    }
}
