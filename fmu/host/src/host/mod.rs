//! The host side: load any FMI 2.0 Co-Simulation FMU (a `.fmu` archive or an unpacked folder),
//! read its variables, check its GUID, instantiate, step, get/set values and FMU state. The bridge's
//! coordinator and the tests use it.

use std::collections::HashMap;
use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use fmu::sys::*;

pub(crate) use crate::fns::{C, Fns, fns};

mod error;
mod state;

pub use error::HostError;

/// A variable as the model description declares it.
#[derive(Debug, Clone, PartialEq)]
pub struct HostVar {
    /// Name.
    pub name: String,
    /// Value reference.
    pub vr: u32,
    /// `Real`, `Integer`, `Boolean`, `String` or `Enumeration`.
    pub ty: String,
    /// Causality attribute (default "local").
    pub causality: String,
    /// Start value as written, if any.
    pub start: Option<String>,
}

unsafe extern "C" {
    /// The variadic logger of csrc/host_logger.c.
    fn pida_host_logger(
        env: *mut c_void,
        instance: fmi2String,
        status: fmi2Status,
        category: fmi2String,
        message: fmi2String,
        ...
    );
}

/// The component environment: the C shim calls `sink` with the formatted message.
#[repr(C)]
pub(crate) struct LogEnv {
    sink: extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char),
    pub(crate) records: Mutex<Vec<String>>,
}

extern "C" fn log_sink(
    env: *mut c_void,
    instance: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
) {
    let text = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: the shim passes NUL-terminated strings (or NULL, handled).
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    // SAFETY: env is the LogEnv this host created for the instance; it outlives the instance.
    let env = unsafe { &*env.cast::<LogEnv>() };
    let line = format!(
        "[{}] {} {}: {}",
        status,
        text(instance),
        text(category),
        text(message)
    );
    if let Ok(mut r) = env.records.lock() {
        r.push(line);
    }
}

/// The function table of the FMU's FMI version.
pub(crate) enum Api {
    /// FMI 2.0.
    Two(Box<Fns>),
    /// FMI 3.0 (Co-Simulation).
    Three(Box<crate::fmi3::Fns3>),
}

/// An FMU on disk: its model description and its loaded library.
pub struct Fmu {
    dir: PathBuf,
    /// The GUID the model description declares.
    pub guid: String,
    /// The CoSimulation modelIdentifier.
    pub model_identifier: String,
    /// The model description's generationTool (empty when it names none): what made the FMU.
    pub generation_tool: String,
    /// Every variable.
    pub variables: Vec<HostVar>,
    by_name: HashMap<String, usize>,
    pub(crate) api: Api,
    /// The Model Exchange functions, when the model description has a ModelExchange element.
    pub(crate) me: Option<crate::me::MeFns>,
    _lib: libloading::Library,
}

static UNPACK_COUNTER: AtomicU64 = AtomicU64::new(0);

fn io(path: &Path, e: impl std::fmt::Display) -> HostError {
    HostError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

impl Fmu {
    /// Opens a `.fmu` archive (unpacked into a fresh temporary folder) or an unpacked FMU folder.
    pub fn open(path: &Path) -> Result<Self, HostError> {
        let dir = if path.is_dir() {
            path.to_path_buf()
        } else {
            let n = UNPACK_COUNTER.fetch_add(1, Ordering::Relaxed);
            let dir = std::env::temp_dir().join(format!("pida-fmu-{}-{n}", std::process::id()));
            // Fresh: a folder of this name may be left by an earlier process that had this id, and
            // a file of its FMU that this one lacks (an airframe's resources/airframe.json, read at
            // instantiation) would make this FMU another one.
            if dir.exists() {
                std::fs::remove_dir_all(&dir).map_err(|e| io(&dir, e))?;
            }
            let file = std::fs::File::open(path).map_err(|e| io(path, e))?;
            let mut zip = zip::ZipArchive::new(file).map_err(|e| io(path, e))?;
            zip.extract(&dir).map_err(|e| io(path, e))?;
            dir
        };
        let md_path = dir.join("modelDescription.xml");
        let text = std::fs::read_to_string(&md_path).map_err(|e| io(&md_path, e))?;
        let bad = |m: &str| HostError::ModelDescription {
            path: md_path.display().to_string(),
            message: m.to_owned(),
        };
        let doc = roxmltree::Document::parse(&text).map_err(|e| bad(&e.to_string()))?;
        let root = doc.root_element();
        let three = match root.attribute("fmiVersion") {
            Some("2.0") => false,
            Some(v) if v.starts_with("3.") => true,
            v => return Err(bad(&format!("fmiVersion {v:?} is neither 2.0 nor 3.x"))),
        };
        let token = if three { "instantiationToken" } else { "guid" };
        let guid = root
            .attribute(token)
            .ok_or_else(|| bad(&format!("no {token}")))?
            .to_owned();
        let cs = root
            .children()
            .find(|n| n.has_tag_name("CoSimulation"))
            .ok_or_else(|| bad("no CoSimulation element: not a Co-Simulation FMU"))?;
        let model_identifier = cs
            .attribute("modelIdentifier")
            .ok_or_else(|| bad("no modelIdentifier"))?
            .to_owned();
        let mut variables = Vec::new();
        if let Some(mv) = root.children().find(|n| n.has_tag_name("ModelVariables")) {
            for sv in mv.children().filter(|n| n.is_element()) {
                // FMI 2: <ScalarVariable> with a type child; FMI 3: the element is the type.
                let ty = if three {
                    sv
                } else if sv.has_tag_name("ScalarVariable") {
                    sv.children()
                        .find(|n| n.is_element())
                        .ok_or_else(|| bad("a ScalarVariable has no type"))?
                } else {
                    continue;
                };
                variables.push(HostVar {
                    name: sv
                        .attribute("name")
                        .ok_or_else(|| bad("a ScalarVariable has no name"))?
                        .to_owned(),
                    vr: sv
                        .attribute("valueReference")
                        .and_then(|v| v.parse().ok())
                        .ok_or_else(|| bad("a ScalarVariable has no valid valueReference"))?,
                    ty: match ty.tag_name().name() {
                        "Float64" => "Real".to_owned(),
                        "Int32" => "Integer".to_owned(),
                        other => other.to_owned(),
                    },
                    causality: sv.attribute("causality").unwrap_or("local").to_owned(),
                    start: ty.attribute("start").map(str::to_owned),
                });
            }
        }
        let by_name = variables
            .iter()
            .enumerate()
            .map(|(i, v)| (v.name.clone(), i))
            .collect();
        let so = dir
            .join("binaries")
            .join(if three { "x86_64-linux" } else { "linux64" })
            .join(format!("{model_identifier}.so"));
        if crate::python::embeds_python(&dir) {
            crate::python::ensure_libpython()?;
        }
        // SAFETY: loading a shared library runs its initialisers; an FMU's are the FMU vendor's.
        let lib = unsafe { libloading::Library::new(&so) }.map_err(|e| io(&so, e))?;
        let name = so.display().to_string();
        let api = if three {
            Api::Three(Box::new(crate::fmi3::Fns3::load(&lib, &name)?))
        } else {
            Api::Two(Box::new(Fns::load(&lib, &name)?))
        };
        let me = match !three && root.children().any(|n| n.has_tag_name("ModelExchange")) {
            true => Some(crate::me::MeFns::load(&lib, &so.display().to_string())?),
            false => None,
        };
        Ok(Self {
            dir,
            guid,
            model_identifier,
            generation_tool: root.attribute("generationTool").unwrap_or("").to_owned(),
            variables,
            by_name,
            api,
            me,
            _lib: lib,
        })
    }

    /// The folder the FMU is unpacked in.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The raw FMI 2 function table, for tests that call the C API directly (None for FMI 3).
    pub fn fns(&self) -> Option<&Fns> {
        match &self.api {
            Api::Two(f) => Some(f),
            Api::Three(_) => None,
        }
    }

    /// The raw FMI 3 function table, for tests that call the C API directly (None for FMI 2).
    pub fn fns3(&self) -> Option<&crate::fmi3::Fns3> {
        match &self.api {
            Api::Three(f) => Some(f),
            Api::Two(_) => None,
        }
    }

    /// The FMI version's major number (2 or 3).
    pub fn fmi_version(&self) -> u32 {
        match self.api {
            Api::Two(_) => 2,
            Api::Three(_) => 3,
        }
    }

    /// A variable by name.
    pub fn var(&self, name: &str) -> Result<&HostVar, HostError> {
        self.by_name
            .get(name)
            .map(|i| &self.variables[*i])
            .ok_or_else(|| HostError::UnknownVariable(name.to_owned()))
    }

    /// The value reference of a variable by name.
    pub fn vr(&self, name: &str) -> Result<u32, HostError> {
        self.var(name).map(|v| v.vr)
    }

    /// Instantiates with the model description's GUID.
    pub fn instantiate(&self, name: &str) -> Result<Instance<'_>, HostError> {
        self.instantiate_with(name, &self.guid, fmi2CoSimulation)
    }

    /// Instantiates with any GUID and type (for tests of the FMU's checks).
    pub fn instantiate_with(&self, name: &str, guid: &str, ty: fmi2Type) -> Result<Instance<'_>, HostError> {
        let env = Box::new(LogEnv {
            sink: log_sink,
            records: Mutex::new(Vec::new()),
        });
        let env_ptr: *const LogEnv = &*env;
        let callbacks = Box::new(fmi2CallbackFunctions {
            logger: Some(pida_host_logger),
            allocateMemory: None,
            freeMemory: None,
            stepFinished: None,
            componentEnvironment: env_ptr.cast_mut().cast(),
        });
        let cstr = |s: &str| {
            CString::new(s).map_err(|e| HostError::Io {
                path: s.to_owned(),
                message: e.to_string(),
            })
        };
        let (n, g) = (cstr(name)?, cstr(guid)?);
        let resources = self.dir.join("resources");
        let c = match &self.api {
            Api::Two(f) => {
                let uri = cstr(&format!("file://{}", resources.display()))?;
                // SAFETY: valid strings and callbacks that outlive the instance (kept in the Instance).
                unsafe {
                    (f.fmi2Instantiate)(
                        n.as_ptr(),
                        ty,
                        g.as_ptr(),
                        uri.as_ptr(),
                        &*callbacks,
                        fmi2False,
                        fmi2False,
                    )
                }
            }
            Api::Three(f3) => {
                // FMI 3 takes a path with a trailing separator, not a URI.
                let path = cstr(&format!("{}/", resources.display()))?;
                // SAFETY: valid strings; the environment outlives the instance (kept in it).
                unsafe { crate::fmi3::instantiate(f3, &n, &g, &path, env_ptr.cast_mut().cast()) }
            }
        };
        let inst = Instance {
            fmu: self,
            c,
            env,
            _callbacks: callbacks,
        };
        if c.is_null() {
            return Err(HostError::Instantiate { log: inst.log_text() });
        }
        Ok(inst)
    }
}

/// A saved FMU state, freed with its instance.
pub struct FmuState(pub(crate) fmi2FMUstate);

/// One instance of an FMU. Freed (fmi2FreeInstance) on drop.
pub struct Instance<'a> {
    pub(crate) fmu: &'a Fmu,
    pub(crate) c: fmi2Component,
    env: Box<LogEnv>,
    _callbacks: Box<fmi2CallbackFunctions>,
}

// SAFETY: FMI 2 instances may be used from any one thread at a time; the instance owns its
// callbacks and the LogEnv is a Mutex.
unsafe impl Send for Instance<'_> {}

impl Instance<'_> {
    /// The raw component, for tests that call the C API directly.
    pub fn component(&self) -> fmi2Component {
        self.c
    }

    /// Everything the FMU logged so far, one line each.
    pub fn log_lines(&self) -> Vec<String> {
        self.env.records.lock().map(|r| r.clone()).unwrap_or_default()
    }

    pub(crate) fn log_text(&self) -> String {
        self.log_lines().join("; ")
    }

    pub(crate) fn check(&self, function: &'static str, status: fmi2Status) -> Result<fmi2Status, HostError> {
        if status > fmi2Warning {
            Err(HostError::Call {
                function,
                status,
                log: self.log_text(),
            })
        } else {
            Ok(status)
        }
    }

    /// fmi2SetupExperiment (no tolerance) + enter and exit initialisation mode, with `init` called
    /// in between for start values.
    pub fn initialize(
        &mut self,
        start: f64,
        stop: Option<f64>,
        init: impl FnOnce(&mut Self) -> Result<(), HostError>,
    ) -> Result<(), HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => return crate::fmi3::initialize(self, f3, start, stop, init),
        };
        // SAFETY: a live component; plain values.
        let s = unsafe {
            (f.fmi2SetupExperiment)(
                self.c,
                fmi2False,
                0.0,
                start,
                i32::from(stop.is_some()),
                stop.unwrap_or(0.0),
            )
        };
        self.check("fmi2SetupExperiment", s)?;
        // SAFETY: as above.
        let s = unsafe { (f.fmi2EnterInitializationMode)(self.c) };
        self.check("fmi2EnterInitializationMode", s)?;
        init(self)?;
        // SAFETY: as above.
        let s = unsafe { (f.fmi2ExitInitializationMode)(self.c) };
        self.check("fmi2ExitInitializationMode", s).map(|_| ())
    }

    /// fmi2SetReal; Ok(status) for OK, Warning or Discard (a refused value is reported, not fatal).
    pub fn set_real(&mut self, vrs: &[u32], values: &[f64]) -> Result<fmi2Status, HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => return crate::fmi3::set_real(self, f3, vrs, values),
        };
        assert_eq!(vrs.len(), values.len(), "one value per reference");
        // SAFETY: arrays of the given length.
        let s = unsafe { (f.fmi2SetReal)(self.c, vrs.as_ptr(), vrs.len(), values.as_ptr()) };
        if s == fmi2Discard {
            Ok(s)
        } else {
            self.check("fmi2SetReal", s)
        }
    }

    /// fmi2GetReal.
    pub fn get_real(&self, vrs: &[u32], out: &mut [f64]) -> Result<(), HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => return crate::fmi3::get_real(self, f3, vrs, out),
        };
        assert_eq!(vrs.len(), out.len(), "one value per reference");
        // SAFETY: arrays of the given length.
        let s = unsafe { (f.fmi2GetReal)(self.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr()) };
        self.check("fmi2GetReal", s).map(|_| ())
    }

    /// fmi2SetInteger.
    pub fn set_integer(&mut self, vrs: &[u32], values: &[i32]) -> Result<(), HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => return crate::fmi3::set_integer(self, f3, vrs, values),
        };
        assert_eq!(vrs.len(), values.len(), "one value per reference");
        // SAFETY: arrays of the given length.
        let s = unsafe { (f.fmi2SetInteger)(self.c, vrs.as_ptr(), vrs.len(), values.as_ptr()) };
        self.check("fmi2SetInteger", s).map(|_| ())
    }

    /// fmi2SetBoolean.
    pub fn set_boolean(&mut self, vrs: &[u32], values: &[bool]) -> Result<(), HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => return crate::fmi3::set_boolean(self, f3, vrs, values),
        };
        let v: Vec<fmi2Boolean> = values.iter().map(|b| i32::from(*b)).collect();
        // SAFETY: arrays of the given length.
        let s = unsafe { (f.fmi2SetBoolean)(self.c, vrs.as_ptr(), vrs.len().min(v.len()), v.as_ptr()) };
        self.check("fmi2SetBoolean", s).map(|_| ())
    }

    /// fmi2GetBoolean.
    pub fn get_boolean(&self, vrs: &[u32]) -> Result<Vec<bool>, HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => return crate::fmi3::get_boolean(self, f3, vrs),
        };
        let mut v = vec![0; vrs.len()];
        // SAFETY: arrays of the given length.
        let s = unsafe { (f.fmi2GetBoolean)(self.c, vrs.as_ptr(), vrs.len(), v.as_mut_ptr()) };
        self.check("fmi2GetBoolean", s)?;
        Ok(v.into_iter().map(|b| b != 0).collect())
    }

    /// fmi2GetBoolean of a fixed number of variables, into an array: nothing allocated (the
    /// coordinator reads the validity flags every step).
    pub fn get_booleans<const N: usize>(&self, vrs: &[u32; N]) -> Result<[bool; N], HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => return crate::fmi3::get_booleans(self, f3, vrs),
        };
        let mut v = [0; N];
        // SAFETY: arrays of length N.
        let s = unsafe { (f.fmi2GetBoolean)(self.c, vrs.as_ptr(), N, v.as_mut_ptr()) };
        self.check("fmi2GetBoolean", s)?;
        Ok(v.map(|b| b != 0))
    }

    /// fmi2DoStep; Ok(status) for OK, Warning or Discard (a discarded step is not a host error).
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<fmi2Status, HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => return crate::fmi3::do_step(self, f3, t, h),
        };
        // SAFETY: a live component; plain values.
        let s = unsafe { (f.fmi2DoStep)(self.c, t, h, fmi2True) };
        if s == fmi2Discard {
            Ok(s)
        } else {
            self.check("fmi2DoStep", s)
        }
    }

    /// fmi2Terminate.
    pub fn terminate(&mut self) -> Result<(), HostError> {
        let fmu: &Fmu = self.fmu;
        let f = match &fmu.api {
            Api::Two(f) => f,
            Api::Three(f3) => {
                return crate::fmi3::check(self, "fmi3Terminate", unsafe { (f3.fmi3Terminate)(self.c) });
            }
        };
        // SAFETY: a live component.
        let s = unsafe { (f.fmi2Terminate)(self.c) };
        self.check("fmi2Terminate", s).map(|_| ())
    }

    /// fmi2Reset / fmi3Reset: back to the state after instantiation.
    pub fn reset(&mut self) -> Result<(), HostError> {
        let (name, s) = match &self.fmu.api {
            // SAFETY: a live component.
            Api::Two(f) => ("fmi2Reset", unsafe { (f.fmi2Reset)(self.c) }),
            // SAFETY: as above.
            Api::Three(f) => ("fmi3Reset", unsafe { (f.fmi3Reset)(self.c) }),
        };
        self.check(name, s).map(|_| ())
    }

    /// fmi3EnterEventMode (FMI 3 only; for tests of the FMU's refusals).
    pub fn enter_event_mode3(&mut self) -> Result<(), HostError> {
        match &self.fmu.api {
            // SAFETY: a live component.
            Api::Three(f) => {
                let s = unsafe { (f.fmi3EnterEventMode)(self.c) };
                self.check("fmi3EnterEventMode", s).map(|_| ())
            }
            Api::Two(_) => Err(HostError::MissingFunction {
                library: self.fmu.dir().display().to_string(),
                function: "fmi3EnterEventMode (an FMI 2 FMU)",
            }),
        }
    }
}

impl Drop for Instance<'_> {
    fn drop(&mut self) {
        if !self.c.is_null() {
            // SAFETY: a live component, freed once.
            match &self.fmu.api {
                // SAFETY: a live component, freed once.
                Api::Two(f) => unsafe { (f.fmi2FreeInstance)(self.c) },
                // SAFETY: as above.
                Api::Three(f) => unsafe { (f.fmi3FreeInstance)(self.c) },
            }
        }
    }
}

/// An FMU and one instance of it in one value, for a holder that must own both (a component
/// served for a whole run, moved to the thread that steps it).
///
/// Why unsafe here: [`Instance`] borrows its [`Fmu`] (it must not outlive the library), and a
/// value that owns both borrows from itself. The FMU is boxed, so its address never moves while
/// the instance lives; the instance is a field declared first, so it is dropped (freed) before the
/// FMU (its library unloaded); and the `'static` borrow never leaves this type.
pub struct OwnedInstance {
    inst: Instance<'static>,
    fmu: Box<Fmu>,
}

impl OwnedInstance {
    /// Instantiates `fmu` (co-simulation, its own GUID) and keeps both.
    pub fn new(fmu: Fmu, name: &str) -> Result<Self, HostError> {
        let fmu = Box::new(fmu);
        // SAFETY: the box's content lives as long as `Self`, and is dropped after the instance
        // (field order); the reference is only ever used through `Self`.
        let fmu_ref: &'static Fmu = unsafe { &*std::ptr::from_ref::<Fmu>(&*fmu) };
        let inst = fmu_ref.instantiate(name)?;
        Ok(Self { inst, fmu })
    }

    /// The FMU.
    pub fn fmu(&self) -> &Fmu {
        &self.fmu
    }

    /// The instance.
    pub fn get(&self) -> &Instance<'_> {
        &self.inst
    }

    /// The instance, to call.
    pub fn get_mut(&mut self) -> &mut Instance<'static> {
        &mut self.inst
    }
}
