//! Any bytes as a grain list: the parser returns a list or an error naming
//! the file, never panics or hangs; a list it accepts has its overlaps found.
#![no_main]

use granjet::scene::grainlist::{GrainList, WORST_SHOWN};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    match GrainList::parse(Path::new("fuzz.jsonl"), data) {
        Ok(list) => {
            let o = list.overlaps(0.2, WORST_SHOWN);
            assert!(o.worst.len() <= WORST_SHOWN);
            assert!(o.worst.windows(2).all(|w| w[0].fraction >= w[1].fraction));
        }
        Err(e) => {
            let m = e.to_string();
            assert!(
                m.starts_with("fuzz.jsonl"),
                "error does not name the file: {m}"
            );
        }
    }
});
