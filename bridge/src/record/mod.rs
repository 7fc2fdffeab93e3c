//! Record and replay: every step message of a lockstep run in a `.pidarec` file, and a driver that
//! feeds the recorded inputs of one component to a live one and reports where its outputs differ.
//!
//! Format (version [`FORMAT_VERSION`], JSON Lines, documented in docs/protocol.md):
//! line 1 `{"format":"pidarec","version":1,"protocol":2,"run":…,"fmu_guid":…,"setup":{…}}` (the
//! setup holds the scenario, seed, gains and estimator); then one line per message
//! `{"k":K,"key":"r"|"y"|"xhat"|"u","msg":{…}}` with the message exactly as it travelled; last
//! `{"end":{"samples":N,"status":"…"}}`. A file without the end line is an interrupted recording.
//! A path ending in `.mcap` records the same content as MCAP ([`crate::record_mcap`]); both load.

use std::io::{BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::value::RawValue;

use crate::BridgeError;
use crate::protocol::{Channel, ControlMsg, EstimateMsg, MeasurementMsg, ReferenceMsg, Setup, encode};

mod replay;
pub use replay::{Difference, ReplayReport, replay};

/// The `.pidarec` format version this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// The longest line a recording may have, bytes: a header (the setup) or one message is a few kB.
pub const MAX_LINE: u64 = 1 << 20;

/// The first line of a recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Always `pidarec`.
    pub format: String,
    /// [`FORMAT_VERSION`].
    pub version: u32,
    /// The protocol version of the messages.
    pub protocol: u32,
    /// The recorded run's id.
    pub run: String,
    /// GUID of the FMU that was stepped.
    pub fmu_guid: String,
    /// Scenario, seed, gains, estimator kind, parameters.
    pub setup: Setup,
}

#[derive(Serialize, Deserialize)]
struct Line<'a> {
    k: u64,
    /// Only the four channels: any other key is refused when the line is read.
    key: Channel,
    #[serde(borrow)]
    msg: &'a RawValue,
}

#[derive(Serialize, Deserialize)]
struct EndLine {
    end: End,
}

/// The last line: how the recorded run ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct End {
    /// Samples recorded.
    pub samples: u64,
    /// `completed`, or why it stopped.
    pub status: String,
    /// Peers replaced mid-run and planned swaps (absent: none), each "with state" or not: a
    /// replay of a role handed over without state differs from the recording from that step.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub handovers: Vec<crate::handover::HandoverRecord>,
}

/// Where a recording goes.
enum Sink {
    Lines(BufWriter<std::fs::File>),
    Mcap(Box<crate::record_mcap::McapRecorder>),
}

/// Writes a recording as the run goes, to a temporary name beside its own (`<stem>.tmp-<pid>.<ext>`),
/// renamed when it ends: to its name when the run completed, to `<stem>.incomplete.<ext>` when it did
/// not. Why: like every other result, a reader never sees half a recording under its name, and an
/// aborted run never destroys an earlier complete recording of the same name.
pub struct Recorder {
    out: Sink,
    path: PathBuf,
    tmp: PathBuf,
    error: Option<std::io::Error>,
}

/// `path` with `.<tag>` before its extension (`run.pidarec` → `run.<tag>.pidarec`).
fn beside(path: &Path, tag: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned());
    let name = match path.extension() {
        Some(ext) => format!("{stem}.{tag}.{}", ext.to_string_lossy()),
        None => format!("{stem}.{tag}"),
    };
    path.with_file_name(name)
}

/// Where the recording of a run that did not complete goes: `<stem>.incomplete.<ext>` beside `path`.
pub fn incomplete_path(path: &Path) -> PathBuf {
    beside(path, "incomplete")
}

/// Where a recording is written while its run goes on: `<stem>.tmp-<pid>.<ext>` beside `path`.
pub fn temporary_path(path: &Path) -> PathBuf {
    beside(path, &format!("tmp-{}", std::process::id()))
}

impl Recorder {
    /// Starts the recording of `path` (under its temporary name) with the header (MCAP when the
    /// name ends in `.mcap`).
    pub fn create(path: &Path, header: &Header) -> Result<Self, BridgeError> {
        let tmp = temporary_path(path);
        let out = if path.extension().is_some_and(|e| e == "mcap") {
            Sink::Mcap(Box::new(crate::record_mcap::McapRecorder::create(&tmp, header)?))
        } else {
            let io = |e: std::io::Error| BridgeError::Config(format!("{}: {e}", tmp.display()));
            let f = std::fs::File::create(&tmp).map_err(io)?;
            let mut out = BufWriter::new(f);
            let h = serde_json::to_string(header).map_err(|e| BridgeError::Encode(e.to_string()));
            let written = h.and_then(|h| writeln!(out, "{h}").map_err(io));
            if let Err(e) = written {
                let _ = std::fs::remove_file(&tmp);
                return Err(e);
            }
            Sink::Lines(out)
        };
        Ok(Self {
            out,
            path: path.to_path_buf(),
            tmp,
            error: None,
        })
    }

    /// Appends one message (the first I/O error is kept and reported by [`Recorder::finish`]). A
    /// message in the binary encoding is recorded as its JSON form: a recording reads the same
    /// whatever the run's encoding, and a replay sends JSON.
    pub fn message(&mut self, k: u64, key: Channel, bytes: &[u8]) {
        if self.error.is_some() {
            return;
        }
        let json;
        let bytes = if crate::binary::is_binary(bytes) {
            json = match as_json(key, bytes) {
                Ok(j) => j,
                Err(e) => {
                    self.error = Some(std::io::Error::other(format!(
                        "a binary `{}` message of step {k} that does not read: {e}",
                        key.suffix()
                    )));
                    return;
                }
            };
            json.as_slice()
        } else {
            bytes
        };
        let r = match &mut self.out {
            Sink::Lines(out) => (|| {
                write!(out, "{{\"k\":{k},\"key\":\"{}\",\"msg\":", key.suffix())?;
                out.write_all(bytes)?;
                out.write_all(b"}\n")
            })(),
            Sink::Mcap(m) => m.message(k, key, bytes),
        };
        if let Err(e) = r {
            self.error = Some(e);
        }
    }

    /// Writes the end line, flushes, and renames the recording to its name (`complete`) or to
    /// [`incomplete_path`] (a run that did not complete: what it recorded, under a name no one
    /// mistakes for a finished run). Returns where it is. On an error the temporary file is removed.
    pub fn finish(mut self, end: &End, complete: bool) -> Result<PathBuf, BridgeError> {
        let tmp = self.tmp.clone();
        let io = |e: std::io::Error| BridgeError::Config(format!("{}: {e}", tmp.display()));
        let written = match self.error.take() {
            Some(e) => Err(io(e)),
            None => match self.out {
                Sink::Lines(mut out) => serde_json::to_string(&EndLine { end: end.clone() })
                    .map_err(|e| BridgeError::Encode(e.to_string()))
                    .and_then(|line| writeln!(out, "{line}").map_err(io))
                    .and_then(|()| out.into_inner().map_err(|e| io(e.into_error())))
                    .and_then(|f| f.sync_all().map_err(io)),
                Sink::Mcap(m) => m.finish(end).map_err(io),
            },
        };
        let to = if complete {
            self.path.clone()
        } else {
            incomplete_path(&self.path)
        };
        let renamed = written.and_then(|()| {
            std::fs::rename(&tmp, &to).map_err(|e| BridgeError::Config(format!("{}: {e}", to.display())))
        });
        match renamed {
            Ok(()) => Ok(to),
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                Err(e)
            }
        }
    }
}

/// The JSON form of a binary step message on `channel`.
fn as_json(channel: Channel, bytes: &[u8]) -> Result<Vec<u8>, String> {
    use crate::binary::Binary;
    let json = match channel {
        Channel::Reference => encode(&ReferenceMsg::read(bytes)?),
        Channel::Measurement => encode(&MeasurementMsg::read(bytes)?),
        Channel::Estimate => encode(&EstimateMsg::read(bytes)?),
        Channel::Control => encode(&ControlMsg::read(bytes)?),
    };
    json.map_err(|e| e.to_string())
}

/// The header line (or the MCAP form's `pidarec.header`): format `pidarec`, this build's version, a
/// valid setup.
pub(crate) fn parse_header(first: &str) -> Result<Header, String> {
    #[derive(Deserialize)]
    struct Probe {
        format: String,
        version: u32,
    }
    let p: Probe = serde_json::from_str(first).map_err(|e| format!("not a pidarec header: {e}"))?;
    if p.format != "pidarec" {
        return Err(format!("format `{}`, expected `pidarec`", p.format));
    }
    if p.version != FORMAT_VERSION {
        return Err(format!(
            "pidarec version {}, this build reads version {FORMAT_VERSION}",
            p.version
        ));
    }
    let header: Header = serde_json::from_str(first).map_err(|e| e.to_string())?;
    header.setup.validate()?;
    Ok(header)
}

/// A recording read back.
#[derive(Debug)]
pub struct Recording {
    /// The header.
    pub header: Header,
    /// (k, channel, message bytes), in recorded order.
    pub messages: Vec<(u64, Channel, Vec<u8>)>,
    /// The end line, if the recording was finished.
    pub end: Option<End>,
    index: std::collections::HashMap<(u64, Channel), usize>,
}

impl Recording {
    /// Reads and checks a `.pidarec` file.
    pub fn load(path: &Path) -> Result<Self, BridgeError> {
        let mut magic = [0u8; 8];
        let is_mcap = std::fs::File::open(path)
            .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut magic))
            .is_ok_and(|()| magic == crate::record_mcap::MAGIC);
        if is_mcap {
            let (header, messages, end) = crate::record_mcap::load(path)?;
            return Ok(Self::indexed(header, messages, end));
        }
        let bad =
            |line: usize, what: String| BridgeError::Config(format!("{}:{line}: {what}", path.display()));
        let f = std::fs::File::open(path).map_err(|e| bad(0, e.to_string()))?;
        let mut reader = std::io::BufReader::new(f);
        // Lines are read with a bound (a file is input like any other: one endless line must not
        // exhaust memory).
        let mut read = |n: usize| -> Result<Option<String>, BridgeError> {
            let mut buf = Vec::new();
            let got = std::io::Read::take(&mut reader, MAX_LINE + 1)
                .read_until(b'\n', &mut buf)
                .map_err(|e| bad(n, e.to_string()))?;
            if got == 0 {
                return Ok(None);
            }
            if buf.last() == Some(&b'\n') {
                buf.pop();
            } else if buf.len() as u64 > MAX_LINE {
                return Err(bad(n, format!("a line longer than {MAX_LINE} bytes")));
            }
            String::from_utf8(buf)
                .map(Some)
                .map_err(|e| bad(n, e.to_string()))
        };
        let first = read(1)?.ok_or_else(|| bad(1, "empty file".into()))?;
        let header = parse_header(&first).map_err(|e| bad(1, e))?;
        let mut messages = Vec::new();
        let mut end = None;
        let mut n = 1;
        while let Some(line) = read(n + 1)? {
            n += 1;
            if end.is_some() {
                return Err(bad(n, "data after the end line".into()));
            }
            if let Ok(e) = serde_json::from_str::<EndLine>(&line) {
                end = Some(e.end);
                continue;
            }
            let l: Line<'_> = serde_json::from_str(&line).map_err(|e| bad(n, e.to_string()))?;
            if l.k > header.setup.steps {
                return Err(bad(
                    n,
                    format!("step {} of a run of {} steps", l.k, header.setup.steps),
                ));
            }
            messages.push((l.k, l.key, l.msg.get().as_bytes().to_vec()));
        }
        Ok(Self::indexed(header, messages, end))
    }

    fn indexed(header: Header, messages: Vec<(u64, Channel, Vec<u8>)>, end: Option<End>) -> Self {
        let index = messages
            .iter()
            .enumerate()
            .map(|(i, (k, key, _))| ((*k, *key), i))
            .collect();
        Self {
            header,
            messages,
            end,
            index,
        }
    }

    /// The recorded message of step `k` on `key`.
    fn find(&self, k: u64, key: Channel) -> Option<&[u8]> {
        self.index.get(&(k, key)).map(|i| self.messages[*i].2.as_slice())
    }
}
