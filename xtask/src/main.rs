//! Build tasks of the voicecoil workspace.
//!
//! - `cargo xtask test`: every test on a fresh machine that has only Rust (see [`test`]).
//! - `cargo xtask bundle voicecoil-plugin --release`: `target/bundled/voicecoil-plugin.clap`
//!   and `.vst3` (nice-plug-xtask does the building and bundling).

mod cargo;
mod system_packages;
mod test;

fn main() -> nice_plug_xtask::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("test") => test::run(&args[1..]),
        _ => nice_plug_xtask::main_with_args("cargo xtask", args),
    }
}
