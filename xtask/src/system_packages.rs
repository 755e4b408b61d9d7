//! The system packages the workspace needs beyond Rust, installed when missing.
//!
//! ALSA headers for cpal (feature `live`); X11/GL runtime and headers for the plugin's egui
//! editor (baseview loads libX11/libXcursor/libGL at run time); Xvfb and xwd for the editor
//! screenshot. On Debian-like systems missing packages are installed with apt-get, as root or
//! through sudo; elsewhere the list is printed and the build reports what it lacks.

use anyhow::{bail, Result};
use std::process::{Command, Stdio};

/// Debian package names.
pub const PACKAGES: [&str; 8] = [
    "libasound2-dev",
    "libx11-dev",
    "libx11-xcb-dev",
    "libxcursor-dev",
    "libxrandr-dev",
    "libgl-dev",
    "xvfb",
    "x11-apps",
];

/// Installs whichever of [`PACKAGES`] is missing. Does nothing when all are installed or when
/// the system has no dpkg (then it prints the list).
pub fn ensure_installed() -> Result<()> {
    if !cfg!(target_os = "linux") {
        return Ok(());
    }
    let missing: Vec<&str> = PACKAGES
        .iter()
        .copied()
        .filter(|p| !is_installed(p))
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    if !has_program("dpkg") || !has_program("apt-get") {
        eprintln!(
            "xtask: not a Debian-like system; install the equivalents of: {}",
            missing.join(" ")
        );
        return Ok(());
    }
    let as_root = Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false);
    let sudo: &[&str] = if as_root {
        &[]
    } else if has_program("sudo") {
        &["sudo"]
    } else {
        bail!(
            "missing system packages {} and neither root nor sudo: install them with \
             `apt-get install {}`",
            missing.join(" "),
            missing.join(" ")
        );
    };
    eprintln!("xtask: installing {}", missing.join(" "));
    apt(sudo, &["update", "-qq"])?;
    let mut install = vec!["install", "-y", "-qq"];
    install.extend(&missing);
    apt(sudo, &install)
}

fn apt(sudo: &[&str], args: &[&str]) -> Result<()> {
    // Through `env`, so that sudo's environment reset keeps the variable.
    let mut argv: Vec<&str> = sudo.to_vec();
    argv.extend(["env", "DEBIAN_FRONTEND=noninteractive", "apt-get"]);
    argv.extend(args);
    let status = Command::new(argv[0]).args(&argv[1..]).status()?;
    if !status.success() {
        bail!("`{}` failed: {status}", argv.join(" "));
    }
    Ok(())
}

/// dpkg says "install ok installed" (a package removed with its configuration left is not).
fn is_installed(package: &str) -> bool {
    Command::new("dpkg-query")
        .args(["-W", "-f=${Status}", package])
        .stderr(Stdio::null())
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).contains("install ok installed"))
        .unwrap_or(false)
}

fn has_program(name: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {name}")])
        .stdout(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}
