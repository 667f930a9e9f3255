//! `gpmp-hil osd-report`: perception on the real labelled frames of the mOSD learn set
//! (organized PCD), scored per object against the labels ([`gpmp_hil::studies::osd_report`]).

use anyhow::{bail, Context, Result};
use gpmp_hil::studies::osd_report::{category, score_frame, FrameScore};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The folder of `learnN.pcd` files (labelled organized clouds).
    #[arg(long)]
    data: PathBuf,
    /// Seed of RANSAC's sampling.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write `summary.md` and a picture per frame (`learnN.png`: the fits over the image) here.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Sums over a set of frames.
#[derive(Default)]
struct Tally {
    objects: usize,
    found: usize,
    hits: usize,
    rendered: usize,
    pixels: usize,
    unsafe_points: usize,
    unsafe_above: usize,
    frames_unsafe: usize,
}

impl Tally {
    fn add(&mut self, f: &FrameScore) {
        for s in &f.scores {
            self.objects += 1;
            self.found += usize::from(s.found);
            self.hits += s.hits;
            self.rendered += s.rendered;
            self.pixels += s.pixels;
        }
        self.unsafe_points += f.unsafe_points;
        self.unsafe_above += f.unsafe_above;
        self.frames_unsafe += usize::from(f.unsafe_points > 0);
    }

    fn row(&self, name: &str, frames: usize) -> String {
        let pct = |a: usize, b: usize| {
            if b == 0 {
                "–".to_string()
            } else {
                format!("{:.1} %", 100.0 * a as f64 / b as f64)
            }
        };
        format!(
            "| {name} | {frames} | {}/{} ({}) | {} | {} | {} in {} frames | {} |\n",
            self.found,
            self.objects,
            pct(self.found, self.objects),
            pct(self.hits, self.rendered),
            pct(self.hits, self.pixels),
            self.unsafe_points,
            self.frames_unsafe,
            self.unsafe_above
        )
    }
}

impl Args {
    pub fn run(self) -> Result<()> {
        let mut files: Vec<(u32, PathBuf)> = std::fs::read_dir(&self.data)
            .with_context(|| format!("reading {}", self.data.display()))?
            .filter_map(|e| {
                let p = e.ok()?.path();
                let n = p
                    .file_name()?
                    .to_str()?
                    .strip_prefix("learn")?
                    .strip_suffix(".pcd")?
                    .parse()
                    .ok()?;
                Some((n, p))
            })
            .collect();
        files.sort();
        if files.is_empty() {
            bail!("{}: no learnN.pcd files", self.data.display());
        }
        if let Some(o) = &self.out {
            std::fs::create_dir_all(o).with_context(|| format!("creating {}", o.display()))?;
        }
        let t0 = std::time::Instant::now();
        let mut frames = Vec::new();
        for (n, path) in &files {
            let cloud = gpmp_adapter::formats::pcd::read(path)?;
            let f = score_frame(*n, &cloud, self.seed)
                .with_context(|| format!("{}", path.display()))?;
            if let Some(o) = &self.out {
                let p = o.join(format!("learn{n}.png"));
                f.overlay
                    .save(&p)
                    .with_context(|| format!("writing {}", p.display()))?;
            }
            frames.push(f);
        }
        let mut text = format!(
            "# Perception on the mOSD learn set\n\n{} labelled frames of {}, seed {}, {:.1} s. Intrinsics recovered from the organized points, the world from the supporting plane (`--camera-pose auto`). An object is found when one gpmp object explains at least half of its labelled pixels; precision and recall are over the pixels its primitives, rendered back into the image, are first met in; unsafe points are labelled object points in cells the belief calls free, and those of them more than 1.5 cm above the table (the rest are objects' feet, which the table's filter takes for the table).\n\n| category | frames | objects found | pixel precision | pixel recall | unsafe points | more than 1.5 cm up |\n|---|---:|---:|---:|---:|---:|---:|\n",
            frames.len(),
            self.data.display(),
            self.seed,
            t0.elapsed().as_secs_f64()
        );
        let mut all = Tally::default();
        for cat in ["boxes", "stacked boxes", "occluded", "cylindric"] {
            let mut t = Tally::default();
            let of: Vec<_> = frames.iter().filter(|f| category(f.frame) == cat).collect();
            for f in &of {
                t.add(f);
                all.add(f);
            }
            text += &t.row(cat, of.len());
        }
        text += &all.row("**all**", frames.len());
        let cylinders: Vec<_> = frames
            .iter()
            .flat_map(|f| f.cylinders.iter().map(move |c| (f.frame, c)))
            .collect();
        let fitted: Vec<(f64, f64)> = cylinders.iter().filter_map(|(_, c)| c.fitted).collect();
        let within = fitted
            .iter()
            .filter(|&&(dr, dc)| dr <= 0.01 && dc <= 0.02)
            .count();
        let worst = |f: fn(&(f64, f64)) -> f64| fitted.iter().map(f).fold(0.0, f64::max);
        text += &format!(
            "
Upright cylinders (labelled objects whose points above the table lie on a vertical circle, by least squares): {}; fitted as an upright cylinder {}, of them radius within 1 cm and centre within 2 cm of that circle {} (largest errors {:.1} mm and {:.1} mm).\n",
            cylinders.len(),
            fitted.len(),
            within,
            1000.0 * worst(|x| x.0),
            1000.0 * worst(|x| x.1)
        );
        for (frame, c) in cylinders
            .iter()
            .filter(|(_, c)| c.fitted.is_none_or(|(dr, dc)| dr > 0.01 || dc > 0.02))
        {
            text += &format!(
                "- learn{frame} object {}: circle r {:.1} mm, {}\n",
                c.label,
                1000.0 * c.radius,
                match c.fitted {
                    Some((dr, dc)) => format!(
                        "fit off by {:.1} mm in radius, {:.1} mm at the centre",
                        1000.0 * dr,
                        1000.0 * dc
                    ),
                    None => String::from("not fitted as an upright cylinder"),
                }
            );
        }
        let mut ms: Vec<f64> = frames.iter().map(|f| f.segment_ms).collect();
        ms.sort_by(f64::total_cmp);
        text += &format!(
            "\nSegmentation: median {:.1} ms per 640 × 480 frame (max {:.1}), one thread.\n\n| frame | category | fx, fy, cx, cy | table \\|z\\| median | voxel | primitives | objects | found | unsafe points (more than 1.5 cm up) |\n|---|---|---|---:|---:|---:|---:|---:|---:|\n",
            ms[ms.len() / 2],
            ms[ms.len() - 1]
        );
        for f in &frames {
            let [fx, fy, cx, cy] = f.intrinsics;
            text += &format!(
                "| learn{} | {} | {fx:.2}, {fy:.2}, {cx:.2}, {cy:.2} | {:.1} mm | {:.1} cm | {} | {} | {}/{} | {} ({}) of {} |\n",
                f.frame,
                category(f.frame),
                1000.0 * f.table_z_median,
                100.0 * f.voxel,
                f.primitives,
                f.objects,
                f.scores.iter().filter(|s| s.found).count(),
                f.scores.len(),
                f.unsafe_points,
                f.unsafe_above,
                f.points_in_grid
            );
        }
        print!("{text}");
        if let Some(o) = &self.out {
            let p = o.join("summary.md");
            std::fs::write(&p, &text).with_context(|| format!("writing {}", p.display()))?;
        }
        Ok(())
    }
}
