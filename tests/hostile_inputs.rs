//! Hostile grain lists, job files and campaign files through the command
//! line: each is refused with one message naming the file, the line and what
//! to do, the command exits non-zero, and nothing is written (the output
//! directory is not even created).

use std::path::{Path, PathBuf};
use std::process::Command;

const JOB: &str =
    "[scene.grains]\nfile = \"grains.jsonl\"\n[material]\ntc = 0.1\ne = 0.75\n[run]\nt_end = 0.5\n";

/// Grain `id` at `(x, y)` of diameter `d`.
fn grain(id: u64, x: f64, y: f64, d: f64) -> String {
    format!("{{\"grain\": {{\"id\": {id}, \"x\": {x}, \"y\": {y}, \"diameter\": {d}, \"mass\": 1, \"kind\": \"jet\"}}}}\n")
}

/// A good grain list: a header and a 4 × 4 square of separated grains
/// (ids 1–16 on lines 2–17).
fn good() -> String {
    let mut s = String::from("{\"header\": {\"version\": 1}}\n");
    for k in 0..16u64 {
        s += &grain(k + 1, 1.5 * (k % 4) as f64, 1.5 * (k / 4) as f64, 1.0);
    }
    s
}

struct Refused {
    msg: String,
}

impl Refused {
    /// The message starts with `at` (file and line, relative to the
    /// directory the command ran in), holds every word and is one line.
    fn assert(&self, at: &str, words: &[&str]) {
        let m = &self.msg;
        assert!(
            m.starts_with(&format!("error: {at}")),
            "wrong place (want {at}): {m}"
        );
        for w in words {
            assert!(m.contains(w), "message lacks {w:?}: {m}");
        }
        assert_eq!(m.trim_end().lines().count(), 1, "one line: {m}");
    }
}

/// Run `granjet args…` in a fresh directory holding `files`; it must fail
/// (not panic) and write nothing: the directory holds exactly the files put
/// there.
fn refused(files: &[(&str, &[u8])], args: &[&str]) -> Refused {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in files {
        std::fs::write(dir.path().join(name), bytes).unwrap();
    }
    let before = listing(dir.path());
    let o = Command::new(env!("CARGO_BIN_EXE_granjet"))
        .args(args)
        .current_dir(dir.path())
        .output()
        .unwrap();
    let msg = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(
        o.status.code(),
        Some(1),
        "exit code (101 is a panic): {msg}"
    );
    assert_eq!(listing(dir.path()), before, "something was written");
    Refused { msg }
}

fn listing(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

/// `granjet job job.toml --out out` on `grains` (written as `grains.jsonl`).
fn job_refused(grains: &[u8]) -> Refused {
    refused(
        &[("job.toml", JOB.as_bytes()), ("grains.jsonl", grains)],
        &["job", "job.toml", "--out", "out"],
    )
}

#[test]
fn the_good_list_runs() {
    // The baseline every case below spoils: it is accepted and runs.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("job.toml"), JOB).unwrap();
    std::fs::write(dir.path().join("grains.jsonl"), good()).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_granjet"))
        .args(["job", "job.toml", "--out", "out", "--quiet"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.path().join("out/DONE").exists());
}

#[test]
fn overlapping_grains_name_the_worst_pairs() {
    // Three overlapping pairs beyond the bound (0.2 of the smaller diameter)
    // and one below it; the worst (grains 3 and 17) is listed first.
    let mut g = good();
    g += &grain(17, 3.0 + 0.4, 0.0, 1.0); // 60 % over grain 3 (line 4)
    g += &grain(18, 0.0, 4.5 - 0.55, 0.5); // 0.2 / 0.5 = 40 % over grain 13
    g += &grain(19, 4.5 + 0.75, 4.5, 1.0); // 25 % over grain 16
    g += &grain(20, 3.0, 4.5 + 0.9, 1.0); // 10 % over grain 15: not listed
    let r = job_refused(g.as_bytes());
    r.assert(
        "grains.jsonl:18:",
        &[
            "health.max_overlap = 0.2",
            ": 3 pairs",
            "the worst: grains 3 (line 4) and 17 (line 18) by 60.0 %; grains 13 (line 14) and 18 (line 19) by 40.0 %; grains 16 (line 17) and 19 (line 20) by 25.0 %; separate them",
        ],
    );
    assert!(!r.msg.contains("grains 15 "), "{}", r.msg);
}

#[test]
fn zero_or_negative_size_or_mass() {
    let g = good();
    for (from, to, field) in [
        (
            "\"diameter\": 1,",
            "\"diameter\": 0,",
            "field `diameter` = 0 must be > 0",
        ),
        (
            "\"diameter\": 1,",
            "\"diameter\": -0.5,",
            "field `diameter` = -0.5 must be > 0",
        ),
        (
            "\"mass\": 1,",
            "\"mass\": 0,",
            "field `mass` = 0 must be a finite number > 0",
        ),
        (
            "\"mass\": 1,",
            "\"mass\": -2,",
            "field `mass` = -2 must be a finite number > 0",
        ),
        (
            "\"diameter\": 1,",
            "\"diameter\": 5000,",
            "field `diameter` = 5000 is outside the accepted range 0.001 to 1000",
        ),
    ] {
        // Spoil grain 6, on line 7.
        let line = g.lines().nth(6).unwrap();
        let bad = g.replacen(line, &line.replacen(from, to, 1), 1);
        job_refused(bad.as_bytes()).assert("grains.jsonl:7: grain 6: ", &[field]);
    }
}

#[test]
fn nan_or_inf_in_a_grain_field() {
    let g = good();
    let line = g.lines().nth(4).unwrap(); // grain 4, line 5
    for (value, words) in [
        ("NaN", &["field `y`", "`NaN` is not a finite number"][..]),
        (
            "Infinity",
            &["field `y`", "`Infinity` is not a finite number"],
        ),
        ("-inf", &["field `y`", "not a finite number"]),
        ("1e999", &["field `y`", "too large for a 64-bit float"]),
    ] {
        let bad = g.replacen(
            line,
            &line.replacen("\"y\": 0", &format!("\"y\": {value}"), 1),
            1,
        );
        job_refused(bad.as_bytes()).assert("grains.jsonl:5:", words);
    }
}

#[test]
fn nan_or_inf_in_job_and_campaign_files() {
    let job = JOB.replace("t_end = 0.5", "t_end = nan");
    refused(
        &[
            ("job.toml", job.as_bytes()),
            ("grains.jsonl", good().as_bytes()),
        ],
        &["job", "job.toml", "--out", "out"],
    )
    .assert(
        "job.toml:7:9: ",
        &["field `run.t_end`", "`nan` is not a finite number"],
    );
    let camp = CAMPAIGN.replace("phi0 = [0.5, 0.9]", "phi0 = [0.5, -inf]");
    refused(
        &[("c.toml", camp.as_bytes())],
        &["run", "c.toml", "--results", "res"],
    )
    .assert(
        "c.toml:10:14: ",
        &["field `axes.phi0[1]`", "`-inf` is not a finite number"],
    );
}

#[test]
fn a_grain_outside_the_domain() {
    let g = good();
    let line = g.lines().nth(3).unwrap(); // grain 3, line 4
    let far = g.replacen(line, &line.replacen("\"x\": 3", "\"x\": 2e6", 1), 1);
    job_refused(far.as_bytes()).assert(
        "grains.jsonl:4: grain 3: ",
        &[
            "field `x` = 2000000",
            "outside the domain",
            "move the grain",
        ],
    );
    let boxed = g.replacen(
        "{\"version\": 1}",
        "{\"version\": 1, \"exit_box\": {\"x_min\": -1, \"x_max\": 4, \"y_abs_max\": 10}}",
        1,
    );
    let out = boxed.replacen(line, &line.replacen("\"x\": 3", "\"x\": 4.5", 1), 1);
    job_refused(out.as_bytes()).assert(
        "grains.jsonl:4: grain 3 at (4.5, 0)",
        &[
            "outside the exit box",
            "header on line 1",
            "widen `header.exit_box`",
        ],
    );
}

#[test]
fn duplicated_ids() {
    let g = good().replacen("\"id\": 9,", "\"id\": 2,", 1);
    job_refused(g.as_bytes()).assert(
        "grains.jsonl:10: ",
        &[
            "field `id`",
            "grain id 2 is used again (first on line 3)",
            "renumber",
        ],
    );
}

#[test]
fn a_bond_or_tether_to_a_missing_grain() {
    let g = good()
        + "{\"bond\": {\"a\": 1, \"b\": 2, \"k\": 10, \"eta\": 1}}\n"
        + "{\"bond\": {\"a\": 3, \"b\": 42, \"k\": 10, \"eta\": 1}}\n";
    job_refused(g.as_bytes()).assert(
        "grains.jsonl:19: ",
        &[
            "bond: field `b` refers to grain 42, which is not in the file",
            "add that grain or fix the id",
        ],
    );
    let g = good() + "{\"tether\": {\"grain\": 0, \"k\": 10, \"eta\": 1}}\n";
    job_refused(g.as_bytes()).assert(
        "grains.jsonl:18: ",
        &["tether: field `grain` refers to grain 0"],
    );
}

#[test]
fn a_file_cut_in_the_middle() {
    let g = good();
    for cut in [20, 45, 70] {
        // The last line (grain 16, line 17) loses its end.
        let bad = &g.as_bytes()[..g.len() - cut];
        job_refused(bad).assert(
            "grains.jsonl:17:",
            &["looks truncated", "no closing `}`", "cut short"],
        );
    }
}

#[test]
fn a_2_gb_file_is_refused_by_its_size() {
    // Sparse: no disk is used, and nothing of it is read.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("job.toml"), JOB).unwrap();
    let f = std::fs::File::create(dir.path().join("grains.jsonl")).unwrap();
    f.set_len(2 << 30).unwrap();
    drop(f);
    let o = Command::new(env!("CARGO_BIN_EXE_granjet"))
        .args(["job", "job.toml", "--out", "out"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let m = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{m}");
    assert!(!dir.path().join("out").exists());
    assert!(
        m.contains("grains.jsonl: the file is too large (2147483648 bytes)")
            && m.contains("at most 536870912 bytes")
            && m.contains("2097152 grains"),
        "{m}"
    );
}

#[test]
fn an_endless_stream_is_not_read_to_its_end() {
    // A device without end (and without a newline): the first line is refused
    // at its length limit.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("job.toml"), JOB).unwrap();
    std::os::unix::fs::symlink("/dev/zero", dir.path().join("grains.jsonl")).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_granjet"))
        .args(["job", "job.toml", "--out", "out"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let m = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{m}");
    assert!(!dir.path().join("out").exists());
    assert!(
        m.contains("grains.jsonl:1: the line is longer than 4096 bytes"),
        "{m}"
    );
}

fn utf16(s: &str) -> Vec<u8> {
    let mut b = vec![0xFF, 0xFE];
    for u in s.encode_utf16() {
        b.extend_from_slice(&u.to_le_bytes());
    }
    b
}

#[test]
fn wrong_encoding_of_a_grain_list() {
    job_refused(&utf16(&good())).assert(
        "grains.jsonl:1:1: ",
        &["the file is UTF-16", "must be UTF-8", "save it as UTF-8"],
    );
    // Latin-1 'é' in a kind on line 6 (grain 5), column 74.
    let g = good();
    let line = g.lines().nth(5).unwrap();
    let mut bad = g
        .replacen(line, &line.replacen("\"jet\"", "\"j@t\"", 1), 1)
        .into_bytes();
    let at = bad.iter().position(|&b| b == b'@').unwrap();
    bad[at] = 0xE9;
    let col = at - g.lines().take(5).map(|l| l.len() + 1).sum::<usize>() + 1;
    job_refused(&bad).assert(
        &format!("grains.jsonl:6:{col}: "),
        &[
            "byte 0xE9 is not valid UTF-8",
            "'é'",
            "Latin-1",
            "must be UTF-8",
        ],
    );
}

const CAMPAIGN: &str = "name = \"c\"\n[template.jet]\ngrains = 50\nr_jet = 2.0\n[materials.soft]\ntc = 0.1\ne = 0.75\ndefault_for = [0.0]\n[axes]\nphi0 = [0.5, 0.9]\nseeds = [1]\nmu_p = [0.0]\n";

#[test]
fn wrong_encoding_of_job_and_campaign_files() {
    let grains = good();
    refused(
        &[
            ("job.toml", &utf16(JOB)),
            ("grains.jsonl", grains.as_bytes()),
        ],
        &["job", "job.toml", "--out", "out"],
    )
    .assert("job.toml:1:1: ", &["UTF-16", "must be UTF-8"]);
    let latin = CAMPAIGN.replace("name = \"c\"", "name = \"caf\u{e9}\"");
    let latin: Vec<u8> = latin.chars().map(|c| c as u32 as u8).collect();
    refused(
        &[("c.toml", &latin)],
        &["run", "c.toml", "--results", "res"],
    )
    .assert(
        "c.toml:1:12: ",
        &["byte 0xE9 is not valid UTF-8", "Latin-1", "must be UTF-8"],
    );
    refused(&[("c.toml", &utf16(CAMPAIGN))], &["plan", "c.toml"])
        .assert("c.toml:1:1: ", &["UTF-16"]);
}

#[test]
fn job_file_mistakes_name_their_line() {
    let job = JOB.replace("[run]", "[output]\ndeflate = 9\n[run]");
    refused(
        &[
            ("job.toml", job.as_bytes()),
            ("grains.jsonl", good().as_bytes()),
        ],
        &["job", "job.toml", "--out", "out"],
    )
    .assert("job.toml:7:1: ", &["field `output.deflate` = 9", "1 to 4"]);
}

#[test]
fn a_campaign_too_large_to_expand() {
    // 200 φ̃0 values × 200 seeds × 3 μp: 120 000 jobs, refused before any
    // is built.
    let vals = |n: usize, f: &dyn Fn(usize) -> String| (0..n).map(f).collect::<Vec<_>>().join(", ");
    let camp = CAMPAIGN
        .replace(
            "phi0 = [0.5, 0.9]",
            &format!(
                "phi0 = [{}]",
                vals(200, &|k| format!("{}", (k + 1) as f64 / 200.0))
            ),
        )
        .replace(
            "seeds = [1]",
            &format!("seeds = [{}]", vals(200, &|k| (k + 1).to_string())),
        )
        .replace("mu_p = [0.0]", "mu_p = [0.0, 0.2, 0.4]")
        .replace("default_for = [0.0]", "default_for = [0.0, 0.2, 0.4]");
    refused(&[("c.toml", camp.as_bytes())], &["plan", "c.toml"]).assert(
        "c.toml:9:1: ",
        &[
            "field `axes`",
            "120000 jobs",
            "more than the 100000",
            "split it",
        ],
    );
}
