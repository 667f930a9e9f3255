//! The adapter's own CAN interface, joined to the drives' bus by the kernel's CAN gateway
//! (`can-gw`, configured with can-utils' `cangw`), so that the harness can cut the adapter off
//! the bus and put it back while every other process stays on it.
//!
//! The drives, the recorder and the world stay on the bus interface (`vcan0`); the adapter
//! gets a second virtual interface (`vcan0m`). Two routes forward every frame each way, with
//! the echo flag, without which a vcan delivers a forwarded frame to no local socket. The
//! gateway forwards a frame once (its hop limit), so the two routes do not pass a frame back
//! and forth. Cut, the adapter's interface is taken down, both ways at once: its sends fail
//! (`ENETDOWN`, as a controller's do once it is bus-off), nothing of the drives' reaches it,
//! and the drives hear nothing of it — what they see of a master gone bus-off or whose cable
//! came off. Mended, the interface comes up again and the routes, which stay, carry on.

use anyhow::{bail, Context, Result};
use std::process::Command;

/// When to cut the adapter's link, counted from its first motion, and for how long (s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkCut {
    /// Seconds after the arm's first pick-and-place began.
    pub at: f32,
    /// Seconds the link stays cut.
    pub secs: f32,
}

impl LinkCut {
    /// Parses `AT+SECS`, both non-negative seconds (SECS above 0).
    ///
    /// ```
    /// use gpmp_hil::rig::can_gateway::LinkCut;
    /// assert_eq!(LinkCut::parse("2+6").unwrap(), LinkCut { at: 2.0, secs: 6.0 });
    /// assert!(LinkCut::parse("2").is_err());
    /// assert!(LinkCut::parse("2+0").is_err());
    /// ```
    pub fn parse(s: &str) -> Result<Self> {
        let bad = || anyhow::anyhow!("--cut-link {s:?}: expected AT+SECS (seconds, SECS > 0)");
        let (at, secs) = s.split_once('+').ok_or_else(bad)?;
        let num = |t: &str| t.trim().parse::<f32>().ok().filter(|x| x.is_finite());
        let (at, secs) = (num(at).ok_or_else(bad)?, num(secs).ok_or_else(bad)?);
        if at < 0.0 || secs <= 0.0 {
            return Err(bad());
        }
        Ok(LinkCut { at, secs })
    }
}

/// The adapter's interface, joined to `bus` while it lives; removed when dropped.
pub struct Gateway {
    bus: String,
    master: String,
    joined: bool,
}

fn run(program: &str, args: &[&str]) -> Result<()> {
    let out = Command::new(program)
        .args(args)
        .output()
        .with_context(|| format!("starting {program}"))?;
    if !out.status.success() {
        bail!(
            "{program} {}: {}{}",
            args.join(" "),
            String::from_utf8_lossy(&out.stdout).trim(),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

impl Gateway {
    /// Brings up the adapter's interface (`bus` + `m`) and joins it to `bus`.
    pub fn new(bus: &str) -> Result<Self> {
        let master = format!("{bus}m");
        if master.len() > 15 {
            bail!("interface name {master}: longer than the kernel's 15 characters");
        }
        let _ = run("ip", &["link", "del", "dev", &master]);
        run("ip", &["link", "add", "dev", &master, "type", "vcan"])
            .context("the adapter's own vcan interface")?;
        run("ip", &["link", "set", "up", &master])?;
        let mut g = Gateway {
            bus: bus.to_string(),
            master,
            joined: false,
        };
        g.join()
            .context("the CAN gateway (the kernel's can-gw module and can-utils' cangw)")?;
        Ok(g)
    }

    /// The adapter's interface.
    pub fn master(&self) -> &str {
        &self.master
    }

    /// Routes every frame both ways.
    fn join(&mut self) -> Result<()> {
        for (from, to) in [(&self.master, &self.bus), (&self.bus, &self.master)] {
            run("cangw", &["-A", "-s", from, "-d", to, "-e"])?;
        }
        self.joined = true;
        Ok(())
    }

    /// Takes the adapter's interface down: nothing passes either way.
    pub fn cut(&mut self) -> Result<()> {
        run("ip", &["link", "set", "down", "dev", &self.master])
    }

    /// Brings the adapter's interface up again.
    pub fn mend(&mut self) -> Result<()> {
        run("ip", &["link", "set", "up", "dev", &self.master])
    }
}

impl Drop for Gateway {
    fn drop(&mut self) {
        if self.joined {
            for (from, to) in [(&self.master, &self.bus), (&self.bus, &self.master)] {
                let _ = run("cangw", &["-D", "-s", from, "-d", to, "-e"]);
            }
        }
        let _ = run("ip", &["link", "del", "dev", &self.master]);
    }
}
