//! Atomic file writes: every writer of this workspace writes a temp file in the target's folder
//! and renames it into place, so a crash or a full disk never leaves a half-written output that
//! a later run would take for a finished one.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::{FeaturesError, Result};

/// Writes `path` atomically: creates the parent folder if needed, lets `write` fill a temp file
/// in that folder (buffered; it is `Write + Seek`), flushes it, then renames it over `path`. On
/// any error the temp file is removed and `path` is left as it was.
///
/// A killed or failing process therefore never leaves a partial `path`. There is no `fsync`:
/// it would cost about 10 ms a file (the prepare step writes hundreds of thousands), and what
/// it adds, durability across an OS crash or power loss, a rerun of the job restores anyway.
pub fn atomic_write<F>(path: impl AsRef<Path>, write: F) -> Result<()>
where
    F: FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
{
    let path = path.as_ref();
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(|e| FeaturesError::io(dir, e))?;
    let file_name = path.file_name().ok_or_else(|| FeaturesError::invalid(path, "not a file path (no file name)"))?;
    let mut prefix = std::ffi::OsString::from(".");
    prefix.push(file_name);
    prefix.push(".");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    // tempfile creates 0600 files and the rename keeps the mode: ask for what `File::create` gives
    // (0666 less the umask), so outputs stay readable by others as ordinary files are.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let tmp = builder.tempfile_in(dir).map_err(|e| FeaturesError::io(dir, e))?;
    let (file, tmp_path) = tmp.into_parts();
    let mut w = BufWriter::new(file);
    let result = write(&mut w).and_then(|()| w.flush());
    // `tmp_path` deletes the temp file when dropped, unless persisted below.
    result.map_err(|e| FeaturesError::io(path, e))?;
    drop(w);
    tmp_path.persist(path).map_err(|e| FeaturesError::io(path, e.error))?;
    Ok(())
}

/// [`atomic_write`] of a byte buffer.
pub fn atomic_write_bytes(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    atomic_write(path, |w| w.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_replaces_and_leaves_no_temp_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/a.txt");
        atomic_write_bytes(&p, b"one").unwrap();
        atomic_write_bytes(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(p.parent().unwrap()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.txt")]);
    }

    #[cfg(unix)]
    #[test]
    fn written_files_get_the_mode_of_ordinary_files() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let reference = dir.path().join("reference");
        std::fs::File::create(&reference).unwrap();
        let path = dir.path().join("atomic");
        atomic_write_bytes(&path, b"x").unwrap();
        let mode = |p: &std::path::Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&path), mode(&reference));
    }

    #[test]
    fn failed_write_keeps_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        atomic_write_bytes(&p, b"old").unwrap();
        let err = atomic_write(&p, |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("disk full"))
        })
        .unwrap_err();
        assert!(err.to_string().contains("a.txt"), "{err}");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
