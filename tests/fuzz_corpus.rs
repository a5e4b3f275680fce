//! Every input of the committed fuzz corpora (`fuzz/corpus/<target>/`) goes
//! through the parser its fuzzer drives: each gives a value or an error that
//! names the file, and none panics.

use std::path::{Path, PathBuf};

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target);
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

/// Run `parse` on every input of `target`'s corpus; return how many were
/// accepted and how many refused.
fn replay<T>(
    target: &str,
    name: &str,
    parse: impl Fn(&Path, &[u8]) -> granjet::error::Result<T>,
) -> (usize, usize) {
    let files = corpus(target);
    assert!(
        files.len() >= 20,
        "{target}: corpus has {} inputs",
        files.len()
    );
    let (mut ok, mut err) = (0, 0);
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            parse(Path::new(name), &bytes).map(|_| ())
        }));
        match r {
            Err(_) => panic!("{target}: {} panics", f.display()),
            Ok(Ok(())) => ok += 1,
            Ok(Err(e)) => {
                let m = e.to_string();
                assert!(
                    m.starts_with(name),
                    "{target}: {}: the error does not name the file: {m}",
                    f.display()
                );
                err += 1;
            }
        }
    }
    (ok, err)
}

#[test]
fn grain_list_corpus() {
    use granjet::scene::grainlist::{GrainList, WORST_SHOWN};
    let (ok, err) = replay("grainlist", "fuzz.jsonl", |p, b| {
        GrainList::parse(p, b).map(|l| l.overlaps(0.2, WORST_SHOWN))
    });
    // The corpus holds both kinds, or the replay tests little.
    assert!(ok > 0 && err > 0, "{ok} accepted, {err} refused");
}

#[test]
fn campaign_corpus() {
    let (ok, err) = replay("campaign", "fuzz.toml", granjet::campaign::Campaign::parse);
    assert!(ok > 0 && err > 0, "{ok} accepted, {err} refused");
}

#[test]
fn job_corpus() {
    let (ok, err) = replay("job", "fuzz-job.toml", granjet::scene::job::JobSpec::parse);
    assert!(ok > 0 && err > 0, "{ok} accepted, {err} refused");
}
