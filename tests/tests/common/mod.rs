//! What the bus tests share: the robot's config, simulated drives that keep up with any
//! target, and a recorder of every frame on an in-process bus.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use gpmp_adapter::formats::config::Setup;
use gpmp_adapter::io::can_port::{CanPort, MemoryBus, Received};
use gpmp_core::canopen::wire::CanFrame;
use gpmp_hil::rig::drive::{specs_for, Rack};

/// `adapter/robot.toml`, supervised at a 300 ms heartbeat timeout: this machine is itself a
/// VM that loses a CPU for about 100 ms now and then (docs/hil.md), and at the default 100 ms
/// such a stop of the drives' thread halts the stream.
pub fn setup() -> Setup {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../adapter/robot.toml");
    let mut s = Setup::load(&path).unwrap_or_else(|p| panic!("{p:?}"));
    s.master.heartbeat_timeout_us = 300_000;
    s
}

/// The arm at home and the gripper open, axis order.
pub fn home(s: &Setup) -> Vec<f32> {
    let dof = s.arm.chain.dof();
    let mut home: Vec<f32> = s.arm.home[..dof].to_vec();
    home.push(s.file.robot.max_opening);
    home
}

/// Simulated drives on `bus` that follow whatever they are sent (no acceleration bound to
/// speak of): the tests are of the targets on the bus, and a drive lagging a reversal at full
/// speed into a following error would halt the stream early.
pub fn eager_drives(s: &Setup, bus: &MemoryBus) -> Rack {
    let mut specs = specs_for(s, &home(s));
    for d in &mut specs {
        d.max_acceleration = 1000.0 * d.max_velocity;
        d.quick_stop_deceleration = 1000.0 * d.max_velocity;
    }
    Rack::start(
        Box::new(bus.port()),
        &specs,
        s.master.cycle_us as f32 * 1e-6,
    )
}

/// Every frame on the bus, as a listener took it off.
pub struct Recorder {
    /// The frames so far.
    pub seen: Arc<Mutex<Vec<CanFrame>>>,
    stop: Arc<AtomicBool>,
    thread: JoinHandle<()>,
}

impl Recorder {
    /// Starts listening on `bus`.
    pub fn start(bus: &MemoryBus) -> Recorder {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (st, sn, mut listen) = (stop.clone(), seen.clone(), bus.port());
        let thread = std::thread::spawn(move || loop {
            // Read before the drain: a stop asked meanwhile still gets every frame sent
            // before it.
            let stopping = st.load(Ordering::SeqCst);
            while let Ok(Some(r)) = listen.recv() {
                if let Received::Frame(f) = r {
                    sn.lock().unwrap().push(f);
                }
            }
            if stopping {
                break;
            }
            std::thread::sleep(Duration::from_micros(300));
        });
        Recorder { seen, stop, thread }
    }

    /// Stops listening; every frame sent on the bus before this call.
    pub fn finish(self) -> Vec<CanFrame> {
        self.stop.store(true, Ordering::SeqCst);
        self.thread.join().unwrap();
        self.seen.lock().unwrap().clone()
    }
}
