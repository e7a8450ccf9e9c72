//! The 34 functions of FMI 2.0 Co-Simulation (common + CS), with the exact C
//! ABI of `fmi2Functions.h`. Each forwards to the generic layer in
//! [`super::instance`], which checks the component, the call sequence and the
//! pointers, and catches panics. The safety contract of every function is the
//! one the FMI 2.0 standard states for it (valid pointers and lengths from the
//! importer, no concurrent calls on one instance).
#![allow(non_snake_case)]
#![allow(clippy::missing_safety_doc)]

use std::ffi::c_char;

use super::instance::{self, call};
use super::state;
use super::types::*;

type M = crate::model::ConcreteMps;

/// Log and refuse a function this FMU does not provide.
fn unsupported(c: Fmi2Component, func: &str, allowed: state::Mask, why: &str) -> Fmi2Status {
    call::<M>(c, func, allowed, |inst| {
        inst.logger.error(&format!("{func}: not supported: {why}"));
        Fmi2Status::Error
    })
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    TYPES_PLATFORM.as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    FMI_VERSION.as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: Fmi2Component,
    logging_on: Fmi2Boolean,
    n_categories: usize,
    categories: *const Fmi2String,
) -> Fmi2Status {
    call::<M>(c, "fmi2SetDebugLogging", state::SET_DEBUG_LOGGING, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.set_debug_logging(logging_on, n_categories, categories) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: Fmi2String,
    fmu_type: Fmi2Type,
    fmu_guid: Fmi2String,
    fmu_resource_location: Fmi2String,
    functions: *const Fmi2CallbackFunctions,
    visible: Fmi2Boolean,
    logging_on: Fmi2Boolean,
) -> Fmi2Component {
    // SAFETY: the arguments come unchanged from the importer, which the FMI
    // contract binds to pass null or valid strings and callback struct.
    unsafe {
        instance::instantiate::<M>(
            instance_name,
            fmu_type,
            fmu_guid,
            fmu_resource_location,
            functions,
            visible,
            logging_on,
        )
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: Fmi2Component) {
    instance::free_instance::<M>(c)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: Fmi2Component,
    _tolerance_defined: Fmi2Boolean,
    _tolerance: Fmi2Real,
    start_time: Fmi2Real,
    stop_time_defined: Fmi2Boolean,
    stop_time: Fmi2Real,
) -> Fmi2Status {
    call::<M>(c, "fmi2SetupExperiment", state::SETUP_EXPERIMENT, |i| {
        i.setup_experiment(start_time, stop_time_defined, stop_time)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: Fmi2Component) -> Fmi2Status {
    call::<M>(
        c,
        "fmi2EnterInitializationMode",
        state::ENTER_INITIALIZATION_MODE,
        |i| i.enter_initialization_mode(),
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Fmi2Component) -> Fmi2Status {
    call::<M>(
        c,
        "fmi2ExitInitializationMode",
        state::EXIT_INITIALIZATION_MODE,
        |i| i.exit_initialization_mode(),
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: Fmi2Component) -> Fmi2Status {
    call::<M>(c, "fmi2Terminate", state::TERMINATE, |i| i.terminate())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: Fmi2Component) -> Fmi2Status {
    call::<M>(c, "fmi2Reset", state::RESET, |i| i.reset())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2Real,
) -> Fmi2Status {
    call::<M>(c, "fmi2GetReal", state::GET_VALUES, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.get_real(vr, nvr, value) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2Integer,
) -> Fmi2Status {
    call::<M>(c, "fmi2GetInteger", state::GET_VALUES, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.get_integer(vr, nvr, value) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2Boolean,
) -> Fmi2Status {
    call::<M>(c, "fmi2GetBoolean", state::GET_VALUES, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.get_boolean(vr, nvr, value) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2String,
) -> Fmi2Status {
    call::<M>(c, "fmi2GetString", state::GET_VALUES, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.get_string(vr, nvr, value) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2Real,
) -> Fmi2Status {
    call::<M>(c, "fmi2SetReal", state::SET_VALUES, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.set_real(vr, nvr, value) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2Integer,
) -> Fmi2Status {
    call::<M>(c, "fmi2SetInteger", state::SET_VALUES, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.set_integer(vr, nvr, value) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2Boolean,
) -> Fmi2Status {
    call::<M>(c, "fmi2SetBoolean", state::SET_VALUES, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.set_boolean(vr, nvr, value) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2String,
) -> Fmi2Status {
    call::<M>(c, "fmi2SetString", state::SET_VALUES, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.set_string(vr, nvr, value) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(
    c: Fmi2Component,
    fmu_state: *mut Fmi2FmuState,
) -> Fmi2Status {
    call::<M>(c, "fmi2GetFMUstate", state::GET_FMU_STATE, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.get_fmu_state(fmu_state) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: Fmi2Component, fmu_state: Fmi2FmuState) -> Fmi2Status {
    call::<M>(c, "fmi2SetFMUstate", state::SET_FMU_STATE, |i| {
        i.set_fmu_state(fmu_state)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(
    c: Fmi2Component,
    fmu_state: *mut Fmi2FmuState,
) -> Fmi2Status {
    call::<M>(c, "fmi2FreeFMUstate", state::FREE_FMU_STATE, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.free_fmu_state(fmu_state) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: Fmi2Component,
    fmu_state: Fmi2FmuState,
    size: *mut usize,
) -> Fmi2Status {
    call::<M>(c, "fmi2SerializedFMUstateSize", state::SERIALIZE, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.serialized_size(fmu_state, size) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: Fmi2Component,
    fmu_state: Fmi2FmuState,
    serialized_state: *mut Fmi2Byte,
    size: usize,
) -> Fmi2Status {
    call::<M>(c, "fmi2SerializeFMUstate", state::SERIALIZE, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.serialize(fmu_state, serialized_state, size) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: Fmi2Component,
    serialized_state: *const Fmi2Byte,
    size: usize,
    fmu_state: *mut Fmi2FmuState,
) -> Fmi2Status {
    call::<M>(c, "fmi2DeSerializeFMUstate", state::SERIALIZE, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.deserialize(serialized_state, size, fmu_state) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: Fmi2Component,
    _v_unknown_ref: *const Fmi2ValueReference,
    _n_unknown: usize,
    _v_known_ref: *const Fmi2ValueReference,
    _n_known: usize,
    _dv_known: *const Fmi2Real,
    _dv_unknown: *mut Fmi2Real,
) -> Fmi2Status {
    unsupported(
        c,
        "fmi2GetDirectionalDerivative",
        state::GET_DIRECTIONAL_DERIVATIVE,
        "a particle simulation has no partial derivatives (providesDirectionalDerivative=false)",
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    _nvr: usize,
    _order: *const Fmi2Integer,
    _value: *const Fmi2Real,
) -> Fmi2Status {
    unsupported(
        c,
        "fmi2SetRealInputDerivatives",
        state::SET_REAL_INPUT_DERIVATIVES,
        "inputs are held constant over a step (canInterpolateInputs=false)",
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    _nvr: usize,
    _order: *const Fmi2Integer,
    _value: *mut Fmi2Real,
) -> Fmi2Status {
    unsupported(
        c,
        "fmi2GetRealOutputDerivatives",
        state::GET_REAL_OUTPUT_DERIVATIVES,
        "output derivatives are not provided (maxOutputDerivativeOrder=0)",
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: Fmi2Component,
    current_communication_point: Fmi2Real,
    communication_step_size: Fmi2Real,
    _no_set_fmu_state_prior_to_current_point: Fmi2Boolean,
) -> Fmi2Status {
    call::<M>(c, "fmi2DoStep", state::DO_STEP, |i| {
        i.do_step(current_communication_point, communication_step_size)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: Fmi2Component) -> Fmi2Status {
    call::<M>(c, "fmi2CancelStep", state::ANY_BUT_FATAL, |i| {
        i.logger.error(
            "fmi2CancelStep: Illegal call sequence: no step is pending (fmi2DoStep always completes before it returns)",
        );
        Fmi2Status::Error
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(
    c: Fmi2Component,
    _kind: Fmi2StatusKind,
    _value: *mut Fmi2Status,
) -> Fmi2Status {
    unsupported(
        c,
        "fmi2GetStatus",
        state::GET_STATUS,
        "fmi2DoStep never returns fmi2Pending, so there is no asynchronous status",
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: Fmi2Component,
    kind: Fmi2StatusKind,
    value: *mut Fmi2Real,
) -> Fmi2Status {
    call::<M>(c, "fmi2GetRealStatus", state::GET_STATUS, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.get_real_status(kind, value) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: Fmi2Component,
    _kind: Fmi2StatusKind,
    _value: *mut Fmi2Integer,
) -> Fmi2Status {
    unsupported(
        c,
        "fmi2GetIntegerStatus",
        state::GET_STATUS,
        "no integer status kind is defined for Co-Simulation",
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: Fmi2Component,
    kind: Fmi2StatusKind,
    value: *mut Fmi2Boolean,
) -> Fmi2Status {
    call::<M>(c, "fmi2GetBooleanStatus", state::GET_STATUS, |i| {
        // SAFETY: the importer\'s pointers are passed on unchanged under the FMI contract.
        unsafe { i.get_boolean_status(kind, value) }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: Fmi2Component,
    _kind: Fmi2StatusKind,
    _value: *mut Fmi2String,
) -> Fmi2Status {
    unsupported(
        c,
        "fmi2GetStringStatus",
        state::GET_STATUS,
        "fmi2PendingStatus has no meaning: fmi2DoStep never returns fmi2Pending",
    )
}
