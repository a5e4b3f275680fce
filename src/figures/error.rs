//! Why the figures could not be written, and the two ways an input fails.

use std::path::{Path, PathBuf};

/// Why the figures could not be written.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// An input file exists but is malformed (no header, missing column,
    /// unparsable number, bad JSON).
    #[error("{}: {message}; rerun granjet reduce", path.display())]
    Input {
        /// The offending file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// Reading an input or writing an output failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory concerned.
        path: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// Rendering a figure failed.
    #[error("figure {figure}: {source}")]
    Render {
        /// File stem of the figure.
        figure: String,
        /// The renderer's error.
        source: super::plot::PlotError,
    },
}

pub(super) fn io_err(path: &Path, e: std::io::Error) -> FigureError {
    FigureError::Io {
        path: path.to_path_buf(),
        source: e,
    }
}

pub(super) fn input_err(path: &Path, message: impl Into<String>) -> FigureError {
    FigureError::Input {
        path: path.to_path_buf(),
        message: message.into(),
    }
}
