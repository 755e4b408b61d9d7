//! `cargo xtask test [-- <test-harness args>]`: every test of the workspace, set-up included.
//!
//! 1. installs the missing system packages ([`crate::system_packages`]);
//! 2. builds every test (`cargo test --workspace --features voicecoil/live --no-run`, the
//!    `test` profile; the `live` feature for the live-stream test, in the same build);
//! 3. bundles the plugin library that build made into `target/bundled/` (the CLAP host tests
//!    load that file): the bundle costs no second compile of the dependency tree;
//! 4. `cargo test --workspace --features voicecoil/live`, with `CI` set so that a missing or
//!    stale bundle fails the host tests instead of skipping them.
//!
//! The bundle under test is the `test` profile's (optimised, with overflow checks, without
//! debug assertions); `cargo xtask bundle voicecoil-plugin --release` makes the one to ship.
//!
//! At the end it prints the wall time of each step and of each test binary, slowest first.

use crate::{cargo, system_packages};
use anyhow::{bail, Context, Result};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

/// The plugin package whose bundle the host tests load.
const PLUGIN: &str = "voicecoil-plugin";

pub fn run(args: &[String]) -> Result<()> {
    let harness: Vec<&str> = match args.iter().position(|a| a == "--") {
        Some(0) => args[1..].iter().map(String::as_str).collect(),
        None if args.is_empty() => Vec::new(),
        _ => bail!("usage: cargo xtask test [-- <test-harness args>]"),
    };
    let mut report = Report::default();
    // One build with the `live` feature serves every test: the code without the feature is
    // the same code minus `voicecoil::live` and `play` (clippy checks that build), and a
    // second build of voicecoil for the live-stream test alone cost minutes of CI.
    let workspace = ["test", "--workspace", "--features", "voicecoil/live"];

    report.step("system packages", system_packages::ensure_installed)?;
    let plugin_lib = report.step("build the tests", || build_tests(&workspace))?;
    report.step("bundle the plugin", || bundle(&plugin_lib))?;
    report.cargo_test(
        "cargo test --workspace --features live",
        &workspace,
        &harness,
    )?;

    report.print();
    Ok(())
}

/// `cargo <test_args> --no-run`: builds every test, and with them the plugin's cdylib (the
/// library the integration tests link against is built with all its crate types). Returns
/// the cdylib's path, read from cargo's JSON artifact messages.
fn build_tests(test_args: &[&str]) -> Result<PathBuf> {
    let mut cmd = cargo::command(test_args);
    cmd.args(["--no-run", "--message-format=json-render-diagnostics"])
        .stdout(Stdio::piped());
    eprintln!("xtask: {cmd:?}");
    let mut child = cmd.spawn()?;
    let stdout = child.stdout.take().expect("stdout is piped");
    let mut cdylib = None;
    for line in BufReader::new(stdout).lines() {
        let line = line?;
        if let Some(path) = plugin_cdylib(&line) {
            cdylib = Some(path);
        }
    }
    let status = child.wait()?;
    if !status.success() {
        bail!("building the tests failed: {status}");
    }
    cdylib.with_context(|| format!("cargo built no cdylib of {PLUGIN}"))
}

/// The cdylib file of [`PLUGIN`] if `line` is cargo's artifact message for it.
fn plugin_cdylib(line: &str) -> Option<PathBuf> {
    let msg: serde_json::Value = serde_json::from_str(line).ok()?;
    if msg["reason"] != "compiler-artifact" || msg["target"]["name"] != PLUGIN.replace('-', "_") {
        return None;
    }
    let kinds = msg["target"]["kind"].as_array()?;
    if !kinds.iter().any(|k| k == "cdylib") {
        return None;
    }
    msg["filenames"]
        .as_array()?
        .iter()
        .filter_map(|f| f.as_str())
        .find(|f| f.ends_with(std::env::consts::DLL_SUFFIX))
        .map(PathBuf::from)
}

/// Bundles `cdylib` into `target/bundled/` with nice-plug-xtask, which reads the library from
/// `target/debug/` (the directory of the `dev` and `test` profiles).
fn bundle(cdylib: &Path) -> Result<()> {
    let debug_dir = cargo::target_dir().join("debug");
    let name = format!(
        "{}{}{}",
        std::env::consts::DLL_PREFIX,
        PLUGIN.replace('-', "_"),
        std::env::consts::DLL_SUFFIX
    );
    let dest = debug_dir.join(name);
    if dest != cdylib {
        std::fs::copy(cdylib, &dest)
            .with_context(|| format!("copying {} to {}", cdylib.display(), dest.display()))?;
    }
    nice_plug_xtask::chdir_workspace_root()?;
    // No profile argument: nice-plug-xtask reads `target/debug`.
    nice_plug_xtask::bundle(&cargo::target_dir(), PLUGIN, &[], false)
}

/// Wall times of the steps and of the test binaries.
#[derive(Default)]
struct Report {
    steps: Vec<(String, Duration)>,
    binaries: Vec<(String, Duration)>,
}

impl Report {
    fn step<T>(&mut self, name: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        eprintln!("xtask: == {name}");
        let start = Instant::now();
        let out = f()?;
        self.steps.push((name.to_string(), start.elapsed()));
        Ok(out)
    }

    /// Runs `cargo <args> -- <harness>` with `CI` set, echoing cargo's stderr and timing each
    /// test binary from cargo's `Running …` line to the next one.
    fn cargo_test(&mut self, name: &str, args: &[&str], harness: &[&str]) -> Result<()> {
        eprintln!("xtask: == {name}");
        let mut cmd = cargo::command(args);
        // Every failing binary is reported, not only the first.
        cmd.arg("--no-fail-fast");
        if !harness.is_empty() {
            cmd.arg("--").args(harness);
        }
        cmd.env("CI", "1").stderr(Stdio::piped());
        eprintln!("xtask: {cmd:?}");
        let start = Instant::now();
        let mut child = cmd.spawn()?;
        let stderr = child.stderr.take().expect("stderr is piped");
        let mut current: Option<(String, Instant)> = None;
        let mut build_end = None;
        for line in BufReader::new(stderr).lines() {
            let line = line?;
            let _ = writeln!(std::io::stderr(), "{line}");
            let trimmed = line.trim_start();
            let binary = trimmed
                .strip_prefix("Running ")
                .or_else(|| trimmed.strip_prefix("Doc-tests "));
            if let Some(binary) = binary {
                let now = Instant::now();
                build_end.get_or_insert(now);
                if let Some((b, t)) = current.replace((binary.to_string(), now)) {
                    self.binaries.push((b, now - t));
                }
            }
        }
        let status = child.wait()?;
        let end = Instant::now();
        if let Some((b, t)) = current {
            self.binaries.push((b, end - t));
        }
        let build_end = build_end.unwrap_or(end);
        self.steps
            .push((format!("{name}: build"), build_end - start));
        self.steps.push((format!("{name}: run"), end - build_end));
        if !status.success() {
            self.print();
            bail!("{name} failed: {status}");
        }
        Ok(())
    }

    fn print(&self) {
        eprintln!("\nxtask: wall time per step");
        for (name, d) in &self.steps {
            eprintln!("  {:>8.1} s  {name}", d.as_secs_f64());
        }
        let mut binaries = self.binaries.clone();
        binaries.sort_by_key(|b| std::cmp::Reverse(b.1));
        eprintln!("xtask: wall time per test binary, slowest first");
        for (name, d) in &binaries {
            eprintln!("  {:>8.1} s  {name}", d.as_secs_f64());
        }
    }
}
