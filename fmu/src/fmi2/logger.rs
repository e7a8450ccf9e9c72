//! Messages to the importer's `fmi2CallbackLogger`.
//!
//! The logger is printf-like. User data (scene paths, instance names, values)
//! must never be read as a format, so every call passes the constant format
//! `"%s"` and the pre-formatted message as the single vararg.

use std::ffi::{CStr, CString};

use super::types::{Fmi2CallbackFunctions, Fmi2Status};
use super::LOG_CATEGORIES;

/// The importer's callbacks and this instance's debug-logging settings.
pub struct Logger {
    callbacks: Option<Fmi2CallbackFunctions>,
    instance_name: CString,
    /// Debug logging switched on (fmi2Instantiate's loggingOn / fmi2SetDebugLogging).
    logging_on: bool,
    /// Enabled categories (indices into LOG_CATEGORIES); all when logging is on
    /// and no category was named.
    enabled: Vec<bool>,
    /// Messages are also kept here (unit tests; the last few for diagnostics).
    pub(crate) history: std::cell::RefCell<Vec<(Fmi2Status, String)>>,
}

const HISTORY_LEN: usize = 32;

/// A C string from text that may hold NUL bytes (they become spaces).
pub fn to_cstring(text: &str) -> CString {
    CString::new(text.replace('\0', " ")).unwrap_or_default()
}

impl Logger {
    pub fn new(
        callbacks: Option<Fmi2CallbackFunctions>,
        instance_name: &str,
        logging_on: bool,
    ) -> Self {
        Logger {
            callbacks,
            instance_name: to_cstring(instance_name),
            logging_on,
            enabled: vec![true; LOG_CATEGORIES.len()],
            history: std::cell::RefCell::new(Vec::new()),
        }
    }

    /// A logger that only keeps the history (unit tests).
    pub fn silent() -> Self {
        Logger::new(None, "test", true)
    }

    pub fn instance_name(&self) -> &CStr {
        &self.instance_name
    }

    /// fmi2SetDebugLogging: `categories` empty = all of them.
    pub fn set_debug_logging(&mut self, on: bool, categories: &[String]) -> Result<(), String> {
        let mut enabled = vec![categories.is_empty(); LOG_CATEGORIES.len()];
        for c in categories {
            match LOG_CATEGORIES.iter().position(|(n, _)| n == c) {
                Some(k) => enabled[k] = true,
                None => {
                    let known: Vec<&str> = LOG_CATEGORIES.iter().map(|(n, _)| *n).collect();
                    return Err(format!(
                        "unknown log category `{c}` (known: {})",
                        known.join(", ")
                    ));
                }
            }
        }
        self.logging_on = on;
        if on {
            self.enabled = enabled;
        }
        Ok(())
    }

    fn category_enabled(&self, category: &str) -> bool {
        let k = LOG_CATEGORIES.iter().position(|(n, _)| *n == category);
        let all = LOG_CATEGORIES.iter().position(|(n, _)| *n == "logAll");
        self.logging_on
            && (k.is_some_and(|k| self.enabled[k]) || all.is_some_and(|a| self.enabled[a]))
    }

    fn emit(&self, status: Fmi2Status, category: &str, message: &str) {
        {
            let mut h = self.history.borrow_mut();
            if h.len() >= HISTORY_LEN {
                h.remove(0);
            }
            h.push((status, message.to_string()));
        }
        let Some(cb) = self.callbacks else { return };
        let Some(logger) = cb.logger else { return };
        let category = to_cstring(category);
        let message = to_cstring(message);
        // SAFETY: `logger` is the importer's fmi2CallbackLogger, copied from the
        // fmi2CallbackFunctions it passed to fmi2Instantiate; the standard
        // requires it to stay callable for the instance's lifetime. Every
        // pointer passed is a NUL-terminated C string that outlives the call,
        // and the format "%s" consumes exactly the one `const char*` vararg.
        unsafe {
            logger(
                cb.component_environment,
                self.instance_name.as_ptr(),
                status,
                category.as_ptr(),
                c"%s".as_ptr(),
                message.as_ptr(),
            );
        }
    }

    /// Errors are always logged.
    pub fn error(&self, message: &str) {
        self.emit(Fmi2Status::Error, "logStatusError", message);
    }

    /// Warnings are always logged.
    pub fn warning(&self, message: &str) {
        self.emit(Fmi2Status::Warning, "logStatusWarning", message);
    }

    /// Instantiation, initialization, state save and restore (when enabled).
    pub fn event(&self, message: &str) {
        if self.category_enabled("logEvents") {
            self.emit(Fmi2Status::Ok, "logEvents", message);
        }
    }

    /// Per-call details (when logAll is enabled).
    pub fn debug(&self, message: &str) {
        if self.category_enabled("logAll") {
            self.emit(Fmi2Status::Ok, "logAll", message);
        }
    }

    /// Last message logged with this status or worse (tests, diagnostics).
    pub fn last_message(&self) -> Option<String> {
        self.history.borrow().last().map(|(_, m)| m.clone())
    }
}
