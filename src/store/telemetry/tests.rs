use super::*;
use std::collections::BTreeSet;

/// A device that refuses every write (`ENOSPC`), as a full filesystem
/// does: every failure is an error, never a panic, whether it comes at
/// a message, at `finish` or when the writer is dropped.
#[test]
fn a_full_device_gives_errors_not_panics() {
    let full = Path::new("/dev/full");
    if !full.exists() {
        eprintln!("no /dev/full here: skipped");
        return;
    }
    let energy = |k: u64| EnergyMsg {
        t: k as f64,
        step: k,
        ..Default::default()
    };
    // Enough messages to fill the write buffer and a chunk.
    for (n, finish) in [(0u64, true), (20_000, true), (20_000, false)] {
        let Ok(mut w) = TelemetryWriter::create(full) else {
            continue;
        };
        let mut failed = None;
        for k in 0..n {
            if let Err(e) = w.energy(&energy(k)) {
                failed = Some(e);
                break;
            }
        }
        if let Some(e) = failed {
            assert!(e.to_string().contains("/dev/full"), "{e}");
            // Writing on after a failure is refused too.
            assert!(w.energy(&energy(n)).is_err());
        }
        if finish {
            let e = w.finish().unwrap_err();
            assert!(e.to_string().contains("/dev/full"), "{e}");
        } else {
            drop(w);
        }
    }
}

/// One logging call.
#[derive(Clone)]
enum Call {
    E(EnergyMsg),
    G(GrainsMsg),
    T(TgMsg),
    C(CheckpointMsg),
}

fn calls(n: u64) -> Vec<Call> {
    let mut out = Vec::new();
    for step in 0..n {
        let t = -0.5 + step as f64 * 0.001;
        let x = step as f64;
        out.push(Call::E(EnergyMsg {
            t,
            step,
            kinetic: 1.0 + x,
            rotational: 0.25 * x,
            contacts: 1e-3 * x,
            tethers: 0.5,
            bonds: 0.125,
            body: -2.0 * x,
            exited: 0.0,
            dissipated: 1e-6 * x * x,
            total: 1.0 + 0.251 * x,
        }));
        if step % 2 == 0 {
            out.push(Call::G(GrainsMsg {
                t,
                step,
                grains: 100_000 - step,
                contacts: 3 * step,
                max_overlap: 0.01 + 1e-4 * x,
                exits: step,
            }));
        }
        if step % 3 == 0 {
            out.push(Call::T(TgMsg {
                t,
                step,
                tg: 1.0 / (1.0 + x),
                samples: 10 + step,
            }));
        }
        if step % 5 == 4 {
            out.push(Call::C(CheckpointMsg {
                t,
                step,
                file: format!("checkpoint-{step:06}.bin"),
            }));
        }
    }
    out
}

fn write(path: &Path, calls: &[Call]) {
    let mut w = TelemetryWriter::create(path).unwrap();
    for c in calls {
        match c {
            Call::E(m) => w.energy(m).unwrap(),
            Call::G(m) => w.grains(m).unwrap(),
            Call::T(m) => w.tg_center(m).unwrap(),
            Call::C(m) => w.checkpoint(m).unwrap(),
        }
    }
    w.finish().unwrap();
}

/// What `read_all` should give for `calls` (written in time order).
fn expected(calls: &[Call]) -> Vec<Record> {
    let rec = |topic: &str, t: f64, json: serde_json::Value| Record {
        topic: topic.into(),
        log_time: log_time(t).unwrap(),
        json,
    };
    calls
        .iter()
        .map(|c| match c {
            Call::E(m) => rec(TOPIC_ENERGY, m.t, serde_json::to_value(m).unwrap()),
            Call::G(m) => rec(TOPIC_GRAINS, m.t, serde_json::to_value(m).unwrap()),
            Call::T(m) => rec(TOPIC_TG_CENTER, m.t, serde_json::to_value(m).unwrap()),
            Call::C(m) => rec(TOPIC_CHECKPOINT, m.t, serde_json::to_value(m).unwrap()),
        })
        .collect()
}

#[test]
fn round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seg.mcap");
    let calls = calls(12);
    write(&path, &calls);
    let got = read_all(&path).unwrap();
    assert_eq!(got, expected(&calls));
    // Back to the structs, bit for bit.
    for (c, r) in calls.iter().zip(&got) {
        match c {
            Call::E(m) => assert_eq!(
                &serde_json::from_value::<EnergyMsg>(r.json.clone()).unwrap(),
                m
            ),
            Call::G(m) => assert_eq!(
                &serde_json::from_value::<GrainsMsg>(r.json.clone()).unwrap(),
                m
            ),
            Call::T(m) => {
                assert_eq!(&serde_json::from_value::<TgMsg>(r.json.clone()).unwrap(), m)
            }
            Call::C(m) => assert_eq!(
                &serde_json::from_value::<CheckpointMsg>(r.json.clone()).unwrap(),
                m
            ),
        }
    }
}

#[test]
fn read_all_orders_by_log_time_then_file_order() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seg.mcap");
    let mut w = TelemetryWriter::create(&path).unwrap();
    let g = |t: f64, step: u64| GrainsMsg {
        t,
        step,
        ..Default::default()
    };
    w.grains(&g(1.0, 3)).unwrap();
    w.grains(&g(0.0, 1)).unwrap();
    w.tg_center(&TgMsg {
        t: 0.0,
        step: 2,
        ..Default::default()
    })
    .unwrap();
    w.finish().unwrap();
    let got: Vec<_> = read_all(&path)
        .unwrap()
        .into_iter()
        .map(|r| r.json["step"].as_u64().unwrap())
        .collect();
    assert_eq!(got, [1, 2, 3]);
}

#[test]
fn identical_calls_give_identical_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let calls = calls(40);
    // Every writer's summary HashMap gets a new random seed, so several files exercise
    // the reordering of the summary.
    let files: Vec<Vec<u8>> = (0..8)
        .map(|i| {
            let path = dir.path().join(format!("seg{i}.mcap"));
            write(&path, &calls);
            std::fs::read(&path).unwrap()
        })
        .collect();
    for f in &files[1..] {
        assert!(f == &files[0], "two files of the same calls differ");
    }
    // A dropped (unfinished) writer completes the same file.
    let path = dir.path().join("dropped.mcap");
    {
        let mut w = TelemetryWriter::create(&path).unwrap();
        for c in &calls {
            match c {
                Call::E(m) => w.energy(m).unwrap(),
                Call::G(m) => w.grains(m).unwrap(),
                Call::T(m) => w.tg_center(m).unwrap(),
                Call::C(m) => w.checkpoint(m).unwrap(),
            }
        }
    }
    assert!(std::fs::read(&path).unwrap() == files[0]);
}

#[test]
fn summary_is_complete_and_in_id_order() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seg.mcap");
    write(&path, &calls(10));
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    assert_eq!(summary.schemas.len(), 4);
    assert_eq!(summary.channels.len(), 4);
    assert!(!summary.chunk_indexes.is_empty());
    for (k, spec) in TOPICS.iter().enumerate() {
        let c = &summary.channels[&(k as u16 + 1)];
        assert_eq!(c.topic, spec.topic);
        assert_eq!(c.message_encoding, "json");
        let s = c.schema.as_ref().unwrap();
        assert_eq!((s.id, s.name.as_str()), (k as u16 + 1, spec.schema_name));
        assert_eq!(s.encoding, "jsonschema");
        assert_eq!(&s.data[..], spec.schema.as_bytes());
    }
    // The summary's schema and channel records, in file order, have ids 1, 2, 3, 4.
    let footer = mcap::read::footer(&bytes).unwrap();
    let mut ids = Vec::new();
    for r in mcap::read::LinearReader::sans_magic(&bytes[footer.summary_start as usize..]) {
        match r.unwrap() {
            McapRecord::Schema { header, .. } => ids.push(("schema", header.id)),
            McapRecord::Channel(c) => ids.push(("channel", c.id)),
            McapRecord::Footer(_) => break,
            _ => {}
        }
    }
    let want: Vec<_> = (1..=4)
        .map(|i| ("schema", i))
        .chain((1..=4).map(|i| ("channel", i)))
        .collect();
    assert_eq!(ids, want);
}

#[test]
fn join_equals_single_file() {
    let dir = tempfile::tempdir().unwrap();
    // Enough messages for several chunks, so the joined file chunks them afresh.
    let calls = calls(3000);
    // Segments split right after checkpoint messages, as a job writes them.
    let cuts: Vec<usize> = calls
        .iter()
        .enumerate()
        .filter(|(_, c)| matches!(c, Call::C(_)))
        .map(|(i, _)| i + 1)
        .collect();
    let (a, b) = (cuts[1], cuts[300]);
    let parts = [&calls[..a], &calls[a..b], &calls[b..]];
    let segments: Vec<PathBuf> = parts
        .iter()
        .enumerate()
        .map(|(i, part)| {
            let p = dir.path().join(format!("seg{i}.mcap"));
            write(&p, part);
            p
        })
        .collect();
    let single = dir.path().join("single.mcap");
    write(&single, &calls);
    let joined = dir.path().join("joined.mcap");
    join(&segments, &joined, None).unwrap();
    assert_eq!(read_all(&joined).unwrap(), read_all(&single).unwrap());
    assert_eq!(read_all(&joined).unwrap(), expected(&calls));
    let bytes = std::fs::read(&joined).unwrap();
    assert!(bytes == std::fs::read(&single).unwrap());
    let chunks = mcap::Summary::read(&bytes)
        .unwrap()
        .unwrap()
        .chunk_indexes
        .len();
    assert!(chunks >= 2, "{chunks} chunks");
    // Joining one segment reproduces it; joining in place works.
    let again = dir.path().join("again.mcap");
    join(&segments[1..2], &again, None).unwrap();
    assert!(std::fs::read(&again).unwrap() == std::fs::read(&segments[1]).unwrap());
    join(&segments, &segments[0], None).unwrap();
    assert!(std::fs::read(&segments[0]).unwrap() == std::fs::read(&single).unwrap());
}

#[test]
fn join_rejects_foreign_channels() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("foreign.mcap");
    let mut w = Writer::new(BufWriter::new(File::create(&path).unwrap())).unwrap();
    let c = w
        .add_channel(0, "/other", "json", &BTreeMap::new())
        .unwrap();
    let header = MessageHeader {
        channel_id: c,
        sequence: 0,
        log_time: 1,
        publish_time: 1,
    };
    w.write_to_known_channel(&header, b"{}").unwrap();
    w.finish().unwrap();
    drop(w);
    // read_all takes any JSON channel...
    assert_eq!(read_all(&path).unwrap()[0].topic, "/other");
    // ...join only this module's.
    let err = join(
        std::slice::from_ref(&path),
        &dir.path().join("out.mcap"),
        None,
    )
    .unwrap_err();
    assert!(matches!(err, TelemetryError::Format { .. }), "{err}");
    assert!(err.to_string().contains("foreign.mcap"), "{err}");
}

#[test]
fn damaged_files_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seg.mcap");
    write(&path, &calls(5));
    let mut bytes = std::fs::read(&path).unwrap();
    let missing = dir.path().join("missing.mcap");
    let err = read_all(&missing).unwrap_err();
    assert!(matches!(err, TelemetryError::Io { .. }) && err.to_string().contains("missing.mcap"));
    // Truncated (a segment cut off by a crash).
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() - 20]).unwrap();
    let err = read_all(&cut).unwrap_err();
    assert!(err.to_string().contains("cut.mcap"), "{err}");
    // A flipped bit in the summary (a schema name) fails the summary CRC, and one in the
    // data section (the first chunk) fails the chunk CRC.
    let footer = mcap::read::footer(&bytes).unwrap();
    for at in [footer.summary_start as usize + 20, 200] {
        bytes[at] ^= 1;
        let flipped = dir.path().join("flipped.mcap");
        std::fs::write(&flipped, &bytes).unwrap();
        let err = read_all(&flipped).unwrap_err();
        assert!(matches!(err, TelemetryError::Mcap { .. }), "{err}");
        assert!(err.to_string().contains("flipped.mcap"), "{err}");
        assert!(err.to_string().contains("CRC"), "{err}");
        assert!(std::error::Error::source(&err).is_some(), "{err}");
        bytes[at] ^= 1;
    }
}

#[test]
fn json_numbers_read_back_exactly() {
    // Awkward doubles (17 significant digits, subnormal, huge), as serde_json writes them.
    let mut xs = vec![
        1.7530000000000001,
        0.1 + 0.2,
        -0.0,
        5e-324,
        2.2250738585072014e-308,
        1.7976931348623157e308,
        123456789.12345679,
        -0.4999999999998863,
    ];
    let mut x = 0.123_f64;
    for _ in 0..2000 {
        x = (x * 3.9 * (1.0 - x)).abs();
        xs.push(x * 1e3);
        xs.push(-x / 7.0);
    }
    for x in xs {
        let text = serde_json::to_vec(&serde_json::json!({ "x": x, "v": [x] })).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&text).unwrap();
        assert_eq!(v["x"].as_f64().unwrap().to_bits(), x.to_bits(), "{x}");
        assert_eq!(v["v"][0].as_f64().unwrap().to_bits(), x.to_bits(), "{x}");
    }
}

#[test]
fn start_time_maps_to_a_valid_log_time() {
    assert_eq!(log_time(-0.5), Some(999_500_000_000));
    assert_eq!(log_time(0.0), Some(1_000_000_000_000));
    assert_eq!(log_time(-1000.0), Some(0));
    assert_eq!(log_time(1.25e-9 - 0.5), Some(999_500_000_001));
    assert_eq!(sim_time(999_500_000_000), -0.5);
    for t in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1000.1, 1e11] {
        assert_eq!(log_time(t), None, "{t}");
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seg.mcap");
    let mut w = TelemetryWriter::create(&path).unwrap();
    w.energy(&EnergyMsg {
        t: -0.5,
        ..Default::default()
    })
    .unwrap();
    let err = w
        .tg_center(&TgMsg {
            t: f64::NAN,
            ..Default::default()
        })
        .unwrap_err();
    assert!(
        matches!(
            err,
            TelemetryError::Time {
                topic: "/tg_center",
                ..
            }
        ),
        "{err}"
    );
    w.finish().unwrap();
    let got = read_all(&path).unwrap();
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].log_time, 999_500_000_000);
    assert_eq!(got[0].json["t"], -0.5);
}

#[test]
fn empty_segment_is_valid() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.mcap");
    TelemetryWriter::create(&path).unwrap().finish().unwrap();
    assert!(read_all(&path).unwrap().is_empty());
    let joined = dir.path().join("joined.mcap");
    join(&[], &joined, None).unwrap();
    assert!(std::fs::read(&joined).unwrap() == std::fs::read(&path).unwrap());
}

fn has_ref(v: &serde_json::Value) -> bool {
    match v {
        serde_json::Value::Object(m) => m.contains_key("$ref") || m.values().any(has_ref),
        serde_json::Value::Array(a) => a.iter().any(has_ref),
        _ => false,
    }
}

#[test]
fn schemas_describe_the_messages() {
    let defaults = [
        serde_json::to_value(EnergyMsg::default()).unwrap(),
        serde_json::to_value(GrainsMsg::default()).unwrap(),
        serde_json::to_value(TgMsg::default()).unwrap(),
        serde_json::to_value(CheckpointMsg::default()).unwrap(),
    ];
    let list = schemas();
    assert_eq!(list.len(), defaults.len());
    for ((name, text), instance) in list.iter().zip(&defaults) {
        let schema: serde_json::Value = serde_json::from_str(text).unwrap();
        assert!(!has_ref(&schema), "{name} has a $ref");
        assert_eq!(
            schema["$schema"], "https://json-schema.org/draft/2020-12/schema",
            "{name}"
        );
        assert_eq!(schema["type"], "object", "{name}");
        assert_eq!(
            schema["title"].as_str(),
            name.strip_prefix("granjet."),
            "{name}"
        );
        let props = schema["properties"].as_object().expect("properties");
        let required: BTreeSet<&str> = schema["required"]
            .as_array()
            .expect("required")
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        let fields = instance.as_object().unwrap();
        let keys: BTreeSet<&str> = fields.keys().map(String::as_str).collect();
        assert_eq!(
            props.keys().map(String::as_str).collect::<BTreeSet<_>>(),
            keys,
            "{name}"
        );
        assert_eq!(required, keys, "{name}");
        for (field, value) in fields {
            let p = &props[field];
            assert!(
                p["description"].as_str().is_some_and(|d| !d.is_empty()),
                "{name}.{field}"
            );
            let want = match value {
                serde_json::Value::Number(n) if n.is_u64() => "integer",
                serde_json::Value::Number(_) => "number",
                serde_json::Value::String(_) => "string",
                other => panic!("{name}.{field}: unexpected {other}"),
            };
            assert_eq!(p["type"], want, "{name}.{field}");
        }
    }
}

#[test]
fn writer_is_send() {
    fn send<T: Send>() {}
    send::<TelemetryWriter>();
}

fn provenance() -> Provenance {
    Provenance {
        job_id: "0123abcd".into(),
        engine_version: "v1.2-3-gdeadbee".into(),
        physics_version: "2".into(),
        cargo_lock_sha256: format!("sha256:{}", "ab".repeat(32)),
        job: r#"{"name":null,"phi0":0.5}"#.into(),
    }
}

/// The header record's library field, read with the mcap crate.
fn header_library(bytes: &[u8]) -> String {
    let at = mcap::MAGIC.len();
    assert_eq!(bytes[at], mcap::records::op::HEADER);
    let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
    match mcap::parse_record(op::HEADER, &bytes[at + 9..at + 9 + len]).unwrap() {
        McapRecord::Header(h) => h.library,
        other => panic!("{other:?}"),
    }
}

#[test]
fn join_with_provenance_writes_the_metadata_record() {
    let dir = tempfile::tempdir().unwrap();
    let calls = calls(400);
    let (a, b) = (&calls[..150], &calls[150..]);
    let segments: Vec<PathBuf> = [a, b]
        .iter()
        .enumerate()
        .map(|(i, part)| {
            let p = dir.path().join(format!("seg{i}.mcap"));
            write(&p, part);
            p
        })
        .collect();
    let p = provenance();
    let joined = dir.path().join("joined.mcap");
    join(&segments, &joined, Some(&p)).unwrap();
    // The messages are those of the segments, all CRCs check.
    assert_eq!(read_all(&joined).unwrap(), expected(&calls));
    let bytes = std::fs::read(&joined).unwrap();
    assert_eq!(header_library(&bytes), "granjet v1.2-3-gdeadbee");
    // The summary indexes exactly one Metadata record, `granjet`, with every key.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(summary.metadata_indexes.len(), 1);
    let index = &summary.metadata_indexes[0];
    assert_eq!(index.name, METADATA_NAME);
    let m = mcap::read::metadata(&bytes, index).unwrap();
    assert_eq!(m.name, "granjet");
    assert_eq!(m.metadata, p.to_map());
    assert_eq!(m.metadata["job_id"], "0123abcd");
    assert_eq!(m.metadata["physics_version"], "2");
    assert_eq!(m.metadata["cargo_lock_sha256"], p.cargo_lock_sha256);
    assert_eq!(m.metadata["job"], p.job);
    assert_eq!(m.metadata["engine_version"], p.engine_version);
    // A reader front to back meets it too.
    let linear: Vec<_> = mcap::read::LinearReader::new(&bytes)
        .unwrap()
        .filter_map(|r| match r.unwrap() {
            McapRecord::Metadata(m) => Some(m),
            _ => None,
        })
        .collect();
    assert_eq!(linear, vec![m]);
    // Deterministic: the same join gives the same bytes; the record is what differs from
    // a join without one.
    let again = dir.path().join("again.mcap");
    join(&segments, &again, Some(&p)).unwrap();
    assert!(std::fs::read(&again).unwrap() == bytes);
    let plain = dir.path().join("plain.mcap");
    join(&segments, &plain, None).unwrap();
    assert!(std::fs::read(&plain).unwrap() != bytes);
    assert_eq!(read_all(&plain).unwrap(), read_all(&joined).unwrap());
}
