//! The frames store's tests, and the fixtures its segments' tests use too.

use std::path::Path;

use hdf5::filters::Filter;
use hdf5::types::{FixedAscii, FixedUnicode, TypeDescriptor, VarLenUnicode};
use hdf5::{File, Location};
use serde_json::json;

use super::encode::CHUNK_SLOTS;
use super::h5md::{H5mdWriter, CHUNK_TABLE_VALUES};
use super::read::read_frames;
use super::sink::{FrameSink, SINK_CAPACITY};
use super::*;

pub(crate) fn meta(precision: Precision) -> FileMeta {
    FileMeta {
        author: "Ada Lovelace".to_owned(),
        creator: "granjet".to_owned(),
        creator_version: "0.1.0".to_owned(),
        parameters: json!({
            "scene": "jet-on-plate",
            "seed": 42,
            "negative": -7,
            "friction": 0.5,
            "restitution": 1.0,
            "cohesive": false,
            "periodic": true,
            "huge": u64::MAX,
            "nothing": null,
            "nozzle": { "width": 8.0, "shape": "slot" },
            "sizes": [1, 2, 3],
            "utf8": "grün",
        }),
        precision,
        deflate_level: 3,
        flush_each_frame: true,
    }
}

pub(crate) fn layouts() -> Vec<GroupLayout> {
    vec![
        GroupLayout {
            name: "jet".to_owned(),
            slots: 3,
            species: vec![0, 1, 0],
            diameter: vec![1.0, 1.2, 0.8],
            mass: vec![0.785, 1.13, 0.5],
            extra: vec!["angular_velocity".to_owned()],
        },
        GroupLayout {
            name: "wall".to_owned(),
            slots: 2,
            species: vec![2, 2],
            diameter: vec![2.0, 2.0],
            mass: vec![10.0, 10.0],
            extra: vec![],
        },
    ]
}

/// Frame `k` (0, 1, 2); in frame 2 the jet's slot 1 is empty.
pub(crate) fn frame(k: usize) -> Frame {
    let kf = k as f64;
    let jet_ids = if k == 2 {
        vec![10, -1, 12]
    } else {
        vec![10, 11, 12]
    };
    let jet = GroupFrame {
        position: (0..3)
            .map(|s| {
                if jet_ids[s] == -1 {
                    [f64::NAN; 2]
                } else {
                    [s as f64 + kf, 10.0 * kf]
                }
            })
            .collect(),
        velocity: (0..3).map(|s| [0.5 * s as f64, -kf]).collect(),
        extra: vec![(0..3).map(|s| 0.1 * (s as f64 + kf)).collect()],
        id: jet_ids,
    };
    let wall = GroupFrame {
        id: vec![0, 1],
        position: vec![[-1.0, 0.0], [1.0, 0.0]],
        velocity: vec![[0.0, 0.0]; 2],
        extra: vec![],
    };
    Frame {
        step: 100 * k as i64,
        time: 0.25 * kf,
        groups: vec![jet, wall],
    }
}

fn write_file(path: &Path, precision: Precision) {
    let mut w = H5mdWriter::create(path, &meta(precision), layouts()).unwrap();
    for k in 0..3 {
        w.write_frame(&frame(k)).unwrap();
    }
    w.finish().unwrap();
}

fn fixed_str(loc: &Location, name: &str) -> String {
    loc.attr(name)
        .unwrap()
        .read_scalar::<FixedAscii<64>>()
        .unwrap()
        .as_str()
        .to_owned()
}

fn varlen_str(loc: &Location, name: &str) -> String {
    loc.attr(name)
        .unwrap()
        .read_scalar::<VarLenUnicode>()
        .unwrap()
        .as_str()
        .to_owned()
}

#[test]
fn file_reads_back_as_h5md() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.h5");
    write_file(&path, Precision::F64);

    let file = File::open(&path).unwrap();

    // /h5md metadata.
    let h5md = file.group("h5md").unwrap();
    let version = h5md.attr("version").unwrap();
    assert_eq!(version.shape(), vec![2]);
    assert_eq!(version.read_raw::<i32>().unwrap(), vec![1, 1]);
    assert!(version.dtype().unwrap().is::<i32>());
    let author = h5md.group("author").unwrap();
    assert_eq!(fixed_str(&author, "name"), "Ada Lovelace");
    assert!(author.attr("name").unwrap().is_scalar());
    let creator = h5md.group("creator").unwrap();
    assert_eq!(fixed_str(&creator, "name"), "granjet");
    assert_eq!(fixed_str(&creator, "version"), "0.1.0");
    assert_eq!(
        creator
            .attr("version")
            .unwrap()
            .dtype()
            .unwrap()
            .to_descriptor()
            .unwrap(),
        TypeDescriptor::FixedAscii(5)
    );

    for (g, layout) in layouts().iter().enumerate() {
        let grp = file.group(&format!("particles/{}", layout.name)).unwrap();
        let n = layout.slots;

        // Box: dimension and boundary, no edges.
        let bx = grp.group("box").unwrap();
        let dim = bx.attr("dimension").unwrap();
        assert!(dim.is_scalar());
        assert_eq!(dim.read_scalar::<i32>().unwrap(), 2);
        let boundary = bx.attr("boundary").unwrap();
        assert_eq!(boundary.shape(), vec![2]);
        assert_eq!(
            boundary.dtype().unwrap().to_descriptor().unwrap(),
            TypeDescriptor::FixedAscii(4)
        );
        let b: Vec<String> = boundary
            .read_raw::<FixedAscii<16>>()
            .unwrap()
            .iter()
            .map(|s| s.as_str().to_owned())
            .collect();
        assert_eq!(b, ["none", "none"]);
        assert!(!bx.link_exists("edges"));

        // Time-independent data.
        let species = grp.dataset("species").unwrap();
        assert_eq!(species.shape(), vec![n]);
        assert_eq!(species.read_raw::<i32>().unwrap(), layout.species);
        assert_eq!(
            grp.dataset("diameter").unwrap().read_raw::<f64>().unwrap(),
            layout.diameter
        );
        assert_eq!(
            grp.dataset("mass").unwrap().read_raw::<f64>().unwrap(),
            layout.mass
        );

        // Time-dependent elements: step, time and value shapes.
        let mut elements = vec![("position", vec![3, n, 2]), ("velocity", vec![3, n, 2])];
        elements.push(("id", vec![3, n]));
        elements.extend(layout.extra.iter().map(|e| (e.as_str(), vec![3, n])));
        for (name, shape) in elements {
            let el = grp.group(name).unwrap();
            let step = el.dataset("step").unwrap();
            assert_eq!(step.read_raw::<i64>().unwrap(), vec![0, 100, 200], "{name}");
            assert!(step.dtype().unwrap().is::<i64>());
            assert!(step.is_resizable() && step.is_chunked());
            let time = el.dataset("time").unwrap();
            assert_eq!(
                time.read_raw::<f64>().unwrap(),
                vec![0.0, 0.25, 0.5],
                "{name}"
            );
            let value = el.dataset("value").unwrap();
            assert_eq!(value.shape(), shape, "{name}");
            assert!(value.is_resizable());
            assert_eq!(
                value.filters(),
                vec![Filter::Shuffle, Filter::Deflate(3)],
                "{name}"
            );
            let mut chunk = vec![1, n];
            if shape.len() == 3 {
                chunk.push(2);
            }
            assert_eq!(value.chunk(), Some(chunk), "{name}");
        }

        // Frame data, including the empty slot of the jet's last frame.
        let id = grp.dataset("id/value").unwrap();
        assert_eq!(id.dcpl().unwrap().fill_value_as::<i64>(), Some(-1));
        let ids = id.read_raw::<i64>().unwrap();
        let pos_ds = grp.dataset("position/value").unwrap();
        assert!(pos_ds.dtype().unwrap().is::<f64>());
        assert!(pos_ds
            .dcpl()
            .unwrap()
            .fill_value_as::<f64>()
            .unwrap()
            .is_nan());
        let pos = pos_ds.read_raw::<f64>().unwrap();
        let vel = grp
            .dataset("velocity/value")
            .unwrap()
            .read_raw::<f64>()
            .unwrap();
        for k in 0..3 {
            let want = &frame(k).groups[g];
            assert_eq!(&ids[k * n..(k + 1) * n], &want.id[..]);
            for s in 0..n {
                for c in 0..2 {
                    let (p, v) = (pos[(k * n + s) * 2 + c], vel[(k * n + s) * 2 + c]);
                    if want.id[s] == -1 {
                        assert!(p.is_nan() && v.is_nan(), "frame {k} slot {s}");
                    } else {
                        assert_eq!(p, want.position[s][c]);
                        assert_eq!(v, want.velocity[s][c]);
                    }
                }
            }
        }
        if layout.name == "jet" {
            assert_eq!(ids[2 * n + 1], -1);
            assert!(pos[(2 * n + 1) * 2].is_nan() && pos[(2 * n + 1) * 2 + 1].is_nan());
            // The velocity given for the empty slot was not NaN: the writer masks it.
            assert!(vel[(2 * n + 1) * 2].is_nan());
            let av = grp.dataset("angular_velocity/value").unwrap();
            assert!(av.dcpl().unwrap().fill_value_as::<f64>().unwrap().is_nan());
            let av = av.read_raw::<f64>().unwrap();
            assert_eq!(av[0..3], [0.0, 0.1, 0.2]);
            assert!(av[2 * n + 1].is_nan());
            assert_eq!(av[2 * n + 2], 0.1 * 4.0);
        }
    }

    // /observables exists and is empty; /parameters holds the JSON's top-level keys.
    assert_eq!(file.group("observables").unwrap().len(), 0);
    let p = file.group("parameters").unwrap();
    let mut names = p.attr_names().unwrap();
    names.sort();
    let mut want: Vec<String> = meta(Precision::F64)
        .parameters
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    want.sort();
    assert_eq!(names, want);
    assert_eq!(varlen_str(&p, "scene"), "jet-on-plate");
    assert_eq!(varlen_str(&p, "utf8"), "grün");
    assert!(p.attr("seed").unwrap().dtype().unwrap().is::<i64>());
    assert_eq!(p.attr("seed").unwrap().read_scalar::<i64>().unwrap(), 42);
    assert_eq!(
        p.attr("negative").unwrap().read_scalar::<i64>().unwrap(),
        -7
    );
    assert!(p.attr("friction").unwrap().dtype().unwrap().is::<f64>());
    assert_eq!(
        p.attr("friction").unwrap().read_scalar::<f64>().unwrap(),
        0.5
    );
    // 1.0 is a float in the JSON, so an f64.
    assert!(p.attr("restitution").unwrap().dtype().unwrap().is::<f64>());
    assert!(p.attr("cohesive").unwrap().dtype().unwrap().is::<u8>());
    assert_eq!(p.attr("cohesive").unwrap().read_scalar::<u8>().unwrap(), 0);
    assert_eq!(p.attr("periodic").unwrap().read_scalar::<u8>().unwrap(), 1);
    assert_eq!(
        p.attr("huge").unwrap().read_scalar::<u64>().unwrap(),
        u64::MAX
    );
    assert_eq!(varlen_str(&p, "nothing"), "null");
    let nozzle: serde_json::Value = serde_json::from_str(&varlen_str(&p, "nozzle")).unwrap();
    assert_eq!(nozzle, json!({ "width": 8.0, "shape": "slot" }));
    assert_eq!(varlen_str(&p, "sizes"), "[1,2,3]");
}

#[test]
fn non_ascii_strings_are_fixed_length_utf8() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("utf8.h5");
    let mut m = meta(Precision::F64);
    m.author = "Zoë Ångström".to_owned();
    H5mdWriter::create(&path, &m, layouts())
        .unwrap()
        .finish()
        .unwrap();
    let file = File::open(&path).unwrap();
    let attr = file.group("h5md/author").unwrap().attr("name").unwrap();
    assert_eq!(
        attr.dtype().unwrap().to_descriptor().unwrap(),
        TypeDescriptor::FixedUnicode("Zoë Ångström".len())
    );
    assert_eq!(
        attr.read_scalar::<FixedUnicode<64>>().unwrap().as_str(),
        "Zoë Ångström"
    );
}

#[test]
fn single_precision_stores_f32() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f32.h5");
    write_file(&path, Precision::F32);
    let file = File::open(&path).unwrap();
    let pos = file.dataset("particles/jet/position/value").unwrap();
    assert!(pos.dtype().unwrap().is::<f32>());
    assert!(pos.dcpl().unwrap().fill_value_as::<f32>().unwrap().is_nan());
    let v = pos.read_raw::<f32>().unwrap();
    assert_eq!(v.len(), 18);
    assert_eq!(v[2 * 6 + 2 * 2], 2.0 + 2.0); // frame 2, slot 2, x
    assert!(v[2 * 6 + 2].is_nan()); // frame 2, slot 1 (empty)
    assert!(file
        .dataset("particles/jet/velocity/value")
        .unwrap()
        .dtype()
        .unwrap()
        .is::<f32>());
    // Extra elements stay f64.
    let av = file
        .dataset("particles/jet/angular_velocity/value")
        .unwrap();
    assert!(av.dtype().unwrap().is::<f64>());
}

#[test]
fn same_calls_give_identical_files() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.h5"), dir.path().join("b.h5"));
    write_file(&a, Precision::F64);
    std::thread::sleep(std::time::Duration::from_millis(1100));
    write_file(&b, Precision::F64);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

/// A table of several chunks and an edge chunk, stored by the writer's own encoder,
/// declares HDF5's shuffle and deflate filters and reads back exactly through them.
#[test]
fn a_table_of_several_chunks_reads_back_through_the_filters() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("long.h5");
    let cols = 7;
    let rows = 2 * (CHUNK_TABLE_VALUES / cols) + 5;
    let table = Table {
        name: "long".to_owned(),
        columns: (0..cols).map(|c| format!("c{c}")).collect(),
        rows: (0..rows)
            .map(|r| {
                (0..cols)
                    .map(|c| (r * cols + c) as f64 * 0.37 - 1e3)
                    .collect()
            })
            .collect(),
    };
    let mut w = H5mdWriter::create(&path, &meta(Precision::F64), layouts()).unwrap();
    w.write_table(&table).unwrap();
    w.finish().unwrap();

    let file = File::open(&path).unwrap();
    let ds = file.dataset("observables/long").unwrap();
    assert_eq!(ds.shape(), vec![rows, cols]);
    assert_eq!(ds.chunk(), Some(vec![CHUNK_TABLE_VALUES / cols, cols]));
    let level = meta(Precision::F64).deflate_level;
    assert_eq!(
        ds.filters(),
        vec![
            hdf5::filters::Filter::Shuffle,
            hdf5::filters::Filter::Deflate(level)
        ]
    );
    let flat: Vec<f64> = table.rows.iter().flatten().copied().collect();
    assert_eq!(ds.read_raw::<f64>().unwrap(), flat);
}

#[test]
fn tables_go_under_observables() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tables.h5");
    let mut w = H5mdWriter::create(&path, &meta(Precision::F64), layouts()).unwrap();
    w.write_frame(&frame(0)).unwrap();
    let exits = Table {
        name: "exits".to_owned(),
        columns: vec!["step".to_owned(), "id".to_owned(), "vx".to_owned()],
        rows: vec![vec![10.0, 3.0, 0.5], vec![20.0, 4.0, -0.25]],
    };
    w.write_table(&exits).unwrap();
    let empty = Table {
        name: "none_yet".to_owned(),
        columns: vec!["x".to_owned()],
        rows: vec![],
    };
    w.write_table(&empty).unwrap();
    // Rejected tables: repeated name, ragged rows, no columns.
    assert!(matches!(
        w.write_table(&exits),
        Err(H5mdError::Input { .. })
    ));
    let ragged = Table {
        name: "ragged".to_owned(),
        rows: vec![vec![1.0]],
        ..exits.clone()
    };
    assert!(matches!(
        w.write_table(&ragged),
        Err(H5mdError::Input { .. })
    ));
    let bare = Table {
        name: "bare".to_owned(),
        columns: vec![],
        rows: vec![],
    };
    assert!(matches!(w.write_table(&bare), Err(H5mdError::Input { .. })));
    w.write_frame(&frame(1)).unwrap();
    w.finish().unwrap();

    let file = File::open(&path).unwrap();
    let ds = file.dataset("observables/exits").unwrap();
    assert_eq!(ds.shape(), vec![2, 3]);
    assert_eq!(
        ds.read_raw::<f64>().unwrap(),
        vec![10.0, 3.0, 0.5, 20.0, 4.0, -0.25]
    );
    let cols: Vec<String> = ds
        .attr("columns")
        .unwrap()
        .read_raw::<FixedAscii<16>>()
        .unwrap()
        .iter()
        .map(|s| s.as_str().to_owned())
        .collect();
    assert_eq!(cols, ["step", "id", "vx"]);
    assert_eq!(
        file.dataset("observables/none_yet").unwrap().shape(),
        vec![0, 1]
    );
    assert!(!file.link_exists("observables/ragged"));
    assert_eq!(
        file.dataset("particles/wall/id/value").unwrap().shape(),
        vec![2, 2]
    );
}

#[test]
fn bad_frames_are_rejected_whole() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.h5");
    let mut w = H5mdWriter::create(&path, &meta(Precision::F64), layouts()).unwrap();
    w.write_frame(&frame(1)).unwrap();

    let mut short = frame(2);
    short.groups[1].position.pop();
    let mut dup = frame(2);
    dup.groups[0].id = vec![5, 5, -1];
    let mut negative = frame(2);
    negative.groups[0].id[0] = -2;
    let mut no_extra = frame(2);
    no_extra.groups[0].extra.clear();
    let mut one_group = frame(2);
    one_group.groups.pop();
    let mut nan_time = frame(2);
    nan_time.time = f64::NAN;
    let same_step = frame(1);
    let mut back_in_time = frame(2);
    back_in_time.time = 0.0;
    for (what, f) in [
        ("short", short),
        ("dup", dup),
        ("negative", negative),
        ("no_extra", no_extra),
        ("one_group", one_group),
        ("nan_time", nan_time),
        ("same_step", same_step),
        ("back_in_time", back_in_time),
    ] {
        match w.write_frame(&f) {
            Err(H5mdError::Input { path: p, message }) => {
                assert_eq!(p, path, "{what}");
                assert!(!message.is_empty());
            }
            other => panic!("{what}: {other:?}"),
        }
    }
    w.write_frame(&frame(2)).unwrap();
    w.finish().unwrap();
    let file = File::open(&path).unwrap();
    let steps = file
        .dataset("particles/jet/position/step")
        .unwrap()
        .read_raw::<i64>()
        .unwrap();
    assert_eq!(steps, vec![100, 200]);
}

#[test]
fn bad_layouts_and_meta_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("never.h5");
    let mut l = layouts();
    l[0].mass.pop();
    assert!(matches!(
        H5mdWriter::create(&path, &meta(Precision::F64), l),
        Err(H5mdError::Input { .. })
    ));
    let mut l = layouts();
    l[1].name = "jet".to_owned();
    assert!(H5mdWriter::create(&path, &meta(Precision::F64), l).is_err());
    let mut l = layouts();
    l[0].extra = vec!["force".to_owned()];
    assert!(H5mdWriter::create(&path, &meta(Precision::F64), l).is_err());
    let mut m = meta(Precision::F64);
    m.deflate_level = 0;
    assert!(H5mdWriter::create(&path, &m, layouts()).is_err());
    let mut m = meta(Precision::F64);
    m.parameters = json!([1, 2]);
    assert!(H5mdWriter::create(&path, &m, layouts()).is_err());
    assert!(
        !path.exists(),
        "input errors come before the file is created"
    );

    let missing = dir.path().join("no/such/dir/x.h5");
    match H5mdWriter::create(&missing, &meta(Precision::F64), layouts()) {
        Err(e @ H5mdError::Hdf5 { .. }) => {
            assert!(e.to_string().contains("no/such/dir/x.h5"), "{e}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn empty_group_and_null_parameters() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.h5");
    let mut m = meta(Precision::F32);
    m.parameters = serde_json::Value::Null;
    let l = vec![GroupLayout {
        name: "ghost".to_owned(),
        slots: 0,
        species: vec![],
        diameter: vec![],
        mass: vec![],
        extra: vec!["spin".to_owned()],
    }];
    let mut w = H5mdWriter::create(&path, &m, l).unwrap();
    let empty = GroupFrame {
        id: vec![],
        position: vec![],
        velocity: vec![],
        extra: vec![vec![]],
    };
    for k in 0..2 {
        w.write_frame(&Frame {
            step: k,
            time: k as f64,
            groups: vec![empty.clone()],
        })
        .unwrap();
    }
    w.finish().unwrap();
    let file = File::open(&path).unwrap();
    assert_eq!(
        file.dataset("particles/ghost/position/value")
            .unwrap()
            .shape(),
        vec![2, 0, 2]
    );
    assert_eq!(
        file.dataset("particles/ghost/spin/step")
            .unwrap()
            .read_raw::<i64>()
            .unwrap(),
        [0, 1]
    );
    assert_eq!(
        file.dataset("particles/ghost/species").unwrap().shape(),
        vec![0]
    );
    assert!(file
        .group("parameters")
        .unwrap()
        .attr_names()
        .unwrap()
        .is_empty());
}

#[test]
fn frames_read_with_another_layout_are_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.h5");
    write_file(&path, Precision::F64);
    let back = read_frames(&path, &layouts()).unwrap();
    assert_eq!(back.len(), 3);
    assert_eq!(back[2].groups[0].id, vec![10, -1, 12]);
    // The error of reading with group `g` given `slots` slots.
    let refused = |g: usize, slots: usize, want: &str| {
        let mut l = layouts();
        l[g].slots = slots;
        let e = read_frames(&path, &l).unwrap_err().to_string();
        assert!(e.contains(want), "{e}");
        assert!(e.contains(&path.display().to_string()), "{e}");
    };
    // More slots than stored: the id dataset is the first too short.
    refused(
        0,
        4,
        "particles/jet/id/value holds 9 values where 3 frames of 4 slots need 12",
    );
    // Fewer slots: the lengths disagree the other way.
    refused(
        1,
        1,
        "particles/wall/id/value holds 6 values where 3 frames of 1 slots need 3",
    );
    // An extra element stored for one group, asked for as another's: missing, an HDF5 error.
    let mut extra = layouts();
    extra[1].extra = vec!["angular_velocity".to_owned()];
    assert!(read_frames(&path, &extra).is_err());
}

/// `layouts()` with a third group wider than one chunk, and frame `k` of it.
pub(crate) fn wide() -> (Vec<GroupLayout>, impl Fn(usize) -> Frame) {
    let n = CHUNK_SLOTS + 5;
    let mut l = layouts();
    l.push(GroupLayout {
        name: "many".to_owned(),
        slots: n,
        species: vec![0; n],
        diameter: vec![1.0; n],
        mass: vec![1.0; n],
        extra: vec![],
    });
    let f = move |k: usize| {
        let mut f = frame(k);
        let kf = k as f64;
        f.groups.push(GroupFrame {
            id: (0..n as i64)
                .map(|i| if i % 7 == k as i64 { -1 } else { i })
                .collect(),
            position: (0..n)
                .map(|i| [(i as f64).sqrt() + kf, -kf / 3.0])
                .collect(),
            velocity: (0..n).map(|i| [1.0 / (i as f64 + 1.0), kf]).collect(),
            extra: vec![],
        });
        f
    };
    (l, f)
}

#[test]
fn sink_writes_on_its_thread() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sink.h5");
    let sink = FrameSink::spawn(path.clone(), meta(Precision::F64), layouts()).unwrap();
    for k in 0..3 {
        sink.send(frame(k)).unwrap();
    }
    sink.send_table(Table {
        name: "exits".to_owned(),
        columns: vec!["t".to_owned()],
        rows: vec![vec![1.5]],
    })
    .unwrap();
    sink.finish().unwrap();

    // Same content as the direct writer (plus the table).
    let file = File::open(&path).unwrap();
    let ids = file
        .dataset("particles/jet/id/value")
        .unwrap()
        .read_raw::<i64>()
        .unwrap();
    assert_eq!(ids, vec![10, 11, 12, 10, 11, 12, 10, -1, 12]);
    assert_eq!(
        file.dataset("observables/exits")
            .unwrap()
            .read_raw::<f64>()
            .unwrap(),
        [1.5]
    );
}

#[test]
fn sink_reports_creation_errors_from_spawn() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("missing/sink.h5");
    match FrameSink::spawn(path.clone(), meta(Precision::F64), layouts()) {
        Err(H5mdError::Hdf5 { path: p, .. }) => assert_eq!(p, path),
        other => panic!("{other:?}"),
    }
}

#[test]
fn sink_reports_a_failed_thread() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fail.h5");
    let sink = FrameSink::spawn(path.clone(), meta(Precision::F64), layouts()).unwrap();
    sink.send(frame(0)).unwrap();
    let mut bad = frame(1);
    bad.groups.pop();
    sink.send(bad).unwrap();
    // The thread stops at the bad frame: a later send sees its error (at the latest once
    // the channel has no room left, which the thread no longer drains).
    let mut seen = None;
    for k in 2..(4 + SINK_CAPACITY as i64) {
        let f = Frame {
            step: 100 * k,
            ..frame(2)
        };
        if let Err(e) = sink.send(f) {
            seen = Some(e);
            break;
        }
    }
    assert!(matches!(seen, Some(H5mdError::Input { .. })), "{seen:?}");
    match sink.finish() {
        Err(H5mdError::Input { path: p, message }) => {
            assert_eq!(p, path);
            assert!(message.contains("groups"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    // The frame before the failure is in the file, which is closed and readable.
    let file = File::open(&path).unwrap();
    assert_eq!(
        file.dataset("particles/jet/id/value").unwrap().shape(),
        vec![1, 3]
    );
}
