//! Standard output for the commands: text that a closed pipe (`ptvc … | head`) ends quietly.

use crate::{Error, Result};

/// Writes to standard output; a closed pipe (`ptvc … | head`) ends the command quietly
/// instead of panicking, as [`Error::BrokenPipe`].
pub(crate) fn emit(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes()).and_then(|()| out.flush()).map_err(|e| match e.kind() {
        std::io::ErrorKind::BrokenPipe => Error::BrokenPipe,
        _ => Error::Io(format!("standard output: {e}")),
    })
}

/// `print!` through [`emit`], returning its error with `?`.
macro_rules! out {
    ($($arg:tt)*) => { $crate::output::emit(&format!($($arg)*))? };
}
/// `println!` through [`emit`], returning its error with `?`.
macro_rules! outln {
    () => { $crate::output::emit("\n")? };
    ($($arg:tt)*) => { $crate::output::emit(&(format!($($arg)*) + "\n"))? };
}
pub(crate) use {out, outln};
