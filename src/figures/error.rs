//! Why the figures could not be written, and the two ways an input fails.

use std::fmt;
use std::path::{Path, PathBuf};

/// Why the figures could not be written.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FigureError {
    /// An input file exists but is malformed (no header, missing column,
    /// unparsable number, bad JSON).
    Input {
        /// The offending file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// Reading an input or writing an output failed.
    Io {
        /// The file or directory concerned.
        path: PathBuf,
        /// The operating-system error.
        message: String,
    },
    /// Rendering a figure failed.
    Render {
        /// File stem of the figure.
        figure: String,
        /// The renderer's error.
        message: String,
    },
}

impl fmt::Display for FigureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FigureError::Input { path, message } => {
                write!(f, "{}: {message}; rerun granjet reduce", path.display())
            }
            FigureError::Io { path, message } => write!(f, "{}: {message}", path.display()),
            FigureError::Render { figure, message } => {
                write!(f, "figure {figure}: {message}")
            }
        }
    }
}

impl std::error::Error for FigureError {}

pub(super) fn io_err(path: &Path, e: std::io::Error) -> FigureError {
    FigureError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

pub(super) fn input_err(path: &Path, message: impl Into<String>) -> FigureError {
    FigureError::Input {
        path: path.to_path_buf(),
        message: message.into(),
    }
}
