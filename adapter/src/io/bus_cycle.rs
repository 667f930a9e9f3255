//! The CAN cycle: a thread that, every period, takes in what the drives sent, runs core's
//! [`Master`], passes the next trajectory sample through the last-line clamp and sends the
//! cycle's frames. The pipeline hands it whole trajectories and reads its status; a fault the
//! master sees halts the drives in that same cycle and drops the rest of the trajectory.
//!
//! Stopping it ([`Bus::stop`], or dropping it — an unwinding panic too) first quick-stops and
//! disables every drive ([`Master::shut_down`]), and only then ends SYNC and the master's
//! heartbeat; a cycle that dies without that (a killed process) leaves the drives to stop by
//! themselves when the heartbeat stops (their 0x1016 and 0x6007).
//!
//! The cycle never waits on the pipeline. Requests (halt, resume, stop) are atomic flags, read
//! every cycle. The trajectory and the status are behind a mutex that the cycle only tries: it
//! keeps up to [`LOOKAHEAD`] samples of its own, so a cycle that finds the mutex held (its
//! holder preempted at normal priority: priority inversion) goes on with the motion and
//! publishes its status at the next cycle that gets the lock.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use gpmp_core::canopen::joint_guard::{clamp_targets, to_counts, JointLimit};
use gpmp_core::canopen::master::{
    Counters, Event, Fault, Master, MasterError, Outbox, Phase, MAX_DRIVES,
};

use crate::engine::release::ReleaseFloor;
use crate::formats::config::Axis;
use crate::io::can_port::{CanPort, Received};

/// One trajectory sample: a position per axis (rad, m), and whether the gripper's width is
/// to be read when it is sent (the grasp has settled).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Positions, axis order.
    pub q: [f32; MAX_DRIVES],
    /// Read the gripper's width at this sample.
    pub mark: bool,
}

/// What the bus thread reports.
#[derive(Clone, Debug, Default)]
pub struct BusStatus {
    /// The master's phase.
    pub phase: Option<Phase>,
    /// Why the drives are halted.
    pub halted_by: Option<Fault>,
    /// Last reported positions (rad, m), axis order; `None` until every drive has reported.
    pub actual: Option<Vec<f32>>,
    /// Samples still to send.
    pub queued: usize,
    /// The gripper's width at the last marked sample (m).
    pub grasp_width: Option<f32>,
    /// The master's frame counters.
    pub counters: Counters,
    /// Things on the bus that are not frames of this profile (extended ids, error frames).
    pub foreign: u64,
    /// Send or receive errors of the interface.
    pub io_errors: u64,
    /// Samples the clamp changed (limit, velocity or not-a-number).
    pub clamped: u64,
    /// Samples sent.
    pub streamed: u64,
    /// When the first sample of the latest motion went out (the cycle that sent it).
    pub motion_started: Option<Instant>,
    /// Cycles that started later than one period after their deadline.
    pub overruns: u64,
    /// Cycles that found the shared state busy (they went on from their own samples).
    pub lock_misses: u64,
    /// Cycles that, mid-trajectory, had no sample of their own left and found the shared state
    /// busy, so held the last targets.
    pub starved: u64,
    /// Whether the cycle's thread was made real-time (`None`: not asked).
    pub realtime: Option<Result<(), String>>,
    /// Whether the process's memory was locked for it (`None`: not asked).
    pub memory_locked: Option<Result<(), String>>,
    /// Major page faults the cycle's thread took since its first cycle (each a wait on
    /// disk), refreshed every 250 cycles.
    pub major_faults: u64,
    /// Resume requests the master has answered.
    pub resumes: u64,
    /// Its answer to the latest.
    pub last_resume: Option<Result<(), MasterError>>,
    /// Every drive disabled after a stop ([`Master::is_off`]).
    pub off: bool,
}

/// Samples the cycle takes from the shared queue ahead of sending them (0.5 s at a 4 ms cycle):
/// how long the pipeline may hold the shared state before the motion is held up.
pub const LOOKAHEAD: usize = 128;

/// What the pipeline and the cycle share behind the mutex.
#[derive(Default)]
struct Shared {
    queue: VecDeque<Sample>,
    /// After a grasp, how far past the measured width later openings go at least, and the
    /// widest opening ([`Bus::release_past_grasp`]).
    release: Option<(f32, f32)>,
    status: BusStatus,
    /// Wake-up lateness of recent cycles (µs), refreshed every second.
    lateness_us: VecDeque<u32>,
    /// The master's events not taken yet ([`Bus::take_events`]), at most [`EVENTS_KEPT`].
    events: Vec<Event>,
}

/// Master events the shared state holds for the pipeline; beyond, they wait in the master
/// (which drops its oldest and counts them).
const EVENTS_KEPT: usize = 256;

/// What the pipeline asks of the cycle, read by it every cycle without a lock.
#[derive(Default)]
struct Requests {
    halt: AtomicBool,
    resume: AtomicBool,
    shut_down: AtomicBool,
    stop: AtomicBool,
}

/// How long a stop waits for the drives to report themselves disabled before it ends the
/// cycle anyway (they then stop by themselves when the master's heartbeat does).
pub const SHUTDOWN_WAIT: Duration = Duration::from_secs(1);

/// The shared state held ([`Bus::hold_shared`]); released when dropped.
pub struct HeldShared<'a>(#[allow(dead_code)] std::sync::MutexGuard<'a, Shared>);

/// The running cycle.
pub struct Bus {
    shared: Arc<Mutex<Shared>>,
    requests: Arc<Requests>,
    thread: Option<JoinHandle<()>>,
    /// The cycle period.
    pub period: Duration,
}

/// Recent cycles kept for the lateness figures.
const LATENESS_KEPT: usize = 20_000;

fn lock(s: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    // A panicked holder cannot leave the queue half-written (every change is one statement);
    // go on with what is there.
    s.lock().unwrap_or_else(|p| p.into_inner())
}

impl Bus {
    /// Starts the cycle on `port` for `master`'s drives, one [`Axis`] each, at normal
    /// priority.
    pub fn start(port: Box<dyn CanPort>, master: Master, axes: Vec<Axis>) -> Bus {
        Self::start_with_priority(port, master, axes, 0)
    }

    /// [`Bus::start`] with the cycle's thread real-time at `priority` (1–99; 0: normal). If the
    /// system refuses, the cycle runs at normal priority and [`BusStatus::realtime`] says why.
    pub fn start_with_priority(
        mut port: Box<dyn CanPort>,
        mut master: Master,
        axes: Vec<Axis>,
        priority: i32,
    ) -> Bus {
        // The events' room is taken once: the cycle never allocates for them.
        let shared = Arc::new(Mutex::new(Shared {
            events: Vec::with_capacity(EVENTS_KEPT),
            ..Shared::default()
        }));
        let requests = Arc::new(Requests::default());
        let period = Duration::from_micros(master.cycle_us() as u64);
        let (s, r) = (shared.clone(), requests.clone());
        let thread = std::thread::Builder::new()
            .name("gpmp-can".into())
            .spawn(move || {
                if priority > 0 {
                    let r = crate::io::realtime::make_current_thread_realtime(priority);
                    let m = crate::io::realtime::lock_memory();
                    let mut st = lock(&s);
                    st.status.realtime = Some(r);
                    st.status.memory_locked = Some(m);
                }
                run_cycle(&mut *port, &mut master, &axes, &s, &r, period)
            })
            .ok();
        Bus {
            shared,
            requests,
            thread,
            period,
        }
    }

    /// From now on, once a marked sample has read the gripper's width, every later opening of
    /// that motion goes at least `gap` past the width read, and `max` at most
    /// ([`ReleaseFloor`]): an object wider than it was seen is let go at its placement.
    pub fn release_past_grasp(&self, gap: f32, max: f32) {
        lock(&self.shared).release = Some((gap, max));
    }

    /// Queues a trajectory (after whatever is queued).
    pub fn stream(&self, samples: impl IntoIterator<Item = Sample>) {
        let mut s = lock(&self.shared);
        s.status.grasp_width = None;
        let before = s.queue.len();
        s.queue.extend(samples);
        // Seen by the next status read, before the cycle has taken anything.
        s.status.queued += s.queue.len() - before;
    }

    /// Halts every drive in quick stop from the next cycle ([`Fault::Requested`]), dropping
    /// the queue.
    pub fn halt(&self) {
        self.requests.halt.store(true, Ordering::SeqCst);
    }

    /// Asks the master to leave the halt and waits up to `timeout` for its answer: refused
    /// while the cause remains ([`MasterError::StillFaulted`]).
    pub fn resume(&self, timeout: Duration) -> Result<(), String> {
        let before = self.status().resumes;
        self.requests.resume.store(true, Ordering::SeqCst);
        let (answered, st) = self.wait_for(timeout, |s| s.resumes > before);
        match (answered, st.last_resume) {
            (true, Some(Ok(()))) => Ok(()),
            (true, Some(Err(e))) => Err(e.to_string()),
            _ => Err(format!("the CAN cycle did not answer within {timeout:?}")),
        }
    }

    /// What the master did on its own since the last call (setup retries, boot-ups, the
    /// start), oldest first, for the log.
    pub fn take_events(&self) -> Vec<Event> {
        lock(&self.shared).events.drain(..).collect()
    }

    /// The status now.
    pub fn status(&self) -> BusStatus {
        lock(&self.shared).status.clone()
    }

    /// The cycle's wake-up lateness over its recent cycles (µs): median, 99th percentile and
    /// largest.
    pub fn lateness_us(&self) -> [u32; 3] {
        let v = lock(&self.shared).lateness_us.clone();
        [
            percentile(&v, 50.0),
            percentile(&v, 99.0),
            v.iter().copied().max().unwrap_or(0),
        ]
    }

    /// Holds the shared state until the guard is dropped, as a pipeline thread preempted
    /// inside [`Bus::status`] or [`Bus::stream`] would (for tests of the cycle under priority
    /// inversion). The thread that holds it must not call the bus's other methods meanwhile.
    #[doc(hidden)]
    pub fn hold_shared(&self) -> HeldShared<'_> {
        HeldShared(lock(&self.shared))
    }

    /// Waits until `done` holds for the status, or `timeout`; the last status either way.
    pub fn wait_for(
        &self,
        timeout: Duration,
        mut done: impl FnMut(&BusStatus) -> bool,
    ) -> (bool, BusStatus) {
        let t0 = Instant::now();
        loop {
            let st = self.status();
            if done(&st) {
                return (true, st);
            }
            if t0.elapsed() > timeout {
                return (false, st);
            }
            std::thread::sleep(self.period);
        }
    }

    /// Ends the cycle at once, without [`Bus::stop`]'s quick stop and disable: SYNC and the
    /// master's heartbeat simply stop, as when the process is killed (for tests of the
    /// drives' own reaction).
    #[doc(hidden)]
    pub fn abandon(mut self) {
        self.requests.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }

    /// Quick-stops and disables every drive (waiting up to [`SHUTDOWN_WAIT`] for them to
    /// report it), then stops the thread: no SYNC, no heartbeat after that.
    pub fn stop(&mut self) {
        let alive = self.thread.as_ref().is_some_and(|t| !t.is_finished());
        if alive {
            self.requests.shut_down.store(true, Ordering::SeqCst);
            self.wait_for(SHUTDOWN_WAIT, |s| s.off);
        }
        self.requests.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Bus {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Sends the cycle's frames; a failed send is counted.
fn send_all(port: &mut dyn CanPort, out: &Outbox, io_errors: &mut u64) {
    for f in out {
        if port.send(f).is_err() {
            *io_errors += 1;
        }
    }
}

fn run_cycle(
    port: &mut dyn CanPort,
    master: &mut Master,
    axes: &[Axis],
    shared: &Mutex<Shared>,
    requests: &Requests,
    period: Duration,
) {
    // Long by design: one real-time loop — receive, the master, the clamp, send, timing — kept in
    // one place so that nothing on its path allocates or blocks unseen.
    let n = axes.len().min(MAX_DRIVES);
    let limits: Vec<JointLimit> = axes.iter().map(|a| a.limit).collect();
    let dt = period.as_secs_f32();
    let t0 = Instant::now();
    let mut deadline = t0;
    let mut out = Outbox::new();
    let mut last_sent = vec![0.0f32; n];
    let mut have_last = false;
    let mut was_streaming = false;
    let mut counts = vec![0i32; n];
    let mut clamped = vec![0.0f32; n];
    let (mut foreign, mut overruns, mut streamed, mut n_clamped) = (0, 0, 0, 0);
    let mut io_errors = 0u64;
    let (mut lock_misses, mut starved) = (0, 0);
    let mut resumes = 0u64;
    let mut last_resume: Option<Result<(), MasterError>> = None;
    // Every buffer is made here: a cycle allocates nothing (the status snapshot of the
    // lateness, once a second, aside).
    let mut lateness: VecDeque<u32> = VecDeque::with_capacity(LATENESS_KEPT);
    let mut ahead: VecDeque<Sample> = VecDeque::with_capacity(LOOKAHEAD);
    let mut actual = [0.0f32; MAX_DRIVES];
    let mut want = [0.0f32; MAX_DRIVES];
    // Status a cycle without the lock could not publish, for the next that has it.
    let mut motion_started: Option<Instant> = None;
    let mut grasp_width: Option<f32> = None;
    // The release of the motion under way (set at its grasp), and how it is made.
    let mut release: Option<ReleaseFloor> = None;
    let mut release_past: Option<(f32, f32)> = None;
    // Whether the shared queue held more samples when the cycle last had the lock.
    let mut queue_left = false;
    let faults_at_start = crate::io::realtime::thread_major_faults();
    loop {
        let now = Instant::now();
        if deadline > now {
            std::thread::sleep(deadline - now);
        }
        let woke = Instant::now();
        let late = woke.saturating_duration_since(deadline);
        if late > period {
            overruns += 1;
            deadline = woke;
        }
        if lateness.len() == LATENESS_KEPT {
            lateness.pop_front();
        }
        lateness.push_back(late.as_micros().min(u32::MAX as u128) as u32);
        deadline += period;
        let now_us = (woke - t0).as_micros() as u64;
        if requests.stop.load(Ordering::SeqCst) {
            return;
        }
        // What the drives sent.
        loop {
            match port.recv() {
                Ok(Some(Received::Frame(f))) => master.on_frame(now_us, &f),
                Ok(Some(Received::Foreign(_))) => foreign += 1,
                Ok(None) => break,
                Err(_) => {
                    io_errors += 1;
                    break;
                }
            }
        }
        let mut have_actual = true;
        for (i, a) in actual.iter_mut().enumerate().take(n) {
            match master.actual(i) {
                Some((c, _)) => *a = c as f32 / axes[i].counts_per_unit,
                None => have_actual = false,
            }
        }
        if requests.halt.swap(false, Ordering::SeqCst) {
            master.halt(Fault::Requested);
        }
        if requests.resume.swap(false, Ordering::SeqCst) {
            last_resume = Some(master.resume(now_us));
            resumes += 1;
        }
        if requests.shut_down.swap(false, Ordering::SeqCst) {
            master.shut_down();
        }
        let streaming = master.ready() && master.halted_by().is_none();
        // The cycle never waits for the pipeline: with the shared state busy it goes on from
        // the samples it took ahead.
        let mut guard = match shared.try_lock() {
            Ok(s) => Some(s),
            Err(std::sync::TryLockError::Poisoned(p)) => Some(p.into_inner()),
            Err(std::sync::TryLockError::WouldBlock) => {
                lock_misses += 1;
                None
            }
        };
        if let Some(s) = guard.as_mut() {
            release_past = s.release;
            if streaming {
                while ahead.len() < LOOKAHEAD {
                    match s.queue.pop_front() {
                        Some(x) => ahead.push_back(x),
                        None => break,
                    }
                }
            } else {
                // Not streaming: whatever was queued is void.
                s.queue.clear();
            }
            queue_left = !s.queue.is_empty();
        }
        let targets = if streaming {
            if !have_last && have_actual {
                last_sent.copy_from_slice(&actual[..n]);
                have_last = true;
            }
            let wanted = ahead.pop_front();
            let starving = wanted.is_none() && guard.is_none() && queue_left;
            if starving {
                starved += 1;
            }
            match wanted {
                Some(w) => {
                    want[..n].copy_from_slice(&w.q[..n]);
                    if let Some(r) = release.as_mut() {
                        // The gripper is the last axis.
                        want[n - 1] = r.opening(want[n - 1]);
                    }
                }
                None => want[..n].copy_from_slice(&last_sent),
            }
            if wanted.is_none() && !starving {
                // The motion is over.
                release = None;
            }
            match clamp_targets(&limits, &last_sent, &want[..n], dt, &mut clamped) {
                Ok(c) if have_last => {
                    // A change below half a count is float rounding at the velocity bound, not
                    // on the wire.
                    let changed = (0..n)
                        .any(|i| (clamped[i] - want[i]).abs() * axes[i].counts_per_unit > 0.5);
                    if c.not_a_number > 0 || ((c.position + c.velocity) > 0 && changed) {
                        n_clamped += 1;
                    }
                    // All axes convert or none is sent (`counts` keeps the last targets sent).
                    let mut next = [0i32; MAX_DRIVES];
                    let ok = (0..n).all(|i| {
                        to_counts(i, clamped[i], axes[i].counts_per_unit)
                            .map(|v| next[i] = v)
                            .is_ok()
                    });
                    if ok {
                        counts.copy_from_slice(&next[..n]);
                        last_sent.copy_from_slice(&clamped);
                        if wanted.is_some() {
                            streamed += 1;
                            if !was_streaming {
                                motion_started = Some(Instant::now());
                            }
                        }
                        // A starved cycle holds mid-trajectory: still streaming.
                        was_streaming = wanted.is_some() || starving;
                        if wanted.is_some_and(|w| w.mark) && have_actual {
                            // The gripper is the last axis.
                            grasp_width = Some(actual[n - 1]);
                            release = release_past.map(|(gap, max)| {
                                ReleaseFloor::new(actual[n - 1], gap, max, want[n - 1])
                            });
                        }
                        Some(counts.as_slice())
                    } else {
                        None
                    }
                }
                _ => None,
            }
        } else {
            // Not streaming: the samples taken are void, and the clamp starts again from where
            // the drives stand.
            ahead.clear();
            release = None;
            have_last = false;
            was_streaming = false;
            None
        };
        // Master errors are only wrong target counts, which cannot happen here.
        let _ = master.cycle(now_us, targets, &mut out);
        if let Some(mut s) = guard {
            let queued = s.queue.len() + ahead.len();
            let st = &mut s.status;
            st.phase = Some(master.phase());
            st.halted_by = master.halted_by();
            match (&mut st.actual, have_actual) {
                (Some(v), true) => v.copy_from_slice(&actual[..n]),
                (a, true) => *a = Some(actual[..n].to_vec()),
                (a, false) => *a = None,
            }
            st.queued = queued;
            if let Some(t) = motion_started.take() {
                st.motion_started = Some(t);
            }
            if let Some(w) = grasp_width.take() {
                st.grasp_width = Some(w);
            }
            st.counters = master.counters();
            while s.events.len() < EVENTS_KEPT {
                let Some(e) = master.take_event() else { break };
                s.events.push(e);
            }
            let st = &mut s.status;
            st.foreign = foreign;
            st.io_errors = io_errors;
            st.clamped = n_clamped;
            st.streamed = streamed;
            st.overruns = overruns;
            st.lock_misses = lock_misses;
            st.starved = starved;
            st.resumes = resumes;
            st.last_resume = last_resume;
            st.off = master.is_off();
            if master.counters().cycles % 250 == 0 || s.lateness_us.is_empty() {
                s.lateness_us.clone_from(&lateness);
                if let (Some(a), Some(b)) =
                    (faults_at_start, crate::io::realtime::thread_major_faults())
                {
                    s.status.major_faults = b.saturating_sub(a);
                }
            }
        }
        send_all(port, &out, &mut io_errors);
    }
}

/// Percentile `p` (0–100) of `v` (sorted copy), or 0 when empty.
pub fn percentile(v: &VecDeque<u32>, p: f64) -> u32 {
    if v.is_empty() {
        return 0;
    }
    let mut s: Vec<u32> = v.iter().copied().collect();
    s.sort_unstable();
    let i = ((p / 100.0) * (s.len() - 1) as f64).round() as usize;
    s[i.min(s.len() - 1)]
}
