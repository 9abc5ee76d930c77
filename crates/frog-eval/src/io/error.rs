use std::path::PathBuf;
use thiserror::Error;

/// Why a file could not be read. Every variant names the file; those about
/// one array name the array and say what was expected.
#[derive(Debug, Error)]
pub enum ReadError {
    #[error("{}: cannot read: {error}", path.display())]
    Io {
        path: PathBuf,
        // Not `source`: the message already carries it, and a chained
        // source would print it twice.
        error: std::io::Error,
    },
    #[error("{}: not {expected} ({detail})", path.display())]
    Format {
        path: PathBuf,
        expected: String,
        detail: String,
    },
    #[error("{}: missing array `{array}` (expected {expected})", path.display())]
    MissingArray {
        path: PathBuf,
        array: String,
        expected: String,
    },
    #[error("{}: array `{array}` has dtype {found}, expected {expected}", path.display())]
    WrongDtype {
        path: PathBuf,
        array: String,
        found: String,
        expected: String,
    },
    #[error("{}: array `{array}` has shape {found:?}, expected {expected}", path.display())]
    WrongShape {
        path: PathBuf,
        array: String,
        found: Vec<usize>,
        expected: String,
    },
    #[error("{}: array `{array}`: {detail}", path.display())]
    InvalidValue {
        path: PathBuf,
        array: String,
        detail: String,
    },
    #[error("{}: HDF5 error on `{array}`: {detail}", path.display())]
    Hdf5 {
        path: PathBuf,
        array: String,
        detail: String,
    },
    /// A sensor record for other scans than the file's: read as theirs,
    /// every beam would point elsewhere.
    #[error("{}: its settings record a sensor of {recorded} beams but its scans have {scans}", path.display())]
    RecordedWidth {
        path: PathBuf,
        recorded: usize,
        scans: usize,
    },
}

impl ReadError {
    /// The file the error is about.
    pub fn path(&self) -> &std::path::Path {
        match self {
            ReadError::Io { path, .. }
            | ReadError::Format { path, .. }
            | ReadError::MissingArray { path, .. }
            | ReadError::WrongDtype { path, .. }
            | ReadError::WrongShape { path, .. }
            | ReadError::InvalidValue { path, .. }
            | ReadError::Hdf5 { path, .. }
            | ReadError::RecordedWidth { path, .. } => path,
        }
    }
}
