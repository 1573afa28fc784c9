//! flexarm-ingest (placeholder: filled by its issue).
#![warn(missing_docs)]
