//! An estimator's whole memory as bytes, restored bit for bit into an estimator built the same way.
//!
//! Why hand-written and not serde: the memory is flat arrays of f64 sized at construction, a step
//! counter and a ChaCha stream position; restoring *into* an estimator already built from the same
//! setup lets every length be checked against what that estimator has (a snapshot of another
//! estimator, population size or model is refused with the reason), and the format needs neither
//! serde on nalgebra's matrices nor a serde format crate in this pure crate. Layout: a magic byte,
//! the format version, a tag naming the estimator, then fields in a fixed order, each length-prefixed
//! (little-endian throughout).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const MAGIC: u8 = 0xE5;
const FORMAT: u8 = 1;

/// Why a snapshot could not be restored; the estimator restored into is left as it was only when
/// the header is refused (a field refused later leaves it partly restored: rebuild it).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SnapshotError {
    /// Not an estimator snapshot, or cut short.
    #[error("not an estimator snapshot: {0}")]
    Malformed(String),
    /// A snapshot of another estimator.
    #[error("a snapshot of estimator `{found}` cannot restore estimator `{expected}`")]
    WrongEstimator {
        /// The estimator restored.
        expected: String,
        /// The snapshot's.
        found: String,
    },
    /// The same estimator built differently (population, model dimension).
    #[error("snapshot field `{field}` has {found} values where this estimator has {expected}")]
    Size {
        /// Which field.
        field: &'static str,
        /// This estimator's length.
        expected: usize,
        /// The snapshot's.
        found: usize,
    },
}

/// Writes a snapshot.
#[derive(Debug)]
pub struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    /// A snapshot of the estimator named `tag`.
    pub fn new(tag: &str) -> Self {
        let mut w = Self {
            buf: Vec::with_capacity(256),
        };
        w.buf.push(MAGIC);
        w.buf.push(FORMAT);
        w.bytes(tag.as_bytes());
        w
    }

    /// The bytes.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }

    /// A length-prefixed byte string.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u64(b.len() as u64);
        self.buf.extend_from_slice(b);
    }

    /// One integer.
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A length-prefixed run of f64, bit for bit.
    pub fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for x in v {
            self.buf.extend_from_slice(&x.to_bits().to_le_bytes());
        }
    }

    /// A length-prefixed run of indices.
    pub fn usizes(&mut self, v: &[usize]) {
        self.u64(v.len() as u64);
        for x in v {
            self.u64(*x as u64);
        }
    }

    /// A length-prefixed run of flags.
    pub fn bools(&mut self, v: &[bool]) {
        self.u64(v.len() as u64);
        self.buf.extend(v.iter().map(|b| u8::from(*b)));
    }

    /// A ChaCha stream: its seed, stream and word position (what continues it exactly).
    pub fn rng(&mut self, rng: &ChaCha8Rng) {
        self.bytes(&rng.get_seed());
        self.u64(rng.get_stream());
        self.buf.extend_from_slice(&rng.get_word_pos().to_le_bytes());
    }
}

/// Reads a snapshot written by [`Writer`], checking every length against the estimator's own.
#[derive(Debug)]
pub struct Reader<'a> {
    rest: &'a [u8],
}

impl<'a> Reader<'a> {
    /// Opens a snapshot of the estimator named `tag`.
    pub fn new(bytes: &'a [u8], tag: &str) -> Result<Self, SnapshotError> {
        let mut r = Self { rest: bytes };
        let head = r.take(2)?;
        if head[0] != MAGIC {
            return Err(SnapshotError::Malformed("wrong magic byte".into()));
        }
        if head[1] != FORMAT {
            return Err(SnapshotError::Malformed(format!(
                "format {} (this build reads {FORMAT})",
                head[1]
            )));
        }
        let found = r.len_prefixed(64)?;
        if found != tag.as_bytes() {
            return Err(SnapshotError::WrongEstimator {
                expected: tag.to_owned(),
                found: String::from_utf8_lossy(found).into_owned(),
            });
        }
        Ok(r)
    }

    /// Errors unless every byte was read (a longer snapshot is of something else).
    pub fn finish(self) -> Result<(), SnapshotError> {
        if self.rest.is_empty() {
            Ok(())
        } else {
            Err(SnapshotError::Malformed(format!(
                "{} bytes left over",
                self.rest.len()
            )))
        }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], SnapshotError> {
        if self.rest.len() < n {
            return Err(SnapshotError::Malformed("cut short".into()));
        }
        let (a, b) = self.rest.split_at(n);
        self.rest = b;
        Ok(a)
    }

    /// One integer.
    pub fn u64(&mut self) -> Result<u64, SnapshotError> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }

    /// A byte string written by [`Writer::bytes`], at most `max` long (borrowed, not copied).
    pub fn bytes(&mut self, max: usize) -> Result<&'a [u8], SnapshotError> {
        self.len_prefixed(max)
    }

    fn len_prefixed(&mut self, max: usize) -> Result<&'a [u8], SnapshotError> {
        let n = self.u64()?;
        if n > max as u64 {
            return Err(SnapshotError::Malformed(format!(
                "a field of {n} bytes (at most {max})"
            )));
        }
        self.take(n as usize)
    }

    fn len(&mut self, field: &'static str, expected: usize) -> Result<(), SnapshotError> {
        let n = self.u64()?;
        if n != expected as u64 {
            return Err(SnapshotError::Size {
                field,
                expected,
                found: usize::try_from(n).unwrap_or(usize::MAX),
            });
        }
        Ok(())
    }

    /// Fills `into` (its length is the one expected).
    pub fn f64s(&mut self, field: &'static str, into: &mut [f64]) -> Result<(), SnapshotError> {
        self.len(field, into.len())?;
        let b = self.take(8 * into.len())?;
        for (x, c) in into.iter_mut().zip(b.chunks_exact(8)) {
            let mut a = [0u8; 8];
            a.copy_from_slice(c);
            *x = f64::from_bits(u64::from_le_bytes(a));
        }
        Ok(())
    }

    /// Fills `into` with indices, each below `bound`.
    pub fn usizes(
        &mut self,
        field: &'static str,
        into: &mut [usize],
        bound: usize,
    ) -> Result<(), SnapshotError> {
        self.len(field, into.len())?;
        for x in into.iter_mut() {
            let v = self.u64()?;
            if v >= bound as u64 {
                return Err(SnapshotError::Malformed(format!(
                    "`{field}` holds {v} (below {bound} expected)"
                )));
            }
            *x = v as usize;
        }
        Ok(())
    }

    /// Fills `into` with flags.
    pub fn bools(&mut self, field: &'static str, into: &mut [bool]) -> Result<(), SnapshotError> {
        self.len(field, into.len())?;
        let b = self.take(into.len())?;
        for (x, c) in into.iter_mut().zip(b) {
            *x = match c {
                0 => false,
                1 => true,
                _ => return Err(SnapshotError::Malformed(format!("`{field}` holds a flag {c}"))),
            };
        }
        Ok(())
    }

    /// A ChaCha stream written by [`Writer::rng`].
    pub fn rng(&mut self) -> Result<ChaCha8Rng, SnapshotError> {
        let seed = self.len_prefixed(32)?;
        let seed: [u8; 32] = seed
            .try_into()
            .map_err(|_| SnapshotError::Malformed("an RNG seed that is not 32 bytes".into()))?;
        let stream = self.u64()?;
        let b = self.take(16)?;
        let mut a = [0u8; 16];
        a.copy_from_slice(b);
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(stream);
        rng.set_word_pos(u128::from_le_bytes(a));
        Ok(rng)
    }
}
