//! Threads inside one job: the state after any number of steps is
//! bit-identical for every thread count, and identical to the serial `run`
//! (`System`'s `PartialEq` compares every float exactly, histories included).

mod common;

use common::{grain, grain_scene};
use granjet::dem::system::System;
use granjet::scene::build::Scene;
use granjet::scene::job::JobSpec;

fn pool(t: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(t)
        .build()
        .unwrap()
}

/// A small jet on the tethered, bonded target, with a tight exit box so that
/// grains leave during the run.
fn small_jet(mu_p: f64, scheme: &str) -> System {
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join("j.toml");
    std::fs::write(
        &job,
        format!(
            "seed = 7\n[scene.jet]\nphi0 = 0.8\ngrains = 500\nr_jet = 5.0\n\
             exit_box = {{ x_min = -5.0, x_max = 200.0, y_abs_max = 9.0 }}\n\
             [material]\ntc = 0.1\ne = 0.75\nmu_p = {mu_p}\n\
             [integrator]\nscheme = \"{scheme}\"\n"
        ),
    )
    .unwrap();
    let spec = JobSpec::load(&job).unwrap();
    Scene::build(&spec, &job).unwrap().system
}

/// Run `start` serially and on 1, 2 and 3 threads, in `chunks` calls of
/// `steps` each; every result must equal the serial one.
fn same_for_all_thread_counts(start: &System, chunks: u64, steps: u64, what: &str) -> System {
    let mut serial = start.clone();
    for _ in 0..chunks {
        serial.run(steps);
    }
    for t in [1, 2, 3] {
        let p = pool(t);
        let mut sys = start.clone();
        for _ in 0..chunks {
            sys.run_on(steps, Some(&p));
        }
        assert_eq!(sys.grains, serial.grains, "{what}: grains, {t} threads");
        assert_eq!(sys.nlist, serial.nlist, "{what}: histories, {t} threads");
        assert_eq!(sys.monitor, serial.monitor, "{what}: monitor, {t} threads");
        assert!(sys == serial, "{what}: whole state, {t} threads");
    }
    serial
}

#[test]
fn frictional_jet_is_identical_on_any_thread_count() {
    for scheme in ["ab2", "velocity-verlet"] {
        let start = small_jet(0.4, scheme);
        let end = same_for_all_thread_counts(&start, 4, 1000, scheme);
        assert!(
            end.monitor.contacts > 30,
            "{scheme}: the jet must be on the target"
        );
        assert!(!end.exits.is_empty(), "{scheme}: grains must leave");
        assert!(
            end.nlist.cruising() > 0,
            "{scheme}: the tail must still cruise, so the threads skip the block"
        );
        assert!(
            end.nlist.xi.iter().any(|&x| x != 0.0),
            "{scheme}: histories"
        );
        assert!(
            end.grains.omega.iter().any(|&w| w != 0.0),
            "{scheme}: rotation"
        );
    }
}

#[test]
fn frictionless_jet_is_identical_on_any_thread_count() {
    for scheme in ["ab2", "velocity-verlet"] {
        let start = small_jet(0.0, scheme);
        let end = same_for_all_thread_counts(&start, 3, 1500, scheme);
        assert!(
            end.monitor.contacts > 30,
            "{scheme}: the jet must be on the target"
        );
        assert!(!end.exits.is_empty(), "{scheme}: grains must leave");
        assert!(
            end.nlist.cruising() > 0,
            "{scheme}: the tail must still cruise, so the threads skip the block"
        );
    }
}

#[test]
fn plane_contacts_are_identical_on_any_thread_count() {
    // A frictional heap settling on the test plane under a body force: plane
    // contacts and their histories go through the per-grain pass.
    let mut list = String::from(
        "{\"header\": {\"version\": 1, \"plane\": {\"point\": [0, 0], \"normal\": [0, 1]}}}\n",
    );
    let mut id = 0;
    for row in 0..12 {
        for col in 0..30 {
            let x = col as f64 * 1.02 + 0.3 * (row % 2) as f64;
            let y = 0.6 + row as f64 * 1.05;
            let vx = 0.1 * ((id * 7 % 11) as f64 - 5.0) / 5.0;
            let g = grain(id, x, y, vx, 0.0, 0.9 + 0.1 * (id % 3) as f64, 1.0, "jet");
            list.push_str(&g.replace("\"kind\"", "\"body_force\": [0, -1], \"kind\""));
            id += 1;
        }
    }
    for scheme in ["ab2", "velocity-verlet"] {
        let (_c, scene) = grain_scene(
            &list,
            &format!(
                "[material]\ntc = 0.1\ne = 0.75\nmu_p = 0.4\n[integrator]\nscheme = \"{scheme}\"\n"
            ),
        );
        let end = same_for_all_thread_counts(&scene.system, 2, 1500, scheme);
        assert!(
            end.grains.plane_xi.iter().any(|&x| x != 0.0),
            "{scheme}: the heap must rub on the plane"
        );
    }
}

#[test]
fn a_state_saved_on_two_threads_resumes_on_one() {
    // Through serialisation, as a checkpoint: derived indices are rebuilt.
    let cfg = bincode::config::standard();
    let mut serial = small_jet(0.4, "ab2");
    let mut sys = serial.clone();
    serial.run(3000);
    sys.run_on(1500, Some(&pool(2)));
    let bytes = bincode::serde::encode_to_vec(&sys, cfg).unwrap();
    let (mut back, _): (System, usize) = bincode::serde::decode_from_slice(&bytes, cfg).unwrap();
    back.run(1500);
    assert!(back == serial, "resumed on one thread");
    // And the other way round.
    let mut sys = small_jet(0.4, "ab2");
    sys.run(1500);
    let bytes = bincode::serde::encode_to_vec(&sys, cfg).unwrap();
    let (mut back, _): (System, usize) = bincode::serde::decode_from_slice(&bytes, cfg).unwrap();
    back.run_on(1500, Some(&pool(2)));
    assert!(back == serial, "resumed on two threads");
}
