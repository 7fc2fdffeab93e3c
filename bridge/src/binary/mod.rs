//! The binary encoding of the four step messages (`r`, `y`, `xhat`, `u`), negotiated at the join
//! (`docs/protocol.md`, "Encodings"); JSON stays the default every peer speaks.
//!
//! Why: in one process the lockstep step was mostly JSON (formatting and exactly parsing about 60
//! floats per step, four encodes and five decodes: `pida bench lockstep` measures it). The layout is fixed and little-endian, one function per message type each way, so a peer in
//! another language needs only `struct.pack`. Hand-written rather than a serde format (postcard,
//! bincode): the messages' optional fields are skipped when absent in JSON
//! (`skip_serializing_if`), which a non-self-describing serde format cannot read back, and the
//! layout must be documented byte for byte for other languages anyway.
//!
//! Every message: [`MAGIC`], the channel's tag byte, the envelope (v as u32; run and nonce each as
//! a u8 length and UTF-8; kind as u8; k as u64; t as f64), a presence byte (bit i: optional field i
//! present), then the present fields in order (f64 arrays, a bool as u8, a string as a u16 length
//! and UTF-8). Nothing may follow. A non-finite float is refused as JSON refuses its `null`.

use controller::Setpoint;
use plant::Measurement;

use crate::protocol::{ControlMsg, EstimateMsg, Kind, MeasurementMsg, ReferenceMsg};
use component::CommandRecord;

/// The first byte of a binary message: never the first byte of a JSON message (`{` or white space).
pub const MAGIC: u8 = 0xB1;

/// The longest run id or nonce a binary message may carry (the run id's own limit is 64).
const MAX_ID: usize = 64;
/// The longest `error` text a binary message may carry, bytes.
pub const MAX_ERROR: usize = 1024;

/// A step message that has a binary form.
pub trait Binary: Sized {
    /// The tag byte after [`MAGIC`]: the channel's key suffix initial, so a message published on the
    /// wrong key is refused.
    const TAG: u8;
    /// Appends the message to `out`; refuses a non-finite float or an over-long string.
    fn write(&self, out: &mut Vec<u8>) -> Result<(), String>;
    /// Reads one message; refuses a wrong tag, a short or long message, a non-finite float.
    fn read(bytes: &[u8]) -> Result<Self, String>;
}

/// Whether `bytes` is a binary message (rather than JSON).
pub fn is_binary(bytes: &[u8]) -> bool {
    bytes.first() == Some(&MAGIC)
}

/// The fields every step message starts with.
struct Envelope<'a> {
    v: u32,
    run: &'a str,
    nonce: &'a str,
    kind: Kind,
    k: u64,
    t: f64,
}

struct Writer<'a> {
    out: &'a mut Vec<u8>,
}

impl Writer<'_> {
    fn head(out: &mut Vec<u8>, tag: u8, e: &Envelope<'_>, present: u8) -> Result<(), String> {
        let mut w = Writer { out };
        w.out.extend_from_slice(&[MAGIC, tag]);
        w.out.extend_from_slice(&e.v.to_le_bytes());
        w.id(e.run, "run")?;
        w.id(e.nonce, "nonce")?;
        w.out.push(match e.kind {
            Kind::Step => 0,
            Kind::Probe => 1,
            Kind::End => 2,
            Kind::Reset => 3,
        });
        w.out.extend_from_slice(&e.k.to_le_bytes());
        w.f64s(&[e.t], "t")?;
        w.out.push(present);
        Ok(())
    }

    fn id(&mut self, s: &str, what: &str) -> Result<(), String> {
        if s.len() > MAX_ID {
            return Err(format!("{what} longer than {MAX_ID} bytes"));
        }
        self.out.push(s.len() as u8);
        self.out.extend_from_slice(s.as_bytes());
        Ok(())
    }

    fn f64s(&mut self, v: &[f64], what: &str) -> Result<(), String> {
        for (i, x) in v.iter().enumerate() {
            if !x.is_finite() {
                return Err(format!("non-finite value in {what}[{i}] ({x})"));
            }
            self.out.extend_from_slice(&x.to_le_bytes());
        }
        Ok(())
    }

    fn text(&mut self, s: &str) -> Result<(), String> {
        if s.len() > MAX_ERROR {
            return Err(format!("error text longer than {MAX_ERROR} bytes"));
        }
        self.out.extend_from_slice(&(s.len() as u16).to_le_bytes());
        self.out.extend_from_slice(s.as_bytes());
        Ok(())
    }
}

struct Reader<'a> {
    rest: &'a [u8],
}

impl<'a> Reader<'a> {
    fn head(bytes: &'a [u8], tag: u8) -> Result<(Self, Envelope<'a>, u8), String> {
        let mut r = Reader { rest: bytes };
        let [magic, got] = r.array::<2>("the tag")?;
        if magic != MAGIC {
            return Err("not a binary message".into());
        }
        if got != tag {
            return Err(format!(
                "a binary `{}` message where `{}` belongs",
                got as char, tag as char
            ));
        }
        let v = u32::from_le_bytes(r.array("v")?);
        let run = r.id("run")?;
        let nonce = r.id("nonce")?;
        let kind = match r.array::<1>("kind")?[0] {
            0 => Kind::Step,
            1 => Kind::Probe,
            2 => Kind::End,
            3 => Kind::Reset,
            other => return Err(format!("unknown kind {other}")),
        };
        let k = u64::from_le_bytes(r.array("k")?);
        let [t] = r.f64s::<1>("t")?;
        let present = r.array::<1>("the presence byte")?[0];
        Ok((
            r,
            Envelope {
                v,
                run,
                nonce,
                kind,
                k,
                t,
            },
            present,
        ))
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        if self.rest.len() < n {
            return Err(format!("message ends inside {what}"));
        }
        let (a, b) = self.rest.split_at(n);
        self.rest = b;
        Ok(a)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], String> {
        let mut a = [0; N];
        a.copy_from_slice(self.take(N, what)?);
        Ok(a)
    }

    fn id(&mut self, what: &str) -> Result<&'a str, String> {
        let n = self.array::<1>(what)?[0] as usize;
        if n > MAX_ID {
            return Err(format!("{what} longer than {MAX_ID} bytes"));
        }
        std::str::from_utf8(self.take(n, what)?).map_err(|_| format!("{what} is not UTF-8"))
    }

    fn f64s<const N: usize>(&mut self, what: &str) -> Result<[f64; N], String> {
        let mut v = [0.0; N];
        for (i, x) in v.iter_mut().enumerate() {
            *x = f64::from_le_bytes(self.array(what)?);
            if !x.is_finite() {
                return Err(format!("non-finite value in {what}[{i}]"));
            }
        }
        Ok(v)
    }

    fn text(&mut self) -> Result<String, String> {
        let n = u16::from_le_bytes(self.array("error")?) as usize;
        if n > MAX_ERROR {
            return Err(format!("error text longer than {MAX_ERROR} bytes"));
        }
        std::str::from_utf8(self.take(n, "error")?)
            .map(str::to_owned)
            .map_err(|_| "error text is not UTF-8".into())
    }

    fn end(&self) -> Result<(), String> {
        if self.rest.is_empty() {
            Ok(())
        } else {
            Err(format!("{} bytes after the message", self.rest.len()))
        }
    }
}

fn bit(present: u8, i: u8) -> bool {
    present & (1 << i) != 0
}

fn bits(flags: &[bool]) -> u8 {
    flags
        .iter()
        .enumerate()
        .fold(0, |acc, (i, &f)| acc | (u8::from(f) << i))
}

/// Presence bits other than the message's own fields are refused: a newer layout is not guessed at.
fn only(present: u8, fields: u8) -> Result<(), String> {
    if present >> fields != 0 {
        Err(format!(
            "presence byte {present:#04x} names fields this message does not have"
        ))
    } else {
        Ok(())
    }
}

macro_rules! envelope_of {
    ($m:expr) => {
        Envelope {
            v: $m.v,
            run: &$m.run,
            nonce: &$m.nonce,
            kind: $m.kind,
            k: $m.k,
            t: $m.t,
        }
    };
}

/// A message of the type at hand from its envelope and its payload fields.
macro_rules! from_envelope {
    ($e:expr, $($field:ident),*) => {
        Self {
            v: $e.v,
            run: $e.run.to_owned(),
            nonce: $e.nonce.to_owned(),
            kind: $e.kind,
            k: $e.k,
            t: $e.t,
            $($field),*
        }
    };
}

impl Binary for ReferenceMsg {
    const TAG: u8 = b'r';

    fn write(&self, out: &mut Vec<u8>) -> Result<(), String> {
        Writer::head(
            out,
            Self::TAG,
            &envelope_of!(self),
            bits(&[self.setpoint.is_some()]),
        )?;
        let mut w = Writer { out };
        if let Some(s) = &self.setpoint {
            let flags = bits(&[
                s.position.is_some(),
                s.acceleration.is_some(),
                s.velocity.is_some(),
            ]);
            w.out.push(flags);
            w.f64s(&s.attitude, "setpoint.attitude")?;
            w.f64s(&[s.altitude], "setpoint.altitude")?;
            if let Some(p) = &s.position {
                w.f64s(p, "setpoint.position")?;
            }
            if let Some(a) = &s.acceleration {
                w.f64s(a, "setpoint.acceleration")?;
            }
            if let Some(v) = &s.velocity {
                w.f64s(v, "setpoint.velocity")?;
            }
        }
        Ok(())
    }

    fn read(bytes: &[u8]) -> Result<Self, String> {
        let (mut r, e, present) = Reader::head(bytes, Self::TAG)?;
        only(present, 1)?;
        let setpoint = if bit(present, 0) {
            let flags = r.array::<1>("setpoint flags")?[0];
            only(flags, 3)?;
            let attitude = r.f64s::<3>("setpoint.attitude")?;
            let [altitude] = r.f64s::<1>("setpoint.altitude")?;
            let position = bit(flags, 0)
                .then(|| r.f64s::<2>("setpoint.position"))
                .transpose()?;
            let acceleration = bit(flags, 1)
                .then(|| r.f64s::<2>("setpoint.acceleration"))
                .transpose()?;
            let velocity = bit(flags, 2)
                .then(|| r.f64s::<3>("setpoint.velocity"))
                .transpose()?;
            Some(Setpoint {
                attitude,
                altitude,
                position,
                acceleration,
                velocity,
            })
        } else {
            None
        };
        r.end()?;
        Ok(from_envelope!(e, setpoint))
    }
}

impl Binary for MeasurementMsg {
    const TAG: u8 = b'y';

    fn write(&self, out: &mut Vec<u8>) -> Result<(), String> {
        let present = bits(&[self.measurement.is_some(), self.applied_thrust.is_some()]);
        Writer::head(out, Self::TAG, &envelope_of!(self), present)?;
        let mut w = Writer { out };
        if let Some(m) = &self.measurement {
            w.out.push(bits(&[
                m.attitude.is_some(),
                m.rates.is_some(),
                m.altitude.is_some(),
                m.position.is_some(),
                m.taken.is_some(),
            ]));
            if let Some(a) = &m.attitude {
                w.f64s(a, "measurement.attitude")?;
            }
            if let Some(a) = &m.rates {
                w.f64s(a, "measurement.rates")?;
            }
            if let Some(a) = m.altitude {
                w.f64s(&[a], "measurement.altitude")?;
            }
            if let Some(a) = &m.position {
                w.f64s(a, "measurement.position")?;
            }
            if let Some(t) = m.taken {
                w.f64s(&[t], "measurement.taken")?;
            }
        }
        if let Some(f) = &self.applied_thrust {
            w.f64s(f, "applied_thrust")?;
        }
        Ok(())
    }

    fn read(bytes: &[u8]) -> Result<Self, String> {
        let (mut r, e, present) = Reader::head(bytes, Self::TAG)?;
        only(present, 2)?;
        let measurement = if bit(present, 0) {
            let flags = r.array::<1>("measurement flags")?[0];
            only(flags, 5)?;
            Some(Measurement {
                attitude: bit(flags, 0)
                    .then(|| r.f64s::<3>("measurement.attitude"))
                    .transpose()?,
                rates: bit(flags, 1)
                    .then(|| r.f64s::<3>("measurement.rates"))
                    .transpose()?,
                altitude: bit(flags, 2)
                    .then(|| r.f64s::<1>("measurement.altitude").map(|[a]| a))
                    .transpose()?,
                position: bit(flags, 3)
                    .then(|| r.f64s::<3>("measurement.position"))
                    .transpose()?,
                taken: bit(flags, 4)
                    .then(|| r.f64s::<1>("measurement.taken").map(|[t]| t))
                    .transpose()?,
            })
        } else {
            None
        };
        let applied_thrust = bit(present, 1)
            .then(|| r.f64s::<4>("applied_thrust"))
            .transpose()?;
        r.end()?;
        Ok(from_envelope!(e, measurement, applied_thrust))
    }
}

impl Binary for EstimateMsg {
    const TAG: u8 = b'x';

    fn write(&self, out: &mut Vec<u8>) -> Result<(), String> {
        let present = bits(&[
            self.estimate.is_some(),
            self.parameters.is_some(),
            self.error.is_some(),
            self.sigma.is_some(),
            self.health.is_some(),
            self.health == Some(component::Health::Diverged),
        ]);
        Writer::head(out, Self::TAG, &envelope_of!(self), present)?;
        let mut w = Writer { out };
        if let Some(x) = &self.estimate {
            w.f64s(x, "estimate")?;
        }
        if let Some(p) = &self.parameters {
            w.f64s(p, "parameters")?;
        }
        if let Some(e) = &self.error {
            w.text(e)?;
        }
        if let Some(s) = &self.sigma {
            w.f64s(s, "sigma")?;
        }
        Ok(())
    }

    fn read(bytes: &[u8]) -> Result<Self, String> {
        let (mut r, e, present) = Reader::head(bytes, Self::TAG)?;
        only(present, 6)?;
        if bit(present, 5) && !bit(present, 4) {
            return Err("a health value without its presence bit".into());
        }
        let estimate = bit(present, 0).then(|| r.f64s::<12>("estimate")).transpose()?;
        let parameters = bit(present, 1).then(|| r.f64s::<2>("parameters")).transpose()?;
        let error = bit(present, 2).then(|| r.text()).transpose()?;
        let sigma = bit(present, 3).then(|| r.f64s::<12>("sigma")).transpose()?;
        let health = bit(present, 4).then(|| {
            if bit(present, 5) {
                component::Health::Diverged
            } else {
                component::Health::Consistent
            }
        });
        r.end()?;
        Ok(from_envelope!(e, estimate, parameters, sigma, health, error))
    }
}

impl Binary for ControlMsg {
    const TAG: u8 = b'u';

    fn write(&self, out: &mut Vec<u8>) -> Result<(), String> {
        let present = bits(&[
            self.thrust.is_some(),
            self.command.is_some(),
            self.error.is_some(),
        ]);
        Writer::head(out, Self::TAG, &envelope_of!(self), present)?;
        let mut w = Writer { out };
        if let Some(f) = &self.thrust {
            w.f64s(f, "thrust")?;
        }
        if let Some(c) = &self.command {
            w.f64s(&c.wrench, "command.wrench")?;
            w.f64s(&c.attitude_ref, "command.attitude_ref")?;
            w.out.push(u8::from(c.saturated));
        }
        if let Some(e) = &self.error {
            w.text(e)?;
        }
        Ok(())
    }

    fn read(bytes: &[u8]) -> Result<Self, String> {
        let (mut r, e, present) = Reader::head(bytes, Self::TAG)?;
        only(present, 3)?;
        let thrust = bit(present, 0).then(|| r.f64s::<4>("thrust")).transpose()?;
        let command = if bit(present, 1) {
            let wrench = r.f64s::<4>("command.wrench")?;
            let attitude_ref = r.f64s::<3>("command.attitude_ref")?;
            let saturated = match r.array::<1>("command.saturated")?[0] {
                0 => false,
                1 => true,
                other => return Err(format!("command.saturated is {other}, not 0 or 1")),
            };
            Some(CommandRecord {
                wrench,
                attitude_ref,
                saturated,
            })
        } else {
            None
        };
        let error = bit(present, 2).then(|| r.text()).transpose()?;
        r.end()?;
        Ok(from_envelope!(e, thrust, command, error))
    }
}

#[cfg(test)]
mod tests;
