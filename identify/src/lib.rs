//! flexarm-identify (placeholder: filled by its issue).
#![warn(missing_docs)]
