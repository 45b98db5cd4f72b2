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

/// Why [`write_dir`] refused or failed.
#[derive(Debug, thiserror::Error)]
pub enum DirError<E: std::error::Error + 'static> {
    #[error("{0}: exists and is not a directory this writes (no {1} in it): not replaced")]
    Foreign(PathBuf, String),
    #[error("{path}: {err}")]
    Io { path: PathBuf, err: io::Error },
    #[error(transparent)]
    Fill(E),
}

/// Writes a whole directory atomically: `fill` writes its files into a
/// new hidden directory beside `target` (same parent, `.NAME.XXXXXX.tmp`),
/// which is then renamed onto `target`. An existing `target` is replaced
/// only when it is empty or holds `marker` (a directory written this way
/// before): the old one is renamed aside, the new one in, the old one
/// removed. Anything else there is refused before `fill` runs. When `fill`
/// or a rename fails the temporary directory is removed and `target` is as
/// it was. The parent directory is created if missing.
pub fn write_dir<E: std::error::Error + 'static>(
    target: &Path,
    marker: &str,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), DirError<E>> {
    let io_err = |path: &Path| {
        let path = path.to_path_buf();
        move |err| DirError::Io { path, err }
    };
    let name = file_name(target).map_err(io_err(target))?;
    let replaceable = |t: &Path| -> Result<bool, DirError<E>> {
        match fs::symlink_metadata(t) {
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(true),
            Err(e) => Err(DirError::Io {
                path: t.to_path_buf(),
                err: e,
            }),
            Ok(m) if !m.is_dir() => Ok(false),
            Ok(_) => {
                let mut entries = fs::read_dir(t).map_err(io_err(t))?;
                Ok(entries.next().is_none() || t.join(marker).is_file())
            }
        }
    };
    if !replaceable(target)? {
        return Err(DirError::Foreign(target.to_path_buf(), marker.to_string()));
    }
    let parent = dir_of(target);
    fs::create_dir_all(&parent).map_err(io_err(&parent))?;
    let tmp = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(".tmp")
        .tempdir_in(&parent)
        .map_err(io_err(&parent))?;
    fill(tmp.path()).map_err(DirError::Fill)?;
    // Every file of the new directory on disk before it takes the name.
    for e in fs::read_dir(tmp.path())
        .map_err(io_err(tmp.path()))?
        .flatten()
    {
        if let Ok(f) = fs::File::open(e.path()) {
            let _ = f.sync_all();
        }
    }
    if let Ok(d) = fs::File::open(tmp.path()) {
        let _ = d.sync_all();
    }
    // Checked again: something may have appeared while `fill` ran.
    if !replaceable(target)? {
        return Err(DirError::Foreign(target.to_path_buf(), marker.to_string()));
    }
    let old = if target.exists() {
        let aside = tempfile::Builder::new()
            .prefix(&format!(".{name}.old."))
            .suffix(".tmp")
            .tempdir_in(&parent)
            .map_err(io_err(&parent))?;
        // Renamed over the empty directory just made: the name is ours.
        let aside = aside.keep();
        if let Err(err) = fs::rename(target, &aside) {
            let _ = fs::remove_dir(&aside);
            return Err(DirError::Io {
                path: target.to_path_buf(),
                err,
            });
        }
        Some(aside)
    } else {
        None
    };
    let new = tmp.keep();
    if let Err(err) = fs::rename(&new, target) {
        let _ = fs::remove_dir_all(&new);
        if let Some(o) = &old {
            let _ = fs::rename(o, target);
        }
        return Err(DirError::Io {
            path: target.to_path_buf(),
            err,
        });
    }
    if let Some(o) = old {
        let _ = fs::remove_dir_all(o);
    }
    if let Ok(d) = fs::File::open(&parent) {
        let _ = d.sync_all();
    }
    Ok(())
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

    #[derive(Debug, thiserror::Error)]
    #[error("fill failed")]
    struct FillFailed;

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(d)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_directory_is_written_whole_replaces_its_own_kind_and_refuses_others() {
        let d = temp_dir();
        let out = d.join("report");
        let fill = |text: &'static str| {
            move |p: &Path| -> Result<(), FillFailed> {
                fs::write(p.join("metrics.json"), text).unwrap();
                fs::write(p.join("a.txt"), text).unwrap();
                Ok(())
            }
        };
        write_dir(&out, "metrics.json", fill("one")).unwrap();
        assert_eq!(fs::read_to_string(out.join("a.txt")).unwrap(), "one");
        write_dir(&out, "metrics.json", fill("two")).unwrap();
        assert_eq!(fs::read_to_string(out.join("a.txt")).unwrap(), "two");
        assert_eq!(names(&d), vec!["report"]);
        // A failing fill leaves the old directory and no temporary.
        let r = write_dir(&out, "metrics.json", |p: &Path| {
            fs::write(p.join("half"), "x").unwrap();
            Err(FillFailed)
        });
        assert!(matches!(r, Err(DirError::Fill(_))));
        assert_eq!(names(&d), vec!["report"]);
        assert_eq!(names(&out), vec!["a.txt", "metrics.json"]);
        // Something else is refused, before anything is written.
        let other = d.join("photos");
        fs::create_dir_all(&other).unwrap();
        fs::write(other.join("cat.jpg"), "meow").unwrap();
        let r = write_dir(&other, "metrics.json", fill("three"));
        assert!(matches!(r, Err(DirError::Foreign(..))), "{r:?}");
        assert_eq!(names(&other), vec!["cat.jpg"]);
        let file = d.join("plain");
        fs::write(&file, "x").unwrap();
        assert!(matches!(
            write_dir(&file, "metrics.json", fill("four")),
            Err(DirError::Foreign(..))
        ));
        // An empty directory is taken.
        let empty = d.join("empty");
        fs::create_dir_all(&empty).unwrap();
        write_dir(&empty, "metrics.json", fill("five")).unwrap();
        assert_eq!(names(&empty), vec!["a.txt", "metrics.json"]);
        assert_eq!(names(&d), vec!["empty", "photos", "plain", "report"]);
        fs::remove_dir_all(&d).unwrap();
    }
}
