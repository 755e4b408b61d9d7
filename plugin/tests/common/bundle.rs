//! Where the built CLAP bundle lies: `VOICECOIL_CLAP` if set, else
//! `<CARGO_TARGET_DIR or ../target>/bundled/voicecoil-plugin.clap`. Shared by the host tests
//! and the editor screenshot example (which includes this file by path).

use std::path::PathBuf;

/// Where the built CLAP bundle is expected.
pub fn bundle_path() -> PathBuf {
    if let Ok(p) = std::env::var("VOICECOIL_CLAP") {
        return PathBuf::from(p);
    }
    let target = std::env::var("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target"));
    target.join("bundled/voicecoil-plugin.clap")
}
