//! `gpmp-hil scene`: write one of the study's scenes as a TOML scene file (a template for your own).

use crate::cmd::args::*;
use anyhow::{Context, Result};
use gpmp_core::scenes::tabletop::Size;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    study: StudySceneArgs,
    /// Where to write it (stdout if absent).
    #[arg(long)]
    out: Option<PathBuf>,
}

impl Args {
    pub fn run(self) -> Result<()> {
        let Args { study, out } = self;
        {
            let sc = study.scene()?;
            let StudySceneArgs {
                size,
                objects,
                seed,
                index,
            } = study;
            let text = format!("# gpmp scene file: study scene {index} of the {} task space with {objects} objects (seed {seed})\n{}", Size::from(size).name(), sc.to_toml()?);
            match out {
                Some(p) => {
                    std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?
                }
                None => print!("{text}"),
            }
            Ok(())
        }
    }
}
