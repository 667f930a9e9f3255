//! Perception in the simulated world: frames rendered with the sensor model, segmented by
//! core's Algorithm 2, matched against the true objects: the perception report.

use gpmp_core::geometry::object::ObjectSet;
use gpmp_core::geometry::primitive::{Primitive, Shape};
use gpmp_core::perception::cloud::DepthFrame;
use gpmp_core::perception::sac::Kind;
use gpmp_core::perception::segment::{Fit, SegmentConfig, NO_SEGMENT};

use crate::world::render::Frame;

pub use gpmp_adapter::cmd::segment::Buffers;

/// The kind of a shape.
pub fn kind_of(s: &Shape) -> Kind {
    match s {
        Shape::Sphere { .. } => Kind::Sphere,
        Shape::Cylinder { .. } => Kind::Cylinder,
        Shape::Box { .. } => Kind::Box,
    }
}

/// One visible object's outcome in one frame.
#[derive(Clone, Debug)]
pub struct Match {
    /// Index of the true object.
    pub object: usize,
    /// Pixels of it in view.
    pub visible: usize,
    /// Type of the fit that took most of its pixels (None: no fit).
    pub kind: Option<Kind>,
    /// Distance between the fit's origin and the true one (m), right type only.
    pub centre_error: Option<f32>,
    /// Absolute errors of its dimensions (m), right type only.
    pub dim_errors: Vec<f32>,
}

/// Objects with fewer pixels in view are not counted as visible.
pub const MIN_VISIBLE: usize = 300;

fn dims(p: &Primitive) -> Vec<f32> {
    match p.shape {
        Shape::Sphere { radius } => vec![radius],
        Shape::Cylinder { radius, height } => vec![radius, height],
        Shape::Box { size } => {
            let (a, b) = if size[0] <= size[1] {
                (size[0], size[1])
            } else {
                (size[1], size[0])
            };
            vec![a, b, size[2]]
        }
    }
}

/// One frame segmented by one configuration: its matches and the time it took (ms).
type FrameRuns = (Vec<Match>, f64);

/// Matches the fits of a frame to the true objects through the pixels: each visible object
/// goes with the fit that took most of its pixels.
pub fn match_fits(frame: &Frame, truth: &ObjectSet, fits: &[Fit], segment_of: &[u8]) -> Vec<Match> {
    let nobj = truth.len();
    let mut visible = vec![0usize; nobj];
    let mut votes = vec![vec![0usize; fits.len()]; nobj];
    for (i, &t) in frame.truth.iter().enumerate() {
        if (t as usize) < nobj {
            visible[t as usize] += 1;
            let s = segment_of[i];
            if s != NO_SEGMENT && (s as usize) < fits.len() {
                votes[t as usize][s as usize] += 1;
            }
        }
    }
    let mut out = Vec::new();
    for o in 0..nobj {
        if visible[o] < MIN_VISIBLE {
            continue;
        }
        let best = votes[o]
            .iter()
            .enumerate()
            .max_by_key(|(_, v)| **v)
            .filter(|(_, v)| **v > 0)
            .map(|(i, _)| i);
        let tp = truth.get(o).primitive(0);
        let mut m = Match {
            object: o,
            visible: visible[o],
            kind: None,
            centre_error: None,
            dim_errors: Vec::new(),
        };
        if let Some(f) = best {
            let fit = &fits[f];
            m.kind = Some(fit.kind);
            if fit.kind == kind_of(&tp.shape) {
                m.centre_error = Some(
                    (fit.primitive.pose.translation.vector - tp.pose.translation.vector).norm(),
                );
                m.dim_errors = dims(&fit.primitive)
                    .iter()
                    .zip(dims(&tp))
                    .map(|(a, b)| (a - b).abs())
                    .collect();
            }
        }
        out.push(m);
    }
    out
}

/// The summary figures of the perception report for one configuration.
#[derive(Clone, Debug, Default)]
pub struct Figures {
    /// Visible object observations.
    pub observations: usize,
    /// Share with the right type.
    pub type_right: f64,
    /// Median centre error (m).
    pub median_centre: f64,
    /// Median dimension error (m).
    pub median_dim: f64,
    /// Share of observations whose type differs from the object's most frequent type.
    pub flip_rate: f64,
    /// Median segmentation time per frame (ms).
    pub median_ms: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Figures over many frames: `per_object[(scene, object)]` lists the types seen in its draws.
pub fn figures(
    matches: &[(usize, Match)],
    truth_kinds: &dyn Fn(usize, usize) -> Kind,
    ms: &[f64],
) -> Figures {
    let mut f = Figures {
        observations: matches.len(),
        ..Default::default()
    };
    if matches.is_empty() {
        return f;
    }
    let right = matches
        .iter()
        .filter(|(s, m)| m.kind == Some(truth_kinds(*s, m.object)))
        .count();
    f.type_right = right as f64 / matches.len() as f64;
    f.median_centre = median(
        matches
            .iter()
            .filter_map(|(_, m)| m.centre_error.map(|x| x as f64))
            .collect(),
    );
    f.median_dim = median(
        matches
            .iter()
            .flat_map(|(_, m)| m.dim_errors.iter().map(|&x| x as f64))
            .collect(),
    );
    let mut by: std::collections::BTreeMap<(usize, usize), Vec<Option<Kind>>> = Default::default();
    for (s, m) in matches {
        by.entry((*s, m.object)).or_default().push(m.kind);
    }
    let mut flips = 0;
    let mut total = 0;
    for kinds in by.values() {
        let mut counts: Vec<(Option<Kind>, usize)> = Vec::new();
        for k in kinds {
            match counts.iter_mut().find(|(c, _)| c == k) {
                Some(e) => e.1 += 1,
                None => counts.push((*k, 1)),
            }
        }
        let modal = counts.iter().map(|c| c.1).max().unwrap_or(0);
        flips += kinds.len() - modal;
        total += kinds.len();
    }
    f.flip_rate = if total > 0 {
        flips as f64 / total as f64
    } else {
        0.0
    };
    f.median_ms = median(ms.to_vec());
    f
}

/// The configurations the report compares: gpmp's, the thesis's plain Algorithm 2, gpmp's with
/// the edge-preserving normal window (measured worse, so not the default), and gpmp's with each
/// of its other improvements taken out in turn.
pub fn report_configs() -> Vec<(&'static str, SegmentConfig)> {
    let full = SegmentConfig::default();
    vec![
        ("gpmp", full),
        ("plain Algorithm 2", SegmentConfig::plain()),
        (
            "gpmp with edge-preserving normals",
            SegmentConfig {
                normals: gpmp_core::perception::cloud::NormalConfig::default(),
                ..full
            },
        ),
        (
            "without sensor-model inliers",
            SegmentConfig {
                sensor_inliers: false,
                ..full
            },
        ),
        (
            "without local sampling",
            SegmentConfig {
                local_sampling: false,
                ..full
            },
        ),
        (
            "without table constraints",
            SegmentConfig {
                constrained: false,
                ..full
            },
        ),
        (
            "without the seen-through check",
            SegmentConfig {
                max_seen_through: 1.0,
                ..full
            },
        ),
    ]
}

/// Renders each study scene `draws` times with noise and segments every frame with every
/// configuration. Returns the figures per configuration, in order.
pub fn run_report(
    configs: &[(&'static str, SegmentConfig)],
    scenes: &[(usize, crate::world::scene::Scene)],
    draws: usize,
    seed: u64,
    jobs: usize,
    progress: &indicatif::ProgressBar,
) -> Vec<Figures> {
    use rand::SeedableRng;
    let work: Vec<(usize, usize)> = (0..scenes.len())
        .flat_map(|s| (0..draws).map(move |d| (s, d)))
        .collect();
    let model = gpmp_core::belief::sensor::SensorModel::default();
    // In job order, so the figures do not depend on which thread ran what.
    let rows: Vec<(usize, Vec<FrameRuns>)> = crate::studies::pool::par_map(
        &work,
        jobs,
        || Buffers::new(640, 480),
        |bufs, &(s, d)| {
            let (_, scene) = &scenes[s];
            let truth = scene.object_set();
            let cam = crate::world::render::full_camera(scene);
            let mut rng =
                rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ ((s as u64) << 20) ^ d as u64);
            let frame = crate::world::render::render(scene, &truth, &cam, Some(&mut rng), &model);
            let df = DepthFrame {
                depth: &frame.depth,
                camera: frame.camera,
                scale: 0.001,
                free_to: &[],
            };
            let mut per = Vec::new();
            for (_, cfg) in configs {
                let t0 = std::time::Instant::now();
                // Every configuration samples from the same stream.
                let mut srng = rand_chacha::ChaCha8Rng::seed_from_u64(
                    seed ^ 0x5eed ^ ((s as u64) << 20) ^ d as u64,
                );
                let got = bufs.segment(&df, cfg, &mut srng);
                let ms = t0.elapsed().as_secs_f64() * 1e3;
                let fits = got.map(|g| g.0).unwrap_or_default();
                per.push((match_fits(&frame, &truth, &fits, &bufs.segment_of), ms));
            }
            progress.inc(1);
            (s, per)
        },
    );
    let kind_of_truth = |s: usize, o: usize| kind_of(&scenes[s].1.objects[o].primitive.shape);
    (0..configs.len())
        .map(|c| {
            let matches: Vec<(usize, Match)> = rows
                .iter()
                .flat_map(|(s, per)| per[c].0.iter().map(move |m| (*s, m.clone())))
                .collect();
            let ms: Vec<f64> = rows.iter().map(|(_, per)| per[c].1).collect();
            figures(&matches, &kind_of_truth, &ms)
        })
        .collect()
}
