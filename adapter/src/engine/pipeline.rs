//! Algorithm 1 on the robot, one step at a time, on core: the first view (segmentation, the
//! belief), the next action (selection by the task's reward, then the first the arm can carry
//! out), and the update after it (Algorithm 3 with what the robot did). No I/O: the runner
//! brings the frames and takes the trajectories.

use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use gpmp_core::belief::camera::Camera;
use gpmp_core::belief::Belief;
use gpmp_core::geometry::math::Point3;
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::motion::collision::{capsules, Capsule, MAX_CAPSULES};
use gpmp_core::motion::pickplace::{PickPlacePlan, PlanScratch};
use gpmp_core::perception::cloud::DepthFrame;
use gpmp_core::perception::free_space::belief_from_depth;
use gpmp_core::perception::segment::{objects_of, SegmentConfig};
use gpmp_core::perception::self_filter::clear_robot_pixels;
use gpmp_core::perception::update::{Acted, Observation, UpdateConfig, UpdateReport};
use gpmp_core::plan::select::{scored_actions, Action, PlannerConfig, Scratch};
use gpmp_core::task::singulation::Singulation;
use gpmp_core::task::Task;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::cmd::segment::Buffers;
use crate::formats::config::Setup;
use crate::io::frame_ipc::Frame;
use gpmp_core::capacity::CELLS;
use gpmp_core::capacity::RAYS;

/// Nodes per RRT tree.
pub const TREE: usize = 4096;
/// Actions tried, best first, before a step gives up.
pub const MAX_TRIES: usize = 60;
/// Margin round the arm's capsules when its pixels are cleared (m).
const SELF_FILTER_MARGIN: f32 = 0.02;

/// A depth image the pipeline looks at: in shared memory as received, or owned (restored
/// from a checkpoint, or copied to clear the arm's pixels).
pub enum Depth {
    /// A received frame, read in place.
    Shared(Frame),
    /// An owned copy.
    Owned {
        /// The values.
        depth: Vec<u16>,
        /// Metres per unit.
        scale: f32,
        /// Where the arm's pixels were cleared: free space seen up to the arm
        /// ([`DepthFrame::free_to`]); empty if none.
        free_to: Vec<u16>,
    },
}

impl Depth {
    /// The values.
    pub fn values(&self) -> &[u16] {
        match self {
            Depth::Shared(f) => f.depth(),
            Depth::Owned { depth, .. } => depth,
        }
    }

    /// Free space seen without a return ([`DepthFrame::free_to`]).
    pub fn free_to(&self) -> &[u16] {
        match self {
            Depth::Shared(_) => &[],
            Depth::Owned { free_to, .. } => free_to,
        }
    }

    /// As core's frame, from `camera`.
    pub fn frame(&self, camera: Camera) -> DepthFrame<'_> {
        DepthFrame {
            depth: self.values(),
            camera,
            scale: self.scale(),
            free_to: self.free_to(),
        }
    }

    /// Metres per unit.
    pub fn scale(&self) -> f32 {
        match self {
            Depth::Shared(f) => f.header().depth_scale,
            Depth::Owned { scale, .. } => *scale,
        }
    }
}

/// The next action, planned.
pub struct Planned {
    /// The action.
    pub action: Action,
    /// Its arm motion.
    pub plan: PickPlacePlan,
    /// Predicted reward.
    pub reward: f32,
    /// Actions tried.
    pub tried: usize,
    /// Time to select (rank) the actions (ms).
    pub select_ms: f64,
    /// Time to plan the motion (ms).
    pub plan_ms: f64,
}

/// The planner's state and working memory.
pub struct Pipeline {
    /// The depth camera.
    pub camera: Camera,
    planner_camera: Camera,
    /// The task.
    pub task: Singulation,
    planner: PlannerConfig,
    update_cfg: UpdateConfig,
    arm: gpmp_core::motion::pickplace::ArmSetup,
    /// The belief x̃.
    pub belief: Box<Belief<CELLS>>,
    /// The known objects.
    pub known: ObjectSet,
    bufs: Buffers,
    scratch: Box<Scratch<CELLS, RAYS>>,
    motion: Box<PlanScratch<CELLS, TREE>>,
    seed: u64,
    /// Actions executed.
    pub actions: u32,
    prev: Option<Depth>,
    /// Frames the state has been built or updated from (numbers the last one).
    frames: u64,
}

impl Pipeline {
    /// The pipeline of a checked setup, with an empty (unseen) belief.
    pub fn new(setup: &Setup) -> Result<Self> {
        let k = setup.camera.intrinsics;
        Ok(Self {
            camera: setup.camera,
            planner_camera: setup.planner_camera,
            task: setup.task,
            // Perceived fits: never put an object down over its own cells next to unseen space.
            planner: PlannerConfig {
                own_cells_clearance: Some(2),
                ..PlannerConfig::default()
            },
            update_cfg: UpdateConfig::default(),
            arm: setup.arm.clone(),
            belief: Box::new(Belief::unseen(setup.grid).context("workspace")?),
            known: ObjectSet::new(),
            bufs: Buffers::new(k.width as usize, k.height as usize),
            scratch: Box::new(Scratch::new()),
            motion: Box::new(PlanScratch::new()),
            seed: setup.file.task.seed,
            actions: 0,
            prev: None,
            frames: 0,
        })
    }

    /// The random stream of step `step`: the same whatever happened before (a restarted run
    /// replays its steps).
    fn rng(&self, step: u32, what: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(
            self.seed ^ (step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ what,
        )
    }

    /// The last frame the state was built or updated from, and its number.
    pub fn last_depth(&self) -> Option<(u64, &Depth)> {
        self.prev.as_ref().map(|d| (self.frames, d))
    }

    /// The arm's capsules at `q`.
    fn arm_capsules(&self, q: &[f32]) -> Vec<Capsule> {
        let mut caps = [Capsule {
            a: Point3::origin(),
            b: Point3::origin(),
            radius: 0.0,
        }; MAX_CAPSULES];
        let dof = self.arm.chain.dof();
        let n = capsules(
            &self.arm.chain,
            &self.arm.shape,
            &q[..dof.min(q.len())],
            &mut caps,
        );
        caps[..n].to_vec()
    }

    /// Whether any part of the arm at `q` may show in the camera's image: the image
    /// rectangle of some capsule's box is not empty (conservative: the whole image when the
    /// box reaches behind the camera).
    pub fn arm_in_view(&self, q: &[f32]) -> bool {
        self.in_view(&self.arm_capsules(q))
    }

    fn in_view(&self, capsules: &[Capsule]) -> bool {
        capsules
            .iter()
            .any(|c| !self.camera.rect_of(&c.aabb(0.0)).is_empty())
    }

    /// A received frame made ready to look at: read in place, or, when the arm at `q` may be
    /// in view, copied with the arm's pixels cleared.
    pub fn prepare(&self, frame: Frame, q: &[f32]) -> Result<Depth> {
        let capsules = self.arm_capsules(q);
        if !self.in_view(&capsules) {
            return Ok(Depth::Shared(frame));
        }
        let scale = frame.header().depth_scale;
        let mut depth = frame.depth().to_vec();
        let mut free_to = vec![0; depth.len()];
        clear_robot_pixels(
            &self.camera,
            &mut depth,
            scale,
            &capsules,
            SELF_FILTER_MARGIN,
            &mut free_to,
        )
        .context("self-filter")?;
        Ok(Depth::Owned {
            depth,
            scale,
            free_to,
        })
    }

    /// The first view (Algorithm 2 and the belief of 3.3): returns the objects found.
    pub fn first_view(&mut self, depth: Depth) -> Result<usize> {
        let mut rng = self.rng(0, 0x5e9);
        let df = depth.frame(self.camera);
        let (fits, _) = self
            .bufs
            .segment(&df, &SegmentConfig::default(), &mut rng)
            .context("segmentation")?;
        let fits = objects_of(&fits);
        let belief = belief_from_depth::<CELLS>(&df, &self.bufs.mask, *self.belief.grid(), &fits)
            .context("belief")?;
        let mut known = ObjectSet::new();
        for f in &fits {
            known
                .push(Object::single(f.primitive))
                .map_err(|_| anyhow!("more fits than the object set holds"))?;
        }
        *self.belief = belief;
        self.known = known;
        self.prev = Some(depth);
        self.frames += 1;
        Ok(self.known.len())
    }

    /// Restores a checkpointed state: belief, objects, actions done and the frame they were
    /// last updated with.
    pub fn restore(
        &mut self,
        belief: Belief<CELLS>,
        known: ObjectSet,
        actions: u32,
        depth: Depth,
    ) -> Result<()> {
        if depth.values().len() != self.camera.pixels() {
            return Err(anyhow!(
                "checkpoint frame of {} pixels for a {}-pixel camera",
                depth.values().len(),
                self.camera.pixels()
            ));
        }
        *self.belief = belief;
        self.known = known;
        self.actions = actions;
        self.prev = Some(depth);
        self.frames += 1;
        Ok(())
    }

    /// Algorithm 3 after an action (or after a pause, `acted` = `None`): the new frame
    /// against the last.
    pub fn update(&mut self, cur: Depth, acted: Option<&Acted>) -> Result<UpdateReport> {
        let prev = self
            .prev
            .take()
            .ok_or_else(|| anyhow!("no earlier frame to update from"))?;
        let mut rng = self.rng(self.actions, 0x0bd);
        let cam = self.camera;
        let report = self
            .bufs
            .update_state(
                &Observation {
                    before: prev.frame(cam),
                    after: cur.frame(cam),
                    acted,
                },
                &mut self.known,
                &mut self.belief,
                &self.update_cfg,
                &mut rng,
            )
            .context("state update");
        // On failure the last frame stays the reference.
        self.prev = Some(if report.is_ok() {
            self.frames += 1;
            cur
        } else {
            prev
        });
        report
    }

    /// Whether the task is complete on the belief.
    pub fn complete(&self) -> bool {
        self.task.is_complete(&self.belief, &self.known)
    }

    /// The next action: every action ranked by the task's reward (ties in random order), then
    /// the first the arm can carry out. `None`: none can.
    pub fn plan_next(&mut self) -> Result<Option<Planned>> {
        let mut rng = self.rng(self.actions + 1, 0xac7);
        let t0 = Instant::now();
        let mut scored = Vec::new();
        scored_actions(
            &self.belief,
            &self.known,
            &self.planner_camera,
            &self.task,
            &self.planner,
            &mut self.scratch,
            &mut scored,
        )
        .context("action selection")?;
        scored.shuffle(&mut rng);
        gpmp_core::plan::rank::best_first(&mut scored);
        let select_ms = t0.elapsed().as_secs_f64() * 1e3;
        let ranked: Vec<Action> = scored.iter().map(|s| s.action).collect();
        let t1 = Instant::now();
        let (found, tries) = gpmp_core::motion::first_feasible::plan_first(
            &self.arm,
            &self.belief,
            &self.known,
            &ranked,
            MAX_TRIES,
            &mut rng,
            &mut self.motion,
        );
        let plan_ms = t1.elapsed().as_secs_f64() * 1e3;
        Ok(found.map(|(action, plan)| Planned {
            reward: scored
                .iter()
                .find(|s| s.action == action)
                .map_or(f32::NAN, |s| s.reward),
            action,
            plan,
            tried: tries.tried,
            select_ms,
            plan_ms,
        }))
    }

    /// The arm.
    pub fn arm(&self) -> &gpmp_core::motion::pickplace::ArmSetup {
        &self.arm
    }
}
