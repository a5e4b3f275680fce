//! Golden digest of a tiny frictional jet: fails when the numerics change
//! without a `PHYSICS_VERSION` bump (then bump it and record the new digest).

mod common;

use granjet::scene::build::Scene;
use granjet::scene::job::JobSpec;
use sha2::{Digest, Sha256};

/// `(PHYSICS_VERSION, digest)` of every version so far.
const GOLDEN: &[(u32, &str)] = &[
    (
        1,
        "7d772492e2b5a79eb110d841da2bbf70d66de926722d2217867b6fe8f7a93309",
    ),
    // 2: the cruising block changes the array order, hence the order of the
    // force sums, in larger scenes (the reference job ends with 3612 grains
    // left instead of 3660); in this small one every sum kept its order.
    (
        2,
        "7d772492e2b5a79eb110d841da2bbf70d66de926722d2217867b6fe8f7a93309",
    ),
];

#[test]
fn numerics_match_the_recorded_digest() {
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join("j.toml");
    std::fs::write(
        &job,
        "seed = 5\n[scene.jet]\nphi0 = 0.8\ngrains = 200\nr_jet = 4.0\n[material]\ntc = 0.1\ne = 0.75\nmu_p = 0.4\n",
    )
    .unwrap();
    let spec = JobSpec::load(&job).unwrap();
    let mut sys = Scene::build(&spec, &job).unwrap().system;
    sys.run(4000);
    assert!(sys.monitor.contacts > 20, "the jet must be on the target");
    let mut order: Vec<usize> = (0..sys.grains.len()).collect();
    order.sort_by_key(|&k| sys.grains.id[k]);
    let mut h = Sha256::new();
    for k in order {
        let g = &sys.grains;
        for v in [g.pos[k].x, g.pos[k].y, g.vel[k].x, g.vel[k].y, g.omega[k]] {
            h.update(v.to_le_bytes());
        }
    }
    let digest: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    let (_, want) = GOLDEN
        .iter()
        .find(|(v, _)| *v == granjet::PHYSICS_VERSION)
        .expect("record the digest of the current PHYSICS_VERSION in GOLDEN");
    assert_eq!(
        digest, *want,
        "the numerics changed: bump PHYSICS_VERSION in src/lib.rs and record this digest for it"
    );
}
