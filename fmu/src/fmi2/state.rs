//! The FMI 2.0 Co-Simulation state machine (standard, section 4.2.4): which
//! function may be called in which state. A call outside its states is an
//! fmi2Error with the logged reason "Illegal call sequence", and the state
//! does not change.

/// States of a Co-Simulation slave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    Instantiated = 1 << 0,
    InitializationMode = 1 << 1,
    StepComplete = 1 << 2,
    StepFailed = 1 << 3,
    StepCanceled = 1 << 4,
    Terminated = 1 << 5,
    Error = 1 << 6,
    Fatal = 1 << 7,
}

impl State {
    pub fn name(self) -> &'static str {
        match self {
            State::Instantiated => "instantiated",
            State::InitializationMode => "initialization mode",
            State::StepComplete => "step complete",
            State::StepFailed => "step failed",
            State::StepCanceled => "step canceled",
            State::Terminated => "terminated",
            State::Error => "error",
            State::Fatal => "fatal",
        }
    }

    pub fn from_u8(b: u8) -> Option<State> {
        [
            State::Instantiated,
            State::InitializationMode,
            State::StepComplete,
            State::StepFailed,
            State::StepCanceled,
            State::Terminated,
            State::Error,
            State::Fatal,
        ]
        .into_iter()
        .find(|s| *s as u8 == b)
    }
}

/// A set of states, as a bit mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mask(pub u32);

impl Mask {
    pub fn contains(self, s: State) -> bool {
        self.0 & (s as u32) != 0
    }
}

use State::*;

const fn mask(states: &[State]) -> Mask {
    let mut m = 0;
    let mut k = 0;
    while k < states.len() {
        m |= states[k] as u32;
        k += 1;
    }
    Mask(m)
}

/// Every state but fatal.
pub const ANY_BUT_FATAL: Mask = mask(&[
    Instantiated,
    InitializationMode,
    StepComplete,
    StepFailed,
    StepCanceled,
    Terminated,
    Error,
]);
pub const SET_DEBUG_LOGGING: Mask = ANY_BUT_FATAL;
pub const SETUP_EXPERIMENT: Mask = mask(&[Instantiated]);
pub const ENTER_INITIALIZATION_MODE: Mask = mask(&[Instantiated]);
pub const EXIT_INITIALIZATION_MODE: Mask = mask(&[InitializationMode]);
pub const TERMINATE: Mask = mask(&[StepComplete, StepFailed]);
pub const RESET: Mask = ANY_BUT_FATAL;
pub const GET_VALUES: Mask = mask(&[
    InitializationMode,
    StepComplete,
    StepFailed,
    StepCanceled,
    Terminated,
    Error,
]);
pub const SET_VALUES: Mask = mask(&[Instantiated, InitializationMode, StepComplete]);
/// Saving a state is refused in the error state (nothing sound to save).
pub const GET_FMU_STATE: Mask = mask(&[
    Instantiated,
    InitializationMode,
    StepComplete,
    StepFailed,
    StepCanceled,
    Terminated,
]);
/// Restoring a state is the way out of the error state.
pub const SET_FMU_STATE: Mask = ANY_BUT_FATAL;
pub const FREE_FMU_STATE: Mask = ANY_BUT_FATAL;
pub const SERIALIZE: Mask = ANY_BUT_FATAL;
pub const GET_DIRECTIONAL_DERIVATIVE: Mask = GET_VALUES;
pub const SET_REAL_INPUT_DERIVATIVES: Mask = SET_VALUES;
pub const GET_REAL_OUTPUT_DERIVATIVES: Mask =
    mask(&[StepComplete, StepFailed, StepCanceled, Terminated, Error]);
pub const DO_STEP: Mask = mask(&[StepComplete]);
/// fmi2CancelStep is only legal while a step is pending; this FMU never
/// returns fmi2Pending, so it is never legal.
pub const CANCEL_STEP: Mask = Mask(0);
pub const GET_STATUS: Mask = mask(&[StepComplete, StepFailed, StepCanceled, Terminated]);

/// `Ok(())` when `func` may be called in `state`, else the message to log.
pub fn check(func: &str, state: State, allowed: Mask) -> Result<(), String> {
    if allowed.contains(state) {
        Ok(())
    } else {
        Err(format!(
            "{func}: Illegal call sequence: not allowed in the {} state",
            state.name()
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn do_step_only_after_initialization() {
        assert!(check("fmi2DoStep", Instantiated, DO_STEP).is_err());
        assert!(check("fmi2DoStep", InitializationMode, DO_STEP).is_err());
        assert!(check("fmi2DoStep", StepComplete, DO_STEP).is_ok());
        assert!(check("fmi2DoStep", Terminated, DO_STEP).is_err());
        let msg = check("fmi2DoStep", Terminated, DO_STEP).unwrap_err();
        assert!(
            msg.contains("Illegal call sequence") && msg.contains("terminated"),
            "{msg}"
        );
    }

    #[test]
    fn initialization_sequence() {
        assert!(check("x", Instantiated, SETUP_EXPERIMENT).is_ok());
        assert!(check("x", InitializationMode, SETUP_EXPERIMENT).is_err());
        assert!(check("x", Instantiated, ENTER_INITIALIZATION_MODE).is_ok());
        assert!(check("x", StepComplete, ENTER_INITIALIZATION_MODE).is_err());
        assert!(check("x", InitializationMode, EXIT_INITIALIZATION_MODE).is_ok());
        assert!(check("x", Instantiated, EXIT_INITIALIZATION_MODE).is_err());
        assert!(check("x", Instantiated, GET_VALUES).is_err());
        assert!(check("x", Instantiated, SET_VALUES).is_ok());
        assert!(check("x", Terminated, SET_VALUES).is_err());
    }

    #[test]
    fn fatal_allows_nothing_and_error_allows_recovery() {
        for m in [
            ANY_BUT_FATAL,
            GET_VALUES,
            SET_VALUES,
            DO_STEP,
            RESET,
            SET_FMU_STATE,
        ] {
            assert!(!m.contains(Fatal));
        }
        assert!(RESET.contains(Error));
        assert!(SET_FMU_STATE.contains(Error));
        assert!(!GET_FMU_STATE.contains(Error));
        assert!(!DO_STEP.contains(Error));
        assert_eq!(CANCEL_STEP.0, 0);
    }

    #[test]
    fn state_bytes_round_trip() {
        for s in [
            Instantiated,
            InitializationMode,
            StepComplete,
            StepFailed,
            StepCanceled,
            Terminated,
            Error,
            Fatal,
        ] {
            assert_eq!(State::from_u8(s as u8), Some(s));
        }
        assert_eq!(State::from_u8(0), None);
        assert_eq!(State::from_u8(3), None);
    }
}
