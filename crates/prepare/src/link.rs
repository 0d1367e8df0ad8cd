//! Carrying input files (image, ground truth, pose, K) into the prepared layout: a hard link where
//! the file system allows it (no bytes copied: VOID's images and ground truth are most of its
//! size), else a copy; either way through a temp name in the target folder and a rename, so the
//! target is never half there.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use structmdc_features::atomic_write;

use crate::error::FrameError;

static COUNTER: AtomicU64 = AtomicU64::new(0);

use structmdc_features::same_file;

/// Puts `src`'s content at `dst` (hard link when `hard_link` and possible, else copy). An error
/// names `src` when it cannot be read, `dst` when it cannot be written.
pub(crate) fn link_or_copy(src: &Path, dst: &Path, hard_link: bool) -> Result<(), FrameError> {
    if !src.is_file() {
        let e = std::fs::metadata(src).err().unwrap_or_else(|| std::io::Error::other("not a regular file"));
        return Err(FrameError::about(src, e));
    }
    // A symlinked input is carried as its target: `link(2)` on a symlink links the symlink
    // itself, and a relative one dangles once it sits in the output folder.
    let target = std::fs::canonicalize(src).map_err(|e| FrameError::about(src, e))?;
    let src = target.as_path();
    if hard_link {
        if same_file(src, dst) {
            return Ok(());
        }
        let dir = dst.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(|e| FrameError::about(dir, e))?;
        let name = dst.file_name().and_then(|n| n.to_str()).unwrap_or("file");
        let tmp = dir.join(format!(".{name}.{}.{}.link.tmp", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed)));
        if std::fs::hard_link(src, &tmp).is_ok() {
            return match std::fs::rename(&tmp, dst) {
                Ok(()) => Ok(()),
                Err(e) => {
                    let _ = std::fs::remove_file(&tmp);
                    Err(FrameError::about(dst, e))
                }
            };
        }
        // Cross-device, unsupported or forbidden: copy instead.
    }
    let mut file = std::fs::File::open(src).map_err(|e| FrameError::about(src, e))?;
    atomic_write(dst, |w| std::io::copy(&mut file, w).map(|_| ())).map_err(FrameError::features)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_or_copies_and_replaces() {
        let d = tempfile::tempdir().unwrap();
        let src = d.path().join("a.txt");
        std::fs::write(&src, b"hello").unwrap();
        for hard in [true, false] {
            let dst = d.path().join(format!("out{hard}/b.txt"));
            std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
            std::fs::write(&dst, b"old").unwrap();
            link_or_copy(&src, &dst, hard).unwrap();
            link_or_copy(&src, &dst, hard).unwrap(); // again: idempotent
            assert_eq!(std::fs::read(&dst).unwrap(), b"hello");
            assert_eq!(same_file(&src, &dst), hard, "hard={hard}");
            // No temp files left behind.
            assert_eq!(std::fs::read_dir(dst.parent().unwrap()).unwrap().count(), 1);
        }
    }

    /// A relative symlink (as data sets assembled from links have) is carried as its target: the
    /// output is a regular file with the content, never a dangling link.
    #[cfg(unix)]
    #[test]
    fn symlinked_source_is_carried_as_its_target() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(d.path().join("data/real")).unwrap();
        std::fs::create_dir_all(d.path().join("data/seq")).unwrap();
        std::fs::write(d.path().join("data/real/a.png"), b"pixels").unwrap();
        let link = d.path().join("data/seq/a.png");
        std::os::unix::fs::symlink("../real/a.png", &link).unwrap();
        for hard in [true, false] {
            let dst = d.path().join(format!("out{hard}/seq/a.png"));
            link_or_copy(&link, &dst, hard).unwrap();
            let meta = std::fs::symlink_metadata(&dst).unwrap();
            assert!(meta.file_type().is_file(), "hard={hard}: {meta:?}");
            assert_eq!(std::fs::read(&dst).unwrap(), b"pixels");
            assert_eq!(same_file(&d.path().join("data/real/a.png"), &dst), hard);
        }
    }

    #[test]
    fn missing_source_names_it() {
        let d = tempfile::tempdir().unwrap();
        let e = link_or_copy(&d.path().join("nope.png"), &d.path().join("x.png"), true).unwrap_err();
        assert!(e.file.ends_with("nope.png"));
        assert!(e.message.contains("nope.png"), "{}", e.message);
    }
}
