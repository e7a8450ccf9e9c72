//! FMI 2.0 Co-Simulation adapter (issue 3).
