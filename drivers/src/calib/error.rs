//! The error of the calibration file reader and writer: one line naming the file and the view.

use std::fmt;
use std::path::Path;
use vesselnav_core::geometry::GeometryError;

#[cfg(doc)]
use super::TEXT_LABEL;

/// Why a calibration file was rejected: one line naming the file and, where it applies, the view.
#[non_exhaustive]
#[derive(Debug, Clone, PartialEq)]
pub enum CalibError {
    /// The file could not be read or written.
    Io {
        /// File path.
        file: String,
        /// The operating system's message.
        message: String,
    },
    /// Not valid JSON.
    Syntax {
        /// File path or [`TEXT_LABEL`].
        file: String,
        /// The parser's message, with line and column.
        message: String,
    },
    /// A required field is absent.
    MissingField {
        /// File path or [`TEXT_LABEL`].
        file: String,
        /// The view (`"A"`, or `"views[1]"` when it has no name), `None` at the top level.
        view: Option<String>,
        /// The field's name.
        field: String,
    },
    /// A field has the wrong type or shape.
    WrongShape {
        /// File path or [`TEXT_LABEL`].
        file: String,
        /// The view, `None` at the top level.
        view: Option<String>,
        /// The field (with an index where it helps, e.g. `K[2]`).
        field: String,
        /// What the contract asks for.
        expected: &'static str,
        /// What the file holds, briefly.
        found: String,
    },
    /// A NaN, infinite or out-of-range number.
    NonFinite {
        /// File path or [`TEXT_LABEL`].
        file: String,
        /// The view, `None` at the top level or when only the text position is known.
        view: Option<String>,
        /// The entry (e.g. `K[0][2]`), or the position in the text.
        field: String,
    },
    /// Both `P` and some of `K`, `R`, `t` are given for one view.
    Conflicting {
        /// File path or [`TEXT_LABEL`].
        file: String,
        /// The view.
        view: String,
    },
    /// Not exactly the two views A and B, in that order.
    Views {
        /// File path or [`TEXT_LABEL`].
        file: String,
        /// What is wrong.
        problem: String,
    },
    /// The intrinsic matrix `K` (given, or decomposed from `P`) is singular.
    SingularK {
        /// File path or [`TEXT_LABEL`].
        file: String,
        /// The view.
        view: String,
    },
    /// A view's matrices are finite but do not form a camera (malformed `K`, `R` not a rotation,
    /// singular `P`).
    BadCamera {
        /// File path or [`TEXT_LABEL`].
        file: String,
        /// The view.
        view: String,
        /// The matrix at fault: `"K"`, `"R"` or `"P"`.
        field: &'static str,
        /// The geometry check that failed.
        reason: GeometryError,
    },
    /// The image size of the file differs from the images'.
    SizeMismatch {
        /// File path or [`TEXT_LABEL`].
        file: String,
        /// `(width, height)` in the file.
        calib: (u32, u32),
        /// `(width, height)` of the images.
        images: (u32, u32),
    },
}

impl CalibError {
    /// The same error attributed to `file` (for errors of text or values not read from a file).
    pub fn in_file(mut self, file: impl AsRef<Path>) -> Self {
        let name = file.as_ref().display().to_string();
        match &mut self {
            Self::Io { file, .. }
            | Self::Syntax { file, .. }
            | Self::MissingField { file, .. }
            | Self::WrongShape { file, .. }
            | Self::NonFinite { file, .. }
            | Self::Conflicting { file, .. }
            | Self::Views { file, .. }
            | Self::SingularK { file, .. }
            | Self::BadCamera { file, .. }
            | Self::SizeMismatch { file, .. } => *file = name,
        }
        self
    }
}

fn view_prefix(view: &Option<String>) -> String {
    view.as_ref()
        .map_or(String::new(), |v| format!("view {v}: "))
}

impl fmt::Display for CalibError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { file, message } => write!(f, "{file}: {message}"),
            Self::Syntax { file, message } => write!(f, "{file}: invalid JSON: {message}"),
            Self::MissingField { file, view, field } => {
                write!(f, "{file}: {}missing field \"{field}\"", view_prefix(view))
            }
            Self::WrongShape {
                file,
                view,
                field,
                expected,
                found,
            } => write!(
                f,
                "{file}: {}\"{field}\" must be {expected}, found {found}",
                view_prefix(view)
            ),
            Self::NonFinite { file, view, field } => write!(
                f,
                "{file}: {}non-finite value (NaN, infinite or out of range) in {field}",
                view_prefix(view)
            ),
            Self::Conflicting { file, view } => write!(
                f,
                "{file}: view {view}: give either \"K\", \"R\", \"t\" or \"P\", not both"
            ),
            Self::Views { file, problem } => write!(f, "{file}: {problem}"),
            Self::SingularK { file, view } => write!(
                f,
                "{file}: view {view}: intrinsic matrix K is singular (zero focal length)"
            ),
            Self::BadCamera {
                file,
                view,
                field,
                reason,
            } => write!(f, "{file}: view {view}: {field}: {reason}"),
            Self::SizeMismatch {
                file,
                calib,
                images,
            } => write!(
                f,
                "{file}: calibration is for {}x{} images but the images are {}x{}",
                calib.0, calib.1, images.0, images.1
            ),
        }
    }
}

impl std::error::Error for CalibError {}
