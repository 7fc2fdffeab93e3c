//! The FMI 3.0 functions of the interfaces and features this FMU does not declare (Model Exchange,
//! Scheduled Execution, event mode, clocks, configuration mode, directional and adjoint
//! derivatives, types without variables): each exists, because hosts resolve every symbol at load
//! time, and each logs why and returns fmi3Error. The list is `fmi-abi`'s, shared with the
//! component FMUs' library.
#![allow(
    clippy::missing_safety_doc,
    non_upper_case_globals,
    missing_docs,
    clippy::too_many_arguments
)]

use crate::export::{no_variables_of, unsupported};

fmi_abi::fmi3_absent_functions!(
    unsupported: unsupported,
    no_variables: no_variables_of,
    no_me: "this FMI 3 FMU is Co-Simulation only (quadcopter.fmu, FMI 2, offers Model Exchange)",
    directional: "in Co-Simulation the outputs (states) do not depend on the inputs at the same instant; quadcopter.fmu's Model Exchange interface (FMI 2) offers exact directional derivatives",
);
