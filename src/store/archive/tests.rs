use super::*;

fn table(name: &str, cols: usize, rows: usize) -> Table {
    Table {
        name: name.into(),
        columns: (0..cols).map(|c| format!("c{c}")).collect(),
        rows: (0..rows)
            .map(|r| (0..cols).map(|c| (r * cols + c) as f64 * 0.5).collect())
            .collect(),
    }
}

fn entry(id: &str) -> Entry {
    Entry {
        job_id: id.into(),
        job: "[jet]\ngrains = 10\n".into(),
        done: DoneFacts {
            steps: 100,
            frames: 3,
            exits: 2,
            grains_left: 8,
            max_overlap: 0.01,
        },
        tables: TABLES
            .iter()
            .map(|(n, _)| ArchivedTable::of(&table(n, 3, 4)))
            .collect(),
        snapshot: Snapshot {
            t: 2.5,
            groups: vec![ArchivedGroup {
                name: "jet".into(),
                id: vec![3, 1],
                x: Column::of(vec![0.5, f64::NAN]),
                y: Column::of(vec![-1.0, 2.0]),
                diameter: Column::of(vec![1.0, 1.4]),
                species: vec![0, 1],
            }],
            contacts: ArchivedTable::of(&table(SNAPSHOT_CONTACTS, 4, 0)),
        },
    }
}

#[test]
fn a_table_comes_back_row_by_row() {
    let mut t = table("meshes", 3, 5);
    t.rows[2][1] = 0.1;
    assert_eq!(ArchivedTable::of(&t).table(), t);
    let s = ArchivedTable::select(&t, Some(&["c2", "c0", "none"])).table();
    assert_eq!(s.columns, ["c0", "c2"]);
    assert_eq!(s.rows[4], [t.rows[4][0], t.rows[4][2]]);
}

#[test]
fn an_entry_round_trips_and_its_bytes_are_fixed() {
    let e = entry("ab12");
    let b = e.encode();
    assert_eq!(b, e.encode());
    assert_eq!(&b[..8], &MAGIC);
    let d = Entry::decode(&b).unwrap();
    assert_eq!(d.tables, e.tables);
    assert_eq!(d.job, e.job);
    assert!(d.snapshot.groups[0].x.get(1).is_nan());
    // 1.4 is no f32: kept as f64, exactly.
    assert_eq!(d.snapshot.groups[0].diameter, Column::F64(vec![1.0, 1.4]));
    assert_eq!(d.snapshot.groups[0].y, Column::F32(vec![-1.0, 2.0]));
    assert_eq!(d.snapshot.groups[0].particles()[0].pos, [0.5, -1.0]);
}

#[test]
fn every_flipped_byte_is_caught() {
    let b = entry("ab12").encode();
    for k in 0..b.len() {
        let mut c = b.clone();
        c[k] ^= 0x10;
        assert!(Entry::decode(&c).is_err(), "byte {k}");
    }
    assert!(Entry::decode(&b[..b.len() - 1]).is_err());
}

#[test]
fn the_archive_finds_valid_entries_and_names_damaged_ones() {
    let dir = tempfile::tempdir().unwrap();
    let a = Archive::new(dir.path());
    assert_eq!(a.lookup("ab12"), Lookup::Absent);
    let p = a.write(&entry("ab12")).unwrap();
    assert_eq!(p, dir.path().join("ab").join("ab12.gja"));
    assert!(matches!(a.lookup("ab12"), Lookup::Valid(e) if e.job_id == "ab12"));
    // An entry under another id's name.
    std::fs::create_dir_all(dir.path().join("cd")).unwrap();
    std::fs::copy(&p, a.path("cd34")).unwrap();
    assert!(matches!(a.lookup("cd34"), Lookup::Damaged { why, .. } if why.contains("ab12")));
    let mut b = std::fs::read(&p).unwrap();
    b[30] ^= 1;
    std::fs::write(&p, b).unwrap();
    assert!(
        matches!(a.lookup("ab12"), Lookup::Damaged { path, why } if path == p && why.contains("checksum"))
    );
    assert!(a.write(&entry("../x")).is_err());
}
