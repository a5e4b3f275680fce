//! Any bytes as a job file: a validated job or an error naming the file;
//! never a panic or a hang.
#![no_main]

use granjet::scene::job::JobSpec;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    match JobSpec::parse(Path::new("fuzz-job.toml"), data) {
        Ok(spec) => {
            let _ = spec.material();
        }
        Err(e) => {
            let m = e.to_string();
            assert!(
                m.starts_with("fuzz-job.toml"),
                "error does not name the file: {m}"
            );
        }
    }
});
