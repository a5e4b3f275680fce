//! `granjet export lammps JOB.toml --out DIR`.

use clap::{Args, Subcommand};
use granjet::export::lammps;
use std::path::PathBuf;

/// Arguments of `granjet export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    #[command(subcommand)]
    target: Target,
}

#[derive(Debug, Subcommand)]
enum Target {
    /// A LAMMPS data file (data.grains) and input script (in.granjet) of the
    /// job's initial grains, contact law, target springs and time step.
    Lammps(LammpsArgs),
}

/// Arguments of `granjet export lammps`.
#[derive(Debug, Args)]
struct LammpsArgs {
    /// The job file (TOML).
    job: PathBuf,
    /// Output directory (created); gets data.grains and in.granjet.
    #[arg(long)]
    out: PathBuf,
    /// Also write a custom dump (id type x y vx vy radius mass, floats as %.17g) to dump.grains every N steps.
    #[arg(long, value_name = "N")]
    dump_every: Option<u64>,
    /// Dump only from simulated time T (d/u0) on (dump_modify delay); needs --dump-every.
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    dump_from: Option<f64>,
    /// Delete the grains that left the exit box every N steps (fix evaporate).
    #[arg(long, value_name = "N", default_value_t = 100)]
    exit_every: u64,
    /// Use gran/hooke/history also for a frictionless material (default: gran/hooke, the same forces).
    #[arg(long)]
    history: bool,
}

/// Run it.
pub fn run(a: ExportArgs) -> granjet::error::Result<()> {
    match a.target {
        Target::Lammps(a) => {
            let spec = granjet::scene::job::JobSpec::load(&a.job)?;
            let e = lammps::export(
                &spec,
                &a.job,
                lammps::Options {
                    dump_every: a.dump_every,
                    dump_from: a.dump_from,
                    exit_every: a.exit_every,
                    history_always: a.history,
                },
            )?;
            let [data, script] = lammps::write(&e, &a.out)?;
            let c = e.coefficients;
            println!(
                "{} atoms of {} types, {} bonds; {} steps of dt = {}",
                e.atoms, e.types, e.bonds, e.steps, e.dt
            );
            println!(
                "kn = {}, kt = {}, gamma_n = {}, gamma_t = {} (eta/meff, meff = {}), xmu = {}",
                c.kn, c.kt, c.gamma_n, c.gamma_t, c.meff, c.xmu
            );
            println!("{}", data.display());
            println!("{}", script.display());
            println!(
                "run: cd {} && lmp -in {}",
                a.out.display(),
                lammps::SCRIPT_FILE
            );
            Ok(())
        }
    }
}
