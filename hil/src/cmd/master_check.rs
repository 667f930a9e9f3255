//! `gpmp-hil master-check`: the adapter's CAN cycle alone against whatever drives are on a CAN
//! interface (an independent stack's, a real cell's): setup, enabling, a short motion of every
//! axis and back, then the end of a run — quick stop and disable (or, with --abandon, the
//! cycle simply stops, as a killed adapter's does). Writes what it saw as JSON.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use gpmp_adapter::formats::config::Setup;
use gpmp_adapter::io::bus_cycle::{Bus, Sample};
use gpmp_adapter::io::can_port::SocketCanPort;
use gpmp_core::canopen::master::{setup_writes, Master, Phase, MAX_DRIVES};
use serde::Serialize;

#[derive(clap::Args)]
pub struct Args {
    /// The adapter's robot.toml (its drives, cycle, limits, setup values).
    #[arg(long, default_value = "adapter/robot.toml")]
    config: PathBuf,
    /// CAN interface.
    #[arg(long, default_value = "vcan0")]
    can: String,
    /// Write the result here (JSON).
    #[arg(long)]
    out: PathBuf,
    /// How long the drives may take to be enabled (s).
    #[arg(long, default_value_t = 60.0)]
    timeout: f32,
    /// End without the quick stop and disable: stop the cycle as a killed process would.
    #[arg(long)]
    abandon: bool,
    /// Under emulation (the CAN VM): the timeouts `gpmp-hil cell --emulated` uses (the drives'
    /// and the master's heartbeat watched over 300 ms, a report answering any of the last 40
    /// targets), since the emulated machine stops whole for up to 100 ms at a time; and a
    /// 40 ms cycle with a 1 s SDO timeout, which drives in an interpreted language keep up with
    /// there (seven of them acted on a SYNC 60–76 ms after it at most; 133–161 ms at 20 ms).
    #[arg(long)]
    emulated: bool,
}

/// What `master-check` writes.
#[derive(Serialize)]
struct Checked {
    ready: bool,
    ready_after_s: f64,
    /// The fault that halted the drives, if one did.
    halted_by: Option<String>,
    /// Samples sent of the motion, and its length.
    streamed: u64,
    samples: usize,
    /// Every drive reported disabled at the end (not asked with --abandon).
    off: Option<bool>,
    /// The time the drives were told to wait for the master's heartbeat (ms, 0x1016).
    master_timeout_ms: u16,
    /// What each drive was written: (node, index, sub, value, size in bytes).
    setup: Vec<(u8, u16, u8, u32, u8)>,
    io_errors: u64,
    setup_retries: u64,
    malformed: u64,
    unknown: u64,
}

impl Args {
    pub fn run(self) -> Result<()> {
        if !(self.timeout.is_finite() && self.timeout > 0.0) {
            bail!("--timeout: must be a positive number of seconds");
        }
        let mut setup = Setup::read(&self.config)?;
        if self.emulated {
            let ms = gpmp_hil::rig::process_cell::EMULATED_HEARTBEAT_TIMEOUT_MS as u32;
            setup.master.heartbeat_timeout_us = ms * 1000;
            setup.master.master_timeout_ms = ms as u16;
            setup.master.target_lag = 40;
            setup.master.cycle_us = 40_000;
            setup.master.sdo_timeout_us = 1_000_000;
        }
        let port =
            SocketCanPort::open(&self.can).with_context(|| format!("opening {}", self.can))?;
        let master = Master::new(setup.master, &setup.drives).context("CAN")?;
        let bus = Bus::start(Box::new(port), master, setup.axes.clone());
        let t0 = Instant::now();
        let (ready, st) = bus.wait_for(Duration::from_secs_f32(self.timeout), |s| {
            s.phase == Some(Phase::Ready)
        });
        let ready_after_s = t0.elapsed().as_secs_f64();
        let mut samples = Vec::new();
        if let (true, Some(at)) = (ready, st.actual.clone()) {
            // Every axis 2 % of its range towards its middle over 2 s, and back.
            let n = setup.axes.len();
            let steps = (2.0 / bus.period.as_secs_f64()).round() as usize;
            for k in (0..=steps).chain((0..steps).rev()) {
                let mut q = [0.0f32; MAX_DRIVES];
                for (i, a) in setup.axes.iter().enumerate().take(n) {
                    let mid = 0.5 * (a.limit.lower + a.limit.upper);
                    let span = 0.02 * (a.limit.upper - a.limit.lower);
                    let dir = if at[i] < mid { 1.0 } else { -1.0 };
                    q[i] = at[i] + dir * span * k as f32 / steps as f32;
                }
                samples.push(Sample { q, mark: false });
            }
            bus.stream(samples.iter().copied());
            bus.wait_for(Duration::from_secs(60), |s| {
                s.queued == 0 || s.phase == Some(Phase::Halted)
            });
            std::thread::sleep(bus.period * 10);
        }
        let st = bus.status();
        let mut checked = Checked {
            ready,
            ready_after_s,
            halted_by: st.halted_by.map(|f| f.to_string()),
            streamed: st.streamed,
            samples: samples.len(),
            off: None,
            master_timeout_ms: setup.master.master_timeout_ms,
            setup: setup
                .drives
                .iter()
                .flat_map(|d| {
                    setup_writes(&setup.master, d)
                        .into_iter()
                        .map(|(i, s, v, n)| (d.node.get(), i, s, v, n))
                })
                .collect(),
            io_errors: st.io_errors,
            setup_retries: st.counters.setup_retries,
            malformed: st.counters.malformed,
            unknown: st.counters.unknown,
        };
        if self.abandon {
            bus.abandon();
        } else {
            let mut bus = bus;
            bus.stop();
            // The last status the cycle published before it ended.
            checked.off = Some(bus.status().off);
        }
        std::fs::write(&self.out, serde_json::to_vec_pretty(&checked)?)
            .with_context(|| format!("writing {}", self.out.display()))?;
        println!(
            "master-check: {} after {:.2} s, {} of {} samples streamed{}",
            if ready { "enabled" } else { "NOT enabled" },
            ready_after_s,
            checked.streamed,
            checked.samples,
            checked
                .halted_by
                .as_deref()
                .map(|f| format!(", halted: {f}"))
                .unwrap_or_default()
        );
        Ok(())
    }
}
