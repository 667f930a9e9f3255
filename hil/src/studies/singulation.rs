//! The full-factorial study of 4.2: 2 task spaces × 3 object counts × 5 scenes × repetitions ×
//! 2 methods, its results table, summary (means and CIs, the ANOVA of Table 4.1, the timing
//! table of Table 4.2, the thesis's findings checked) and plots (Figs. 4.4–4.8); and the same
//! on another [`Design`], such as the extended study of larger tables (N = 8, 10, 12).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use gpmp_core::plan::select::Scratch;
use gpmp_core::scenes::tabletop::{Size, EXTENDED_COUNTS, OBJECT_COUNTS};
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::report::plot::{mean_ci_plot, Series};
use crate::report::stats::{anova3, mean_ci, AnovaRow};
use crate::world::cause::{cause_of, Cause, CAUSES, WINDOW};
use crate::world::scene::Scene;
use crate::world::sim::{run_episode, EpisodeConfig, Method, World};
use crate::world::tabletop::random_scene;
use gpmp_core::capacity::{CELLS, RAYS};

/// Scenes per (size, object count) cell, as in 4.2.
pub const SCENES: usize = 5;
const SIZES: [Size; 2] = [Size::Large, Size::Small];
const METHODS: [Method; 2] = [Method::Gpmp, Method::Random];

/// Which (size, object count) cells a study runs, [`SCENES`] scenes each.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Design {
    /// Task spaces.
    pub sizes: Vec<Size>,
    /// Object counts N.
    pub counts: Vec<usize>,
}

impl Design {
    /// The thesis's study (4.2): both task spaces × N = 4, 5, 6.
    pub fn thesis() -> Self {
        Self {
            sizes: SIZES.to_vec(),
            counts: OBJECT_COUNTS.to_vec(),
        }
    }

    /// The extended study: the large table with `counts` objects (by default
    /// [`EXTENDED_COUNTS`]).
    pub fn extended(counts: &[usize]) -> Self {
        Self {
            sizes: vec![Size::Large],
            counts: if counts.is_empty() {
                EXTENDED_COUNTS.to_vec()
            } else {
                counts.to_vec()
            },
        }
    }

    /// Whether this is the thesis's study, whose findings and ANOVA the summary checks.
    pub fn is_thesis(&self) -> bool {
        *self == Self::thesis()
    }

    /// Scenes in the study.
    pub fn scenes(&self) -> usize {
        self.sizes.len() * self.counts.len() * SCENES
    }
}

/// Settings of a study.
#[derive(Clone, Debug)]
pub struct StudyConfig {
    /// Repetitions of each (scene, method).
    pub reps: usize,
    /// Seed of scenes and runs.
    pub seed: u64,
    /// Worker threads.
    pub jobs: usize,
    /// Episode parameters.
    pub episode: EpisodeConfig,
    /// The cells run.
    pub design: Design,
    /// Show a progress bar.
    pub progress: bool,
}

/// One run's row of `results.csv`.
#[derive(Clone, Debug)]
pub struct Run {
    /// Task space.
    pub size: Size,
    /// Objects in the scene.
    pub objects: usize,
    /// Scene index within its cell.
    pub scene: usize,
    /// Repetition.
    pub rep: usize,
    /// Method.
    pub method: Method,
    /// Actions executed (the cap for an unsolved run).
    pub actions: usize,
    /// Whether the task completed within the cap.
    pub solved: bool,
    /// Mean selection time per action (ms); NaN for a run of no action.
    pub select_ms_mean: f64,
    /// Why an unsolved run stopped.
    pub stopped: Option<String>,
    /// With kinematics: mean time to plan an action's motion (ms, the actions tried before it
    /// included); NaN without.
    pub plan_ms_mean: f64,
    /// With kinematics: trajectory samples in which the arm or what it carried met a true
    /// object.
    pub collisions: usize,
    /// With kinematics: trajectory samples in which the open jaws met the object they went
    /// for, or had let go of (not among `collisions`).
    pub jaw_contacts: usize,
    /// Whether it saw the world through the camera (`depth`) or from the true objects.
    pub perception: bool,
    /// With perception: what must never happen, counted.
    pub safety: Option<crate::world::perceived::Safety>,
    /// Why an unsolved run ended.
    pub cause: Option<Cause>,
}

/// The run seed of one (size, n, scene, rep, method).
pub fn run_seed(seed: u64, size: Size, n: usize, scene: usize, rep: usize, method: Method) -> u64 {
    let mut h = seed ^ 0x9e37_79b9_7f4a_7c15;
    for x in [
        size as u64,
        n as u64,
        scene as u64,
        rep as u64,
        method as u64,
    ] {
        h = (h ^ x).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        h ^= h >> 31;
    }
    h
}

/// The study's scenes: `(size, n, index) → scene`.
pub fn study_scenes(seed: u64) -> Result<BTreeMap<(Size, usize, usize), Scene>> {
    design_scenes(seed, &Design::thesis())
}

/// The scenes of a design, by (size, N, index).
pub fn design_scenes(seed: u64, design: &Design) -> Result<BTreeMap<(Size, usize, usize), Scene>> {
    let mut m = BTreeMap::new();
    for &size in &design.sizes {
        for &n in &design.counts {
            for i in 0..SCENES {
                m.insert((size, n, i), random_scene(size, n, i, seed)?);
            }
        }
    }
    Ok(m)
}

/// Runs the whole study; runs are spread over `jobs` threads, each with its own scratch, and
/// every run is seeded on its own so the results do not depend on the threads. With
/// perception every run is made twice with the same seed, through the camera and from the
/// true objects, so that the two can be compared run by run.
pub fn run_study(cfg: &StudyConfig) -> Result<Vec<Run>> {
    let scenes = design_scenes(cfg.seed, &cfg.design)?;
    let modes: &[bool] = if cfg.episode.perception {
        &[false, true]
    } else {
        &[false]
    };
    let mut work = Vec::new();
    for (&(size, n, i), _) in scenes.iter() {
        for rep in 0..cfg.reps {
            for method in METHODS {
                for &seen in modes {
                    work.push((size, n, i, rep, method, seen));
                }
            }
        }
    }
    let bar = if cfg.progress {
        ProgressBar::new(work.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} runs {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let results = crate::studies::pool::par_map(
        &work,
        cfg.jobs,
        || Box::new(Scratch::<CELLS, RAYS>::new()),
        |scratch, &(size, n, i, rep, method, seen)| {
            let scene = &scenes[&(size, n, i)];
            let mut rng = ChaCha8Rng::seed_from_u64(run_seed(cfg.seed, size, n, i, rep, method));
            let episode = cfg.episode.with_perception(seen);
            let r =
                run_episode(scene, method, &episode, &mut rng, scratch, |_, _| {}).map(|o| Run {
                    size,
                    objects: n,
                    scene: i,
                    rep,
                    method,
                    actions: o.actions,
                    solved: o.solved,
                    select_ms_mean: if o.select_ms.is_empty() {
                        f64::NAN
                    } else {
                        o.select_ms.iter().sum::<f64>() / o.select_ms.len() as f64
                    },
                    plan_ms_mean: {
                        let ms: Vec<f64> = o
                            .steps
                            .iter()
                            .filter_map(|s| s.motion.as_ref().map(|m| m.plan_ms))
                            .collect();
                        if ms.is_empty() {
                            f64::NAN
                        } else {
                            ms.iter().sum::<f64>() / ms.len() as f64
                        }
                    },
                    collisions: o.collisions,
                    jaw_contacts: o.jaw_contacts,
                    perception: seen,
                    safety: o.safety,
                    cause: cause_of(&o),
                    stopped: o.stopped,
                });
            bar.set_message(format!(
                "{}{} {} N={} scene {} rep {}",
                method.name(),
                if seen { " (depth)" } else { "" },
                size.name(),
                n,
                i,
                rep
            ));
            bar.inc(1);
            r
        },
    );
    bar.finish_and_clear();
    results.into_iter().collect()
}

fn write_csv(runs: &[Run], kinematics: bool, path: &Path) -> Result<()> {
    let mut s = String::from(
        "size,objects,scene,rep,method,actions,solved,select_ms_mean,kinematics,plan_ms_mean,collisions,jaw_contacts,perception,phantom_picks,placed_on_objects,placed_in_occluded,cause\n",
    );
    for r in runs {
        let ms = if r.select_ms_mean.is_nan() {
            String::new()
        } else {
            format!("{:.4}", r.select_ms_mean)
        };
        let plan = if r.plan_ms_mean.is_nan() {
            String::new()
        } else {
            format!("{:.4}", r.plan_ms_mean)
        };
        let sf = r.safety.unwrap_or_default();
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.size.name(),
            r.objects,
            r.scene,
            r.rep,
            r.method.name(),
            r.actions,
            r.solved,
            ms,
            if kinematics { "on" } else { "off" },
            plan,
            r.collisions,
            r.jaw_contacts,
            if r.perception { "depth" } else { "truth" },
            sf.phantom_picks,
            sf.placed_on_objects,
            sf.placed_in_occluded,
            r.cause.map_or("", Cause::name)
        );
    }
    std::fs::write(path, s).with_context(|| format!("writing {}", path.display()))
}

fn actions_of<'a>(runs: &'a [Run], f: impl Fn(&Run) -> bool + 'a) -> Vec<f64> {
    runs.iter()
        .filter(|r| f(r))
        .map(|r| r.actions as f64)
        .collect()
}

fn fmt_ci(v: &[f64]) -> String {
    let (m, h) = mean_ci(v);
    format!("{m:.2} ± {h:.2}")
}

fn anova_table(rows: &[AnovaRow]) -> String {
    let mut s = String::from(
        "| Source | Sum Sq. | D.F. | Mean Sq. | F | Prob>F |\n|---|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let opt = |x: f64, p: usize| {
            if x.is_nan() {
                String::new()
            } else {
                format!("{x:.p$}")
            }
        };
        let _ = writeln!(
            s,
            "| {} | {:.3} | {} | {} | {} | {} |",
            r.source,
            r.ss,
            r.df,
            opt(r.ms, 3),
            opt(r.f, 2),
            opt(r.p, 4)
        );
    }
    s
}

/// Writes `results.csv`, `summary.md`, the plots and a picture of one scene's belief.
pub fn write_outputs(all: &[Run], cfg: &StudyConfig, dir: &Path, wall_s: f64) -> Result<String> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_csv(all, cfg.episode.kinematics, &dir.join("results.csv"))?;
    let e = &cfg.episode;
    // With perception the study's tables are of the runs through the camera; the runs from
    // the true objects are there to compare with.
    let depth: Vec<Run> = all.iter().filter(|r| r.perception).cloned().collect();
    let runs: &[Run] = if e.perception { &depth } else { all };
    let mut s = String::new();
    let d = &cfg.design;
    overview(&mut s, runs, cfg, wall_s);
    causes_section(&mut s, all);
    if e.kinematics {
        arm_section(&mut s, runs);
    }
    if e.perception {
        perception_section(&mut s, all, runs);
    }
    actions_section(&mut s, runs, d);
    if d.is_thesis() {
        anova_section(&mut s, runs);
    }
    timing_section(&mut s, runs, cfg);
    if d.is_thesis() {
        s += &findings(runs);
    }

    let _ = writeln!(s, "\n## Figures\n");
    let mut plots: Vec<(&str, &str, &str, Vec<Series>)> = vec![
        (
            "fig4_4_objects.png",
            "Actions by number of objects (Fig. 4.4)",
            "objects N",
            vec![series_by(
                "",
                d.counts
                    .iter()
                    .map(|&n| (n.to_string(), actions_of(runs, move |r| r.objects == n))),
            )],
        ),
        (
            "fig4_5_size.png",
            "Actions by task-space size (Fig. 4.5)",
            "size S",
            vec![series_by(
                "",
                d.sizes
                    .iter()
                    .map(|&z| (z.name().to_string(), actions_of(runs, move |r| r.size == z))),
            )],
        ),
        (
            "fig4_6_method.png",
            "Actions by method (Fig. 4.6)",
            "method M",
            vec![series_by(
                "",
                METHODS.iter().map(|&m| {
                    (
                        m.name().to_string(),
                        actions_of(runs, move |r| r.method == m),
                    )
                }),
            )],
        ),
        (
            "fig4_7_method_size.png",
            "Actions by method and size (Fig. 4.7)",
            "size S",
            METHODS
                .iter()
                .map(|&m| {
                    series_by(
                        m.name(),
                        d.sizes.iter().map(|&z| {
                            (
                                z.name().to_string(),
                                actions_of(runs, move |r| r.method == m && r.size == z),
                            )
                        }),
                    )
                })
                .collect(),
        ),
        (
            "fig4_8_method_objects.png",
            "Actions by method and number of objects (Fig. 4.8)",
            "objects N",
            METHODS
                .iter()
                .map(|&m| {
                    series_by(
                        m.name(),
                        d.counts.iter().map(|&n| {
                            (
                                n.to_string(),
                                actions_of(runs, move |r| r.method == m && r.objects == n),
                            )
                        }),
                    )
                })
                .collect(),
        ),
    ];
    if d.sizes.len() < 2 {
        // One task space: no figure by size.
        plots.retain(|(file, ..)| !file.contains("size"));
    }
    for (file, title, xl, series) in plots.iter() {
        mean_ci_plot(&dir.join(file), title, xl, series)?;
        let _ = writeln!(s, "- `{file}`: {title}");
    }
    // The first belief of the design's most crowded scene of each size (Figs. 3.6, 4.3).
    let scenes = design_scenes(cfg.seed, d)?;
    let mut pictures = Vec::new();
    for &z in &d.sizes {
        let n = d.counts.iter().copied().max().unwrap_or(0);
        let n = if d.is_thesis() && z == Size::Small {
            4
        } else {
            n
        };
        let Some(scene) = scenes.get(&(z, n, 0)) else {
            continue;
        };
        let file = format!("belief_{}{n}_scene0.png", z.name());
        crate::report::belief_picture::write_belief_png(
            &World::new(scene)?.belief,
            &dir.join(&file),
        )?;
        pictures.push(format!("`{file}`"));
    }
    let _ = writeln!(s, "- {}: the first belief of a scene of each size (Figs. 3.6, 4.3): objects in colour, occluded voxels black, table green; left from behind the table, right from above", pictures.join(", "));
    std::fs::write(dir.join("summary.md"), &s)
        .with_context(|| format!("writing {}", dir.join("summary.md").display()))?;
    Ok(s)
}

/// The summary's title, the study's settings, solved counts and the unsolved runs.
fn overview(s: &mut String, runs: &[Run], cfg: &StudyConfig, wall_s: f64) {
    let e = &cfg.episode;
    let d = &cfg.design;
    let title = if d.is_thesis() {
        "the simulation study of 4.2".to_string()
    } else {
        format!(
            "the extended study ({} table, N = {})",
            d.sizes
                .iter()
                .map(|z| z.name())
                .collect::<Vec<_>>()
                .join(" and "),
            d.counts
                .iter()
                .map(|n| n.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let _ = writeln!(s, "# GPMP vs random on singulation: {title}\n");
    let _ = writeln!(
        s,
        "{} runs ({} scenes × {} repetitions × 2 methods), seed {}, in {:.1} s on {} thread(s). \
         β = {}, V_max_unknown = {} voxels, e_s = {} m, 2 cm voxels, placement error σ = {} m, \
         dilation {} cell(s), action cap {}, GPMP ties broken {}. A run that hits the cap counts as unsolved with the cap as its action count.\n",
        runs.len(),
        d.scenes(),
        cfg.reps,
        cfg.seed,
        wall_s,
        cfg.jobs,
        e.task.beta,
        e.task.v_max_unknown,
        e.task.e_s,
        e.place_sigma,
        e.planner.margin_cells,
        e.max_actions,
        if e.ties_first { "by enumeration order" } else { "uniformly at random" }
    );
    let unsolved: Vec<&Run> = runs.iter().filter(|r| !r.solved).collect();
    for m in METHODS {
        let n = runs.iter().filter(|r| r.method == m).count();
        let k = runs.iter().filter(|r| r.method == m && r.solved).count();
        let _ = writeln!(s, "- {}: {k}/{n} solved", m.name());
    }
    if !unsolved.is_empty() {
        let _ = writeln!(
            s,
            "\nUnsolved runs (kept in every table with their action count):\n"
        );
        for r in &unsolved {
            let _ = writeln!(
                s,
                "- {} N={} scene {} rep {} {}: {}",
                r.size.name(),
                r.objects,
                r.scene,
                r.rep,
                r.method.name(),
                r.stopped.as_deref().unwrap_or("?")
            );
        }
    }
}

/// Why the unsolved runs ended, counted per method (and, with perception, per way of seeing).
fn causes_section(s: &mut String, all: &[Run]) {
    if all.iter().all(|r| r.solved) {
        return;
    }
    // Each column: a method, and with perception whether through the camera.
    let seen_both = all.iter().any(|r| r.perception);
    let mut columns: Vec<(String, Method, Option<bool>)> = Vec::new();
    for m in METHODS {
        if seen_both {
            columns.push((format!("{} (true objects)", m.name()), m, Some(false)));
            columns.push((format!("{} (camera)", m.name()), m, Some(true)));
        } else {
            columns.push((m.name().to_string(), m, None));
        }
    }
    let of = |r: &Run, m: Method, seen: Option<bool>| {
        r.method == m && seen.is_none_or(|v| r.perception == v)
    };
    let _ = writeln!(
        s,
        "\n## Why runs ended unsolved\n\nWhen no action could be carried out, the refusals of that last round; at the cap, the cap itself if the unseen volume still shrank over the last {WINDOW} actions, else the refusals met over them (most often met first), else a stalled reveal.\n"
    );
    let head: Vec<&str> = columns.iter().map(|(h, _, _)| h.as_str()).collect();
    let _ = writeln!(s, "| cause | {} |", head.join(" | "));
    let _ = writeln!(s, "|---|{}", "---:|".repeat(columns.len()));
    for c in CAUSES {
        let counts: Vec<String> = columns
            .iter()
            .map(|&(_, m, seen)| {
                all.iter()
                    .filter(|r| of(r, m, seen) && r.cause == Some(c))
                    .count()
                    .to_string()
            })
            .collect();
        let _ = writeln!(s, "| {} | {} |", c.name(), counts.join(" | "));
    }
    let unsolved: Vec<String> = columns
        .iter()
        .map(|&(_, m, seen)| {
            all.iter()
                .filter(|r| of(r, m, seen) && !r.solved)
                .count()
                .to_string()
        })
        .collect();
    let _ = writeln!(s, "| **unsolved** | {} |", unsolved.join(" | "));
}

/// The arm's figures: contacts with the true objects and motion-planning time.
fn arm_section(s: &mut String, runs: &[Run]) {
    let _ = writeln!(
        s,
        "\n## The arm (kinematics on)\n\nEvery action planned with the reference arm (grasp, IK, RRT-connect, smoothing) and executed at the 4 ms drive cycle against the true objects.\n"
    );
    let total: usize = runs.iter().map(|r| r.collisions).sum();
    let jaws: usize = runs.iter().map(|r| r.jaw_contacts).sum();
    let _ = writeln!(
        s,
        "- trajectory samples in collision with a true object, over all {} runs: **{total}**; samples in which the open jaws met the object they went for (or had let go of), a fit narrower than its object or off it by more than the jaws' clearance: **{jaws}**",
        runs.len()
    );
    for m in METHODS {
        let hit: Vec<&Run> = runs
            .iter()
            .filter(|r| r.method == m && r.collisions + r.jaw_contacts > 0)
            .collect();
        if !hit.is_empty() {
            let _ = writeln!(
                s,
                "- {}: {} and {} samples in {} runs ({})",
                m.name(),
                hit.iter().map(|r| r.collisions).sum::<usize>(),
                hit.iter().map(|r| r.jaw_contacts).sum::<usize>(),
                hit.len(),
                hit.iter()
                    .map(|r| format!(
                        "{} N={} scene {} rep {}{}",
                        r.size.name(),
                        r.objects,
                        r.scene,
                        r.rep,
                        if r.perception { " camera" } else { "" }
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    for m in METHODS {
        let ms: Vec<f64> = runs
            .iter()
            .filter(|r| r.method == m && !r.plan_ms_mean.is_nan())
            .map(|r| r.plan_ms_mean)
            .collect();
        let (mean, half) = mean_ci(&ms);
        let _ = writeln!(
            s,
            "- {}: motion planning per action {mean:.1} ± {half:.1} ms (mean over runs ± 95 % CI)",
            m.name()
        );
    }
}

/// The closed loop's safety counts and its comparison with the runs from the true objects.
fn perception_section(s: &mut String, all: &[Run], runs: &[Run]) {
    let total = runs
        .iter()
        .filter_map(|r| r.safety)
        .fold(crate::world::perceived::Safety::default(), |a, b| a + b);
    let _ = writeln!(
        s,
        "\n## Perception in the loop\n\nThe tables below are of the {} runs that saw the world through rendered noisy frames, segmentation and Algorithm 3, never the true objects; each was also run from the true objects with the same seed (`perception` = `truth` in results.csv). Over all {} runs through the camera: picks of nothing **{}**, places on a true object **{}**, places over occluded cells **{}**.\n",
        runs.len(),
        runs.len(),
        total.phantom_picks,
        total.placed_on_objects,
        total.placed_in_occluded
    );
    s.push_str(&truth_vs_depth(all, total));
}

/// Mean actions with 95 % CIs by every grouping of the factors (Figs. 4.4–4.8).
fn actions_section(s: &mut String, runs: &[Run], d: &Design) {
    let _ = writeln!(s, "\n## Actions to solve: mean ± 95 % CI (Figs. 4.4–4.8)\n");
    let _ = writeln!(s, "| grouping | level | actions |\n|---|---|---:|");
    for m in METHODS {
        let _ = writeln!(
            s,
            "| method | {} | {} |",
            m.name(),
            fmt_ci(&actions_of(runs, move |r| r.method == m))
        );
    }
    for &z in &d.sizes {
        let _ = writeln!(
            s,
            "| size | {} | {} |",
            z.name(),
            fmt_ci(&actions_of(runs, move |r| r.size == z))
        );
    }
    for &n in &d.counts {
        let _ = writeln!(
            s,
            "| objects | {n} | {} |",
            fmt_ci(&actions_of(runs, move |r| r.objects == n))
        );
    }
    for m in METHODS {
        for &z in &d.sizes {
            let _ = writeln!(
                s,
                "| method × size | {} {} | {} |",
                m.name(),
                z.name(),
                fmt_ci(&actions_of(runs, move |r| r.method == m && r.size == z))
            );
        }
    }
    for m in METHODS {
        for &n in &d.counts {
            let _ = writeln!(
                s,
                "| method × objects | {} {n} | {} |",
                m.name(),
                fmt_ci(&actions_of(runs, move |r| r.method == m && r.objects == n))
            );
        }
    }
    let _ = writeln!(s, "\nEvery cell (method × size × objects):\n\n| size | N | GPMP | random |\n|---|---:|---:|---:|");
    for &z in &d.sizes {
        for &n in &d.counts {
            let g = actions_of(runs, move |r| {
                r.method == Method::Gpmp && r.size == z && r.objects == n
            });
            let q = actions_of(runs, move |r| {
                r.method == Method::Random && r.size == z && r.objects == n
            });
            let _ = writeln!(
                s,
                "| {} | {n} | {} | {} |",
                z.name(),
                fmt_ci(&g),
                fmt_ci(&q)
            );
        }
    }
}

/// The three-way ANOVA of Table 4.1, on cell means and on all runs.
fn anova_section(s: &mut String, runs: &[Run]) {
    // ANOVA: factors M (method), N (objects), S (size).
    let cell = |m: Method, n: usize, z: Size| {
        actions_of(runs, move |r| {
            r.method == m && r.objects == n && r.size == z
        })
    };
    let all: Vec<Vec<Vec<Vec<f64>>>> = METHODS
        .iter()
        .map(|&m| {
            OBJECT_COUNTS
                .iter()
                .map(|&n| SIZES.iter().map(|&z| cell(m, n, z)).collect())
                .collect()
        })
        .collect();
    let means: Vec<Vec<Vec<Vec<f64>>>> = all
        .iter()
        .map(|a| {
            a.iter()
                .map(|b| b.iter().map(|c| vec![mean_ci(c).0]).collect())
                .collect()
        })
        .collect();
    let _ = writeln!(s, "\n## 3-way fixed-effects ANOVA (Table 4.1)\n\nOn the 12 cell means, as the thesis computed it (the three-way interaction is the error term):\n");
    match anova3(["M", "N", "S"], &means) {
        Some(rows) => s.push_str(&anova_table(&rows)),
        None => s.push_str("(not computable: the design is unbalanced)\n"),
    }
    let _ = writeln!(
        s,
        "\nOn all runs (the three-way interaction a term, the error within cells):\n"
    );
    match anova3(["M", "N", "S"], &all) {
        Some(rows) => s.push_str(&anova_table(&rows)),
        None => s.push_str("(not computable: the design is unbalanced)\n"),
    }
}

/// Selection time per action by size and object count (Table 4.2).
fn timing_section(s: &mut String, runs: &[Run], cfg: &StudyConfig) {
    let _ = writeln!(
        s,
        "\n## Selection time per action (Table 4.2), ms, mean ± 95 % CI over runs\n"
    );
    let _ = writeln!(s, "| S | N | random | GPMP |\n|---|---:|---:|---:|");
    for &z in &cfg.design.sizes {
        for &n in &cfg.design.counts {
            let t = |m: Method| -> Vec<f64> {
                runs.iter()
                    .filter(|r| {
                        r.method == m && r.size == z && r.objects == n && !r.select_ms_mean.is_nan()
                    })
                    .map(|r| r.select_ms_mean)
                    .collect()
            };
            let (a, b) = (mean_ci(&t(Method::Random)), mean_ci(&t(Method::Gpmp)));
            let _ = writeln!(
                s,
                "| {} | {n} | {:.3} ± {:.3} | {:.3} ± {:.3} |",
                z.name(),
                a.0,
                a.1,
                b.0,
                b.1
            );
        }
    }
    let _ = writeln!(s, "\nTimes are wall-clock per selection while {} run(s) shared the machine; the single-threaded figure is `cargo bench -p gpmp-core --bench select`.", cfg.jobs);
}

/// The comparison of the runs through the camera with the same runs from the true objects,
/// and the closed loop's targets checked.
fn truth_vs_depth(all: &[Run], unsafe_total: crate::world::perceived::Safety) -> String {
    let mut s = String::from(
        "| method | solved (truth) | solved (depth) | actions (truth) | actions (depth) | more actions |\n|---|---:|---:|---:|---:|---:|\n",
    );
    // GPMP's solved share through the camera and its extra actions (%).
    let (mut solved_share, mut more_actions) = (0.0, 0.0);
    for m in METHODS {
        let of = |seen: bool| move |r: &Run| r.method == m && r.perception == seen;
        let (t, d) = (actions_of(all, of(false)), actions_of(all, of(true)));
        let solved = |seen: bool| all.iter().filter(|r| of(seen)(r) && r.solved).count();
        let more = 100.0 * (mean_ci(&d).0 / mean_ci(&t).0 - 1.0);
        let _ = writeln!(
            s,
            "| {} | {}/{} | {}/{} | {} | {} | {more:+.1} % |",
            m.name(),
            solved(false),
            t.len(),
            solved(true),
            d.len(),
            fmt_ci(&t),
            fmt_ci(&d),
        );
        if m == Method::Gpmp {
            solved_share = solved(true) as f64 / d.len().max(1) as f64;
            more_actions = more;
        }
    }
    let holds = |ok: bool| if ok { "holds" } else { "FAILS" };
    let bad = unsafe_total.total();
    let _ = writeln!(
        s,
        "\nTargets of the closed loop: GPMP solves ≥ 90 % through the camera: {} ({:.1} %); needs ≤ 25 % more actions than from the true objects: {} ({more_actions:+.1} %); nothing unsafe in any run: {} ({bad}).\n",
        holds(solved_share >= 0.9),
        100.0 * solved_share,
        holds(more_actions <= 25.0),
        holds(bad == 0),
    );
    s
}

fn series_by(name: &str, groups: impl Iterator<Item = (String, Vec<f64>)>) -> Series {
    Series {
        name: name.to_string(),
        points: groups
            .map(|(k, v)| {
                let (m, h) = mean_ci(&v);
                (k, m, h)
            })
            .collect(),
    }
}

/// The thesis's findings, checked on these runs; a failure is reported, not hidden.
fn findings(runs: &[Run]) -> String {
    let mut s = String::from("\n## The thesis's findings on these runs\n\n");
    let mean = |f: &dyn Fn(&Run) -> bool| {
        mean_ci(
            &runs
                .iter()
                .filter(|r| f(r))
                .map(|r| r.actions as f64)
                .collect::<Vec<_>>(),
        )
    };
    let mut cells_ok = 0;
    let mut cells = 0;
    let mut failures = Vec::new();
    for z in SIZES {
        for n in OBJECT_COUNTS {
            let g = mean(&|r| r.method == Method::Gpmp && r.size == z && r.objects == n).0;
            let q = mean(&|r| r.method == Method::Random && r.size == z && r.objects == n).0;
            cells += 1;
            if g < q {
                cells_ok += 1;
            } else {
                failures.push(format!(
                    "{} N={}: GPMP {g:.2} vs random {q:.2}",
                    z.name(),
                    n
                ));
            }
        }
    }
    let verdict = |ok: bool| if ok { "holds" } else { "FAILS" };
    let _ = writeln!(s, "1. GPMP needs fewer actions than random in every (S, N) cell: {} ({cells_ok}/{cells} cells){}", verdict(cells_ok == cells), if failures.is_empty() { String::new() } else { format!(" — {}", failures.join("; ")) });
    let (l, sm) = (
        mean(&|r| r.size == Size::Large).0,
        mean(&|r| r.size == Size::Small).0,
    );
    let _ = writeln!(
        s,
        "2. Small scenes need more actions than large ones: {} (small {sm:.2}, large {l:.2})",
        verdict(sm > l)
    );
    let by_n: Vec<f64> = OBJECT_COUNTS
        .iter()
        .map(|&n| mean(&|r| r.objects == n).0)
        .collect();
    let mono = by_n.windows(2).all(|w| w[1] > w[0]);
    let _ = writeln!(
        s,
        "3. More objects need more actions: {} (N = 4, 5, 6: {})",
        verdict(mono),
        by_n.iter()
            .map(|x| format!("{x:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let (gh, qh) = (
        mean(&|r| r.method == Method::Gpmp).1,
        mean(&|r| r.method == Method::Random).1,
    );
    let mut narrower = 0;
    for z in SIZES {
        for n in OBJECT_COUNTS {
            let a = mean(&|r| r.method == Method::Gpmp && r.size == z && r.objects == n).1;
            let b = mean(&|r| r.method == Method::Random && r.size == z && r.objects == n).1;
            if a < b {
                narrower += 1;
            }
        }
    }
    let _ = writeln!(s, "4. GPMP's CI is narrower than random's: {} (overall ±{gh:.2} vs ±{qh:.2}; narrower in {narrower}/{cells} cells)", verdict(gh < qh));
    s
}
