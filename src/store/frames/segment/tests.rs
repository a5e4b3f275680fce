//! The frame segments' tests.

use super::*;
use crate::store::frames::h5md::H5mdWriter;
use crate::store::frames::read::read_frames;
use crate::store::frames::tests::{frame, layouts, meta, wide};
use crate::store::frames::Precision;

/// A segment of frames `ks` of `f`, at `dir/name`.
fn write_segment(
    dir: &Path,
    name: &str,
    m: &FileMeta,
    l: &[GroupLayout],
    f: &impl Fn(usize) -> Frame,
    ks: std::ops::Range<usize>,
) -> PathBuf {
    let p = dir.join(name);
    let mut w = SegmentWriter::create(&p, m, l).unwrap();
    for k in ks {
        w.write_frame(&f(k)).unwrap();
    }
    w.finish().unwrap();
    p
}

#[test]
fn joined_segments_give_the_file_written_directly_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let (l, f) = wide();
    for precision in [Precision::F32, Precision::F64] {
        let m = meta(precision);
        // Frames 0..5 written directly, without segments.
        let direct = dir.path().join("direct.h5");
        let mut w = H5mdWriter::create(&direct, &m, l.clone()).unwrap();
        for k in 0..5 {
            w.write_frame(&f(k)).unwrap();
        }
        w.finish().unwrap();
        let want = std::fs::read(&direct).unwrap();
        // The same frames split into segments in three ways (one of them empty), then
        // joined, the last frame written after the join.
        let d = dir.path();
        let splits = [
            vec![write_segment(d, "all.chunks", &m, &l, &f, 0..4)],
            vec![
                write_segment(d, "a.chunks", &m, &l, &f, 0..1),
                write_segment(d, "none.chunks", &m, &l, &f, 1..1),
                write_segment(d, "b.chunks", &m, &l, &f, 1..4),
            ],
            vec![
                write_segment(d, "c.chunks", &m, &l, &f, 0..2),
                write_segment(d, "e.chunks", &m, &l, &f, 2..4),
            ],
        ];
        for parts in &splits {
            let joined = dir.path().join("joined.h5");
            let mut w = H5mdWriter::create(&joined, &m, l.clone()).unwrap();
            for p in parts {
                w.append_segment(p).unwrap();
            }
            w.write_frame(&f(4)).unwrap();
            w.finish().unwrap();
            assert!(
                std::fs::read(&joined).unwrap() == want,
                "{precision:?}: joining {parts:?} gives other bytes"
            );
        }
        // And the frames read back are the ones given, through HDF5's own filters.
        let back = read_frames(&direct, &l).unwrap();
        assert_eq!(back.len(), 5);
        let got = &back[3].groups[2];
        let given = f(3);
        let given = &given.groups[2];
        assert_eq!(got.id, given.id);
        for (s, (&id, v)) in given.id.iter().zip(&given.position).enumerate() {
            let stored = got.position[s];
            if id == -1 {
                assert!(stored[0].is_nan() && stored[1].is_nan());
            } else if precision == Precision::F64 {
                assert_eq!(stored, *v);
            } else {
                assert_eq!(stored, [v[0] as f32 as f64, v[1] as f32 as f64]);
            }
        }
        let steps = read_steps(&splits[1][2], &m, &l).unwrap();
        assert_eq!(steps, [100, 200, 300]);
    }
}

#[test]
fn frames_that_do_not_follow_are_refused_and_leave_the_file_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let (m, l) = (meta(Precision::F64), layouts());
    let a = write_segment(dir.path(), "a.chunks", &m, &l, &frame, 0..2);
    let p = dir.path().join("joined.h5");
    let mut w = H5mdWriter::create(&p, &m, l.clone()).unwrap();
    w.append_segment(&a).unwrap();
    match w.append_segment(&a) {
        Err(H5mdError::Input { path, message }) => {
            assert_eq!(path, a);
            assert!(message.contains("does not increase"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    // Nothing of the refused segment went in: the next frame follows the first two.
    w.write_frame(&frame(2)).unwrap();
    w.finish().unwrap();
    let steps: Vec<i64> = read_frames(&p, &l)
        .unwrap()
        .iter()
        .map(|f| f.step)
        .collect();
    assert_eq!(steps, [0, 100, 200]);
    // A bad frame is refused by the segment writer as by the file writer.
    let mut s = SegmentWriter::create(&dir.path().join("b.chunks"), &m, &l).unwrap();
    let mut bad = frame(0);
    bad.groups[0].id[1] = 10;
    match s.write_frame(&bad) {
        Err(H5mdError::Input { message, .. }) => {
            assert!(message.contains("more than one slot"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    let t = Table {
        name: "exits".into(),
        columns: vec!["t".into()],
        rows: vec![],
    };
    assert!(matches!(s.write_table(&t), Err(H5mdError::Input { .. })));
}

#[test]
fn every_torn_or_altered_segment_is_refused_naming_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let (m, l) = (meta(Precision::F32), layouts());
    let seg = write_segment(dir.path(), "s.chunks", &m, &l, &frame, 0..3);
    let bytes = std::fs::read(&seg).unwrap();
    let enc = FrameEncoder::new(&m, &l).unwrap_or_else(|_| panic!("valid layouts"));
    let (key, chunks) = (enc.storage_key(), enc.chunks_per_frame());
    assert_eq!(parse(&bytes, &key, chunks).unwrap().len(), 3);
    // Cut at every length: torn, or (at a record boundary) without its end record.
    for n in 0..bytes.len() {
        let e = parse(&bytes[..n], &key, chunks).unwrap_err();
        assert!(
            e.contains("torn") || e.contains("does not start"),
            "cut at {n}: {e}"
        );
    }
    // Every single bit flipped, anywhere.
    for i in 0..bytes.len() {
        for bit in 0..8 {
            let mut b = bytes.clone();
            b[i] ^= 1 << bit;
            assert!(
                parse(&b, &key, chunks).is_err(),
                "byte {i} bit {bit} flipped is not found"
            );
        }
    }
    // Anything after the end record.
    let mut longer = bytes.clone();
    longer.push(0);
    let e = parse(&longer, &key, chunks).unwrap_err();
    assert!(e.contains("follow its end record"), "{e}");
    // Another storage: the other precision, or another layout.
    let e = read_steps(&seg, &meta(Precision::F64), &l).unwrap_err();
    assert!(e.to_string().contains("another storage"), "{e}");
    let (wl, _) = wide();
    assert!(read_steps(&seg, &m, &wl).is_err());
    // A missing file is an I/O error naming it.
    match read_steps(&dir.path().join("gone.chunks"), &m, &l) {
        Err(H5mdError::Io { path, .. }) => assert!(path.ends_with("gone.chunks")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_segment_sink_writes_on_its_thread_and_reports_creation_errors() {
    let dir = tempfile::tempdir().unwrap();
    let (m, l) = (meta(Precision::F64), layouts());
    let p = dir.path().join("s.chunks");
    let s = sink(p.clone(), m.clone(), l.clone()).unwrap();
    for k in 0..3 {
        s.send(frame(k)).unwrap();
    }
    s.finish().unwrap();
    assert_eq!(read_steps(&p, &m, &l).unwrap(), [0, 100, 200]);
    let missing = dir.path().join("missing/s.chunks");
    match sink(missing.clone(), m, l) {
        Err(H5mdError::Io { path, source }) => {
            assert_eq!(path, missing);
            assert_eq!(source.kind(), std::io::ErrorKind::NotFound);
        }
        other => panic!("{other:?}"),
    }
}
