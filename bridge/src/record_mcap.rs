//! A recording as MCAP (`--record FILE.mcap`): the same content as a `.pidarec`, in the container
//! robotics tools open, and read back by [`crate::record::Recording::load`] like a `.pidarec`.
//!
//! Layout: a metadata record `pidarec.header` (`{"json": <the .pidarec header line>}`), one channel per
//! step key, topic `pida/<run>/<r|y|xhat|u>`, message encoding `json` without a schema (the messages are
//! those of docs/protocol.md, exactly as they travelled, binary ones in their JSON form), log and
//! publish time = k·h in ns (k is read back from it), and at the end a metadata record `pidarec.end`
//! (`{"json": <the end line's object>}`); zstd chunks. A file whose writer was interrupted lacks its
//! summary, and is refused with that reason.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::BridgeError;
use crate::protocol::Channel;
use crate::record::{End, Header};

/// MCAP's magic bytes, which tell an MCAP recording from a `.pidarec`.
pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// The largest MCAP recording read (it is read whole): a 60 s run with every message is ~40 MB.
pub const MAX_BYTES: u64 = 2 << 30;

const CHANNELS: [Channel; 4] = [
    Channel::Reference,
    Channel::Measurement,
    Channel::Estimate,
    Channel::Control,
];

fn err(path: &str, e: impl std::fmt::Display) -> BridgeError {
    BridgeError::Config(format!("{path}: {e}"))
}

/// The ns of one period.
fn period_ns(header: &Header) -> u64 {
    (header.setup.scenario.period * 1e9).round() as u64
}

/// Writes the MCAP form of a recording.
pub struct McapRecorder {
    w: mcap::Writer<BufWriter<File>>,
    ids: [u16; 4],
    period_ns: u64,
    seq: u32,
}

impl McapRecorder {
    /// Creates `path` and writes the header.
    pub fn create(path: &Path, header: &Header) -> Result<Self, BridgeError> {
        let p = path.display().to_string();
        let f = File::create(path).map_err(|e| err(&p, e))?;
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("pida-cosim ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(f))
            .map_err(|e| err(&p, e))?;
        let json = serde_json::to_string(header).map_err(|e| BridgeError::Encode(e.to_string()))?;
        w.write_metadata(&mcap::records::Metadata {
            name: "pidarec.header".into(),
            metadata: BTreeMap::from([("json".to_owned(), json)]),
        })
        .map_err(|e| err(&p, e))?;
        let mut ids = [0; 4];
        for (id, c) in ids.iter_mut().zip(CHANNELS) {
            let topic = format!("pida/{}/{}", header.run, c.suffix());
            *id = w
                .add_channel(0, &topic, "json", &BTreeMap::new())
                .map_err(|e| err(&p, e))?;
        }
        Ok(Self {
            w,
            ids,
            period_ns: period_ns(header),
            seq: 0,
        })
    }

    /// Appends the JSON message of step `k` on `key`.
    pub fn message(&mut self, k: u64, key: Channel, json: &[u8]) -> std::io::Result<()> {
        let i = CHANNELS.iter().position(|c| *c == key).unwrap_or(0);
        let t = k.saturating_mul(self.period_ns);
        let header = mcap::records::MessageHeader {
            channel_id: self.ids[i],
            sequence: self.seq,
            log_time: t,
            publish_time: t,
        };
        self.seq = self.seq.wrapping_add(1);
        self.w
            .write_to_known_channel(&header, json)
            .map_err(std::io::Error::other)
    }

    /// Writes the end record and completes the file.
    pub fn finish(mut self, end: &End) -> std::io::Result<()> {
        let json = serde_json::to_string(end).map_err(std::io::Error::other)?;
        self.w
            .write_metadata(&mcap::records::Metadata {
                name: "pidarec.end".into(),
                metadata: BTreeMap::from([("json".to_owned(), json)]),
            })
            .map_err(std::io::Error::other)?;
        self.w.finish().map_err(std::io::Error::other)?;
        std::io::Write::flush(&mut self.w.into_inner())
    }
}

/// What an MCAP recording holds: header, messages (k, channel, JSON) in file order, end.
pub type Loaded = (Header, Vec<(u64, Channel, Vec<u8>)>, Option<End>);

/// Reads an MCAP recording (every check of a `.pidarec` applies: the header's format and version,
/// the setup, every step within the run, every message JSON).
pub fn load(path: &Path) -> Result<Loaded, BridgeError> {
    let p = path.display().to_string();
    let len = std::fs::metadata(path).map_err(|e| err(&p, e))?.len();
    if len > MAX_BYTES {
        return Err(err(
            &p,
            format!("{len} bytes: an MCAP recording is read whole, at most {MAX_BYTES}"),
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| err(&p, e))?;
    let summary = mcap::Summary::read(&bytes)
        .map_err(|e| {
            err(
                &p,
                format!("not a complete MCAP file ({e}); an interrupted writer leaves no summary"),
            )
        })?
        .ok_or_else(|| {
            err(
                &p,
                "an MCAP file without its summary (the writer was interrupted)",
            )
        })?;
    let mut header = None;
    let mut end = None;
    for rec in mcap::read::LinearReader::new(&bytes).map_err(|e| err(&p, e))? {
        if let mcap::records::Record::Metadata(m) = rec.map_err(|e| err(&p, e))? {
            let json = m.metadata.get("json").cloned().unwrap_or_default();
            match m.name.as_str() {
                "pidarec.header" => {
                    header = Some(crate::record::parse_header(&json).map_err(|e| err(&p, e))?)
                }
                "pidarec.end" => {
                    end = Some(
                        serde_json::from_str::<End>(&json)
                            .map_err(|e| err(&p, format!("pidarec.end: {e}")))?,
                    )
                }
                _ => {}
            }
        }
    }
    let header: Header = header.ok_or_else(|| err(&p, "no pidarec.header metadata: not a recording"))?;
    let ns = period_ns(&header).max(1);
    let mut channels = BTreeMap::new();
    for (id, c) in &summary.channels {
        let suffix = c.topic.rsplit('/').next().unwrap_or_default();
        let key = CHANNELS
            .into_iter()
            .find(|k| k.suffix() == suffix)
            .ok_or_else(|| err(&p, format!("channel `{}`: not a step key", c.topic)))?;
        channels.insert(*id, key);
    }
    let mut messages = Vec::new();
    for m in mcap::MessageStream::new(&bytes).map_err(|e| err(&p, e))? {
        let m = m.map_err(|e| err(&p, e))?;
        let key = *channels
            .get(&m.channel.id)
            .ok_or_else(|| err(&p, format!("a message on unknown channel {}", m.channel.id)))?;
        if m.log_time % ns != 0 {
            return Err(err(
                &p,
                format!("log time {} ns is not a whole step of {ns} ns", m.log_time),
            ));
        }
        let k = m.log_time / ns;
        if k > header.setup.steps {
            return Err(err(
                &p,
                format!("step {k} of a run of {} steps", header.setup.steps),
            ));
        }
        serde_json::from_slice::<&serde_json::value::RawValue>(&m.data)
            .map_err(|e| err(&p, format!("step {k} `{}`: {e}", key.suffix())))?;
        messages.push((k, key, m.data.into_owned()));
    }
    Ok((header, messages, end))
}
