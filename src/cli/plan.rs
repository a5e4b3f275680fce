//! `granjet plan CAMPAIGN`: list the jobs and their estimated cost; runs nothing.

use clap::Args;
use granjet::campaign::Campaign;
use granjet::engine::cost::{self, human, JobCost};
use std::path::PathBuf;

/// Arguments of `granjet plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The campaign file (TOML).
    campaign: PathBuf,
    /// Jobs run at once, as `granjet run --jobs` (the estimate gives each
    /// thread a core).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    jobs: u16,
    /// Threads per job, as `granjet run --threads`.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    threads: u16,
}

/// Run it.
pub fn run(a: PlanArgs) -> granjet::error::Result<()> {
    let c = Campaign::load(&a.campaign)?;
    let (jobs, threads) = (usize::from(a.jobs), usize::from(a.threads));
    println!(
        "campaign {} ({}): {} jobs",
        c.name,
        a.campaign.display(),
        c.jobs.len()
    );
    println!(
        "{:<16}  {:<4}  {:>5}  {:<10}  {:>5}  {:>5}  {:>7}  {:>8}  {:>10}",
        "job id", "disp", "mu_p", "material", "phi0", "seed", "grains", "steps", "est. time"
    );
    let costs: Vec<JobCost> = c.jobs.iter().map(|j| JobCost::estimate(&j.spec)).collect();
    for (j, cost) in c.jobs.iter().zip(&costs) {
        println!(
            "{:<16}  {:<4}  {:>5}  {:<10}  {:>5}  {:>5}  {:>7}  {:>8}  {:>10}",
            j.id,
            format!("{:?}", j.dispersity).to_lowercase(),
            j.mu_p,
            j.material,
            j.phi0,
            j.seed,
            cost.grains,
            cost.steps,
            human(cost.seconds_on(threads))
        );
    }
    let one_core: f64 = costs.iter().map(JobCost::seconds).sum();
    println!(
        "total: {} on one core ({:.2e} grain-steps at {:.1e} grain-steps/s frictionless, {:.1e} frictional: \
         the reference jobs' measured rates)",
        human(one_core),
        costs.iter().map(JobCost::grain_steps).sum::<f64>(),
        cost::GRAIN_STEPS_PER_SECOND_FRICTIONLESS,
        cost::GRAIN_STEPS_PER_SECOND_FRICTIONAL
    );
    let wall = cost::makespan(costs.iter().map(|k| k.seconds_on(threads)), jobs);
    let cores = jobs * threads;
    let mut line = format!(
        "with --jobs {jobs} --threads {threads}: {} of wall time on {cores} core{} (jobs in campaign \
         order, each to the first free worker)",
        human(wall),
        if cores == 1 { "" } else { "s" }
    );
    if threads > 1 {
        let sped = costs.iter().filter(|k| k.speedup(threads) > 1.0).count();
        let (grains, speedup) = cost::THREAD_SPEEDUP;
        line += &format!(
            "; threads speed up {sped} of the {} jobs, those of at least {}k grains, by {speedup}x: \
             the speed-up measured on a whole job of that size on two threads (more count as two)",
            costs.len(),
            grains / 1000
        );
    }
    println!("{line}");
    let have = std::thread::available_parallelism().map_or(1, usize::from);
    if cores > have {
        println!(
            "note: this machine has {have} cores for the {cores} threads: they would share cores, \
             and the jobs take longer than estimated"
        );
    }
    Ok(())
}
