//! The committed JSON Schemas are the ones the types generate.
//! Run with `GRANJET_BLESS=1` to rewrite them after changing a type.

#[test]
fn committed_schemas_are_current() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("schemas");
    for (name, text) in granjet::schema::generated() {
        let path = dir.join(name);
        if std::env::var_os("GRANJET_BLESS").is_some() {
            std::fs::write(&path, &text).unwrap();
        }
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            committed == text,
            "schemas/{name} is stale: rerun the tests with GRANJET_BLESS=1 and commit it"
        );
    }
}

/// Every shipped campaign and job file names its schema on its first line, as
/// Taplo and the VS Code TOML extension read it (`#:schema PATH`, relative to
/// the file), so editors check its fields and ranges.
#[test]
fn shipped_files_name_their_schema() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let kinds = [
        ("campaigns", "campaign.schema.json"),
        ("campaigns/jobs", "job.schema.json"),
    ];
    for (dir, schema) in kinds {
        let mut seen = 0;
        for e in std::fs::read_dir(root.join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_none_or(|x| x != "toml") {
                continue;
            }
            let text = std::fs::read_to_string(&p).unwrap();
            let first = text.lines().next().unwrap_or_default();
            let named = first
                .strip_prefix("#:schema ")
                .unwrap_or_else(|| panic!("{}: the first line is not `#:schema …`", p.display()));
            let target = p.parent().unwrap().join(named.trim());
            assert!(
                target.ends_with(format!("schemas/{schema}")) && target.is_file(),
                "{}: `{first}` does not name schemas/{schema}",
                p.display()
            );
            seen += 1;
        }
        assert!(seen > 0, "no TOML files in {dir}");
    }
}
