//! Failing storage under `granjet run`: a filesystem that fills up mid-run,
//! one that turns read-only mid-run (ext4 remounting itself read-only after
//! an error), a checkpoint directory removed mid-run, and finished products
//! truncated or overwritten between runs. Each time the affected job stops
//! with a message naming the path, the operation and the recovery, the other
//! jobs finish, what was durable before is still there, and after the
//! recovery the products equal those of an undisturbed run.
//!
//! The full and read-only cases mount real filesystems (a small tmpfs, an
//! ext4 image on a loop device) over one job's directory inside a private
//! mount namespace (`unshare -m`); they need root and are skipped, saying
//! why, without it.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const CAMPAIGN: &str = r#"
name = "faults"
[template.jet]
grains = 400
r_jet = 4.0
[template.run]
t_end = 60.0
[template.output]
frame_interval = 4.0
checkpoint_interval = 4.0
[materials.soft]
tc = 0.1
e = 0.75
default_for = [0.0, 0.4]
[axes]
seeds = [1, 2]
phi0 = [0.7]
mu_p = [0.0, 0.4]
"#;

const BIN: &str = env!("CARGO_BIN_EXE_granjet");

/// A work directory with the campaign file and an undisturbed run of it in
/// `reference/`.
struct Work {
    dir: tempfile::TempDir,
}

impl Work {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("faults.toml"), CAMPAIGN).unwrap();
        let w = Work { dir };
        let o = w.granjet(&[
            "run",
            "faults.toml",
            "--results",
            "reference",
            "--jobs",
            "2",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        w
    }

    fn path(&self, p: &str) -> PathBuf {
        self.dir.path().join(p)
    }

    fn granjet(&self, args: &[&str]) -> std::process::Output {
        Command::new(BIN)
            .args(args)
            .current_dir(self.dir.path())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .output()
            .unwrap()
    }

    /// The job ids, sorted.
    fn ids(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(self.path("reference/faults/jobs"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    /// Run `script` with `sh` in the work directory (`$G` is the granjet
    /// binary, `$J` the directory of job `id` under `results`), inside a
    /// private mount namespace when `ns`.
    fn script(&self, ns: bool, results: &str, id: &str, script: &str) {
        let mut c = if ns {
            let mut c = Command::new("unshare");
            c.args(["-m", "--propagation", "private", "sh", "-c", script]);
            c
        } else {
            let mut c = Command::new("sh");
            c.args(["-c", script]);
            c
        };
        let o = c
            .current_dir(self.dir.path())
            .env("G", BIN)
            .env("J", format!("{results}/faults/jobs/{id}"))
            .env("R", results)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "the test script failed: {}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
    }

    fn read(&self, p: &str) -> String {
        std::fs::read_to_string(self.path(p)).unwrap_or_else(|e| panic!("{p}: {e}"))
    }
}

/// Why the mount tests cannot run here, if they cannot.
fn no_mounts() -> Option<String> {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let uid = status
        .lines()
        .find_map(|l| l.strip_prefix("Uid:"))
        .and_then(|l| l.split_whitespace().next().map(str::to_owned));
    if uid.as_deref() != Some("0") {
        return Some("not root: cannot mount test filesystems".into());
    }
    let ok = Command::new("unshare")
        .args(["-m", "--propagation", "private", "true"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    (!ok).then(|| "`unshare -m` is not available".into())
}

macro_rules! need_mounts {
    () => {
        if let Some(why) = no_mounts() {
            eprintln!("skipped: {why}");
            return;
        }
    };
}

/// Start `granjet run` on `$R` in the background, stop it (SIGSTOP) once job
/// `$J` has logged a checkpoint (written and synced), keep a copy of
/// that checkpoint in `before/`, run `$1`, let granjet go on and wait for it.
const FAULT_MID_RUN: &str = r#"
fault_mid_run() {
    "$G" run faults.toml --results "$R" --jobs 2 > run1.out 2> run1.err &
    pid=$!
    while ! grep -q '^checkpoint ' "$J/log.txt" 2>/dev/null; do
        kill -0 $pid 2>/dev/null || { echo "granjet ended before the job's first checkpoint" >&2; exit 1; }
        sleep 0.01
    done
    kill -STOP $pid
    # A fault after the job finished would test nothing.
    if [ -e "$J/DONE" ]; then echo "the job finished before the fault could be applied" >&2; exit 1; fi
    mkdir -p before && cp "$J"/checkpoints/ckpt-*.bin before/
    # The newest checkpoint file, not the log's last line: the job may have
    # stopped between writing a checkpoint and logging it.
    ls before | sed -n 's/^ckpt-0*\([0-9][0-9]*\)\.bin$/\1/p' | sort -n | tail -n 1 > before/step
    eval "$1"
    # The fault may have killed it already.
    kill -CONT $pid 2>/dev/null || true
    set +e
    wait $pid
    echo $? > run1.code
    set -e
}
"#;

/// Assert that every job under `results` has the products of the reference.
fn assert_same_as_reference(w: &Work, results: &str) {
    for id in w.ids() {
        let a = w.path(&format!("reference/faults/jobs/{id}"));
        let b = w.path(&format!("{results}/faults/jobs/{id}"));
        assert!(b.join("DONE").exists(), "{}: not done", b.display());
        common::assert_same_frames(&a.join("frames.h5"), &b.join("frames.h5"));
        assert!(
            std::fs::read(a.join("telemetry.mcap")).unwrap()
                == std::fs::read(b.join("telemetry.mcap")).unwrap(),
            "{}: telemetry differs",
            b.display()
        );
        // DONE records the same, but for the bytes of frames.h5 (frames are
        // the same by h5diff, not always byte for byte).
        let done = |dir: &Path| {
            let text = std::fs::read_to_string(dir.join("DONE")).unwrap();
            let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
            let p = v["products"]
                .as_object_mut()
                .expect("DONE lists the products");
            assert!(p.remove("frames.h5").is_some());
            v
        };
        assert_eq!(done(&a), done(&b), "{}: DONE differs", b.display());
        assert!(
            newest_checkpoint(&a) == newest_checkpoint(&b),
            "{}: final checkpoints differ",
            b.display()
        );
    }
}

fn newest_checkpoint(job: &Path) -> Vec<u8> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(job.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    std::fs::read(v.pop().unwrap()).unwrap()
}

/// The checkpoint kept in `before/` is still in the job directory `dir`, byte for byte.
fn assert_checkpoint_kept(w: &Work, dir: &str) {
    let step: u64 = w.read("before/step").trim().parse().unwrap();
    let name = format!("ckpt-{step:012}.bin");
    let before = std::fs::read(w.path("before").join(&name)).unwrap();
    let after = std::fs::read(w.path(dir).join("checkpoints").join(&name))
        .unwrap_or_else(|e| panic!("{dir}/checkpoints/{name} was lost: {e}"));
    assert!(before == after, "{name} changed");
}

/// The other jobs finished in the faulted run.
fn assert_others_done(err: &str, failed: &str) {
    assert!(
        err.contains("3 done, 0 interrupted, 0 running elsewhere, 1 failed"),
        "{err}"
    );
    let done = err.lines().filter(|l| l.ends_with("): done")).count();
    assert_eq!(done, 3, "{err}");
    assert!(err.contains(&format!("failed: job {failed}: ")), "{err}");
}

#[test]
fn a_filesystem_that_fills_up_fails_that_job_only_and_the_job_resumes() {
    need_mounts!();
    let w = Work::new();
    let id = w.ids()[0].clone();
    // The job's directory is a 4 MiB tmpfs, filled up while the job runs.
    let script = format!(
        r#"set -e
{FAULT_MID_RUN}
mkdir -p "$J"
mount -t tmpfs -o size=4m granjet-test "$J"
fault_mid_run 'dd if=/dev/zero of="$J/filler" bs=4k 2>/dev/null || true'
"$G" status faults.toml --results "$R" > status1.out
cp -a "$J" after-fault
rm "$J/filler"
set +e
"$G" run faults.toml --results "$R" > run2.out 2> run2.err
echo $? > run2.code
set -e
cp -a "$J" after-resume
umount "$J"
rm -r "$J" && mv after-resume "$J"
"#
    );
    w.script(true, "full", &id, &script);
    let err = w.read("run1.err");
    assert_eq!(w.read("run1.code").trim(), "3", "{err}");
    assert_others_done(&err, &id);
    let step = w.read("before/step").trim().to_string();
    let failed = w.read("after-fault/FAILED");
    for text in [&err, &failed] {
        for want in [
            format!("full/faults/jobs/{id}/"),
            "the filesystem is full".to_string(),
            "No space left on device".to_string(),
            "Free space on the filesystem mounted at".to_string(),
            format!("then run `granjet run faults.toml --results full` again: the job resumes from its checkpoint at step {step} "),
        ] {
            assert!(text.contains(&want), "missing {want:?} in: {text}");
        }
    }
    let status = w.read("status1.out");
    assert!(
        status.contains(id.as_str()) && status.contains("failed: cannot"),
        "{status}"
    );
    assert!(status.contains("4 jobs: 3 done"), "{status}");
    assert_checkpoint_kept(&w, "after-fault");
    let err2 = w.read("run2.err");
    assert_eq!(w.read("run2.code").trim(), "0", "{err2}");
    assert!(
        w.read(&format!("full/faults/jobs/{id}/log.txt"))
            .contains(&format!("(step {step})")),
        "the job must resume from its checkpoint at step {step}"
    );
    assert_same_as_reference(&w, "full");
}

#[test]
fn a_filesystem_that_turns_read_only_fails_that_job_only_and_the_job_resumes() {
    need_mounts!();
    let w = Work::new();
    let id = w.ids()[1].clone();
    let loop_ok = Command::new("sh")
        .args([
            "-c",
            "command -v mkfs.ext4 && test -e /dev/loop-control && test -d /sys/fs/ext4",
        ])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !loop_ok {
        eprintln!("skipped: no loop devices, ext4 or mkfs.ext4 for a read-only filesystem");
        return;
    }
    // The job's directory is an ext4 image that remounts itself read-only on
    // an error; the test triggers one (as a failing disk would) while the job
    // runs. Files open for writing then fail with EIO, new ones with EROFS.
    let script = format!(
        r#"set -e
{FAULT_MID_RUN}
truncate -s 32M fs.img
mkfs.ext4 -q -F fs.img
mkdir -p "$J"
mount -o loop,errors=remount-ro fs.img "$J"
dev=$(basename "$(findmnt -n -o SOURCE "$J")")
fault_mid_run 'echo granjet-test > /sys/fs/ext4/$dev/trigger_fs_error'
"$G" status faults.toml --results "$R" > status1.out
cp -a "$J" after-fault
umount "$J"
set +e
e2fsck -fy fs.img > fsck.out 2>&1
set -e
mount -o loop fs.img "$J"
set +e
"$G" run faults.toml --results "$R" > run2.out 2> run2.err
echo $? > run2.code
set -e
cp -a "$J" after-resume
umount "$J"
rm -r "$J" && mv after-resume "$J"
"#
    );
    w.script(true, "readonly", &id, &script);
    let err = w.read("run1.err");
    assert_eq!(w.read("run1.code").trim(), "3", "{err}");
    assert_others_done(&err, &id);
    let step = w.read("before/step").trim().to_string();
    for want in [
        format!("readonly/faults/jobs/{id}/"),
        "the filesystem is read-only".to_string(),
        "writable again".to_string(),
        format!("then run `granjet run faults.toml --results readonly` again: the job resumes from its checkpoint at step {step} "),
        // No FAILED file on a read-only filesystem: said on stderr instead.
        "Its FAILED file could not be written either".to_string(),
    ] {
        assert!(err.contains(&want), "missing {want:?} in: {err}");
    }
    assert!(!w.path("after-fault/FAILED").exists());
    assert!(!w.path("after-fault/DONE").exists());
    // status claims nothing false: the job is resumable from its checkpoint.
    let status = w.read("status1.out");
    let row = status.lines().find(|l| l.starts_with(&id)).unwrap();
    assert!(row.contains("partial"), "{status}");
    assert!(status.contains("4 jobs: 3 done"), "{status}");
    assert_checkpoint_kept(&w, "after-fault");
    let err2 = w.read("run2.err");
    assert_eq!(w.read("run2.code").trim(), "0", "{err2}");
    assert!(
        w.read(&format!("readonly/faults/jobs/{id}/log.txt"))
            .contains(&format!("(step {step})")),
        "the job must resume from its checkpoint at step {step}"
    );
    assert_same_as_reference(&w, "readonly");
}

#[test]
fn a_checkpoint_directory_removed_mid_run_is_made_again() {
    let w = Work::new();
    let id = w.ids()[2].clone();
    // Removed while the job runs: the job carries on and finishes.
    let script = format!(
        r#"set -e
{FAULT_MID_RUN}
fault_mid_run 'rm -r "$J/checkpoints"'
"#
    );
    w.script(false, "removed", &id, &script);
    let err = w.read("run1.err");
    assert_eq!(w.read("run1.code").trim(), "0", "{err}");
    assert!(
        err.contains(&format!("the checkpoint directory removed/faults/jobs/{id}/checkpoints was removed while the job ran; it is made again")),
        "{err}"
    );
    assert!(
        err.contains("4 done, 0 interrupted, 0 running elsewhere, 0 failed"),
        "{err}"
    );
    assert_same_as_reference(&w, "removed");

    // Removed, then the run is killed before the job's next checkpoint: the
    // resume starts the job afresh and gives the same products.
    std::fs::remove_dir_all(w.path("before")).unwrap();
    let script = format!(
        r#"set -e
{FAULT_MID_RUN}
fault_mid_run 'rm -r "$J/checkpoints"; kill -KILL $pid'
"#
    );
    w.script(false, "killed", &id, &script);
    assert!(!w.path(&format!("killed/faults/jobs/{id}/DONE")).exists());
    let o = w.granjet(&["run", "faults.toml", "--results", "killed"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_as_reference(&w, "killed");
}

#[test]
fn damaged_products_of_finished_jobs_are_found_and_made_again() {
    let w = Work::new();
    let ids = w.ids();
    let copy = Command::new("cp")
        .args(["-a", "reference", "damaged"])
        .current_dir(w.path(""))
        .status()
        .unwrap();
    assert!(copy.success());
    // Without the archive: its valid entries would count the jobs done.
    std::fs::remove_dir_all(w.path("damaged/archive")).unwrap();
    let job = |k: usize| w.path(&format!("damaged/faults/jobs/{}", ids[k]));
    // Truncated frames of job 0, telemetry of job 1 overwritten with garbage
    // of the same length.
    let frames = job(0).join("frames.h5");
    let bytes = std::fs::read(&frames).unwrap();
    std::fs::write(&frames, &bytes[..bytes.len() / 2]).unwrap();
    let tel = job(1).join("telemetry.mcap");
    let n = std::fs::metadata(&tel).unwrap().len() as usize;
    std::fs::write(&tel, (0..n).map(|k| (k * 7 + 3) as u8).collect::<Vec<u8>>()).unwrap();
    let untouched = std::fs::read(job(2).join("log.txt")).unwrap();

    // Sizes show the truncation; the same-length garbage needs --verify.
    let o = w.granjet(&["status", "faults.toml", "--results", "damaged"]);
    let quick = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(quick.contains("frames.h5 has"), "{quick}");
    assert!(quick.contains("3 done"), "{quick}");
    let o = w.granjet(&["status", "faults.toml", "--results", "damaged", "--verify"]);
    let status = String::from_utf8_lossy(&o.stdout).into_owned();
    for k in [0, 1] {
        let row = status.lines().find(|l| l.starts_with(&ids[k])).unwrap();
        assert!(row.contains("damaged: "), "{status}");
    }
    assert!(status.contains("frames.h5 has"), "{status}");
    assert!(
        status.contains("telemetry.mcap does not match the SHA-256"),
        "{status}"
    );
    assert!(
        status.contains("2 done, 0 running, 0 partial, 0 failed, 0 pending, 2 damaged"),
        "{status}"
    );

    let o = w.granjet(&["run", "faults.toml", "--results", "damaged", "--jobs", "2"]);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    for k in [0, 1] {
        assert!(
            err.contains(&format!("finished job {} is damaged", ids[k])),
            "{err}"
        );
    }
    assert!(err.contains("it runs again from the beginning"), "{err}");
    assert_eq!(err.matches("): already done").count(), 2, "{err}");
    assert!(std::fs::read(job(2).join("log.txt")).unwrap() == untouched);
    assert_same_as_reference(&w, "damaged");
    let o = w.granjet(&["status", "faults.toml", "--results", "damaged"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("4 jobs: 4 done"));
}

#[test]
fn damaged_segments_of_a_partial_job_send_it_back_to_a_good_checkpoint() {
    let w = Work::new();
    let id = w.ids()[3].clone();
    // Kill the run once the job has logged three checkpoints: it keeps the
    // last two, and the segments before them.
    let script = r#"set -e
"$G" run faults.toml --results "$R" --jobs 2 > /dev/null 2>&1 &
pid=$!
while :; do
    n=$(grep -c '^checkpoint ' "$J/log.txt" 2>/dev/null) || n=0
    [ "$n" -lt 3 ] || break
    kill -0 $pid 2>/dev/null || { echo "granjet ended before three checkpoints" >&2; exit 1; }
    sleep 0.01
done
kill -KILL $pid
wait $pid || true
"#;
    w.script(false, "partial", &id, script);
    let job = w.path(&format!("partial/faults/jobs/{id}"));
    assert!(!job.join("DONE").exists());
    let mut steps: Vec<u64> = std::fs::read_dir(job.join("checkpoints"))
        .unwrap()
        .filter_map(|e| {
            let n = e.unwrap().file_name().to_string_lossy().into_owned();
            n.strip_prefix("ckpt-")?.strip_suffix(".bin")?.parse().ok()
        })
        .collect();
    steps.sort();
    // The job keeps the last two; a kill between writing a checkpoint and
    // removing the oldest leaves three, and the newest two are the ones kept.
    assert!(
        matches!(steps.len(), 2 | 3),
        "the last two checkpoints are kept: {steps:?}"
    );
    let (older, newest) = (steps[steps.len() - 2], steps[steps.len() - 1]);
    for (case, start, back) in [
        // The segment that leads to the newest checkpoint: back to the older one.
        (
            "truncated",
            older,
            format!("so the job resumes from its checkpoint at step {older}"),
        ),
        // The first segment: no checkpoint before it, back to the beginning.
        (
            "garbage",
            0,
            "so the job starts again from the beginning".to_string(),
        ),
        // The segment an older granjet would have written (an HDF5 file): not joined.
        (
            "older",
            0,
            "so the job starts again from the beginning".to_string(),
        ),
    ] {
        let results = format!("partial-{case}");
        let copy = Command::new("cp")
            .args(["-a", "partial", &results])
            .current_dir(w.path(""))
            .status()
            .unwrap();
        assert!(copy.success());
        let seg = w.path(&format!(
            "{results}/faults/jobs/{id}/segments/frames-{start:012}.chunks"
        ));
        let bytes = std::fs::read(&seg).unwrap();
        let name = match case {
            "truncated" => {
                std::fs::write(&seg, &bytes[..bytes.len() / 2]).unwrap();
                format!("frames-{start:012}.chunks is damaged (")
            }
            "garbage" => {
                std::fs::write(&seg, vec![0x5a; bytes.len()]).unwrap();
                format!("frames-{start:012}.chunks is damaged (")
            }
            _ => {
                std::fs::rename(&seg, seg.with_extension("h5")).unwrap();
                format!("frames-{start:012}.h5 is of an older granjet")
            }
        };
        let o = w.granjet(&["run", "faults.toml", "--results", &results]);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "{err}");
        assert!(err.contains(&name), "{case}: {err}");
        assert!(
            err.contains(&format!("the checkpoint at step {newest} needs it, {back}")),
            "{case}: {err}"
        );
        assert_same_as_reference(&w, &results);
    }
}
