//! `gpmp segment` and `gpmp belief`: Algorithm 2 and the belief of one recorded frame, with
//! owned buffers around core's caller-provided ones.

use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::grid::GridSpec;
use gpmp_core::belief::{label_object, Belief, FREE, OCCLUDED};
use gpmp_core::capacity::CELLS;
use gpmp_core::geometry::math::{Point3, Pose, Vec3};
use gpmp_core::perception::cloud::{DepthFrame, NO_POINT};
use gpmp_core::perception::free_space::belief_from_depth;
use gpmp_core::perception::sac::Kind;
use gpmp_core::perception::segment::{
    segment_region, Fit, SegmentConfig, SegmentReport, Work, MAX_FITS, NO_SEGMENT,
};
use gpmp_core::perception::update::{Observation, UpdateWork};
use gpmp_core::perception::world_frame;
use gpmp_core::perception::PerceptionError;
use image::{Rgb, RgbImage};

/// Owned per-pixel work buffers for [`segment`].
pub struct Buffers {
    points: Vec<Point3>,
    normals: Vec<Vec3>,
    integral: Vec<i64>,
    edge_dist: Vec<u16>,
    /// Filter labels after a run (`plane::TABLE` …).
    pub mask: Vec<u8>,
    active: Vec<u32>,
    queue: Vec<u32>,
    /// Fit index of each pixel after a run, or `NO_SEGMENT`.
    pub segment_of: Vec<u8>,
    tolerance: Vec<f32>,
    /// The moved bitmap of the last update.
    pub moved: Vec<u8>,
    tmp: Vec<u8>,
}

impl Buffers {
    /// Buffers for a `w × h` image.
    pub fn new(w: usize, h: usize) -> Self {
        let n = w * h;
        Self {
            points: vec![NO_POINT; n],
            normals: vec![Vec3::zeros(); n],
            integral: vec![0; 4 * (w + 1) * (h + 1)],
            edge_dist: vec![0; n],
            mask: vec![0; n],
            active: vec![0; n],
            queue: vec![0; n],
            segment_of: vec![NO_SEGMENT; n],
            tolerance: vec![0.0; n],
            moved: vec![0; n],
            tmp: vec![0; n],
        }
    }

    /// The buffers, grown to `frame`'s size if they are smaller, as segmentation's work and the
    /// update's two bitmaps.
    fn split_for(&mut self, frame: &DepthFrame<'_>) -> (Work<'_>, &mut [u8], &mut [u8]) {
        if self.points.len() < frame.camera.pixels() {
            *self = Buffers::new(
                frame.camera.intrinsics.width as usize,
                frame.camera.intrinsics.height as usize,
            );
        }
        let work = Work {
            points: &mut self.points,
            normals: &mut self.normals,
            integral: &mut self.integral,
            edge_dist: &mut self.edge_dist,
            mask: &mut self.mask,
            active: &mut self.active,
            queue: &mut self.queue,
            segment_of: &mut self.segment_of,
            tolerance: &mut self.tolerance,
        };
        (work, &mut self.moved, &mut self.tmp)
    }

    /// Algorithm 3 ([`gpmp_core::perception::update::update_state`]) with these buffers.
    pub fn update_state<const N: usize>(
        &mut self,
        obs: &Observation<'_>,
        objects: &mut gpmp_core::geometry::object::ObjectSet,
        belief: &mut gpmp_core::belief::Belief<N>,
        cfg: &gpmp_core::perception::update::UpdateConfig,
        rng: &mut impl rand::RngCore,
    ) -> Result<gpmp_core::perception::update::UpdateReport, PerceptionError> {
        let (segment, moved, tmp) = self.split_for(&obs.after);
        let work = UpdateWork {
            moved,
            tmp,
            segment,
        };
        gpmp_core::perception::update::update_state(obs, objects, belief, cfg, work, rng)
    }

    /// World points of the last run.
    pub fn points(&self) -> &[Point3] {
        &self.points
    }

    /// Normals of the last run.
    pub fn normals(&self) -> &[Vec3] {
        &self.normals
    }

    /// Runs Algorithm 2 on a frame.
    pub fn segment(
        &mut self,
        frame: &DepthFrame<'_>,
        cfg: &SegmentConfig,
        rng: &mut impl rand::RngCore,
    ) -> Result<(heapless::Vec<Fit, MAX_FITS>, SegmentReport), PerceptionError> {
        self.segment_region(frame, cfg, rng, None)
    }

    /// [`Buffers::segment`] on the pixels `region` marks moved only (Algorithm 3 on ΔP).
    pub fn segment_region(
        &mut self,
        frame: &DepthFrame<'_>,
        cfg: &SegmentConfig,
        rng: &mut impl rand::RngCore,
        region: Option<&[u8]>,
    ) -> Result<(heapless::Vec<Fit, MAX_FITS>, SegmentReport), PerceptionError> {
        let (work, _, _) = self.split_for(frame);
        let mut fits = heapless::Vec::new();
        let rep = segment_region(frame, cfg, work, rng, &mut fits, region)?;
        Ok((fits, rep))
    }
}

/// Where a frame's depth comes from.
#[derive(Clone, Copy, Debug)]
pub enum FrameSource<'a> {
    /// A 16-bit depth PNG (mm) and its ROS camera_info.
    DepthPng {
        /// The image.
        depth: &'a Path,
        /// Its intrinsics.
        camera_info: &'a Path,
    },
    /// An organized PCD cloud in the optical frame; the intrinsics from a camera_info if one
    /// is given, else recovered from the points ([`crate::formats::pcd`]).
    Cloud {
        /// The cloud.
        cloud: &'a Path,
        /// Its intrinsics, if known.
        camera_info: Option<&'a Path>,
    },
}

/// The frame a depth PNG, its camera_info and a camera pose describe, checked against each other.
pub fn load_frame(depth: &Path, camera_info: &Path, pose: &str) -> Result<(Vec<u16>, Camera)> {
    load(&FrameSource::DepthPng { depth, camera_info }, pose, 1)
}

/// The depth image (mm) and intrinsics of `src`, checked against each other.
pub fn load_depth(src: &FrameSource<'_>) -> Result<(Vec<u16>, Intrinsics)> {
    let (depth, width, height, k) = match *src {
        FrameSource::DepthPng { depth, camera_info } => {
            let img = crate::formats::depth_png::read(depth)?;
            let k = crate::formats::camera_info::read(camera_info)?;
            (img.data, img.width, img.height, k)
        }
        FrameSource::Cloud { cloud, camera_info } => {
            let c = crate::formats::pcd::read(cloud)?;
            let k = match camera_info {
                Some(p) => crate::formats::camera_info::read(p)?,
                None => c
                    .intrinsics()
                    .with_context(|| format!("{}: the intrinsics", cloud.display()))?,
            };
            (c.depth_mm(), c.width as u32, c.height as u32, k)
        }
    };
    if width != k.width as u32 || height != k.height as u32 {
        bail!(
            "the image is {width} × {height} but the camera_info says {} × {}",
            k.width,
            k.height
        );
    }
    Ok((depth, k))
}

/// The frame `src` and a camera pose describe: `pose` is `x,y,z,qx,qy,qz,qw`, or `auto` for
/// the world frame of the plane the frame was taken of ([`world_frame`], RANSAC seeded with
/// `seed`).
pub fn load(src: &FrameSource<'_>, pose: &str, seed: u64) -> Result<(Vec<u16>, Camera)> {
    let (depth, k) = load_depth(src)?;
    let pose = if pose.trim() == "auto" {
        support_pose(&depth, k, seed)?
    } else {
        crate::formats::pose::parse(pose)?
    };
    let cam = Camera::new(k, pose).context("camera")?;
    Ok((depth, cam))
}

/// `world_from_optical` from the frame's supporting plane ([`world_frame`]).
pub fn support_pose(depth: &[u16], k: Intrinsics, seed: u64) -> Result<Pose> {
    use rand::SeedableRng;
    let frame = DepthFrame {
        depth,
        camera: Camera::new(k, Pose::identity()).context("camera")?,
        scale: 0.001,
        free_to: &[],
    };
    let mut points = vec![NO_POINT; frame.camera.pixels()];
    gpmp_core::perception::cloud::backproject(&frame, &mut points)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let cfg = SegmentConfig::default().table;
    world_frame::camera_pose_from_support(&points, &cfg, &mut rng).ok_or_else(|| {
        anyhow!(
            "--camera-pose auto: no plane holds {:.0} % of the frame's points: give the camera's pose",
            cfg.min_support * 100.0
        )
    })
}

/// The overlay of Figs. 3.4 and 4.1: each segment in its type's colour (cylinder green, sphere
/// red, box blue; shades tell segments apart), other points grey by depth, no return black.
pub fn overlay(
    width: u32,
    height: u32,
    depth: &[u16],
    segment_of: &[u8],
    fits: &[Fit],
) -> RgbImage {
    let mut img = RgbImage::new(width, height);
    for (i, p) in img.pixels_mut().enumerate() {
        let d = depth.get(i).copied().unwrap_or(0);
        let s = segment_of.get(i).copied().unwrap_or(NO_SEGMENT);
        *p = if s != NO_SEGMENT && (s as usize) < fits.len() {
            let shade = 150 + ((s as u32 * 53) % 105) as u8;
            match fits[s as usize].kind {
                Kind::Cylinder => Rgb([30, shade, 30]),
                Kind::Sphere => Rgb([shade, 30, 30]),
                Kind::Box => Rgb([30, 60, shade]),
            }
        } else if d == 0 {
            Rgb([0, 0, 0])
        } else {
            let g = (255.0 - (d as f32 / 3000.0).min(1.0) * 200.0) as u8;
            Rgb([g, g, g])
        };
    }
    img
}

/// Parses `x0,y0,z0,x1,y1,z1,voxel` into a grid.
pub fn parse_grid(s: &str) -> Result<GridSpec> {
    let v: Vec<f32> = s
        .split(',')
        .map(|t| t.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow!("--grid: expected x0,y0,z0,x1,y1,z1,voxel (got '{s}')"))?;
    if v.len() != 7 {
        bail!(
            "--grid: expected seven numbers x0,y0,z0,x1,y1,z1,voxel (got {})",
            v.len()
        );
    }
    if v.iter().any(|x| !x.is_finite())
        || !(v[6] > 0.0)
        || v[3] <= v[0]
        || v[4] <= v[1]
        || v[5] <= v[2]
    {
        bail!("--grid: need finite x0 < x1, y0 < y1, z0 < z1 and a positive voxel");
    }
    let g = GridSpec::covering(
        Point3::new(v[0], v[1], v[2]),
        Vec3::new(v[3] - v[0], v[4] - v[1], v[5] - v[2]),
        v[6],
    )
    .context("--grid")?;
    if g.cells() > CELLS {
        bail!(
            "--grid: {} voxels, more than the capacity of {CELLS}",
            g.cells()
        );
    }
    Ok(g)
}

/// The belief as JSON: dims, origin, voxel and one label per cell in x-fastest order.
pub fn belief_json(b: &Belief<CELLS>) -> String {
    let g = b.grid();
    let labels: Vec<serde_json::Value> = b
        .labels()
        .iter()
        .map(|&l| match l {
            FREE => serde_json::Value::from("free"),
            OCCLUDED => serde_json::Value::from("occluded"),
            l => serde_json::Value::from(label_object(l).unwrap_or(0) as u64),
        })
        .collect();
    let o = g.origin();
    serde_json::json!({ "dims": g.dims(), "origin": [o.x, o.y, o.z], "voxel": g.voxel(), "order": "x-fastest", "labels": labels }).to_string()
}

/// Segments a frame and builds its belief on `grid` from the fits that are objects (as the
/// first view does: [`gpmp_core::perception::segment::objects_of`]).
pub fn frame_belief(
    depth: &[u16],
    cam: &Camera,
    grid: GridSpec,
    seed: u64,
) -> Result<(Belief<CELLS>, Vec<Fit>)> {
    use rand::SeedableRng;
    let frame = DepthFrame {
        depth,
        camera: *cam,
        scale: 0.001,
        free_to: &[],
    };
    let mut bufs = Buffers::new(
        cam.intrinsics.width as usize,
        cam.intrinsics.height as usize,
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (fits, _) = bufs.segment(&frame, &SegmentConfig::default(), &mut rng)?;
    let fits = gpmp_core::perception::segment::objects_of(&fits);
    let b = belief_from_depth::<CELLS>(&frame, &bufs.mask, grid, &fits)?;
    Ok((b, fits.to_vec()))
}

/// Writes text to a file, or to stdout when `path` is `None`.
pub fn write_or_print(path: Option<&Path>, text: &str) -> Result<()> {
    match path {
        Some(p) => std::fs::write(p, text).with_context(|| format!("writing {}", p.display())),
        None => {
            println!("{text}");
            Ok(())
        }
    }
}
