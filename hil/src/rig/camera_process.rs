//! `gpmp-hil camera`: a camera driver for the adapter. It renders the world the drives process
//! publishes with the sensor noise model and publishes the frames over iceoryx2 in the
//! adapter's frame type, at up to `rate` Hz (as fast as rendering allows below it) — or, with
//! `--replay DIR`, publishes a folder of recorded 16-bit PNG depth frames in name order. Faults
//! are injected on a schedule from its first frame.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use gpmp_adapter::formats::config::Setup;
use gpmp_adapter::io::frame_ipc::{now_ns, DepthFrameHeader, FramePublisher};
use gpmp_core::belief::sensor::SensorModel;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::rig::world_link::WorldSubscriber;
use crate::world::render::{full_camera, render};
use crate::world::scene::Scene;

/// A camera fault, `at` seconds after the first frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CameraFault {
    /// No frames for `secs`.
    Stall {
        /// Start (s).
        at: f32,
        /// Duration (s).
        secs: f32,
    },
    /// Every `every`-th frame from `at` on is not sent.
    Drop {
        /// Start (s).
        at: f32,
        /// Period (frames).
        every: u32,
    },
    /// Every `every`-th frame from `at` on goes out with a corrupted header (wrong intrinsics,
    /// a repeated id, or a stamp 60 s old, in turn; a drop at the same frame wins).
    Corrupt {
        /// Start (s).
        at: f32,
        /// Period (frames).
        every: u32,
    },
}

impl CameraFault {
    /// Parses `stall@T+S`, `drop@T:N`, `corrupt@T:N`.
    pub fn parse(s: &str) -> Result<Self> {
        let bad = || anyhow!("--fault {s:?}: expected stall@T+S, drop@T:N or corrupt@T:N");
        let num = |t: &str| t.parse::<f32>().ok().filter(|x| x.is_finite() && *x >= 0.0);
        let (kind, rest) = s.split_once('@').ok_or_else(bad)?;
        match kind {
            "stall" => {
                let (at, secs) = rest.split_once('+').ok_or_else(bad)?;
                Ok(CameraFault::Stall {
                    at: num(at).ok_or_else(bad)?,
                    secs: num(secs).ok_or_else(bad)?,
                })
            }
            "drop" | "corrupt" => {
                let (at, n) = rest.split_once(':').ok_or_else(bad)?;
                let every: u32 = n.parse().ok().filter(|&n| n > 0).ok_or_else(bad)?;
                let at = num(at).ok_or_else(bad)?;
                Ok(if kind == "drop" {
                    CameraFault::Drop { at, every }
                } else {
                    CameraFault::Corrupt { at, every }
                })
            }
            _ => Err(bad()),
        }
    }
}

/// Options of `gpmp-hil camera`.
pub struct CameraOptions {
    /// The adapter's config (the camera, its service).
    pub config: PathBuf,
    /// The scene (table, room) the world is rendered in.
    pub scene: Scene,
    /// The world service.
    pub world_service: String,
    /// Frames per second at most.
    pub rate: f32,
    /// Publish these recorded PNG frames instead of rendering.
    pub replay: Option<PathBuf>,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Faults to inject.
    pub faults: Vec<CameraFault>,
    /// Stop after this many frames (0: until SIGINT/SIGTERM).
    pub frames: u64,
}

fn replay_frames(dir: &std::path::Path, w: u32, h: u32) -> Result<Vec<Vec<u16>>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("--replay {}", dir.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("--replay {}: no PNG files", dir.display());
    }
    files
        .iter()
        .map(|f| {
            let img = gpmp_adapter::formats::depth_png::read(f)?;
            if (img.width, img.height) != (w, h) {
                bail!(
                    "{}: {} × {}, the camera is {w} × {h}",
                    f.display(),
                    img.width,
                    img.height
                );
            }
            Ok(img.data)
        })
        .collect()
}

/// Runs the camera until SIGINT/SIGTERM (or `frames` frames).
pub fn run(o: &CameraOptions) -> Result<()> {
    let setup = Setup::read(&o.config)?;
    if !(o.rate.is_finite() && o.rate > 0.0) {
        bail!("--rate: must be a positive number of frames per second");
    }
    let cam = full_camera(&o.scene);
    if cam.intrinsics != setup.camera.intrinsics {
        bail!(
            "the scene's depth camera is not the configured one ({:?})",
            setup.camera.intrinsics
        );
    }
    let k = cam.intrinsics;
    let recorded = match &o.replay {
        Some(d) => Some(replay_frames(d, k.width as u32, k.height as u32)?),
        None => None,
    };
    let world = if recorded.is_none() {
        Some(WorldSubscriber::new(&o.world_service).map_err(|e| anyhow!(e))?)
    } else {
        None
    };
    let mut publisher = FramePublisher::new(
        &setup.file.camera.service,
        k.width as usize * k.height as usize,
    )
    .map_err(|e| anyhow!(e))?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    let mut truth = o.scene.object_set();
    let mut noise = ChaCha8Rng::seed_from_u64(o.seed);
    let model = SensorModel::default();
    let period = Duration::from_secs_f32(1.0 / o.rate);
    let mut first: Option<Instant> = None;
    let (mut n, mut sent, mut last_id) = (0u64, 0u64, 0u64);
    eprintln!(
        "gpmp-hil camera: publishing on '{}' ({})",
        setup.file.camera.service,
        if recorded.is_some() {
            "replay"
        } else {
            "rendered"
        }
    );
    while !stop.load(Ordering::SeqCst) && (o.frames == 0 || n < o.frames) {
        let t0 = Instant::now();
        // Capture time first: a frame is of the world as it was when it was stamped.
        let stamp = now_ns();
        if let Some(w) = &world {
            if let Some(t) = w.latest().map_err(|e| anyhow!(e))? {
                truth = t;
            }
        }
        let rendered;
        let depth: &[u16] = match &recorded {
            Some(frames) => &frames[(n as usize) % frames.len()],
            None => {
                rendered = render(&o.scene, &truth, &cam, Some(&mut noise), &model);
                &rendered.depth
            }
        };
        let t = first.get_or_insert(t0).elapsed().as_secs_f32();
        n += 1;
        let mut header = DepthFrameHeader::new(0, stamp, &k, 0.001);
        let mut keep_id = false;
        let mut skip = false;
        for f in &o.faults {
            match *f {
                CameraFault::Stall { at, secs } if t >= at && t < at + secs => skip = true,
                CameraFault::Drop { at, every } if t >= at && n % every as u64 == 0 => skip = true,
                CameraFault::Corrupt { at, every } if t >= at && n % every as u64 == 0 => {
                    match (n / every as u64) % 3 {
                        0 => header.fx *= 1.1,
                        1 => {
                            header.frame_id = last_id;
                            keep_id = true;
                        }
                        _ => header.stamp_ns = stamp.saturating_sub(60_000_000_000),
                    }
                }
                _ => {}
            }
        }
        if !skip {
            let id = publisher
                .publish(header, depth, keep_id)
                .map_err(|e| anyhow!(e))?;
            if !keep_id {
                last_id = id;
            }
            sent += 1;
        }
        if let Some(rest) = period.checked_sub(t0.elapsed()) {
            std::thread::sleep(rest);
        }
    }
    eprintln!("gpmp-hil camera: stopped after {sent} frames");
    Ok(())
}
