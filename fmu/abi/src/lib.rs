//! # fmi-abi: what the two FMU libraries share at the C boundary
//!
//! Job: the FMI 2.0 and 3.0 C types ([`sys`], [`sys3`]), the few helpers every exported function
//! uses to read its arguments ([`ffi`]: arrays and strings from the host's pointers, a `file:` URI,
//! a panic's text), and the list of FMI 3 functions of capabilities neither FMU declares
//! ([`fmi3_absent_functions!`]), expanded in each library.
//!
//! Why a crate of its own: the plant's library (`fmu`) and the components' (`component-fmu`) both
//! need them, and neither can link the other (each exports its own `fmi2*`/`fmi3*` symbols, which
//! would clash in one shared library); this crate exports no symbol.
//!
//! May depend on: nothing. With `fmu`, `fmu-host` and `component-fmu`, the only crates with `unsafe`.

pub mod ffi;
mod fmi3_absent;
pub mod sys;
pub mod sys3;
