//! `bodyscan recover`: the complete part of an unfinished MCAP file (a run killed with SIGKILL, a crash, a full
//! disk) copied into a new, finished file with a summary and indexes.
//!
//! The damaged file is read from the start, record by record, up to the first record that is cut off or
//! unreadable. Every chunk whose compressed data and CRC check out is copied with all its messages; a chunk
//! that does not is dropped whole, so nothing half-read is presented as data. Schemas and channels keep their
//! ids; metadata and attachments are copied; indexes and the summary are written anew.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

use crate::output::{resolve_output, same_output, OutputKind};
use crate::ExportError;

/// What [`recover`] kept and dropped.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Recovery {
    /// The finished file written.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// Messages kept per topic.
    pub messages_per_topic: BTreeMap<String, u64>,
    /// Earliest and latest log time of the kept messages, ns; `None` without messages.
    pub time_range_ns: Option<(u64, u64)>,
    /// Chunks copied.
    pub chunks_kept: u64,
    /// Chunks that were complete records but failed to decompress or their CRC.
    pub chunks_dropped: u64,
    /// Metadata records copied.
    pub metadata_kept: u64,
    /// Attachments copied.
    pub attachments_kept: u64,
    /// Messages dropped because their channel record was missing.
    pub orphan_messages: u64,
    /// Bytes of the damaged file read as whole records.
    pub bytes_read: u64,
    /// Size of the damaged file.
    pub input_bytes: u64,
    /// Why reading stopped before the end of the file, if it did: the unfinished record after
    /// `bytes_read` (`input_bytes - bytes_read` bytes) is dropped.
    pub stopped: Option<String>,
}

impl Recovery {
    /// Messages kept in all.
    pub fn total_messages(&self) -> u64 {
        self.messages_per_topic.values().sum()
    }
}

/// Removes the `.partial` of the recovered file unless it was renamed.
struct Partial(PathBuf, bool);

impl Drop for Partial {
    fn drop(&mut self) {
        if !self.1 {
            let _ = std::fs::remove_file(&self.0);
        }
    }
}

/// Copies every complete record of the (unfinished) MCAP `input` into a finished MCAP at `output` (written as
/// `output.partial` and renamed when complete).
pub fn recover(input: &Path, output: &Path) -> Result<Recovery, ExportError> {
    let refuse = |reason: String| ExportError::Output {
        path: output.to_path_buf(),
        reason,
    };
    if same_output(input, output) {
        return Err(refuse(format!(
            "it is the file being recovered ({}): give the recovered file another name, e.g. recovered.mcap",
            input.display()
        )));
    }
    let target = resolve_output(output)?;
    if target.kind != OutputKind::File {
        return Err(refuse(
            "recover writes a regular file: choose a file path, e.g. recovered.mcap".into(),
        ));
    }
    let mut file = File::open(input).map_err(|e| ExportError::io(input, "open", e))?;
    let input_bytes = file
        .metadata()
        .map_err(|e| ExportError::io(input, "stat", e))?
        .len();

    let mut name = target.target.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    let partial_path = target.target.with_file_name(name);
    let out_file = File::create_new(&partial_path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::AlreadyExists {
            ExportError::Output {
                path: partial_path.clone(),
                reason: "it already exists (another recovery running, or left by one): delete it and run again"
                    .into(),
            }
        } else {
            ExportError::io(&partial_path, "create", e)
        }
    })?;
    let mut partial = Partial(partial_path.clone(), false);
    let write_error = |source: mcap::McapError| match source {
        mcap::McapError::Io(e) => ExportError::io(&partial_path, "write", e),
        source => ExportError::McapRead {
            path: partial_path.clone(),
            source,
        },
    };
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .create(BufWriter::new(out_file))
        .map_err(write_error)?;

    let mut report = Recovery {
        input_bytes,
        ..Recovery::default()
    };
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_validate_data_section_crc(false)
            // No record is longer than the file; an unfinished chunk's placeholder length (all ones) is
            // refused here instead of overflowing the reader's arithmetic.
            .with_record_length_limit(usize::try_from(input_bytes).unwrap_or(usize::MAX)),
    );
    // The start magic.
    let mut offset: u64 = 8;
    let mut first = true;
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let buf = reader.insert(n.min(8 << 20));
                let got = file
                    .read(buf)
                    .map_err(|e| ExportError::io(input, "read", e))?;
                reader.notify_read(got);
                continue;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
            Err(source) if first => {
                return Err(ExportError::McapRead {
                    path: input.to_path_buf(),
                    source,
                })
            }
            Err(mcap::McapError::RecordTooLarge { .. }) => {
                report.stopped = Some(
                    "a record longer than the rest of the file (the chunk being written when the run stopped)"
                        .into(),
                );
                break;
            }
            Err(e) => {
                report.stopped = Some(e.to_string());
                break;
            }
        };
        first = false;
        offset += 9 + data.len() as u64;
        let record = match mcap::parse_record(opcode, data) {
            Ok(record) => record,
            Err(e) => {
                report.stopped = Some(format!("unreadable record (opcode {opcode:#04x}): {e}"));
                break;
            }
        };
        let mut copy = |record: Record<'_>, report: &mut Recovery| -> Result<(), ExportError> {
            match record {
                Record::Schema { header, data } if header.id != 0 => {
                    writer
                        .add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                        .map_err(write_error)?;
                }
                Record::Channel(c) => {
                    writer
                        .add_channel_with_id(
                            c.id,
                            c.schema_id,
                            &c.topic,
                            &c.message_encoding,
                            &c.metadata,
                        )
                        .map_err(write_error)?;
                    topics.insert(c.id, c.topic);
                }
                Record::Message { header, data } => match topics.get(&header.channel_id) {
                    Some(topic) => {
                        writer
                            .write_to_known_channel(&header, &data)
                            .map_err(write_error)?;
                        *report.messages_per_topic.entry(topic.clone()).or_insert(0) += 1;
                        let t = header.log_time;
                        report.time_range_ns = Some(match report.time_range_ns {
                            None => (t, t),
                            Some((a, b)) => (a.min(t), b.max(t)),
                        });
                    }
                    None => report.orphan_messages += 1,
                },
                Record::Metadata(m) => {
                    writer.write_metadata(&m).map_err(write_error)?;
                    report.metadata_kept += 1;
                }
                Record::Attachment { header, data, .. } => {
                    writer
                        .attach(&mcap::Attachment {
                            log_time: header.log_time,
                            create_time: header.create_time,
                            name: header.name,
                            media_type: header.media_type,
                            data: Cow::Borrowed(&data),
                        })
                        .map_err(write_error)?;
                    report.attachments_kept += 1;
                }
                // Header, indexes, statistics, summary, footer: written anew.
                _ => {}
            }
            Ok(())
        };
        match record {
            Record::Chunk { header, data } => {
                let records: Result<Vec<_>, _> =
                    mcap::read::ChunkReader::new(header, &data).and_then(|chunk| chunk.collect());
                match records {
                    Ok(records) => {
                        for r in records {
                            copy(r, &mut report)?;
                        }
                        report.chunks_kept += 1;
                    }
                    Err(_) => report.chunks_dropped += 1,
                }
            }
            Record::Footer(_) => break,
            record => copy(record, &mut report)?,
        }
    }
    report.bytes_read = offset.min(input_bytes);
    writer.finish().map_err(write_error)?;
    let out = writer.into_inner();
    let out = out
        .into_inner()
        .map_err(|e| ExportError::io(&partial_path, "flush", e.into_error()))?;
    out.sync_all()
        .map_err(|e| ExportError::io(&partial_path, "sync", e))?;
    report.bytes = out
        .metadata()
        .map_err(|e| ExportError::io(&partial_path, "stat", e))?
        .len();
    drop(out);
    std::fs::rename(&partial_path, &target.target)
        .map_err(|e| ExportError::io(&target.target, "rename", e))?;
    partial.1 = true;
    report.path = target.target;
    Ok(report)
}
