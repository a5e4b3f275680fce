//! JSON Schemas of the input files, generated from the Rust types so they
//! cannot drift from the parser (a test compares them with `schemas/`).

/// `(file name under schemas/, JSON text)` of every generated schema.
pub fn generated() -> Vec<(&'static str, String)> {
    let pretty =
        |s: schemars::Schema| serde_json::to_string_pretty(&s).expect("schema serialises") + "\n";
    vec![
        (
            "job.schema.json",
            pretty(schemars::schema_for!(crate::scene::job::JobSpec)),
        ),
        (
            "grainlist-line.schema.json",
            pretty(schemars::schema_for!(crate::scene::grainlist::Line)),
        ),
        (
            "campaign.schema.json",
            pretty(schemars::schema_for!(crate::campaign::file::CampaignFile)),
        ),
    ]
}
