//! Records the engine version (git describe), the rustc version and the
//! Cargo.lock digest (SHA-256, as `sha256sum Cargo.lock` prints it), which
//! every output file carries in `/parameters`.

use std::process::Command;

fn run(cmd: &str, args: &[&str]) -> Option<String> {
    let out = Command::new(cmd).args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// SHA-256 of `bytes` in hex, what `sha256sum` prints.
fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn main() {
    let describe = run("git", &["describe", "--always", "--dirty", "--tags"])
        .unwrap_or_else(|| format!("v{}", std::env::var("CARGO_PKG_VERSION").unwrap()));
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let rustc_version = run(&rustc, &["-V"]).unwrap_or_else(|| "unknown".into());
    let lock = std::fs::read("Cargo.lock").map(|b| format!("sha256:{}", sha256_hex(&b)));
    println!("cargo:rustc-env=GRANJET_GIT_DESCRIBE={describe}");
    println!("cargo:rustc-env=GRANJET_RUSTC_VERSION={rustc_version}");
    println!(
        "cargo:rustc-env=GRANJET_CARGO_LOCK_HASH={}",
        lock.unwrap_or_else(|_| "none".into())
    );
    println!("cargo:rerun-if-changed=Cargo.lock");
    // An edit of the sources makes the tree dirty, which `git describe` must see: a build
    // after it would otherwise carry the clean commit's name.
    for dir in ["src", "benches", "Cargo.toml", "build.rs"] {
        println!("cargo:rerun-if-changed={dir}");
    }
    // The git directory as git names it (in a worktree `.git` is a file);
    // a path that does not exist would rerun this script on every build.
    if let Some(git_dir) = run("git", &["rev-parse", "--git-dir"]) {
        for f in ["HEAD", "index"] {
            let p = std::path::Path::new(&git_dir).join(f);
            if p.exists() {
                println!("cargo:rerun-if-changed={}", p.display());
            }
        }
    }
}
