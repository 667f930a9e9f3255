//! The put-away-groceries task (3.8) in the simulator: its scenes (core's
//! [`gpmp_core::scenes::cabinet`]), one episode with pictures like Fig. 3.7, and the study that
//! compares GPMP with the random agent on 20 scenes of 6–9 groceries.
//!
//! Episodes run as the thesis's study of 4.2 does (exact primitives once seen, placement
//! error σ = 5 mm), through the same [`crate::world::sim::run_task`] as singulation: the task is
//! core's [`Groceries`], the surfaces the table and the shelves.

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use gpmp_core::belief::camera::{Camera, Intrinsics};
use gpmp_core::belief::Belief;
use gpmp_core::geometry::math::{Point3, Vec3};
use gpmp_core::geometry::object::ObjectSet;
use gpmp_core::plan::select::Scratch;
use gpmp_core::scenes::cabinet as gs;
use gpmp_core::task::groceries::Groceries;
use image::{Rgb, RgbImage};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::report::belief_picture::render_view;
use crate::report::stats::{mean_ci, percentile};
use crate::world::scene::{Scene, SceneObject};
use crate::world::sim::{run_task, EpisodeConfig, Method, Outcome, World};
use gpmp_core::capacity::{CELLS, RAYS};

pub use gpmp_core::scenes::cabinet::STUDY_SCENES;

/// Groceries scene `index`: 6–9 groceries (`index` mod 4 picks the count), a function of
/// (index, seed).
pub fn grocery_scene(index: usize, seed: u64) -> Result<Scene> {
    let (n, scene_seed) = gs::study_scene(index, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(scene_seed);
    let items =
        gs::random_groceries(n, &mut rng).with_context(|| format!("groceries scene {index}"))?;
    // A second soup can is "soup can 2".
    let objects = items
        .iter()
        .enumerate()
        .map(|(i, (name, p))| {
            let same = items[..i].iter().filter(|(m, _)| m == name).count();
            SceneObject {
                name: if same == 0 {
                    name.to_string()
                } else {
                    format!("{name} {}", same + 1)
                },
                primitive: *p,
            }
        })
        .collect();
    Ok(Scene {
        grid: gs::grid(),
        camera: gs::camera(),
        objects,
        fixtures: vec![gs::cabinet()],
        supports: gs::supports(),
    })
}

/// The task for a scene: core's defaults with weights `alpha` and `beta`, and the scene's
/// unobservable cells (those no camera ray reaches with the fixtures alone).
pub fn grocery_task(scene: &Scene, alpha: f32, beta: f32) -> Result<Groceries> {
    let mut fixtures = ObjectSet::new();
    for f in &scene.fixtures {
        fixtures
            .push(f.clone())
            .map_err(|_| anyhow!("too many fixtures"))?;
    }
    let unobservable = gpmp_core::task::groceries::unobservable_cells::<CELLS>(
        scene.grid,
        &scene.camera,
        &fixtures,
    )
    .context("groceries grid")?;
    let mut t = gs::task(unobservable);
    t.alpha = alpha;
    t.beta = beta;
    t.check()
        .with_context(|| format!("groceries task (α = {alpha}, β = {beta})"))?;
    Ok(t)
}

/// What one episode ended with, beyond the [`Outcome`].
#[derive(Clone, Debug)]
pub struct Ending {
    /// The outcome.
    pub outcome: Outcome,
    /// Groceries in the scene.
    pub groceries: usize,
    /// True groceries wholly on their correct shelf at the end.
    pub put_away: usize,
    /// R_visibility (Eq. 3.19) of the true objects at the end (voxels, ≤ 0).
    pub visibility: f32,
}

/// R_visibility of a set of true objects: the fresh front view traced over a belief of them.
pub fn true_visibility(task: &Groceries, scene: &Scene, truth: &ObjectSet) -> Result<f32> {
    let mut b = Box::new(Belief::<CELLS>::unseen(scene.grid).context("groceries grid")?);
    for (i, o) in truth.iter().enumerate() {
        b.stamp(i, o);
    }
    Ok(task.visibility(&b))
}

/// Runs one groceries episode; `on_step` sees the world after each action.
pub fn run_groceries(
    scene: &Scene,
    method: Method,
    task: &Groceries,
    cfg: &EpisodeConfig,
    seed: u64,
    scratch: &mut Scratch<CELLS, RAYS>,
    mut on_step: impl FnMut(&World, &crate::world::sim::Step),
) -> Result<Ending> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut last: Option<ObjectSet> = None;
    let outcome = run_task(scene, method, task, cfg, &mut rng, scratch, |w, st| {
        last = Some(w.truth.clone());
        on_step(w, st)
    })?;
    let truth = last.unwrap_or_else(|| scene.object_set());
    let put_away = truth.iter().filter(|o| task.is_put_away(o)).count();
    Ok(Ending {
        visibility: true_visibility(task, scene, &truth)?,
        outcome,
        groceries: scene.objects.len(),
        put_away,
    })
}

fn front_camera(eye: Point3, target: Point3, k: Intrinsics) -> Camera {
    Camera {
        intrinsics: k,
        pose: Camera::look_at(eye, target, Vec3::z())
            .unwrap_or_else(gpmp_core::geometry::math::Pose::identity),
    }
}

/// A picture like Fig. 3.7 of the belief: (A) the counter with its groceries, (B) the
/// cabinet, both from the front and above; objects in their colours, the cabinet's boards
/// too, occluded cells black, the table green. 960 × 360 pixels.
pub fn groceries_image<const N: usize>(belief: &Belief<N>) -> RgbImage {
    let k = Intrinsics::from_fov(480, 360, 50f32.to_radians());
    let tx = 0.5 * gs::TABLE_X;
    let counter = front_camera(Point3::new(tx, -0.45, 0.55), Point3::new(tx, 0.2, 0.02), k);
    let cx = 0.5 * (gs::CABINET[0] + gs::CABINET[1]);
    let cabinet = front_camera(Point3::new(cx, -0.55, 0.6), Point3::new(cx, 0.18, 0.24), k);
    let mut out = RgbImage::from_pixel(960, 360, Rgb([255, 255, 255]));
    image::imageops::overlay(&mut out, &render_view(belief, &counter), 0, 0);
    image::imageops::overlay(&mut out, &render_view(belief, &cabinet), 480, 0);
    out
}

fn save(img: &RgbImage, path: &Path) -> Result<()> {
    img.save(path)
        .with_context(|| format!("writing {}", path.display()))
}

/// The study's rows: one per (scene, agent).
#[derive(Clone, Debug)]
pub struct StudyRow {
    /// Scene index.
    pub scene: usize,
    /// Agent name.
    pub agent: &'static str,
    /// The episode.
    pub ending: Ending,
}

/// The agents the study compares: GPMP with the task's weights, GPMP with α = β = 0, and the
/// random agent.
pub fn agents(alpha: f32, beta: f32) -> [(&'static str, Method, f32, f32); 3] {
    [
        ("gpmp", Method::Gpmp, alpha, beta),
        ("gpmp α=β=0", Method::Gpmp, 0.0, 0.0),
        ("random", Method::Random, alpha, beta),
    ]
}

/// The seed of the study's run of scene `scene` by agent `agent` (its index in [`agents`]).
pub fn run_seed(seed: u64, scene: usize, agent: usize) -> u64 {
    seed.wrapping_add(scene as u64 * 3 + agent as u64)
}

/// Runs the study: the first `scenes` scenes (all [`STUDY_SCENES`] in the experiment) with
/// every agent, on `threads` threads; `progress` is called after each episode.
pub fn run_study(
    scenes: usize,
    seed: u64,
    alpha: f32,
    beta: f32,
    cfg: &EpisodeConfig,
    threads: usize,
    progress: impl Fn(&StudyRow) + Sync,
) -> Result<Vec<StudyRow>> {
    let count = scenes;
    let scenes: Vec<Scene> = (0..count)
        .map(|i| grocery_scene(i, seed))
        .collect::<Result<_>>()?;
    let jobs: Vec<(usize, usize)> = (0..count)
        .flat_map(|s| (0..agents(alpha, beta).len()).map(move |a| (s, a)))
        .collect();
    // In job order: by scene, then agent.
    crate::studies::pool::par_map(
        &jobs,
        threads,
        || Box::new(Scratch::<CELLS, RAYS>::new()),
        |scratch, &(s, a)| {
            let (agent, method, al, be) = agents(alpha, beta)[a];
            let ending = grocery_task(&scenes[s], al, be)
                .and_then(|task| {
                    run_groceries(
                        &scenes[s],
                        method,
                        &task,
                        cfg,
                        run_seed(seed, s, a),
                        scratch,
                        |_, _| {},
                    )
                })
                .with_context(|| format!("scene {s}, {agent}"))?;
            let row = StudyRow {
                scene: s,
                agent,
                ending,
            };
            progress(&row);
            Ok(row)
        },
    )
    .into_iter()
    .collect()
}

/// Writes `results.csv` and `summary.md` of the study; returns the summary.
pub fn write_study(
    rows: &[StudyRow],
    alpha: f32,
    beta: f32,
    cfg: &EpisodeConfig,
    dir: &Path,
    wall_s: f64,
) -> Result<String> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut csv = String::from(
        "scene,groceries,agent,actions,solved,put_away,visibility_voxels,select_ms_mean,select_ms_median\n",
    );
    for r in rows {
        let e = &r.ending;
        let mut ms = e.outcome.select_ms.clone();
        ms.sort_by(f64::total_cmp);
        let mean = ms.iter().sum::<f64>() / ms.len().max(1) as f64;
        let median = if ms.is_empty() {
            0.0
        } else {
            percentile(&ms, 0.5)
        };
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{:.3},{:.3}\n",
            r.scene,
            e.groceries,
            r.agent,
            e.outcome.actions,
            e.outcome.solved,
            e.put_away,
            e.visibility,
            mean,
            median
        ));
    }
    std::fs::write(dir.join("results.csv"), &csv)
        .with_context(|| format!("writing {}", dir.join("results.csv").display()))?;
    let mut md = format!(
        "# Put away groceries (3.8): GPMP vs random\n\n{} scenes of 6–9 groceries (6 + index mod 4), α = {alpha}, β = {beta} per voxel, V_max_unknown = 5 (of the cells a camera can see), action cap {}, placement error σ = {} m; exact primitives once seen, as in 4.2. Wall time {wall_s:.0} s.\n\n",
        rows.iter().map(|r| r.scene + 1).max().unwrap_or(0),
        cfg.max_actions,
        cfg.place_sigma
    );
    md.push_str("| agent | solved | actions (mean ± 95 % CI) | actions, solved runs | put away at the end | R_visibility at the end (voxels, mean ± 95 % CI) | selection per action: median / mean (ms) |\n|---|---|---|---|---|---|---|\n");
    for (agent, _, _, _) in agents(alpha, beta) {
        let of: Vec<&StudyRow> = rows.iter().filter(|r| r.agent == agent).collect();
        let solved = of.iter().filter(|r| r.ending.outcome.solved).count();
        let acts: Vec<f64> = of.iter().map(|r| r.ending.outcome.actions as f64).collect();
        let acts_solved: Vec<f64> = of
            .iter()
            .filter(|r| r.ending.outcome.solved)
            .map(|r| r.ending.outcome.actions as f64)
            .collect();
        let vis: Vec<f64> = of.iter().map(|r| r.ending.visibility as f64).collect();
        let (put, total): (usize, usize) = of.iter().fold((0, 0), |(p, t), r| {
            (p + r.ending.put_away, t + r.ending.groceries)
        });
        let mut ms: Vec<f64> = of
            .iter()
            .flat_map(|r| r.ending.outcome.select_ms.iter().copied())
            .collect();
        ms.sort_by(f64::total_cmp);
        let (median, mean) = if ms.is_empty() {
            (0.0, 0.0)
        } else {
            (
                percentile(&ms, 0.5),
                ms.iter().sum::<f64>() / ms.len() as f64,
            )
        };
        let ci = |v: &[f64]| {
            let (m, h) = mean_ci(v);
            format!("{m:.2} ± {h:.2}")
        };
        md.push_str(&format!(
            "| {agent} | {solved}/{} | {} | {} | {put}/{total} | {} | {median:.2} / {mean:.2} |\n",
            of.len(),
            ci(&acts),
            if acts_solved.is_empty() {
                "–".into()
            } else {
                ci(&acts_solved)
            },
            ci(&vis),
        ));
    }
    md.push_str("\nR_visibility: minus the shelf cells a person facing the cabinet cannot see (behind the first object of each horizontal row); 0 = every shelf cell in view. `results.csv` has one row per (scene, agent).\n");
    std::fs::write(dir.join("summary.md"), &md)
        .with_context(|| format!("writing {}", dir.join("summary.md").display()))?;
    Ok(md)
}

/// `gpmp-hil groceries`: solves scene `index` of the study seeded `seed` with GPMP (its
/// placement errors and tie-breaks from `run`) and writes a picture per action.
pub fn solve_one(
    index: usize,
    seed: u64,
    run: u64,
    alpha: f32,
    beta: f32,
    cfg: &EpisodeConfig,
    out: Option<&Path>,
) -> Result<Ending> {
    let scene = grocery_scene(index, seed)?;
    let task = grocery_task(&scene, alpha, beta)?;
    if let Some(d) = out {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        let w = World::new(&scene)?;
        save(&groceries_image(&*w.belief), &d.join("step_000.png"))?;
    }
    println!(
        "groceries scene {index} (seed {seed}): {} groceries — {}; α = {alpha}, β = {beta}; {} cells no camera ray reaches with the cabinet alone",
        scene.objects.len(),
        scene
            .objects
            .iter()
            .map(|o| o.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        task.unobservable
    );
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let mut n = 0;
    let mut err = None;
    let ending = run_groceries(
        &scene,
        Method::Gpmp,
        &task,
        cfg,
        run,
        &mut scratch,
        |w, st| {
            n += 1;
            println!(
                "{n:3}: {} to ({:.3}, {:.3}, {:.3}) reward {:.3} R_v {} R_shelf {:.2} select {:.2} ms; occluded now {}",
                st.name, st.to.x, st.to.y, st.to.z, st.reward, st.revealed, st.progress, st.select_ms, st.occluded_after
            );
            if let Some(d) = out {
                if let Err(e) = save(
                    &groceries_image(&*w.belief),
                    &d.join(format!("step_{n:03}.png")),
                ) {
                    err.get_or_insert(e);
                }
            }
        },
    )?;
    if let Some(e) = err {
        return Err(e);
    }
    println!(
        "{}: {} actions, {}/{} groceries on their shelves, R_visibility at the end {:.0} voxels",
        if ending.outcome.solved {
            "task complete"
        } else {
            "task NOT complete"
        },
        ending.outcome.actions,
        ending.put_away,
        ending.groceries,
        ending.visibility
    );
    if let Some(why) = &ending.outcome.stopped {
        println!("stopped: {why}");
    }
    Ok(ending)
}
