//! Replace-in-place file writes that never leave a half-written or lost result.
//!
//! A [`Staged`] file is a temporary file in the target's own folder (so the final rename stays
//! on one file system); it is written through [`std::io::Write`] / [`std::io::Seek`] (a
//! `hound::WavWriter` can write into it), flushed and synced by [`Staged::commit`], and only
//! then renamed over the target. A write that fails midway (disk full, file-size limit,
//! `kill`) leaves the old target as it was, and the temporary file is removed when the
//! [`Staged`] is dropped. Several files that belong together (a bundle's WAV and manifest) are
//! committed by [`commit_all`]: every one is written and synced before the first rename.
//!
//! Not for the audio thread (allocates, does I/O). Temporary files: `tempfile` crate, created
//! with the permissions a plain `File::create` would give (0666 less the umask on Unix).

use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use tempfile::NamedTempFile;
use thiserror::Error;

/// A file could not be written (or its target is refused); the old file, if any, is intact.
#[derive(Debug, Error)]
#[error("cannot write {}: {reason}", .path.display())]
pub struct AtomicWriteError {
    /// The file that was to be written (the target, not the temporary file).
    pub(crate) path: PathBuf,
    /// Why.
    pub(crate) reason: String,
}

fn fail(path: &Path, reason: impl ToString) -> AtomicWriteError {
    AtomicWriteError {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    }
}

/// Refuses a target that cannot be a file: an existing directory, a path ending in a path
/// separator (`out/`, which `Path::file_name` would silently read as `out`), or a path
/// without a file name (`..`, `/`).
pub fn check_target(path: &Path) -> Result<(), AtomicWriteError> {
    let text = path.as_os_str().to_string_lossy();
    if text.ends_with('/') || text.ends_with(std::path::MAIN_SEPARATOR) {
        return Err(fail(
            path,
            "the path ends in a separator: name a file, not a directory",
        ));
    }
    if path.is_dir() {
        return Err(fail(path, "this is a directory: name a file"));
    }
    if path.file_name().is_none() {
        return Err(fail(path, "the path has no file name"));
    }
    Ok(())
}

/// A file being written beside its target, renamed over it by [`Staged::commit`].
#[derive(Debug)]
pub(crate) struct Staged {
    target: PathBuf,
    out: BufWriter<NamedTempFile>,
}

impl Staged {
    /// Starts writing `target`: checks it ([`check_target`]), creates its folder if needed and
    /// a temporary file in that folder (`.<name>.<random>.tmp`).
    pub(crate) fn create(target: impl AsRef<Path>) -> Result<Staged, AtomicWriteError> {
        let target = target.as_ref();
        check_target(target)?;
        let dir = match target.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        std::fs::create_dir_all(dir)
            .map_err(|e| fail(target, format!("{}: {e}", dir.display())))?;
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let prefix = format!(".{name}.");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".tmp");
        #[cfg(unix)]
        let perms = {
            use std::os::unix::fs::PermissionsExt;
            std::fs::Permissions::from_mode(0o666)
        };
        #[cfg(unix)]
        builder.permissions(perms);
        let file = builder.tempfile_in(dir).map_err(|e| {
            fail(
                target,
                format!("cannot create a temporary file in {}: {e}", dir.display()),
            )
        })?;
        Ok(Staged {
            target: target.to_path_buf(),
            out: BufWriter::new(file),
        })
    }

    /// The temporary file (for a writer that must reopen what it wrote; flush first).
    pub(crate) fn temp_path(&self) -> &Path {
        self.out.get_ref().path()
    }

    /// Flushes and syncs the temporary file (the step that meets a full disk).
    fn finish(self) -> Result<(NamedTempFile, PathBuf), AtomicWriteError> {
        let target = self.target;
        let file = self
            .out
            .into_inner()
            .map_err(|e| fail(&target, e.error()))?;
        file.as_file().sync_all().map_err(|e| fail(&target, e))?;
        Ok((file, target))
    }

    /// Flushes, syncs and renames the temporary file over the target.
    pub(crate) fn commit(self) -> Result<(), AtomicWriteError> {
        commit_all([self])
    }
}

impl Write for Staged {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.out.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

impl Seek for Staged {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.out.seek(pos)
    }
}

/// Commits files that belong together: all are flushed and synced first (a failure there
/// renames nothing and removes every temporary file), then renamed in the given order.
pub(crate) fn commit_all(files: impl IntoIterator<Item = Staged>) -> Result<(), AtomicWriteError> {
    let ready = files
        .into_iter()
        .map(Staged::finish)
        .collect::<Result<Vec<_>, _>>()?;
    for (file, target) in ready {
        file.persist(&target).map_err(|e| fail(&target, e.error))?;
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically (see the module docs).
pub fn write(path: impl AsRef<Path>, bytes: impl AsRef<[u8]>) -> Result<(), AtomicWriteError> {
    let mut staged = Staged::create(path)?;
    let target = staged.target.clone();
    staged
        .write_all(bytes.as_ref())
        .map_err(|e| fail(&target, e))?;
    staged.commit()
}
