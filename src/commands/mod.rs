//! One module per command; each has `Args` (clap) and `run(args) -> anyhow::Result<()>`.

pub mod ingest;
pub mod inspect;
