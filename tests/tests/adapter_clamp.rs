//! Whatever trajectory the pipeline hands the CAN cycle — out of range, too fast, not a number
//! — every target that goes out on the bus is inside the URDF's limits and within one cycle's
//! velocity step of the one before: the frames are recorded off the bus by a listener and
//! decoded with core's codec.

mod common;

use std::time::Duration;

use common::{eager_drives, home, setup, Recorder};
use gpmp_adapter::formats::config::Setup;
use gpmp_adapter::io::bus_cycle::{Bus, Sample};
use gpmp_adapter::io::can_port::MemoryBus;
use gpmp_core::canopen::master::{Master, Phase, MAX_DRIVES};
use gpmp_core::canopen::wire::{CanFrame, Message};
use proptest::prelude::*;

/// Checks the targets a drive follows (controlword 0x000F, operation enabled) among `frames`:
/// each inside its axis's limits and within one cycle's velocity step of the one before.
/// Returns how many there were, or the first that is not.
fn targets_within_limits(s: &Setup, frames: &[CanFrame]) -> Result<usize, String> {
    let dt = s.master.cycle_us as f32 * 1e-6;
    let mut last: Vec<Option<i64>> = vec![None; s.axes.len()];
    let mut targets = 0;
    for f in frames {
        let Ok(Message::Target {
            node,
            position,
            control,
        }) = Message::parse(f)
        else {
            continue;
        };
        let i = s.drives.iter().position(|d| d.node == node).unwrap();
        let a = s.axes[i];
        let c = a.counts_per_unit;
        // Only targets the drive follows (operation enabled) move it.
        if control != 0x000F {
            last[i] = Some(position as i64);
            continue;
        }
        targets += 1;
        let lo = (a.limit.lower * c).floor() as i64;
        let hi = (a.limit.upper * c).ceil() as i64;
        if !(lo..=hi).contains(&(position as i64)) {
            return Err(format!("axis {i}: {position} outside [{lo}, {hi}]"));
        }
        if let Some(p) = last[i] {
            let step = (a.limit.velocity * dt * c).ceil() as i64 + 1;
            if (position as i64 - p).abs() > step {
                return Err(format!("axis {i}: {p} → {position}, more than {step}"));
            }
        }
        last[i] = Some(position as i64);
    }
    Ok(targets)
}

/// The check above is not one that passes anything: the same kind of wanted targets put on
/// the bus without the clamp (what a bypassed clamp would send) fail it, both out of the
/// limits and, inside them, by a step too large for one cycle.
#[test]
fn targets_without_the_clamp_fail_the_bus_check() {
    let s = setup();
    let home = home(&s);
    let frames_for = |wanted: &[f32]| -> Vec<CanFrame> {
        s.axes
            .iter()
            .zip(&s.drives)
            .enumerate()
            .map(|(i, (a, d))| {
                let span = a.limit.upper - a.limit.lower;
                let q = home[i] + wanted[i] * span;
                Message::Target {
                    node: d.node,
                    control: 0x000F,
                    position: (q * a.counts_per_unit) as i32,
                }
                .emit()
            })
            .collect()
    };
    let at_home = frames_for(&[0.0; 7]);
    assert_eq!(targets_within_limits(&s, &at_home), Ok(7));
    let far = frames_for(&[2.0; 7]);
    let e = targets_within_limits(&s, &far).unwrap_err();
    assert!(e.contains("outside"), "{e}");
    let jump: Vec<CanFrame> = at_home
        .iter()
        .chain(&frames_for(&[0.01; 7]))
        .copied()
        .collect();
    let e = targets_within_limits(&s, &jump).unwrap_err();
    assert!(e.contains("more than"), "{e}");
}

/// A wanted value for an axis: anything at all, relative to its range.
fn wanted() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -3.0f32..3.0,           // fraction of the range: far outside it too
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, ..ProptestConfig::default() })]
    #[test]
    fn no_target_on_the_bus_leaves_the_limits_or_outruns_the_velocity_bound(
        seq in proptest::collection::vec(proptest::collection::vec(wanted(), 7), 20..120),
    ) {
        let s = setup();
        let home = home(&s);
        let bus = MemoryBus::new();
        let _rack = eager_drives(&s, &bus);
        let recorder = Recorder::start(&bus);
        let master = Master::new(s.master, &s.drives).unwrap();
        let mut cycle = Bus::start(Box::new(bus.port()), master, s.axes.clone());
        let (ok, _) = cycle.wait_for(Duration::from_secs(5), |st| st.phase == Some(Phase::Ready));
        prop_assert!(ok);
        // Each wanted value: home plus the fraction of the axis's range.
        let samples: Vec<Sample> = seq.iter().map(|w| {
            let mut q = [0.0; MAX_DRIVES];
            for (i, a) in s.axes.iter().enumerate() {
                let span = a.limit.upper - a.limit.lower;
                q[i] = home[i] + w[i] * span;
            }
            Sample { q, mark: false }
        }).collect();
        cycle.stream(samples);
        let (ok, st) = cycle.wait_for(Duration::from_secs(5), |st| st.queued == 0);
        prop_assert!(ok);
        std::thread::sleep(Duration::from_millis(20));
        cycle.stop();
        let frames = recorder.finish();
        prop_assert!(st.clamped > 0, "the sequence needed the clamp");
        let targets = match targets_within_limits(&s, &frames) {
            Ok(n) => n,
            Err(why) => return Err(TestCaseError::fail(why)),
        };
        prop_assert!(targets >= seq.len() * s.axes.len() / 2, "{targets} targets seen");
    }
}
