use anyhow::Result;
use gpmp_core::planner::Scratch;
use gpmp_hil::sim::{run_episode, EpisodeConfig, Method};
use gpmp_hil::study::{random_scene, Size};
use gpmp_hil::{CELLS, RAYS};
use rand::SeedableRng;

fn main() -> Result<()> {
    let mut scratch: Box<Scratch<CELLS, RAYS>> = Box::new(Scratch::new());
    for size in [Size::Large, Size::Small] {
        for method in [Method::Gpmp, Method::Random] {
            let s = random_scene(size, 6, 0, 1)?;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            let t = std::time::Instant::now();
            let out = run_episode(
                &s,
                method,
                &EpisodeConfig::default(),
                &mut rng,
                &mut scratch,
                |w, st| {
                    if method == Method::Gpmp {
                        println!(
                            "  {} rv {} deff {:.3} occ {} {:.1}ms",
                            st.name,
                            st.revealed,
                            st.d_eff,
                            w.belief.occluded_count(),
                            st.select_ms
                        );
                    }
                },
            )?;
            println!(
                "{:?} {:?}: actions {} solved {} {:?} mean ms {:.2} total {:?}",
                size,
                method,
                out.actions,
                out.solved,
                out.stopped,
                out.select_ms.iter().sum::<f64>() / out.select_ms.len().max(1) as f64,
                t.elapsed()
            );
        }
    }
    Ok(())
}
