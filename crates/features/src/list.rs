//! VOID list files: one path a line (`train_image.txt`, `test_sparse_depth.txt`, ...).
//!
//! The release's lists live in `void_150/` and their entries are relative to the folder
//! *holding* `void_150/` (`void_150/data/<seq>/image/<ts>.png`); docs/method.md §7 also accepts
//! entries relative to `void_150/` itself (`data/<seq>/image/<ts>.png`). Both resolve here.

use std::io::Write;
use std::path::{Component, Path, PathBuf};

use crate::text_io::read_text;
use crate::{atomic_write, FeaturesError, Result};

/// The entries of a list file as written (trimmed; blank lines and `#` comment lines skipped).
pub fn read_list_raw(path: impl AsRef<Path>) -> Result<Vec<PathBuf>> {
    let path = path.as_ref();
    Ok(read_text(path)?.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')).map(PathBuf::from).collect())
}

fn parent_or_dot(p: &Path) -> &Path {
    match p.parent() {
        Some(q) if !q.as_os_str().is_empty() => q,
        _ => Path::new("."),
    }
}

/// Resolves one list entry against the density folder `density_dir` (e.g. `.../void_150`):
/// absolute entries stay; otherwise the first existing of `density_dir/../entry` and
/// `density_dir/entry`; if neither exists (a missing file, reported later by
/// [`check_list_entries_exist`]), the one the entry's first component suggests
/// (`void_150/...` is relative to the parent).
pub fn resolve_list_entry(density_dir: &Path, entry: &Path) -> PathBuf {
    if entry.is_absolute() {
        return entry.to_path_buf();
    }
    let from_root = parent_or_dot(density_dir).join(entry);
    let from_density = density_dir.join(entry);
    if from_root.exists() {
        return from_root;
    }
    if from_density.exists() {
        return from_density;
    }
    let first = entry.components().next();
    match (first, density_dir.file_name()) {
        (Some(Component::Normal(c)), Some(name)) if c == name => from_root,
        _ => from_density,
    }
}

/// Reads a list file and resolves its entries (see [`resolve_list_entry`]), taking the list's
/// own folder as the density folder, as in the release.
pub fn read_list(path: impl AsRef<Path>) -> Result<Vec<PathBuf>> {
    let path = path.as_ref();
    read_list_in(path, parent_or_dot(path))
}

/// [`read_list`] with an explicit density folder (for lists kept elsewhere).
pub fn read_list_in(path: impl AsRef<Path>, density_dir: impl AsRef<Path>) -> Result<Vec<PathBuf>> {
    let density_dir = density_dir.as_ref();
    Ok(read_list_raw(path)?.iter().map(|e| resolve_list_entry(density_dir, e)).collect())
}

/// Writes a list file, one entry a line with `/` separators, exactly as given (callers pass
/// paths relative to the folder holding `void_<density>/`, as the release does).
pub fn write_list<P: AsRef<Path>>(path: impl AsRef<Path>, entries: &[P]) -> Result<()> {
    let path = path.as_ref();
    let mut lines = Vec::with_capacity(entries.len());
    for (i, e) in entries.iter().enumerate() {
        let e = e.as_ref();
        let mut parts = Vec::new();
        for c in e.components() {
            let s = c
                .as_os_str()
                .to_str()
                .ok_or_else(|| FeaturesError::invalid(path, format!("entry {i} ({}) is not valid UTF-8", e.display())))?;
            parts.push(if matches!(c, Component::RootDir) { String::new() } else { s.to_string() });
        }
        let line = parts.join("/");
        if line.is_empty() || line.contains('\n') || line.trim() != line {
            return Err(FeaturesError::invalid(path, format!("entry {i} ({line:?}) cannot be a list line")));
        }
        lines.push(line);
    }
    atomic_write(path, |w| lines.iter().try_for_each(|l| writeln!(w, "{l}")))
}

/// Checks every (resolved) entry exists: the first missing one is
/// [`FeaturesError::MissingListEntry`] with its 0-based index.
pub fn check_list_entries_exist(list: impl AsRef<Path>, entries: &[PathBuf]) -> Result<()> {
    match entries.iter().position(|e| !e.exists()) {
        Some(index) => Err(FeaturesError::MissingListEntry { list: list.as_ref().to_path_buf(), index, entry: entries[index].clone() }),
        None => Ok(()),
    }
}

/// Checks that parallel lists (image / sparse_depth / validity_map / ground_truth / intrinsics
/// ...) have equal lengths: the first list that differs from the first one is
/// [`FeaturesError::ListLengthMismatch`].
pub fn check_equal_lengths(lists: &[(&Path, usize)]) -> Result<()> {
    let Some(&(first, expected)) = lists.first() else { return Ok(()) };
    match lists.iter().find(|(_, n)| *n != expected) {
        Some(&(list, found)) => {
            Err(FeaturesError::ListLengthMismatch { list: list.to_path_buf(), found, other: first.to_path_buf(), expected })
        }
        None => Ok(()),
    }
}
