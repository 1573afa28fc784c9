//! Outputs written whole or not at all, with the permissions the process umask asks for.
//!
//! Every output file of flexarm (run tables, parameter files, reports, figures, manifests) goes
//! through [`write_atomic`] or [`write_bytes_atomic`]: the bytes go to a temporary file in the
//! destination's own folder, are flushed and synced, and the file is renamed onto the
//! destination. A reader sees the old file or the new one, never a part.
//!
//! The temporary file is created like any file a program makes (`open(2)` with mode `0o666`,
//! which the kernel masks with the umask), so the output gets the mode the user asked for:
//! `0o644` under umask `022`, `0o664` under `002` for a group's shared folder, `0o640` under
//! `027`. (A `tempfile` crate temporary is `0o600` on purpose, and its mode survives the
//! rename: a shared results folder would be unreadable to the group.)
//!
//! Whole folders of outputs are written the same way through [`StagedDir`]: a temporary sibling
//! folder (`0o777` masked by the umask) that is renamed onto the destination when complete.
//!
//! ```no_run
//! use flexarm_ingest::{write_bytes_atomic, StagedDir};
//! write_bytes_atomic("out/fit.json".as_ref(), b"{}\n")?;
//! let staged = StagedDir::new("out/report".as_ref())?;
//! write_bytes_atomic(&staged.path().join("index.html"), b"<html></html>\n")?;
//! staged.commit()?; // out/report is replaced whole; dropping `staged` instead removes it
//! # Ok::<(), flexarm_ingest::IngestError>(())
//! ```
//!
//! # Limitations
//!
//! - The mode comes from the umask alone: an existing destination's mode, owner and ACL are
//!   not carried over to its replacement.
//! - Replacing an existing folder takes two renames (old aside, new in place); between them the
//!   destination is briefly absent. Files are replaced in one rename.

use crate::error::{io_err, IngestError, Result};
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Distinguishes the temporary names of one process (the pid tells processes apart).
static SERIAL: AtomicU64 = AtomicU64::new(0);

/// Attempts at a fresh temporary name before giving up (a name is only taken again when a
/// crashed process of the same pid left its temporary behind).
const NAME_ATTEMPTS: usize = 64;

/// The folder `path` lives in (`.` for a bare file name).
fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

fn no_name(path: &Path) -> IngestError {
    IngestError::Io {
        path: path.to_path_buf(),
        action: "write",
        cause: std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "the path has no file name",
        ),
    }
}

/// A hidden sibling name of `path`: `.NAME.flexarm-KIND-PID-N` (the name cut so the result
/// stays within the usual 255-byte limit of a file name).
fn sibling(path: &Path, kind: &str) -> Result<PathBuf> {
    let name = path.file_name().ok_or_else(|| no_name(path))?;
    let mut name = name.to_string_lossy().into_owned();
    let mut cut = name.len().min(180);
    while !name.is_char_boundary(cut) {
        cut -= 1;
    }
    name.truncate(cut);
    let n = SERIAL.fetch_add(1, Ordering::Relaxed);
    Ok(parent_of(path).join(format!(".{name}.flexarm-{kind}-{}-{n}", std::process::id())))
}

/// Syncs a folder's entries (the rename) to disk; not every file system can, so best effort.
fn sync_dir(dir: &Path) {
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Creates a fresh temporary file beside `path`, mode `0o666` masked by the umask.
fn create_temp_file(path: &Path) -> Result<(File, PathBuf)> {
    for _ in 0..NAME_ATTEMPTS {
        let tmp = sibling(path, "tmp")?;
        match OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(f) => return Ok((f, tmp)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(cause) => {
                return Err(IngestError::Io {
                    path: path.to_path_buf(),
                    action: "create a temporary file beside it",
                    cause,
                })
            }
        }
    }
    Err(IngestError::Io {
        path: path.to_path_buf(),
        action: "create a temporary file beside it",
        cause: std::io::Error::new(
            std::io::ErrorKind::AlreadyExists,
            "no free temporary name (stale .flexarm-tmp files in the folder?)",
        ),
    })
}

/// Writes `path` whole or not at all: `write` fills a buffered temporary file in the same
/// folder, which is synced and renamed onto `path`. The file gets mode `0o666` masked by the
/// process umask. On any error (from `write` too) the temporary is removed and `path` is left
/// as it was; I/O errors name `path`.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<&mut File>) -> Result<()>,
) -> Result<()> {
    let (mut file, tmp) = create_temp_file(path)?;
    let result = fill_and_rename(path, &tmp, &mut file, write);
    drop(file);
    match result {
        Ok(()) => {
            sync_dir(parent_of(path));
            Ok(())
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn fill_and_rename(
    path: &Path,
    tmp: &Path,
    file: &mut File,
    write: impl FnOnce(&mut BufWriter<&mut File>) -> Result<()>,
) -> Result<()> {
    {
        let mut w = BufWriter::with_capacity(1 << 16, &mut *file);
        write(&mut w)?;
        w.flush().map_err(io_err(path, "write"))?;
    }
    file.sync_all().map_err(io_err(path, "sync"))?;
    std::fs::rename(tmp, path).map_err(io_err(path, "rename the temporary file into place"))
}

/// [`write_atomic`] of bytes already in memory.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |w| w.write_all(bytes).map_err(io_err(path, "write")))
}

/// A folder of outputs under construction: a hidden temporary sibling of the destination,
/// created with mode `0o777` masked by the umask (as are the destination's missing parents).
/// Fill [`StagedDir::path`], then [`StagedDir::commit`] puts it in place of the destination;
/// dropping it uncommitted (an error on the way) removes it.
#[derive(Debug)]
pub struct StagedDir {
    tmp: PathBuf,
    dest: PathBuf,
    committed: bool,
}

impl StagedDir {
    /// Creates the destination's parent folders and the temporary folder beside it.
    pub fn new(dest: &Path) -> Result<StagedDir> {
        let parent = parent_of(dest);
        std::fs::create_dir_all(parent).map_err(io_err(parent, "create folder"))?;
        for _ in 0..NAME_ATTEMPTS {
            let tmp = sibling(dest, "tmp")?;
            match std::fs::create_dir(&tmp) {
                Ok(()) => {
                    return Ok(StagedDir {
                        tmp,
                        dest: dest.to_path_buf(),
                        committed: false,
                    })
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(cause) => {
                    return Err(IngestError::Io {
                        path: dest.to_path_buf(),
                        action: "create a temporary folder beside it",
                        cause,
                    })
                }
            }
        }
        Err(IngestError::Io {
            path: dest.to_path_buf(),
            action: "create a temporary folder beside it",
            cause: std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "no free temporary name (stale .flexarm-tmp folders beside it?)",
            ),
        })
    }

    /// The temporary folder to fill.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Where the folder goes on [`StagedDir::commit`].
    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Puts the folder in place of the destination ([`replace_dir`]). On error the temporary
    /// folder is removed and the destination is left as it was.
    pub fn commit(mut self) -> Result<()> {
        sync_dir(&self.tmp);
        replace_dir(&self.tmp, &self.dest)?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

/// Replaces the folder `dest` (if any) by the complete folder `staging`, which must be on the
/// same file system (a sibling): an existing `dest` is renamed aside, `staging` renamed into
/// place, then the old folder removed; if the second rename fails the old folder is put back.
/// What may be replaced (only an empty folder, an earlier report, ...) is the caller's check;
/// a `dest` that exists and is not a folder (a file, a symbolic link) is refused.
pub fn replace_dir(staging: &Path, dest: &Path) -> Result<()> {
    let into_place = "rename the new folder into place";
    match std::fs::symlink_metadata(dest) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            std::fs::rename(staging, dest).map_err(io_err(dest, into_place))?;
        }
        Err(cause) => {
            return Err(IngestError::Io {
                path: dest.to_path_buf(),
                action: "look at the folder to replace",
                cause,
            })
        }
        Ok(m) if !m.is_dir() => {
            return Err(IngestError::Io {
                path: dest.to_path_buf(),
                action: "replace the folder",
                cause: std::io::Error::new(
                    std::io::ErrorKind::AlreadyExists,
                    "exists and is not a folder",
                ),
            })
        }
        Ok(_) => {
            let old = sibling(dest, "old")?;
            std::fs::rename(dest, &old).map_err(io_err(dest, "move the old folder aside"))?;
            if let Err(cause) = std::fs::rename(staging, dest) {
                let _ = std::fs::rename(&old, dest);
                return Err(IngestError::Io {
                    path: dest.to_path_buf(),
                    action: into_place,
                    cause,
                });
            }
            std::fs::remove_dir_all(&old).map_err(io_err(
                &old,
                "remove the replaced folder (the new one is in place)",
            ))?;
        }
    }
    sync_dir(parent_of(dest));
    Ok(())
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    /// Set by [`umask_gives_the_mode`] for the child it runs under a given umask.
    const CHILD_DIR: &str = "FLEXARM_ATOMIC_TEST_DIR";

    fn mode(p: &Path) -> u32 {
        std::fs::metadata(p).unwrap().permissions().mode() & 0o777
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    /// The writes whose modes the parent checks; runs in a child process under the umask the
    /// parent chose (setting the umask needs `unsafe` libc, which the workspace forbids, and
    /// would race the other tests' threads).
    #[test]
    #[ignore = "run by umask_gives_the_mode in a child process"]
    fn child_writes_outputs() {
        let Some(dir) = std::env::var_os(CHILD_DIR) else {
            return;
        };
        let dir = PathBuf::from(dir);
        write_bytes_atomic(&dir.join("out.json"), b"{}\n").unwrap();
        let staged = StagedDir::new(&dir.join("deep/report")).unwrap();
        write_bytes_atomic(&staged.path().join("index.html"), b"<p>\n").unwrap();
        staged.commit().unwrap();
    }

    #[test]
    fn umask_gives_the_mode() {
        let exe = std::env::current_exe().unwrap();
        for (umask, file_mode, dir_mode) in [("022", 0o644, 0o755), ("027", 0o640, 0o750)] {
            let tmp = tempfile::tempdir().unwrap();
            let status = std::process::Command::new("sh")
                .arg("-c")
                .arg(format!(
                    "umask {umask}; exec \"$0\" atomic::tests::child_writes_outputs \
                     --exact --ignored --test-threads=1 --quiet"
                ))
                .arg(&exe)
                .env(CHILD_DIR, tmp.path())
                .stdout(std::process::Stdio::null())
                .status()
                .unwrap();
            assert!(status.success(), "child under umask {umask}: {status}");
            let d = tmp.path();
            assert_eq!(mode(&d.join("out.json")), file_mode, "umask {umask}");
            assert_eq!(mode(&d.join("deep")), dir_mode, "umask {umask}");
            assert_eq!(mode(&d.join("deep/report")), dir_mode, "umask {umask}");
            assert_eq!(
                mode(&d.join("deep/report/index.html")),
                file_mode,
                "umask {umask}"
            );
            assert_eq!(names(d), ["deep", "out.json"], "no temporaries left");
            assert_eq!(names(&d.join("deep")), ["report"]);
        }
    }

    #[test]
    fn writes_whole_and_replaces() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("a.txt");
        write_bytes_atomic(&p, b"first").unwrap();
        write_bytes_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        assert_eq!(names(tmp.path()), ["a.txt"]);
    }

    #[test]
    fn a_failed_write_leaves_nothing_behind() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("a.txt");
        // the writer fails half-way: no file, no temporary
        let err = write_atomic(&p, |w| {
            w.write_all(b"partial").unwrap();
            Err(IngestError::Io {
                path: p.clone(),
                action: "write",
                cause: std::io::Error::other("disk full"),
            })
        })
        .unwrap_err();
        assert!(err.to_string().contains("a.txt"), "{err}");
        assert!(names(tmp.path()).is_empty(), "{:?}", names(tmp.path()));
        // an earlier file survives a failed replacement whole
        write_bytes_atomic(&p, b"old").unwrap();
        let _ = write_atomic(&p, |_| {
            Err(crate::error::io_err(&p, "write")(std::io::Error::other(
                "x",
            )))
        });
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(names(tmp.path()), ["a.txt"]);
        // the rename fails (a folder is in the way): the error names the destination
        let d = tmp.path().join("taken");
        std::fs::create_dir(&d).unwrap();
        std::fs::write(d.join("x"), "x").unwrap();
        let err = write_bytes_atomic(&d, b"new").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("taken") && msg.contains("rename"), "{msg}");
        assert_eq!(names(tmp.path()), ["a.txt", "taken"]);
        // no folder to write in: the error names the destination
        let err = write_bytes_atomic(&tmp.path().join("missing/b.txt"), b"x").unwrap_err();
        assert!(err.to_string().contains("missing/b.txt"), "{err}");
    }

    #[test]
    fn staged_dir_replaces_whole_or_not_at_all() {
        let tmp = tempfile::tempdir().unwrap();
        let dest = tmp.path().join("report");
        let s = StagedDir::new(&dest).unwrap();
        write_bytes_atomic(&s.path().join("a"), b"1").unwrap();
        s.commit().unwrap();
        assert_eq!(names(&dest), ["a"]);
        // a second report replaces the first whole
        let s = StagedDir::new(&dest).unwrap();
        write_bytes_atomic(&s.path().join("b"), b"2").unwrap();
        s.commit().unwrap();
        assert_eq!(names(&dest), ["b"]);
        assert_eq!(names(tmp.path()), ["report"]);
        // dropped before commit: the old report stays, the temporary goes
        let s = StagedDir::new(&dest).unwrap();
        write_bytes_atomic(&s.path().join("c"), b"3").unwrap();
        drop(s);
        assert_eq!(names(&dest), ["b"]);
        assert_eq!(names(tmp.path()), ["report"]);
        // a file in the way is refused, named, and left alone
        let f = tmp.path().join("file");
        std::fs::write(&f, "x").unwrap();
        let err = StagedDir::new(&f).unwrap().commit().unwrap_err();
        assert!(err.to_string().contains("file") && err.to_string().contains("not a folder"));
        assert_eq!(std::fs::read(&f).unwrap(), b"x");
        assert_eq!(names(tmp.path()), ["file", "report"]);
    }
}
