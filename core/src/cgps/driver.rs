//! The in-process driver: Algorithm 1 with the jobs of an iteration run in parallel by rayon.

use rayon::prelude::*;

use super::job::{TrajectoryResult, run_job};
use super::record::IterationRecord;
use super::state::Cgps;
use crate::error::Result;
use crate::problem::{Problem, Split};

/// Runs one whole iteration of Algorithm 1 in this process and returns its record.
pub fn run_iteration(cgps: &mut Cgps, problem: &dyn Problem) -> Result<IterationRecord> {
    let jobs = cgps.jobs()?;
    let results: Vec<TrajectoryResult> = jobs
        .par_iter()
        .map(|job| run_job(job, problem.condition(Split::Train, job.condition)))
        .collect::<Result<_>>()?;
    cgps.complete_iteration(results, problem)
}

/// Runs the remaining iterations, calling `on_record` with each iteration's record (the
/// structured log line: costs per condition for q and π, KL, λ statistics, timings).
pub fn run_in_process(
    cgps: &mut Cgps,
    problem: &dyn Problem,
    on_record: &mut dyn FnMut(&IterationRecord),
) -> Result<()> {
    while !cgps.is_finished() {
        let record = run_iteration(cgps, problem)?;
        on_record(&record);
    }
    Ok(())
}
