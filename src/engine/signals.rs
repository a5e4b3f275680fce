//! SIGINT, SIGTERM and SIGUSR1 (Slurm's warning before a time limit) ask
//! every running job to write a checkpoint and stop; a second SIGINT exits
//! at once (the previous checkpoint stays valid).

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

static STOP: OnceLock<Arc<AtomicBool>> = OnceLock::new();
static USR1: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// True once SIGUSR1 arrived: Slurm's warning that the time limit is near
/// (`--signal=B:USR1@…`), as opposed to TERM (preemption, cancel, requeue).
pub fn time_limit_warned() -> bool {
    USR1.get()
        .is_some_and(|f| f.load(std::sync::atomic::Ordering::SeqCst))
}

/// Install the handlers (once per process) and return the stop flag.
pub fn install() -> &'static AtomicBool {
    STOP.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        use signal_hook::consts::{SIGINT, SIGTERM, SIGUSR1};
        // Registered first, so it sees the flag before this signal sets it:
        // a SIGINT while already stopping exits at once with status 130.
        let _ = signal_hook::flag::register_conditional_shutdown(SIGINT, 130, flag.clone());
        for s in [SIGINT, SIGTERM, SIGUSR1] {
            let _ = signal_hook::flag::register(s, flag.clone());
        }
        let usr1 = USR1.get_or_init(|| Arc::new(AtomicBool::new(false)));
        let _ = signal_hook::flag::register(SIGUSR1, usr1.clone());
        flag
    })
}
