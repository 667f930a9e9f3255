//! A HIL run's CAN traffic read back from a `candump -L` log and checked against CiA 402: every
//! drive started (NMT) and enabled before its first motion target, every target within the
//! axis's limits, every controlword a transition from the state the drive last reported (under
//! the quick-stop option the log shows written to it), the SYNC period and its jitter, each
//! halt (every drive sent quick stop) with its cause — an EMCY, a following error a drive
//! reported (statusword bit 13), or a drive gone silent — and how fast it followed, each end of
//! a run (every drive sent disable voltage), and each drive's report of the master's heartbeat
//! lost (EMCY 0x8130) and how long after the master's last.

use anyhow::{bail, Result};
use gpmp_core::canopen::cia402::{
    next_state, Command, QuickStopOption, State, STATUS_FOLLOWING_ERROR,
};
use gpmp_core::canopen::wire::{CanFrame, Message};
use serde::Serialize;

use crate::report::stats::percentile;

/// A frame of the log and when it was seen (s, the log's clock).
#[derive(Clone, Debug, PartialEq)]
pub struct Logged {
    /// Time (s).
    pub t: f64,
    /// The frame.
    pub frame: CanFrame,
}

/// A parsed log: the standard data frames, how many lines held anything else (extended ids,
/// remote or error frames, CAN FD), and how many frames the recorder's socket dropped.
#[derive(Clone, Debug, Default)]
pub struct BusLog {
    /// The frames, in order.
    pub frames: Vec<Logged>,
    /// Lines of other kinds.
    pub foreign: usize,
    /// Frames candump reported dropped (`candump -d`): the log misses them.
    pub dropped: u64,
}

/// Parses `candump -L` / `candump -l` lines: `(SECONDS.MICROS) IFACE ID#DATA`, and the
/// `DROPCOUNT: dropped N CAN frames …` lines of `candump -d`. A line of another shape is an
/// error naming it; blank lines are skipped.
pub fn parse(text: &str) -> Result<BusLog> {
    let mut log = BusLog::default();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let bad = || anyhow::anyhow!("candump log line {}: {line:?}", n + 1);
        if let Some(rest) = line.strip_prefix("DROPCOUNT: dropped ") {
            let k: u64 = rest
                .split_whitespace()
                .next()
                .and_then(|k| k.parse().ok())
                .ok_or_else(bad)?;
            log.dropped += k;
            continue;
        }
        let mut parts = line.split_whitespace();
        let (Some(stamp), Some(_iface), Some(body), None) =
            (parts.next(), parts.next(), parts.next(), parts.next())
        else {
            bail!(bad());
        };
        let t: f64 = stamp
            .strip_prefix('(')
            .and_then(|s| s.strip_suffix(')'))
            .and_then(|s| s.parse().ok())
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(bad)?;
        let (id, data) = body.split_once('#').ok_or_else(bad)?;
        // Extended ids have 8 digits, FD frames '##', remote frames 'R'.
        if id.len() != 3 || data.starts_with('#') || data.starts_with('R') {
            log.foreign += 1;
            continue;
        }
        let id = u16::from_str_radix(id, 16).map_err(|_| bad())?;
        if data.len() % 2 != 0 || data.len() > 16 {
            bail!(bad());
        }
        let bytes: Vec<u8> = (0..data.len() / 2)
            .map(|i| u8::from_str_radix(&data[2 * i..2 * i + 2], 16))
            .collect::<Result<_, _>>()
            .map_err(|_| bad())?;
        let frame = CanFrame::new(id, &bytes).map_err(|_| bad())?;
        log.frames.push(Logged { t, frame });
    }
    Ok(log)
}

/// An axis as the trace checks it.
#[derive(Clone, Copy, Debug)]
pub struct AxisCheck {
    /// Node id.
    pub node: u8,
    /// Lowest and highest target (counts).
    pub lo: i32,
    /// Highest target (counts).
    pub hi: i32,
}

/// The SYNC period as the bus saw it.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct SyncTiming {
    /// SYNC frames.
    pub count: usize,
    /// The configured period (ms).
    pub nominal_ms: f64,
    /// Median interval (ms).
    pub median_ms: f64,
    /// 99th percentile of |interval − nominal| (ms).
    pub jitter_p99_ms: f64,
    /// Largest |interval − nominal| (ms).
    pub jitter_max_ms: f64,
    /// Longest interval (ms).
    pub longest_ms: f64,
}

/// One drive's trace.
#[derive(Clone, Debug, Default, Serialize)]
pub struct DriveTrace {
    /// Node id.
    pub node: u8,
    /// First NMT start that reached it (s).
    pub started_at: Option<f64>,
    /// First statusword reporting operation enabled (s).
    pub enabled_at: Option<f64>,
    /// First motion target: a target away from where the drive last reported it stood (s).
    pub first_target_at: Option<f64>,
    /// Targets (RPDO1) sent to it.
    pub targets: usize,
    /// Targets outside its limits.
    pub out_of_limits: usize,
    /// Motion targets sent while it did not report operation enabled.
    pub moved_unenabled: usize,
    /// Controlwords that are no transition from the state it last reported.
    pub illegal_commands: usize,
    /// The first of them: (s, statusword's state, controlword).
    pub first_illegal: Option<(f64, String, u16)>,
}

/// A drive's report that it lost the master's heartbeat.
#[derive(Clone, Debug, Serialize)]
pub struct MasterLoss {
    /// The drive.
    pub node: u8,
    /// When its EMCY 0x8130 came (s).
    pub at: f64,
    /// Since the master's last heartbeat before it (ms; NaN when the log has none).
    pub after_ms: f64,
}

/// A halt: the first cycle in which every drive was sent quick stop.
#[derive(Clone, Debug, Serialize)]
pub struct Halt {
    /// When that cycle's first quick stop went out (s).
    pub at: f64,
    /// What came before it: "EMCY node N code 0xXXXX", "following error node N" (its reports
    /// set statusword bit 13), "node N silent", or "none seen" (a halt the adapter asked for
    /// itself: a stop request, its own checks).
    pub cause: String,
    /// Time from the cause to the halt (ms): from the EMCY, from the first report with the
    /// following-error bit, or from the silent node's last frame.
    pub after_ms: f64,
    /// SYNC frames between the cause and the halting cycle — after the EMCY or the report, or
    /// after the silent node's heartbeat timeout ran out (0: the very next cycle; 0 too when no
    /// cause was seen).
    pub cycles_after: usize,
}

/// What the log shows.
#[derive(Clone, Debug, Default, Serialize)]
pub struct BusReport {
    /// Standard frames.
    pub frames: usize,
    /// Other lines.
    pub foreign: usize,
    /// Frames the profile does not know (garbage).
    pub unknown: usize,
    /// Well-formed frames of nodes that are neither a drive of the run nor its master (another
    /// node's TPDO, heartbeat, EMCY, SDO answer; RPDOs to a node not the run's).
    pub other_nodes: usize,
    /// Frames the recorder dropped (the checks below cannot see them).
    pub dropped: u64,
    /// The SYNC timing.
    pub sync: SyncTiming,
    /// Per drive, in axis order.
    pub drives: Vec<DriveTrace>,
    /// EMCYs with an error code: (s, node, code).
    pub emcy: Vec<(f64, u8, u16)>,
    /// Halts (an end of a run not among them).
    pub halts: Vec<Halt>,
    /// Ends of a run: the first cycle that sent every drive disable voltage (s).
    pub ends: Vec<f64>,
    /// Drives' reports of the master's heartbeat lost.
    pub master_losses: Vec<MasterLoss>,
}

impl BusReport {
    /// What breaks CiA 402 or the limits: one line each (empty when none).
    pub fn violations(&self) -> Vec<String> {
        let mut v = Vec::new();
        if self.dropped > 0 {
            v.push(format!("the recorder dropped {} frames", self.dropped));
        }
        if self.sync.count == 0 {
            v.push("no SYNC on the bus: the master never ran, or nothing was recorded".into());
        }
        for d in &self.drives {
            let n = d.node;
            match (d.started_at, d.enabled_at, d.first_target_at) {
                // A joint the task never had to turn (a wrist kept level) is fine.
                (_, _, None) => {}
                (None, _, Some(_)) => v.push(format!("node {n}: targets but no NMT start")),
                (_, None, Some(_)) => v.push(format!("node {n}: targets but never enabled")),
                (Some(s), Some(e), Some(t)) => {
                    if !(s <= e && e <= t) {
                        v.push(format!(
                            "node {n}: started {s:.6}, enabled {e:.6}, first target {t:.6}"
                        ))
                    }
                }
            }
            if d.out_of_limits > 0 {
                v.push(format!(
                    "node {n}: {} targets out of limits",
                    d.out_of_limits
                ));
            }
            if d.moved_unenabled > 0 {
                v.push(format!(
                    "node {n}: {} motion targets while not enabled",
                    d.moved_unenabled
                ));
            }
            if let Some((t, state, cw)) = &d.first_illegal {
                v.push(format!(
                    "node {n}: {} controlwords no transition of CiA 402, the first 0x{cw:04X} in {state} at {t:.6}",
                    d.illegal_commands
                ));
            }
        }
        v
    }
}

/// A target this many counts from where the drive stood is a motion target.
const HOLD_COUNTS: i32 = 2;

/// Checks the trace of `axes` (node ids and limits, axis order), SYNC every `cycle_ms`, drives
/// lost after `heartbeat_timeout_ms` of silence, the master's heartbeat on `master_node`.
pub fn check(
    log: &BusLog,
    axes: &[AxisCheck],
    cycle_ms: f64,
    heartbeat_timeout_ms: f64,
    master_node: u8,
) -> BusReport {
    let mut r = BusReport {
        frames: log.frames.len(),
        foreign: log.foreign,
        dropped: log.dropped,
        drives: axes
            .iter()
            .map(|a| DriveTrace {
                node: a.node,
                ..DriveTrace::default()
            })
            .collect(),
        ..BusReport::default()
    };
    let slot = |node: u8| axes.iter().position(|a| a.node == node);
    // Per drive: last state and position it reported, last time it was heard.
    let mut state: Vec<Option<State>> = vec![None; axes.len()];
    let mut actual: Vec<Option<i32>> = vec![None; axes.len()];
    let mut heard: Vec<Option<f64>> = vec![None; axes.len()];
    let mut syncs: Vec<f64> = Vec::new();
    // The cycle being read: which drives it sent quick stop, when its first went out.
    let mut cycle_stops: Vec<bool> = vec![false; axes.len()];
    let mut cycle_first: Option<f64> = None;
    let mut halted = false;
    let mut last_emcy: Option<(f64, u8, u16)> = None;
    // Per drive: since when its reports have had the following-error bit set (none: its
    // last report had it clear).
    let mut following: Vec<Option<f64>> = vec![None; axes.len()];
    // Per drive: the quick-stop option written to it, the last controlword sent.
    let mut option = vec![QuickStopOption::DEFAULT; axes.len()];
    let mut last_cw: Vec<u16> = vec![0; axes.len()];
    let mut cycle_disables: Vec<bool> = vec![false; axes.len()];
    let mut ended = false;
    let mut last_master_beat: Option<f64> = None;
    for l in &log.frames {
        let Ok(m) = Message::parse(&l.frame) else {
            r.unknown += 1;
            continue;
        };
        match m {
            Message::Sync { .. } => {
                syncs.push(l.t);
                let all = !axes.is_empty() && cycle_stops.iter().all(|&s| s);
                if all && !halted {
                    let at = cycle_first.unwrap_or(l.t);
                    r.halts.push(halt_cause(
                        at,
                        &syncs,
                        last_emcy,
                        &following,
                        &heard,
                        axes,
                        heartbeat_timeout_ms,
                    ));
                }
                halted = all;
                let off = !axes.is_empty() && cycle_disables.iter().all(|&s| s);
                if off && !ended {
                    r.ends.push(l.t);
                    // The quick stop that began this end is no halt.
                    if r.halts
                        .last()
                        .is_some_and(|h| h.cause == "none seen" && l.t - h.at < 2.0)
                    {
                        r.halts.pop();
                    }
                }
                ended = off;
                cycle_stops.iter_mut().for_each(|s| *s = false);
                cycle_disables.iter_mut().for_each(|s| *s = false);
                cycle_first = None;
            }
            Message::Nmt { command, node } => {
                if command == gpmp_core::canopen::wire::NmtCommand::Start {
                    for (i, a) in axes.iter().enumerate() {
                        if node.is_none_or(|n| n.get() == a.node) {
                            r.drives[i].started_at.get_or_insert(l.t);
                        }
                    }
                }
            }
            Message::Actual {
                node,
                status,
                position,
            } => {
                let Some(i) = slot(node.get()) else {
                    r.other_nodes += 1;
                    continue;
                };
                state[i] = State::from_status(status);
                if status & STATUS_FOLLOWING_ERROR == 0 {
                    following[i] = None;
                } else {
                    following[i].get_or_insert(l.t);
                }
                actual[i] = Some(position);
                heard[i] = Some(l.t);
                if state[i] == Some(State::OperationEnabled) {
                    r.drives[i].enabled_at.get_or_insert(l.t);
                }
            }
            Message::Heartbeat { node, .. } if node.get() == master_node => {
                last_master_beat = Some(l.t);
            }
            Message::Heartbeat { node, .. }
            | Message::SdoReply { node, .. }
            | Message::SdoUploaded { node, .. } => match slot(node.get()) {
                Some(i) => heard[i] = Some(l.t),
                None => r.other_nodes += 1,
            },
            Message::Emcy { node, code, .. } => {
                match slot(node.get()) {
                    Some(i) => heard[i] = Some(l.t),
                    None => r.other_nodes += 1,
                }
                if code == 0x8130 {
                    r.master_losses.push(MasterLoss {
                        node: node.get(),
                        at: l.t,
                        after_ms: last_master_beat.map_or(f64::NAN, |b| (l.t - b) * 1e3),
                    });
                } else if code != 0 {
                    r.emcy.push((l.t, node.get(), code));
                    last_emcy = Some((l.t, node.get(), code));
                }
            }
            Message::Target {
                node,
                control,
                position,
            } => {
                let Some(i) = slot(node.get()) else {
                    r.other_nodes += 1;
                    continue;
                };
                let d = &mut r.drives[i];
                d.targets += 1;
                if let Some(s) = state[i] {
                    if next_state(s, last_cw[i], control, option[i]).is_err() {
                        d.illegal_commands += 1;
                        d.first_illegal
                            .get_or_insert((l.t, format!("{s:?}"), control));
                    }
                }
                last_cw[i] = control;
                if control == Command::DisableVoltage.controlword() {
                    cycle_disables[i] = true;
                }
                if position < axes[i].lo || position > axes[i].hi {
                    d.out_of_limits += 1;
                }
                let moves = actual[i].is_some_and(|a| (position - a).abs() > HOLD_COUNTS);
                if moves {
                    if state[i] == Some(State::OperationEnabled) {
                        d.first_target_at.get_or_insert(l.t);
                    } else if control != Command::QuickStop.controlword() {
                        d.moved_unenabled += 1;
                    }
                }
                if control == Command::QuickStop.controlword() {
                    cycle_stops[i] = true;
                    cycle_first.get_or_insert(l.t);
                }
            }
            Message::SdoWrite {
                node,
                index: 0x605A,
                sub: 0,
                value,
                ..
            } => {
                if let (Some(i), Some(o)) =
                    (slot(node.get()), QuickStopOption::new(value as u16 as i16))
                {
                    option[i] = o;
                }
            }
            Message::SdoWrite { .. } | Message::SdoRead { .. } => {}
        }
    }
    let mut dt: Vec<f64> = syncs.windows(2).map(|w| (w[1] - w[0]) * 1e3).collect();
    let mut dev: Vec<f64> = dt.iter().map(|d| (d - cycle_ms).abs()).collect();
    dt.sort_by(f64::total_cmp);
    dev.sort_by(f64::total_cmp);
    // An empty log reads 0, not NaN (it is reported as a violation).
    let at = |v: &[f64], p: f64| if v.is_empty() { 0.0 } else { percentile(v, p) };
    r.sync = SyncTiming {
        count: syncs.len(),
        nominal_ms: cycle_ms,
        longest_ms: dt.last().copied().unwrap_or(0.0),
        jitter_max_ms: dev.last().copied().unwrap_or(0.0),
        median_ms: at(&dt, 0.5),
        jitter_p99_ms: at(&dev, 0.99),
    };
    r
}

fn halt_cause(
    at: f64,
    syncs: &[f64],
    last_emcy: Option<(f64, u8, u16)>,
    following: &[Option<f64>],
    heard: &[Option<f64>],
    axes: &[AxisCheck],
    timeout_ms: f64,
) -> Halt {
    // SYNCs after `t` before the halting cycle's first quick stop.
    let cycles_after = |t: f64| syncs.iter().filter(|&&s| s > t && s < at).count();
    if let Some((t, node, code)) = last_emcy.filter(|e| at - e.0 < 1.0) {
        return Halt {
            at,
            cause: format!("EMCY node {node} code {code:#06x}"),
            after_ms: (at - t) * 1e3,
            cycles_after: cycles_after(t),
        };
    }
    // The drive that reported a following error first, within the second before the halt.
    let first_following = following
        .iter()
        .enumerate()
        .filter_map(|(i, f)| f.map(|t| (i, t)))
        .filter(|&(_, t)| t <= at && at - t < 1.0)
        .min_by(|a, b| a.1.total_cmp(&b.1));
    if let Some((i, t)) = first_following {
        return Halt {
            at,
            cause: format!("following error node {}", axes[i].node),
            after_ms: (at - t) * 1e3,
            cycles_after: cycles_after(t),
        };
    }
    let silent = heard
        .iter()
        .enumerate()
        .filter_map(|(i, h)| h.map(|h| (i, h)))
        .filter(|&(_, h)| (at - h) * 1e3 > timeout_ms)
        .min_by(|a, b| a.1.total_cmp(&b.1));
    match silent {
        Some((i, h)) => Halt {
            at,
            cause: format!("node {} silent", axes[i].node),
            after_ms: (at - h) * 1e3,
            cycles_after: cycles_after(h + timeout_ms * 1e-3),
        },
        None => Halt {
            at,
            cause: "none seen".into(),
            after_ms: 0.0,
            cycles_after: 0,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gpmp_core::canopen::wire::{NmtCommand, NodeId};

    fn line(t: f64, m: &Message) -> String {
        let f = m.emit();
        let data: String = f.data().iter().map(|b| format!("{b:02X}")).collect();
        format!("({t:.6}) vcan0 {:03X}#{data}\n", f.id())
    }

    fn node(n: u8) -> NodeId {
        NodeId::new(n).unwrap()
    }

    /// The trace checked for node 1 with targets allowed in 0..=`hi`.
    fn check_node_1(log: &BusLog, hi: i32) -> BusReport {
        check(log, &[AxisCheck { node: 1, lo: 0, hi }], 4.0, 100.0, 127)
    }

    /// Node 1's report: `status` and position `p`.
    fn report(status: u16, p: i32) -> Message {
        Message::Actual {
            node: node(1),
            status,
            position: p,
        }
    }

    /// The master's target to node 1: command `c`, position `p`.
    fn target(c: Command, p: i32) -> Message {
        Message::Target {
            node: node(1),
            control: c.controlword(),
            position: p,
        }
    }

    /// The log's first line: NMT start of every node.
    fn started() -> String {
        line(
            0.0,
            &Message::Nmt {
                command: NmtCommand::Start,
                node: None,
            },
        )
    }

    /// A trace of one drive as the master writes it (each cycle: RPDOs, then SYNC): started,
    /// reporting `first` (operation enabled, or not), moved, halted by an EMCY in the next
    /// cycle.
    fn trace(enable_first: bool) -> String {
        let sync = Message::Sync { counter: None };
        let first = if enable_first {
            State::OperationEnabled
        } else {
            State::SwitchedOn
        };
        let mut s = started();
        s += &line(0.001, &report(first.status(), 100));
        s += &line(0.004, &sync);
        let mut t = 0.004;
        for k in 0..5 {
            t += 0.004;
            s += &line(t - 1e-4, &target(Command::EnableOperation, 150 + 50 * k));
            s += &line(t, &sync);
        }
        s += &line(
            t + 0.002,
            &Message::Emcy {
                node: node(1),
                code: 0x8611,
                register: 0,
                vendor: [0; 5],
            },
        );
        t += 0.004;
        s += &line(t - 1e-4, &target(Command::QuickStop, 300));
        s += &line(t, &sync);
        s += "(1.000000) vcan0 12345678#00\n";
        s += "DROPCOUNT: dropped 0 CAN frames on 'vcan0' socket (total drops 0)\n";
        s
    }

    #[test]
    fn a_halt_after_a_following_error_report_is_put_down_to_it() {
        // Enabled and moving; then the drive's report sets bit 13 and the next cycle sends
        // quick stop.
        let sync = Message::Sync { counter: None };
        let enabled = State::OperationEnabled.status();
        let mut s = started();
        s += &line(0.001, &report(enabled, 100));
        let mut t = 0.004;
        s += &line(t, &sync);
        for k in 0..5 {
            t += 0.004;
            s += &line(t - 1e-4, &target(Command::EnableOperation, 150 + 50 * k));
            s += &line(t, &sync);
            // A report with the bit, then one without: not yet the halt's cause.
            let status = if k == 1 || k == 4 {
                enabled | STATUS_FOLLOWING_ERROR
            } else {
                enabled
            };
            s += &line(t + 0.001, &report(status, 100));
        }
        t += 0.004;
        s += &line(t - 1e-4, &target(Command::QuickStop, 300));
        s += &line(t, &sync);
        let r = check_node_1(&parse(&s).unwrap(), 1000);
        assert_eq!(r.halts.len(), 1, "{:?}", r.halts);
        let h = &r.halts[0];
        assert_eq!(h.cause, "following error node 1");
        // Reported at the fifth cycle's report, 2.9 ms before the quick stop, no SYNC between.
        assert!((h.after_ms - 2.9).abs() < 1e-6, "{h:?}");
        assert_eq!(h.cycles_after, 0);
    }

    #[test]
    fn a_good_trace_passes_and_its_halt_is_found() {
        let log = parse(&trace(true)).unwrap();
        assert_eq!(log.foreign, 1);
        let r = check_node_1(&log, 1000);
        assert!(r.violations().is_empty(), "{:?}", r.violations());
        assert_eq!(r.sync.count, 7);
        assert!((r.sync.median_ms - 4.0).abs() < 1e-6 && r.sync.jitter_max_ms < 1e-6);
        assert_eq!(r.halts.len(), 1, "{:?}", r.halts);
        assert_eq!(r.halts[0].cause, "EMCY node 1 code 0x8611");
        assert_eq!(r.halts[0].cycles_after, 0);
        assert_eq!(r.emcy.len(), 1);
    }

    #[test]
    fn targets_before_enabling_or_out_of_limits_are_violations() {
        let log = parse(&trace(false)).unwrap();
        let r = check_node_1(&log, 1000);
        assert!(
            r.violations()
                .iter()
                .any(|v| v.contains("while not enabled")),
            "{:?}",
            r.violations()
        );
        let log = parse(&trace(true)).unwrap();
        let r = check_node_1(&log, 250);
        assert!(r.violations().iter().any(|v| v.contains("out of limits")));
        // A drive that never moved is no violation; one moved without an NMT start is.
        let r = check(
            &log,
            &[
                AxisCheck {
                    node: 1,
                    lo: 0,
                    hi: 1000,
                },
                AxisCheck {
                    node: 2,
                    lo: 0,
                    hi: 1,
                },
            ],
            4.0,
            100.0,
            127,
        );
        assert!(r.violations().is_empty(), "{:?}", r.violations());
        let unstarted: String = trace(true)
            .lines()
            .skip(1)
            .map(|l| format!("{l}\n"))
            .collect();
        let r = check(
            &parse(&unstarted).unwrap(),
            &[AxisCheck {
                node: 1,
                lo: 0,
                hi: 1000,
            }],
            4.0,
            100.0,
            127,
        );
        assert!(
            r.violations().iter().any(|v| v.contains("no NMT start")),
            "{:?}",
            r.violations()
        );
    }

    /// Node 1 falls silent after 0.1 s; the master sends quick stop `late` cycles after its
    /// 100 ms heartbeat timeout ran out.
    fn silence(late: usize) -> String {
        let sync = Message::Sync { counter: None };
        let mut s = started();
        let hb = Message::Heartbeat {
            node: node(1),
            state: gpmp_core::canopen::wire::NmtState::Operational,
        };
        s += &line(0.1, &hb);
        // Cycles at 4 ms; the timeout runs out at 0.2 s, in the cycle that ends at 0.204 s.
        let halt_cycle = 51 + late;
        for k in 1..=halt_cycle + 1 {
            let t = 0.004 * k as f64;
            if k == halt_cycle {
                let qs = Message::Target {
                    node: node(1),
                    control: Command::QuickStop.controlword(),
                    position: 0,
                };
                s += &line(t - 1e-4, &qs);
            }
            s += &line(t, &sync);
        }
        s
    }

    #[test]
    fn a_silent_node_is_the_cause_and_the_cycles_after_its_timeout_are_counted() {
        for late in [0, 2] {
            let r = check_node_1(&parse(&silence(late)).unwrap(), 1000);
            assert_eq!(r.halts.len(), 1, "{:?}", r.halts);
            let h = &r.halts[0];
            assert_eq!(h.cause, "node 1 silent");
            assert_eq!(h.cycles_after, late, "{h:?}");
            let after = 1e3 * (0.004 * (51 + late) as f64 - 1e-4 - 0.1);
            assert!((h.after_ms - after).abs() < 1e-6, "{h:?}");
        }
    }

    /// An end of a run (quick stop, then disable voltage to every drive) is no halt; a
    /// command no transition of CiA 402 is a violation; a drive's EMCY 0x8130 is timed from
    /// the master's last heartbeat.
    #[test]
    fn ends_illegal_commands_and_master_losses_are_read_from_the_trace() {
        let cw = |c: Command| Message::Target {
            node: node(1),
            control: c.controlword(),
            position: 100,
        };
        let st = |state: State| Message::Actual {
            node: node(1),
            status: state.status(),
            position: 100,
        };
        let sync = Message::Sync { counter: None };
        let beat = Message::Heartbeat {
            node: node(127),
            state: gpmp_core::canopen::wire::NmtState::Operational,
        };
        let mut s = started();
        let mut t = 0.0;
        let mut cycle = |s: &mut String, c: Command, after: State| {
            t += 0.004;
            *s += &line(t - 2e-4, &beat);
            *s += &line(t - 1e-4, &cw(c));
            *s += &line(t, &sync);
            *s += &line(t + 1e-4, &st(after));
            t
        };
        s += &line(0.001, &st(State::OperationEnabled));
        cycle(&mut s, Command::EnableOperation, State::OperationEnabled);
        cycle(&mut s, Command::QuickStop, State::SwitchOnDisabled);
        let end = cycle(&mut s, Command::DisableVoltage, State::SwitchOnDisabled);
        s += &line(
            end + 0.1,
            &Message::Emcy {
                node: node(1),
                code: 0x8130,
                register: 0x10,
                vendor: [0; 5],
            },
        );
        let r = check_node_1(&parse(&s).unwrap(), 1000);
        assert!(r.halts.is_empty(), "{:?}", r.halts);
        assert_eq!(r.ends.len(), 1);
        assert!(r.violations().is_empty(), "{:?}", r.violations());
        assert_eq!(r.master_losses.len(), 1);
        let after = r.master_losses[0].after_ms;
        assert!((after - 100.2).abs() < 1e-6, "{after}");
        // Enable operation to a drive in switch on disabled: no transition.
        let mut t = end;
        t += 0.004;
        let bad = s.clone() + &line(t - 1e-4, &cw(Command::EnableOperation)) + &line(t, &sync);
        let r = check_node_1(&parse(&bad).unwrap(), 1000);
        assert_eq!(r.drives[0].illegal_commands, 1);
        assert!(
            r.violations()
                .iter()
                .any(|v| v.contains("SwitchOnDisabled")),
            "{:?}",
            r.violations()
        );
    }

    #[test]
    fn bad_lines_are_errors_naming_them() {
        let dropped = "DROPCOUNT: dropped 3 CAN frames on 'vcan0' socket (total drops 3)";
        let log = parse(dropped).unwrap();
        assert_eq!(log.dropped, 3);
        let r = check(&log, &[], 4.0, 100.0, 127);
        assert!(r.violations()[0].contains("dropped 3"));
        // An empty log is no clean bus.
        let r = check(&parse("").unwrap(), &[], 4.0, 100.0, 127);
        assert!(
            r.violations().iter().any(|v| v.contains("no SYNC")),
            "{:?}",
            r.violations()
        );
        for bad in [
            "garbage",
            "(x) vcan0 123#00",
            "(1.0) vcan0 123#0",
            "(1.0) vcan0 12G#00",
            "(1.0) vcan0 123#001122334455667788",
        ] {
            let e = parse(bad).unwrap_err().to_string();
            assert!(e.contains("line 1"), "{bad}: {e}");
        }
    }
}
