//! [`Recording`]: an MCAP file in the `ros2` profile being written, one channel per stream.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use comanip_protocol::{StreamInfo, schema_text, streams};
use mcap::records::{MessageHeader, Metadata};
use serde::Serialize;

use crate::config::Compression;
use crate::rosbag2::{self, TopicCount};
use crate::stamp::stamp_ns;
use crate::{Config, Error};

/// Profile, message and schema encodings of the files comanip writes (MCAP's ros2 profile).
pub const PROFILE: &str = "ros2";
/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "cdr";
/// Schema encoding of every schema.
pub const SCHEMA_ENCODING: &str = "ros2msg";

/// What [`Recording::write`] did with a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Written {
    /// Written to its stream's channel.
    Recorded,
    /// The key names no comanip stream: skipped and counted (see [`RecordingSummary::unknown_keys`]).
    UnknownKey,
}

/// Counts of one channel of a file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ChannelCount {
    /// Topic, `/comanip/<cell>/<stream>`.
    pub topic: String,
    /// ROS 2 type name.
    pub type_name: String,
    /// Messages written.
    pub messages: u64,
    /// Payload bytes written.
    pub bytes: u64,
}

/// What a finished file holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RecordingSummary {
    /// Channels in the order they were first seen.
    pub channels: Vec<ChannelCount>,
    /// Messages written, all channels.
    pub messages: u64,
    /// Samples on keys that name no comanip stream, per key: not written, because a `ros2`-profile file needs a
    /// schema per channel and replay needs a stream to publish on.
    pub unknown_keys: BTreeMap<String, u64>,
    /// Earliest log time, ns (0 when empty).
    pub start_ns: u64,
    /// Latest log time, ns (0 when empty).
    pub end_ns: u64,
}

struct Channel {
    id: u16,
    sequence: u32,
    count: ChannelCount,
}

/// The file under a [`Recording`]: buffered, `fsync`ed at every flush (so at the end of every chunk), and
/// refusing every operation after one failed, so a full disk (ENOSPC) or an I/O error (EIO) is reported once
/// and nothing half-written follows it (not even the summary the MCAP writer tries when dropped).
#[derive(Debug)]
pub struct SyncFile {
    inner: BufWriter<File>,
    position: u64,
    size: Arc<AtomicU64>,
    failed: bool,
}

impl SyncFile {
    fn new(file: File) -> Self {
        Self {
            inner: BufWriter::with_capacity(1 << 20, file),
            position: 0,
            size: Arc::new(AtomicU64::new(0)),
            failed: false,
        }
    }

    fn check(&self) -> std::io::Result<()> {
        if self.failed {
            return Err(std::io::Error::other("an earlier write to this file failed"));
        }
        Ok(())
    }

    fn note<T>(&mut self, result: std::io::Result<T>) -> std::io::Result<T> {
        if result.is_err() {
            self.failed = true;
        }
        result
    }
}

impl Write for SyncFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.check()?;
        let n = self.inner.write(buf);
        let n = self.note(n)?;
        self.position += n as u64;
        self.size.fetch_max(self.position, Ordering::Relaxed);
        Ok(n)
    }

    /// Writes the buffer out and `fsync`s the data (`sync_data`): what is flushed survives a power cut.
    fn flush(&mut self) -> std::io::Result<()> {
        self.check()?;
        let flushed = self.inner.flush();
        self.note(flushed)?;
        let synced = self.inner.get_ref().sync_data();
        self.note(synced)
    }
}

impl Seek for SyncFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.check()?;
        let p = self.inner.seek(pos);
        let p = self.note(p)?;
        self.position = p;
        Ok(p)
    }
}

/// Creates a file at `path`, or, when a file of that name exists, at `path` with `-1`, `-2`, ... before its
/// extension: an existing file is never truncated. Returns the file and the path it has.
pub fn create_new_file(path: &Path) -> Result<(File, PathBuf), Error> {
    let stem = path
        .file_stem()
        .map_or_else(|| "recording".to_owned(), |s| s.to_string_lossy().into_owned());
    let ext = path.extension().map(|e| e.to_string_lossy().into_owned());
    for n in 0..10_000u32 {
        let candidate = if n == 0 {
            path.to_owned()
        } else {
            let name = match &ext {
                Some(e) => format!("{stem}-{n}.{e}"),
                None => format!("{stem}-{n}"),
            };
            path.with_file_name(name)
        };
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&candidate)
        {
            Ok(file) => return Ok((file, candidate)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(Error::io(candidate, e)),
        }
    }
    Err(Error::io(
        path,
        std::io::Error::new(
            std::io::ErrorKind::AlreadyExists,
            "10000 files of this name exist",
        ),
    ))
}

/// An MCAP file being written: channels are added as their streams first appear. A chunk is closed (and, on a
/// [`SyncFile`], `fsync`ed) when its messages pass `chunk_size_bytes` and at every [`Recording::flush`].
pub struct Recording<W: Write + Seek> {
    writer: mcap::Writer<W>,
    file_name: String,
    path: PathBuf,
    size: Option<Arc<AtomicU64>>,
    chunk_size: u64,
    open_chunk_bytes: u64,
    by_key: HashMap<String, usize>,
    channels: Vec<Channel>,
    schemas: HashMap<&'static str, u16>,
    unknown_keys: BTreeMap<String, u64>,
    bounds: Option<(u64, u64)>,
}

impl<W: Write + Seek> std::fmt::Debug for Recording<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording")
            .field("file_name", &self.file_name)
            .field("channels", &self.channels.len())
            .finish()
    }
}

pub(crate) fn write_options(config: &Config) -> mcap::WriteOptions {
    let (compression, level) = match config.compression {
        Compression::Zstd => (Some(mcap::Compression::Zstd), config.zstd_level),
        Compression::Lz4 => (Some(mcap::Compression::Lz4), 0),
        Compression::None => (None, 0),
    };
    mcap::WriteOptions::new()
        .profile(PROFILE)
        .library(concat!("comanip-recorder/", env!("CARGO_PKG_VERSION")))
        .compression(compression)
        .compression_level(level)
        // Chunks are closed by `Recording` itself, through `flush`, so each one ends with an fsync.
        .chunk_size(None)
}

impl Recording<SyncFile> {
    /// Creates a new file at `path`; when one of that name exists, at `path` with a suffix (`run-1.mcap`):
    /// an existing file is never overwritten. [`Recording::path`] is the file's path.
    pub fn create(path: &Path, config: &Config) -> Result<Self, Error> {
        let (file, path) = create_new_file(path)?;
        let name = path.file_name().map_or_else(
            || "recording.mcap".to_owned(),
            |n| n.to_string_lossy().into_owned(),
        );
        let file = SyncFile::new(file);
        let size = file.size.clone();
        let mut recording = Self::new(file, &name, config)?;
        recording.path = path;
        recording.size = Some(size);
        Ok(recording)
    }
}

impl<W: Write + Seek> Recording<W> {
    /// Starts a file on `w`; `file_name` goes into the rosbag2 metadata.
    pub fn new(w: W, file_name: &str, config: &Config) -> Result<Self, Error> {
        let writer = write_options(config).create(w)?;
        Ok(Self {
            writer,
            file_name: file_name.to_owned(),
            path: PathBuf::from(file_name),
            size: None,
            chunk_size: config.chunk_size_bytes,
            open_chunk_bytes: 0,
            by_key: HashMap::new(),
            channels: Vec::new(),
            schemas: HashMap::new(),
            unknown_keys: BTreeMap::new(),
            bounds: None,
        })
    }

    /// Writes the sample received at `log_time_ns` on `key`. Its publish time is the stamp in its header (a
    /// `TFMessage`'s first transform's), or the log time when no stamp can be read.
    pub fn write(&mut self, key: &str, payload: &[u8], log_time_ns: u64) -> Result<Written, Error> {
        let index = match self.by_key.get(key) {
            Some(&i) => i,
            None => match streams::find(key) {
                Some(info) if key.starts_with(streams::PREFIX) => self.add_stream(key, info)?,
                _ => {
                    *self.unknown_keys.entry(key.to_owned()).or_insert(0) += 1;
                    return Ok(Written::UnknownKey);
                }
            },
        };
        let type_name = &self.channels[index].count.type_name;
        let publish_time = stamp_ns(payload, type_name).unwrap_or(log_time_ns);
        self.write_indexed(index, log_time_ns, publish_time, payload)?;
        Ok(Written::Recorded)
    }

    fn write_indexed(
        &mut self,
        index: usize,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), Error> {
        let channel = &mut self.channels[index];
        let header = MessageHeader {
            channel_id: channel.id,
            sequence: channel.sequence,
            log_time,
            publish_time,
        };
        self.writer.write_to_known_channel(&header, data)?;
        // A message record's header is 31 bytes (opcode, length, channel, sequence, two times).
        self.open_chunk_bytes += data.len() as u64 + 31;
        channel.sequence = channel.sequence.wrapping_add(1);
        channel.count.messages += 1;
        channel.count.bytes += data.len() as u64;
        self.bounds = Some(match self.bounds {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        if self.open_chunk_bytes >= self.chunk_size {
            self.flush()?;
        }
        Ok(())
    }

    fn add_stream(&mut self, key: &str, info: &StreamInfo) -> Result<usize, Error> {
        let schema_id = match self.schemas.get(info.def.name) {
            Some(&id) => id,
            None => {
                let text = schema_text(info.def);
                let id = self
                    .writer
                    .add_schema(info.def.name, SCHEMA_ENCODING, text.as_bytes())?;
                self.schemas.insert(info.def.name, id);
                id
            }
        };
        let topic = format!("/{key}");
        let index = self.add_channel(schema_id, &topic, info.def.name)?;
        self.by_key.insert(key.to_owned(), index);
        Ok(index)
    }

    fn add_channel(&mut self, schema_id: u16, topic: &str, type_name: &str) -> Result<usize, Error> {
        let id = self
            .writer
            .add_channel(schema_id, topic, MESSAGE_ENCODING, &BTreeMap::new())?;
        self.channels.push(Channel {
            id,
            sequence: 0,
            count: ChannelCount {
                topic: topic.to_owned(),
                type_name: type_name.to_owned(),
                messages: 0,
                bytes: 0,
            },
        });
        Ok(self.channels.len() - 1)
    }

    /// Closes the open chunk and flushes the file (on a [`SyncFile`], with an fsync), so everything written so
    /// far survives a SIGKILL (and, fsynced, a power cut).
    pub fn flush(&mut self) -> Result<(), Error> {
        self.writer.flush()?;
        self.open_chunk_bytes = 0;
        Ok(())
    }

    /// The file's path (for [`Recording::create`], with the suffix it may have got).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes in the file so far (0 when not writing to a [`SyncFile`]).
    pub fn file_bytes(&self) -> u64 {
        self.size.as_ref().map_or(0, |s| s.load(Ordering::Relaxed))
    }

    /// Samples skipped so far on `key`, a key that names no comanip stream.
    pub fn unknown_count(&self, key: &str) -> u64 {
        self.unknown_keys.get(key).copied().unwrap_or(0)
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.channels.iter().map(|c| c.count.messages).sum()
    }

    /// The summary of what was written so far.
    pub fn summary(&self) -> RecordingSummary {
        let (start_ns, end_ns) = self.bounds.unwrap_or((0, 0));
        RecordingSummary {
            channels: self.channels.iter().map(|c| c.count.clone()).collect(),
            messages: self.messages(),
            unknown_keys: self.unknown_keys.clone(),
            start_ns,
            end_ns,
        }
    }

    /// Writes the rosbag2 metadata record, the summary and the index, and closes the file.
    pub fn finish(mut self) -> Result<RecordingSummary, Error> {
        let summary = self.summary();
        let topics: Vec<TopicCount> = summary
            .channels
            .iter()
            .map(|c| TopicCount {
                name: c.topic.clone(),
                type_name: c.type_name.clone(),
                messages: c.messages,
            })
            .collect();
        let yaml = rosbag2::serialized_metadata(&self.file_name, &topics, summary.start_ns, summary.end_ns);
        self.writer.write_metadata(&Metadata {
            name: rosbag2::RECORD_NAME.to_owned(),
            metadata: BTreeMap::from([(rosbag2::KEY.to_owned(), yaml)]),
        })?;
        self.writer.finish()?;
        let mut inner = self.writer.into_inner();
        inner.flush().map_err(|e| Error::io(&self.file_name, e))?;
        Ok(summary)
    }

    /// Adds a channel as found in another file (recover): `schema` is `(name, encoding, data)`.
    pub(crate) fn add_foreign_channel(
        &mut self,
        topic: &str,
        message_encoding: &str,
        schema: Option<(&str, &str, &[u8])>,
    ) -> Result<usize, Error> {
        let (schema_id, type_name) = match schema {
            Some((name, encoding, data)) => (self.writer.add_schema(name, encoding, data)?, name),
            None => (0, ""),
        };
        let id = self
            .writer
            .add_channel(schema_id, topic, message_encoding, &BTreeMap::new())?;
        self.channels.push(Channel {
            id,
            sequence: 0,
            count: ChannelCount {
                topic: topic.to_owned(),
                type_name: type_name.to_owned(),
                messages: 0,
                bytes: 0,
            },
        });
        Ok(self.channels.len() - 1)
    }

    /// Writes a message to a channel added by [`Recording::add_foreign_channel`], keeping its sequence.
    pub(crate) fn write_foreign(
        &mut self,
        index: usize,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), Error> {
        self.channels[index].sequence = sequence;
        self.write_indexed(index, log_time, publish_time, data)
    }
}
