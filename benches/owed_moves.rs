//! The cruising block's owed moves (`dem::lag`): `n` moves of every grain
//! made by [`Lag::catch_up`] (one exact addition per binade a coordinate
//! crosses) against the same moves made one addition at a time (the method
//! before it: 32 grains in registers, `n` additions each), side by side in
//! one process, alternating which goes first, on the positions of the
//! widest scaling jet's block (R_jet = 120 d: 512 000 grains).
//!
//! ```sh
//! cargo bench --bench owed_moves                 # 15 repeats, results/bench/owed_moves.md
//! cargo bench --bench owed_moves -- --repeats 5
//! ```
//!
//! Both methods must give the same bits, which the bench checks every time.
//! One thread; the time is wall-clock per catch-up, and the ratio is taken
//! within each repeat pair, since the host's speed drifts.

#[path = "../tests/common/mod.rs"]
mod common;

use common::spread;
use granjet::dem::lag::Lag;
use granjet::math::V2;
use granjet::scene::build::Scene;
use granjet::scene::job::JobSpec;
use std::fmt::Write as _;
use std::time::Instant;

/// `count` moves `dx` of every entry, one addition at a time, 32 entries
/// in registers: the method [`Lag::catch_up`] replaced.
fn one_at_a_time(block: &mut [V2], dx: V2, count: u32) {
    let mut runs = block.chunks_exact_mut(32);
    for run in &mut runs {
        let mut q: [V2; 32] = (*run).try_into().unwrap();
        for _ in 0..count {
            for p in &mut q {
                *p += dx;
            }
        }
        run.copy_from_slice(&q);
    }
    for p in runs.into_remainder() {
        for _ in 0..count {
            *p += dx;
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let repeats = match args.iter().position(|a| a == "--repeats") {
        Some(i) => args
            .get(i + 1)
            .and_then(|v| v.parse().ok())
            .filter(|&r: &usize| r > 0)
            .expect("--repeats N: give a whole number >= 1"),
        None => 15,
    };
    // The block as the widest scaling jet forms it, just before the impact.
    let job = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/jobs/wide.toml");
    let spec = JobSpec::load(&job).expect("campaigns/jobs/wide.toml");
    let mut sys = Scene::build(&spec, &job).expect("the wide jet").system;
    sys.run(200);
    let len = sys.nlist.cruising();
    assert!(len > 500_000, "the block holds {len} grains");
    let block: Vec<V2> = sys.grains.pos[..len].to_vec();
    let dx = V2::new(-sys.dt, 0.0);
    let mut text = String::new();
    writeln!(
        text,
        "# Owed moves of the cruising block\n\n`cargo bench --bench owed_moves` ({}). The block of \
         `campaigns/jobs/wide.toml` ({len} grains, x from {:.1} to {:.1} d) just before the \
         impact; `n` moves of dx = ({}, 0) made by `Lag::catch_up` and one addition at a time \
         (32 grains in registers, the method before), one after the other in each of {repeats} \
         repeats, alternating which goes first; one thread, wall-clock per catch-up. Median \
         (min–max); the ratio is taken within each repeat. Both give the same bits every time.\n\n\
         | n (moves owed) | one at a time (ms) | `Lag::catch_up` (ms) | ratio |\n|---|---|---|---|",
        granjet::build_info::ENGINE_VERSION,
        block.iter().map(|p| p.x).fold(f64::INFINITY, f64::min),
        block.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max),
        dx.x,
    )
    .unwrap();
    for n in [25u32, 250, 2500] {
        let (mut old, mut new, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
        for r in 0..repeats {
            let (mut a, mut b) = (block.clone(), block.clone());
            let mut time_old = || {
                let t = Instant::now();
                one_at_a_time(&mut a, dx, n);
                t.elapsed().as_secs_f64()
            };
            let mut time_new = || {
                let mut lag = Lag::default();
                for _ in 0..n {
                    lag.push(dx);
                }
                let t = Instant::now();
                lag.catch_up(&mut b, 1);
                t.elapsed().as_secs_f64()
            };
            let (o, w) = if r % 2 == 0 {
                let o = time_old();
                (o, time_new())
            } else {
                let w = time_new();
                (time_old(), w)
            };
            let bits = |v: &[V2]| -> Vec<(u64, u64)> {
                v.iter().map(|p| (p.x.to_bits(), p.y.to_bits())).collect()
            };
            assert!(bits(&a) == bits(&b), "{n} moves: the bits differ");
            eprintln!(
                "[owed_moves {}/{repeats}] n = {n}: {:.3} ms against {:.3} ms",
                r + 1,
                1e3 * o,
                1e3 * w
            );
            old.push(1e3 * o);
            new.push(1e3 * w);
            ratio.push(o / w);
        }
        let f = |v: &[f64], d: usize| {
            let (lo, mid, hi) = spread(v);
            format!("{mid:.d$} ({lo:.d$}–{hi:.d$})")
        };
        writeln!(
            text,
            "| {n} | {} | {} | **{}×** |",
            f(&old, 2),
            f(&new, 2),
            f(&ratio, 1)
        )
        .unwrap();
    }
    print!("{text}");
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("results/bench/owed_moves.md");
    std::fs::write(&out, &text).expect("write results/bench/owed_moves.md");
    eprintln!("wrote {}", out.display());
}
