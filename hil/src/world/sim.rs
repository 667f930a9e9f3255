//! The simulated world of 4.2 and one episode of Algorithm 1 in it.
//!
//! The world holds the true objects. The belief is what the camera has seen of it: its rays
//! are traced against the true objects, and an object joins the belief (with its true
//! primitive, as the thesis's study assumed exact fits) once some ray strikes it. A
//! pick-and-place lands at the chosen pose plus Gaussian error in x and y.

use std::time::Instant;

use anyhow::{bail, Context, Result};
use gpmp_core::belief::Belief;
use gpmp_core::geometry::distance::gjk_distance;
use gpmp_core::geometry::math::Vec3;
use gpmp_core::geometry::object::{Object, ObjectId, ObjectSet};
use gpmp_core::perception::update::JawsClosed;
use gpmp_core::plan::select::{
    select_greedy, select_random, Action, PlannerConfig, Scratch, TieBreak,
};
use gpmp_core::task::groceries::Groceries;
use gpmp_core::task::singulation::Singulation;
use gpmp_core::task::{Prediction, Task};
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::world::scene::Scene;
use gpmp_core::capacity::{CELLS, RAYS};

/// What the closing jaws did with the true object, as the arm's execution found it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Gripped {
    /// How far they slid it to centre it between them (m, world).
    pub slid: Vec3,
    /// What they closed on, as the gripper measures it.
    pub closed_on: Option<JawsClosed>,
}

/// How actions are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, clap::ValueEnum)]
pub enum Method {
    /// Greedy on the task's reward (3.4).
    Gpmp,
    /// Uniform over all actions (4.2).
    Random,
}

impl Method {
    /// Name used in files.
    pub fn name(self) -> &'static str {
        match self {
            Method::Gpmp => "gpmp",
            Method::Random => "random",
        }
    }
}

/// A task an episode can run: the planner's [`Task`], and the measure of progress each step
/// reports.
pub trait EpisodeTask: Task {
    /// The progress measure in x̃′ of a predicted action.
    fn progress<const N: usize>(&self, p: &Prediction<'_, N>) -> f32;
}

impl EpisodeTask for Singulation {
    /// d_eff (Eq. 3.15, m).
    fn progress<const N: usize>(&self, p: &Prediction<'_, N>) -> f32 {
        self.effective_distance(p)
    }
}

impl EpisodeTask for Groceries {
    /// R_shelf (Eq. 3.17).
    fn progress<const N: usize>(&self, p: &Prediction<'_, N>) -> f32 {
        (0..p.objects.len())
            .map(|i| self.on_correct_shelf(p.object_after(i)))
            .sum()
    }
}

/// Parameters of one episode.
#[derive(Clone, Copy, Debug)]
pub struct EpisodeConfig {
    /// The singulation task (β, V_max_unknown, e_s).
    pub task: Singulation,
    /// Placement dilation.
    pub planner: PlannerConfig,
    /// Standard deviation of the placement error in x and y (m).
    pub place_sigma: f32,
    /// Actions after which a run counts as unsolved.
    pub max_actions: usize,
    /// GPMP takes the first of equally rewarded actions instead of a random one.
    pub ties_first: bool,
    /// Plan and execute every pick-and-place with the arm (3.5); off: the thesis's idealised
    /// study, where every action can be carried out.
    pub kinematics: bool,
    /// See the world through the simulated camera (rendered noisy frames, segmentation,
    /// Algorithm 3) instead of the true objects.
    pub perception: bool,
}

/// With perception: an object's own columns within this many columns of unseen space are not
/// places for it (the fit error of a partly seen object, 4 cm, in 2 cm columns).
pub const OWN_CELLS_CLEARANCE: u8 = 2;

impl EpisodeConfig {
    /// The same episode seen through the camera (`on`) or from the true objects. A perceived
    /// object's cells are only an estimate of it: where they border unseen space they may
    /// hold part of something hidden, so with perception it is not put down there.
    pub fn with_perception(mut self, on: bool) -> Self {
        self.perception = on;
        self.planner.own_cells_clearance = on.then_some(OWN_CELLS_CLEARANCE);
        self
    }
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            task: Singulation::default(),
            planner: PlannerConfig::default(),
            place_sigma: 0.005,
            max_actions: 100,
            ties_first: false,
            kinematics: false,
            perception: false,
        }
    }
}

/// One executed action, for reports.
#[derive(Clone, Debug)]
pub struct Step {
    /// Object moved (index in the scene).
    pub object: usize,
    /// Its name.
    pub name: String,
    /// Where it was (origin of its primitive).
    pub from: Vec3,
    /// Where the planner put it.
    pub planned: Vec3,
    /// Where it landed.
    pub to: Vec3,
    /// Predicted reward (NaN for the random agent).
    pub reward: f32,
    /// Predicted revealed volume (voxels).
    pub revealed: u32,
    /// The task's progress measure after the action, as predicted ([`EpisodeTask::progress`]:
    /// d_eff in m for singulation, R_shelf for groceries).
    pub progress: f32,
    /// Time to select the action (ms).
    pub select_ms: f64,
    /// Occluded voxels after the action was executed and observed.
    pub occluded_after: u32,
    /// With kinematics: how planning and executing the arm's motion went.
    pub motion: Option<crate::world::motion::Executed>,
}

/// How an episode ended.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// Actions executed.
    pub actions: usize,
    /// Whether the task completed within the cap.
    pub solved: bool,
    /// Why it stopped when unsolved.
    pub stopped: Option<String>,
    /// Per-action selection time (ms).
    pub select_ms: Vec<f64>,
    /// Executed actions.
    pub steps: Vec<Step>,
    /// With kinematics: trajectory samples in which the arm met a true object.
    pub collisions: usize,
    /// With kinematics: trajectory samples in which the open jaws met the object they went
    /// for (not among `collisions`).
    pub jaw_contacts: usize,
    /// With perception: what must never happen, counted.
    pub safety: Option<crate::world::perceived::Safety>,
    /// With kinematics, when no action could be carried out: that last round's refusals.
    pub refused: Option<crate::world::motion::Executed>,
}

/// The live state of the simulated world and the robot's belief about it.
pub struct World<'s> {
    /// The scene being solved.
    pub scene: &'s Scene,
    /// True objects, scene order.
    pub truth: ObjectSet,
    /// Known objects, in discovery order.
    pub known: ObjectSet,
    /// Scene index of each known object.
    pub known_to_scene: Vec<usize>,
    /// The belief x̃.
    pub belief: Box<Belief<CELLS>>,
    /// Seen through the camera (the closed loop), not from the true objects.
    pub perception: Option<crate::world::perceived::Perception>,
}

impl<'s> World<'s> {
    /// The world of a scene seen through the simulated camera: known objects and belief from a
    /// noisy frame (seeded by `seed`), segmentation and, after each action, Algorithm 3.
    pub fn new_perceived(scene: &'s Scene, seed: u64) -> Result<Self> {
        let truth = scene.object_set();
        let (p, known, belief) =
            crate::world::perceived::Perception::first_view(scene, &truth, seed)?;
        let known_to_scene = crate::world::perceived::match_truth(&known, &truth);
        Ok(World {
            scene,
            truth,
            known,
            known_to_scene,
            belief,
            perception: Some(p),
        })
    }

    /// The world of a scene, with the camera's first view taken.
    pub fn new(scene: &'s Scene) -> Result<Self> {
        let belief = Box::new(Belief::unseen(scene.grid).context("workspace")?);
        let mut w = World {
            scene,
            truth: scene.object_set(),
            known: ObjectSet::new(),
            known_to_scene: Vec::new(),
            belief,
            perception: None,
        };
        w.observe();
        Ok(w)
    }

    /// Takes a view: frees what the rays cross and adds every newly struck object.
    pub fn observe(&mut self) {
        let struck = self.belief.observe(&self.scene.camera, &self.truth);
        for s in 0..self.truth.len() {
            if struck & (1 << s) != 0 && !self.known_to_scene.contains(&s) {
                let o = self.truth.get(s).clone();
                if let Ok(id) = self.known.push(o.clone()) {
                    self.known_to_scene.push(s);
                    self.belief.stamp(id, &o);
                }
            }
        }
    }

    /// Executes a pick-and-place of known object `a.object`; the object lands at the target
    /// plus N(0, σ²) in x and y, redrawn (at most 20 times) while that would make it meet
    /// another object or leave the table; then the camera looks again. Returns where it landed.
    pub fn execute(&mut self, a: &Action, sigma: f32, rng: &mut impl Rng) -> Result<Object> {
        self.execute_gripped(a, &Gripped::default(), sigma, rng)
    }

    /// [`World::execute`] where the closing jaws did `gripped` with the true object: slid it (a
    /// fit off its object's centre), so that it is carried, and lands, that much further; and
    /// measured its width, which the state update is told. Only seen through the camera can a
    /// fit be off: from the true objects `gripped` is not used.
    pub fn execute_gripped(
        &mut self,
        a: &Action,
        gripped: &Gripped,
        sigma: f32,
        rng: &mut impl Rng,
    ) -> Result<Object> {
        if self.perception.is_some() {
            return self.execute_perceived(a, gripped, sigma, rng);
        }
        let k: ObjectId = a.object;
        let s = self.known_to_scene[k];
        let planned = a.target(&self.known);
        let landed = self.landing(&planned, s, a, sigma, rng)?;
        self.belief.clear(k, self.known.get(k));
        *self.truth.get_mut(s) = landed.clone();
        *self.known.get_mut(k) = landed.clone();
        self.belief.stamp(k, &landed);
        self.observe();
        Ok(landed)
    }
}

impl World<'_> {
    /// Where true object `s`, put down at `target` by action `a`, lands: the target plus
    /// N(0, σ²) in x and y, redrawn (at most 20 times) while that would make it meet another
    /// true object or leave the surface it was put on; the target itself if no draw fits.
    fn landing(
        &self,
        target: &Object,
        s: usize,
        a: &Action,
        sigma: f32,
        rng: &mut impl Rng,
    ) -> Result<Object> {
        let normal = Normal::new(0.0f32, sigma.max(0.0)).context("placement noise")?;
        let g = &self.scene.grid;
        let bounds = self.scene.supports.get(g, a.support as usize).area(g);
        for _ in 0..20 {
            let noisy = target.translated(&Vec3::new(normal.sample(rng), normal.sample(rng), 0.0));
            let bb = noisy.aabb();
            let inside = bb.min.x >= bounds.min.x
                && bb.min.y >= bounds.min.y
                && bb.max.x <= bounds.max.x
                && bb.max.y <= bounds.max.y;
            if inside && !self.meets_other_truth(&noisy, s) {
                return Ok(noisy);
            }
        }
        Ok(target.clone())
    }

    /// Whether `o` touches or overlaps a true object other than true object `s`.
    fn meets_other_truth(&self, o: &Object, s: usize) -> bool {
        self.truth.iter().enumerate().any(|(j, t)| {
            j != s
                && t.primitives()
                    .any(|q| o.primitives().any(|p| gjk_distance(&p, &q) <= 0.0))
        })
    }

    /// [`World::execute`] seen through the camera: the true object the known one stands for is
    /// moved by the action's translation (plus the placement error), the camera looks again and
    /// Algorithm 3 updates what is known. What must never happen is counted: a pick of nothing,
    /// a place on a true object or over occluded cells.
    fn execute_perceived(
        &mut self,
        a: &Action,
        gripped: &Gripped,
        sigma: f32,
        rng: &mut impl Rng,
    ) -> Result<Object> {
        let k: ObjectId = a.object;
        let planned = a.target(&self.known);
        let s = self
            .known_to_scene
            .get(k)
            .copied()
            .unwrap_or(crate::world::perceived::NO_TRUTH);
        let mut safety = self
            .perception
            .as_ref()
            .map(|p| p.safety)
            .unwrap_or_default();
        // Over occluded cells (of the belief the plan was made on: a cell whose centre the
        // placed object would hold) or on a true object?
        let g = self.belief.grid();
        let [(x0, x1), (y0, y1), (z0, z1)] = g.cell_range(&planned.aabb());
        let occluded = (z0..z1).any(|kk| {
            (y0..y1).any(|j| {
                (x0..x1).any(|i| {
                    self.belief.label(g.index(i, j, kk)) == gpmp_core::belief::OCCLUDED
                        && planned
                            .primitives()
                            .any(|p| p.contains(&g.center(i, j, kk)))
                })
            })
        });
        safety.placed_in_occluded += usize::from(occluded);
        safety.placed_on_objects += usize::from(self.meets_other_truth(&planned, s));
        let mut landed = planned.clone();
        if s == crate::world::perceived::NO_TRUTH {
            safety.phantom_picks += 1;
        } else {
            let to = self.landing(
                // Let go, it comes to rest on the table again: the jaws' slide counts across
                // the table only (a tilted pair of jaws lifts what it centres).
                &self
                    .truth
                    .get(s)
                    .translated(&(a.translation + Vec3::new(gripped.slid.x, gripped.slid.y, 0.0))),
                s,
                a,
                sigma,
                rng,
            )?;
            *self.truth.get_mut(s) = to.clone();
            landed = to;
        }
        let mut seg_rng =
            <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(rng.next_u64());
        let (scene, truth) = (self.scene, &self.truth);
        // The gripper closes on the true object the known one stands for, if there is one.
        let acted = gpmp_core::perception::update::Acted {
            object: k,
            placed: planned.clone(),
            held: s != crate::world::perceived::NO_TRUTH,
            closed_on: gripped.closed_on,
        };
        if let Some(p) = self.perception.as_mut() {
            p.safety = safety;
            p.look_again(
                scene,
                truth,
                &mut self.known,
                &mut self.belief,
                Some(&acted),
                &mut seg_rng,
            )?;
        }
        self.known_to_scene = crate::world::perceived::match_truth(&self.known, &self.truth);
        Ok(landed)
    }
}

use gpmp_core::plan::rank::best_first;

fn origin_of(o: &Object) -> Vec3 {
    o.pose.translation.vector
}

/// Runs Algorithm 1 on a scene for the singulation task of `cfg` until it completes or the
/// cap is hit; `on_step` sees the world after each action.
pub fn run_episode(
    scene: &Scene,
    method: Method,
    cfg: &EpisodeConfig,
    rng: &mut impl Rng,
    scratch: &mut Scratch<CELLS, RAYS>,
    on_step: impl FnMut(&World, &Step),
) -> Result<Outcome> {
    run_task(scene, method, &cfg.task, cfg, rng, scratch, on_step)
}

/// Runs Algorithm 1 on a scene for `task` (`cfg.task` is not used) until the task completes or
/// the cap is hit; `on_step` sees the world after each action. Objects are put down on the
/// scene's surfaces.
pub fn run_task<T: EpisodeTask>(
    scene: &Scene,
    method: Method,
    task: &T,
    cfg: &EpisodeConfig,
    rng: &mut impl Rng,
    scratch: &mut Scratch<CELLS, RAYS>,
    mut on_step: impl FnMut(&World, &Step),
) -> Result<Outcome> {
    // Long by design: one episode of Algorithm 1 (select, plan the arm, execute with placement
    // noise, observe or update through the camera, the safety counts) as one loop over shared
    // world state.
    let mut planner = cfg.planner;
    planner.supports = scene.supports;
    let planner = &planner;
    let mut world = if cfg.perception {
        World::new_perceived(scene, rng.next_u64())?
    } else {
        World::new(scene)?
    };
    let mut out = Outcome {
        actions: 0,
        solved: false,
        stopped: None,
        select_ms: Vec::new(),
        steps: Vec::new(),
        collisions: 0,
        jaw_contacts: 0,
        safety: None,
        refused: None,
    };
    let mut rig = if cfg.kinematics {
        let arm = gpmp_core::scenes::tabletop::arm_for(&scene.grid, rng).ok_or_else(|| {
            anyhow::anyhow!("kinematics: the arm cannot reach its home over this task space")
        })?;
        Some(crate::world::motion::ArmRig::new(arm))
    } else {
        None
    };
    loop {
        out.safety = world.perception.as_ref().map(|p| p.safety);
        if task.is_complete(&world.belief, &world.known) {
            out.solved = true;
            return Ok(out);
        }
        if out.actions >= cfg.max_actions {
            out.stopped = Some(format!("hit the cap of {} actions", cfg.max_actions));
            return Ok(out);
        }
        let t0 = Instant::now();
        let mut planned = None;
        let mut tried = 0;
        let mut refused = None;
        let choice = if let Some(rig) = rig.as_mut() {
            // Rank every action (GPMP by reward, ties in random order; random: shuffled), then
            // take the first the arm can carry out.
            use rand::seq::SliceRandom;
            let mut scored = Vec::new();
            gpmp_core::plan::select::scored_actions(
                &world.belief,
                &world.known,
                &scene.camera,
                task,
                planner,
                scratch,
                &mut scored,
            )
            .context("action selection")?;
            scored.shuffle(rng);
            if method == Method::Gpmp {
                best_first(&mut scored);
            }
            let ranked: Vec<Action> = scored.iter().map(|s| s.action).collect();
            let (found, ex) = rig.plan_first(&world.belief, &world.known, &ranked, rng);
            tried = ex.tried;
            if found.is_none() {
                refused = Some(ex.clone());
            }
            found.map(|(a, plan)| {
                let s = scored.iter().find(|s| s.action == a).copied();
                planned = Some((plan, ex));
                (
                    a,
                    if method == Method::Gpmp {
                        s.map(|s| s.reward).unwrap_or(f32::NAN)
                    } else {
                        f32::NAN
                    },
                    s.map(|s| s.revealed).unwrap_or(0),
                )
            })
        } else {
            match method {
                Method::Gpmp => {
                    let tie = if cfg.ties_first {
                        TieBreak::First
                    } else {
                        TieBreak::Random(&mut *rng)
                    };
                    select_greedy(
                        &world.belief,
                        &world.known,
                        &scene.camera,
                        task,
                        planner,
                        scratch,
                        tie,
                    )?
                    .map(|(s, _)| (s.action, s.reward, s.revealed))
                }
                Method::Random => {
                    select_random(&world.belief, &world.known, planner, scratch, rng)?
                        .map(|a| (a, f32::NAN, 0))
                }
            }
        };
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let Some((action, reward, revealed)) = choice else {
            out.refused = refused;
            out.stopped = Some(if cfg.kinematics {
                format!(
                    "the arm can carry out none of the {tried} best-ranked actions (of the objects it can grasp at all)"
                )
            } else {
                "no object can be placed anywhere".into()
            });
            return Ok(out);
        };
        // Execute the arm's motion in the true world (before the world changes).
        let motion = match (planned, rig.as_mut()) {
            (Some((plan, mut ex)), Some(rig)) => {
                rig.execute(
                    &plan,
                    &world.belief,
                    &world.truth,
                    world
                        .known_to_scene
                        .get(action.object)
                        .copied()
                        .filter(|&s| s < world.truth.len()),
                    &mut ex,
                )?;
                out.collisions += ex.collisions;
                out.jaw_contacts += ex.jaw_contacts;
                Some(ex)
            }
            _ => None,
        };
        out.select_ms.push(ms);
        let k = action.object;
        let from = origin_of(world.known.get(k));
        let target = action.target(&world.known);
        let progress = {
            let p = Prediction::direct(
                &world.belief,
                &world.known,
                k,
                &target,
                revealed,
                task.distance_horizon(),
            );
            task.progress(&p)
        };
        // Which true object the action handles, before the world (and the ids) change; with
        // perception a known object may stand for none.
        let object = world
            .known_to_scene
            .get(k)
            .copied()
            .unwrap_or(crate::world::perceived::NO_TRUTH);
        let name = scene
            .objects
            .get(object)
            .map_or_else(|| "(nothing there)".to_string(), |o| o.name.clone());
        let gripped = motion.as_ref().map_or(Gripped::default(), |m| Gripped {
            slid: m.slid,
            closed_on: m.jaws.filter(|j| j[1] > 0.0).map(|j| JawsClosed {
                axis: m.jaw_axis,
                width: j[1],
            }),
        });
        let landed = world.execute_gripped(&action, &gripped, cfg.place_sigma, rng)?;
        out.actions += 1;
        let step = Step {
            object,
            name,
            from,
            planned: origin_of(&target),
            to: origin_of(&landed),
            reward,
            revealed,
            progress,
            select_ms: ms,
            occluded_after: world.belief.occluded_count(),
            motion,
        };
        on_step(&world, &step);
        out.steps.push(step);
    }
}

/// Checks a scene can be run: the camera sees every cell of the empty task space.
pub fn check_coverage(scene: &Scene) -> Result<()> {
    let mut b = Belief::<CELLS>::unseen(scene.grid)?;
    b.observe(&scene.camera, &ObjectSet::new());
    if b.occluded_count() > 0 {
        bail!("camera: {} voxels of the empty task space are never crossed by a camera ray; move the camera back or widen its view", b.occluded_count());
    }
    Ok(())
}
