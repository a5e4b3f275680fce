//! The `granjet` command: argument parsing and dispatch only.

use clap::Parser;

mod cli;

fn main() -> std::process::ExitCode {
    // Rust ignores SIGPIPE, so `granjet plan … | head` would panic on the
    // closed pipe; take the default action instead (end quietly), as
    // command-line tools do.
    // SAFETY: called first thing, before any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let args = cli::Cli::parse();
    match cli::dispatch(args) {
        Ok(exit) => exit.into(),
        Err(e) => {
            eprintln!("error: {e}");
            cli::Exit::of(&e).into()
        }
    }
}
