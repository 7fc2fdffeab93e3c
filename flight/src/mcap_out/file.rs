//! The MCAP file of a flight: the channels of [`super::TOPICS`] with their schemas, written frame by
//! frame under a temporary name and renamed when complete.

use super::*;

type Writer = mcap::Writer<BufWriter<File>>;

/// An MCAP file being written, frame by frame, under a temporary name that [`McapOut::finish`]
/// renames (a run that fails or is interrupted leaves no half file, and never replaces a good one).
pub struct McapOut {
    /// `None` once finished.
    writer: Option<Writer>,
    channels: [Option<u16>; 7],
    /// `None`: the log time is t itself (an observer does not know the period).
    period: Option<f64>,
    every: u64,
    written: u64,
    path: PathBuf,
    tmp: PathBuf,
}

/// How an MCAP file is laid out.
#[derive(Debug, Clone, Copy)]
pub struct Shape {
    /// The step, s (`None`: unknown, the log time is t rounded to the ns).
    pub period: Option<f64>,
    /// Every `every`-th step is kept (1: all).
    pub every: u64,
    /// With the `/measurement` channel (an observer has none).
    pub measurements: bool,
    /// zstd level 9 instead of the default: 6 % smaller, and on a flight written whole about
    /// 2.5 times the writing time (what `pida paper`'s kept results pay; a `--mcap` file does not).
    pub compact: bool,
}

impl McapOut {
    /// Starts `path` for a flight of the given shape, described by `setup`.
    pub fn create(path: &Path, setup: &BTreeMap<String, String>, shape: Shape) -> Result<Self> {
        let mut out = Self::undescribed(path, shape)?;
        out.describe(setup)?;
        Ok(out)
    }

    /// Starts `path` for a flight whose setup is known only once it has flown (over zenoh, the
    /// FMU's GUID and the run's name come with its report): [`McapOut::describe`] it before
    /// [`McapOut::finish`] (MCAP readers find metadata and attachments anywhere in the file,
    /// through its summary).
    pub fn undescribed(path: &Path, shape: Shape) -> Result<Self> {
        let tmp = crate::temporary_beside(path);
        let file = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        match Self::start(BufWriter::new(file), shape) {
            Ok((writer, channels)) => Ok(Self {
                writer: Some(writer),
                channels,
                period: shape.period,
                every: shape.every.max(1),
                written: 0,
                path: path.to_owned(),
                tmp,
            }),
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                Err(e)
            }
        }
    }

    /// Writes the run's setup as its `pida.setup` metadata, and the FMU's GUID (when the setup
    /// has one) as an attachment.
    pub fn describe(&mut self, setup: &BTreeMap<String, String>) -> Result<()> {
        let Some(w) = self.writer.as_mut() else {
            return Ok(());
        };
        w.write_metadata(&mcap::records::Metadata {
            name: "pida.setup".into(),
            metadata: setup.clone(),
        })?;
        if let Some(guid) = setup.get("fmu_guid") {
            w.attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: "fmu-guid.txt".into(),
                media_type: "text/plain".into(),
                data: std::borrow::Cow::Borrowed(guid.as_bytes()),
            })?;
        }
        Ok(())
    }

    fn start(file: BufWriter<File>, shape: Shape) -> Result<(Writer, [Option<u16>; 7])> {
        let measurements = shape.measurements;
        let opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // 0: the zstd default.
            .compression_level(if shape.compact { 9 } else { 0 })
            .profile("")
            .library(concat!("pida-cosim ", env!("CARGO_PKG_VERSION")));
        let mut w = opts.create(file)?;
        let none = BTreeMap::new();
        let mut channels = [None; 7];
        let mut ids: BTreeMap<&str, u16> = BTreeMap::new();
        for (i, (topic, (name, schema))) in TOPICS.iter().zip(schemas()).enumerate() {
            if *topic == "/measurement" && !measurements {
                continue;
            }
            let sid = match ids.get(name) {
                Some(id) => *id,
                None => {
                    let id = w.add_schema(name, "jsonschema", &schema)?;
                    ids.insert(name, id);
                    id
                }
            };
            channels[i] = Some(w.add_channel(sid, topic, "json", &none)?);
        }
        Ok((w, channels))
    }

    /// Writes `f` if its step is one this file keeps.
    pub fn push(&mut self, f: &Frame) -> Result<()> {
        if !f.k.is_multiple_of(self.every) {
            return Ok(());
        }
        let ns = match self.period {
            Some(p) => f.ns(p),
            None => (f.t * 1e9).round() as u64,
        };
        let Some(w) = self.writer.as_mut() else {
            return Ok(());
        };
        for (id, m) in self.channels.iter().zip(f.messages(ns)?) {
            if let (Some(id), Some(m)) = (id, m) {
                let header = mcap::records::MessageHeader {
                    channel_id: *id,
                    sequence: u32::try_from(self.written).unwrap_or(u32::MAX),
                    log_time: ns,
                    publish_time: ns,
                };
                w.write_to_known_channel(&header, &m)?;
            }
        }
        self.written += 1;
        Ok(())
    }

    /// Adds a metadata record (e.g. the observer's `pida.observed`: partial or not, steps seen).
    pub fn metadata(&mut self, name: &str, values: BTreeMap<String, String>) -> Result<()> {
        if let Some(w) = self.writer.as_mut() {
            w.write_metadata(&mcap::records::Metadata {
                name: name.to_owned(),
                metadata: values,
            })?;
        }
        Ok(())
    }

    /// Completes the file and gives it its name.
    pub fn finish(mut self) -> Result<()> {
        let Some(mut w) = self.writer.take() else {
            return Ok(());
        };
        w.finish()?;
        w.into_inner()
            .into_inner()
            .map_err(|e| e.into_error())
            .with_context(|| format!("writing {}", self.tmp.display()))?;
        // Drop removes the temporary file if this fails.
        std::fs::rename(&self.tmp, &self.path).with_context(|| format!("writing {}", self.path.display()))
    }
}

impl Drop for McapOut {
    fn drop(&mut self) {
        // Not finished (an error, an interrupt): the temporary file goes; the name was never taken.
        if self.tmp.exists() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `samples` (steps 0..=N of one flight, `period` apart, every `every`-th kept, level 9 if
/// `compact`) to `path`, with `setup` as the run's metadata.
pub fn write(
    path: &Path,
    samples: &[Sample],
    period: f64,
    (every, compact): (u64, bool),
    setup: &BTreeMap<String, String>,
) -> Result<()> {
    let shape = Shape {
        period: Some(period),
        every,
        measurements: true,
        compact,
    };
    let mut out =
        McapOut::create(path, setup, shape).with_context(|| format!("writing MCAP {}", path.display()))?;
    for s in samples {
        out.push(&Frame::of(s))?;
    }
    out.finish()
}
