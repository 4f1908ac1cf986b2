//! The sweep's work pool: rayon runs the jobs on a pool of the asked size and collects the
//! results in the jobs' order whoever ran them; this module adds the overall progress, summed
//! from each job's own fraction done, for the progress bar.

use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

/// Progress is counted in these units per job.
const UNITS_PER_JOB: u64 = 1000;

/// The number of threads to use by default: the machine's cores (1 if it cannot tell).
pub fn default_threads() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// Runs `work` on every job with up to `threads` threads and returns the results in job
/// order. `work` gets a callback for its own fraction done; `progress` hears the overall
/// fraction done (from any thread). A panic in a job is re-raised here.
pub fn map_in_parallel<J, T, F>(
    jobs: &[J],
    threads: usize,
    work: F,
    progress: &(dyn Fn(f64) + Sync),
) -> Vec<T>
where
    J: Sync,
    T: Send,
    F: Fn(&J, &mut dyn FnMut(f64)) -> T + Sync,
{
    let done_units = AtomicU64::new(0);
    let total_units = (jobs.len() as u64 * UNITS_PER_JOB).max(1);
    let run_one = |job: &J| {
        // Each job adds only what it gained since its last report, so the total needs no
        // per-job table and every report is one atomic add.
        let mut reported = 0u64;
        let mut report = |fraction: f64| {
            let units = (fraction.clamp(0.0, 1.0) * UNITS_PER_JOB as f64) as u64;
            if units > reported {
                let total =
                    done_units.fetch_add(units - reported, Ordering::Relaxed) + (units - reported);
                reported = units;
                progress(total as f64 / total_units as f64);
            }
        };
        let result = work(job, &mut report);
        report(1.0);
        result
    };
    let run_all = || jobs.par_iter().map(run_one).collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.clamp(1, jobs.len().max(1)))
        .build();
    match pool {
        Ok(pool) => pool.install(run_all),
        // No threads to be had (a process limit): rayon's global pool still runs the jobs.
        Err(_) => run_all(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[test]
    fn results_come_back_in_job_order_on_any_number_of_threads() {
        let jobs: Vec<u64> = (0..50).collect();
        for threads in [1, 2, 3, 8, 100] {
            let out = map_in_parallel(
                &jobs,
                threads,
                |&j, report| {
                    // Uneven work, so threads finish out of order.
                    let spin = (50 - j) * 2000;
                    let mut x = j;
                    for k in 0..spin {
                        x = x.wrapping_mul(6364136223846793005).wrapping_add(k);
                        if k % 1000 == 0 {
                            report(k as f64 / spin as f64);
                        }
                    }
                    (j, x)
                },
                &|_| {},
            );
            let order: Vec<u64> = out.iter().map(|r| r.0).collect();
            assert_eq!(order, jobs, "{threads} threads");
        }
    }

    #[test]
    fn progress_rises_to_one_and_no_jobs_is_fine() {
        let seen = Mutex::new(Vec::new());
        let jobs = [1, 2, 3, 4];
        map_in_parallel(
            &jobs,
            2,
            |_, report| {
                report(0.5);
                report(0.25); // going back is ignored
            },
            &|f| seen.lock().expect("lock").push(f),
        );
        let seen = seen.into_inner().expect("lock");
        assert!(seen.iter().all(|&f| (0.0..=1.0).contains(&f)));
        assert_eq!(seen.iter().copied().fold(0.0, f64::max), 1.0);
        let none: Vec<u8> = map_in_parallel(&[] as &[u8], 4, |&j, _| j, &|_| {});
        assert!(none.is_empty());
    }
}
