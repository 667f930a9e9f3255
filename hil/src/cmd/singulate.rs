//! `gpmp-hil singulate`: solve one scene, printing every action and writing a picture per step.

use crate::cmd::args::*;
use anyhow::{Context, Result};
use gpmp_core::capacity::{CELLS, RAYS};
use gpmp_core::plan::select::Scratch;
use gpmp_hil::report::belief_picture::write_belief_png;
use gpmp_hil::world::scene::Scene;
use gpmp_hil::world::sim::{check_coverage, run_episode, EpisodeConfig, Method, World};
use rand::SeedableRng;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    scene: SceneArgs,
    /// Seed of the run's placement errors and random choices (default: --seed).
    #[arg(long, conflicts_with = "rep")]
    run_seed: Option<u64>,
    /// Replay repetition REP of this study scene and method as `experiment` (same --seed)
    /// ran it: the experiment's run seed.
    #[arg(long)]
    rep: Option<usize>,
    /// Output folder for the step pictures.
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "gpmp")]
    method: Method,
    #[command(flatten)]
    task: TaskArgs,
}

impl Args {
    pub fn run(self) -> Result<()> {
        let Args {
            scene,
            run_seed,
            rep,
            out,
            method,
            task,
        } = self;
        {
            let sc = scene.load()?;
            check_coverage(&sc)?;
            let st = scene.study;
            let seed = match rep {
                Some(r) => gpmp_hil::studies::singulation::run_seed(
                    st.seed,
                    st.size.into(),
                    st.objects,
                    st.index,
                    r,
                    method,
                ),
                None => run_seed.unwrap_or(st.seed),
            };
            singulate(&sc, method, seed, out, &task.episode()?)
        }
    }
}

/// Each known object as perceived, beside the true object it is taken for.
fn print_known(world: &World) {
    let v = |p: &gpmp_core::geometry::math::Vec3| format!("({:.3}, {:.3}, {:.3})", p.x, p.y, p.z);
    println!("first view: {} objects known", world.known.len());
    for (k, o) in world.known.iter().enumerate() {
        let parts: Vec<String> = o.primitives().map(|p| format!("{:?}", p.shape)).collect();
        let at = o.pose.translation.vector;
        let truth = match world.known_to_scene.get(k) {
            Some(&t) if t < world.truth.len() => {
                let d = world.truth.get(t).pose.translation.vector - at;
                format!(
                    "the true {} ({}) {:.1} cm off",
                    world.scene.objects[t].name,
                    t,
                    d.xy().norm() * 100.0
                )
            }
            _ => "no true object".into(),
        };
        println!("  known {k} at {}: {} — {truth}", v(&at), parts.join(" + "));
    }
}

fn singulate(
    scene: &Scene,
    method: Method,
    seed: u64,
    out: Option<PathBuf>,
    cfg: &EpisodeConfig,
) -> Result<()> {
    if let Some(d) = &out {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        write_belief_png(&World::new(scene)?.belief, &d.join("step_000.png"))?;
    }
    println!(
        "{} objects; occluded voxels at the start: {}",
        scene.objects.len(),
        World::new(scene)?.belief.occluded_count()
    );
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    if cfg.perception {
        // The episode's first view: its first draw seeds the frame.
        let first = World::new_perceived(scene, rand::RngCore::next_u64(&mut rng.clone()))?;
        print_known(&first);
    }
    let mut n = 0;
    let mut err = None;
    let mut safety_before = gpmp_hil::world::perceived::Safety::default();
    let outcome = run_episode(scene, method, cfg, &mut rng, &mut scratch, |world, st| {
        n += 1;
        let v =
            |p: &gpmp_core::geometry::math::Vec3| format!("({:.3}, {:.3}, {:.3})", p.x, p.y, p.z);
        println!(
            "{n:3}: {} [{}] from {} to {} (planned {}) reward {:.3} R_v {} d_eff {:.3} select {:.2} ms; occluded now {}",
            st.name,
            st.object,
            v(&st.from),
            v(&st.to),
            v(&st.planned),
            st.reward,
            st.revealed,
            st.progress,
            st.select_ms,
            st.occluded_after
        );
        if let Some(m) = &st.motion {
            println!(
                "     arm: planned in {:.1} ms ({} action(s) tried), path {:.2} rad, {:.2} s at 4 ms, {} colliding samples",
                m.plan_ms, m.tried, m.path_rad, m.duration_s, m.collisions
            );
            if let Some(c) = &m.first_contact {
                println!("     first contact: {c}");
            }
            if let Some(c) = &m.first_jaw_contact {
                println!(
                    "     open jaws met the object they went for in {} samples, first: {c}",
                    m.jaw_contacts
                );
            }
            if let Some([planned, measured]) = m.jaws {
                println!(
                    "     jaws: closed on {:.1} cm (planned for {:.1} cm)",
                    measured * 100.0,
                    planned * 100.0
                );
            }
            if m.tried > 1 {
                println!("     refused: {}", refusals(m));
            }
        }
        if let Some(p) = world.perception.as_ref() {
            let (now, was) = (p.safety, safety_before);
            if now != was {
                println!(
                    "     UNSAFE: {} pick(s) of nothing, {} place(s) on a true object, {} place(s) over occluded cells",
                    now.phantom_picks - was.phantom_picks,
                    now.placed_on_objects - was.placed_on_objects,
                    now.placed_in_occluded - was.placed_in_occluded
                );
            }
            safety_before = now;
        }
        if let Some(r) = world.perception.as_ref().and_then(|p| p.last.as_ref()) {
            let ids = |t: &gpmp_core::perception::update::Tracks| {
                t.iter()
                    .map(|t| t.to_string())
                    .collect::<Vec<_>>()
                    .join(",")
            };
            println!(
                "     update: {} moved pixels, {} unexplained, {} fits ({} second fits), relocated [{}], refitted [{}], still there [{}], hidden [{}], gone [{}], added [{}]; {} objects known",
                r.moved_pixels,
                r.unexplained_pixels,
                r.fits,
                r.sides_of_still_objects,
                ids(&r.relocated),
                ids(&r.refitted),
                ids(&r.still_there),
                ids(&r.hidden),
                ids(&r.vanished),
                ids(&r.added),
                world.known.len()
            );
        }
        if let Some(d) = &out {
            if let Err(e) = write_belief_png(&world.belief, &d.join(format!("step_{n:03}.png"))) {
                err.get_or_insert(e);
            }
        }
    })?;
    if let Some(e) = err {
        return Err(e);
    }
    if cfg.kinematics {
        println!(
            "arm: {} trajectory samples met a true object; in {} the open jaws met the object they went for",
            outcome.collisions, outcome.jaw_contacts
        );
    }
    if let Some(s) = &outcome.safety {
        println!(
            "perception: {} picks of nothing, {} places on a true object, {} places over occluded cells",
            s.phantom_picks, s.placed_on_objects, s.placed_in_occluded
        );
    }
    if let Some(m) = &outcome.refused {
        println!("refused at the last step: {}", refusals(m));
    }
    if outcome.solved {
        println!("solved in {} actions", outcome.actions);
    } else {
        let cause = gpmp_hil::world::cause::cause_of(&outcome).map_or("", |c| c.name());
        println!(
            "not solved after {} actions: {} (cause: {cause})",
            outcome.actions,
            outcome.stopped.as_deref().unwrap_or_default()
        );
    }
    Ok(())
}

/// The actions refused before one was planned (or none was), as one line.
fn refusals(m: &gpmp_hil::world::motion::Executed) -> String {
    format!(
        "{} not graspable (failed at pre-grasp/grasp/approach/lift/path from home: {:?}; objects {:?}), {} no placement",
        m.not_graspable.iter().sum::<usize>(),
        m.not_graspable,
        m.ungraspable
            .iter()
            .map(|v| format!("({:.2}, {:.2}, {:.2})", v.x, v.y, v.z))
            .collect::<Vec<_>>(),
        m.no_placement
    )
}
