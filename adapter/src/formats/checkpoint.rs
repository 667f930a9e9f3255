//! The task's state on disk, so a stopped or killed adapter resumes without forgetting what it
//! has seen: the belief, the known objects, the actions done, the action in flight, and the
//! frame the belief was last updated with. Written atomically: the frame and the state go to
//! temporary files that are synced and renamed into place, the state last, so a crash at any
//! point leaves the previous checkpoint or the new one, never a mix.
//!
//! A checkpoint names what it was computed for ([`ComputedFor`]: the axes and their limits,
//! home, the workspace's grid, the camera, the task) and is loaded only by a run configured
//! the same, with the first difference named; the path of the action in flight is checked
//! against the axes (one finite value per axis per sample, within its limits) — nothing is
//! commanded that was not computed for this robot.

use std::cell::Cell;
use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use gpmp_core::belief::grid::GridSpec;
use gpmp_core::belief::Belief;
use gpmp_core::canopen::joint_guard::JointLimit;
use gpmp_core::geometry::math::Vec3;
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::perception::update::JawsClosed;
use serde::{Deserialize, Serialize};

use gpmp_core::capacity::CELLS;

/// Format version of `state.json`.
pub const VERSION: u32 = 2;

/// What a checkpoint was computed for: a run resumes it only when its config gives the same.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ComputedFor {
    /// Each axis's limits, as (lower, upper, speed), axis order (the arm's joints, then the
    /// gripper).
    pub axes: Vec<[f32; 3]>,
    /// Home (rad, one per joint).
    pub home: Vec<f32>,
    /// The belief's grid.
    pub grid: GridSpec,
    /// The camera: width, height, fx, fy, cx, cy; then its pose x, y, z, qx, qy, qz, qw.
    pub camera: [f32; 13],
    /// The task: kind, e_s, fit margin, β, V_max_unknown.
    pub task: (String, f32, f32, f32, u32),
}

impl ComputedFor {
    /// What a run of `setup` computes for.
    pub fn of(setup: &crate::formats::config::Setup) -> Self {
        let k = setup.camera.intrinsics;
        let p = setup.file.camera.pose;
        let t = &setup.file.task;
        Self {
            axes: setup
                .axes
                .iter()
                .map(|a| [a.limit.lower, a.limit.upper, a.limit.velocity])
                .collect(),
            home: setup.arm.home[..setup.arm.chain.dof()].to_vec(),
            grid: setup.grid,
            camera: [
                k.width as f32,
                k.height as f32,
                k.fx,
                k.fy,
                k.cx,
                k.cy,
                p[0],
                p[1],
                p[2],
                p[3],
                p[4],
                p[5],
                p[6],
            ],
            task: (
                t.kind.clone(),
                t.separation,
                t.fit_margin,
                t.beta,
                t.max_unknown,
            ),
        }
    }

    /// The first way `other` (this run's) differs from this (the checkpoint's), named.
    pub fn check(&self, other: &ComputedFor) -> Result<()> {
        if self.axes.len() != other.axes.len() {
            bail!(
                "it was computed for {} axes, this robot has {}",
                self.axes.len(),
                other.axes.len()
            );
        }
        for (i, (a, b)) in self.axes.iter().zip(&other.axes).enumerate() {
            if a != b {
                bail!(
                    "axis {i}: it was computed for limits {:?} (lower, upper, speed), this robot's are {:?}",
                    a,
                    b
                );
            }
        }
        if self.home != other.home {
            bail!(
                "it was computed for home {:?}, this robot's is {:?}",
                self.home,
                other.home
            );
        }
        if self.grid != other.grid {
            bail!(
                "it was computed for the grid {:?}, this workspace's is {:?}",
                self.grid,
                other.grid
            );
        }
        if self.camera != other.camera {
            bail!(
                "it was computed for the camera {:?} (size, intrinsics, pose), this one is {:?}",
                self.camera,
                other.camera
            );
        }
        if self.task != other.task {
            bail!(
                "it was computed for the task {:?}, this run's is {:?}",
                self.task,
                other.task
            );
        }
        Ok(())
    }
}

/// A path's samples against the axes: one finite value per axis, within its limits (to
/// `slack`); the first sample that is not, named.
pub fn check_path(path: &[Vec<f32>], axes: &[JointLimit], slack: f32) -> Result<()> {
    for (k, row) in path.iter().enumerate() {
        if row.len() != axes.len() {
            bail!(
                "sample {k} of the path in flight has {} values for {} axes",
                row.len(),
                axes.len()
            );
        }
        for (i, (&v, l)) in row.iter().zip(axes).enumerate() {
            if !(v.is_finite() && v >= l.lower - slack && v <= l.upper + slack) {
                bail!(
                    "sample {k} of the path in flight: axis {i} at {v}, outside {}..{}",
                    l.lower,
                    l.upper
                );
            }
        }
    }
    Ok(())
}

/// The action being carried out when the checkpoint was written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InFlight {
    /// The object picked.
    pub object: usize,
    /// Where it was to be put down.
    pub placed: Object,
    /// Its trajectory, one position per axis and cycle: after a kill, the way back home.
    pub path: Vec<Vec<f32>>,
    /// Once the motion has ended: whether the gripper held the object. `None`: the motion
    /// had not ended (a restart goes back along the path, undoing it).
    pub executed: Option<bool>,
    /// Once the motion has ended with the object held: what the jaws closed on.
    #[serde(default)]
    pub closed_on: Option<ClosedOn>,
}

/// What the jaws closed on, as the checkpoint stores it (see
/// [`JawsClosed`](gpmp_core::perception::update::JawsClosed)).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosedOn {
    /// The jaws' closing axis in the world (unit).
    pub axis: [f32; 3],
    /// The width between the jaws where they stopped (m).
    pub width: f32,
}

impl ClosedOn {
    /// The stored record of `j`.
    pub fn of(j: &JawsClosed) -> Self {
        Self {
            axis: [j.axis.x, j.axis.y, j.axis.z],
            width: j.width,
        }
    }

    /// The record as the state update takes it: a unit, finite axis and a finite positive
    /// width, else the reason.
    pub fn jaws(&self) -> Result<JawsClosed> {
        let axis = Vec3::from(self.axis);
        let n = axis.norm();
        if !(n.is_finite() && (n - 1.0).abs() <= 1e-3) {
            bail!("the jaws' axis {:?} is not a unit vector", self.axis);
        }
        if !(self.width.is_finite() && self.width > 0.0) {
            bail!("the jaws closed at {} m, not a width", self.width);
        }
        Ok(JawsClosed {
            axis: axis / n,
            width: self.width,
        })
    }
}

/// `state.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// [`VERSION`].
    pub version: u32,
    /// Actions done.
    pub actions: u32,
    /// The belief's grid.
    pub grid: GridSpec,
    /// The belief's labels, run-length coded: (label, count) pairs, x fastest.
    pub labels: Vec<(u8, u32)>,
    /// The known objects.
    pub known: ObjectSet,
    /// The action in flight, if one was.
    pub in_flight: Option<InFlight>,
    /// The frame file (in the same directory), its size and scale.
    pub frame_file: String,
    /// Frame width (px).
    pub width: u32,
    /// Frame height (px).
    pub height: u32,
    /// Metres per depth unit.
    pub depth_scale: f32,
    /// What it was computed for.
    pub computed_for: ComputedFor,
}

/// Run-length codes labels.
pub fn encode_labels(labels: &[u8]) -> Vec<(u8, u32)> {
    let mut out: Vec<(u8, u32)> = Vec::new();
    for &l in labels {
        match out.last_mut() {
            Some((m, n)) if *m == l => *n += 1,
            _ => out.push((l, 1)),
        }
    }
    out
}

/// Decodes run-length coded labels, refusing more than `max` of them.
pub fn decode_labels(runs: &[(u8, u32)], max: usize) -> Result<Vec<u8>> {
    let total: u64 = runs.iter().map(|r| r.1 as u64).sum();
    if total > max as u64 {
        bail!("{total} labels, more than the belief's {max} cells");
    }
    let mut out = Vec::with_capacity(total as usize);
    for &(l, n) in runs {
        out.extend(std::iter::repeat_n(l, n as usize));
    }
    Ok(out)
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .with_context(|| format!("writing {}", path.display()))
}

/// The checkpoint directory.
pub struct Checkpoint {
    dir: PathBuf,
    /// What this run computes for: saved with the state, required of a state loaded.
    computed_for: ComputedFor,
    /// This run's axes, which a path in flight must fit.
    axes: Vec<JointLimit>,
    /// The frame this process last wrote, by its sequence number: a step saves its state
    /// several times with the same frame, which is written once.
    written: Cell<Option<u64>>,
    /// Tells this process's frame files from an earlier one's (a file the state on disk names
    /// is never overwritten).
    session: u64,
}

/// A loaded checkpoint.
pub struct Loaded {
    /// The state.
    pub state: State,
    /// The belief it holds.
    pub belief: Belief<CELLS>,
    /// The frame it was last updated with.
    pub depth: Vec<u16>,
}

/// The frame a checkpoint keeps: the one the belief was last updated with.
#[derive(Clone, Copy, Debug)]
pub struct SavedFrame<'a> {
    /// Numbers the frames the state was updated with (within one process).
    pub id: u64,
    /// Depth values, row-major.
    pub depth: &'a [u16],
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Metres per depth unit.
    pub depth_scale: f32,
}

impl Checkpoint {
    /// The checkpoint of `setup`'s run (its directory created on first save).
    pub fn new(setup: &crate::formats::config::Setup) -> Self {
        Self::at(
            &setup.checkpoint,
            ComputedFor::of(setup),
            setup.axes.iter().map(|a| a.limit).collect(),
        )
    }

    /// The checkpoint in `dir` of a run computing for `computed_for` on `axes`.
    pub fn at(dir: &Path, computed_for: ComputedFor, axes: Vec<JointLimit>) -> Self {
        Self {
            dir: dir.to_path_buf(),
            computed_for,
            axes,
            written: Cell::new(None),
            session: crate::io::frame_ipc::now_ns(),
        }
    }

    fn state_path(&self) -> PathBuf {
        self.dir.join("state.json")
    }

    /// Whether there is a checkpoint to resume.
    pub fn exists(&self) -> bool {
        self.state_path().exists()
    }

    /// Saves the state, with `frame` as the frame it was last updated with; a frame already
    /// saved by this process (the same id) is not written again.
    pub fn save(
        &self,
        actions: u32,
        belief: &Belief<CELLS>,
        known: &ObjectSet,
        in_flight: Option<InFlight>,
        frame: &SavedFrame<'_>,
    ) -> Result<()> {
        let SavedFrame {
            id: frame,
            depth,
            width,
            height,
            depth_scale,
        } = *frame;
        fs::create_dir_all(&self.dir)
            .with_context(|| format!("creating {}", self.dir.display()))?;
        if depth.len() != (width * height) as usize {
            bail!(
                "checkpoint frame: {} values for {width} × {height}",
                depth.len()
            );
        }
        // The frame under a name of its own, so the state now on disk keeps its frame until
        // the new state replaces it.
        let frame_file = format!("frame-{}-{frame}.png", self.session);
        if self.written.get() != Some(frame) {
            let tmp = self.dir.join(format!(".tmp-{frame_file}"));
            crate::formats::depth_png::write(&tmp, width, height, depth)?;
            File::open(&tmp)
                .and_then(|f| f.sync_all())
                .with_context(|| format!("syncing {}", tmp.display()))?;
            fs::rename(&tmp, self.dir.join(&frame_file)).context("checkpoint frame")?;
            self.written.set(Some(frame));
        }
        let state = State {
            version: VERSION,
            actions,
            grid: *belief.grid(),
            labels: encode_labels(belief.labels()),
            known: known.clone(),
            in_flight,
            frame_file: frame_file.clone(),
            width,
            height,
            depth_scale,
            computed_for: self.computed_for.clone(),
        };
        let json = serde_json::to_vec(&state).context("checkpoint state")?;
        let tmp = self.dir.join("state.json.tmp");
        write_synced(&tmp, &json)?;
        fs::rename(&tmp, self.state_path()).context("checkpoint state")?;
        // The directory entry itself.
        if let Ok(d) = File::open(&self.dir) {
            let _ = d.sync_all();
        }
        // Frames no state names any more.
        if let Ok(entries) = fs::read_dir(&self.dir) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().to_string();
                if name.starts_with("frame-") && name != frame_file {
                    let _ = fs::remove_file(e.path());
                }
            }
        }
        Ok(())
    }

    /// Loads the checkpoint, checking it whole.
    pub fn load(&self) -> Result<Loaded> {
        let path = self.state_path();
        let text = fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        let (state, belief) = self.decode(&text, &path)?;
        let fpath = self.dir.join(&state.frame_file);
        let img = crate::formats::depth_png::read(&fpath)?;
        if img.width != state.width || img.height != state.height {
            bail!(
                "{}: {} × {}, the state says {} × {}",
                fpath.display(),
                img.width,
                img.height,
                state.width,
                state.height
            );
        }
        Ok(Loaded {
            state,
            belief,
            depth: img.data,
        })
    }

    /// The state in `text` (the contents of `path`, named in the errors) and its belief,
    /// checked against this run: its version, what it was computed for, the action in flight
    /// (its path within this run's axes, its object one of the state's, what the jaws closed
    /// on), its belief's labels, and a frame file inside the checkpoint directory.
    pub fn decode(&self, text: &[u8], path: &Path) -> Result<(State, Belief<CELLS>)> {
        let state: State = serde_json::from_slice(text)
            .with_context(|| format!("{}: not a gpmp checkpoint", path.display()))?;
        if state.version != VERSION {
            bail!(
                "{}: checkpoint version {}, this adapter reads {VERSION}",
                path.display(),
                state.version
            );
        }
        state
            .computed_for
            .check(&self.computed_for)
            .with_context(|| format!("{}: not this robot's checkpoint", path.display()))?;
        if let Some(f) = &state.in_flight {
            check_path(&f.path, &self.axes, 1e-3).with_context(|| format!("{}", path.display()))?;
            if f.object >= state.known.len() {
                bail!(
                    "{}: the action in flight picks object {} of {}",
                    path.display(),
                    f.object,
                    state.known.len()
                );
            }
            if let Some(c) = &f.closed_on {
                c.jaws().with_context(|| {
                    format!("{}: what the jaws closed on in flight", path.display())
                })?;
            }
        }
        let labels = decode_labels(&state.labels, CELLS)?;
        let belief = Belief::<CELLS>::from_labels(state.grid, &labels, state.known.len())
            .with_context(|| format!("{}: belief", path.display()))?;
        if state.frame_file.contains('/') || state.frame_file.contains("..") {
            bail!(
                "{}: frame file '{}' is not in the checkpoint directory",
                path.display(),
                state.frame_file
            );
        }
        Ok((state, belief))
    }

    /// Removes the checkpoint (the task is complete).
    pub fn clear(&self) -> Result<()> {
        if self.dir.exists() {
            for e in fs::read_dir(&self.dir)?.flatten() {
                let name = e.file_name().to_string_lossy().to_string();
                if name == "state.json" || name.starts_with("frame-") {
                    fs::remove_file(e.path())?;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gpmp_core::geometry::math::{Point3, Pose};
    use gpmp_core::geometry::primitive::{Primitive, Shape};

    #[test]
    fn a_saved_checkpoint_loads_back_the_same_state() {
        let dir = std::env::temp_dir().join(format!("gpmp-ckpt-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let grid = GridSpec::new(Point3::origin(), [10, 10, 5], 0.02).unwrap();
        let mut belief = Belief::<CELLS>::unseen(grid).unwrap();
        for i in 0..200 {
            belief.mark_seen(i);
        }
        let mut known = ObjectSet::new();
        let o = Object::single(Primitive::new(
            Shape::Box { size: [0.05; 3] },
            Pose::translation(0.1, 0.1, 0.025),
        ));
        known.push(o.clone()).unwrap();
        belief.stamp(0, &o);
        let depth: Vec<u16> = (0..12).map(|i| i * 100).collect();
        let computed_for = ComputedFor {
            axes: vec![[-1.0, 1.0, 1.0], [0.0, 0.14, 0.1]],
            home: vec![0.0],
            grid,
            camera: [
                4.0, 3.0, 2.0, 2.0, 1.5, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
            ],
            task: ("singulation".into(), 0.05, 0.01, 1.0, 5),
        };
        let axes = vec![
            JointLimit {
                lower: -1.0,
                upper: 1.0,
                velocity: 1.0,
            },
            JointLimit {
                lower: 0.0,
                upper: 0.14,
                velocity: 0.1,
            },
        ];
        let c = Checkpoint::at(&dir, computed_for.clone(), axes.clone());
        assert!(!c.exists());
        let flight = Some(InFlight {
            object: 0,
            placed: o.translated(&gpmp_core::geometry::math::Vec3::new(0.05, 0.0, 0.0)),
            path: vec![vec![0.0, 0.1], vec![0.01, 0.1]],
            executed: Some(true),
            closed_on: Some(ClosedOn {
                axis: [0.0, 1.0, 0.0],
                width: 0.052,
            }),
        });
        let frame = |id| SavedFrame {
            id,
            depth: &depth,
            width: 4,
            height: 3,
            depth_scale: 0.001,
        };
        c.save(3, &belief, &known, flight.clone(), &frame(1))
            .unwrap();
        // A second save replaces the first whole and leaves one frame.
        c.save(4, &belief, &known, flight.clone(), &frame(2))
            .unwrap();
        let l = c.load().unwrap();
        assert_eq!(l.state.actions, 4);
        assert_eq!(l.belief, belief);
        assert_eq!(l.state.known, known);
        assert_eq!(l.state.in_flight, flight);
        assert_eq!(l.depth, depth);
        let frames = fs::read_dir(&dir)
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .starts_with("frame-")
            })
            .count();
        assert_eq!(frames, 1);
        // Another robot, camera or task does not load it: the difference is named.
        let mut other = computed_for.clone();
        other.axes[0][1] = 2.0;
        let e = format!(
            "{:#}",
            Checkpoint::at(&dir, other, axes.clone())
                .load()
                .err()
                .unwrap()
        );
        assert!(
            e.contains("not this robot's") && e.contains("axis 0"),
            "{e}"
        );
        let mut other = computed_for.clone();
        other.task.1 = 0.06;
        let e = format!(
            "{:#}",
            Checkpoint::at(&dir, other, axes.clone())
                .load()
                .err()
                .unwrap()
        );
        assert!(e.contains("task"), "{e}");
        // A path in flight with a short row, or outside the limits, is refused.
        for path in [
            vec![vec![0.0]],
            vec![vec![0.0, 0.5]],
            vec![vec![f32::NAN, 0.1]],
        ] {
            let nan = path[0][0].is_nan();
            let bad = Some(InFlight {
                path,
                ..flight.clone().unwrap()
            });
            c.save(5, &belief, &known, bad, &frame(3)).unwrap();
            let e = format!("{:#}", c.load().err().unwrap());
            // JSON has no NaN: it is written null, which no number parses from.
            let why = if nan {
                "not a gpmp checkpoint"
            } else {
                "path in flight"
            };
            assert!(e.contains(why), "{e}");
        }
        assert!(check_path(&[vec![f32::NAN, 0.1]], &axes, 1e-3).is_err());
        // What the jaws closed on must be a unit axis and a positive width.
        for (axis, width, why) in [
            ([0.0, 2.0, 0.0], 0.05, "not a unit vector"),
            ([0.0, 0.0, 0.0], 0.05, "not a unit vector"),
            ([0.0, 1.0, 0.0], -0.01, "not a width"),
            ([0.0, 1.0, 0.0], 0.0, "not a width"),
        ] {
            let bad = Some(InFlight {
                closed_on: Some(ClosedOn { axis, width }),
                ..flight.clone().unwrap()
            });
            c.save(5, &belief, &known, bad, &frame(3)).unwrap();
            let e = format!("{:#}", c.load().err().unwrap());
            assert!(e.contains("jaws closed on") && e.contains(why), "{e}");
        }
        // A checkpoint written without the record loads, with none.
        let none = Some(InFlight {
            closed_on: None,
            ..flight.clone().unwrap()
        });
        c.save(5, &belief, &known, none.clone(), &frame(3)).unwrap();
        let text = fs::read_to_string(c.state_path()).unwrap();
        let field = ",\"closed_on\":null";
        assert!(text.contains(field), "{text}");
        fs::write(c.state_path(), text.replace(field, "")).unwrap();
        assert_eq!(c.load().unwrap().state.in_flight, none);
        // A damaged state is refused with a reason, not half-loaded.
        fs::write(dir.join("state.json"), b"{\"version\": 1, \"actions\": ").unwrap();
        let e = c.load().err().unwrap().to_string();
        assert!(e.contains("not a gpmp checkpoint"), "{e}");
        c.clear().unwrap();
        assert!(!c.exists());
        let _ = fs::remove_dir_all(&dir);
    }

    /// A state whose grid, objects or tracks were damaged after it was written is refused
    /// with the reason, never loaded into a belief or a set that would panic later.
    #[test]
    fn a_checkpoint_with_a_bad_grid_object_or_track_is_refused() {
        let dir = std::env::temp_dir().join(format!("gpmp-ckpt-bad-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let grid = GridSpec::new(Point3::origin(), [10, 10, 5], 0.02).unwrap();
        let mut belief = Belief::<CELLS>::unseen(grid).unwrap();
        let mut known = ObjectSet::new();
        for x in [0.05, 0.12] {
            let o = Object::single(Primitive::new(
                Shape::Box { size: [0.05; 3] },
                Pose::translation(x, 0.1, 0.025),
            ));
            belief.stamp(known.push(o.clone()).unwrap(), &o);
        }
        let computed_for = ComputedFor {
            axes: vec![[-1.0, 1.0, 1.0]],
            home: vec![0.0],
            grid,
            camera: [
                4.0, 3.0, 2.0, 2.0, 1.5, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
            ],
            task: ("singulation".into(), 0.05, 0.01, 1.0, 5),
        };
        let axes = vec![JointLimit {
            lower: -1.0,
            upper: 1.0,
            velocity: 1.0,
        }];
        let c = Checkpoint::at(&dir, computed_for, axes);
        let depth = vec![500u16; 12];
        let frame = SavedFrame {
            id: 1,
            depth: &depth,
            width: 4,
            height: 3,
            depth_scale: 0.001,
        };
        c.save(1, &belief, &known, None, &frame).unwrap();
        let good: serde_json::Value =
            serde_json::from_slice(&fs::read(c.state_path()).unwrap()).unwrap();
        type Damage = fn(&mut serde_json::Value);
        let damage: [(&str, Damage); 6] = [
            ("tracks", |s| s["known"]["tracks"] = serde_json::json!([0])),
            ("given twice", |s| {
                s["known"]["tracks"] = serde_json::json!([1, 1])
            }),
            ("voxel", |s| s["grid"]["voxel"] = serde_json::json!(0.0)),
            ("voxels", |s| {
                s["grid"]["dims"] = serde_json::json!([65535, 65535, 2])
            }),
            ("at least one primitive", |s| {
                s["known"]["objects"][1]["parts"] = serde_json::json!([])
            }),
            ("finite positive length", |s| {
                let text = s["known"]["objects"][0]
                    .to_string()
                    .replace("0.05", "-0.05");
                s["known"]["objects"][0] = serde_json::from_str(&text).unwrap();
            }),
        ];
        for (says, f) in damage {
            let mut bad = good.clone();
            f(&mut bad);
            fs::write(c.state_path(), serde_json::to_vec(&bad).unwrap()).unwrap();
            let e = format!("{:#}", c.load().err().unwrap());
            assert!(e.contains(says), "{says}: {e}");
        }
        fs::write(c.state_path(), serde_json::to_vec(&good).unwrap()).unwrap();
        assert_eq!(c.load().unwrap().state.known, known);
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn labels_round_trip_through_their_run_length_code() {
        let labels = [0u8, 0, 1, 1, 1, 5, 0, 0];
        let runs = encode_labels(&labels);
        assert_eq!(runs, vec![(0, 2), (1, 3), (5, 1), (0, 2)]);
        assert_eq!(decode_labels(&runs, 8).unwrap(), labels);
        assert!(decode_labels(&[(0, u32::MAX)], 8).is_err());
    }
}
