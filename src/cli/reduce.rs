//! `granjet reduce CAMPAIGN`: ensemble tables, fits and the report from the finished jobs.

use clap::Args;
use granjet::campaign::Campaign;
use std::path::PathBuf;

/// Arguments of `granjet reduce`.
#[derive(Debug, Args)]
pub struct ReduceArgs {
    /// The campaign file (TOML).
    campaign: PathBuf,
    /// Results directory.
    #[arg(long, default_value = "results")]
    results: PathBuf,
}

/// Run it.
pub fn run(a: ReduceArgs) -> granjet::error::Result<()> {
    let c = Campaign::load(&a.campaign)?;
    let r = granjet::reduce::reduce(&c, &a.results)?;
    println!(
        "reduced {} jobs in {} cells; {} fits ({} failed, see fits.csv)",
        r.jobs,
        r.cells,
        r.fits.0 + r.fits.1,
        r.fits.1
    );
    if !r.missing.is_empty() {
        println!(
            "left out {} unfinished jobs (run `granjet status {}`)",
            r.missing.len(),
            a.campaign.display()
        );
    }
    if !r.damaged.is_empty() {
        println!(
            "left out {} finished jobs whose products are damaged (`granjet run {}` runs them again):",
            r.damaged.len(),
            a.campaign.display()
        );
        for (id, why) in &r.damaged {
            println!("  {id}: {why}");
        }
    }
    if let Some(first) = r.files.first() {
        println!(
            "wrote {} files to {}",
            r.files.len(),
            first.parent().unwrap_or(first).display()
        );
    }
    Ok(())
}
