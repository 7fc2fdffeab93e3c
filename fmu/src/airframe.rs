//! An FMU packaged for an airframe (`pida fmu --airframe NAME|FILE`): its parameters' start values
//! are the airframe's, written as `resources/airframe.json` beside a modelDescription.xml whose
//! start values (and so GUID) are the same. The instance reads the file at instantiation, so the
//! values a host sees before it sets anything are the ones the XML declares.

use std::path::Path;

pub use plant::Params;

use crate::model::Model;

/// The file's name in the FMU's resources folder.
pub const FILE: &str = "airframe.json";

/// The largest airframe file read (a JSON object of about thirty numbers is under 2 KB).
const MAX_BYTES: u64 = 64 * 1024;

/// The resource file's text for `params`.
pub fn resource_json(params: &Params) -> String {
    // Params serialises to JSON whatever its values (plain numbers and booleans); a NaN would be
    // written as null and then refused when read back.
    serde_json::to_string_pretty(params).unwrap_or_default()
}

/// The defaults in the resources folder `dir`: `None` without an airframe file (the paper's
/// plant); an error naming the file and the cause when it is unreadable, too large, malformed or
/// not flyable.
pub fn read(dir: &Path) -> Result<Option<Params>, String> {
    let path = dir.join(FILE);
    let meta = match std::fs::metadata(&path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    if meta.len() > MAX_BYTES {
        return Err(format!(
            "{}: {} bytes, at most {MAX_BYTES}",
            path.display(),
            meta.len()
        ));
    }
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let params: Params = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    params
        .validate()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(Some(params))
}

/// The model an instance starts from: the airframe's, or the default.
pub fn defaults(params: Option<&Params>) -> Model {
    params.map_or_else(Model::default, |p| Model::with_params(p.clone()))
}

/// The GUID (FMI 3: instantiation token) an instance with these defaults answers to.
pub fn expected_guid(params: Option<&Params>) -> std::borrow::Cow<'static, str> {
    match params {
        None => crate::xml::guid().into(),
        Some(p) => crate::xml::guid_of(&defaults(Some(p))).into(),
    }
}
