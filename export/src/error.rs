//! The crate's error type. Every variant names the file it concerns, because the CLI prints
//! these to people who have several output files open at once.

use std::path::PathBuf;

/// Everything that can go wrong while exporting or inspecting a file.
///
/// Every variant carries `path`: the file being written (for a recording in progress, the final
/// path, not the `.partial` one, unless the `.partial` file itself is what failed) or read.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// An operating-system I/O call failed (`action` says which: "create", "write", "rename"…).
    #[error("could not {action} {}: {source}", path.display())]
    Io {
        /// The file the call was about.
        path: PathBuf,
        /// What was being attempted, as a verb phrase.
        action: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The foxglove SDK's MCAP writer reported an error.
    #[error("MCAP writer failed for {}: {source}", path.display())]
    McapWrite {
        /// The recording's final path.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: foxglove::FoxgloveError,
    },
    /// The file is not a readable MCAP file (bad magic, truncated, corrupt record…).
    #[error("{} is not a readable MCAP file: {source}", path.display())]
    McapRead {
        /// The file being read.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: mcap::McapError,
    },
    /// The MCAP file is well-formed but has no summary section or no statistics record, so its
    /// contents cannot be listed without scanning it (an unfinished recording looks like this).
    #[error("{} has no MCAP summary ({detail}); was the recording finished?", path.display())]
    NoSummary {
        /// The file being read.
        path: PathBuf,
        /// Which part of the summary is missing.
        detail: &'static str,
    },
    /// The output path cannot be written safely (a folder, a missing folder, a block device…); `reason` says
    /// why and what to do instead. Nothing was written.
    #[error("cannot write {}: {reason}", path.display())]
    Output {
        /// The output path as given.
        path: PathBuf,
        /// What is wrong and the fix.
        reason: String,
    },
    /// Serialising labels to JSON failed.
    #[error("could not encode JSON for {}: {source}", path.display())]
    Json {
        /// The recording's final path.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: serde_json::Error,
    },
    /// The caller passed data that cannot be written faithfully (a non-finite label value, a bone
    /// index out of range, a topic name with a `/` in it…). Nothing was written for that call.
    #[error("invalid input for {}: {reason}", path.display())]
    InvalidInput {
        /// The file that was to receive the data.
        path: PathBuf,
        /// What is wrong, naming the offending field or index.
        reason: String,
    },
}

impl ExportError {
    pub(crate) fn io(
        path: impl Into<PathBuf>,
        action: &'static str,
        source: std::io::Error,
    ) -> Self {
        Self::Io {
            path: path.into(),
            action,
            source,
        }
    }

    pub(crate) fn invalid(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Self::InvalidInput {
            path: path.into(),
            reason: reason.into(),
        }
    }
}
