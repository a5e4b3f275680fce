//! Any bytes as a campaign file: parsed and expanded into jobs, or refused
//! with an error naming the file; never a panic or a hang.
#![no_main]

use granjet::campaign::Campaign;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    match Campaign::parse(Path::new("fuzz.toml"), data) {
        Ok(c) => assert!(!c.jobs.is_empty() && c.jobs.len() <= granjet::campaign::file::MAX_JOBS),
        Err(e) => {
            let m = e.to_string();
            assert!(
                m.starts_with("fuzz.toml"),
                "error does not name the file: {m}"
            );
        }
    }
});
