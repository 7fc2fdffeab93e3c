//! The FMI 3.0 Co-Simulation twin of the FMU: the same variable table, model and instance state
//! machine ([`crate::model`]) behind the FMI 3.0 C API ([`export`]), with its own model description
//! ([`xml`]) and C types ([`sys`], from `fmi-abi`). Packaged as `quadcopter-fmi3.fmu`; the library is the same one
//! (it exports both the fmi2* and the fmi3* symbols).

pub mod export;
pub mod intermediate;
pub mod unsupported;
pub mod xml;

/// The FMI 3.0 C types (shared with the component library).
pub use fmi_abi::sys3 as sys;

/// The value reference of the independent variable `time`, which FMI 3 requires: the first one
/// after the table's, so every other value reference is the FMI 2 one.
pub fn time_vr() -> u32 {
    crate::vars::variables().len() as u32
}
