//! The `--key value` flags of the identify examples (no argument parser needed for these).

/// The value after `key` in `args`, if `key` is given and followed by one.
pub fn flag(args: &[String], key: &str) -> Option<String> {
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

/// `--generator modal|fe[:N]` (default modal; the FE link of N elements, default 12, every
/// mode), and whether the campaigns are of other physics than the fitted model's (`--spread`
/// or the FE).
#[allow(dead_code)]
pub fn generator(args: &[String]) -> (flexarm_datasets::Generator, bool) {
    let g = match flag(args, "--generator").as_deref() {
        None | Some("modal") => flexarm_datasets::Generator::Modal,
        Some(g) if g.starts_with("fe") => flexarm_datasets::Generator::Fe {
            elements: g
                .strip_prefix("fe:")
                .map_or(12, |n| n.parse().expect("--generator fe:N")),
            modes: None,
        },
        Some(other) => panic!("--generator {other}: expected modal or fe[:N]"),
    };
    let foreign = args.iter().any(|a| a == "--spread") || g != flexarm_datasets::Generator::Modal;
    (g, foreign)
}
