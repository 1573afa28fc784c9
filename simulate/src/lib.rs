//! flexarm-simulate (placeholder: filled by its issue).
#![warn(missing_docs)]
