//! The host program's error: one clear line for the user.

use std::fmt;

/// An error of a host command, shown to the user as one line.
#[derive(Debug)]
pub struct CliError(pub String);

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CliError {}

/// Builds a [`CliError`] from anything printable.
pub fn cli_err(msg: impl fmt::Display) -> CliError {
    CliError(msg.to_string())
}

/// The result type of host commands.
pub type CliResult<T = ()> = Result<T, CliError>;
