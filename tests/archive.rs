//! The observables archive end to end on a tiny campaign: reduce from the
//! archive alone gives the bytes of reduce from the job directories; `run`
//! and `status` count archived jobs as done and redo a job whose entry is
//! damaged; `clean` removes the heavy files of archived jobs only.

use std::path::{Path, PathBuf};
use std::process::Command;

const CAMPAIGN: &str = r#"name = "tiny"
[template.jet]
grains = 160
r_jet = 3.0
[template.run]
t_end = 16.0
[template.output]
frame_interval = 4.0
checkpoint_interval = 4.0
[template.measure]
window = [8.0, 16.0]
interval = 0.5
[materials.soft]
tc = 0.1
e = 0.75
default_for = [0.0]
[axes]
seeds = [1, 2]
phi0 = [0.6, 0.9]
mu_p = [0.0]
"#;

fn granjet(args: &[&str], cwd: &Path) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_granjet"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "granjet {args:?}: {text}");
    text
}

/// Every file under `dir`, relative path and bytes, sorted.
fn tree(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    fn walk(base: &Path, p: &Path, out: &mut Vec<(PathBuf, Vec<u8>)>) {
        for e in std::fs::read_dir(p).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                out.push((
                    p.strip_prefix(base).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    let mut v = Vec::new();
    if dir.exists() {
        walk(dir, dir, &mut v);
    }
    v.sort();
    v
}

/// The campaign's job ids, in plan order.
fn ids(d: &Path) -> Vec<String> {
    let c = granjet::campaign::Campaign::load(&d.join("c.toml")).unwrap();
    c.jobs.iter().map(|j| j.id.clone()).collect()
}

/// The entry of job `id`, as the commands name it (relative to `d`).
fn entry_name(id: &str) -> PathBuf {
    granjet::store::archive::Archive::of_results(Path::new("results")).path(id)
}

fn entry(d: &Path, id: &str) -> PathBuf {
    d.join(entry_name(id))
}

fn setup() -> (tempfile::TempDir, Vec<String>) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("c.toml"), CAMPAIGN).unwrap();
    granjet(&["run", "c.toml", "--jobs", "2", "--quiet"], d);
    let ids = ids(d);
    assert_eq!(ids.len(), 4);
    (dir, ids)
}

fn flip(p: &Path, at: usize) {
    let mut b = std::fs::read(p).unwrap();
    b[at] ^= 0x01;
    std::fs::write(p, b).unwrap();
}

#[test]
fn reduce_from_the_archive_is_reduce_from_the_job_directories() {
    let (dir, ids) = setup();
    let d = dir.path();
    let (archive, reduce, jobs) = (
        d.join("results/archive"),
        d.join("results/tiny/reduce"),
        d.join("results/tiny/jobs"),
    );
    // `run` archived every job as it finished.
    for id in &ids {
        assert!(entry(d, id).is_file(), "no entry of {id}");
    }
    let entries = tree(&archive);
    assert_eq!(entries.len(), 4);
    // Reduce with no archive: from the job directories, writing the entries
    // again, the same bytes as `run` wrote.
    std::fs::remove_dir_all(&archive).unwrap();
    granjet(&["reduce", "c.toml"], d);
    let from_dirs = tree(&reduce);
    assert!(from_dirs.len() > 10);
    assert_eq!(tree(&archive), entries);
    // Two job directories gone, then all of them: the same tables.
    for id in &ids[..2] {
        std::fs::remove_dir_all(jobs.join(id)).unwrap();
    }
    std::fs::remove_dir_all(&reduce).unwrap();
    granjet(&["reduce", "c.toml"], d);
    assert_eq!(tree(&reduce), from_dirs);
    std::fs::remove_dir_all(&jobs).unwrap();
    std::fs::remove_dir_all(&reduce).unwrap();
    let out = granjet(&["reduce", "c.toml"], d);
    assert!(out.contains("reduced 4 jobs"), "{out}");
    assert_eq!(tree(&reduce), from_dirs);
    // A damaged entry without its directory is named and left out.
    flip(&entry(d, &ids[3]), 40);
    let out = granjet(&["reduce", "c.toml"], d);
    assert!(
        out.contains(&format!("archive entry {}", entry_name(&ids[3]).display()))
            && out.contains("reduced 3 jobs"),
        "{out}"
    );
}

#[test]
fn run_and_status_count_archived_jobs_done_and_redo_a_damaged_one() {
    let (dir, ids) = setup();
    let d = dir.path();
    let jobs = d.join("results/tiny/jobs");
    let entries = tree(&d.join("results/archive"));
    // Job 0: only its entry is left. Job 1: damaged entry, no directory.
    // Job 2: damaged entry, intact directory.
    std::fs::remove_dir_all(jobs.join(&ids[0])).unwrap();
    std::fs::remove_dir_all(jobs.join(&ids[1])).unwrap();
    flip(&entry(d, &ids[1]), 30);
    flip(&entry(d, &ids[2]), 30);
    let log2 = std::fs::read(jobs.join(&ids[2]).join("log.txt")).unwrap();
    let st = granjet(&["status", "c.toml", "--json"], d);
    let rows: serde_json::Value = serde_json::from_str(&st).unwrap();
    let state = |k: usize| rows[k]["state"].as_str().unwrap().to_string();
    assert_eq!(state(0), "done", "{st}");
    assert_eq!(state(1), "damaged", "{st}");
    assert!(rows[1]["problem"]
        .as_str()
        .unwrap()
        .contains(&entry_name(&ids[1]).display().to_string()));
    assert_eq!(state(2), "done", "{st}");
    assert_eq!(state(3), "done", "{st}");

    let out = granjet(&["run", "c.toml", "--jobs", "2"], d);
    for k in [1, 2] {
        assert!(
            out.contains(&format!("archive entry {}", entry_name(&ids[k]).display())),
            "{out}"
        );
    }
    // Job 0 is not run again: its directory is not made again.
    assert!(!jobs.join(&ids[0]).exists(), "{out}");
    // Job 1 ran again; job 2 was archived again from its directory, not run.
    assert!(jobs.join(&ids[1]).join("DONE").is_file());
    assert_eq!(
        std::fs::read(jobs.join(&ids[2]).join("log.txt")).unwrap(),
        log2
    );
    // Every entry is whole again, the same bytes as the first run's.
    assert_eq!(tree(&d.join("results/archive")), entries);
    let st = granjet(&["status", "c.toml", "--json"], d);
    let rows: serde_json::Value = serde_json::from_str(&st).unwrap();
    assert!((0..4).all(|k| rows[k]["state"] == "done"), "{st}");
}

#[test]
fn clean_removes_the_heavy_files_of_archived_jobs_only() {
    let (dir, ids) = setup();
    let d = dir.path();
    let jobs = d.join("results/tiny/jobs");
    let heavy = ["frames.h5", "segments", "checkpoints"];
    // (A finished job's segments are gone once joined; its checkpoints stay.)
    for h in ["frames.h5", "telemetry.mcap", "checkpoints"] {
        assert!(jobs.join(&ids[0]).join(h).exists(), "{h}");
    }
    // Job 1: unfinished (no entry, no DONE, its checkpoints and segments).
    let j1 = jobs.join(&ids[1]);
    std::fs::remove_file(entry(d, &ids[1])).unwrap();
    for f in ["DONE", "frames.h5", "telemetry.mcap"] {
        std::fs::remove_file(j1.join(f)).unwrap();
    }
    // Job 2: archived, but running (a live process, this test, holds its lock).
    let j2 = jobs.join(&ids[2]);
    std::fs::write(
        j2.join("lock"),
        format!(
            "host={}\npid={}\n",
            granjet::engine::lock::host(),
            std::process::id()
        ),
    )
    .unwrap();
    // Job 3: finished but its entry damaged: kept.
    flip(&entry(d, &ids[3]), 30);
    let before = tree(&d.join("results"));

    let out = granjet(&["clean", "c.toml", "--dry-run"], d);
    assert_eq!(
        tree(&d.join("results")),
        before,
        "--dry-run removed something"
    );
    let frames0 = Path::new("results/tiny/jobs")
        .join(&ids[0])
        .join("frames.h5");
    let n = std::fs::metadata(d.join(&frames0)).unwrap().len();
    assert!(
        out.contains(&format!("would remove {} ({n} bytes)", frames0.display())),
        "{out}"
    );
    for k in [1, 2, 3] {
        let dir = Path::new("results/tiny/jobs").join(&ids[k]);
        let dir = dir.display();
        assert!(!out.contains(&format!("would remove {dir}")), "{out}");
    }
    assert!(
        out.contains(&format!("archive entry {}", entry_name(&ids[3]).display())),
        "{out}"
    );

    let out = granjet(&["clean", "c.toml"], d);
    for h in heavy {
        assert!(!jobs.join(&ids[0]).join(h).exists(), "{h}: {out}");
    }
    assert!(jobs.join(&ids[0]).join("DONE").exists());
    assert!(jobs.join(&ids[0]).join("telemetry.mcap").exists());
    let after = tree(&d.join("results"));
    let of = |t: &[(PathBuf, Vec<u8>)], id: &str| -> Vec<(PathBuf, Vec<u8>)> {
        t.iter()
            .filter(|(p, _)| p.starts_with(Path::new("tiny/jobs").join(id)))
            .cloned()
            .collect()
    };
    for k in [1, 2, 3] {
        assert_eq!(of(&after, &ids[k]), of(&before, &ids[k]), "job {k}: {out}");
    }
    assert!(of(&before, &ids[1])
        .iter()
        .any(|(p, _)| p.to_string_lossy().contains("checkpoints")));
    // The cleaned job still counts as done and still reduces.
    std::fs::remove_file(j2.join("lock")).unwrap();
    let st = granjet(&["status", "c.toml", "--json"], d);
    let rows: serde_json::Value = serde_json::from_str(&st).unwrap();
    assert_eq!(rows[0]["state"], "done", "{st}");
}
