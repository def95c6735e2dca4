//! The one error type of the readers and writers.
//!
//! Every variant names the file; where the reader knows it, the message also says the byte
//! offset or `line:column` and what was expected there, so a user can open the file and see
//! what is wrong (the style of `rustc` and `nrrdinfo`).

use std::path::PathBuf;

/// Why a file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// The operating system refused (missing file, permissions, disk full …).
    #[error("{}: {source}", path.display())]
    Os {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A header line that does not parse.
    #[error("{}:{line}:{col}: {msg}", path.display())]
    Syntax {
        path: PathBuf,
        line: usize,
        col: usize,
        msg: String,
    },
    /// Voxel data that is truncated, corrupt or does not match its header.
    #[error("{}: at byte {offset}: {msg}", path.display())]
    Data {
        path: PathBuf,
        offset: u64,
        msg: String,
    },
    /// A header that is well formed but inconsistent or impossible (zero dims, bad spacing …).
    #[error("{}: {msg}", path.display())]
    Invalid { path: PathBuf, msg: String },
    /// A valid file using a feature the reader does not implement.
    #[error("{}: unsupported: {msg}", path.display())]
    Unsupported { path: PathBuf, msg: String },
    /// The decoded voxels would exceed the memory cap.
    #[error("{}: the data needs {needed} bytes of memory, more than the cap of {cap} bytes", path.display())]
    TooLarge {
        path: PathBuf,
        needed: u64,
        cap: u64,
    },
    /// The caller's cancel flag was raised.
    #[error("{}: cancelled", path.display())]
    Cancelled { path: PathBuf },
}

impl IoError {
    pub(crate) fn os(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        IoError::Os {
            path: path.into(),
            source,
        }
    }
    pub(crate) fn invalid(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        IoError::Invalid {
            path: path.into(),
            msg: msg.into(),
        }
    }
    pub(crate) fn unsupported(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        IoError::Unsupported {
            path: path.into(),
            msg: msg.into(),
        }
    }
    pub(crate) fn data(path: impl Into<PathBuf>, offset: u64, msg: impl Into<String>) -> Self {
        IoError::Data {
            path: path.into(),
            offset,
            msg: msg.into(),
        }
    }
    pub(crate) fn syntax(
        path: impl Into<PathBuf>,
        line: usize,
        col: usize,
        msg: impl Into<String>,
    ) -> Self {
        IoError::Syntax {
            path: path.into(),
            line,
            col,
            msg: msg.into(),
        }
    }
}
