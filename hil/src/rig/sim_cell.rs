//! A simulated robot cell for the adapter: the world's true objects, a camera driver that
//! renders them with the sensor model and publishes over iceoryx2 at 30 Hz, and the arm's
//! drives on a CAN port. The world follows the adapter's events: the jaws stop on the true
//! object the adapter picks (so it finds it held), and the object lands where it was put.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use gpmp_adapter::cmd::run::Event;
use gpmp_adapter::formats::config::Setup;
use gpmp_adapter::io::can_port::CanPort;
use gpmp_adapter::io::frame_ipc::{now_ns, DepthFrameHeader, FramePublisher};
use gpmp_core::belief::sensor::SensorModel;
use gpmp_core::geometry::math::Vec3;
use gpmp_core::geometry::object::{Object, ObjectSet};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::rig::drive::{specs_for, Rack};
use crate::world::perceived::{match_truth, NO_TRUTH};
use crate::world::physics::width_along;
use crate::world::render::{full_camera, render};
use crate::world::scene::Scene;

/// What happened in the world.
#[derive(Clone, Debug, Default)]
pub struct CellLog {
    /// Pick-and-places carried out on a true object.
    pub moved: usize,
    /// Picks where no true object was.
    pub picks_of_nothing: usize,
    /// Where the jaws were told a true object stops them, one per pick of one (m).
    pub jaw_stops: Vec<f32>,
    /// Frames published.
    pub frames: u64,
    /// Events seen, in order (their debug text).
    pub events: Vec<String>,
}

/// What the simulated camera driver does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraMode {
    /// Publishes at 30 Hz.
    Running,
    /// Publishes nothing but stays connected (a stalled driver).
    Stalled,
    /// Its publisher is gone (the driver process died); back to `Running`, it starts anew and
    /// counts its frames from 1 again.
    Gone,
}

/// The running cell.
pub struct SimCell {
    /// The true objects.
    pub truth: Arc<Mutex<ObjectSet>>,
    /// The drives.
    pub rack: Rack,
    /// What happened.
    pub log: Arc<Mutex<CellLog>>,
    /// What the camera does (fault injection).
    pub camera_mode: Arc<Mutex<CameraMode>>,
    stop: Arc<AtomicBool>,
    camera: Option<JoinHandle<()>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl SimCell {
    /// Starts the cell of `scene` for the adapter configured by `setup`: the drives on
    /// `port` with the arm at home and the jaws open, the camera on the setup's service.
    /// Returns the cell and the sender to give the adapter's run as its events.
    pub fn start(
        scene: Scene,
        setup: &Setup,
        port: Box<dyn CanPort>,
        seed: u64,
    ) -> Result<(SimCell, Sender<Event>), String> {
        let dof = setup.arm.chain.dof();
        let mut start: Vec<f32> = setup.arm.home[..dof].to_vec();
        start.push(setup.file.robot.max_opening);
        let rack = Rack::start(
            port,
            &specs_for(setup, &start),
            setup.master.cycle_us as f32 * 1e-6,
        );
        let truth = Arc::new(Mutex::new(scene.object_set()));
        let log = Arc::new(Mutex::new(CellLog::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel();
        let service = setup.file.camera.service.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
        let cam = full_camera(&scene);
        if cam.intrinsics != setup.camera.intrinsics {
            return Err("the scene's depth camera is not the configured one".into());
        }
        let gripper = setup.axes.len() - 1;
        let counts_per_m = setup.axes[gripper].counts_per_unit;
        let (t, l, st) = (truth.clone(), log.clone(), stop.clone());
        let camera_mode = Arc::new(Mutex::new(CameraMode::Running));
        let mode = camera_mode.clone();
        let injected = rack.injected.clone();
        let camera = std::thread::Builder::new()
            .name("hil-camera".into())
            .spawn(move || {
                // iceoryx2's ports stay on the thread that made them.
                let mut publisher = match FramePublisher::new(&service, 640 * 480) {
                    Ok(p) => {
                        let _ = ready_tx.send(Ok(()));
                        Some(p)
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                let mut noise = ChaCha8Rng::seed_from_u64(seed ^ 0xca3e7a);
                let model = SensorModel::default();
                let mut picked = NO_TRUTH;
                let period = Duration::from_millis(33);
                while !st.load(Ordering::SeqCst) {
                    let t0 = Instant::now();
                    // The capture time comes first: a frame stamped after an event was taken
                    // of the world that event changed.
                    let stamp = now_ns();
                    world_events(&rx, &t, &l, &mut picked, |w| {
                        if let Some(x) = lock(&injected).get_mut(gripper) {
                            x.stop_below = w.map(|w| (w * counts_per_m).round() as i32);
                        }
                    });
                    let m = *lock(&mode);
                    if m == CameraMode::Gone {
                        publisher = None;
                    } else if publisher.is_none() {
                        publisher = FramePublisher::new(&service, 640 * 480).ok();
                    }
                    if let (CameraMode::Running, Some(p)) = (m, publisher.as_mut()) {
                        let objects = lock(&t).clone();
                        let frame = render(&scene, &objects, &cam, Some(&mut noise), &model);
                        let h = DepthFrameHeader::new(0, stamp, &cam.intrinsics, 0.001);
                        if p.publish(h, &frame.depth, false).is_ok() {
                            lock(&l).frames += 1;
                        }
                    }
                    if let Some(rest) = period.checked_sub(t0.elapsed()) {
                        std::thread::sleep(rest);
                    }
                }
            })
            .map_err(|e| format!("camera thread: {e}"))?;
        ready_rx
            .recv()
            .map_err(|_| "the camera thread ended".to_string())??;
        Ok((
            SimCell {
                truth,
                rack,
                log,
                camera_mode,
                stop,
                camera: Some(camera),
            },
            tx,
        ))
    }

    /// The true objects now.
    pub fn objects(&self) -> ObjectSet {
        lock(&self.truth).clone()
    }
}

/// Applies the adapter's events to the world: at a pick the jaws are told where the true
/// object stops them (`jaws(Some(width))`, its width across them); when the motion has ended
/// with something held, that object is where the adapter put it.
fn world_events(
    rx: &Receiver<Event>,
    truth: &Mutex<ObjectSet>,
    log: &Mutex<CellLog>,
    picked: &mut usize,
    mut jaws: impl FnMut(Option<f32>),
) {
    while let Ok(e) = rx.try_recv() {
        lock(log).events.push(format!("{e:?}"));
        match e {
            Event::Streaming { object, grasp, .. } => {
                let mut one = ObjectSet::new();
                // One object into an empty set.
                let _ = one.push(*object);
                *picked = match_truth(&one, &lock(truth))[0];
                if *picked == NO_TRUTH {
                    lock(log).picks_of_nothing += 1;
                    jaws(None);
                } else {
                    let across = grasp.pose.rotation * Vec3::y();
                    let w = width_along(&lock(truth), *picked, &across);
                    lock(log).jaw_stops.push(w);
                    jaws(Some(w));
                }
            }
            Event::Executed { action, held, .. } => {
                if held && *picked != NO_TRUTH {
                    let mut t = lock(truth);
                    let moved: Object = t.get(*picked).translated(&action.translation);
                    *t.get_mut(*picked) = moved;
                    lock(log).moved += 1;
                }
                *picked = NO_TRUTH;
                jaws(None);
            }
            _ => {}
        }
    }
}

impl Drop for SimCell {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.camera.take() {
            let _ = t.join();
        }
    }
}
