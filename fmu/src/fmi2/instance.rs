//! One FMU instance and the generic implementation of every fmi2 function.
//!
//! The C exports in [`super::exports`] only forward their raw arguments here.
//! Each function: checks the component against the registry of live
//! instances (so a null, foreign or already freed pointer is refused, not
//! dereferenced), checks the call sequence, checks every pointer argument,
//! and runs inside `catch_unwind` so that no panic unwinds into the importer.

use std::collections::{BTreeSet, HashSet};
use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

use super::logger::{to_cstring, Logger};
use super::state::{self, Mask, State};
use super::types::*;
use super::{Model, StepOutcome, VarType, Variable};

/// Addresses of the live instances. It holds no model state: instances share
/// nothing; the set only lets every call refuse a pointer that is not (or no
/// longer) an instance of this library.
static LIVE: Mutex<BTreeSet<usize>> = Mutex::new(BTreeSet::new());

fn live() -> std::sync::MutexGuard<'static, BTreeSet<usize>> {
    // A poisoned lock only means a panic happened while it was held; the set is still valid.
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

/// Largest serialized FMU state accepted by fmi2DeSerializeFMUstate (bytes).
/// Checked before any allocation.
pub const MAX_STATE_BYTES: usize = 1 << 34;

const STATE_MAGIC: &[u8; 8] = b"CMPSFMU1";
/// magic, total length, guid hash, fmi state, time, start time.
const STATE_HEADER: usize = 8 + 8 + 8 + 1 + 8 + 8;

/// One saved FMU state (fmi2FMUstate points at one of these).
struct SavedState {
    bytes: Vec<u8>,
}

pub struct Instance<M: Model> {
    pub logger: Logger,
    pub state: State,
    pub model: M,
    resource_dir: Option<PathBuf>,
    /// Start of the experiment (fmi2SetupExperiment), master time (s).
    start_time: f64,
    /// Current communication point, master time (s).
    time: f64,
    /// Strings returned by the last fmi2GetString (valid until the next call).
    strings: Vec<CString>,
    /// FMU states created by this instance and not yet freed.
    saved: HashSet<usize>,
}

fn guid<M: Model>() -> &'static str {
    static GUID: OnceLock<String> = OnceLock::new();
    GUID.get_or_init(|| super::xml::guid(M::info()))
}

fn guid_hash<M: Model>() -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in guid::<M>().bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// Text of a C string argument (lossy UTF-8); None for a null pointer.
///
/// # Safety
/// `p` must be null or point to a NUL-terminated string (the FMI contract).
unsafe fn c_text(p: *const c_char) -> Option<String> {
    if p.is_null() {
        None
    } else {
        // SAFETY: non-null, and the caller guarantees NUL termination.
        Some(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
    }
}

/// Whether n values of T can form a slice at all (n * size_of::<T>() <= isize::MAX).
fn length_ok<T>(n: usize) -> bool {
    n <= isize::MAX as usize / std::mem::size_of::<T>().max(1)
}

/// A slice from an (array, length) argument pair: empty for n = 0 (the
/// pointer may then be null), None for a null pointer with n > 0 or a length
/// no array can have.
///
/// # Safety
/// A non-null `p` must point to `n` readable values of T (the FMI contract).
unsafe fn arg_slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() || !length_ok::<T>(n) {
        None
    } else {
        // SAFETY: non-null and the caller guarantees n elements.
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

/// As [`arg_slice`], writable.
///
/// # Safety
/// A non-null `p` must point to `n` writable values of T, not aliased.
unsafe fn arg_slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() || !length_ok::<T>(n) {
        None
    } else {
        // SAFETY: non-null, and the caller guarantees n writable, unaliased elements.
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// Decode a resource location URI (`file:///dir`, `file://localhost/dir`,
/// `file:/dir`, percent-escapes included) into a path.
pub fn decode_file_uri(uri: &str) -> Result<PathBuf, String> {
    let rest = if let Some(r) = uri.strip_prefix("file://") {
        if let Some(r2) = r.strip_prefix("localhost") {
            r2
        } else if r.starts_with('/') {
            r
        } else {
            return Err(format!(
                "resource location `{uri}` names a remote host; only local file URIs are supported"
            ));
        }
    } else if let Some(r) = uri.strip_prefix("file:") {
        r
    } else {
        return Err(format!("resource location `{uri}` is not a file URI"));
    };
    if !rest.starts_with('/') {
        return Err(format!(
            "resource location `{uri}` is not an absolute file URI"
        ));
    }
    let bytes = rest.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut k = 0;
    while k < bytes.len() {
        if bytes[k] == b'%' {
            let hex = bytes
                .get(k + 1..k + 3)
                .and_then(|h| std::str::from_utf8(h).ok());
            match hex.and_then(|h| u8::from_str_radix(h, 16).ok()) {
                Some(b) => {
                    out.push(b);
                    k += 3;
                }
                None => {
                    return Err(format!(
                        "resource location `{uri}` has a bad percent-escape at byte {k}"
                    ))
                }
            }
        } else {
            out.push(bytes[k]);
            k += 1;
        }
    }
    if out.contains(&0) {
        return Err(format!(
            "resource location `{uri}` decodes to a path with a NUL byte"
        ));
    }
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStringExt;
        Ok(PathBuf::from(std::ffi::OsString::from_vec(out)))
    }
    #[cfg(not(unix))]
    {
        Ok(PathBuf::from(String::from_utf8_lossy(&out).into_owned()))
    }
}

/// Run `f` on the live instance `c` if `func` is allowed in its state.
///
/// Never unwinds: a panic inside becomes fmi2Fatal (the instance then only
/// accepts fmi2FreeInstance).
pub fn call<M: Model>(
    c: Fmi2Component,
    func: &str,
    allowed: Mask,
    f: impl FnOnce(&mut Instance<M>) -> Fmi2Status,
) -> Fmi2Status {
    if c.is_null() || !live().contains(&(c as usize)) {
        // No instance, so no logger to report to.
        return Fmi2Status::Error;
    }
    let result = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: `c` is in LIVE, so it was returned by fmi2Instantiate
        // (Box::into_raw of an Instance<M>) and has not been freed (freeing
        // removes it from LIVE first). The standard forbids concurrent calls on
        // one instance, so this is the only reference for the call's duration.
        let inst = unsafe { &mut *(c as *mut Instance<M>) };
        if let Err(msg) = state::check(func, inst.state, allowed) {
            inst.logger.error(&msg);
            return Fmi2Status::Error;
        }
        f(inst)
    }));
    match result {
        Ok(s) => s,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            let _ = catch_unwind(AssertUnwindSafe(|| {
                // SAFETY: as above; the borrow inside the closure that panicked has ended.
                let inst = unsafe { &mut *(c as *mut Instance<M>) };
                inst.state = State::Fatal;
                inst.logger.error(&format!(
                    "{func}: internal error ({what}); the instance is unusable, free it"
                ));
            }));
            Fmi2Status::Fatal
        }
    }
}

/// fmi2Instantiate.
///
/// # Safety
/// String arguments must be null or NUL-terminated; `functions` null or a
/// valid fmi2CallbackFunctions (the FMI contract).
pub unsafe fn instantiate<M: Model>(
    instance_name: Fmi2String,
    fmu_type: Fmi2Type,
    fmu_guid: Fmi2String,
    resource_location: Fmi2String,
    functions: *const Fmi2CallbackFunctions,
    _visible: Fmi2Boolean,
    logging_on: Fmi2Boolean,
) -> Fmi2Component {
    let r = catch_unwind(AssertUnwindSafe(|| {
        let callbacks = if functions.is_null() {
            None
        } else {
            // SAFETY: non-null; the importer passes a valid struct (copied here,
            // so it need not outlive this call).
            Some(unsafe { *functions })
        };
        // SAFETY: null or NUL-terminated per the FMI contract.
        let name = unsafe { c_text(instance_name) };
        let logger = Logger::new(
            callbacks,
            name.as_deref().unwrap_or("(null)"),
            logging_on != 0,
        );
        let Some(name) = name else {
            logger.error("fmi2Instantiate: instanceName is NULL");
            return std::ptr::null_mut();
        };
        if name.is_empty() {
            logger.error("fmi2Instantiate: instanceName is empty");
            return std::ptr::null_mut();
        }
        if callbacks.is_none() {
            // Nothing to log to; refuse as the standard requires the callbacks.
            return std::ptr::null_mut();
        }
        if fmu_type != FMI2_CO_SIMULATION {
            logger.error(&format!(
                "fmi2Instantiate: fmuType = {fmu_type}: this FMU supports Co-Simulation (fmi2CoSimulation = 1) only"
            ));
            return std::ptr::null_mut();
        }
        // SAFETY: null or NUL-terminated per the FMI contract.
        let g = unsafe { c_text(fmu_guid) };
        if g.as_deref() != Some(guid::<M>()) {
            logger.error(&format!(
                "fmi2Instantiate: fmuGUID {:?} does not match this binary's GUID {} (modelDescription.xml and binary from different builds?)",
                g.unwrap_or_else(|| "(null)".into()),
                guid::<M>()
            ));
            return std::ptr::null_mut();
        }
        // SAFETY: null or NUL-terminated per the FMI contract.
        let resource_dir = match unsafe { c_text(resource_location) } {
            None => {
                logger.warning("fmi2Instantiate: fmuResourceLocation is NULL; scene files are looked up as given");
                None
            }
            Some(uri) => match decode_file_uri(&uri) {
                Ok(p) => Some(p),
                Err(e) => {
                    logger.warning(&format!(
                        "fmi2Instantiate: {e}; scene files are looked up as given"
                    ));
                    None
                }
            },
        };
        let model = M::instantiate(resource_dir.clone(), &logger);
        logger.event(&format!(
            "fmi2Instantiate: instance `{name}` created (resources: {})",
            resource_dir
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "none".into())
        ));
        let inst = Box::new(Instance {
            logger,
            state: State::Instantiated,
            model,
            resource_dir,
            start_time: 0.0,
            time: 0.0,
            strings: Vec::new(),
            saved: HashSet::new(),
        });
        let p = Box::into_raw(inst) as Fmi2Component;
        live().insert(p as usize);
        p
    }));
    r.unwrap_or(std::ptr::null_mut())
}

/// fmi2FreeInstance: frees the instance and every FMU state it still owns.
pub fn free_instance<M: Model>(c: Fmi2Component) {
    let _ = catch_unwind(AssertUnwindSafe(|| {
        if c.is_null() || !live().remove(&(c as usize)) {
            return;
        }
        // SAFETY: `c` was in LIVE (now removed, so no later call can reach it):
        // it came from Box::into_raw in instantiate and is freed exactly once.
        let mut inst = unsafe { Box::from_raw(c as *mut Instance<M>) };
        if matches!(inst.state, State::StepComplete | State::StepFailed) {
            let _ = inst.model.terminate(&inst.logger);
        }
        for p in inst.saved.drain() {
            // SAFETY: every address in `saved` came from Box::into_raw of a
            // SavedState made by this instance and is removed when freed.
            drop(unsafe { Box::from_raw(p as *mut SavedState) });
        }
        drop(inst);
    }));
}

impl<M: Model> Instance<M> {
    fn fail(&self, msg: &str) -> Fmi2Status {
        self.logger.error(msg);
        Fmi2Status::Error
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn set_debug_logging(
        &mut self,
        on: Fmi2Boolean,
        n: usize,
        categories: *const Fmi2String,
    ) -> Fmi2Status {
        // SAFETY: the importer passes n category pointers (FMI contract).
        let Some(cats) = (unsafe { arg_slice(categories, n) }) else {
            return self.fail("fmi2SetDebugLogging: categories is NULL (or nCategories is absurd) with nCategories > 0");
        };
        let mut names = Vec::new();
        for (k, p) in cats.iter().enumerate() {
            // SAFETY: each entry is null or NUL-terminated (FMI contract).
            match unsafe { c_text(*p) } {
                Some(s) => names.push(s),
                None => return self.fail(&format!("fmi2SetDebugLogging: categories[{k}] is NULL")),
            }
        }
        match self.logger.set_debug_logging(on != 0, &names) {
            Ok(()) => Fmi2Status::Ok,
            Err(e) => self.fail(&format!("fmi2SetDebugLogging: {e}")),
        }
    }

    pub fn setup_experiment(
        &mut self,
        start: f64,
        stop_defined: Fmi2Boolean,
        stop: f64,
    ) -> Fmi2Status {
        if !start.is_finite() {
            return self.fail(&format!(
                "fmi2SetupExperiment: startTime must be finite, got {start}"
            ));
        }
        if stop_defined != 0 && stop.partial_cmp(&start).is_none_or(|o| o.is_lt()) {
            return self.fail(&format!(
                "fmi2SetupExperiment: stopTime = {stop} must be >= startTime = {start}"
            ));
        }
        self.start_time = start;
        self.time = start;
        Fmi2Status::Ok
    }

    pub fn enter_initialization_mode(&mut self) -> Fmi2Status {
        self.state = State::InitializationMode;
        Fmi2Status::Ok
    }

    pub fn exit_initialization_mode(&mut self) -> Fmi2Status {
        match self.model.exit_initialization(&self.logger) {
            Ok(()) => {
                self.state = State::StepComplete;
                self.time = self.start_time + self.model.time();
                self.logger.event("fmi2ExitInitializationMode: simulation built");
                Fmi2Status::Ok
            }
            Err(e) => self.fail(&format!(
                "fmi2ExitInitializationMode: {e} (still in initialization mode: correct the value and call again)"
            )),
        }
    }

    pub fn terminate(&mut self) -> Fmi2Status {
        let r = self.model.terminate(&self.logger);
        self.state = State::Terminated;
        match r {
            Ok(()) => Fmi2Status::Ok,
            Err(e) => self.fail(&format!("fmi2Terminate: {e}")),
        }
    }

    pub fn reset(&mut self) -> Fmi2Status {
        if matches!(self.state, State::StepComplete | State::StepFailed) {
            let _ = self.model.terminate(&self.logger);
        }
        self.model = M::instantiate(self.resource_dir.clone(), &self.logger);
        self.state = State::Instantiated;
        self.start_time = 0.0;
        self.time = 0.0;
        self.strings.clear();
        self.logger
            .event("fmi2Reset: back to the instantiated state, every variable at its start value");
        Fmi2Status::Ok
    }

    fn lookup(
        &self,
        func: &str,
        vr: Fmi2ValueReference,
        ty: VarType,
    ) -> Result<&'static Variable, String> {
        match M::info().variable(vr) {
            None => Err(format!("{func}: unknown value reference {vr}")),
            Some(v) if v.ty != ty => Err(format!(
                "{func}: value reference {vr} is `{}`, a {} variable, not {}",
                v.name,
                v.ty.xml_name(),
                ty.xml_name()
            )),
            Some(v) => Ok(v),
        }
    }

    fn check_settable(&self, func: &str, v: &Variable) -> Result<bool, String> {
        let running = self.state == State::StepComplete;
        let ok = if running {
            v.settable_while_stepping()
        } else {
            v.settable_before_init()
        };
        if ok {
            Ok(running)
        } else if v.settable_before_init() {
            Err(format!(
                "{func}: `{}` is a {} {}: it can only be set before fmi2ExitInitializationMode",
                v.name,
                v.variability.xml_name(),
                v.causality.xml_name()
            ))
        } else {
            Err(format!(
                "{func}: `{}` is an {} and cannot be set",
                v.name,
                v.causality.xml_name()
            ))
        }
    }

    /// fmi2Get{Real,Integer,Boolean}: one generic body.
    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    unsafe fn get_values<T: Copy>(
        &mut self,
        func: &str,
        ty: VarType,
        vr: *const Fmi2ValueReference,
        n: usize,
        out: *mut T,
        get: impl Fn(&M, &Variable) -> Result<T, String>,
    ) -> Fmi2Status {
        // SAFETY: the importer passes n value references (FMI contract).
        let Some(vrs) = (unsafe { arg_slice(vr, n) }) else {
            return self.fail(&format!(
                "{func}: vr is NULL (or nvr is absurd) with nvr = {n}"
            ));
        };
        // SAFETY: the importer passes room for n values, distinct from vr (FMI contract).
        let Some(out) = (unsafe { arg_slice_mut(out, n) }) else {
            return self.fail(&format!(
                "{func}: value is NULL (or nvr is absurd) with nvr = {n}"
            ));
        };
        for (k, r) in vrs.iter().enumerate() {
            let v = match self.lookup(func, *r, ty) {
                Ok(v) => v,
                Err(e) => return self.fail(&e),
            };
            match get(&self.model, v) {
                Ok(x) => out[k] = x,
                Err(e) => return self.fail(&format!("{func}: {e}")),
            }
        }
        Fmi2Status::Ok
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn get_real(
        &mut self,
        vr: *const Fmi2ValueReference,
        n: usize,
        out: *mut Fmi2Real,
    ) -> Fmi2Status {
        // SAFETY: the pointers are passed on under this function's own contract.
        unsafe {
            self.get_values("fmi2GetReal", VarType::Real, vr, n, out, |m, v| {
                m.get_real(v)
            })
        }
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn get_integer(
        &mut self,
        vr: *const Fmi2ValueReference,
        n: usize,
        out: *mut Fmi2Integer,
    ) -> Fmi2Status {
        // SAFETY: the pointers are passed on under this function's own contract.
        unsafe {
            self.get_values("fmi2GetInteger", VarType::Integer, vr, n, out, |m, v| {
                m.get_integer(v)
            })
        }
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn get_boolean(
        &mut self,
        vr: *const Fmi2ValueReference,
        n: usize,
        out: *mut Fmi2Boolean,
    ) -> Fmi2Status {
        // SAFETY: the pointers are passed on under this function's own contract.
        unsafe {
            self.get_values("fmi2GetBoolean", VarType::Boolean, vr, n, out, |m, v| {
                m.get_boolean(v)
                    .map(|b| if b { FMI2_TRUE } else { FMI2_FALSE })
            })
        }
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn get_string(
        &mut self,
        vr: *const Fmi2ValueReference,
        n: usize,
        out: *mut Fmi2String,
    ) -> Fmi2Status {
        let func = "fmi2GetString";
        // SAFETY: as in get_values.
        let Some(vrs) = (unsafe { arg_slice(vr, n) }) else {
            return self.fail(&format!(
                "{func}: vr is NULL (or nvr is absurd) with nvr = {n}"
            ));
        };
        // SAFETY: as in get_values.
        let Some(out) = (unsafe { arg_slice_mut(out, n) }) else {
            return self.fail(&format!(
                "{func}: value is NULL (or nvr is absurd) with nvr = {n}"
            ));
        };
        let mut strings = Vec::new();
        for r in vrs {
            let v = match self.lookup(func, *r, VarType::String) {
                Ok(v) => v,
                Err(e) => return self.fail(&e),
            };
            match self.model.get_string(v) {
                Ok(s) => strings.push(to_cstring(&s)),
                Err(e) => return self.fail(&format!("{func}: {e}")),
            }
        }
        // The pointers stay valid until the next fmi2GetString (or the instance is freed).
        self.strings = strings;
        for (k, s) in self.strings.iter().enumerate() {
            out[k] = s.as_ptr();
        }
        Fmi2Status::Ok
    }

    /// fmi2Set{Real,Integer,Boolean,String}: values are applied in order; the
    /// first refused one stops the call (that variable keeps its old value).
    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    unsafe fn set_values<T: Copy>(
        &mut self,
        func: &str,
        ty: VarType,
        vr: *const Fmi2ValueReference,
        n: usize,
        values: *const T,
        set: impl Fn(&mut M, &Variable, T, bool) -> Result<(), String>,
    ) -> Fmi2Status {
        // SAFETY: the importer passes n value references (FMI contract).
        let Some(vrs) = (unsafe { arg_slice(vr, n) }) else {
            return self.fail(&format!(
                "{func}: vr is NULL (or nvr is absurd) with nvr = {n}"
            ));
        };
        // SAFETY: the importer passes n values (FMI contract).
        let Some(vals) = (unsafe { arg_slice(values, n) }) else {
            return self.fail(&format!(
                "{func}: value is NULL (or nvr is absurd) with nvr = {n}"
            ));
        };
        for (r, x) in vrs.iter().zip(vals) {
            let v = match self.lookup(func, *r, ty) {
                Ok(v) => v,
                Err(e) => return self.fail(&e),
            };
            let running = match self.check_settable(func, v) {
                Ok(r) => r,
                Err(e) => return self.fail(&e),
            };
            if let Err(e) = set(&mut self.model, v, *x, running) {
                return self.fail(&format!("{func}: {e}"));
            }
        }
        Fmi2Status::Ok
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn set_real(
        &mut self,
        vr: *const Fmi2ValueReference,
        n: usize,
        values: *const Fmi2Real,
    ) -> Fmi2Status {
        // SAFETY: the pointers are passed on under this function's own contract.
        unsafe {
            self.set_values("fmi2SetReal", VarType::Real, vr, n, values, |m, v, x, r| {
                m.set_real(v, x, r)
            })
        }
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn set_integer(
        &mut self,
        vr: *const Fmi2ValueReference,
        n: usize,
        values: *const Fmi2Integer,
    ) -> Fmi2Status {
        // SAFETY: the pointers are passed on under this function's own contract.
        unsafe {
            self.set_values(
                "fmi2SetInteger",
                VarType::Integer,
                vr,
                n,
                values,
                |m, v, x, r| m.set_integer(v, x, r),
            )
        }
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn set_boolean(
        &mut self,
        vr: *const Fmi2ValueReference,
        n: usize,
        values: *const Fmi2Boolean,
    ) -> Fmi2Status {
        // SAFETY: the pointers are passed on under this function's own contract.
        unsafe {
            self.set_values(
                "fmi2SetBoolean",
                VarType::Boolean,
                vr,
                n,
                values,
                |m, v, x, r| m.set_boolean(v, x != 0, r),
            )
        }
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn set_string(
        &mut self,
        vr: *const Fmi2ValueReference,
        n: usize,
        values: *const Fmi2String,
    ) -> Fmi2Status {
        let set = |m: &mut M, v: &Variable, p: Fmi2String, r: bool| {
            // SAFETY: each value is null or NUL-terminated (FMI contract).
            match unsafe { c_text(p) } {
                Some(s) => m.set_string(v, &s, r),
                None => Err(format!("`{}`: the value is a NULL string", v.name)),
            }
        };
        // SAFETY: the pointers are passed on under this function's own contract.
        unsafe { self.set_values("fmi2SetString", VarType::String, vr, n, values, set) }
    }

    pub fn do_step(&mut self, current: f64, h: f64) -> Fmi2Status {
        let func = "fmi2DoStep";
        if !current.is_finite() || !h.is_finite() {
            return self.fail(&format!(
                "{func}: currentCommunicationPoint = {current} and communicationStepSize = {h} must be finite"
            ));
        }
        if h <= 0.0 {
            return self.fail(&format!(
                "{func}: communicationStepSize must be > 0, got {h}"
            ));
        }
        let tol = 1e-9 * self.time.abs().max(1.0);
        if (current - self.time).abs() > tol {
            return self.fail(&format!(
                "{func}: currentCommunicationPoint = {current:.17} but the FMU is at t = {:.17}",
                self.time
            ));
        }
        let target = current + h;
        match self.model.do_step(target - self.start_time, &self.logger) {
            StepOutcome::Ok => {
                self.time = target;
                Fmi2Status::Ok
            }
            StepOutcome::Discard(e) => {
                self.state = State::StepFailed;
                self.logger.warning(&format!(
                    "{func}: step from t = {current} to {target} not completed: {e}; stopped at t = {}",
                    self.start_time + self.model.time()
                ));
                Fmi2Status::Discard
            }
            StepOutcome::Error(e) => {
                self.state = State::Error;
                self.fail(&format!("{func}: {e}"))
            }
        }
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn get_real_status(
        &mut self,
        kind: Fmi2StatusKind,
        value: *mut Fmi2Real,
    ) -> Fmi2Status {
        if value.is_null() {
            return self.fail("fmi2GetRealStatus: value is NULL");
        }
        if kind != FMI2_LAST_SUCCESSFUL_TIME {
            return self.fail(&format!(
                "fmi2GetRealStatus: status kind {kind} not supported (only fmi2LastSuccessfulTime = 2)"
            ));
        }
        // SAFETY: non-null; the importer passes room for one fmi2Real.
        unsafe { *value = self.start_time + self.model.time() };
        Fmi2Status::Ok
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn get_boolean_status(
        &mut self,
        kind: Fmi2StatusKind,
        value: *mut Fmi2Boolean,
    ) -> Fmi2Status {
        if value.is_null() {
            return self.fail("fmi2GetBooleanStatus: value is NULL");
        }
        if kind != FMI2_TERMINATED {
            return self.fail(&format!(
                "fmi2GetBooleanStatus: status kind {kind} not supported (only fmi2Terminated = 3)"
            ));
        }
        // The slave never asks to end the simulation (the stop rule is the `stopped` output).
        // SAFETY: non-null; the importer passes room for one fmi2Boolean.
        unsafe { *value = FMI2_FALSE };
        Fmi2Status::Ok
    }

    // ---- FMU states ----

    fn encode_state(&self) -> Vec<u8> {
        let body = self.model.save();
        let mut b = Vec::with_capacity(STATE_HEADER + body.len());
        b.extend_from_slice(STATE_MAGIC);
        b.extend_from_slice(&((STATE_HEADER + body.len()) as u64).to_le_bytes());
        b.extend_from_slice(&guid_hash::<M>().to_le_bytes());
        b.push(self.state as u8);
        b.extend_from_slice(&self.time.to_le_bytes());
        b.extend_from_slice(&self.start_time.to_le_bytes());
        b.extend_from_slice(&body);
        b
    }

    /// Check a header; returns the declared total length.
    fn check_header(bytes: &[u8]) -> Result<usize, String> {
        if bytes.len() < STATE_HEADER || &bytes[..8] != STATE_MAGIC {
            return Err("not a serialized ConcreteMPS FMU state (bad header)".into());
        }
        let mut u = [0u8; 8];
        u.copy_from_slice(&bytes[8..16]);
        let len = u64::from_le_bytes(u);
        u.copy_from_slice(&bytes[16..24]);
        if u64::from_le_bytes(u) != guid_hash::<M>() {
            return Err(
                "the state was saved by a different build of this FMU (GUID differs)".into(),
            );
        }
        if State::from_u8(bytes[24]).is_none() {
            return Err(format!(
                "bad FMI state byte {} in the serialized state",
                bytes[24]
            ));
        }
        usize::try_from(len).map_err(|_| format!("declared length {len} is too large"))
    }

    fn saved_ref(&self, func: &str, s: Fmi2FmuState) -> Result<&SavedState, String> {
        if s.is_null() {
            return Err(format!("{func}: FMUstate is NULL"));
        }
        if !self.saved.contains(&(s as usize)) {
            return Err(format!(
                "{func}: FMUstate was not created by this instance or was already freed"
            ));
        }
        // SAFETY: the address is in `saved`: a live Box<SavedState> owned by this instance.
        Ok(unsafe { &*(s as *const SavedState) })
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn get_fmu_state(&mut self, out: *mut Fmi2FmuState) -> Fmi2Status {
        let func = "fmi2GetFMUstate";
        if out.is_null() {
            return self.fail(&format!("{func}: FMUstate is NULL"));
        }
        let bytes = self.encode_state();
        // SAFETY: non-null; the importer passes a readable/writable fmi2FMUstate slot.
        let prev = unsafe { *out };
        if !prev.is_null() {
            if !self.saved.contains(&(prev as usize)) {
                return self.fail(&format!(
                    "{func}: *FMUstate is neither NULL nor a state of this instance"
                ));
            }
            // SAFETY: in `saved`: a live SavedState of this instance, reused in place as the standard allows.
            unsafe { (*(prev as *mut SavedState)).bytes = bytes };
        } else {
            let p = Box::into_raw(Box::new(SavedState { bytes })) as Fmi2FmuState;
            self.saved.insert(p as usize);
            // SAFETY: `out` is non-null and writable (checked above).
            unsafe { *out = p };
        }
        self.logger
            .event(&format!("{func}: state saved at t = {}", self.time));
        Fmi2Status::Ok
    }

    pub fn set_fmu_state(&mut self, s: Fmi2FmuState) -> Fmi2Status {
        let func = "fmi2SetFMUstate";
        let bytes = match self.saved_ref(func, s) {
            Ok(st) => st.bytes.clone(),
            Err(e) => return self.fail(&e),
        };
        if let Err(e) = Self::check_header(&bytes) {
            return self.fail(&format!("{func}: {e}"));
        }
        let state = State::from_u8(bytes[24]).unwrap_or(State::Error);
        let mut f = [0u8; 8];
        f.copy_from_slice(&bytes[25..33]);
        let time = f64::from_le_bytes(f);
        f.copy_from_slice(&bytes[33..41]);
        let start = f64::from_le_bytes(f);
        if let Err(e) = self.model.load(&bytes[STATE_HEADER..], &self.logger) {
            return self.fail(&format!("{func}: {e} (the instance is unchanged)"));
        }
        self.state = state;
        self.time = time;
        self.start_time = start;
        self.logger
            .event(&format!("{func}: state restored, t = {time}"));
        Fmi2Status::Ok
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn free_fmu_state(&mut self, s: *mut Fmi2FmuState) -> Fmi2Status {
        let func = "fmi2FreeFMUstate";
        if s.is_null() {
            return self.fail(&format!("{func}: FMUstate is NULL"));
        }
        // SAFETY: non-null; the importer passes a readable/writable fmi2FMUstate slot.
        let p = unsafe { *s };
        if p.is_null() {
            return Fmi2Status::Ok;
        }
        if !self.saved.remove(&(p as usize)) {
            return self.fail(&format!(
                "{func}: FMUstate was not created by this instance or was already freed"
            ));
        }
        // SAFETY: it was in `saved` (now removed): a Box<SavedState> freed exactly once.
        drop(unsafe { Box::from_raw(p as *mut SavedState) });
        // SAFETY: `s` is non-null and writable (checked above).
        unsafe { *s = std::ptr::null_mut() };
        Fmi2Status::Ok
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn serialized_size(
        &mut self,
        s: Fmi2FmuState,
        size: *mut usize,
    ) -> Fmi2Status {
        let func = "fmi2SerializedFMUstateSize";
        if size.is_null() {
            return self.fail(&format!("{func}: size is NULL"));
        }
        let n = match self.saved_ref(func, s) {
            Ok(st) => st.bytes.len(),
            Err(e) => return self.fail(&e),
        };
        // SAFETY: non-null; the importer passes room for one size_t.
        unsafe { *size = n };
        Fmi2Status::Ok
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn serialize(
        &mut self,
        s: Fmi2FmuState,
        buf: *mut Fmi2Byte,
        size: usize,
    ) -> Fmi2Status {
        let func = "fmi2SerializeFMUstate";
        let st = match self.saved_ref(func, s) {
            Ok(st) => st,
            Err(e) => return self.fail(&e),
        };
        let n = st.bytes.len();
        if size < n {
            return self.fail(&format!(
                "{func}: buffer of {size} bytes is smaller than the state ({n} bytes)"
            ));
        }
        if buf.is_null() {
            return self.fail(&format!("{func}: serializedState is NULL"));
        }
        // SAFETY: `buf` is non-null with room for `size` >= n bytes (FMI
        // contract); the source is our own Vec, so the ranges do not overlap.
        unsafe { std::ptr::copy_nonoverlapping(st.bytes.as_ptr(), buf as *mut u8, n) };
        Fmi2Status::Ok
    }

    /// # Safety
    /// Pointer arguments as the FMI 2.0 standard requires of the fmi2 function of the same name.
    pub(crate) unsafe fn deserialize(
        &mut self,
        buf: *const Fmi2Byte,
        size: usize,
        out: *mut Fmi2FmuState,
    ) -> Fmi2Status {
        let func = "fmi2DeSerializeFMUstate";
        if buf.is_null() || out.is_null() {
            return self.fail(&format!("{func}: serializedState or FMUstate is NULL"));
        }
        if size < STATE_HEADER {
            return self.fail(&format!(
                "{func}: {size} bytes is too short for a serialized state"
            ));
        }
        if size > MAX_STATE_BYTES {
            return self.fail(&format!(
                "{func}: size {size} exceeds the limit of {MAX_STATE_BYTES} bytes"
            ));
        }
        // SAFETY: the importer passes `size` >= STATE_HEADER readable bytes (FMI contract).
        let header = unsafe { std::slice::from_raw_parts(buf as *const u8, STATE_HEADER) };
        let declared = match Self::check_header(header) {
            Ok(n) => n,
            Err(e) => return self.fail(&format!("{func}: {e}")),
        };
        if declared != size {
            return self.fail(&format!(
                "{func}: size = {size} but the state declares {declared} bytes"
            ));
        }
        let mut bytes = Vec::new();
        if bytes.try_reserve_exact(size).is_err() {
            return self.fail(&format!("{func}: cannot allocate {size} bytes"));
        }
        // SAFETY: `size` readable bytes at `buf` (FMI contract).
        bytes.extend_from_slice(unsafe { std::slice::from_raw_parts(buf as *const u8, size) });
        let p = Box::into_raw(Box::new(SavedState { bytes })) as Fmi2FmuState;
        self.saved.insert(p as usize);
        // SAFETY: `out` is non-null and writable (checked above).
        unsafe { *out = p };
        Fmi2Status::Ok
    }
}
