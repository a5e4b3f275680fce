//! `granjet plan CAMPAIGN`: list the jobs and their estimated cost; runs nothing.

use clap::Args;
use granjet::campaign::Campaign;
use granjet::engine::cost::JobCost;
use std::path::PathBuf;

/// Arguments of `granjet plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The campaign file (TOML).
    campaign: PathBuf,
}

/// Run it.
pub fn run(a: PlanArgs) -> granjet::error::Result<()> {
    let c = Campaign::load(&a.campaign)?;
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
    let mut total = 0.0;
    for j in &c.jobs {
        let cost = JobCost::estimate(&j.spec);
        total += cost.seconds();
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
            granjet::engine::cost::human(cost.seconds())
        );
    }
    println!(
        "total: {} on one core ({:.2e} grain-steps at {:.1e} grain-steps/s frictionless, {:.1e} frictional: \
         the reference jobs' measured rates)",
        granjet::engine::cost::human(total),
        c.jobs.iter().map(|j| JobCost::estimate(&j.spec).grain_steps()).sum::<f64>(),
        granjet::engine::cost::GRAIN_STEPS_PER_SECOND_FRICTIONLESS,
        granjet::engine::cost::GRAIN_STEPS_PER_SECOND_FRICTIONAL
    );
    Ok(())
}
