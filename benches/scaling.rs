//! Scaling with the jet's width: `R_jet` = 15, 30, 60, 120 d with the grain
//! count scaled by `R_jet²` (8 000 to 512 000 grains), so that the jet keeps
//! its shape. Each case is run in a process of its own (for a clean peak
//! memory reading) and reports:
//!
//! - the free-flight rate: the steps before the impact, when every jet grain
//!   is in the cruising block (time per grain-step);
//! - the dense rate: a fixed number of steps after the impact, the time left
//!   after the cruising grains' share (at the free-flight rate) divided by
//!   the grain-steps of the active grains;
//! - the peak memory per grain (VmHWM less the process's size before the
//!   scene was built, over the grain count);
//! - for the two widest jets, with `--threads 2` as well: the speed-up of the steps after the impact
//!   and whether the state is bit-identical (SHA-256 of every position,
//!   velocity and spin, by stable id).
//!
//! ```sh
//! cargo bench --bench scaling                  # all cases, results/bench/scaling.{md,csv}
//! cargo bench --bench scaling -- --max-r 60    # skip the 512k-grain case
//! cargo bench --bench scaling -- --steps 2000  # steps after the impact (default 5000)
//! cargo bench --bench scaling -- --repeats 5   # rounds of every case (default 3)
//! cargo bench --bench scaling -- --call-steps 250  # steps per call, as a job runs them
//!                                              # (default 25); writes scaling-calls250.{md,csv}
//! ```
//!
//! The rounds run every case in turn, so that a drift of the host's speed
//! reaches all cases alike; the table gives the median of the rounds and,
//! for the ratios (each taken within one round), their min–max too.
//!
//! Every case runs in calls of 25 steps by default (a job runs 250 between
//! its samples, `--call-steps 250`). The cruising block's owed moves are made
//! at the end of every call, so shorter calls charge them more often. The
//! active and cruising grain counts of a call are the means of its counts at
//! its start and end.
//! Times are wall-clock, one case at a time; a shared machine distorts them,
//! and the host's speed drifts over minutes, so compare ratios of one pass
//! with care.

#[path = "../tests/common/mod.rs"]
mod common;

use common::{median, spread};
use granjet::dem::system::System;
use granjet::scene::build::Scene;
use granjet::scene::job::JobSpec;
use sha2::{Digest, Sha256};
use std::fmt::Write as _;
use std::process::Command;
use std::time::Instant;

const RADII: [f64; 4] = [15.0, 30.0, 60.0, 120.0];

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    const FLAGS: [&str; 6] = [
        "--steps",
        "--case",
        "--threads",
        "--max-r",
        "--repeats",
        "--call-steps",
    ];
    const USAGE: &str =
        "usage: cargo bench --bench scaling -- [--steps N] [--max-r R] [--repeats N] [--call-steps N] \
                         (all cases, writes results/bench/scaling.{md,csv}, or scaling-callsN.{md,csv} \
                         for calls of N steps other than 25), \
                         or [--case R_JET --threads T --steps N --call-steps N] (one case, prints its CSV row)";
    for pair in args.chunks(2) {
        if pair[0] == "--help" || pair[0] == "-h" {
            println!("{USAGE}");
            return;
        }
        if !FLAGS.contains(&pair[0].as_str()) || pair.len() < 2 {
            eprintln!(
                "scaling: unknown or incomplete argument `{}`\n{USAGE}",
                pair[0]
            );
            std::process::exit(2);
        }
    }
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map(|v| {
                v.parse::<f64>()
                    .unwrap_or_else(|_| panic!("{name} {v}: give a number"))
            })
    };
    let steps = value("--steps").unwrap_or(5000.0) as u64;
    let call = value("--call-steps").unwrap_or(CALL_STEPS as f64).max(1.0) as u64;
    if let Some(r) = value("--case") {
        let threads = value("--threads").unwrap_or(1.0) as usize;
        case(r, threads, steps, call);
        return;
    }
    let max_r = value("--max-r").unwrap_or(120.0);
    let repeats = value("--repeats").unwrap_or(3.0).max(1.0) as usize;
    let radii: Vec<f64> = RADII.into_iter().filter(|&r| r <= max_r).collect();
    // The two widest jets also run on two threads: where the threads start
    // to pay (the job's threshold, `PARALLEL_MIN_ACTIVE`) lies between them.
    let two_from = radii.iter().rev().nth(1).or(radii.last()).copied();
    let two_from = two_from.unwrap_or(f64::INFINITY);
    let cases: Vec<(f64, usize)> = radii
        .iter()
        .flat_map(|&r| {
            let threads: &[usize] = if r >= two_from { &[1, 2] } else { &[1] };
            threads.iter().map(move |&t| (r, t))
        })
        .collect();
    let exe = std::env::current_exe().unwrap();
    let mut rounds = Vec::new();
    for round in 1..=repeats {
        let mut rows = Vec::new();
        for &(r, t) in &cases {
            eprintln!(
                "[scaling {round}/{repeats}] R_jet = {r}, {t} thread(s), {steps} steps after the impact"
            );
            let out = Command::new(&exe)
                .args(["--case", &r.to_string(), "--threads", &t.to_string()])
                .args(["--steps", &steps.to_string()])
                .args(["--call-steps", &call.to_string()])
                .output()
                .expect("run a case");
            assert!(
                out.status.success(),
                "case R_jet = {r} failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            let line = String::from_utf8(out.stdout).unwrap();
            rows.push(Row::parse(line.trim()));
        }
        rounds.push(rows);
    }
    report(&rounds, steps, call);
}

/// One case's results, as the child prints them (one CSV line).
struct Row {
    r_jet: f64,
    threads: usize,
    grains: usize,
    free_ns: f64,
    dense_ns: f64,
    after_s: f64,
    active_share: f64,
    contacts_per_active: f64,
    bytes_per_grain: f64,
    digest: String,
}

impl Row {
    const HEADER: &'static str = "r_jet,threads,grains,free_ns_per_grain_step,dense_ns_per_grain_step,after_impact_s,active_share,contacts_per_active,bytes_per_grain,digest";

    fn parse(line: &str) -> Row {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 10, "bad case line {line:?}");
        let num = |i: usize| f[i].parse::<f64>().unwrap();
        Row {
            r_jet: num(0),
            threads: num(1) as usize,
            grains: num(2) as usize,
            free_ns: num(3),
            dense_ns: num(4),
            after_s: num(5),
            active_share: num(6),
            contacts_per_active: num(7),
            bytes_per_grain: num(8),
            digest: f[9].to_string(),
        }
    }

    fn csv(&self) -> String {
        format!(
            "{},{},{},{:.3},{:.3},{:.4},{:.5},{:.4},{:.1},{}",
            self.r_jet,
            self.threads,
            self.grains,
            self.free_ns,
            self.dense_ns,
            self.after_s,
            self.active_share,
            self.contacts_per_active,
            self.bytes_per_grain,
            self.digest
        )
    }
}

/// Resident memory of this process, in bytes: (current, peak).
fn memory() -> (f64, f64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<f64>().ok())
            .map_or(f64::NAN, |kb| kb * 1024.0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

fn scene(r_jet: f64) -> System {
    let grains = (8000.0 * (r_jet / 15.0).powi(2)).round() as usize;
    let s = r_jet / 15.0;
    let toml = format!(
        "seed = 1\n[scene.jet]\nphi0 = 0.9\ndispersity = \"bi\"\ngrains = {grains}\nr_jet = {r_jet}\n\
         exit_box = {{ x_min = {}, x_max = 1.0e6, y_abs_max = {} }}\n\
         [material]\ntc = 0.1\ne = 0.75\nmu_p = 0.0\n[integrator]\nscheme = \"ab2\"\ndt_over_tc = 0.02\n",
        -20.0 * s,
        80.0 * s
    );
    let dir = std::env::temp_dir().join(format!("granjet-scaling-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let job = dir.join("job.toml");
    std::fs::write(&job, toml).unwrap();
    let spec = JobSpec::load(&job).unwrap();
    let sys = Scene::build(&spec, &job).unwrap().system;
    std::fs::remove_dir_all(&dir).ok();
    sys
}

/// Steps per `run_on` call by default. A job runs in stretches between its
/// samples (250 steps at the job defaults: a sample every 0.5 d/u0 at
/// Δt = 0.002); this bench takes a tenth of that unless told otherwise. The
/// cruising block's owed moves are made at the end of each call, so short
/// calls charge them more often than a job does.
const CALL_STEPS: u64 = 25;

/// Run `n` steps in calls of `call`; (seconds, active grain-steps, cruising
/// grain-steps, contact-steps). A call's counts are the means of those at its
/// start and end (read outside the timed calls).
fn run(
    sys: &mut System,
    n: u64,
    call: u64,
    pool: Option<&rayon::ThreadPool>,
) -> (f64, f64, f64, f64) {
    let (mut active, mut cruising, mut contacts, mut secs) = (0.0, 0.0, 0.0, 0.0);
    let counts = |sys: &System| {
        let c = sys.nlist.cruising();
        (
            (sys.grains.len() - c) as f64,
            c as f64,
            sys.monitor.contacts as f64,
        )
    };
    let mut done = 0;
    let mut before = counts(sys);
    while done < n {
        let k = call.min(n - done);
        let t = Instant::now();
        sys.run_on(k, pool);
        secs += t.elapsed().as_secs_f64();
        let after = counts(sys);
        active += k as f64 * 0.5 * (before.0 + after.0);
        cruising += k as f64 * 0.5 * (before.1 + after.1);
        contacts += k as f64 * 0.5 * (before.2 + after.2);
        before = after;
        done += k;
    }
    (secs, active, cruising, contacts)
}

fn case(r_jet: f64, threads: usize, steps: u64, call: u64) {
    let (rss0, _) = memory();
    let mut sys = scene(r_jet);
    let pool = (threads > 1).then(|| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
    });
    let pool = pool.as_ref();
    let grains = sys.grains.len();
    // Before the impact (t < 0): the jet cruises; the first build forms the block.
    let before = ((-sys.time()) / sys.dt).floor() as u64;
    sys.run_on(1, pool);
    let (t_free, _, free_gs, _) = run(&mut sys, before.saturating_sub(1), call, pool);
    let free = t_free / free_gs.max(1.0);
    let (t_after, active, cruising, contacts) = run(&mut sys, steps, call, pool);
    let dense = (t_after - cruising * free) / active.max(1.0);
    let (_, peak) = memory();
    let mut h = Sha256::new();
    let g = &sys.grains;
    let mut order: Vec<usize> = (0..g.len()).collect();
    order.sort_by_key(|&k| g.id[k]);
    for k in order {
        for v in [g.pos[k].x, g.pos[k].y, g.vel[k].x, g.vel[k].y, g.omega[k]] {
            h.update(v.to_le_bytes());
        }
    }
    let digest: String = h
        .finalize()
        .iter()
        .take(8)
        .map(|b| format!("{b:02x}"))
        .collect();
    let row = Row {
        r_jet,
        threads,
        grains,
        free_ns: free * 1e9,
        dense_ns: dense * 1e9,
        after_s: t_after,
        active_share: active / (active + cruising),
        contacts_per_active: contacts / active.max(1.0),
        bytes_per_grain: (peak - rss0) / grains as f64,
        digest,
    };
    println!("{}", row.csv());
}

/// Median of `v`, and min–max, as text with `digits` decimals.
fn spread_text(v: &[f64], digits: usize) -> String {
    let (min, median, max) = spread(v);
    if v.len() == 1 {
        format!("{median:.digits$}")
    } else {
        format!("{median:.digits$} ({min:.digits$}–{max:.digits$})")
    }
}

fn report(rounds: &[Vec<Row>], steps: u64, call: u64) {
    let mut csv = format!("round,{}\n", Row::HEADER);
    for (q, rows) in rounds.iter().enumerate() {
        for r in rows {
            csv.push_str(&format!("{},{}\n", q + 1, r.csv()));
        }
    }
    // Case `i` of every round, and the base (the first one-thread case) of each.
    let of = |i: usize| -> Vec<&Row> { rounds.iter().map(|rows| &rows[i]).collect() };
    let base = rounds[0]
        .iter()
        .position(|r| r.threads == 1)
        .expect("a one-thread case");
    let mut md = format!(
        "# Scaling with the jet's width\n\n\
         `cargo bench --bench scaling` ({}, `PHYSICS_VERSION` {}). Frictionless bi-disperse jet, φ̃0 = 0.9, \
         grain count 8000 (R_jet/15)², exit box scaled with R_jet; {steps} steps (Δt = 0.002) after the impact. \
         Calls of {call} steps (a call's grain counts: the means of those at its start and end). Wall-clock times, one case at a time, {} rounds of every case in turn: \
         medians, with the min–max over the rounds; a ratio is taken within each round.\n\n\
         | R_jet | threads | grains | free flight (ns/grain-step) | dense (ns/grain-step) | dense ÷ smallest | after impact (s) | active share | contacts per active grain | dense ÷ smallest, per contact | peak memory (B/grain) | state digest |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
        granjet::build_info::ENGINE_VERSION,
        granjet::PHYSICS_VERSION,
        rounds.len()
    );
    let field = |i: usize, f: fn(&Row) -> f64| -> Vec<f64> { of(i).iter().map(|r| f(r)).collect() };
    for i in 0..rounds[0].len() {
        let rows = of(i);
        let r = rows[0];
        assert!(
            rows.iter().all(|x| x.digest == r.digest),
            "R_jet = {}: the rounds end in different states",
            r.r_jet
        );
        let ratio: Vec<f64> = rounds
            .iter()
            .map(|rows| rows[i].dense_ns / rows[base].dense_ns)
            .collect();
        // The same ratio per contact: the dense time over the contacts of the active grains.
        let per_contact: Vec<f64> = rounds
            .iter()
            .map(|rows| {
                let c = |r: &Row| r.dense_ns / r.contacts_per_active;
                c(&rows[i]) / c(&rows[base])
            })
            .collect();
        writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {:.1} % | {:.2} | {} | {:.0} | `{}` |",
            r.r_jet,
            r.threads,
            r.grains,
            spread_text(&field(i, |r| r.free_ns), 2),
            spread_text(&field(i, |r| r.dense_ns), 1),
            spread_text(&ratio, 2),
            spread_text(&field(i, |r| r.after_s), 2),
            100.0 * r.active_share,
            r.contacts_per_active,
            spread_text(&per_contact, 2),
            median(&field(i, |r| r.bytes_per_grain)),
            r.digest
        )
        .unwrap();
    }
    // The dense time against the contacts per active grain, over the one-thread cases
    // (medians): a least-squares line `a + b · contacts`, a cost per active grain-step
    // and one per contact-step, and how far each case lies from it.
    let ones: Vec<(f64, f64, f64)> = (0..rounds[0].len())
        .filter(|&i| rounds[0][i].threads == 1)
        .map(|i| {
            (
                rounds[0][i].r_jet,
                median(&field(i, |r| r.contacts_per_active)),
                median(&field(i, |r| r.dense_ns)),
            )
        })
        .collect();
    if ones.len() >= 2 {
        let n = ones.len() as f64;
        let (mean_c, mean_d) = (
            ones.iter().map(|o| o.1).sum::<f64>() / n,
            ones.iter().map(|o| o.2).sum::<f64>() / n,
        );
        let b = ones
            .iter()
            .map(|o| (o.1 - mean_c) * (o.2 - mean_d))
            .sum::<f64>()
            / ones.iter().map(|o| (o.1 - mean_c).powi(2)).sum::<f64>();
        let a = mean_d - b * mean_c;
        let off: Vec<String> = ones
            .iter()
            .map(|&(r, c, d)| format!("{:+.1} % at R_jet = {r}", 100.0 * (d / (a + b * c) - 1.0)))
            .collect();
        writeln!(
            md,
            "\nThe dense time per active grain-step against the contacts per active grain (one thread, \
             medians), fitted by least squares: **{a:.2} ns per active grain-step + {b:.2} ns per \
             contact-step**; the cases lie {} of the line.",
            off.join(", ")
        )
        .unwrap();
    }
    let at = |r_jet: f64, t: usize| {
        rounds[0]
            .iter()
            .position(|r| r.r_jet == r_jet && r.threads == t)
    };
    for r_jet in RADII {
        let (Some(one), Some(two)) = (at(r_jet, 1), at(r_jet, 2)) else {
            continue;
        };
        let (a, b) = (of(one), of(two));
        let speedup: Vec<f64> = a
            .iter()
            .zip(&b)
            .map(|(a, b)| a.after_s / b.after_s)
            .collect();
        writeln!(
            md,
            "\nThreads at R_jet = {} ({} grains, {:.0} active on average): 2 threads take {} s after \
             the impact against {} s on 1, a speed-up of **{}×** (each round's ratio); the states are {}.",
            b[0].r_jet,
            b[0].grains,
            b[0].active_share * b[0].grains as f64,
            spread_text(&field(two, |r| r.after_s), 2),
            spread_text(&field(one, |r| r.after_s), 2),
            spread_text(&speedup, 2),
            if a[0].digest == b[0].digest {
                "bit-identical"
            } else {
                "DIFFERENT"
            }
        )
        .unwrap();
    }
    let name = if call == CALL_STEPS {
        "scaling".to_owned()
    } else {
        format!("scaling-calls{call}")
    };
    std::fs::create_dir_all("results/bench").unwrap();
    std::fs::write(format!("results/bench/{name}.csv"), csv).unwrap();
    std::fs::write(format!("results/bench/{name}.md"), &md).unwrap();
    print!("{md}");
    eprintln!("wrote results/bench/{name}.md, results/bench/{name}.csv");
}
