//! `bodyscan inspect`: what an MCAP file holds, read from its summary section only (the footer
//! points at it), so inspecting a large recording costs a few reads, not a scan.

use std::fmt;
use std::fs::File;
use std::io::{Read, Seek};
use std::path::{Path, PathBuf};

use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

use crate::ExportError;

/// One channel of an MCAP file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    /// MCAP channel id.
    pub id: u16,
    /// Topic, e.g. `/sensors/front/points`.
    pub topic: String,
    /// Schema name (`foxglove.PointCloud`, `bodyscan.PeopleLabels`…); empty for no schema.
    pub schema_name: String,
    /// Schema encoding (`protobuf`, `jsonschema`…); empty for no schema.
    pub schema_encoding: String,
    /// Message encoding (`protobuf`, `json`…).
    pub message_encoding: String,
    /// Messages on this channel.
    pub message_count: u64,
}

/// The summary of an MCAP file, as `bodyscan inspect` shows it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct McapInfo {
    /// The file that was read.
    pub path: PathBuf,
    /// File size, bytes.
    pub file_size_bytes: u64,
    /// Channels sorted by id.
    pub channels: Vec<ChannelInfo>,
    /// Messages in the file.
    pub message_count: u64,
    /// Earliest message log time, nanoseconds (for bodyscan files: since the scenario start);
    /// 0 when there are no messages.
    pub start_time_ns: u64,
    /// Latest message log time, nanoseconds; 0 when there are no messages.
    pub end_time_ns: u64,
    /// Number of chunks.
    pub chunk_count: u32,
    /// Chunk compression formats in use (sorted, e.g. `["zstd"]`; `""` is uncompressed).
    pub compression: Vec<String>,
    /// Names of the metadata records, in file order.
    pub metadata_names: Vec<String>,
    /// Number of attachments.
    pub attachment_count: u32,
}

impl McapInfo {
    /// The channel on `topic`, if any.
    pub fn channel(&self, topic: &str) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.topic == topic)
    }
}

/// Reads an MCAP's summary (channels with schema, encoding and message count; time range;
/// total messages). A missing, truncated or corrupt file gives an error naming the path.
pub fn inspect(path: &Path) -> Result<McapInfo, ExportError> {
    let mut file = File::open(path).map_err(|e| ExportError::io(path, "open", e))?;
    let file_size_bytes = file
        .metadata()
        .map_err(|e| ExportError::io(path, "stat", e))?
        .len();
    let read_error = |e: std::io::Error| ExportError::io(path, "read", e);
    let mcap_error = |source| ExportError::McapRead {
        path: path.to_path_buf(),
        source,
    };

    // Telling the reader the size lets it reject record lengths that point past the end of a
    // corrupt file instead of allocating them.
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default().with_file_size(file_size_bytes),
    );
    while let Some(event) = reader.next_event() {
        match event.map_err(mcap_error)? {
            SummaryReadEvent::ReadRequest(n) => {
                let buf = reader.insert(n);
                let got = file.read(buf).map_err(read_error)?;
                reader.notify_read(got);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).map_err(read_error)?;
                reader.notify_seeked(pos);
            }
        }
    }
    let summary = reader.finish().ok_or(ExportError::NoSummary {
        path: path.to_path_buf(),
        detail: "no summary section",
    })?;
    let stats = summary.stats.as_ref().ok_or(ExportError::NoSummary {
        path: path.to_path_buf(),
        detail: "no statistics record",
    })?;

    let mut channels: Vec<ChannelInfo> = summary
        .channels
        .values()
        .map(|c| ChannelInfo {
            id: c.id,
            topic: c.topic.clone(),
            schema_name: c
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            schema_encoding: c
                .schema
                .as_ref()
                .map(|s| s.encoding.clone())
                .unwrap_or_default(),
            message_encoding: c.message_encoding.clone(),
            message_count: stats
                .channel_message_counts
                .get(&c.id)
                .copied()
                .unwrap_or(0),
        })
        .collect();
    // The summary keeps channels in a HashMap; sort so output never depends on hashing.
    channels.sort_by_key(|c| c.id);

    let mut compression: Vec<String> = summary
        .chunk_indexes
        .iter()
        .map(|c| c.compression.clone())
        .collect();
    compression.sort();
    compression.dedup();

    let mut metadata_indexes = summary.metadata_indexes.clone();
    metadata_indexes.sort_by_key(|m| m.offset);

    Ok(McapInfo {
        path: path.to_path_buf(),
        file_size_bytes,
        channels,
        message_count: stats.message_count,
        start_time_ns: stats.message_start_time,
        end_time_ns: stats.message_end_time,
        chunk_count: stats.chunk_count,
        compression,
        metadata_names: metadata_indexes.into_iter().map(|m| m.name).collect(),
        attachment_count: stats.attachment_count,
    })
}

/// Nanoseconds as seconds with nine decimals, exact (no float rounding).
fn seconds(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

impl fmt::Display for McapInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "file:        {}", self.path.display())?;
        writeln!(f, "size:        {} bytes", self.file_size_bytes)?;
        let compression: Vec<&str> = self
            .compression
            .iter()
            .map(|c| if c.is_empty() { "none" } else { c.as_str() })
            .collect();
        writeln!(
            f,
            "messages:    {} in {} chunks (compression: {})",
            self.message_count,
            self.chunk_count,
            if compression.is_empty() {
                "-".to_string()
            } else {
                compression.join(", ")
            }
        )?;
        writeln!(
            f,
            "time:        {} s .. {} s (log time; bodyscan: since scenario start), span {} s",
            seconds(self.start_time_ns),
            seconds(self.end_time_ns),
            seconds(self.end_time_ns.saturating_sub(self.start_time_ns))
        )?;
        if !self.metadata_names.is_empty() {
            writeln!(f, "metadata:    {}", self.metadata_names.join(", "))?;
        }
        if self.attachment_count > 0 {
            writeln!(f, "attachments: {}", self.attachment_count)?;
        }
        let topic_w = self
            .channels
            .iter()
            .map(|c| c.topic.len())
            .chain(["topic".len()])
            .max()
            .unwrap_or(0);
        let schema_w = self
            .channels
            .iter()
            .map(|c| c.schema_name.len())
            .chain(["schema".len()])
            .max()
            .unwrap_or(0);
        writeln!(f, "channels:")?;
        writeln!(
            f,
            "  {:>3}  {:<topic_w$}  {:<schema_w$}  {:<10}  {:>9}",
            "id", "topic", "schema", "encoding", "messages"
        )?;
        for c in &self.channels {
            writeln!(
                f,
                "  {:>3}  {:<topic_w$}  {:<schema_w$}  {:<10}  {:>9}",
                c.id, c.topic, c.schema_name, c.message_encoding, c.message_count
            )?;
        }
        Ok(())
    }
}
