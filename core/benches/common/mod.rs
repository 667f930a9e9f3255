//! What the perception benches share: the fixture frames and segmentation's buffers.
#![allow(dead_code)]

use gpmp_core::belief::camera::Camera;
use gpmp_core::geometry::math::{Point3, Pose, Vec3};
use gpmp_core::perception::cloud::NO_POINT;
use gpmp_core::perception::segment::{Work, NO_SEGMENT};
use gpmp_core::scenes::tabletop::depth_intrinsics;

/// A bench frame of `benches/frames/NAME`: the depth and the camera.
pub fn load(name: &str) -> (Vec<u16>, Camera) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("benches/frames")
        .join(name);
    let file = std::fs::File::open(dir.join("depth.png")).expect("bench frame");
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .expect("png");
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("png data");
    let depth: Vec<u16> = buf[..info.buffer_size()]
        .chunks_exact(2)
        .map(|c| u16::from_be_bytes([c[0], c[1]]))
        .collect();
    let pose_text = std::fs::read_to_string(dir.join("camera_pose.txt")).expect("pose");
    let v: Vec<f32> = pose_text
        .trim()
        .split(',')
        .map(|t| t.parse().unwrap())
        .collect();
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        v[6], v[3], v[4], v[5],
    ));
    let pose = Pose::from_parts(nalgebra::Translation3::new(v[0], v[1], v[2]), q);
    (depth, Camera::new(depth_intrinsics(), pose).unwrap())
}

/// Segmentation's buffers for a 640 × 480 frame.
pub struct Bufs {
    pub points: Vec<Point3>,
    normals: Vec<Vec3>,
    integral: Vec<i64>,
    edge: Vec<u16>,
    pub mask: Vec<u8>,
    active: Vec<u32>,
    queue: Vec<u32>,
    seg: Vec<u8>,
    tol: Vec<f32>,
}

impl Bufs {
    /// Fresh buffers.
    pub fn new() -> Self {
        let n = 640 * 480;
        Bufs {
            points: vec![NO_POINT; n],
            normals: vec![Vec3::zeros(); n],
            integral: vec![0; 4 * 641 * 481],
            edge: vec![0; n],
            mask: vec![0; n],
            active: vec![0; n],
            queue: vec![0; n],
            seg: vec![NO_SEGMENT; n],
            tol: vec![0.0; n],
        }
    }
    /// The buffers as segmentation's work.
    pub fn work(&mut self) -> Work<'_> {
        Work {
            points: &mut self.points,
            normals: &mut self.normals,
            integral: &mut self.integral,
            edge_dist: &mut self.edge,
            mask: &mut self.mask,
            active: &mut self.active,
            queue: &mut self.queue,
            segment_of: &mut self.seg,
            tolerance: &mut self.tol,
        }
    }
}
