use super::*;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Inner {
    count: u32,
    pairs: Vec<(i64, f32)>,
    label: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct State {
    positions: Vec<f64>,
    inner: Inner,
    maybe: Option<u64>,
    nothing: Option<Inner>,
    name: String,
    rng: [u64; 4],
}

fn state(seed: u64) -> State {
    State {
        positions: (0..50)
            .map(|i| (i as f64 + seed as f64) * 0.125 - 3.0)
            .chain([-0.0, f64::INFINITY, f64::MIN_POSITIVE, 1e-300, f64::MAX])
            .collect(),
        inner: Inner {
            count: 7 + seed as u32,
            pairs: vec![(-1, 0.5), (i64::MAX, -2.25), (i64::MIN, f32::EPSILON)],
            label: Some("inner λ ✓".to_owned()),
        },
        maybe: Some(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15)),
        nothing: None,
        name: format!("jet-{seed}"),
        rng: [seed, !seed, 3, u64::MAX],
    }
}

const JOB: &str = "job-0123abcd";
const PHYS: u32 = 3;

fn header(step: u64) -> Header {
    Header {
        format_version: FORMAT_VERSION,
        physics_version: PHYS,
        job_id: JOB.to_owned(),
        step,
    }
}

fn file_name(path: &Path) -> String {
    path.file_name().unwrap().to_str().unwrap().to_owned()
}

/// A directory with checkpoints at steps 100 and 200; returns the two paths.
fn two(dir: &CheckpointDir) -> (PathBuf, PathBuf) {
    let p1 = dir.write(&header(100), &state(1)).unwrap();
    let p2 = dir.write(&header(200), &state(2)).unwrap();
    (p1, p2)
}

fn assert_fell_back(dir: &CheckpointDir, newest: &Path, what: &str) {
    let loaded = dir
        .load_latest::<State>(PHYS, JOB)
        .unwrap_or_else(|e| panic!("{what}: {e}"))
        .unwrap_or_else(|| panic!("{what}: nothing loaded"));
    assert_eq!(loaded.header, header(100), "{what}");
    assert_eq!(loaded.state, state(1), "{what}");
    assert_eq!(loaded.path, dir.path_of(100), "{what}");
    assert_eq!(loaded.warnings.len(), 1, "{what}: {:?}", loaded.warnings);
    assert!(
        loaded.warnings[0].contains(&file_name(newest)),
        "{what}: warning does not name the file: {}",
        loaded.warnings[0]
    );
}

#[test]
fn round_trip() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path().join("a/b/ckpt"));
    let path = dir.write(&header(42), &state(5)).unwrap();
    assert_eq!(path, tmp.path().join("a/b/ckpt/ckpt-000000000042.bin"));
    let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
    assert_eq!(loaded.header, header(42));
    assert_eq!(loaded.state, state(5));
    assert_eq!(loaded.path, path);
    assert!(loaded.warnings.is_empty());
    // -0.0 keeps its sign bit.
    assert!(loaded.state.positions[50].is_sign_negative());
}

#[test]
fn layout_is_as_documented() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    let s = state(9);
    let path = dir.write(&header(0x0102_0304_0506), &s).unwrap();
    assert_eq!(file_name(&path), "ckpt-1108152157446.bin");
    let bytes = fs::read(&path).unwrap();
    let n = JOB.len();
    assert_eq!(&bytes[0..8], b"GJCKPT\0\x01");
    assert_eq!(&bytes[8..12], &FORMAT_VERSION.to_le_bytes());
    assert_eq!(&bytes[12..16], &PHYS.to_le_bytes());
    assert_eq!(&bytes[16..24], &0x0102_0304_0506u64.to_le_bytes());
    assert_eq!(&bytes[24..28], &(n as u32).to_le_bytes());
    assert_eq!(&bytes[28..28 + n], JOB.as_bytes());
    let m = u64::from_le_bytes(bytes[28 + n..36 + n].try_into().unwrap()) as usize;
    assert_eq!(bytes.len(), 36 + n + m + 16);
    // The payload is a zstd frame of the state's bincode encoding.
    let raw = bincode::serde::encode_to_vec(&s, bincode::config::standard()).unwrap();
    assert_eq!(zstd::decode_all(&bytes[36 + n..36 + n + m]).unwrap(), raw);
    assert_eq!(
        &bytes[36 + n + m..],
        xxhash_rust::xxh3::xxh3_128(&bytes[..36 + n + m]).to_le_bytes()
    );
}

#[test]
fn keeps_exactly_the_last_two() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    for (i, step) in [10u64, 20, 30, 40].into_iter().enumerate() {
        dir.write(&header(step), &state(i as u64)).unwrap();
    }
    assert_eq!(dir.list().unwrap(), vec![dir.path_of(30), dir.path_of(40)]);
    let names: Vec<String> = fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
    assert_eq!(loaded.header.step, 40);
    assert_eq!(loaded.state, state(3));
}

#[test]
fn list_orders_numerically_and_ignores_other_names() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    dir.write(&header(999_999_999_999), &state(0)).unwrap();
    dir.write(&header(1_000_000_000_000), &state(1)).unwrap();
    for junk in [
        "ckpt-1.bin",
        "ckpt-0000000000001.bin",
        "ckpt-00000000000a.bin",
        "ckpt-000000000001.bin.bak",
        "notes.txt",
    ] {
        fs::write(tmp.path().join(junk), b"x").unwrap();
    }
    fs::create_dir(tmp.path().join("ckpt-000000000003.bin")).unwrap();
    assert_eq!(
        dir.list().unwrap(),
        vec![dir.path_of(999_999_999_999), dir.path_of(1_000_000_000_000)]
    );
    assert_eq!(
        file_name(&dir.path_of(1_000_000_000_000)),
        "ckpt-1000000000000.bin"
    );
    let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
    assert_eq!(loaded.header.step, 1_000_000_000_000);
}

#[test]
fn writing_an_older_step_drops_the_newer_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    for step in [100, 200, 300] {
        dir.write(&header(step), &state(step)).unwrap();
    }
    // The run went back to step 200 and writes 250: 300 belongs to the abandoned line.
    dir.write(&header(250), &state(250)).unwrap();
    assert_eq!(
        dir.list().unwrap(),
        vec![dir.path_of(200), dir.path_of(250)]
    );
    // Rewriting the same step replaces it.
    dir.write(&header(250), &state(7)).unwrap();
    assert_eq!(
        dir.list().unwrap(),
        vec![dir.path_of(200), dir.path_of(250)]
    );
    let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
    assert_eq!(loaded.state, state(7));
}

#[test]
fn nothing_to_load() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = CheckpointDir::new(tmp.path().join("missing"));
    assert!(missing.load_latest::<State>(PHYS, JOB).unwrap().is_none());
    assert!(missing.list().unwrap().is_empty());
    missing.clean_temp().unwrap();
    let empty = CheckpointDir::new(tmp.path());
    assert!(empty.load_latest::<State>(PHYS, JOB).unwrap().is_none());
}

#[test]
fn truncated_newest_falls_back_to_previous() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    let (_, p2) = two(&dir);
    let full = fs::read(&p2).unwrap();
    let len = full.len();
    let header_end = 36 + JOB.len();
    for cut in [
        0,
        1,
        5,
        8,
        10,
        12,
        20,
        26,
        28,
        28 + JOB.len() / 2,
        header_end - 1,
        header_end,
        header_end + 3,
        len / 2,
        len - 33,
        len - 32,
        len - 31,
        len - 1,
    ] {
        fs::write(&p2, &full[..cut]).unwrap();
        assert_fell_back(&dir, &p2, &format!("truncated to {cut} bytes"));
    }
    // Padding at the end is damage as well.
    let mut longer = full.clone();
    longer.push(0);
    fs::write(&p2, &longer).unwrap();
    assert_fell_back(&dir, &p2, "one byte appended");
}

#[test]
fn every_flipped_byte_is_detected() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    let (_, p2) = two(&dir);
    let full = fs::read(&p2).unwrap();
    // Every byte, two flips each, straight through the decoder.
    for pos in 0..full.len() {
        for mask in [0x01u8, 0xff] {
            let mut bad = full.clone();
            bad[pos] ^= mask;
            assert!(
                decode_checkpoint::<State>(&bad, 200, PHYS, JOB).is_err(),
                "flip {mask:#04x} at byte {pos} of {} not detected",
                full.len()
            );
        }
    }
    // A sample of positions through load_latest: header, payload and checksum.
    let mut positions: Vec<usize> = (0..40).collect();
    positions.extend((40..full.len()).step_by(17));
    positions.extend(full.len() - 32..full.len());
    for pos in positions {
        let mut bad = full.clone();
        bad[pos] ^= 0x20;
        fs::write(&p2, &bad).unwrap();
        assert_fell_back(&dir, &p2, &format!("byte {pos} flipped"));
    }
}

#[test]
fn all_damaged_is_corrupt_of_the_newest() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    let (p1, p2) = two(&dir);
    let b1 = fs::read(&p1).unwrap();
    fs::write(&p1, &b1[..b1.len() / 2]).unwrap();
    let mut b2 = fs::read(&p2).unwrap();
    b2[50] ^= 1;
    fs::write(&p2, &b2).unwrap();
    match dir.load_latest::<State>(PHYS, JOB) {
        Err(CheckpointError::Corrupt { path, reason, .. }) => {
            assert_eq!(path, p2);
            assert!(reason.contains("XXH3-128 checksum mismatch"), "{reason}");
        }
        other => panic!("expected Corrupt, got {other:?}"),
    }
    // A lone damaged checkpoint, e.g. garbage with the right name.
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    fs::write(dir.path_of(5), b"definitely not a checkpoint").unwrap();
    let err = dir.load_latest::<State>(PHYS, JOB).unwrap_err();
    assert!(matches!(&err, CheckpointError::Corrupt { path, .. } if *path == dir.path_of(5)));
    let msg = err.to_string();
    assert!(
        msg.contains("ckpt-000000000005.bin") && msg.contains("magic"),
        "{msg}"
    );
}

#[test]
fn physics_version_mismatch_is_incompatible() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    let (_, p2) = two(&dir);
    let err = dir.load_latest::<State>(PHYS + 1, JOB).unwrap_err();
    match &err {
        CheckpointError::Incompatible {
            path,
            found,
            expected_format,
            expected_physics,
            expected_job,
        } => {
            assert_eq!(*path, p2);
            assert_eq!(*found, header(200));
            assert_eq!(*expected_format, FORMAT_VERSION);
            assert_eq!(*expected_physics, PHYS + 1);
            assert_eq!(expected_job, JOB);
        }
        other => panic!("expected Incompatible, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("will restart from the beginning"), "{msg}");
    assert!(msg.contains("ckpt-000000000200.bin"), "{msg}");
}

#[test]
fn other_job_or_format_is_incompatible() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    two(&dir);
    let err = dir.load_latest::<State>(PHYS, "another-job").unwrap_err();
    assert!(matches!(err, CheckpointError::Incompatible { .. }), "{err}");

    // An intact file of a future format version: recognised, not reported as damage.
    let future = Header {
        format_version: FORMAT_VERSION + 1,
        ..header(300)
    };
    let bytes = encode_container(&future, b"whatever a later format holds").unwrap();
    fs::write(dir.path_of(300), bytes).unwrap();
    match dir.load_latest::<State>(PHYS, JOB) {
        Err(CheckpointError::Incompatible { found, .. }) => assert_eq!(found, future),
        other => panic!("expected Incompatible, got {other:?}"),
    }
    // An intact file of a format before the XXH3 checksum (its trailer a SHA-256):
    // recognised as well; the same file with one byte flipped is damage, found by the
    // SHA-256.
    let old = Header {
        format_version: FIRST_XXH3_VERSION - 1,
        ..header(400)
    };
    let bytes = encode_container(&old, b"an older format's payload").unwrap();
    let n = bytes.len();
    assert_eq!(
        &bytes[n - 32..],
        Sha256::digest(&bytes[..n - 32]).as_slice()
    );
    fs::write(dir.path_of(400), &bytes).unwrap();
    match dir.load_latest::<State>(PHYS, JOB) {
        Err(CheckpointError::Incompatible { found, .. }) => assert_eq!(found, old),
        other => panic!("expected Incompatible, got {other:?}"),
    }
    let mut bad = bytes.clone();
    bad[n - 40] ^= 1;
    let why = decode_checkpoint::<State>(&bad, 400, PHYS, JOB)
        .err()
        .unwrap()
        .reason;
    assert!(why.contains("SHA-256 checksum mismatch"), "{why}");
    // Writing with a foreign format version is refused.
    let err = dir.write(&future, &state(0)).unwrap_err();
    assert!(
        matches!(&err, CheckpointError::Io { source, .. } if source.kind() == io::ErrorKind::InvalidInput),
        "{err}"
    );
}

#[test]
fn format_4_with_its_payload_uncompressed_is_still_read() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    let s = state(4);
    let raw = bincode::serde::encode_to_vec(&s, bincode::config::standard()).unwrap();
    let v4 = Header {
        format_version: OLDEST_READ_VERSION,
        ..header(500)
    };
    fs::write(dir.path_of(500), encode_container(&v4, &raw).unwrap()).unwrap();
    let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
    assert_eq!((&loaded.header, &loaded.state), (&v4, &s));
    // Bytes after the state are damage in format 4 as in 5.
    let mut longer = raw.clone();
    longer.push(0);
    let bytes = encode_container(&v4, &longer).unwrap();
    let why = decode_checkpoint::<State>(&bytes, 500, PHYS, JOB)
        .err()
        .unwrap()
        .reason;
    assert!(
        why.contains("1 of its") && why.contains("left over"),
        "{why}"
    );
    // A format-5 file whose payload is not a zstd frame is damage, not a panic.
    let bytes = encode_container(&header(500), &raw).unwrap();
    let why = decode_checkpoint::<State>(&bytes, 500, PHYS, JOB)
        .err()
        .unwrap()
        .reason;
    assert!(why.contains("does not decode"), "{why}");
}

#[test]
fn wrong_state_type_is_corrupt() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    dir.write(&header(1), &"just a string").unwrap();
    let err = dir.load_latest::<State>(PHYS, JOB).unwrap_err();
    assert!(matches!(err, CheckpointError::Corrupt { .. }), "{err}");
    // Leftover bytes after the decoded state are damage too.
    let err = dir.load_latest::<u8>(PHYS, JOB).unwrap_err();
    assert!(err.to_string().contains("left over"), "{err}");
}

#[test]
fn renamed_file_is_corrupt() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    let (p1, p2) = two(&dir);
    fs::rename(&p1, dir.path_of(300)).unwrap();
    let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
    assert_eq!(loaded.path, p2);
    assert_eq!(loaded.warnings.len(), 1);
    assert!(loaded.warnings[0].contains("ckpt-000000000300.bin"));
}

#[test]
fn leftover_temp_file_is_ignored_and_cleaned() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    let (p1, p2) = two(&dir);
    let temp = tmp.path().join(".ckpt-000000000300.4242.tmp");
    fs::write(&temp, b"GJCKPT\0\x01 half a checkpoint").unwrap();
    let other = tmp.path().join("notes.txt");
    fs::write(&other, b"keep me").unwrap();
    assert_eq!(dir.list().unwrap(), vec![p1.clone(), p2.clone()]);
    let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
    assert_eq!(loaded.path, p2);
    assert!(loaded.warnings.is_empty());
    // Retention leaves temp files alone too.
    dir.write(&header(250), &state(3)).unwrap();
    assert!(temp.exists());
    dir.clean_temp().unwrap();
    assert!(!temp.exists());
    assert!(other.exists());
    assert_eq!(dir.list().unwrap(), vec![p2, dir.path_of(250)]);
}

#[test]
fn same_state_gives_identical_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let a = CheckpointDir::new(tmp.path().join("a"));
    let b = CheckpointDir::new(tmp.path().join("b"));
    let pa = a.write(&header(77), &state(4)).unwrap();
    let first = fs::read(&pa).unwrap();
    let pb = b.write(&header(77), &state(4)).unwrap();
    assert_eq!(first, fs::read(&pb).unwrap());
    // Rewriting in place as well.
    a.write(&header(77), &state(4)).unwrap();
    assert_eq!(first, fs::read(&pa).unwrap());
}

#[test]
fn arbitrary_bytes_never_panic() {
    // Deterministic pseudo-random garbage, with and without a valid magic.
    let mut x: u64 = 0x243f_6a88_85a3_08d3;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    for round in 0..2000 {
        let len = (next() % 200) as usize;
        let mut bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
        if round % 2 == 0 && len >= 8 {
            bytes[..8].copy_from_slice(&MAGIC);
        }
        if round % 4 == 0 && len >= 12 {
            bytes[8..12].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
        }
        assert!(decode_checkpoint::<State>(&bytes, 0, PHYS, JOB).is_err());
    }
    // Intact files whose payload claims absurd lengths: refused, not allocated.
    for raw in [
        vec![0xfd, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff],
        vec![0xfd, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80],
    ] {
        let payload = zstd::encode_all(&raw[..], ZSTD_LEVEL).unwrap();
        let bytes = encode_container(&header(0), &payload).unwrap();
        assert!(decode_checkpoint::<String>(&bytes, 0, PHYS, JOB).is_err());
        assert!(decode_checkpoint::<Vec<u64>>(&bytes, 0, PHYS, JOB).is_err());
        assert!(decode_checkpoint::<Vec<Vec<u8>>>(&bytes, 0, PHYS, JOB).is_err());
    }
}

/// The errors keep their causes: the decoder's error under a payload that does not decode,
/// and the encoder's under a state that cannot be encoded, each also in the message.
#[test]
fn errors_keep_their_causes() {
    use std::error::Error as _;
    let tmp = tempfile::tempdir().unwrap();
    let dir = CheckpointDir::new(tmp.path());
    dir.write(&header(1), &"just a string").unwrap();
    let err = dir.load_latest::<State>(PHYS, JOB).unwrap_err();
    let cause = err.source().expect("the decoder's error");
    assert!(err.to_string().contains(&cause.to_string()), "{err}");

    struct Refuses;
    impl Serialize for Refuses {
        fn serialize<S: serde::Serializer>(&self, _: S) -> Result<S::Ok, S::Error> {
            Err(serde::ser::Error::custom("refused by the test"))
        }
    }
    let err = dir.write(&header(2), &Refuses).unwrap_err();
    assert!(
        matches!(&err, CheckpointError::Io { source, .. } if source.kind() == io::ErrorKind::InvalidInput),
        "{err}"
    );
    assert!(
        err.to_string().contains("cannot encode the state: "),
        "{err}"
    );
    let io = err.source().expect("the I/O error");
    let cause = io.source().expect("the encoder's error");
    assert!(cause.to_string().contains("refused by the test"), "{cause}");
}
