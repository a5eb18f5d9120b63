//! The `bumpstop` binary: parse flags, run, map errors to exit codes (1: the request failed,
//! 2: bad flags, from clap).

use clap::Parser;

fn main() {
    let cli = bumpstop::cli::Cli::parse();
    if cli.command.gl() == Some(bumpstop::cli::GlArg::Osmesa) {
        // SAFETY: no other thread exists yet. MuJoCo reads this when it loads GL functions.
        unsafe { std::env::set_var("MUJOCO_GL", "osmesa") };
    }
    bumpstop_transport::bus::init_logging();
    let stdout = std::io::stdout();
    let outcome = bumpstop::commands::run(&cli.command, &mut stdout.lock());
    let code = match outcome {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("bumpstop: error: {e:#}");
            1
        }
    };
    exit_without_static_destructors(code);
}

/// Ends the process once the command is done — every file written and closed, every session
/// closed — without the exit handlers that drop statics. Zenoh's runtime threads outlive
/// `main`, and its shared-memory statics are dropped by those handlers: a thread that touches
/// one after it was dropped panics (`net-0` or `rx-1`: `AccessError { phase: … FINALIZED … }`
/// in `static_init`; 2 of 40 `sim` runs with images sent to a recorder, and at `record`'s exit).
/// Of what those handlers would still do, what outlives the process is its shared-memory
/// segments, which they would unlink: Zenoh treats them as a crashed process's, and the next
/// Zenoh process on the machine removes them (`zenoh::shm::cleanup_orphaned_shm_segments`).
fn exit_without_static_destructors(code: i32) -> ! {
    use std::io::Write;
    let _ = std::io::stdout().flush();
    let _ = std::io::stderr().flush();
    // SAFETY: _exit ends the process at once; nothing runs after it.
    unsafe { libc::_exit(code) }
}
