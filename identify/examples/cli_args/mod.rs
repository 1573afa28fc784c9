//! The `--key value` flags of the identify examples (no argument parser needed for these).

/// The value after `key` in `args`, if `key` is given and followed by one.
pub fn flag(args: &[String], key: &str) -> Option<String> {
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1))
        .cloned()
}
