//! The library's one error type.
//!
//! Why not `anyhow`: a library's callers (the `pida` binary, the Python package, a user's program)
//! must be able to tell an interrupted run from a failed one without parsing text, and the errors of
//! the crates below keep their type as the source. What `anyhow` gave the code, a context line in
//! front of an error (`reading gains.toml: No such file`), is [`Context`], a dozen lines here.

use std::fmt::Display;

/// Why a flight, a results folder, a tuning run or a benchmark failed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Ctrl-C (or the caller's cancel flag) stopped the work before it had anything to keep; the
    /// binary exits with 130.
    #[error("interrupted (Ctrl-C): {0}")]
    Interrupted(String),
    /// A refused input or a failed run, said for the person who asked for it.
    #[error("{0}")]
    Message(String),
    /// What was being done when `source` happened.
    #[error("{context}: {source}")]
    Context {
        /// What was being done (`writing results/step.csv`).
        context: String,
        /// What went wrong.
        #[source]
        source: Box<Error>,
    },
    /// An error of a crate below (I/O, JSON, CSV, scenario files, the bridge, the FMU host, zenoh…).
    #[error(transparent)]
    Source(Box<dyn std::error::Error + Send + Sync + 'static>),
}

/// The library's result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An error that says `text`.
    pub fn msg(text: impl Display) -> Self {
        Self::Message(text.to_string())
    }

    /// Whether Ctrl-C (or a cancel flag) is why, under any context.
    pub fn is_interrupted(&self) -> bool {
        match self {
            Self::Interrupted(_) => true,
            Self::Context { source, .. } => source.is_interrupted(),
            _ => false,
        }
    }
}

/// Errors of the crates below keep their type as the [`Error::Source`].
macro_rules! from_source {
    ($($t:ty),* $(,)?) => {$(
        impl From<$t> for Error {
            fn from(e: $t) -> Self {
                Self::Source(Box::new(e))
            }
        }
    )*};
}

from_source!(
    std::io::Error,
    serde_json::Error,
    csv::Error,
    toml::de::Error,
    toml::ser::Error,
    mcap::McapError,
    scenario::ScenarioError,
    controller::GainsError,
    sim::SimError,
    bridge::BridgeError,
    fmu_host::HostError,
    fmu_host::package::PackageError,
    fmu_host::cross_check::CrossCheckError,
    sim::stability::StabilityError,
    plant::PlantError,
    std::fmt::Error,
    std::time::TryFromFloatSecsError,
    std::time::SystemTimeError,
);

impl From<Box<dyn std::error::Error + Send + Sync + 'static>> for Error {
    fn from(e: Box<dyn std::error::Error + Send + Sync + 'static>) -> Self {
        Self::Source(e)
    }
}

/// A context line in front of an error: `.context("reading x")`, `.with_context(|| …)`.
pub trait Context<T> {
    /// The error, with `context` in front.
    fn context(self, context: impl Display) -> Result<T>;
    /// The error, with `context()` in front (built only on failure).
    fn with_context<C: Display>(self, context: impl FnOnce() -> C) -> Result<T>;
}

impl<T, E: Into<Error>> Context<T> for std::result::Result<T, E> {
    fn context(self, context: impl Display) -> Result<T> {
        self.map_err(|e| Error::Context {
            context: context.to_string(),
            source: Box::new(e.into()),
        })
    }
    fn with_context<C: Display>(self, context: impl FnOnce() -> C) -> Result<T> {
        self.map_err(|e| Error::Context {
            context: context().to_string(),
            source: Box::new(e.into()),
        })
    }
}

impl<T> Context<T> for Option<T> {
    fn context(self, context: impl Display) -> Result<T> {
        self.ok_or_else(|| Error::msg(context))
    }
    fn with_context<C: Display>(self, context: impl FnOnce() -> C) -> Result<T> {
        self.ok_or_else(|| Error::msg(context()))
    }
}

/// Returns an [`Error::Message`] made with `format!`.
#[macro_export]
macro_rules! bail {
    ($($arg:tt)*) => {
        return Err($crate::Error::Message(format!($($arg)*)))
    };
}

/// Returns an [`Error::Message`] made with `format!` unless `cond` holds.
#[macro_export]
macro_rules! ensure {
    ($cond:expr, $($arg:tt)*) => {
        if !$cond {
            $crate::bail!($($arg)*);
        }
    };
}

/// An [`Error::Message`] made with `format!`.
#[macro_export]
macro_rules! msg {
    ($($arg:tt)*) => {
        $crate::Error::Message(format!($($arg)*))
    };
}
