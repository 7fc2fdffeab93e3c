//! FMU state through the host: get, set, free, serialise and deserialise (fmi2*FMUstate).

use super::*;

impl Instance<'_> {
    /// fmi2GetFMUstate into a new state.
    pub fn get_state(&mut self) -> Result<FmuState, HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => return crate::fmi3::get_state(self, f3),
        };
        let mut st: fmi2FMUstate = std::ptr::null_mut();
        // SAFETY: a live component and a pointer to a NULL state (allocate a new one).
        let s = unsafe { (f.fmi2GetFMUstate)(self.c, &mut st) };
        self.check("fmi2GetFMUstate", s)?;
        Ok(FmuState(st))
    }

    /// fmi2SetFMUstate.
    pub fn set_state(&mut self, state: &FmuState) -> Result<(), HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => {
                return crate::fmi3::check(self, "fmi3SetFMUState", unsafe {
                    (f3.fmi3SetFMUState)(self.c, state.0)
                });
            }
        };
        // SAFETY: a state from this FMU.
        let s = unsafe { (f.fmi2SetFMUstate)(self.c, state.0) };
        self.check("fmi2SetFMUstate", s).map(|_| ())
    }

    /// fmi2FreeFMUstate.
    pub fn free_state(&mut self, mut state: FmuState) -> Result<(), HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => return crate::fmi3::free_state(self, f3, state),
        };
        // SAFETY: a state from this FMU, freed once.
        let s = unsafe { (f.fmi2FreeFMUstate)(self.c, &mut state.0) };
        self.check("fmi2FreeFMUstate", s).map(|_| ())
    }

    /// fmi2SerializedFMUstateSize + fmi2SerializeFMUstate.
    pub fn serialize_state(&mut self, state: &FmuState) -> Result<Vec<u8>, HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => return crate::fmi3::serialize_state(self, f3, state),
        };
        let mut size = 0usize;
        // SAFETY: a state from this FMU and a valid out pointer.
        let s = unsafe { (f.fmi2SerializedFMUstateSize)(self.c, state.0, &mut size) };
        self.check("fmi2SerializedFMUstateSize", s)?;
        let mut buf = vec![0u8; size];
        // SAFETY: a buffer of `size` bytes.
        let s = unsafe { (f.fmi2SerializeFMUstate)(self.c, state.0, buf.as_mut_ptr().cast(), size) };
        self.check("fmi2SerializeFMUstate", s)?;
        Ok(buf)
    }

    /// fmi2DeSerializeFMUstate into a new state.
    pub fn deserialize_state(&mut self, bytes: &[u8]) -> Result<FmuState, HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => return crate::fmi3::deserialize_state(self, f3, bytes),
        };
        let mut st: fmi2FMUstate = std::ptr::null_mut();
        // SAFETY: `bytes.len()` bytes and a pointer to a NULL state.
        let s = unsafe { (f.fmi2DeSerializeFMUstate)(self.c, bytes.as_ptr().cast(), bytes.len(), &mut st) };
        self.check("fmi2DeSerializeFMUstate", s)?;
        Ok(FmuState(st))
    }
}
