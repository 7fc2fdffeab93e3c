//! Why a host operation failed: one error type for loading, checking and calling an FMU.

/// Why a host operation failed.
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    /// Reading or unpacking the FMU failed.
    #[error("{path}: {message}")]
    Io {
        /// The file or folder.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// modelDescription.xml is missing something a CS FMU must have.
    #[error("{path}: modelDescription.xml: {message}")]
    ModelDescription {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// The shared library lacks an FMI 2 function.
    #[error("{library}: missing FMI 2 function {function}")]
    MissingFunction {
        /// The library.
        library: String,
        /// The function.
        function: &'static str,
    },
    /// An FMI call returned a status worse than Warning.
    #[error("{function} returned status {status}{}", if log.is_empty() { String::new() } else { format!(": {log}") })]
    Call {
        /// The function.
        function: &'static str,
        /// The status (0 OK .. 4 Fatal).
        status: u32,
        /// What the FMU logged meanwhile.
        log: String,
    },
    /// fmi2Instantiate returned NULL.
    #[error("fmi2Instantiate returned NULL: {log}")]
    Instantiate {
        /// What the FMU logged.
        log: String,
    },
    /// No variable of that name.
    #[error("the FMU has no variable `{0}`")]
    UnknownVariable(String),
}
