//! The `flexarm` binary: parses arguments, calls `commands::<name>::run`, picks the exit code.

fn main() {
    eprintln!("flexarm: no commands are built yet");
    std::process::exit(2);
}
