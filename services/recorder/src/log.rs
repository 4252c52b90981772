//! Reading MCAP files: [`Log`] (every readable message, in file order), [`info`] (the `comanip info` table) and
//! [`recover`] (rewrite a file cut short, by a SIGKILL or a full disk, as a whole one, streaming).

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

use mcap::read::Options;
use serde::Serialize;

use crate::out::RecordingSummary;
use crate::{Config, Error, Recording};

/// An MCAP file read into memory.
#[derive(Debug)]
pub struct Log {
    path: PathBuf,
    bytes: Vec<u8>,
}

/// How far reading a file got.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ReadOutcome {
    /// Messages read.
    pub messages: u64,
    /// The file has its summary, footer and end magic: it was closed properly.
    pub complete: bool,
    /// Why reading stopped before the end of the data, if it did (a truncated chunk, for a killed recorder).
    pub stopped: Option<String>,
}

impl Log {
    /// Reads the file at `path`.
    pub fn open(path: &Path) -> Result<Self, Error> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(Error::BadLog {
                path: path.to_owned(),
                reason: "not an MCAP file (no magic bytes)".into(),
            });
        }
        Ok(Self {
            path: path.to_owned(),
            bytes,
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Size of the file, bytes.
    pub fn len(&self) -> usize {
        self.bytes.len()
    }

    /// Whether the file holds only its magic.
    pub fn is_empty(&self) -> bool {
        self.bytes.len() <= mcap::MAGIC.len()
    }

    /// Whether the file was closed properly (summary, footer, end magic).
    pub fn is_complete(&self) -> bool {
        self.bytes.ends_with(mcap::MAGIC) && mcap::read::footer(&self.bytes).is_ok()
    }

    /// The profile in the file's header record (`ros2` for comanip's files).
    pub fn profile(&self) -> Option<String> {
        let mut records =
            mcap::read::LinearReader::new_with_options(&self.bytes, Options::IgnoreEndMagic.into()).ok()?;
        match records.next()? {
            Ok(mcap::records::Record::Header(h)) => Some(h.profile),
            _ => None,
        }
    }

    /// Calls `visit` with every readable message in file order: for a file cut short, every message of every
    /// complete chunk. Stops at the first error `visit` returns.
    pub fn for_each<F>(&self, mut visit: F) -> Result<ReadOutcome, Error>
    where
        F: FnMut(&mcap::Message<'_>) -> Result<(), Error>,
    {
        let complete = self.is_complete();
        let stream = mcap::MessageStream::new_with_options(&self.bytes, Options::IgnoreEndMagic.into())?;
        let mut messages = 0u64;
        let mut stopped = None;
        for item in stream {
            match item {
                Ok(message) => {
                    visit(&message)?;
                    messages += 1;
                }
                Err(e) => {
                    stopped = Some(e.to_string());
                    break;
                }
            }
        }
        Ok(ReadOutcome {
            messages,
            complete,
            stopped,
        })
    }
}

/// One channel in [`LogInfo`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelInfo {
    /// Channel id in the file.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Schema name (ROS 2 type), empty for a schema-less channel.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Message encoding.
    pub encoding: String,
    /// Messages.
    pub messages: u64,
    /// Payload bytes.
    pub bytes: u64,
    /// Mean rate from first to last message, Hz (0 for fewer than two).
    pub rate_hz: f64,
    /// First log time, ns.
    pub first_ns: u64,
    /// Last log time, ns.
    pub last_ns: u64,
}

/// What `comanip info` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogInfo {
    /// The file.
    pub path: PathBuf,
    /// Its size, bytes.
    pub file_bytes: u64,
    /// Profile of its header.
    pub profile: Option<String>,
    /// Messages, all channels.
    pub messages: u64,
    /// First log time, ns.
    pub start_ns: u64,
    /// Last log time, ns.
    pub end_ns: u64,
    /// From first to last message, s.
    pub duration_s: f64,
    /// Closed properly.
    pub complete: bool,
    /// Why reading stopped early, for a file cut short.
    pub stopped: Option<String>,
    /// Channels by id.
    pub channels: Vec<ChannelInfo>,
}

/// Reads every message of `path` and tallies its channels.
pub fn info(path: &Path) -> Result<LogInfo, Error> {
    let log = Log::open(path)?;
    let mut channels: HashMap<u16, ChannelInfo> = HashMap::new();
    let outcome = log.for_each(|m| {
        let c = channels.entry(m.channel.id).or_insert_with(|| ChannelInfo {
            id: m.channel.id,
            topic: m.channel.topic.clone(),
            type_name: m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            encoding: m.channel.message_encoding.clone(),
            messages: 0,
            bytes: 0,
            rate_hz: 0.0,
            first_ns: m.log_time,
            last_ns: m.log_time,
        });
        c.messages += 1;
        c.bytes += m.data.len() as u64;
        c.first_ns = c.first_ns.min(m.log_time);
        c.last_ns = c.last_ns.max(m.log_time);
        Ok(())
    })?;
    let mut channels: Vec<ChannelInfo> = channels.into_values().collect();
    channels.sort_by_key(|c| c.id);
    for c in &mut channels {
        let span = c.last_ns.saturating_sub(c.first_ns) as f64 * 1e-9;
        if c.messages > 1 && span > 0.0 {
            c.rate_hz = (c.messages - 1) as f64 / span;
        }
    }
    let start_ns = channels.iter().map(|c| c.first_ns).min().unwrap_or(0);
    let end_ns = channels.iter().map(|c| c.last_ns).max().unwrap_or(0);
    Ok(LogInfo {
        path: path.to_owned(),
        file_bytes: log.len() as u64,
        profile: log.profile(),
        messages: outcome.messages,
        start_ns,
        end_ns,
        duration_s: end_ns.saturating_sub(start_ns) as f64 * 1e-9,
        complete: outcome.complete,
        stopped: outcome.stopped,
        channels,
    })
}

impl fmt::Display for LogInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "file:      {} ({} bytes)",
            self.path.display(),
            self.file_bytes
        )?;
        writeln!(f, "profile:   {}", self.profile.as_deref().unwrap_or("-"))?;
        writeln!(f, "messages:  {}", self.messages)?;
        writeln!(f, "duration:  {:.3} s", self.duration_s)?;
        match (&self.complete, &self.stopped) {
            (true, None) => writeln!(f, "state:     complete")?,
            (_, Some(why)) => writeln!(
                f,
                "state:     cut short ({why}); `comanip mcap recover` makes it whole"
            )?,
            (false, None) => writeln!(f, "state:     no summary; `comanip mcap recover` makes it whole")?,
        }
        let width = self
            .channels
            .iter()
            .map(|c| c.topic.len())
            .max()
            .unwrap_or(5)
            .max(5);
        writeln!(
            f,
            "\n{:<width$}  {:<36} {:>9} {:>10} {:>12}",
            "topic", "type", "messages", "rate Hz", "bytes"
        )?;
        for c in &self.channels {
            writeln!(
                f,
                "{:<width$}  {:<36} {:>9} {:>10.1} {:>12}",
                c.topic, c.type_name, c.messages, c.rate_hz, c.bytes
            )?;
        }
        Ok(())
    }
}

/// What [`recover`] did.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RecoverReport {
    /// The file read.
    pub input: PathBuf,
    /// The file written.
    pub output: PathBuf,
    /// How far reading the input got.
    pub read: ReadOutcome,
    /// What the output holds.
    pub written: RecordingSummary,
    /// The process's peak resident set size when recover finished (`VmHWM`), bytes (0 where unknown).
    pub peak_rss_bytes: u64,
}

impl fmt::Display for RecoverReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "recovered {} messages on {} channels from {} into {}",
            self.written.messages,
            self.written.channels.len(),
            self.input.display(),
            self.output.display()
        )?;
        if let Some(why) = &self.read.stopped {
            writeln!(
                f,
                "input ends in an incomplete record ({why}); everything before it was kept"
            )?;
        }
        writeln!(
            f,
            "peak memory (RSS) {:.1} MiB",
            self.peak_rss_bytes as f64 / 1048576.0
        )
    }
}

/// The default output of `comanip mcap recover IN`: `IN` with `.recovered.mcap` for its extension.
pub fn recovered_path(input: &Path) -> PathBuf {
    input.with_extension("recovered.mcap")
}

/// Largest record (or chunk, compressed or not) [`recover`] accepts, bytes: a length field beyond it is damage,
/// not a record, and reading it would only exhaust memory.
pub const RECOVER_RECORD_LIMIT: usize = 256 << 20;

/// Reads every complete chunk and message of `input` and writes them, with their schemas, channels, sequence
/// numbers and times, into a whole file at `output` (summary, indexes, rosbag2 metadata). `output` is never
/// overwritten: when it exists the file gets a suffix ([`RecoverReport::output`] is the path written).
///
/// It streams: the input is read in pieces and one chunk at a time (each chunk's CRC is checked before any of
/// its messages is taken, so a chunk cut short contributes nothing), and the output's chunks are closed every
/// `chunk_size_bytes`, so memory stays bounded by the largest chunk, whatever the file's size.
pub fn recover(input: &Path, output: &Path) -> Result<RecoverReport, Error> {
    use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
    use std::io::Read;

    if input == output {
        return Err(Error::BadLog {
            path: input.to_owned(),
            reason: "recover needs an output different from its input".into(),
        });
    }
    let mut file = std::fs::File::open(input).map_err(|e| Error::io(input, e))?;
    let mut magic = [0u8; 8];
    let n = read_full(&mut file, &mut magic).map_err(|e| Error::io(input, e))?;
    if n < magic.len() || !magic.starts_with(mcap::MAGIC) {
        return Err(Error::BadLog {
            path: input.to_owned(),
            reason: "not an MCAP file (no magic bytes)".into(),
        });
    }
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECOVER_RECORD_LIMIT),
    );
    let config = Config::default();
    let mut out = Recording::create(output, &config)?;
    let mut schemas: HashMap<u16, (String, String, Vec<u8>)> = HashMap::new();
    let mut channels: HashMap<u16, (String, String, u16)> = HashMap::new();
    let mut index: HashMap<u16, usize> = HashMap::new();
    let mut messages = 0u64;
    let mut complete = false;
    let mut stopped = None;
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(e) => e,
            Err(e) => {
                stopped = Some(e.to_string());
                break;
            }
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let buf = reader.insert(need.min(1 << 20));
                let got = file.read(buf).map_err(|e| Error::io(input, e))?;
                reader.notify_read(got);
            }
            LinearReadEvent::Record { opcode, data } => {
                let record = match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        stopped = Some(e.to_string());
                        break;
                    }
                };
                match record {
                    mcap::records::Record::Schema { header, data } => {
                        schemas.insert(header.id, (header.name, header.encoding, data.into_owned()));
                    }
                    mcap::records::Record::Channel(c) => {
                        channels.insert(c.id, (c.topic, c.message_encoding, c.schema_id));
                    }
                    mcap::records::Record::Message { header, data } => {
                        let i = match index.get(&header.channel_id) {
                            Some(&i) => i,
                            None => {
                                let Some((topic, encoding, schema_id)) = channels.get(&header.channel_id)
                                else {
                                    stopped = Some(format!(
                                        "a message on channel {} that no channel record declares",
                                        header.channel_id
                                    ));
                                    break;
                                };
                                let schema = schemas
                                    .get(schema_id)
                                    .map(|(n, e, d)| (n.as_str(), e.as_str(), d.as_slice()));
                                let i = out.add_foreign_channel(topic, encoding, schema)?;
                                index.insert(header.channel_id, i);
                                i
                            }
                        };
                        out.write_foreign(i, header.sequence, header.log_time, header.publish_time, &data)?;
                        messages += 1;
                    }
                    mcap::records::Record::Footer(_) => complete = true,
                    _ => {}
                }
            }
        }
    }
    let output = out.path().to_owned();
    let written = out.finish()?;
    Ok(RecoverReport {
        input: input.to_owned(),
        output,
        read: ReadOutcome {
            messages,
            complete: complete && stopped.is_none(),
            stopped,
        },
        written,
        peak_rss_bytes: peak_rss_bytes(),
    })
}

/// Reads until `buf` is full or the file ends; returns the bytes read.
fn read_full(file: &mut std::fs::File, buf: &mut [u8]) -> std::io::Result<usize> {
    use std::io::Read;
    let mut n = 0;
    while n < buf.len() {
        match file.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// This process's peak resident set size so far (`VmHWM` in `/proc/self/status`), bytes; 0 where unknown.
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}
