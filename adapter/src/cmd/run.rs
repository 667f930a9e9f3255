//! `gpmp run`: the task on the robot. Frames in from the camera link, Algorithm 1 on the
//! pipeline, trajectories out through the CAN cycle, the state checkpointed after every step.
//!
//! A drive fault pauses the task (the drives are already in quick stop) until a decision: the
//! operator's over the control service (`gpmp ctl resume`, `home` or `stop`), or — for a kind
//! the config lets resume by itself — the fault policy's, a bounded number of times. A resume
//! is refused while the fault's cause remains. Once the drives are enabled again the arm goes
//! back to home along the path it came and the task goes on from a new look (after `home`,
//! the run ends there). A stop request (SIGINT, SIGTERM, `gpmp ctl stop`) halts the drives,
//! checkpoints and returns; a later run resumes from the checkpoint.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use gpmp_core::canopen::master::{Event as MasterEvent, Fault, Master, Phase, MAX_DRIVES};
use gpmp_core::geometry::math::Vec3;
use gpmp_core::geometry::object::Object;
use gpmp_core::motion::grasp::Grasp;
use gpmp_core::perception::update::{Acted, JawsClosed, UpdateReport};
use gpmp_core::plan::select::Action;
use tracing::{info, warn};

use crate::engine::arm_plan::{samples_for, Jaws};
use crate::engine::fault_policy::{self, Decision, FaultPolicy};
use crate::engine::pipeline::{Depth, Pipeline};
use crate::formats::checkpoint::{Checkpoint, ClosedOn, InFlight, SavedFrame};
use crate::formats::config::Setup;
use crate::io::bus_cycle::{Bus, Sample};
use crate::io::can_port::CanPort;
use crate::io::control_ipc::{Command as Control, ControlServer, Reply};
use crate::io::frame_ipc::{CameraLink, Frame, Polled};

/// How long the drives stay in quick stop after a fault before the run asks them back.
pub const RESUME_AFTER: Duration = Duration::from_millis(500);

/// How long a resume waits for every drive to be enabled before it answers the operator.
pub const RESUME_WAIT: Duration = Duration::from_secs(10);

/// How far from home (rad) the arm may stand when a run starts.
pub const HOME_TOLERANCE: f32 = 0.05;

/// How a run is steered from outside.
#[derive(Clone)]
pub struct RunOptions {
    /// Set by a signal: halt, checkpoint, return.
    pub stop: Arc<AtomicBool>,
    /// Resume from the checkpoint if there is one (else start afresh and overwrite it).
    pub resume: bool,
    /// How often a wait for the drives or the camera is logged again, and how much longer
    /// than planned a motion may take before the run stops with an error.
    pub timeout: Duration,
    /// Told of every step (hil's world, tests).
    pub events: Option<Sender<Event>>,
}

impl RunOptions {
    /// Defaults: resume, 60 s timeouts, no events.
    pub fn new(stop: Arc<AtomicBool>) -> Self {
        Self {
            stop,
            resume: true,
            timeout: Duration::from_secs(60),
            events: None,
        }
    }
}

/// What happened, for whoever listens.
#[derive(Clone, Debug)]
pub enum Event {
    /// The drives are enabled and the first look is taken.
    Started {
        /// Objects known.
        objects: usize,
        /// Resumed from a checkpoint.
        resumed: bool,
    },
    /// A pick-and-place was sent to the drives.
    Streaming {
        /// The action.
        action: Action,
        /// The object as known when it was picked.
        object: Box<Object>,
        /// Samples in its trajectory.
        samples: usize,
        /// The grasp at the pick: the tool's pose (its y the jaws' closing axis) and the
        /// width the jaws must span (m).
        grasp: Grasp,
        /// Time from the start of planning (the frame already looked at) to the trajectory
        /// queued: selection, motion planning, the trajectory, the checkpoint (ms).
        plan_to_queue_ms: f64,
    },
    /// The motion finished and the drives stand still.
    Executed {
        /// The action.
        action: Action,
        /// The gripper closed on something.
        held: bool,
        /// Where it held something: the jaws' axis and where they stopped.
        closed_on: Option<JawsClosed>,
    },
    /// The drives were halted.
    Halted(Fault),
    /// The state was updated from a new frame.
    Updated(Box<UpdateReport>),
    /// The arm goes back to home along the path it came (after a fault or a restart).
    Returning {
        /// Samples of the way back.
        samples: usize,
    },
    /// The counters after a step, and at the end.
    Counters(Counters),
    /// The run ended.
    Ended(Ended),
}

/// What the run has counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Frames taken.
    pub frames_accepted: u64,
    /// Frames rejected (size, camera, scale, id, age).
    pub frames_rejected: u64,
    /// Publisher restarts seen.
    pub publisher_restarts: u64,
    /// CAN frames of ids this profile does not use.
    pub can_unknown: u64,
    /// CAN frames of known ids that did not parse.
    pub can_malformed: u64,
    /// Well-formed CAN frames not for the adapter.
    pub can_ignored: u64,
    /// Bus traffic that is not classic 11-bit data frames (extended, remote, error frames).
    pub can_foreign: u64,
    /// Send or receive errors of the interface.
    pub can_io_errors: u64,
    /// Samples the last-line clamp changed.
    pub clamped: u64,
    /// Cycles that started more than a period late.
    pub overruns: u64,
    /// Major page faults (waits on disk) the CAN cycle's thread took.
    pub cycle_major_faults: u64,
    /// CAN cycles that found the shared state held by the pipeline.
    pub cycle_lock_misses: u64,
    /// Of those, the cycles mid-trajectory with no sample of their own left (they held).
    pub cycle_starved: u64,
    /// Wake-up lateness of the CAN cycle over its recent cycles (µs): median, 99th
    /// percentile, largest.
    pub cycle_late_us: [u32; 3],
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ended {
    /// Task complete.
    Complete {
        /// Actions done in all (across restarts).
        actions: u32,
    },
    /// Stopped on request, state checkpointed.
    Stopped {
        /// Actions done.
        actions: u32,
    },
    /// The action cap was reached.
    Cap {
        /// Actions done.
        actions: u32,
    },
    /// No action the arm can carry out.
    Stuck {
        /// Actions done.
        actions: u32,
    },
}

struct Runner<'a> {
    setup: &'a Setup,
    opts: &'a RunOptions,
    cam: CameraLink,
    bus: Bus,
    pipe: Pipeline,
    ckpt: Checkpoint,
    jaws: Jaws,
    last_wait: Option<String>,
    /// When the last frame taken arrived.
    frame_in: Instant,
    /// The trajectory sampler's buffer, kept from step to step.
    traj_buf: Vec<gpmp_core::motion::rrt::Q>,
    /// The operator's requests.
    control: ControlServer,
    /// Which halts end without the operator.
    policy: FaultPolicy,
    /// The operator asked for home: the run ends once the arm is back there.
    home_requested: bool,
}

fn emit(opts: &RunOptions, e: Event) {
    if let Some(tx) = &opts.events {
        let _ = tx.send(e);
    }
}

/// Runs the configured task on `port` until it ends, a stop is requested or an error that
/// leaves nothing to do (the drives are halted before it returns).
pub fn run(setup: &Setup, port: Box<dyn CanPort>, opts: &RunOptions) -> Result<Ended> {
    let master = Master::new(setup.master, &setup.drives).context("CAN")?;
    let cam = CameraLink::new(
        &setup.file.camera.service,
        setup.camera.intrinsics,
        Duration::from_millis(setup.file.camera.max_age_ms as u64),
    )
    .map_err(|e| anyhow!("camera: {e}"))?;
    let control = ControlServer::new(&setup.file.run.control_service)
        .map_err(|e| anyhow!("control service: {e}"))?;
    let g = &setup.file.can.gripper;
    let mut r = Runner {
        setup,
        opts,
        cam,
        bus: Bus::start_with_priority(
            port,
            master,
            setup.axes.clone(),
            setup.file.can.realtime_priority,
        ),
        pipe: Pipeline::new(setup)?,
        ckpt: Checkpoint::new(setup),
        jaws: Jaws {
            speed: g.speed,
            squeeze: g.squeeze,
            settle: 0.25,
        },
        last_wait: None,
        frame_in: Instant::now(),
        traj_buf: Vec::new(),
        control,
        policy: FaultPolicy::new(setup.file.faults.auto_resume.clone()),
        home_requested: false,
    };
    // The jaws let go of an object wider than it was seen: past its measured width by the
    // squeeze.
    r.bus
        .release_past_grasp(g.squeeze, setup.file.robot.max_opening);
    let out = r.run();
    let c = r.counters();
    info!(
        major_faults = c.cycle_major_faults,
        overruns = c.overruns,
        lock_misses = c.cycle_lock_misses,
        starved = c.cycle_starved,
        late_us_median = c.cycle_late_us[0],
        late_us_p99 = c.cycle_late_us[1],
        late_us_max = c.cycle_late_us[2],
        can_unknown = c.can_unknown,
        can_malformed = c.can_malformed,
        can_ignored = c.can_ignored,
        can_foreign = c.can_foreign,
        can_io_errors = c.can_io_errors,
        "CAN cycle at the end of the run"
    );
    emit(opts, Event::Counters(c));
    if !matches!(out, Ok(Ended::Complete { .. })) {
        // Whatever ended it, the drives hold.
        r.bus.halt();
        r.bus.wait_for(Duration::from_millis(100), |s| {
            s.phase == Some(Phase::Halted)
        });
    }
    if let Ok(e) = &out {
        emit(opts, Event::Ended(*e));
    }
    out
}

impl Runner<'_> {
    fn stopping(&self) -> bool {
        self.opts.stop.load(Ordering::SeqCst)
    }

    fn stopped(&mut self) -> Result<Ended> {
        info!(
            actions = self.pipe.actions,
            "stop requested: drives halted, state checkpointed"
        );
        Ok(Ended::Stopped {
            actions: self.pipe.actions,
        })
    }

    fn run(&mut self) -> Result<Ended> {
        // Long by design: the task's life in order — drives ready, back home after a kill, resume or
        // first view, then each step of Algorithm 1 — reads best as one sequence; the steps'
        // work is in the methods it calls.
        std::thread::sleep(self.bus.period * 2);
        let status = self.bus.status();
        match status.realtime {
            Some(Ok(())) => info!(
                priority = self.setup.file.can.realtime_priority,
                "CAN cycle runs SCHED_FIFO"
            ),
            Some(Err(why)) => warn!(reason = %why, "CAN cycle runs at normal priority"),
            None => info!("CAN cycle runs at normal priority (none configured)"),
        }
        match status.memory_locked {
            Some(Ok(())) => info!("memory locked: the CAN cycle takes no page fault"),
            Some(Err(why)) => warn!(reason = %why, "memory not locked"),
            None => {}
        }
        let Some(q) = self.drives_ready()? else {
            return self.stopped();
        };
        let home = self.pipe.arm().home;
        let dof = self.pipe.arm().chain.dof();
        let far = (0..dof).map(|i| (q[i] - home[i]).abs()).fold(0.0, f32::max);
        let mut resumed = false;
        let loaded = if self.opts.resume && self.ckpt.exists() {
            Some(self.ckpt.load()?)
        } else {
            None
        };
        if far > HOME_TOLERANCE {
            // Killed mid-motion: back to home along the path it came, if it is on it.
            let path = loaded
                .as_ref()
                .and_then(|l| l.state.in_flight.as_ref())
                .map(|f| &f.path);
            match path.and_then(|p| retrace_from(p, &q, &self.max_step())) {
                Some(back) => {
                    info!(samples = back.len(), "the arm is on the interrupted path: back to home along it");
                    if !self.move_and_wait(back)? || self.home_requested {
                        return self.stopped();
                    }
                }
                None => bail!(
                    "the arm stands {far:.3} rad from home (more than {HOME_TOLERANCE}) and not on a path the checkpoint knows: bring it home first"
                ),
            }
        }
        let Some(frame) = self.next_frame()? else {
            return self.stopped();
        };
        let depth = self.pipe.prepare(frame, &home)?;
        if let Some(l) = loaded {
            let (w, h) = (l.state.width, l.state.height);
            let k = self.setup.camera.intrinsics;
            if (w, h) != (k.width as u32, k.height as u32) {
                bail!(
                    "the checkpoint's frame is {w} × {h}, the camera's {} × {}",
                    k.width,
                    k.height
                );
            }
            // An action whose motion ended counts as done; one cut short was undone on the
            // way back (or never started) and the new look finds things as they are.
            let acted = l.state.in_flight.as_ref().and_then(|f| {
                f.executed.map(|held| Acted {
                    object: f.object,
                    placed: f.placed.clone(),
                    held,
                    // Checked as the checkpoint loaded.
                    closed_on: f.closed_on.and_then(|c| c.jaws().ok()),
                })
            });
            let actions = l.state.actions + u32::from(acted.is_some());
            self.pipe.restore(
                l.belief,
                l.state.known,
                actions,
                Depth::Owned {
                    depth: l.depth,
                    scale: l.state.depth_scale,
                    free_to: Vec::new(),
                },
            )?;
            let rep = self.pipe.update(depth, acted.as_ref())?;
            info!(
                actions,
                objects = self.pipe.known.len(),
                "resumed from the checkpoint"
            );
            emit(self.opts, Event::Updated(Box::new(rep)));
            resumed = true;
        } else {
            let n = self.pipe.first_view(depth)?;
            info!(
                objects = n,
                occluded = self.pipe.belief.occluded_count(),
                "first view"
            );
        }
        emit(
            self.opts,
            Event::Started {
                objects: self.pipe.known.len(),
                resumed,
            },
        );
        loop {
            self.save(None)?;
            if self.stopping() {
                return self.stopped();
            }
            if self.pipe.complete() {
                info!(actions = self.pipe.actions, "task complete");
                self.ckpt.clear()?;
                return Ok(Ended::Complete {
                    actions: self.pipe.actions,
                });
            }
            if self.pipe.actions >= self.setup.file.task.max_actions {
                warn!(
                    actions = self.pipe.actions,
                    "action cap reached, task not complete"
                );
                return Ok(Ended::Cap {
                    actions: self.pipe.actions,
                });
            }
            let since_plan = Instant::now();
            let frame_in = self.frame_in;
            let Some(planned) = self.pipe.plan_next()? else {
                warn!("no action the arm can carry out");
                return Ok(Ended::Stuck {
                    actions: self.pipe.actions,
                });
            };
            let dt = self.bus.period.as_secs_f32();
            let opening = self.jaw_now()?;
            let samples = samples_for(
                &planned.plan,
                self.pipe.arm(),
                &self.jaws,
                self.setup.axes.len(),
                opening,
                dt,
                &mut self.traj_buf,
            )
            .map_err(|e| anyhow!("trajectory: {e}"))?;
            let a = planned.action;
            let object = self.pipe.known.get(a.object).clone();
            let placed = a.target(&self.pipe.known);
            let path: Vec<Vec<f32>> = samples
                .iter()
                .map(|s| s.q[..self.setup.axes.len()].to_vec())
                .collect();
            let mut in_flight = InFlight {
                object: a.object,
                placed: placed.clone(),
                path,
                executed: None,
                closed_on: None,
            };
            self.save(Some(in_flight.clone()))?;
            let total = samples.len();
            let streamed_before = self.bus.status().streamed;
            self.bus.stream(samples.iter().copied());
            let plan_to_queue_ms = since_plan.elapsed().as_secs_f64() * 1e3;
            info!(
                action = self.pipe.actions + 1,
                object = a.object,
                seconds = format_args!("{:.1}", total as f32 * dt),
                "moving: the pick-and-place of object {}",
                a.object
            );
            emit(
                self.opts,
                Event::Streaming {
                    action: a,
                    object: Box::new(object.clone()),
                    samples: total,
                    grasp: planned.plan.grasp,
                    plan_to_queue_ms,
                },
            );
            let done = self.follow(total)?;
            self.log_bus_events();
            let st = self.bus.status();
            // Frame in (the one this plan was made on) → the motion's first target out.
            let frame_to_target_ms = st
                .motion_started
                .filter(|t| *t >= since_plan)
                .map_or(f64::NAN, |t| (t - frame_in).as_secs_f64() * 1e3);
            let acted = match done {
                Motion::Done => {
                    let closed = planned.plan.grasp.width - self.jaws.squeeze;
                    let held = st
                        .grasp_width
                        .is_some_and(|w| w > closed + 0.5 * self.jaws.squeeze);
                    // The width is read after the jaws' settle time at the grasp: where an
                    // object stopped them, its width across them.
                    let closed_on = st.grasp_width.filter(|_| held).map(|width| JawsClosed {
                        axis: planned.plan.grasp.pose.rotation * Vec3::y(),
                        width,
                    });
                    emit(
                        self.opts,
                        Event::Executed {
                            action: a,
                            held,
                            closed_on,
                        },
                    );
                    in_flight.executed = Some(held);
                    in_flight.closed_on = closed_on.as_ref().map(ClosedOn::of);
                    self.save(Some(in_flight))?;
                    Some(Acted {
                        object: a.object,
                        placed,
                        held,
                        closed_on,
                    })
                }
                Motion::Stopped => return self.stopped(),
                Motion::Halted(f) => {
                    let sent = (st.streamed - streamed_before) as usize;
                    if !self.recover(f, &samples[..sent.min(total)])? {
                        return self.stopped();
                    }
                    // The action did not finish: look again, with nothing known done.
                    None
                }
            };
            self.pipe.actions += u32::from(acted.is_some());
            let Some(frame) = self.next_frame()? else {
                return self.stopped();
            };
            let depth = self.pipe.prepare(frame, &home)?;
            let rep = self.pipe.update(depth, acted.as_ref())?;
            let bus = self.bus.status();
            let what = if acted.is_some() {
                format!("action {}: object {} moved by", self.pipe.actions, a.object)
            } else {
                format!(
                    "interrupted, looked again (action {} to do again): object {} was to move by",
                    self.pipe.actions + 1,
                    a.object
                )
            };
            info!(
                frame_to_target_ms = format_args!("{frame_to_target_ms:.1}"),
                "{what} ({:.3}, {:.3}) m; reward {:.1}; select {:.1} ms, motion {:.1} ms ({} tried); {} objects, {} occluded voxels; frames {} taken {} rejected; CAN {} unknown {} malformed {} ignored {} foreign, {} clamped",
                a.translation.x,
                a.translation.y,
                planned.reward,
                planned.select_ms,
                planned.plan_ms,
                planned.tried,
                self.pipe.known.len(),
                self.pipe.belief.occluded_count(),
                self.cam.counters.accepted,
                self.cam.counters.rejected,
                bus.counters.unknown,
                bus.counters.malformed,
                bus.counters.ignored,
                bus.foreign,
                bus.clamped,
            );
            emit(self.opts, Event::Updated(Box::new(rep)));
            emit(self.opts, Event::Counters(self.counters()));
        }
    }

    /// The largest step per sample of each axis on a lead-in onto a path: half its speed
    /// limit over one cycle.
    fn max_step(&self) -> Vec<f32> {
        let dt = self.bus.period.as_secs_f32();
        self.setup
            .axes
            .iter()
            .map(|a| 0.5 * a.limit.velocity * dt)
            .collect()
    }

    fn counters(&self) -> Counters {
        let b = self.bus.status();
        let c = self.cam.counters;
        Counters {
            frames_accepted: c.accepted,
            frames_rejected: c.rejected,
            publisher_restarts: c.restarts,
            can_unknown: b.counters.unknown,
            can_malformed: b.counters.malformed,
            can_ignored: b.counters.ignored,
            can_foreign: b.foreign,
            can_io_errors: b.io_errors,
            clamped: b.clamped,
            overruns: b.overruns,
            cycle_major_faults: b.major_faults,
            cycle_lock_misses: b.lock_misses,
            cycle_starved: b.starved,
            cycle_late_us: self.bus.lateness_us(),
        }
    }

    fn save(&self, in_flight: Option<InFlight>) -> Result<()> {
        let (frame, d) = self
            .pipe
            .last_depth()
            .ok_or_else(|| anyhow!("no frame to checkpoint"))?;
        let k = self.setup.camera.intrinsics;
        self.ckpt.save(
            self.pipe.actions,
            &self.pipe.belief,
            &self.pipe.known,
            in_flight,
            &SavedFrame {
                id: frame,
                depth: d.values(),
                width: k.width as u32,
                height: k.height as u32,
                depth_scale: d.scale(),
            },
        )
    }

    /// The gripper's opening now.
    fn jaw_now(&self) -> Result<f32> {
        self.bus
            .status()
            .actual
            .and_then(|a| a.last().copied())
            .ok_or_else(|| anyhow!("the gripper has not reported its position"))
    }

    /// Waits until every drive is enabled; returns the axes' positions, or `None` on a stop
    /// request.
    fn drives_ready(&mut self) -> Result<Option<Vec<f32>>> {
        let q = self.until_enabled(None)?;
        if q.is_some() {
            info!("drives enabled");
        }
        Ok(q)
    }

    /// Logs what the master did on its own since the last call.
    fn log_bus_events(&self) {
        for e in self.bus.take_events() {
            match e {
                MasterEvent::SetupRetry { .. } => warn!(event = %e, "drives"),
                _ => info!(event = %e, "drives"),
            }
        }
    }

    /// Waits until every drive is enabled. While they are halted, each new halt is logged,
    /// sent as an event (unless it is `reported`) and decided: resumed after the fault
    /// policy's wait, or left to the operator's `gpmp ctl resume` / `home` / `stop`. Never an
    /// error: the drives may be powered later; the wait is logged again every timeout.
    fn until_enabled(&mut self, reported: Option<Fault>) -> Result<Option<Vec<f32>>> {
        let mut t0 = Instant::now();
        // The halt decided on, and when the policy resumes it.
        let mut decided: Option<Fault> = None;
        let mut auto_at: Option<Instant> = None;
        let mut reported = reported;
        loop {
            if self.stopping() {
                return Ok(None);
            }
            self.log_bus_events();
            let st = self.bus.status();
            match (st.phase, &st.actual) {
                (Some(Phase::Ready), Some(a)) => return Ok(Some(a.clone())),
                (Some(Phase::Halted), _) => {
                    let f = st.halted_by.unwrap_or(Fault::Requested);
                    if decided != Some(f) {
                        decided = Some(f);
                        if reported != Some(f) {
                            warn!(fault = %f, "drives halted");
                            emit(self.opts, Event::Halted(f));
                        }
                        reported = None;
                        auto_at = match self.policy.decide(&f) {
                            Decision::Resume { after, attempt, of } => {
                                warn!(fault = %f, attempt, of, after_ms = after.as_millis() as u64, "the fault policy resumes this kind: resuming after the wait");
                                Some(Instant::now() + after)
                            }
                            Decision::AskOperator { why } => {
                                warn!(fault = %f, reason = %why, "drives halted until the operator decides: gpmp ctl resume, home or stop");
                                None
                            }
                        };
                    }
                    if auto_at.is_some_and(|t| Instant::now() >= t) {
                        auto_at = None;
                        match self.bus.resume(Duration::from_secs(1)) {
                            Ok(()) => {
                                info!(fault = %f, "resumed by the fault policy");
                                // A halt from here on is a new one, the same fault too.
                                decided = None;
                            }
                            Err(why) => {
                                warn!(fault = %f, reason = %why, "the fault policy's resume was refused");
                                // Decided again: another try if the kind has one left.
                                decided = None;
                                reported = Some(f);
                            }
                        }
                    }
                }
                _ => {}
            }
            if let Some(c) = self.serve_control(st.phase == Some(Phase::Halted)) {
                match c {
                    Control::Stop => return Ok(None),
                    Control::Resume | Control::Home => {
                        // Resumed: a halt from here on is a new one.
                        decided = None;
                        auto_at = None;
                    }
                    Control::Status => {}
                }
            }
            if t0.elapsed() > self.opts.timeout {
                warn!(
                    "the drives are not up after {:?} (phase {:?}, {}); still waiting",
                    t0.elapsed(),
                    st.phase,
                    st.halted_by
                        .map(|f| f.to_string())
                        .unwrap_or_else(|| "no fault".into())
                );
                t0 = Instant::now();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// What `gpmp ctl status` says.
    fn status_text(&self) -> String {
        let st = self.bus.status();
        let used: Vec<String> = self
            .policy
            .used()
            .into_iter()
            .map(|(k, n)| format!("{} {n}", fault_policy::name(k)))
            .collect();
        format!(
            "phase {}; {}; actions {}; objects {}; frames {} taken, {} rejected; automatic resumes: {}",
            st.phase.map_or("starting".into(), |p| format!("{p:?}")),
            st.halted_by
                .map_or("no fault".into(), |f| format!("halted by {f}")),
            self.pipe.actions,
            self.pipe.known.len(),
            self.cam.counters.accepted,
            self.cam.counters.rejected,
            if used.is_empty() {
                "none".into()
            } else {
                used.join(", ")
            },
        )
    }

    /// Answers the operator's requests waiting. `status` is answered at any time and `stop`
    /// sets the stop request; `resume` and `home` only while `halted`: the master is asked to
    /// resume and the answer waits for every drive enabled (or the halt that came instead).
    /// The last command acted on.
    fn serve_control(&mut self, halted: bool) -> Option<Control> {
        if !self.control.has_requests() {
            return None;
        }
        let status = self.status_text();
        let (bus, stop) = (&self.bus, &self.opts.stop);
        let mut acted = None;
        let mut home = false;
        self.control.poll(|c| {
            let reply = match c {
                Control::Status => Reply::done(status.clone()),
                Control::Stop => {
                    stop.store(true, Ordering::SeqCst);
                    Reply::done("stopping: drives halted, state checkpointed")
                }
                Control::Resume | Control::Home if !halted => Reply::refused(format!(
                    "nothing to {}: the drives are not halted ({status})",
                    c.name()
                )),
                Control::Resume | Control::Home => match bus.resume(Duration::from_secs(1)) {
                    Err(why) => Reply::refused(why),
                    Ok(()) => {
                        let (_, st) = bus.wait_for(RESUME_WAIT, |s| {
                            s.phase == Some(Phase::Ready) || s.phase == Some(Phase::Halted)
                        });
                        match st.phase {
                            Some(Phase::Ready) => {
                                home |= c == Control::Home;
                                Reply::done(if c == Control::Home {
                                    "drives enabled: back to home, then the run ends"
                                } else {
                                    "drives enabled: back to home along the path, the task goes on"
                                })
                            }
                            Some(Phase::Halted) => Reply::refused(format!(
                                "the resume did not hold: {}",
                                st.halted_by.map_or("halted".into(), |f| f.to_string())
                            )),
                            p => Reply::done(format!(
                                "resume accepted; the drives are not all enabled yet ({p:?})"
                            )),
                        }
                    }
                },
            };
            if reply.outcome == crate::io::control_ipc::Outcome::Done {
                acted = Some(c);
            }
            info!(command = %c.name(), outcome = ?reply.outcome, answer = %reply.text, "operator");
            reply
        });
        self.home_requested |= home;
        acted
    }

    /// The first accepted frame captured from now on, however long it takes (the camera may
    /// stall, vanish or restart; the drives hold meanwhile); every rejected one logged with its
    /// reason. `None` on a stop request.
    fn next_frame(&mut self) -> Result<Option<Frame>> {
        let after_ns = crate::io::frame_ipc::now_ns();
        let mut t0 = Instant::now();
        let mut rejects = Vec::new();
        loop {
            if self.stopping() {
                return Ok(None);
            }
            self.serve_control(false);
            let polled = self.cam.poll(&mut rejects);
            for r in rejects.drain(..) {
                warn!(reason = %r, "frame rejected");
            }
            match polled {
                Polled::Frame(f) if f.header().stamp_ns >= after_ns => {
                    self.last_wait = None;
                    self.frame_in = Instant::now();
                    return Ok(Some(f));
                }
                Polled::Frame(_) | Polled::Nothing => {}
                Polled::Waiting(why) => {
                    if self.last_wait.as_deref() != Some(why.as_str()) {
                        warn!(reason = %why, "waiting for the camera");
                        self.last_wait = Some(why);
                    }
                }
            }
            if t0.elapsed() > self.opts.timeout {
                warn!(
                    "no usable frame for {:?}; still waiting ({})",
                    t0.elapsed(),
                    self.last_wait
                        .as_deref()
                        .unwrap_or("frames arrive but none is usable")
                );
                t0 = Instant::now();
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Follows the queued motion of `total` samples to its end and the drives' settling.
    fn follow(&mut self, total: usize) -> Result<Motion> {
        let period = self.bus.period;
        let limit = self.opts.timeout + period * total as u32;
        let t0 = Instant::now();
        let mut rejects = Vec::new();
        loop {
            if self.stopping() {
                self.bus.halt();
                return Ok(Motion::Stopped);
            }
            // Frames taken while the arm moves are of no use; taking them keeps the link's
            // view of its publisher current and the queue short. Being old is no fault of
            // theirs then.
            let _ = self.cam.drain(&mut rejects);
            for r in rejects.drain(..) {
                warn!(reason = %r, "frame rejected");
            }
            self.serve_control(false);
            self.log_bus_events();
            let st = self.bus.status();
            if st.phase == Some(Phase::Halted) {
                let f = st.halted_by.unwrap_or(Fault::Requested);
                warn!(
                    fault = %f,
                    objects = self.pipe.known.len(),
                    occluded = self.pipe.belief.occluded_count(),
                    "drives halted mid-motion: task paused"
                );
                emit(self.opts, Event::Halted(f));
                return Ok(Motion::Halted(f));
            }
            if st.queued == 0 {
                // A few cycles for the last targets to be reached.
                std::thread::sleep(period * 10);
                return Ok(Motion::Done);
            }
            if t0.elapsed() > limit {
                bail!("the motion did not end within {limit:?}");
            }
            std::thread::sleep(period * 5);
        }
    }

    /// Streams `samples` back to home and waits for them to be done; `false` on a stop
    /// request or a halt.
    fn move_and_wait(&mut self, samples: Vec<Sample>) -> Result<bool> {
        let n = samples.len();
        emit(self.opts, Event::Returning { samples: n });
        self.bus.stream(samples);
        Ok(matches!(self.follow(n)?, Motion::Done))
    }

    /// After a halt mid-motion: waits for the halt's decision ([`Runner::until_enabled`]),
    /// then goes back to home along the `sent` part of the path. `false` on a stop request,
    /// or once home after the operator's `home`.
    fn recover(&mut self, fault: Fault, sent: &[Sample]) -> Result<bool> {
        // Let the drives come to rest in quick stop, and the frames of before the halt
        // drain, before asking them back.
        std::thread::sleep(RESUME_AFTER);
        let Some(q) = self.until_enabled(Some(fault))? else {
            return Ok(false);
        };
        info!(
            objects = self.pipe.known.len(),
            occluded = self.pipe.belief.occluded_count(),
            actions = self.pipe.actions,
            "fault cleared: back to home along the path, the belief kept"
        );
        if sent.is_empty() {
            return Ok(!self.home_requested);
        }
        let path: Vec<&[f32]> = sent.iter().map(|s| &s.q[..q.len()]).collect();
        let Some(back) = retrace_from(&path, &q, &self.max_step()) else {
            bail!(
                "after the fault the arm stands off the path it was on (more than {HOME_TOLERANCE} from every sample): bring it home first"
            );
        };
        Ok(self.move_and_wait(back)? && !self.home_requested)
    }
}

enum Motion {
    Done,
    Stopped,
    Halted(Fault),
}

/// The path back from where the arm stands (`q`) to the path's start: a straight lead-in from
/// `q` to the sample nearest it (each axis moving at most its `max_step` per sample), then the
/// samples before that one, reversed — if that sample is within [`HOME_TOLERANCE`] of `q` —
/// played from rest ([`ease_in`]).
pub fn retrace_from<P: AsRef<[f32]>>(
    path: &[P],
    q: &[f32],
    max_step: &[f32],
) -> Option<Vec<Sample>> {
    // A sample of another length, or not finite, is on no path of this arm.
    let dist = |p: &[f32]| {
        if p.len() != q.len() {
            return f32::INFINITY;
        }
        p.iter()
            .zip(q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, |m, d| {
                if d.is_finite() {
                    m.max(d)
                } else {
                    f32::INFINITY
                }
            })
    };
    let (i, d) = path
        .iter()
        .enumerate()
        .map(|(i, p)| (i, dist(p.as_ref())))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let nearest = path[i].as_ref();
    if d > HOME_TOLERANCE
        || max_step.len() < q.len()
        || !max_step.iter().all(|m| m.is_finite() && *m > 0.0)
    {
        return None;
    }
    let sample = |p: &[f32]| {
        let mut s = Sample {
            q: [0.0; MAX_DRIVES],
            mark: false,
        };
        let n = p.len().min(MAX_DRIVES);
        s.q[..n].copy_from_slice(&p[..n]);
        s
    };
    // From where the arm stopped (a quick stop brakes past the last target it followed) onto
    // the path, without a jump the clamp would have to cut.
    let steps = q
        .iter()
        .zip(nearest)
        .zip(max_step)
        .map(|((a, b), m)| ((b - a).abs() / m).ceil() as usize)
        .max()
        .unwrap_or(0);
    let lead = (0..steps).map(|k| {
        let f = k as f32 / steps as f32;
        let p: Vec<f32> = q
            .iter()
            .zip(nearest)
            .map(|(a, b)| a + (b - a) * f)
            .collect();
        sample(&p)
    });
    let back: Vec<Sample> = lead
        .chain(path[..=i].iter().rev().map(|p| sample(p.as_ref())))
        .collect();
    Some(ease_in(&back, RETRACE_RAMP))
}

/// Cycles over which the way back gathers speed.
const RETRACE_RAMP: usize = 125;

/// `samples` played from rest: the first `ramp` cycles advance along them at a speed growing
/// from 0 to theirs (the time warp s(τ) = τ²/2r, then s = τ − r/2), so a drive that stopped —
/// in quick stop, or at the end of the lead-in — is not asked to jump to the path's speed
/// there (the arm's drives bound their acceleration). The added acceleration is at most the
/// samples' speed over the ramp.
pub fn ease_in(samples: &[Sample], ramp: usize) -> Vec<Sample> {
    let n = samples.len();
    if n < 2 || ramp == 0 {
        return samples.to_vec();
    }
    let r = ramp as f32;
    let mut out = Vec::with_capacity(n + ramp / 2 + 1);
    for k in 0.. {
        let tau = k as f32;
        let s = if tau < r {
            tau * tau / (2.0 * r)
        } else {
            r / 2.0 + (tau - r)
        };
        if s >= (n - 1) as f32 {
            out.push(samples[n - 1]);
            break;
        }
        let (j, f) = (s.floor() as usize, s - s.floor());
        let mut q = samples[j];
        for (x, y) in q.q.iter_mut().zip(&samples[j + 1].q) {
            *x += (*y - *x) * f;
        }
        q.mark = false;
        out.push(q);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_way_back_leads_onto_the_path_without_a_jump_and_follows_it_home() {
        let path: Vec<Vec<f32>> = (0..100)
            .map(|k| vec![0.01 * k as f32, -0.005 * k as f32])
            .collect();
        // Braked 0.03 rad past sample 60 on both axes (the nearest sample).
        let q = [0.63, -0.27];
        let max = [0.001, 0.002];
        let back = retrace_from(&path, &q, &max).unwrap();
        let first = &back[0].q;
        assert!((first[0] - q[0]).abs() <= max[0] + 1e-6, "{first:?}");
        let mut prev = q.to_vec();
        for s in &back {
            let step: Vec<f32> = (0..2).map(|i| (s.q[i] - prev[i]).abs()).collect();
            // On the lead-in within the axes' steps; along the path its own spacing.
            assert!(
                (step[0] <= max[0] + 1e-6 && step[1] <= max[1] + 1e-6)
                    || (step[0] <= 0.0100 + 1e-6 && step[1] <= 0.0050 + 1e-6),
                "{step:?}"
            );
            prev = s.q[..2].to_vec();
        }
        let lead = back
            .iter()
            .position(|s| s.q[0] <= path[60][0] + 1e-6)
            .expect("onto the path");
        // 0.03 rad at 0.001 per sample: 29 between, more while it gathers speed.
        assert!(lead >= 29, "{lead}");
        // From rest: the first steps are a small fraction of the lead-in's.
        assert!(
            (back[0].q[0] - q[0]).abs() < 0.1 * max[0],
            "{:?}",
            back[0].q
        );
        let last = &back.last().unwrap().q;
        assert_eq!(&last[..2], &path[0][..]);
        // Off the path, or no speed to lead in with: no way back.
        assert!(retrace_from(&path, &[0.63, 0.2], &max).is_none());
        assert!(retrace_from(&path, &q, &[0.0, 0.001]).is_none());
        assert!(retrace_from(&path, &q, &[0.001]).is_none());
        assert!(retrace_from::<Vec<f32>>(&[], &q, &max).is_none());
        // A path of short or broken samples is no path to go back along.
        assert!(retrace_from(&[vec![q[0]]], &q, &max).is_none());
        assert!(retrace_from(&[vec![q[0], f32::NAN]], &q, &max).is_none());
    }

    #[test]
    fn easing_in_starts_from_rest_keeps_the_path_and_ends_where_it_did() {
        let samples: Vec<Sample> = (0..300)
            .map(|k| {
                let mut q = [0.0; MAX_DRIVES];
                q[0] = 0.01 * k as f32;
                q[1] = (0.02 * k as f32).sin();
                Sample { q, mark: k == 7 }
            })
            .collect();
        let eased = ease_in(&samples, 100);
        // Ends at the same place, 50 cycles later (the ramp's r/2).
        assert_eq!(eased.last().unwrap().q, samples[299].q);
        assert!((eased.len() as i64 - 350).abs() <= 1, "{}", eased.len());
        // Speed grows from 0 by at most 0.01/100 per cycle, never above the original's.
        let v: Vec<f32> = eased.windows(2).map(|w| w[1].q[0] - w[0].q[0]).collect();
        assert!(v[0] < 0.001, "{}", v[0]);
        assert!(v.windows(2).all(|w| w[1] - w[0] <= 0.01 / 100.0 + 1e-6));
        assert!(v.iter().all(|&x| x <= 0.01 + 1e-6));
        // On the path: axis 1 is axis 0's function.
        for s in &eased {
            assert!(
                (s.q[1] - (2.0 * s.q[0]).sin()).abs() < 1e-3,
                "{:?}",
                &s.q[..2]
            );
        }
        assert!(eased.iter().all(|s| !s.mark));
        assert_eq!(ease_in(&samples[..1], 100).len(), 1);
        assert_eq!(ease_in(&samples, 0).len(), 300);
    }
}
