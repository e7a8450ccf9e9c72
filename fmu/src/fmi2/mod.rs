//! A generic FMI 2.0 Co-Simulation layer over a small model contract, in the
//! style of the Modelica Reference-FMUs: the C exports ([`exports`]) check
//! pointers, the instance registry and the state machine ([`state`]), catch
//! panics, log through the importer's logger ([`logger`]), and hand the work to
//! a [`Model`]. The model declares its variables once ([`Variable`] table);
//! the same table drives the value-reference dispatch and the generated
//! `modelDescription.xml` ([`xml`]).

pub mod exports;
pub mod instance;
pub mod logger;
pub mod state;
pub mod types;
pub mod xml;

use std::path::PathBuf;

pub use logger::Logger;

/// The four FMI 2.0 scalar types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    Real,
    Integer,
    Boolean,
    String,
}

impl VarType {
    pub fn xml_name(self) -> &'static str {
        match self {
            VarType::Real => "Real",
            VarType::Integer => "Integer",
            VarType::Boolean => "Boolean",
            VarType::String => "String",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    Input,
    Output,
}

impl Causality {
    pub fn xml_name(self) -> &'static str {
        match self {
            Causality::Parameter => "parameter",
            Causality::Input => "input",
            Causality::Output => "output",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    Fixed,
    Tunable,
    Discrete,
    Continuous,
}

impl Variability {
    pub fn xml_name(self) -> &'static str {
        match self {
            Variability::Fixed => "fixed",
            Variability::Tunable => "tunable",
            Variability::Discrete => "discrete",
            Variability::Continuous => "continuous",
        }
    }
}

/// A start value (required for inputs and parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    String(&'static str),
}

/// One scalar variable of the model: the single source of both the
/// value-reference dispatch and `modelDescription.xml`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variable {
    pub name: &'static str,
    pub vr: u32,
    pub ty: VarType,
    pub causality: Causality,
    pub variability: Variability,
    pub start: Option<Start>,
    /// Name of a unit in [`ModelInfo::units`] (Real variables only).
    pub unit: Option<&'static str>,
    /// Inclusive `min` and `max` of a Real (written to modelDescription.xml,
    /// where importers show and enforce them); `None`: unbounded.
    pub bounds: Option<(f64, f64)>,
    pub description: &'static str,
}

impl Variable {
    /// May be set before and during initialization mode (it has a start value).
    pub fn settable_before_init(&self) -> bool {
        matches!(self.causality, Causality::Input | Causality::Parameter)
    }

    /// May be set at a communication point (inputs and tunable parameters).
    pub fn settable_while_stepping(&self) -> bool {
        self.causality == Causality::Input
            || (self.causality == Causality::Parameter && self.variability == Variability::Tunable)
    }
}

/// A unit and its SI base-unit exponents (kg, m, s).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnitDef {
    pub name: &'static str,
    pub kg: i32,
    pub m: i32,
    pub s: i32,
}

/// Everything `modelDescription.xml` says about a model.
#[derive(Debug, Clone, Copy)]
pub struct ModelInfo {
    pub model_name: &'static str,
    pub model_identifier: &'static str,
    pub description: &'static str,
    pub variables: &'static [Variable],
    pub units: &'static [UnitDef],
    /// (start, stop, step) of the default experiment (s).
    pub default_experiment: (f64, f64, f64),
}

impl ModelInfo {
    pub fn variable(&self, vr: u32) -> Option<&'static Variable> {
        self.variables.iter().find(|v| v.vr == vr)
    }
}

/// Log categories the FMU declares (and accepts in fmi2SetDebugLogging).
pub const LOG_CATEGORIES: &[(&str, &str)] = &[
    ("logStatusWarning", "Warnings (always logged)"),
    (
        "logStatusError",
        "Errors: bad values, illegal call sequences (always logged)",
    ),
    (
        "logEvents",
        "Instantiation, initialization, state save and restore",
    ),
    ("logAll", "Every message, including per-step information"),
];

/// Outcome of a communication step.
#[derive(Debug, Clone, PartialEq)]
pub enum StepOutcome {
    Ok,
    /// The step could not be completed; the model stopped at an earlier time
    /// (fmi2Discard, state stepFailed): the message says why.
    Discard(String),
    /// An error; the instance goes to the error state.
    Error(String),
}

/// The contract between the generic FMI layer and one model. Values reach the
/// model only after the layer has checked the value reference, the type, the
/// causality and the call sequence; the model checks the value itself and
/// returns a message naming the variable and the reason when it refuses it.
pub trait Model: Sized {
    fn info() -> &'static ModelInfo;

    /// A model with every variable at its start value.
    fn instantiate(resource_dir: Option<PathBuf>, log: &Logger) -> Self;

    fn get_real(&self, var: &Variable) -> Result<f64, String>;
    fn get_integer(&self, var: &Variable) -> Result<i32, String>;
    fn get_boolean(&self, var: &Variable) -> Result<bool, String>;
    fn get_string(&self, var: &Variable) -> Result<String, String>;

    /// `running`: called at a communication point (after initialization).
    /// On error the model is unchanged.
    fn set_real(&mut self, var: &Variable, value: f64, running: bool) -> Result<(), String>;
    fn set_integer(&mut self, var: &Variable, value: i32, running: bool) -> Result<(), String>;
    fn set_boolean(&mut self, var: &Variable, value: bool, running: bool) -> Result<(), String>;
    fn set_string(&mut self, var: &Variable, value: &str, running: bool) -> Result<(), String>;

    /// Build what the parameters describe; on error the model stays in
    /// initialization mode, unchanged, so a corrected value can be tried.
    fn exit_initialization(&mut self, log: &Logger) -> Result<(), String>;

    /// Advance to model time `t` (seconds since the start of the experiment).
    fn do_step(&mut self, t: f64, log: &Logger) -> StepOutcome;

    /// Model time reached (seconds since the start of the experiment).
    fn time(&self) -> f64;

    /// End of the run (flush recordings).
    fn terminate(&mut self, log: &Logger) -> Result<(), String>;

    /// The complete state as bytes, and back. `load` leaves the model
    /// unchanged when it fails.
    fn save(&self) -> Vec<u8>;
    fn load(&mut self, bytes: &[u8], log: &Logger) -> Result<(), String>;
}
