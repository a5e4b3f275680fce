use super::*;
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

/// A lock file naming `h`, as another process would have written it.
fn plant(dir: &Path, h: &Holder) {
    std::fs::write(dir.join(LOCK_FILE), h.to_text("planted")).unwrap();
}

/// This process as a holder, with its true boot id and start time.
fn me() -> Holder {
    let h = Holder::me();
    assert!(h.boot_id.is_some() && h.start_time.is_some(), "{h:?}");
    h
}

/// A pid no process has: pids stay below the largest pid_max, 2^22.
const NO_PID: u32 = 4_194_304;

#[test]
fn exclusive_and_stale_takeover() {
    let d = tempfile::tempdir().unwrap();
    let a = Lock::acquire(d.path()).unwrap().expect("free");
    assert!(
        Lock::acquire(d.path()).unwrap().is_none(),
        "held by this live process"
    );
    drop(a);
    assert!(!d.path().join(LOCK_FILE).exists(), "released on drop");
    plant(
        d.path(),
        &Holder {
            pid: NO_PID,
            ..me()
        },
    );
    let b = Lock::acquire(d.path())
        .unwrap()
        .expect("stale lock taken over");
    // Nothing but the lock is left in the directory.
    let names: Vec<_> = std::fs::read_dir(d.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, [LOCK_FILE]);
    drop(b);
}

#[test]
fn the_lock_records_boot_id_and_start_time() {
    let d = tempfile::tempdir().unwrap();
    let _l = Lock::acquire(d.path()).unwrap().unwrap();
    let h = holder(&d.path().join(LOCK_FILE)).unwrap();
    assert_eq!(h.pid, std::process::id());
    assert_eq!(h.boot_id, boot_id());
    assert_eq!(
        h.start_time,
        Some(ProcStat::of(std::process::id()).unwrap().start_time)
    );
    assert!(h.alive());
}

#[test]
fn proc_stat_is_read_after_the_last_parenthesis() {
    // A command name may hold spaces and parentheses.
    let line = "4242 (a) b (c) S 1 4242 4242 0 -1 4194560 100 0 0 0 5 3 0 0 20 0 1 0 987654 1000 10 18446744073709551615";
    assert_eq!(
        ProcStat::parse(line),
        Some(ProcStat {
            state: 'S',
            start_time: 987654
        })
    );
    let zombie = "77 (true) Z 1 77 77 0 -1 4194564 0 0 0 0 0 0 0 0 20 0 1 0 31337 0 0";
    assert!(ProcStat::parse(zombie).unwrap().exited());
    assert_eq!(ProcStat::parse("12 (no fields)"), None);
    assert_eq!(ProcStat::parse("garbage"), None);
}

#[test]
fn a_zombie_holder_is_taken_over() {
    // A child that exits and is not reaped (yet) stays a zombie: its pid
    // exists, and only its state tells it is gone.
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let pid = child.id();
    let began = Instant::now();
    let stat = loop {
        let s = ProcStat::of(pid).expect("an unreaped child keeps its pid");
        if s.exited() {
            break s;
        }
        assert!(began.elapsed() < Duration::from_secs(60), "never a zombie");
        std::thread::sleep(Duration::from_millis(2));
    };
    assert_eq!(stat.state, 'Z');
    let d = tempfile::tempdir().unwrap();
    let zombie = Holder {
        pid,
        start_time: Some(stat.start_time),
        ..me()
    };
    plant(d.path(), &zombie);
    assert!(!zombie.alive());
    assert!(
        Lock::acquire(d.path()).unwrap().is_some(),
        "a zombie holds nothing"
    );
    // The same in a lock of an older granjet (host and pid only).
    let old = tempfile::tempdir().unwrap();
    std::fs::write(
        old.path().join(LOCK_FILE),
        format!("host={}\npid={pid}\n", host()),
    )
    .unwrap();
    assert!(Lock::acquire(old.path()).unwrap().is_some());
    child.wait().unwrap();
}

#[test]
fn a_reused_pid_is_taken_over() {
    // This very process, live, under the pid of the lock, but started at
    // another time than the lock's holder: another process.
    let d = tempfile::tempdir().unwrap();
    let t = me().start_time.unwrap();
    let reused = Holder {
        start_time: Some(t + 1),
        ..me()
    };
    plant(d.path(), &reused);
    assert!(!reused.alive());
    assert!(Lock::acquire(d.path()).unwrap().is_some());
}

#[test]
fn a_lock_of_an_earlier_boot_is_taken_over() {
    let d = tempfile::tempdir().unwrap();
    let earlier = Holder {
        boot_id: Some("00000000-0000-4000-8000-000000000000".into()),
        ..me()
    };
    plant(d.path(), &earlier);
    assert!(!earlier.alive());
    assert!(Lock::acquire(d.path()).unwrap().is_some());
}

#[test]
fn a_live_holder_is_respected() {
    // This process, with its true boot id and start time.
    let d = tempfile::tempdir().unwrap();
    plant(d.path(), &me());
    assert!(Lock::acquire(d.path()).unwrap().is_none());
    // Another live process.
    let mut child = std::process::Command::new("sleep")
        .arg("30")
        .spawn()
        .unwrap();
    let other = Holder {
        pid: child.id(),
        start_time: Some(ProcStat::of(child.id()).unwrap().start_time),
        ..me()
    };
    plant(d.path(), &other);
    assert!(other.alive());
    assert!(Lock::acquire(d.path()).unwrap().is_none());
    // A lock of an older granjet naming a live pid: respected, as before.
    std::fs::write(
        d.path().join(LOCK_FILE),
        format!("host={}\npid={}\n", host(), child.id()),
    )
    .unwrap();
    assert!(Lock::acquire(d.path()).unwrap().is_none());
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(Lock::acquire(d.path()).unwrap().is_some(), "gone now");
}

#[test]
fn racers_on_one_stale_lock_take_it_over_once() {
    // Threads of one process are racers as processes are: each reads the
    // stale lock, finds it stale, and takes it over; the lock must end up
    // held by exactly one.
    const RACERS: usize = 8;
    for round in 0..100 {
        let d = tempfile::tempdir().unwrap();
        plant(
            d.path(),
            &Holder {
                pid: NO_PID,
                ..me()
            },
        );
        if round % 2 == 1 {
            // And a claim on it left by a racer killed while holding it.
            let stale = std::fs::read(d.path().join(LOCK_FILE)).unwrap();
            let claim = claim_path(&d.path().join(LOCK_FILE), &stale);
            let dead = Holder {
                pid: NO_PID + 1,
                ..me()
            };
            std::fs::write(claim, dead.to_text("killed")).unwrap();
        }
        let start = Arc::new(Barrier::new(RACERS));
        let dir = Arc::new(d.path().to_path_buf());
        let handles: Vec<_> = (0..RACERS)
            .map(|_| {
                let (start, dir) = (start.clone(), dir.clone());
                std::thread::spawn(move || {
                    start.wait();
                    Lock::acquire(&dir).unwrap()
                })
            })
            .collect();
        // The locks are held until every racer is done.
        let won: Vec<Lock> = handles
            .into_iter()
            .filter_map(|h| h.join().unwrap())
            .collect();
        assert_eq!(won.len(), 1, "round {round}: {} winners", won.len());
        let text = std::fs::read_to_string(won[0].path()).unwrap();
        assert_eq!(text, won[0].text, "the winner's lock is the file");
        drop(won);
        let left: Vec<_> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert!(left.is_empty(), "round {round}: left {left:?}");
    }
}

#[test]
fn a_dropped_lock_leaves_a_lock_taken_over_from_it_alone() {
    let d = tempfile::tempdir().unwrap();
    let a = Lock::acquire(d.path()).unwrap().unwrap();
    // Someone took it over (as a Slurm check may, wrongly) and holds it now.
    plant(d.path(), &me());
    drop(a);
    assert!(d.path().join(LOCK_FILE).exists());
}

#[test]
fn slurm_job_id_is_recorded_and_read_back() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join(LOCK_FILE);
    std::fs::write(&p, "host=node7\npid=12\nslurm_job=4711\n").unwrap();
    let h = holder(&p).unwrap();
    assert_eq!(h.slurm_job.as_deref(), Some("4711"));
    assert_eq!(h.describe(), "node7:12, Slurm job 4711");
    // Another host and no Slurm job id: nothing can tell it is gone.
    std::fs::write(&p, "host=node7\npid=12\n").unwrap();
    assert!(holder(&p).unwrap().alive());
}

#[test]
fn an_unreadable_lock_is_taken_over_once_it_is_old() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join(LOCK_FILE);
    std::fs::write(&p, "").unwrap();
    // Fresh: perhaps being written (where there are no hard links).
    assert!(Lock::acquire(d.path()).unwrap().is_none());
    let old = std::time::SystemTime::now() - Duration::from_secs(60);
    std::fs::File::options()
        .write(true)
        .open(&p)
        .unwrap()
        .set_modified(old)
        .unwrap();
    assert!(Lock::acquire(d.path()).unwrap().is_some());
}
