//! Printing for the subcommands that must not panic when stdout is a
//! closed pipe (`mission info plan | head -3`): write errors are ignored.

use std::io::Write;

/// Print a line to stdout, ignoring a closed pipe.
pub fn line(args: std::fmt::Arguments) {
    let _ = writeln!(std::io::stdout().lock(), "{args}");
}

/// `println!` that ignores write errors.
#[macro_export]
macro_rules! say {
    ($($t:tt)*) => { $crate::cli::out::line(format_args!($($t)*)) };
}
