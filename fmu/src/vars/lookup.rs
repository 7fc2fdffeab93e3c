//! Value references by name and the Model Exchange states' and derivatives' references, looked up
//! in the table once.

use std::sync::OnceLock;

use super::variables;

/// The value references of the 12 continuous states (the truth outputs x … r, in state order).
pub fn states() -> [u32; 12] {
    static STATES: OnceLock<[u32; 12]> = OnceLock::new();
    *STATES.get_or_init(|| {
        let names = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"];
        names.map(|n| vr(n).unwrap_or(u32::MAX))
    })
}

/// The value references of the 12 state derivatives `der(x)` … `der(r)`, in state order.
pub fn derivatives() -> [u32; 12] {
    static DERS: OnceLock<[u32; 12]> = OnceLock::new();
    *DERS.get_or_init(|| {
        let s = states();
        std::array::from_fn(|i| {
            variables()
                .iter()
                .position(|v| v.derivative_of() == Some(s[i]))
                .map_or(u32::MAX, |p| p as u32)
        })
    })
}

/// The value reference of a variable by name.
pub fn vr(name: &str) -> Option<u32> {
    variables().iter().position(|v| v.name == name).map(|i| i as u32)
}
