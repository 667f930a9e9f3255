//! Work spread over threads: every job done once by one of `threads` workers, each with its
//! own working state (a planner's scratch), and each result put in its job's place — so the
//! output does not depend on which worker ran what.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// `work(state, job)` for every job, on `threads` threads (at least one), each thread with a
/// `state()` of its own; the results in job order. A worker that panics makes this panic
/// (as `std::thread::scope` does), so every job has its result.
pub fn par_map<J: Sync, S, R: Send>(
    jobs: &[J],
    threads: usize,
    state: impl Fn() -> S + Sync,
    work: impl Fn(&mut S, &J) -> R + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<R>>> = Mutex::new((0..jobs.len()).map(|_| None).collect());
    std::thread::scope(|sc| {
        for _ in 0..threads.max(1).min(jobs.len().max(1)) {
            sc.spawn(|| {
                let mut st = state();
                loop {
                    let j = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(j) else { break };
                    let r = work(&mut st, job);
                    results.lock().unwrap_or_else(|p| p.into_inner())[j] = Some(r);
                }
            });
        }
    });
    results
        .into_inner()
        .unwrap_or_else(|p| p.into_inner())
        .into_iter()
        .flatten()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_job_once_in_job_order_whatever_the_threads() {
        let jobs: Vec<u64> = (0..1000).collect();
        for threads in [0, 1, 2, 7] {
            let out = par_map(
                &jobs,
                threads,
                || 0u64,
                |seen, &j| {
                    *seen += 1;
                    j * j
                },
            );
            assert_eq!(out, jobs.iter().map(|j| j * j).collect::<Vec<_>>());
        }
        assert!(par_map(&[] as &[u8], 2, || (), |_, &j| j).is_empty());
    }
}
