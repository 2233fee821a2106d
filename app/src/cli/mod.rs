//! The headless subcommands of `dorsal`.
//!
//! They print their results with [`outln!`] and [`out!`], never `println!`: `println!` panics when
//! stdout is closed, as it is when the reader of a pipe stops early (`dorsal fit --json | head`).

use std::sync::atomic::{AtomicU8, Ordering};

/// `println!` for a subcommand's results on stdout, without its panic: see [`write_stdout`].
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` for a subcommand's results on stdout, without its panic: see [`write_stdout`].
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(format_args!($($arg)*))
    };
}

/// Stdout still takes output.
const STDOUT_OPEN: u8 = 0;
/// The reader closed the pipe: further output is dropped quietly.
const STDOUT_CLOSED: u8 = 1;
/// Writing failed otherwise (reported once on stderr): further output is dropped and the command
/// exits with a failure status ([`stdout_failed`]).
const STDOUT_FAILED: u8 = 2;

static STDOUT_STATE: AtomicU8 = AtomicU8::new(STDOUT_OPEN);

/// Writes a subcommand's output to stdout. When the reader has closed the pipe, or writing fails
/// otherwise, the output is dropped and the command carries on: a recording in progress still
/// finishes its file, so nothing recorded is lost to a closed pipe. Any other failure is reported
/// on stderr, once.
pub(crate) fn write_stdout(args: std::fmt::Arguments<'_>) {
    use std::io::Write;
    if STDOUT_STATE.load(Ordering::Relaxed) != STDOUT_OPEN {
        return;
    }
    let mut stdout = std::io::stdout().lock();
    if let Err(e) = stdout.write_fmt(args).and_then(|()| stdout.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            STDOUT_STATE.store(STDOUT_CLOSED, Ordering::Relaxed);
        } else {
            STDOUT_STATE.store(STDOUT_FAILED, Ordering::Relaxed);
            eprintln!("dorsal: cannot write to stdout ({e}); the rest of the output is dropped");
        }
    }
}

/// True when writing to stdout failed other than by a closed pipe.
pub fn stdout_failed() -> bool {
    STDOUT_STATE.load(Ordering::Relaxed) == STDOUT_FAILED
}

pub mod analyze;
pub mod args;
pub mod bench;
pub mod eval;
pub mod experiment;
pub mod fit;
pub mod hand_sim;
pub mod record;
pub mod render;
pub mod replay;
pub mod report;
pub mod scene;
pub mod sim_view;
pub mod summary;
pub mod sweep;
pub mod trial;
pub mod udp_hand;
pub mod view;

