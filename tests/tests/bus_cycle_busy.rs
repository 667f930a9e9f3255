//! The CAN cycle never waits for the pipeline: while another thread holds the shared state
//! (a pipeline thread preempted inside a status read — priority inversion against the
//! real-time cycle), the motion goes on from the samples the cycle took ahead, and only a hold
//! longer than that look-ahead makes the targets stand. The targets are recorded off the bus
//! by a listener and decoded with core's codec.

mod common;

use std::time::Duration;

use common::{eager_drives, home, setup, Recorder};
use gpmp_adapter::io::bus_cycle::{Bus, BusStatus, Sample, LOOKAHEAD};
use gpmp_adapter::io::can_port::MemoryBus;
use gpmp_core::canopen::master::{Master, Phase, MAX_DRIVES};
use gpmp_core::canopen::wire::{CanFrame, Message};

/// What one run recorded: the followed targets of axis 0 in bus order, and the final status.
struct Recorded {
    targets: Vec<i32>,
    status: BusStatus,
    samples: usize,
}

/// Streams a ramp of axis 0 (half its speed limit, `samples` long) and, once `before`
/// samples went out, holds the shared state until `held` more cycles sent their frames (as
/// the listener counts them: a loaded machine runs fewer cycles in a given time).
fn run(samples: usize, before: u64, held: usize) -> Recorded {
    let s = setup();
    let home = home(&s);
    let bus = MemoryBus::new();
    let _rack = eager_drives(&s, &bus);
    let recorder = Recorder::start(&bus);
    let seen = recorder.seen.clone();
    let master = Master::new(s.master, &s.drives).unwrap();
    let mut cycle = Bus::start(Box::new(bus.port()), master, s.axes.clone());
    let (ok, _) = cycle.wait_for(Duration::from_secs(5), |st| st.phase == Some(Phase::Ready));
    assert!(ok, "the drives were not enabled");
    let dt = s.master.cycle_us as f32 * 1e-6;
    let step = 0.5 * s.axes[0].limit.velocity * dt;
    let ramp: Vec<Sample> = (1..=samples)
        .map(|k| {
            let mut q = [0.0; MAX_DRIVES];
            q[..home.len()].copy_from_slice(&home);
            q[0] = home[0] - k as f32 * step;
            Sample { q, mark: false }
        })
        .collect();
    cycle.stream(ramp);
    let (ok, _) = cycle.wait_for(Duration::from_secs(5), |st| st.streamed >= before);
    assert!(ok, "the motion did not start");
    let node = s.drives[0].node;
    let to_node = |f: &CanFrame| matches!(Message::parse(f), Ok(Message::Target { node: n, .. }) if n == node);
    {
        let _held = cycle.hold_shared();
        let at = seen.lock().unwrap().len();
        let t0 = std::time::Instant::now();
        while seen.lock().unwrap()[at..]
            .iter()
            .filter(|f| to_node(f))
            .count()
            < held
        {
            assert!(t0.elapsed() < Duration::from_secs(30), "the cycle stopped");
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let (ok, status) = cycle.wait_for(Duration::from_secs(10), |st| st.queued == 0);
    assert!(ok, "the motion did not end: {status:?}");
    std::thread::sleep(Duration::from_millis(20));
    cycle.stop();
    let targets = recorder
        .finish()
        .iter()
        .filter_map(|f| match Message::parse(f) {
            Ok(Message::Target {
                node: n,
                control: 0x000F,
                position,
            }) if n == node => Some(position),
            _ => None,
        })
        .collect();
    Recorded {
        targets,
        status,
        samples,
    }
}

/// Consecutive equal targets between the first and the last move of the ramp.
fn stands(targets: &[i32]) -> usize {
    let first = targets.windows(2).position(|w| w[0] != w[1]);
    let last = targets.windows(2).rposition(|w| w[0] != w[1]);
    match (first, last) {
        (Some(a), Some(b)) => targets[a..=b + 1]
            .windows(2)
            .filter(|w| w[0] == w[1])
            .count(),
        _ => 0,
    }
}

#[test]
fn a_held_shared_state_does_not_hold_the_motion_up() {
    // 60 cycles held, well inside the look-ahead.
    let r = run(400, 20, 60);
    // Each cycle counted missed the lock, but the one that had it when the hold began (it
    // sends after letting go).
    assert!(r.status.lock_misses >= 59, "{:?}", r.status);
    assert_eq!(r.status.starved, 0, "{:?}", r.status);
    assert_eq!(r.status.streamed, r.samples as u64);
    assert_eq!(stands(&r.targets), 0, "the ramp stood mid-motion");
}

#[test]
fn a_hold_past_the_look_ahead_makes_the_targets_stand_and_is_counted() {
    // Past the look-ahead: the cycle runs out of samples of its own and holds.
    let r = run(600, 20, LOOKAHEAD + 40);
    assert!(r.status.starved > 0, "{:?}", r.status);
    assert!(stands(&r.targets) > 0, "no target stood");
    // Then the ramp goes on to its end.
    assert_eq!(r.status.streamed, r.samples as u64);
}
