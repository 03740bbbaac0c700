//! Reading an MCAP file bodyscan wrote back, message by message: the one loop every recording and shard
//! reader shares, and the decoding of a message's payload with errors that name the file and the topic.

use std::path::Path;

use crate::ExportError;

/// Reads the MCAP file at `path` once and hands `visit` each message in file order; stops at the first
/// error, `visit`'s or the file's (unreadable, truncated, corrupt).
pub(crate) fn for_each_message<E: From<ExportError>>(
    path: &Path,
    mut visit: impl FnMut(&mcap::Message<'_>) -> Result<(), E>,
) -> Result<(), E> {
    let bytes = std::fs::read(path).map_err(|e| ExportError::io(path, "read", e))?;
    let read_error = |source| ExportError::McapRead {
        path: path.to_path_buf(),
        source,
    };
    for message in mcap::MessageStream::new(&bytes).map_err(read_error)? {
        visit(&message.map_err(read_error)?)?;
    }
    Ok(())
}

/// A JSON message's payload (labels, IMU samples) as `T`.
pub(crate) fn parse_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    message: &mcap::Message<'_>,
) -> Result<T, ExportError> {
    serde_json::from_slice(&message.data).map_err(|e| {
        ExportError::invalid(
            path,
            format!(
                "a message on {} at log time {} ns does not parse: {e}",
                message.channel.topic, message.log_time
            ),
        )
    })
}

/// A Foxglove protobuf message's payload (clouds, scans, images, transforms) as `T`.
pub(crate) fn decode<T: foxglove::Decode>(
    path: &Path,
    message: &mcap::Message<'_>,
) -> Result<T, ExportError> {
    T::decode(&message.data[..]).map_err(|e| {
        ExportError::invalid(
            path,
            format!(
                "a message on {} at log time {} ns does not decode: {e}",
                message.channel.topic, message.log_time
            ),
        )
    })
}
