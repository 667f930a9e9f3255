//! `gpmp-hil drives`: the arm's joints and the gripper as simulated CiA 402 drives on a CAN
//! interface, and the world that answers them — the jaws stop on a true object, a held object
//! moves with the tool — published for the camera process. Faults are injected on a schedule
//! counted from the arm's first move (so that `emcy:2@1.5` lands mid-trajectory of the first
//! pick-and-place however long the adapter took to look and plan).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use gpmp_adapter::formats::config::Setup;
use gpmp_adapter::io::can_port::{CanPort, SocketCanPort};
use gpmp_core::canopen::cia402::State;
use gpmp_core::canopen::wire::CanFrame;
use serde::{Deserialize, Serialize};

use crate::rig::drive::{specs_for, Rack};
use crate::rig::world_link::WorldPublisher;
use crate::world::physics::Physics;
use crate::world::scene::Scene;

/// A fault to inject, `at` seconds after the arm first moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DriveFault {
    /// Drive `drive` (axis index) sends nothing for `secs`.
    Silent {
        /// Axis index.
        drive: usize,
        /// Start (s).
        at: f32,
        /// Duration (s).
        secs: f32,
    },
    /// Drive `drive` raises EMCY `code` and goes to fault.
    Emcy {
        /// Axis index.
        drive: usize,
        /// Start (s).
        at: f32,
        /// Code.
        code: u16,
    },
    /// Drive `drive` loses power for `secs`, then boots again (a power cycle).
    PowerCycle {
        /// Axis index.
        drive: usize,
        /// Start (s).
        at: f32,
        /// Time without power (s).
        secs: f32,
    },
    /// Drive `drive`'s joint is blocked for `secs`: it no longer follows its targets (the drive
    /// stays enabled and reports where it stands), so its following error grows past the
    /// window 0x6065 for longer than 0x6066 and it reports that (statusword bit 13).
    Stuck {
        /// Axis index.
        drive: usize,
        /// Start (s).
        at: f32,
        /// Duration (s).
        secs: f32,
    },
    /// A burst of `frames` frames no drive of the profile sends (ids of no node, and the
    /// drives' own TPDO ids with a length their mapping does not have), back to back at the
    /// bus's bitrate.
    Garbage {
        /// Start (s).
        at: f32,
        /// How many.
        frames: usize,
    },
}

impl DriveFault {
    /// Parses `silent:D@T+S`, `power:D@T+S`, `stuck:D@T+S`, `emcy:D@T[:CODE]`, `garbage@T[:N]`.
    pub fn parse(s: &str) -> Result<Self> {
        let bad = || {
            anyhow!(
                "--fault {s:?}: expected silent:D@T+S, power:D@T+S, stuck:D@T+S, emcy:D@T[:CODE] or garbage@T[:N]"
            )
        };
        let num = |t: &str| t.parse::<f32>().ok().filter(|x| x.is_finite() && *x >= 0.0);
        for prefix in ["silent:", "power:", "stuck:"] {
            let Some(rest) = s.strip_prefix(prefix) else {
                continue;
            };
            let (d, rest) = rest.split_once('@').ok_or_else(bad)?;
            let (at, secs) = rest.split_once('+').ok_or_else(bad)?;
            let (drive, at, secs) = (
                d.parse().map_err(|_| bad())?,
                num(at).ok_or_else(bad)?,
                num(secs).ok_or_else(bad)?,
            );
            return Ok(match prefix {
                "power:" => DriveFault::PowerCycle { drive, at, secs },
                "stuck:" => DriveFault::Stuck { drive, at, secs },
                _ => DriveFault::Silent { drive, at, secs },
            });
        }
        if let Some(rest) = s.strip_prefix("emcy:") {
            let (d, rest) = rest.split_once('@').ok_or_else(bad)?;
            let (at, code) = rest.split_once(':').unwrap_or((rest, "0x8612"));
            let code = u16::from_str_radix(code.trim_start_matches("0x"), 16).map_err(|_| bad())?;
            return Ok(DriveFault::Emcy {
                drive: d.parse().map_err(|_| bad())?,
                at: num(at).ok_or_else(bad)?,
                code,
            });
        }
        if let Some(rest) = s.strip_prefix("garbage@") {
            let (at, n) = rest.split_once(':').unwrap_or((rest, "500"));
            return Ok(DriveFault::Garbage {
                at: num(at).ok_or_else(bad)?,
                frames: n.parse().map_err(|_| bad())?,
            });
        }
        Err(bad())
    }

    fn at(&self) -> f32 {
        match *self {
            DriveFault::Silent { at, .. }
            | DriveFault::PowerCycle { at, .. }
            | DriveFault::Stuck { at, .. }
            | DriveFault::Emcy { at, .. } => at,
            DriveFault::Garbage { at, .. } => at,
        }
    }
}

/// A joint this far from where it started (rad) has moved.
const FIRST_MOVE: f32 = 0.005;

/// What the drives process leaves behind when it stops.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WorldReport {
    /// The true objects at the end.
    pub objects: gpmp_core::geometry::object::ObjectSet,
    /// Grasps that took an object.
    pub grasps: usize,
    /// World steps in which the arm or its load met a true object.
    pub collisions: usize,
    /// The first such contact.
    pub first_collision: Option<String>,
    /// The contacts, run by run.
    pub contacts: Vec<crate::world::physics::Contact>,
    /// Garbage frames sent by injection.
    pub garbage_sent: usize,
    /// The drives' frames the interface refused to send.
    #[serde(default)]
    pub drive_send_errors: u64,
}

/// Options of `gpmp-hil drives`.
pub struct DrivesOptions {
    /// The adapter's config (axes, nodes, the arm).
    pub config: PathBuf,
    /// The world.
    pub scene: Scene,
    /// CAN interface.
    pub can: String,
    /// The world service.
    pub world_service: String,
    /// Where to write the [`WorldReport`] on exit.
    pub report: Option<PathBuf>,
    /// Faults to inject.
    pub faults: Vec<DriveFault>,
}

/// Sends `frames` garbage frames on `port` no faster than a bus of `bitrate` bit/s carries
/// them (vcan has no bitrate: unpaced, a burst floods every receiver's socket at once, which no
/// real bus can); the number sent.
fn garbage_burst(mut port: Box<dyn CanPort>, frames: usize, bitrate: u32) -> usize {
    let t0 = Instant::now();
    let (mut bits, mut sent) = (0u64, 0);
    for k in 0..frames {
        let f = match k % 3 {
            0 => CanFrame::new(0x3A5, &[k as u8; 3]),
            1 => CanFrame::new(0x181 + (k % 7) as u16, &[0xFF; 2]),
            _ => CanFrame::new(0x19F, &[0x37, 0, 1, 2, 3, 4]),
        };
        let Ok(f) = f else { continue };
        // The frame goes out once the bus has carried the ones before it.
        let due = t0 + Duration::from_secs_f64(bits as f64 / bitrate.max(1) as f64);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        if port.send(&f).is_ok() {
            sent += 1;
        }
        bits += f.wire_bits() as u64;
    }
    sent
}

/// Runs the drives and the world until SIGINT/SIGTERM.
pub fn run(o: &DrivesOptions) -> Result<()> {
    let setup = Setup::read(&o.config)?;
    let dof = setup.arm.chain.dof();
    if setup.axes.len() != dof + 1 {
        bail!(
            "the config has {} axes for a {dof}-joint arm and a gripper",
            setup.axes.len()
        );
    }
    let mut start: Vec<f32> = setup.arm.home[..dof].to_vec();
    start.push(setup.file.robot.max_opening);
    let port = SocketCanPort::open(&o.can)?;
    let bitrate = setup.file.can.bitrate;
    let mut bursts: Vec<std::thread::JoinHandle<usize>> = Vec::new();
    let cycle = setup.master.cycle_us as f32 * 1e-6;
    let rack = Rack::start_with_priority(Box::new(port), &specs_for(&setup, &start), cycle, 70);
    let mut physics = Physics::new(
        o.scene.object_set(),
        setup.arm.chain.clone(),
        setup.arm.shape,
    );
    let world = WorldPublisher::new(&o.world_service).map_err(|e| anyhow!(e))?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    let gripper = dof;
    let cpm = setup.axes[gripper].counts_per_unit;
    let (mut enabled, mut moved_at): (bool, Option<Instant>) = (false, None);
    let mut pending: Vec<DriveFault> = o.faults.clone();
    // Until when each drive is silent, and whether it boots again then (a power cycle).
    let mut silent_until: Vec<Option<(Instant, bool)>> = vec![None; setup.axes.len()];
    // Until when each drive's joint is blocked.
    let mut stuck_until: Vec<Option<Instant>> = vec![None; setup.axes.len()];
    let mut garbage_sent = 0;
    let mut last_pub = Instant::now() - Duration::from_secs(1);
    let mut q = vec![0.0f32; setup.axes.len()];
    eprintln!(
        "gpmp-hil drives: {} drives on {}, world on '{}'",
        setup.axes.len(),
        o.can,
        o.world_service
    );
    while !stop.load(Ordering::SeqCst) {
        let mut all_enabled = true;
        for (i, a) in setup.axes.iter().enumerate() {
            if let Some((state, _, pos)) = rack.drive(i) {
                q[i] = pos / a.counts_per_unit;
                all_enabled &= state == State::OperationEnabled;
            }
        }
        if all_enabled && !enabled {
            enabled = true;
            eprintln!("gpmp-hil drives: every drive enabled");
        }
        let moved = (0..dof).any(|i| (q[i] - start[i]).abs() > FIRST_MOVE);
        if enabled && moved && moved_at.is_none() {
            moved_at = Some(Instant::now());
            eprintln!("gpmp-hil drives: the arm moves; faults counted from now");
        }
        let stop_at = physics.step(&q[..dof], q[gripper]);
        rack.inject(gripper, |i| {
            i.stop_below = stop_at.map(|w| (w * cpm).round() as i32)
        });
        if let Some(t0) = moved_at {
            let t = t0.elapsed().as_secs_f32();
            let (due, later): (Vec<_>, Vec<_>) = pending.iter().partition(|f| f.at() <= t);
            pending = later;
            for f in due {
                eprintln!("gpmp-hil drives: injecting {f:?}");
                match f {
                    DriveFault::Silent { drive, secs, .. }
                    | DriveFault::PowerCycle { drive, secs, .. } => {
                        let reboot = matches!(f, DriveFault::PowerCycle { .. });
                        rack.inject(drive, |i| i.silent = true);
                        if let Some(s) = silent_until.get_mut(drive) {
                            *s = Some((Instant::now() + Duration::from_secs_f32(secs), reboot));
                        }
                    }
                    DriveFault::Stuck { drive, secs, .. } => {
                        rack.inject(drive, |i| i.stuck = true);
                        if let Some(s) = stuck_until.get_mut(drive) {
                            *s = Some(Instant::now() + Duration::from_secs_f32(secs));
                        }
                    }
                    DriveFault::Emcy { drive, code, .. } => {
                        rack.inject(drive, |i| i.emcy = Some(code))
                    }
                    DriveFault::Garbage { frames, .. } => {
                        let port = SocketCanPort::open_send_only(&o.can)?;
                        bursts.push(std::thread::spawn(move || {
                            garbage_burst(Box::new(port), frames, bitrate)
                        }));
                    }
                }
            }
        }
        for (d, until) in stuck_until.iter_mut().enumerate() {
            if until.is_some_and(|u| Instant::now() >= u) {
                rack.inject(d, |i| i.stuck = false);
                *until = None;
                eprintln!("gpmp-hil drives: drive {d} free again");
            }
        }
        for (d, until) in silent_until.iter_mut().enumerate() {
            if let Some((u, reboot)) = *until {
                if Instant::now() >= u {
                    rack.inject(d, |i| {
                        i.silent = false;
                        i.reboot = reboot;
                    });
                    *until = None;
                    if reboot {
                        eprintln!("gpmp-hil drives: drive {d} powered again (boot-up)");
                    } else {
                        eprintln!("gpmp-hil drives: drive {d} talks again");
                    }
                }
            }
        }
        if last_pub.elapsed() >= Duration::from_millis(20) {
            world.publish(&physics.truth).map_err(|e| anyhow!(e))?;
            last_pub = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    for b in bursts {
        garbage_sent += b.join().unwrap_or(0);
    }
    let report = WorldReport {
        objects: physics.truth.clone(),
        grasps: physics.grasps,
        collisions: physics.collisions,
        first_collision: physics.first_collision.clone(),
        contacts: physics.contacts.clone(),
        garbage_sent,
        drive_send_errors: rack.send_errors.load(Ordering::Relaxed),
    };
    if let Some(p) = &o.report {
        std::fs::write(p, serde_json::to_vec_pretty(&report)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    eprintln!(
        "gpmp-hil drives: stopped; {} grasps, {} colliding steps, {} drive frames not sent",
        report.grasps, report.collisions, report.drive_send_errors
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fault_kind_parses_and_a_malformed_one_is_refused_by_name() {
        assert_eq!(
            DriveFault::parse("stuck:0@2+1.5").unwrap(),
            DriveFault::Stuck {
                drive: 0,
                at: 2.0,
                secs: 1.5
            }
        );
        assert_eq!(
            DriveFault::parse("silent:4@2+12").unwrap(),
            DriveFault::Silent {
                drive: 4,
                at: 2.0,
                secs: 12.0
            }
        );
        assert_eq!(
            DriveFault::parse("power:1@3+2").unwrap(),
            DriveFault::PowerCycle {
                drive: 1,
                at: 3.0,
                secs: 2.0
            }
        );
        assert_eq!(
            DriveFault::parse("emcy:2@2").unwrap(),
            DriveFault::Emcy {
                drive: 2,
                at: 2.0,
                code: 0x8612
            }
        );
        assert_eq!(
            DriveFault::parse("garbage@2:500").unwrap(),
            DriveFault::Garbage {
                at: 2.0,
                frames: 500
            }
        );
        for bad in [
            "stuck:0@2",
            "stuck:x@2+1",
            "stuck:0@-1+1",
            "stuck:0@2+nan",
            "jam:0@1+1",
            "",
        ] {
            let e = DriveFault::parse(bad).unwrap_err().to_string();
            assert!(e.contains("stuck:D@T+S"), "{bad:?}: {e}");
        }
    }
}
