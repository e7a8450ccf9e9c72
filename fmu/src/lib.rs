//! FMI 2.0 Co-Simulation FMU of concrete-mps (issue 3): pour rate and
//! rheology in, flow distance out.
//!
//! - [`fmi2`]: a generic FMI 2.0 layer (C types, the 34 exported functions,
//!   state machine, logger, XML generation) over a small [`fmi2::Model`] contract.
//! - [`model`]: the concrete-mps model: its variable table and the mapping
//!   onto [`concrete_mps::Simulation`].
//! - [`recording`]: the `mcap_path` hook.
//!
//! Build the `.fmu` with `cargo run --release -p concrete-mps-fmu --bin package-fmu`.

pub mod fmi2;
pub mod model;
pub mod recording;

/// The generated `modelDescription.xml`.
pub fn model_description() -> String {
    fmi2::xml::model_description(&model::INFO)
}

/// The GUID the binary checks at fmi2Instantiate.
pub fn guid() -> String {
    fmi2::xml::guid(&model::INFO)
}

#[cfg(test)]
mod tests;
