//! Run directories written atomically.
//!
//! A run writes into a hidden temporary directory beside its target
//! (`.<name>.tmp-<pid>-<n>`, same parent, hence the same file system) and
//! renames it to the target only when every file is written. If anything
//! fails before that, dropping the [`RunDir`] removes the temporary
//! directory and any parent directories it had to create, so no
//! half-written output remains. An existing target is never replaced unless
//! `force` is given; then the old directory is moved aside, the new one
//! renamed in, and the old one removed.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Errors creating or committing a run directory.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    /// The target exists and `force` was not given.
    #[error("{0}: already exists (use --force to replace it)")]
    Exists(String),
    /// The target exists and is not a directory: `force` replaces only a
    /// run directory.
    #[error("{0}: exists and is not a directory (--force replaces only a run directory); remove it or choose another --out")]
    NotADirectory(String),
    /// A file-system operation failed.
    #[error("{path}: {reason}")]
    Io {
        /// The path involved.
        path: String,
        /// What went wrong.
        reason: String,
    },
}

impl RunDirError {
    /// Whether the user can fix it (exit code 2): an existing target.
    pub fn is_user_error(&self) -> bool {
        matches!(self, RunDirError::Exists(_) | RunDirError::NotADirectory(_))
    }
}

fn io_err(path: &Path, e: std::io::Error) -> RunDirError {
    RunDirError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// A run directory being written: files go into [`RunDir::path`], and
/// [`RunDir::commit`] publishes them under the target name.
#[derive(Debug)]
pub struct RunDir {
    target: PathBuf,
    temp: PathBuf,
    force: bool,
    created_parents: Vec<PathBuf>,
    committed: bool,
    /// Whether the target is an empty directory this run created to claim
    /// its name ([`Self::create_default`]): the commit renames over it.
    claimed: bool,
}

impl RunDir {
    /// Starts a run directory for `target`. Fails at once if the target
    /// exists and `force` is false, so no work is done for nothing.
    pub fn create(target: &Path, force: bool) -> Result<Self, RunDirError> {
        // symlink_metadata: a dangling link or a file is not a run directory.
        if let Ok(meta) = std::fs::symlink_metadata(target) {
            if !force {
                return Err(RunDirError::Exists(target.display().to_string()));
            }
            if !meta.is_dir() {
                return Err(RunDirError::NotADirectory(target.display().to_string()));
            }
        }
        let name = target
            .file_name()
            .ok_or_else(|| RunDirError::Io {
                path: target.display().to_string(),
                reason: "not a directory name".to_string(),
            })?
            .to_string_lossy()
            .into_owned();
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let mut created_parents = Vec::new();
        let mut missing = Vec::new();
        let mut p = parent.as_path();
        while !p.exists() {
            missing.push(p.to_path_buf());
            match p.parent() {
                Some(q) if !q.as_os_str().is_empty() => p = q,
                _ => break,
            }
        }
        for dir in missing.iter().rev() {
            std::fs::create_dir(dir).map_err(|e| io_err(dir, e))?;
            created_parents.push(dir.clone());
        }
        let temp = parent.join(format!(
            ".{name}.tmp-{}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        if let Err(e) = std::fs::create_dir(&temp) {
            remove_created(&created_parents);
            return Err(io_err(&temp, e));
        }
        Ok(RunDir {
            target: target.to_path_buf(),
            temp,
            force,
            created_parents,
            committed: false,
            claimed: false,
        })
    }

    /// Starts a run directory for `root/<UTC timestamp>` (`-2`, `-3`, …
    /// appended when that is taken), claiming the name at once by creating
    /// it, empty, as [`NewRunDir::create_default`] does: two commands
    /// started in the same second (a `simulate` and a `run-hw`, say) never
    /// pick the same name. The files are written into a temporary sibling
    /// as for [`Self::create`], and [`Self::commit`] renames it over the
    /// empty claimed directory (so the run still appears whole or not at
    /// all); dropped uncommitted, both are removed.
    pub fn create_default(root: &Path) -> Result<Self, RunDirError> {
        let (target, created_parents) = claim_default(root, "")?;
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let temp = root.join(format!(
            ".{name}.tmp-{}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        if let Err(e) = std::fs::create_dir(&temp) {
            let _ = std::fs::remove_dir(&target);
            remove_created(&created_parents);
            return Err(io_err(&temp, e));
        }
        Ok(RunDir {
            target,
            temp,
            force: false,
            created_parents,
            committed: false,
            claimed: true,
        })
    }

    /// Where to write the files now.
    pub fn path(&self) -> &Path {
        &self.temp
    }

    /// The final location.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Publishes the directory under its target name, its files flushed
    /// to the disk (fsync) first, so that the rename never publishes files
    /// a crash could still lose.
    pub fn commit(mut self) -> Result<PathBuf, RunDirError> {
        sync_tree(&self.temp).map_err(|e| io_err(&self.temp, e))?;
        if self.claimed {
            // Over the empty directory that holds the name: rename(2)
            // replaces an empty directory atomically, and refuses one that
            // something has put files into meanwhile.
            std::fs::rename(&self.temp, &self.target).map_err(|e| io_err(&self.target, e))?;
        } else if let Ok(meta) = std::fs::symlink_metadata(&self.target) {
            if !self.force {
                return Err(RunDirError::Exists(self.target.display().to_string()));
            }
            if !meta.is_dir() {
                return Err(RunDirError::NotADirectory(
                    self.target.display().to_string(),
                ));
            }
            // Unique, like the temporary: a leftover aside of an earlier
            // run can never block this one.
            let aside = self.temp.with_file_name(
                self.temp
                    .file_name()
                    .map(|n| n.to_string_lossy().replacen(".tmp-", ".old-", 1))
                    .unwrap_or_else(|| ".old".into()),
            );
            std::fs::rename(&self.target, &aside).map_err(|e| io_err(&self.target, e))?;
            if let Err(e) = std::fs::rename(&self.temp, &self.target) {
                // Put the old directory back; the new one is dropped below.
                let _ = std::fs::rename(&aside, &self.target);
                return Err(io_err(&self.target, e));
            }
            std::fs::remove_dir_all(&aside).map_err(|e| io_err(&aside, e))?;
        } else {
            std::fs::rename(&self.temp, &self.target).map_err(|e| io_err(&self.target, e))?;
        }
        self.committed = true;
        Ok(self.target.clone())
    }
}

fn remove_created(parents: &[PathBuf]) {
    // Innermost first; `remove_dir` only removes empty directories, so
    // nothing else that appeared meanwhile is lost.
    for dir in parents.iter().rev() {
        let _ = std::fs::remove_dir(dir);
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.temp);
            if self.claimed {
                // Only while empty: nothing of anyone else's is removed.
                let _ = std::fs::remove_dir(&self.target);
            }
            remove_created(&self.created_parents);
        }
    }
}

/// A run directory written in place: created (exclusively) under its final
/// name before the work starts, files streamed into it as they are made,
/// and never deleted once the work has begun. What `run-hw` needs: a
/// hardware run's records are the one thing that must survive, an error
/// after the session included, and no other command can take the name
/// meanwhile (creating it is the claim). [`Self::discard`] removes it only
/// when nothing worth keeping was written (the session never started).
#[derive(Debug)]
pub struct NewRunDir {
    path: PathBuf,
    created_parents: Vec<PathBuf>,
}

impl NewRunDir {
    /// Creates `target`, which must not exist (any kind of file), and the
    /// parents it needs.
    pub fn create(target: &Path) -> Result<Self, RunDirError> {
        let created_parents = create_parents(target)?;
        match std::fs::create_dir(target) {
            Ok(()) => Ok(NewRunDir {
                path: target.to_path_buf(),
                created_parents,
            }),
            Err(e) => {
                remove_created(&created_parents);
                if e.kind() == std::io::ErrorKind::AlreadyExists {
                    Err(RunDirError::Exists(target.display().to_string()))
                } else {
                    Err(io_err(target, e))
                }
            }
        }
    }

    /// Creates `root/<UTC timestamp>`, or with `-2`, `-3`, … appended when
    /// that is taken, as [`default_run_dir`] names it, but claiming the name
    /// by creating it, so that two commands started in the same second
    /// never share one.
    pub fn create_default(root: &Path) -> Result<Self, RunDirError> {
        let (path, created_parents) = claim_default(root, "")?;
        Ok(NewRunDir {
            path,
            created_parents,
        })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Removes the directory and what it holds, and the parents created
    /// for it: only for work that never started, whose files hold nothing
    /// worth keeping.
    pub fn discard(self) {
        let _ = std::fs::remove_dir_all(&self.path);
        remove_created(&self.created_parents);
    }

    /// Flushes every file in the directory, and the directory itself, to
    /// the disk (fsync), so that a crash or a power cut after this keeps
    /// them; returns the first failure.
    pub fn sync(&self) -> std::io::Result<()> {
        sync_tree(&self.path)
    }
}

/// Creates `root/<prefix><UTC timestamp>`, or with `-2`, `-3`, … appended
/// when that is taken, claiming the name; returns it and the parents
/// created for it.
fn claim_default(root: &Path, prefix: &str) -> Result<(PathBuf, Vec<PathBuf>), RunDirError> {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let stamp = format!("{prefix}{}", utc_timestamp(secs));
    let created_parents = create_parents(&root.join(&stamp))?;
    for i in 1u32.. {
        let path = if i == 1 {
            root.join(&stamp)
        } else {
            root.join(format!("{stamp}-{i}"))
        };
        match std::fs::create_dir(&path) {
            Ok(()) => return Ok((path, created_parents)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => {
                remove_created(&created_parents);
                return Err(io_err(&path, e));
            }
        }
    }
    unreachable!("some suffix is free")
}

/// fsyncs every regular file in `dir` and its subdirectories, then the
/// directories themselves (innermost first).
///
/// The files' fsyncs run side by side, a few threads each taking a share:
/// one after another, each waits for a journal commit of its own (4–8 ms
/// each on this machine's disk, 160 ms for a run-hw directory's two passes
/// under load, strace), and that is time between a stopped session and
/// the process's exit; issued together, the filesystem commits them
/// together.
fn sync_tree(dir: &Path) -> std::io::Result<()> {
    /// Enough to overlap the waits; a run directory holds about a dozen.
    const THREADS: usize = 8;
    let mut files = Vec::new();
    let mut dirs = Vec::new();
    collect_tree(dir, &mut files, &mut dirs)?;
    let share = files.len().div_ceil(THREADS).max(1);
    std::thread::scope(|s| {
        let handles: Vec<_> = files
            .chunks(share)
            .map(|chunk| {
                s.spawn(move || -> std::io::Result<()> {
                    for f in chunk {
                        std::fs::File::open(f)?.sync_all()?;
                    }
                    Ok(())
                })
            })
            .collect();
        handles
            .into_iter()
            .try_for_each(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
    })?;
    for d in dirs.iter().rev() {
        std::fs::File::open(d)?.sync_all()?;
    }
    Ok(())
}

/// The regular files under `dir`, and `dir` and its subdirectories
/// (parents before children).
fn collect_tree(
    dir: &Path,
    files: &mut Vec<PathBuf>,
    dirs: &mut Vec<PathBuf>,
) -> std::io::Result<()> {
    dirs.push(dir.to_path_buf());
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let kind = entry.file_type()?;
        if kind.is_file() {
            files.push(entry.path());
        } else if kind.is_dir() {
            collect_tree(&entry.path(), files, dirs)?;
        }
    }
    Ok(())
}

/// Creates the missing parents of `target`, outermost first; returns them.
fn create_parents(target: &Path) -> Result<Vec<PathBuf>, RunDirError> {
    let parent = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut missing = Vec::new();
    let mut p = parent.as_path();
    while !p.exists() {
        missing.push(p.to_path_buf());
        match p.parent() {
            Some(q) if !q.as_os_str().is_empty() => p = q,
            _ => break,
        }
    }
    let mut created = Vec::new();
    for dir in missing.iter().rev() {
        if let Err(e) = std::fs::create_dir(dir) {
            remove_created(&created);
            return Err(io_err(dir, e));
        }
        created.push(dir.clone());
    }
    Ok(created)
}

/// `runs/<UTC timestamp>` (YYYYMMDD-HHMMSS), with `-2`, `-3`, … appended if
/// that exists already.
pub fn default_run_dir(root: &Path) -> PathBuf {
    default_dir_named(root, "")
}

/// `root/<prefix><UTC timestamp>` (YYYYMMDD-HHMMSS), with `-2`, `-3`, …
/// appended if that exists already: the default output directory of a
/// command (`prefix` e.g. `"bench-qp-"`).
pub fn default_dir_named(root: &Path, prefix: &str) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let stamp = format!("{prefix}{}", utc_timestamp(secs));
    let first = root.join(&stamp);
    if !first.exists() {
        return first;
    }
    (2..)
        .map(|i| root.join(format!("{stamp}-{i}")))
        .find(|p| !p.exists())
        .unwrap_or(first)
}

/// Seconds since the Unix epoch as `YYYYMMDD-HHMMSS` (UTC, proleptic
/// Gregorian calendar; Howard Hinnant's days-to-civil algorithm).
pub fn utc_timestamp(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}
