//! `granjet figures CAMPAIGN`: every figure the reduce outputs support, from stored data only.

use clap::Args;
use granjet::campaign::Campaign;
use granjet::error::Error;
use std::path::PathBuf;

/// Arguments of `granjet figures`.
#[derive(Debug, Args)]
pub struct FiguresArgs {
    /// The campaign file (TOML).
    campaign: PathBuf,
    /// Results directory: reads RESULTS/<campaign>/reduce/, writes RESULTS/<campaign>/figures/.
    #[arg(long, default_value = "results")]
    results: PathBuf,
}

/// Run it.
pub fn run(a: FiguresArgs) -> granjet::error::Result<()> {
    let c = Campaign::load(&a.campaign)?;
    let base = a.results.join(&c.name);
    let reduce = base.join("reduce");
    if !reduce.join("meshes.csv").exists() {
        return Err(Error::input(
            &reduce,
            None,
            format!(
                "no reduce outputs here; run `granjet reduce {}` first",
                a.campaign.display()
            ),
        ));
    }
    let out = base.join("figures");
    let r = granjet::figures::write_all(&reduce, &out)
        .map_err(|e| Error::input(&reduce, None, e.to_string()))?;
    for (stem, why) in &r.skipped {
        println!("skipped {stem}: {why}");
    }
    println!(
        "wrote {} figures (SVG, PNG and CSV each) to {}",
        r.written.len(),
        out.display()
    );
    Ok(())
}
