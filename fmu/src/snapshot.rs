//! FMU states: what fmi2GetFMUstate / fmi3GetFMUState capture, and their self-contained bytes.

use serde::{Deserialize, Serialize};

use crate::model::{Model, Phase};

/// Everything an FMU state snapshot restores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    pub(crate) phase: Phase,
    pub(crate) model: Model,
    pub(crate) start_time: f64,
    pub(crate) stop_time: Option<f64>,
    pub(crate) time: f64,
    pub(crate) terminated: bool,
}

/// Prefix of serialised FMU states; the GUID follows, then JSON.
const STATE_MAGIC: &str = "pida-quadcopter-fmu-state/1";

impl Snapshot {
    /// Self-contained bytes: magic, GUID, JSON (f64 exact), so another process can restore them.
    pub fn to_bytes(&self) -> Vec<u8> {
        let json = serde_json::to_string(self).unwrap_or_default();
        format!("{STATE_MAGIC}\n{}\n{json}", crate::xml::guid()).into_bytes()
    }

    /// Parses bytes from [`Snapshot::to_bytes`], refusing another FMU's or version's.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        let text = std::str::from_utf8(bytes).map_err(|_| "serialized FMU state is not UTF-8".to_owned())?;
        let mut parts = text.splitn(3, '\n');
        let (magic, guid, json) = (parts.next(), parts.next(), parts.next());
        if magic != Some(STATE_MAGIC) {
            return Err(format!("serialized FMU state has no `{STATE_MAGIC}` header"));
        }
        if guid != Some(crate::xml::guid()) {
            return Err(format!(
                "serialized FMU state is from another FMU (GUID {guid:?})"
            ));
        }
        serde_json::from_str(json.unwrap_or("")).map_err(|e| format!("serialized FMU state is corrupt: {e}"))
    }
}
