//! The CANopen master fed arbitrary frame sequences between its cycles, resumes, halts and the
//! end of a run: no panic; every frame counted exactly once (accepted, unknown, malformed or
//! ignored); no target outside a drive's position limits, whatever the drives report.
#![no_main]
use libfuzzer_sys::fuzz_target;

use gpmp_core::canopen::master::{DriveConfig, Master, MasterConfig, Outbox};
use gpmp_core::canopen::wire::{CanFrame, Message, NodeId};

const DRIVES: usize = 7;

#[derive(arbitrary::Arbitrary, Debug)]
enum Op {
    /// Any frame.
    Raw {
        id: u16,
        data: Vec<u8>,
    },
    /// A frame on one of a drive's COB-IDs (EMCY, TPDO, SDO answer, heartbeat), so that the
    /// sequences reach the states a real bus leads to.
    OfDrive {
        function: u8,
        drive: u8,
        data: [u8; 8],
        len: u8,
    },
    /// A cycle `dt_us` after the last event, with or without targets.
    Cycle {
        dt_us: u32,
        targets: Option<[i32; DRIVES]>,
        wrong_count: bool,
    },
    Resume {
        dt_us: u32,
    },
    Halt,
    ShutDown,
}

fn limits(i: usize) -> [i32; 2] {
    [-200_000 - 1000 * i as i32, 150_000 + 1000 * i as i32]
}

fuzz_target!(|ops: Vec<Op>| {
    let drives: Vec<DriveConfig> = (0..DRIVES)
        .map(|i| DriveConfig {
            node: NodeId::new(i as u8 + 1).unwrap(),
            following_error: 4_000,
            grip_lead: if i == DRIVES - 1 { 1_600 } else { 0 },
            following_error_time_ms: 20,
            position_limits: limits(i),
            quick_stop_deceleration: 1_000_000,
        })
        .collect();
    let mut m = Master::new(MasterConfig::default(), &drives).unwrap();
    let mut out = Outbox::new();
    let mut now: u64 = 0;
    let mut fed = 0u64;
    // A frame that can be one (an 11-bit id, at most 8 bytes) goes to the master, counted.
    let mut feed = |m: &mut Master, now: u64, id: u16, data: &[u8]| {
        if let Ok(f) = CanFrame::new(id, data) {
            m.on_frame(now, &f);
            fed += 1;
        }
    };
    for op in ops.iter().take(4096) {
        match op {
            Op::Raw { id, data } => feed(&mut m, now, *id, &data[..data.len().min(8)]),
            Op::OfDrive {
                function,
                drive,
                data,
                len,
            } => {
                let node = (*drive as u16 % DRIVES as u16) + 1;
                let base = [0x080, 0x180, 0x580, 0x700][*function as usize % 4];
                let n = (*len as usize % 9).min(8);
                feed(&mut m, now, base + node, &data[..n]);
            }
            Op::Cycle {
                dt_us,
                targets,
                wrong_count,
            } => {
                now += u64::from(*dt_us % 200_000);
                let t = targets.as_ref().map(|t| {
                    if *wrong_count {
                        &t[..DRIVES - 1]
                    } else {
                        &t[..]
                    }
                });
                match m.cycle(now, t, &mut out) {
                    Ok(()) => {}
                    Err(e) => {
                        assert!(*wrong_count && targets.is_some(), "{e}");
                        continue;
                    }
                }
                for f in &out {
                    if let Ok(Message::Target { node, position, .. }) = Message::parse(f) {
                        let [lo, hi] = limits(node.get() as usize - 1);
                        assert!(
                            (lo..=hi).contains(&position),
                            "node {node:?}: target {position} outside {lo}..={hi}"
                        );
                    }
                }
            }
            Op::Resume { dt_us } => {
                now += u64::from(*dt_us % 200_000);
                let _ = m.resume(now);
            }
            Op::Halt => m.halt(gpmp_core::canopen::master::Fault::Requested),
            Op::ShutDown => m.shut_down(),
        }
        while m.take_event().is_some() {}
    }
    let c = m.counters();
    assert_eq!(c.received, fed);
    assert_eq!(
        c.accepted + c.unknown + c.malformed + c.ignored,
        c.received,
        "{c:?}"
    );
});
