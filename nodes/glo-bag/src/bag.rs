//! A rosbag2 bag on disk: a directory with `metadata.yaml` and one MCAP file
//! (`<dir name>_0.mcap`, as rosbag2 names it) of profile `ros2`: one schema per message type
//! (encoding `ros2msg`, the full definition, see `schema`), one channel per topic (message
//! encoding `cdr`, metadata `offered_qos_profiles` and `topic_type_hash`), messages with
//! `log_time` = receive time and `publish_time` = the writer's source timestamp (ns since the
//! epoch), chunked (zstd by default) with message indexes, chunk indexes, statistics and
//! summary offsets, and the `rosbag2` metadata record (`serialized_metadata`) that rosbag2's
//! MCAP plugin writes.
//!
//! Chunks are closed, and the file flushed, every `chunk_size` bytes of messages and at least
//! every `flush_interval`, so a recorder that is killed loses at most the chunk it was filling:
//! `Bag::open` reads a file without summary or footer up to its last complete record, and
//! `reindex` rewrites such a bag complete (MCAP summary and metadata.yaml).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use mcap::records::MessageHeader;

use crate::metadata::{self, BagMetadata, OfferedQos, TopicInfo};
use crate::schema;

/// How a bag is written.
#[derive(Debug, Clone)]
pub struct WriteOptions {
    /// rosbag2 metadata version, 8 (default; Humble, Iron, Jazzy read it) or 9 (Jazzy's).
    pub version: u32,
    /// Close a chunk once it holds this many bytes of messages.
    pub chunk_size: u64,
    /// Close a chunk at least this often while messages come in (bounds what a crash loses).
    pub flush_interval: Duration,
    /// zstd-compress chunks (rosbag2's MCAP default); else uncompressed.
    pub zstd: bool,
    /// metadata.yaml `custom_data`.
    pub custom_data: BTreeMap<String, String>,
    /// The MCAP file name (default `<dir name>_0.mcap`).
    pub file_name: Option<String>,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions {
            version: metadata::DEFAULT_VERSION,
            chunk_size: 256 * 1024,
            flush_interval: Duration::from_secs(1),
            zstd: true,
            custom_data: BTreeMap::new(),
            file_name: None,
        }
    }
}

struct Channel {
    id: u16,
    info: TopicInfo,
}

/// Writes one bag.
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    mcap: mcap::Writer<BufWriter<File>>,
    channels: Vec<Channel>,
    schemas: BTreeMap<String, u16>,
    opts: WriteOptions,
    pending: u64,
    last_flush: Instant,
    first_ns: Option<u64>,
    last_ns: u64,
    count: u64,
}

/// What a finished bag holds.
#[derive(Debug, Clone)]
pub struct BagSummary {
    pub dir: PathBuf,
    pub mcap: PathBuf,
    pub metadata: BagMetadata,
    pub bytes: u64,
}

impl BagWriter {
    /// Creates the bag directory `dir` (it must not exist, or be empty, as for `ros2 bag
    /// record -o`) and its MCAP file.
    pub fn create(dir: &Path, opts: WriteOptions) -> Result<BagWriter> {
        if !metadata::VERSIONS.contains(&opts.version) {
            bail!(
                "bag version {} is not supported: choose 8 (read by Humble and later) or 9 (Jazzy's)",
                opts.version
            );
        }
        if dir.exists() {
            let non_empty = std::fs::read_dir(dir)
                .with_context(|| format!("reading {}", dir.display()))?
                .next()
                .is_some();
            if non_empty {
                bail!(
                    "{} already exists and is not empty; a bag is written to a new directory",
                    dir.display()
                );
            }
        }
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let base = dir
            .file_name()
            .and_then(|n| n.to_str())
            .filter(|n| !n.is_empty())
            .unwrap_or("bag");
        let file_name = opts
            .file_name
            .clone()
            .unwrap_or_else(|| format!("{base}_0.mcap"));
        let path = dir.join(&file_name);
        let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        let wopts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!("glo-bag {}", env!("CARGO_PKG_VERSION")))
            .compression(opts.zstd.then_some(mcap::Compression::Zstd))
            // Chunks are closed here (`flush`), by size and by time.
            .chunk_size(None)
            .compression_threads(0);
        let mcap = wopts
            .create(BufWriter::new(file))
            .with_context(|| format!("starting the MCAP file {}", path.display()))?;
        Ok(BagWriter {
            dir: dir.to_path_buf(),
            file_name,
            mcap,
            channels: Vec::new(),
            schemas: BTreeMap::new(),
            opts,
            pending: 0,
            last_flush: Instant::now(),
            first_ns: None,
            last_ns: 0,
            count: 0,
        })
    }

    /// The MCAP file being written.
    pub fn mcap_path(&self) -> PathBuf {
        self.dir.join(&self.file_name)
    }

    /// Adds a topic of type `type_name` (`pkg/msg/Name`, a type `schema` knows) with the QoS
    /// profiles its publishers offer; returns its index for `write`.
    pub fn add_topic(&mut self, topic: &str, type_name: &str, qos: &[OfferedQos]) -> Result<usize> {
        if let Some(i) = self.channels.iter().position(|c| c.info.name == topic) {
            bail!(
                "topic {topic} was added twice (as {} and {type_name})",
                self.channels[i].info.type_name
            );
        }
        let schema_id = match self.schemas.get(type_name) {
            Some(&id) => id,
            None => {
                let def = schema::full_definition(type_name)?;
                let id = self
                    .mcap
                    .add_schema(type_name, "ros2msg", def.as_bytes())
                    .with_context(|| format!("adding the schema of {type_name}"))?;
                self.schemas.insert(type_name.to_string(), id);
                id
            }
        };
        let meta: BTreeMap<String, String> = [
            (
                "offered_qos_profiles".to_string(),
                metadata::qos_to_yaml(qos, self.opts.version),
            ),
            ("topic_type_hash".to_string(), String::new()),
        ]
        .into();
        let id = self
            .mcap
            .add_channel(schema_id, topic, "cdr", &meta)
            .with_context(|| format!("adding the channel of {topic}"))?;
        self.channels.push(Channel {
            id,
            info: TopicInfo {
                name: topic.to_string(),
                type_name: type_name.to_string(),
                serialization_format: "cdr".into(),
                offered_qos: qos.to_vec(),
                type_description_hash: String::new(),
                message_count: 0,
            },
        });
        Ok(self.channels.len() - 1)
    }

    /// Writes one message (CDR with its encapsulation header) to topic `topic`.
    pub fn write(
        &mut self,
        topic: usize,
        sequence: u32,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<()> {
        let ch = self
            .channels
            .get_mut(topic)
            .with_context(|| format!("no topic {topic} in this bag"))?;
        self.mcap
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: ch.id,
                    sequence,
                    log_time: log_time_ns,
                    publish_time: publish_time_ns,
                },
                data,
            )
            .with_context(|| format!("writing a message of {}", ch.info.name))?;
        ch.info.message_count += 1;
        self.count += 1;
        self.first_ns = Some(self.first_ns.map_or(log_time_ns, |f| f.min(log_time_ns)));
        self.last_ns = self.last_ns.max(log_time_ns);
        self.pending += data.len() as u64;
        if self.pending >= self.opts.chunk_size {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the open chunk if it is older than the flush interval (call it now and then).
    pub fn tick(&mut self) -> Result<()> {
        if self.pending > 0 && self.last_flush.elapsed() >= self.opts.flush_interval {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the open chunk and pushes everything written so far to the file.
    pub fn flush(&mut self) -> Result<()> {
        self.mcap
            .flush()
            .with_context(|| format!("writing {}", self.mcap_path().display()))?;
        self.pending = 0;
        self.last_flush = Instant::now();
        Ok(())
    }

    /// The metadata of what has been written so far.
    pub fn metadata(&self) -> BagMetadata {
        let first = self.first_ns.unwrap_or(0);
        BagMetadata {
            version: self.opts.version,
            storage_identifier: "mcap".into(),
            starting_time_ns: first,
            duration_ns: self.last_ns.saturating_sub(first),
            message_count: self.count,
            topics: self.channels.iter().map(|c| c.info.clone()).collect(),
            relative_file_paths: vec![self.file_name.clone()],
            custom_data: self.opts.custom_data.clone(),
            ros_distro: metadata::ROS_DISTRO.into(),
        }
    }

    /// Finishes the MCAP file (the `rosbag2` metadata record, summary, indexes, footer) and
    /// writes metadata.yaml.
    pub fn finish(mut self) -> Result<BagSummary> {
        let meta = self.metadata();
        let yaml = meta.to_yaml()?;
        let path = self.mcap_path();
        self.mcap
            .write_metadata(&mcap::records::Metadata {
                name: "rosbag2".into(),
                metadata: [("serialized_metadata".to_string(), yaml.clone())].into(),
            })
            .with_context(|| format!("writing {}", path.display()))?;
        self.mcap
            .finish()
            .with_context(|| format!("finishing {}", path.display()))?;
        let mut file = self.mcap.into_inner();
        file.flush()
            .with_context(|| format!("writing {}", path.display()))?;
        drop(file);
        let yaml_path = self.dir.join("metadata.yaml");
        let tmp = self.dir.join("metadata.yaml.tmp");
        std::fs::write(&tmp, &yaml).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &yaml_path)
            .with_context(|| format!("writing {}", yaml_path.display()))?;
        let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        Ok(BagSummary {
            dir: self.dir,
            mcap: path,
            metadata: meta,
            bytes,
        })
    }
}

/// One channel (topic) of an MCAP file.
#[derive(Debug, Clone)]
pub struct ChannelInfo {
    pub id: u16,
    pub topic: String,
    /// The schema name, `pkg/msg/Name`.
    pub type_name: String,
    pub schema_encoding: String,
    pub schema: String,
    pub message_encoding: String,
    pub offered_qos: Vec<OfferedQos>,
}

/// One stored message.
#[derive(Debug, Clone)]
pub struct BagMessage {
    pub channel: u16,
    pub sequence: u32,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub data: Vec<u8>,
}

/// A bag read into memory.
#[derive(Debug, Clone)]
pub struct Bag {
    /// The bag directory (None when an MCAP file was opened directly).
    pub dir: Option<PathBuf>,
    pub mcap: PathBuf,
    /// metadata.yaml, when present.
    pub metadata: Option<BagMetadata>,
    pub channels: BTreeMap<u16, ChannelInfo>,
    /// In file order.
    pub messages: Vec<BagMessage>,
    /// Why reading stopped before the end, for a file without summary and footer (a recorder
    /// that was killed): the messages are those of its complete chunks.
    pub truncated: Option<String>,
}

impl Bag {
    /// Opens a bag directory (metadata.yaml optional) or an MCAP file.
    pub fn open(path: &Path) -> Result<Bag> {
        if !path.exists() {
            bail!(
                "{} does not exist (expected a bag directory or an .mcap file)",
                path.display()
            );
        }
        let (dir, mcap_path, meta) = if path.is_dir() {
            let yaml = path.join("metadata.yaml");
            let meta = if yaml.is_file() {
                Some(BagMetadata::read(&yaml)?)
            } else {
                None
            };
            let mcap_path =
                match &meta {
                    Some(m) => {
                        if m.storage_identifier != "mcap" {
                            bail!(
                                "{}: storage `{}` is not supported (GLo reads MCAP bags)",
                                yaml.display(),
                                m.storage_identifier
                            );
                        }
                        match m.relative_file_paths.as_slice() {
                            [one] => path.join(Path::new(one).file_name().with_context(|| {
                                format!("{}: file path `{one}`", yaml.display())
                            })?),
                            other => bail!(
                                "{}: {} storage files; GLo reads bags of one file",
                                yaml.display(),
                                other.len()
                            ),
                        }
                    }
                    None => single_mcap(path)?,
                };
            (Some(path.to_path_buf()), mcap_path, meta)
        } else {
            (None, path.to_path_buf(), None)
        };
        let (channels, messages, truncated) = read_mcap(&mcap_path)?;
        Ok(Bag {
            dir,
            mcap: mcap_path,
            metadata: meta,
            channels,
            messages,
            truncated,
        })
    }

    /// Reads an MCAP file's bytes exactly as `Bag::open` reads the file (the fuzz targets'
    /// entry point, `fuzz/`); `path` names it in errors and becomes `Bag::mcap`.
    pub fn from_mcap_bytes(buf: &[u8], path: &Path) -> Result<Bag> {
        let (channels, messages, truncated) = read_mcap_bytes(buf, path)?;
        Ok(Bag {
            dir: None,
            mcap: path.to_path_buf(),
            metadata: None,
            channels,
            messages,
            truncated,
        })
    }

    /// The channel of `topic`.
    pub fn channel(&self, topic: &str) -> Option<&ChannelInfo> {
        self.channels.values().find(|c| c.topic == topic)
    }

    /// The messages of `topic`, in file order.
    pub fn messages_of<'a>(&'a self, topic: &str) -> impl Iterator<Item = &'a BagMessage> + 'a {
        let id = self.channel(topic).map(|c| c.id);
        self.messages.iter().filter(move |m| Some(m.channel) == id)
    }

    /// metadata.yaml's `custom_data` value of `key`.
    pub fn custom(&self, key: &str) -> Option<&str> {
        self.metadata
            .as_ref()
            .and_then(|m| m.custom_data.get(key))
            .map(String::as_str)
    }
}

fn single_mcap(dir: &Path) -> Result<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    found.sort();
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => bail!(
            "{} is no bag: it has neither metadata.yaml nor an .mcap file",
            dir.display()
        ),
        n => bail!(
            "{} has no metadata.yaml and {n} .mcap files; open one of them directly",
            dir.display()
        ),
    }
}

/// The largest uncompressed chunk `Bag::open` accepts, in bytes (1 GiB). rosbag2 closes chunks
/// at 768 KiB by default and `glo record` at 256 KiB, so only a damaged or hostile file declares
/// more; the check runs before anything is decompressed, and decompression then grows its buffer
/// with the bytes it actually produces, never to the declared size at once.
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// MCAP record opcodes (MCAP specification, "Records").
mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const DATA_END: u8 = 0x0F;
}

/// A bounds-checked little-endian reader over one record's body; every length it is given is
/// checked against the bytes present before anything is sliced or allocated.
struct Fields<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Fields<'a> {
    fn new(buf: &'a [u8]) -> Self {
        Fields { buf, pos: 0 }
    }

    fn bytes(&mut self, n: u64, what: &str) -> std::result::Result<&'a [u8], String> {
        let left = (self.buf.len() - self.pos) as u64;
        if n > left {
            return Err(format!(
                "{what} declares {n} bytes at byte {} of its record, but only {left} remain",
                self.pos
            ));
        }
        let s = &self.buf[self.pos..self.pos + n as usize];
        self.pos += n as usize;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, what: &str) -> std::result::Result<[u8; N], String> {
        Ok(self.bytes(N as u64, what)?.try_into().expect("N bytes"))
    }

    fn u16(&mut self, what: &str) -> std::result::Result<u16, String> {
        self.array(what).map(u16::from_le_bytes)
    }

    fn u32(&mut self, what: &str) -> std::result::Result<u32, String> {
        self.array(what).map(u32::from_le_bytes)
    }

    fn u64(&mut self, what: &str) -> std::result::Result<u64, String> {
        self.array(what).map(u64::from_le_bytes)
    }

    fn string(&mut self, what: &str) -> std::result::Result<String, String> {
        let n = self.u32(what)?;
        let b = self.bytes(u64::from(n), what)?;
        String::from_utf8(b.to_vec()).map_err(|_| format!("{what} is not UTF-8"))
    }

    fn string_map(&mut self, what: &str) -> std::result::Result<BTreeMap<String, String>, String> {
        let n = self.u32(what)?;
        let mut inner = Fields::new(self.bytes(u64::from(n), what)?);
        let mut map = BTreeMap::new();
        while inner.pos < inner.buf.len() {
            let k = inner.string(what)?;
            let v = inner.string(what)?;
            map.insert(k, v);
        }
        Ok(map)
    }

    fn rest(&mut self) -> &'a [u8] {
        let s = &self.buf[self.pos..];
        self.pos = self.buf.len();
        s
    }
}

/// A schema record: name, encoding, text.
struct SchemaRec {
    name: String,
    encoding: String,
    data: String,
}

/// What the records read so far define.
#[derive(Default)]
struct Records {
    schemas: BTreeMap<u16, SchemaRec>,
    channels: BTreeMap<u16, ChannelInfo>,
    messages: Vec<BagMessage>,
}

impl Records {
    /// Takes one record (opcode `op`, body `body`) of the data section or of a chunk; `path`
    /// names the file in errors. Returns false at the end of the data section.
    fn take(&mut self, op: u8, body: &[u8], path: &Path) -> std::result::Result<bool, String> {
        let mut f = Fields::new(body);
        match op {
            op::SCHEMA => {
                let id = f.u16("the schema id")?;
                let name = f.string("the schema name")?;
                let encoding = f.string("the schema encoding")?;
                let n = f.u32("the schema data")?;
                let data = f.bytes(u64::from(n), "the schema data")?;
                if id == 0 {
                    return Err("a schema record has id 0, which MCAP reserves".into());
                }
                self.schemas.insert(
                    id,
                    SchemaRec {
                        name,
                        encoding,
                        data: String::from_utf8_lossy(data).into_owned(),
                    },
                );
            }
            op::CHANNEL => {
                let id = f.u16("the channel id")?;
                let schema_id = f.u16("the channel's schema id")?;
                let topic = f.string("the channel topic")?;
                let message_encoding = f.string("the channel's message encoding")?;
                let meta = f.string_map("the channel metadata")?;
                let (type_name, schema_encoding, schema) = match schema_id {
                    0 => (String::new(), String::new(), String::new()),
                    s => match self.schemas.get(&s) {
                        Some(s) => (s.name.clone(), s.encoding.clone(), s.data.clone()),
                        None => {
                            return Err(format!(
                                "channel {id} ({topic}) refers to schema {s}, which no earlier \
                                 record defines"
                            ))
                        }
                    },
                };
                let offered_qos = match meta.get("offered_qos_profiles") {
                    Some(t) => metadata::qos_from_yaml(t)
                        .map_err(|e| format!("{}: channel {topic}: {e:#}", path.display()))?,
                    None => Vec::new(),
                };
                self.channels.entry(id).or_insert(ChannelInfo {
                    id,
                    topic,
                    type_name,
                    schema_encoding,
                    schema,
                    message_encoding,
                    offered_qos,
                });
            }
            op::MESSAGE => {
                let channel = f.u16("the message's channel id")?;
                let sequence = f.u32("the message sequence")?;
                let log_time_ns = f.u64("the message log time")?;
                let publish_time_ns = f.u64("the message publish time")?;
                if !self.channels.contains_key(&channel) {
                    return Err(format!(
                        "a message refers to channel {channel}, which no earlier record defines"
                    ));
                }
                self.messages.push(BagMessage {
                    channel,
                    sequence,
                    log_time_ns,
                    publish_time_ns,
                    data: f.rest().to_vec(),
                });
            }
            op::DATA_END | op::FOOTER => return Ok(false),
            // Indexes, statistics, attachments, metadata and unknown records: skipped, as the
            // MCAP specification asks of readers.
            _ => {}
        }
        Ok(true)
    }
}

/// The records of `buf` (MCAP framing: opcode u8, length u64, body), from `start`: calls `each`
/// with each record's offset in `buf`, opcode and body, until `each` returns false or `buf`
/// ends. A record that runs past the end is an error naming its offset.
fn walk(
    buf: &[u8],
    start: usize,
    mut each: impl FnMut(usize, u8, &[u8]) -> std::result::Result<bool, String>,
) -> std::result::Result<(), String> {
    let mut pos = start;
    while pos < buf.len() {
        let Some(head) = buf.get(pos..pos + 9) else {
            return Err(format!(
                "offset {pos}: a record header needs 9 bytes, {} remain",
                buf.len() - pos
            ));
        };
        let op = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        let left = (buf.len() - pos - 9) as u64;
        if len > left {
            return Err(format!(
                "offset {pos}: record 0x{op:02x} declares {len} bytes, {left} remain"
            ));
        }
        let body = &buf[pos + 9..pos + 9 + len as usize];
        if !each(pos, op, body).map_err(|e| format!("offset {pos}: {e}"))? {
            return Ok(());
        }
        pos += 9 + len as usize;
    }
    Ok(())
}

/// Decompresses a chunk's records (declared `uncompressed` bytes, CRC `crc` unless 0), growing
/// the buffer only with the bytes actually produced.
fn chunk_records(
    compression: &str,
    data: &[u8],
    uncompressed: u64,
    crc: u32,
) -> std::result::Result<Vec<u8>, String> {
    if uncompressed > MAX_CHUNK_BYTES {
        return Err(format!(
            "the chunk declares {uncompressed} uncompressed bytes, more than the {MAX_CHUNK_BYTES} \
             a chunk may hold (glo_bag::bag::MAX_CHUNK_BYTES)"
        ));
    }
    let out = match compression {
        "" => {
            if data.len() as u64 != uncompressed {
                return Err(format!(
                    "the uncompressed chunk holds {} bytes but declares {uncompressed}",
                    data.len()
                ));
            }
            data.to_vec()
        }
        "zstd" => {
            use std::io::Read as _;
            let dec = zstd::stream::read::Decoder::with_buffer(data)
                .map_err(|e| format!("starting zstd: {e}"))?;
            let mut out = Vec::new();
            // One byte more than declared, to tell an overlong chunk from an exact one.
            dec.take(uncompressed + 1)
                .read_to_end(&mut out)
                .map_err(|e| format!("the zstd chunk does not decompress: {e}"))?;
            if out.len() as u64 != uncompressed {
                return Err(format!(
                    "the zstd chunk decompresses to {}{} bytes but declares {uncompressed}",
                    if out.len() as u64 > uncompressed {
                        "more than "
                    } else {
                        ""
                    },
                    out.len().min(uncompressed as usize)
                ));
            }
            out
        }
        other => {
            return Err(format!(
                "the chunk's compression `{other}` is not supported (zstd or none)"
            ))
        }
    };
    if crc != 0 {
        let got = crc32fast::hash(&out);
        if got != crc {
            return Err(format!(
                "the chunk's CRC is {got:08x}, its record says {crc:08x} (the chunk is damaged)"
            ));
        }
    }
    Ok(out)
}

/// The profile of the MCAP header record that follows the magic.
fn header_profile(buf: &[u8]) -> Option<String> {
    let mut profile = None;
    let _ = walk(buf, 8, |_, op, body| {
        if op == op::HEADER {
            profile = Fields::new(body).string("the profile").ok();
        }
        Ok(false)
    });
    profile
}

type Read = (BTreeMap<u16, ChannelInfo>, Vec<BagMessage>, Option<String>);

/// Reads every message of an MCAP file; a file without footer is read up to its last complete
/// record (what a killed writer leaves), any other damage is an error naming the file and the
/// offset of the damaged record. Every length in the file is checked against the bytes present
/// (and a chunk's uncompressed size against `MAX_CHUNK_BYTES`) before anything is allocated.
fn read_mcap(path: &Path) -> Result<Read> {
    let buf = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    read_mcap_bytes(&buf, path)
}

/// `read_mcap` of the file's bytes `buf`; `path` names the file in errors.
fn read_mcap_bytes(buf: &[u8], path: &Path) -> Result<Read> {
    let what = |e: String| format!("{} is not a readable MCAP file: {e}", path.display());
    if buf.len() < 8 || &buf[..8] != mcap::MAGIC {
        bail!(what("it does not start with the MCAP magic".into()));
    }
    match header_profile(buf).as_deref() {
        Some("ros2") => {}
        Some(p) => bail!(what(format!(
            "its profile is `{p}`, not `ros2` (it is no rosbag2 file)"
        ))),
        None => bail!(what("it has no header record after the magic".into())),
    }
    let complete = buf.len() >= 16 && &buf[buf.len() - 8..] == mcap::MAGIC;
    let data = if complete { &buf[..buf.len() - 8] } else { buf };
    let mut recs = Records::default();
    let walked = walk(data, 8, |_, op, body| {
        if op != op::CHUNK {
            return recs.take(op, body, path);
        }
        let mut f = Fields::new(body);
        let _start = f.u64("the chunk's start time")?;
        let _end = f.u64("the chunk's end time")?;
        let uncompressed = f.u64("the chunk's uncompressed size")?;
        let crc = f.u32("the chunk's CRC")?;
        let compression = f.string("the chunk's compression")?;
        let n = f.u64("the chunk's records")?;
        let compressed = f.bytes(n, "the chunk's records")?;
        let inner = chunk_records(&compression, compressed, uncompressed, crc)?;
        // A chunk counts whole or not at all.
        let before = recs.messages.len();
        walk(&inner, 0, |_, op, body| recs.take(op, body, path)).map_err(|e| {
            recs.messages.truncate(before);
            format!("in the chunk's records, {e}")
        })?;
        Ok(true)
    });
    let truncated = match walked {
        Ok(()) if complete => None,
        Ok(()) => Some(format!(
            "{} ends without its summary and footer (was its writer killed?); read {} messages",
            path.display(),
            recs.messages.len()
        )),
        Err(e) if complete => bail!(what(e)),
        Err(e) => Some(format!(
            "{} ends without its summary and footer (was its writer killed?); read up to its \
             last complete chunk, {} messages ({e})",
            path.display(),
            recs.messages.len()
        )),
    };
    Ok((recs.channels, recs.messages, truncated))
}

/// What `reindex` did.
#[derive(Debug, Clone)]
pub struct Reindexed {
    pub summary: BagSummary,
    /// Where the damaged MCAP file was kept (None when it was complete and left as it was).
    pub kept_original: Option<PathBuf>,
    pub messages: u64,
}

/// Makes `dir` a complete bag again: a truncated MCAP file (a killed recorder's) is rewritten
/// with its recovered messages, summary and indexes (the damaged file is kept beside it as
/// `NAME.mcap.truncated`), and metadata.yaml is rebuilt from the MCAP file (as `ros2 bag
/// reindex` does), with metadata version `version`.
pub fn reindex(dir: &Path, version: u32) -> Result<Reindexed> {
    if !dir.is_dir() {
        bail!("{} is not a bag directory", dir.display());
    }
    let mcap_path = single_mcap(dir)?;
    let old_meta = dir.join("metadata.yaml");
    let custom_data = old_meta
        .is_file()
        .then(|| BagMetadata::read(&old_meta).ok())
        .flatten()
        .map(|m| m.custom_data)
        .unwrap_or_default();
    let (channels, messages, truncated) = read_mcap(&mcap_path)?;
    let file_name = mcap_path
        .file_name()
        .and_then(|n| n.to_str())
        .context("the MCAP file name")?
        .to_string();
    let tmp_dir = dir.join(".reindex");
    if tmp_dir.exists() {
        std::fs::remove_dir_all(&tmp_dir)
            .with_context(|| format!("removing {}", tmp_dir.display()))?;
    }
    let mut w = BagWriter::create(
        &tmp_dir,
        WriteOptions {
            version,
            custom_data,
            file_name: Some(file_name.clone()),
            ..WriteOptions::default()
        },
    )?;
    let mut index = BTreeMap::new();
    for c in channels.values() {
        if c.schema_encoding != "ros2msg" || c.message_encoding != "cdr" {
            bail!(
                "{}: channel {} has schema encoding `{}` and message encoding `{}`; GLo \
                 reindexes ros2msg/cdr bags only",
                mcap_path.display(),
                c.topic,
                c.schema_encoding,
                c.message_encoding
            );
        }
        let i = w
            .add_topic(&c.topic, &c.type_name, &c.offered_qos)
            .with_context(|| format!("{}: channel {}", mcap_path.display(), c.topic))?;
        index.insert(c.id, i);
    }
    for m in &messages {
        w.write(
            index[&m.channel],
            m.sequence,
            m.log_time_ns,
            m.publish_time_ns,
            &m.data,
        )?;
    }
    let mut summary = w.finish()?;
    let kept = if truncated.is_some() {
        let keep = dir.join(format!("{file_name}.truncated"));
        std::fs::rename(&mcap_path, &keep)
            .with_context(|| format!("moving {} aside", mcap_path.display()))?;
        std::fs::rename(&summary.mcap, &mcap_path)
            .with_context(|| format!("writing {}", mcap_path.display()))?;
        Some(keep)
    } else {
        None
    };
    let yaml = dir.join("metadata.yaml");
    std::fs::rename(tmp_dir.join("metadata.yaml"), &yaml)
        .with_context(|| format!("writing {}", yaml.display()))?;
    std::fs::remove_dir_all(&tmp_dir).with_context(|| format!("removing {}", tmp_dir.display()))?;
    summary.dir = dir.to_path_buf();
    summary.mcap = mcap_path;
    Ok(Reindexed {
        summary,
        kept_original: kept,
        messages: messages.len() as u64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::{to_cdr, Decoded, MsgType};
    use glo_msgs::builtin_interfaces::Time;
    use glo_msgs::glo_msgs::LoraConfig;
    use glo_msgs::rosgraph_msgs::Clock;
    use glo_ros::qos;

    fn write_sample(dir: &Path, n: u32, opts: WriteOptions) -> BagWriter {
        let mut w = BagWriter::create(dir, opts).unwrap();
        let clock = w
            .add_topic(
                "/clock",
                "rosgraph_msgs/msg/Clock",
                &[OfferedQos::from_profile(&qos::clock())],
            )
            .unwrap();
        let lora = w
            .add_topic(
                "/uav0/lora_config",
                "glo_msgs/msg/LoraConfig",
                &[OfferedQos::from_profile(&qos::step(n as usize))],
            )
            .unwrap();
        for t in 0..n {
            let ns = 1_000_000_000 + u64::from(t) * 500_000_000;
            let c = to_cdr(&Clock {
                clock: Time {
                    sec: t as i32,
                    nanosec: 0,
                },
            })
            .unwrap();
            w.write(clock, t, ns, ns - 10, &c).unwrap();
            let l = to_cdr(&LoraConfig {
                step: t,
                spreading_factor: 7 + (t % 6) as u8,
                tx_power_dbm: 14.0,
                ..Default::default()
            })
            .unwrap();
            w.write(lora, t, ns + 1, ns - 5, &l).unwrap();
        }
        w
    }

    #[test]
    fn a_written_bag_reads_back() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("mission");
        let s = write_sample(&dir, 50, WriteOptions::default())
            .finish()
            .unwrap();
        assert_eq!(s.mcap, dir.join("mission_0.mcap"));
        let bag = Bag::open(&dir).unwrap();
        assert!(bag.truncated.is_none());
        let meta = bag.metadata.as_ref().unwrap();
        assert_eq!((meta.version, meta.message_count), (8, 100));
        assert_eq!(meta.topics[1].message_count, 50);
        assert_eq!(meta.starting_time_ns, 1_000_000_000);
        assert_eq!(meta.duration_ns, 49 * 500_000_000 + 1);
        let ch = bag.channel("/uav0/lora_config").unwrap();
        assert_eq!(ch.type_name, "glo_msgs/msg/LoraConfig");
        assert_eq!(ch.schema_encoding, "ros2msg");
        assert_eq!(
            ch.schema,
            schema::full_definition("glo_msgs/msg/LoraConfig").unwrap()
        );
        assert_eq!(ch.offered_qos, meta.topics[1].offered_qos);
        let lora: Vec<_> = bag.messages_of("/uav0/lora_config").collect();
        assert_eq!(lora.len(), 50);
        assert_eq!(lora[3].publish_time_ns, 1_000_000_000 + 3 * 500_000_000 - 5);
        match MsgType::LoraConfig.decode(&lora[7].data).unwrap() {
            Decoded::LoraConfig(l) => assert_eq!((l.step, l.spreading_factor), (7, 8)),
            other => panic!("{other:?}"),
        }
        // The summary holds the statistics and one chunk index per chunk.
        let buf = std::fs::read(&s.mcap).unwrap();
        let sum = mcap::Summary::read(&buf).unwrap().unwrap();
        assert_eq!(sum.stats.unwrap().message_count, 100);
        assert!(!sum.chunk_indexes.is_empty());
        assert!(BagWriter::create(&dir, WriteOptions::default()).is_err());
    }

    #[test]
    fn a_killed_writer_leaves_its_complete_chunks_and_reindex_repairs_it() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("killed");
        // Small chunks: several are complete when the writer "dies": it is never finished (what
        // it had not flushed is lost), and its file is cut 100 bytes short besides.
        let opts = WriteOptions {
            chunk_size: 512,
            ..WriteOptions::default()
        };
        let w = write_sample(&dir, 40, opts);
        let mcap_path = w.mcap_path();
        std::mem::forget(w);
        let full = std::fs::read(&mcap_path).unwrap();
        std::fs::write(&mcap_path, &full[..full.len() - 100]).unwrap();
        let bag = Bag::open(&dir).unwrap();
        assert!(bag.metadata.is_none());
        let why = bag.truncated.clone().unwrap();
        assert!(why.contains("killed_0.mcap"), "{why}");
        let n = bag.messages.len();
        assert!(n > 10 && n < 80, "{n} messages recovered");
        // The recovered messages are the first n written, unchanged.
        let clock: Vec<u64> = bag.messages_of("/clock").map(|m| m.log_time_ns).collect();
        for (t, ns) in clock.iter().enumerate() {
            assert_eq!(*ns, 1_000_000_000 + t as u64 * 500_000_000);
        }
        let r = reindex(&dir, 9).unwrap();
        assert_eq!(r.messages, n as u64);
        assert!(r
            .kept_original
            .unwrap()
            .ends_with("killed_0.mcap.truncated"));
        let fixed = Bag::open(&dir).unwrap();
        assert!(fixed.truncated.is_none());
        let meta = fixed.metadata.unwrap();
        assert_eq!((meta.version, meta.message_count), (9, n as u64));
        assert_eq!(fixed.messages.len(), n);
    }

    /// The offset of the first record with opcode `op` after the magic.
    fn first_record(buf: &[u8], op: u8) -> usize {
        let mut pos = 8;
        while buf[pos] != op {
            pos += 9 + u64::from_le_bytes(buf[pos + 1..pos + 9].try_into().unwrap()) as usize;
        }
        pos
    }

    #[test]
    fn a_chunk_declaring_a_huge_size_is_refused_before_any_allocation() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("huge");
        let s = write_sample(&dir, 30, WriteOptions::default())
            .finish()
            .unwrap();
        let mut buf = std::fs::read(&s.mcap).unwrap();
        let chunk = first_record(&buf, op::CHUNK);
        // The uncompressed size follows the op, the length and the two times.
        let at = chunk + 9 + 16;
        buf[at..at + 8].copy_from_slice(&400_000_000_000_000_000u64.to_le_bytes());
        std::fs::write(&s.mcap, &buf).unwrap();
        let e = format!("{:#}", Bag::open(&dir).unwrap_err());
        assert!(
            e.contains("huge_0.mcap")
                && e.contains(&format!("offset {chunk}"))
                && e.contains("400000000000000000"),
            "{e}"
        );
        let e = format!("{:#}", reindex(&dir, 8).unwrap_err());
        assert!(e.contains("huge_0.mcap"), "{e}");
        // Without its footer (a killed writer's file) the same chunk ends what is read.
        std::fs::write(&s.mcap, &buf[..buf.len() - 50]).unwrap();
        let bag = Bag::open(&dir).unwrap();
        let why = bag.truncated.unwrap();
        assert!(why.contains(&format!("offset {chunk}")), "{why}");
        // An uncompressed chunk must hold exactly what it declares.
        let dir = tmp.path().join("plain");
        let opts = WriteOptions {
            zstd: false,
            ..WriteOptions::default()
        };
        let s = write_sample(&dir, 30, opts).finish().unwrap();
        let mut buf = std::fs::read(&s.mcap).unwrap();
        let at = first_record(&buf, op::CHUNK) + 9 + 16;
        buf[at..at + 8].copy_from_slice(&(1u64 << 40).to_le_bytes());
        std::fs::write(&s.mcap, &buf).unwrap();
        let e = format!("{:#}", Bag::open(&dir).unwrap_err());
        assert!(
            e.contains("plain_0.mcap") && e.contains("1099511627776"),
            "{e}"
        );
    }

    #[test]
    fn corrupted_copies_of_a_bag_are_refused_or_read_never_a_crash() {
        let tmp = tempfile::tempdir().unwrap();
        let opts = WriteOptions {
            chunk_size: 1024,
            ..WriteOptions::default()
        };
        let s = write_sample(&tmp.path().join("good"), 120, opts)
            .finish()
            .unwrap();
        let good = std::fs::read(&s.mcap).unwrap();
        // 120 damaged copies: 8 bytes at a spread of offsets set to all ones (the largest
        // lengths and sizes), to a large length, or flipped; with and without the footer.
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        for k in 0..120 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let mut buf = good.clone();
            let at = 8 + (x as usize) % (buf.len() - 16);
            let patch: [u8; 8] = match k % 3 {
                0 => [0xff; 8],
                1 => (1u64 << 58).to_le_bytes(),
                _ => {
                    let mut b: [u8; 8] = buf[at..at + 8].try_into().unwrap();
                    b.iter_mut().for_each(|v| *v = !*v);
                    b
                }
            };
            buf[at..at + 8].copy_from_slice(&patch);
            if k % 4 == 0 {
                buf.truncate(buf.len() - 40);
            }
            let dir = tmp.path().join(format!("bad{k}"));
            std::fs::create_dir(&dir).unwrap();
            let file = dir.join(format!("bad{k}_0.mcap"));
            std::fs::write(&file, &buf).unwrap();
            let name = file.file_name().unwrap().to_str().unwrap().to_string();
            match Bag::open(&file) {
                Ok(b) => assert!(b.messages.len() <= 240),
                Err(e) => {
                    let e = format!("{e:#}");
                    assert!(e.contains(&name), "copy {k} (offset {at}): {e}");
                }
            }
            if let Err(e) = reindex(&dir, 8) {
                let e = format!("{e:#}");
                assert!(e.contains(&name), "reindex of copy {k} (offset {at}): {e}");
            }
        }
    }

    #[test]
    fn damaged_files_are_refused_with_the_file_named() {
        let tmp = tempfile::tempdir().unwrap();
        let e = Bag::open(&tmp.path().join("nope")).unwrap_err().to_string();
        assert!(e.contains("nope") && e.contains("does not exist"), "{e}");
        let e = Bag::open(tmp.path()).unwrap_err().to_string();
        assert!(e.contains("neither metadata.yaml nor an .mcap file"), "{e}");
        let junk = tmp.path().join("junk.mcap");
        std::fs::write(&junk, b"not an mcap file at all").unwrap();
        let e = Bag::open(&junk).unwrap_err().to_string();
        assert!(e.contains("junk.mcap") && e.contains("magic"), "{e}");
        // A complete file with a flipped byte in a chunk fails its CRC.
        let dir = tmp.path().join("flipped");
        let s = write_sample(&dir, 20, WriteOptions::default())
            .finish()
            .unwrap();
        let mut buf = std::fs::read(&s.mcap).unwrap();
        buf[200] ^= 0xff;
        std::fs::write(&s.mcap, &buf).unwrap();
        let e = format!("{:#}", Bag::open(&dir).unwrap_err());
        assert!(e.contains("flipped_0.mcap"), "{e}");
    }
}
