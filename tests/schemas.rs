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
