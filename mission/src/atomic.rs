//! Files written whole or not at all, and files that could not be read kept
//! aside rather than overwritten: the one implementation every saved state
//! uses (plans, parameters, signing keys, plan files the tools write).
//!
//! [`write`] puts the bytes in a temporary file of the same directory
//! (`.NAME.XXXXXX.tmp`, by the `tempfile` crate), flushes it to disk,
//! renames it over the target and syncs the directory: a crash or `kill -9`
//! at any moment leaves the old file or the new one. A temporary file left
//! by a killed writer is removed by [`clean_stale`] when the owner starts
//! again. [`set_aside`] renames a file that could not be used to
//! `NAME.corrupt-N`, with an N not used before, so that nothing a user made
//! is ever lost to a later save.

use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// The directory a path lives in (`.` for a bare file name).
fn dir_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn file_name(path: &Path) -> io::Result<String> {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "the path has no file name"))
}

/// Writes `bytes` to `path` atomically (see the module docs). The
/// directory must exist.
pub fn write(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_file(path, bytes, false)
}

/// [`write`] for a secret (a signing key): the file is readable and
/// writable by its owner only (mode 0600) from the moment it exists, the
/// temporary file included.
pub fn write_private(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_file(path, bytes, true)
}

fn write_file(path: &Path, bytes: &[u8], private: bool) -> io::Result<()> {
    let dir = dir_of(path);
    let prefix = format!(".{}.", file_name(path)?);
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    if private {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(fs::Permissions::from_mode(0o600));
    }
    #[cfg(not(unix))]
    let _ = private;
    let mut tmp = builder.tempfile_in(&dir)?;
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    // The rename itself is durable once the directory is synced; not every
    // platform can open a directory.
    if let Ok(d) = fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// True when `name` is one of [`write`]'s temporary files.
fn is_temp_name(name: &str) -> bool {
    name.starts_with('.') && name.ends_with(".tmp")
}

/// Removes the temporary files a killed writer left in `dir`; returns what
/// was removed. Call it when the directory's owner starts, before writing.
pub fn clean_stale(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let is_file = e.file_type().is_ok_and(|t| t.is_file());
        if is_file && is_temp_name(&name) && fs::remove_file(e.path()).is_ok() {
            removed.push(e.path());
        }
    }
    removed.sort();
    removed
}

/// Renames `path` to `NAME.corrupt-N` beside it, N the first number not in
/// use, and returns the new path.
pub fn set_aside(path: &Path) -> io::Result<PathBuf> {
    let name = file_name(path)?;
    let dir = dir_of(path);
    for n in 1..10_000 {
        let to = dir.join(format!("{name}.corrupt-{n}"));
        if !to.exists() {
            fs::rename(path, &to)?;
            return Ok(to);
        }
    }
    Err(io::Error::other(format!(
        "{name}: ten thousand copies set aside already"
    )))
}

/// Checks that `dir` can take a new file, as [`write`] would make one.
pub fn check_writable(dir: &Path) -> io::Result<()> {
    fs::create_dir_all(dir)?;
    let probe = dir.join(".write-check");
    write(&probe, b"ok\n")?;
    fs::remove_file(&probe)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicU32, Ordering};

    fn temp_dir() -> PathBuf {
        static N: AtomicU32 = AtomicU32::new(0);
        let d = std::env::temp_dir().join(format!(
            "atomic-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_write_replaces_the_file_whole_and_leaves_no_temporary_behind() {
        let d = temp_dir();
        let p = d.join("plan.json");
        write(&p, b"old").unwrap();
        write(&p, b"new").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"new");
        let names: Vec<_> = fs::read_dir(&d)
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("plan.json")]);
        fs::remove_dir_all(&d).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn a_private_file_is_its_owners_only() {
        use std::os::unix::fs::PermissionsExt;
        let d = temp_dir();
        let p = d.join("signing.key");
        write_private(&p, b"secret").unwrap();
        write_private(&p, b"secret 2").unwrap();
        let mode = fs::metadata(&p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(fs::read(&p).unwrap(), b"secret 2");
        fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn stale_temporaries_are_cleaned_and_nothing_else() {
        let d = temp_dir();
        fs::write(d.join(".plan.json.Ab12Cd.tmp"), b"half").unwrap();
        fs::write(d.join(".mission.json.tmp-4242.tmp"), b"half").unwrap();
        fs::write(d.join("plan.json"), b"keep").unwrap();
        fs::write(d.join("notes.tmp"), b"keep").unwrap();
        let removed = clean_stale(&d);
        assert_eq!(removed.len(), 2);
        assert!(d.join("plan.json").exists() && d.join("notes.tmp").exists());
        assert!(clean_stale(&d.join("missing")).is_empty());
        fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn every_file_set_aside_gets_a_name_of_its_own() {
        let d = temp_dir();
        let p = d.join("params.txt");
        fs::write(&p, b"first").unwrap();
        let a = set_aside(&p).unwrap();
        fs::write(&p, b"second").unwrap();
        let b = set_aside(&p).unwrap();
        assert_ne!(a, b);
        assert_eq!(fs::read(&a).unwrap(), b"first");
        assert_eq!(fs::read(&b).unwrap(), b"second");
        assert!(!p.exists());
        fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_unwritable_directory_is_an_error_and_a_writable_one_is_left_clean() {
        let d = temp_dir();
        check_writable(&d).unwrap();
        assert_eq!(fs::read_dir(&d).unwrap().count(), 0);
        let file = d.join("a-file");
        fs::write(&file, b"x").unwrap();
        assert!(
            check_writable(&file.join("sub")).is_err(),
            "a file is no directory"
        );
        assert!(write(&d.join("missing").join("x"), b"x").is_err());
        fs::remove_dir_all(&d).unwrap();
    }
}
