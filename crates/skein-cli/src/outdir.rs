//! # Output folders
//!
//! Where `skein run` and `skein sweep` put their results, and the rules that
//! keep them from destroying anything skein did not write:
//!
//! - **Staging.** A result is written into a staging folder beside its
//!   target, `.NAME.skein-staging-PID` (PID: the writing process), and moved
//!   into place when the run ends. The first file in it is the marker
//!   ([`MARKER`], a [`Marker`]: tool, version, kind, scenario SHA-256, time,
//!   pid, host), which every published run or sweep folder keeps.
//! - **Publishing never replaces.** The move is `renameat2(RENAME_NOREPLACE)`,
//!   which fails when the target exists; a folder that appeared at the
//!   target during the run (another run, a user's `mkdir`) is left as it is,
//!   and the result is kept under a new name, `NAME-STAMP` ([`Placed::Kept`]).
//!   Where the file system has no `RENAME_NOREPLACE`, an empty folder is
//!   created exclusively (`mkdir`) and the result renamed onto it, which
//!   fails as well if anything was put inside meanwhile.
//! - **`--force` replaces only skein's folders**: a folder holding a
//!   [`MARKER`] written by skein and nothing but the files skein writes
//!   ([`SKEIN_FILES`], `plots/` with its pictures). A regular file, a
//!   symbolic link, a folder without the marker or with anything else in it
//!   is refused before the run, touching nothing ([`check_replaceable`]).
//!   The replacement is one atomic exchange (`RENAME_EXCHANGE`): readers see
//!   the old folder or the new one, never neither.
//! - **Default layout.** Without `--out` each run gets a fresh folder,
//!   `out/<name>/<stamp>` (`20261217T153714Z`, UTC; `-2`, `-3`, … when one
//!   exists), and `out/<name>/latest` is a symbolic link to the newest one
//!   published. `latest` is replaced only while it is a symbolic link.
//! - **Stale staging folders.** A run killed by SIGKILL (or a second Ctrl-C)
//!   leaves its staging folder. The next run into the same place reports and
//!   removes the staging folders whose process is gone (their marker names a
//!   pid on this host that no longer runs); `skein clean` does the same for
//!   a tree ([`clean_stale`]). A staging folder without a readable marker is
//!   reported and left alone.
//!
//! Errors of the file system while writing (disk full, read-only,
//! permission) carry [`IoFailure`], which `skein` maps to exit status
//! [`EXIT_IO`] ([`exit_status`]).

use std::fmt;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

/// Exit status of a completed run or sweep whose result is in place.
pub const EXIT_OK: u8 = 0;
/// Exit status of a run that failed (non-finite state, step size below its
/// floor) or was interrupted; its output folder is published.
pub const EXIT_FAILED: u8 = 1;
/// Exit status of bad input (scenario, arguments, an output folder that may
/// not be replaced): nothing was run and nothing written.
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit status of an output error: the file system refused a write (disk
/// full, read-only, permission), or the output folder was taken during the
/// run (the result is then kept under another name, which the message gives).
pub const EXIT_IO: u8 = 3;

/// The marker file of every run and sweep folder skein writes.
pub const MARKER: &str = ".skein-output.json";

/// The files skein writes into a run or sweep folder (besides [`MARKER`]
/// and `plots/`): a folder holding anything else is not replaced by `--force`.
pub const SKEIN_FILES: &[&str] = &[
    "scenario.toml",
    "summary.json",
    "trajectory.csv",
    "trajectory.parquet",
    "metrics.csv",
    "metrics.parquet",
    "vehicles.csv",
    "vehicles.parquet",
    "sweep.csv",
    "sweep.json",
    "view.html",
    "tune.csv",
    "tune.json",
    "best.toml",
];

/// The name of the symbolic link to the newest run in the default layout.
pub const LATEST: &str = "latest";

/// The folder `skein plot` / `skein view` should read for `dir`: `dir`
/// itself when it holds a result, else `dir/latest` when the default layout
/// put one there.
pub fn resolve_latest(dir: &Path) -> PathBuf {
    let holds_result = ["scenario.toml", "sweep.json", "tune.json"].iter().any(|f| dir.join(f).exists());
    let latest = dir.join(LATEST);
    if !holds_result && latest.exists() { latest } else { dir.to_path_buf() }
}

/// An error of the file system while writing output (exit status [`EXIT_IO`]).
#[derive(Debug)]
pub struct IoFailure(pub String);

impl fmt::Display for IoFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for IoFailure {}

/// Marks an error as an output error of the file system (exit status [`EXIT_IO`]).
pub fn io_failure(e: impl Into<anyhow::Error>, what: impl fmt::Display) -> anyhow::Error {
    e.into().context(IoFailure(what.to_string()))
}

/// The exit status of an error that ended a command: [`EXIT_IO`] for an
/// output error ([`IoFailure`]) or any file-system refusal (disk full,
/// quota, read-only, permission, I/O error), else [`EXIT_BAD_INPUT`].
pub fn exit_status(e: &anyhow::Error) -> u8 {
    let environment = |c: &(dyn std::error::Error + 'static)| {
        c.downcast_ref::<io::Error>().is_some_and(|e| {
            use io::ErrorKind::*;
            matches!(e.kind(), StorageFull | QuotaExceeded | ReadOnlyFilesystem | PermissionDenied | FileTooLarge)
                || e.raw_os_error() == Some(5) // EIO
        })
    };
    if e.downcast_ref::<IoFailure>().is_some() || e.chain().any(environment) { EXIT_IO } else { EXIT_BAD_INPUT }
}

/// The identity of a run or sweep folder, written as [`MARKER`].
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Marker {
    /// Always `skein`.
    pub tool: String,
    /// skein's version.
    pub version: String,
    /// `run` or `sweep`.
    pub kind: String,
    /// Scenario name.
    pub name: String,
    /// SHA-256 of the scenario text (lowercase hex).
    pub scenario_sha256: String,
    /// When the run started (RFC 3339, UTC).
    pub started: String,
    /// The writing process.
    pub pid: u32,
    /// The host it ran on (a pid means something only there).
    pub host: String,
    /// The writing process's start time (clock ticks after boot, from
    /// `/proc/PID/stat`): a pid reused by another process has another.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub process_start: Option<u64>,
    /// The host's boot (`/proc/sys/kernel/random/boot_id`): no process of
    /// an earlier boot runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boot_id: Option<String>,
}

impl Marker {
    /// The marker of a run or sweep (`kind`) of scenario `name` starting now in this process.
    pub fn now(kind: &str, name: &str, scenario_sha256: &str) -> Self {
        Self {
            tool: "skein".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            kind: kind.into(),
            name: name.into(),
            scenario_sha256: scenario_sha256.into(),
            started: chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Secs, true),
            pid: std::process::id(),
            host: host_name(),
            process_start: process_start(std::process::id()),
            boot_id: boot_id(),
        }
    }

    /// Whether the process that wrote this marker still runs (on this
    /// host): its pid exists and, where the marker records them, in the
    /// same boot and with the same start time.
    fn writer_running(&self) -> bool {
        fn same<T: PartialEq>(recorded: &Option<T>, now: Option<T>) -> bool {
            recorded.is_none() || now.is_none() || *recorded == now
        }
        same(&self.boot_id, boot_id()) && process_alive(self.pid) && same(&self.process_start, process_start(self.pid))
    }

    /// The marker of folder `dir`, if it has one skein wrote (a regular file, parsed).
    pub fn read(dir: &Path) -> Option<Self> {
        let path = dir.join(MARKER);
        if !fs::symlink_metadata(&path).ok()?.is_file() {
            return None;
        }
        let m: Self = serde_json::from_str(&fs::read_to_string(path).ok()?).ok()?;
        (m.tool == "skein").then_some(m)
    }
}

/// This host's name (`uname -n`).
fn host_name() -> String {
    rustix::system::uname().nodename().to_string_lossy().into_owned()
}

/// Where a result goes.
#[derive(Debug, Clone)]
pub enum Target {
    /// `--out PATH`: exactly there; `force` replaces a folder skein wrote.
    Exact {
        /// The folder.
        path: PathBuf,
        /// Replace an existing skein folder.
        force: bool,
    },
    /// No `--out`: a fresh `ROOT/<stamp>`, and `ROOT/latest` pointing at it.
    Fresh {
        /// `out/<name>` (runs) or `out/<name>-sweep` (sweeps).
        root: PathBuf,
    },
}

impl Target {
    /// `--out` if given, else the default layout under `default_root`.
    pub fn new(out: Option<PathBuf>, force: bool, default_root: PathBuf) -> Self {
        match out {
            Some(path) => Self::Exact { path, force },
            None => Self::Fresh { root: default_root },
        }
    }
}

/// Where a result ended up.
#[derive(Debug, Clone, PartialEq)]
pub enum Placed {
    /// Where it was asked to go (for [`Target::Fresh`], the new stamp folder).
    At(PathBuf),
    /// `wanted` was taken during the run and left as it was; the result is at `kept`.
    Kept {
        /// The folder asked for.
        wanted: PathBuf,
        /// Where the result is.
        kept: PathBuf,
        /// What was found at `wanted`.
        why: String,
    },
}

impl Placed {
    /// The folder that holds the result.
    pub fn path(&self) -> &Path {
        match self {
            Self::At(p) => p,
            Self::Kept { kept, .. } => kept,
        }
    }

    /// For a result kept beside a folder that was taken during the `what`
    /// (`run`, `sweep`, `tune`), prints an error saying so and returns the
    /// exit status it implies ([`EXIT_IO`]); `None` for a result in place.
    pub fn report_kept(&self, what: &str) -> Option<std::process::ExitCode> {
        let Self::Kept { wanted, kept, why } = self else { return None };
        eprintln!(
            "error: {} was taken during the {what} by {why} and was left as it is; this {what}'s result is in {}",
            wanted.display(),
            kept.display()
        );
        Some(std::process::ExitCode::from(EXIT_IO))
    }
}

/// Why `path` may not be replaced by `--force` (None: it may, or it does not exist).
pub fn check_replaceable(path: &Path) -> Option<String> {
    let shown = path.display();
    let meta = match fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return None,
        Err(e) => return Some(format!("{shown} cannot be inspected ({e})")),
    };
    if meta.file_type().is_symlink() {
        return Some(format!(
            "{shown} is a symbolic link: --force replaces only a folder skein wrote, never a link (nothing was touched)"
        ));
    }
    if !meta.is_dir() {
        return Some(format!(
            "{shown} is a file, not a folder skein wrote: --force does not replace it (nothing was touched)"
        ));
    }
    if Marker::read(path).is_none() {
        return Some(format!(
            "{shown} has no {MARKER}: it is not a folder skein wrote, and --force does not replace it (nothing was touched; remove or rename it yourself)"
        ));
    }
    let foreign = foreign_entries(path);
    if !foreign.is_empty() {
        return Some(format!(
            "{shown} holds {} that skein did not write: --force does not replace it (nothing was touched)",
            foreign.join(", ")
        ));
    }
    None
}

/// The entries of a skein folder that skein does not write (at most four named).
fn foreign_entries(dir: &Path) -> Vec<String> {
    let mut foreign = Vec::new();
    let Ok(entries) = fs::read_dir(dir) else { return vec!["unreadable entries".into()] };
    for e in entries {
        let Ok(e) = e else { return vec!["unreadable entries".into()] };
        let name = e.file_name().to_string_lossy().into_owned();
        let Ok(kind) = e.file_type() else { return vec![name] };
        let ours = if name == "plots" {
            kind.is_dir() && only_pictures(&e.path())
        } else if name == "best" {
            // The best run of a tune: a run folder of its own.
            kind.is_dir() && Marker::read(&e.path()).is_some() && foreign_entries(&e.path()).is_empty()
        } else {
            kind.is_file() && (name == MARKER || SKEIN_FILES.contains(&name.as_str()))
        };
        if !ours {
            foreign.push(name);
        }
        if foreign.len() == 4 {
            foreign.push("…".into());
            break;
        }
    }
    foreign
}

/// Whether `dir` holds only regular `.png` and `.svg` files (what `skein plot` writes).
fn only_pictures(dir: &Path) -> bool {
    fs::read_dir(dir).is_ok_and(|entries| {
        entries.into_iter().all(|e| {
            e.is_ok_and(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                e.file_type().is_ok_and(|t| t.is_file()) && (name.ends_with(".png") || name.ends_with(".svg"))
            })
        })
    })
}

/// A staging folder being written; [`Staging::publish`] moves it into place.
#[derive(Debug)]
pub struct Staging {
    dir: PathBuf,
    target: Target,
    /// The run's stamp (UTC), the name of a fresh folder.
    stamp: String,
}

/// `.BASE.skein-staging-PID`.
fn staging_name(base: &str, pid: u32) -> String {
    format!(".{base}.skein-staging-{pid}")
}

/// The pid of a staging folder's name, if it is one.
fn staging_pid(name: &str) -> Option<u32> {
    let rest = name.strip_prefix('.')?;
    let (_, pid) = rest.rsplit_once(".skein-staging-")?;
    pid.parse().ok()
}

/// The parent folder of `path` (empty for a bare name) and its last component.
fn split(path: &Path) -> Result<(PathBuf, String)> {
    let Some(base) = path.file_name() else {
        bail!("{}: expected a folder name at the end of the path", path.display());
    };
    let parent = path.parent().map(Path::to_path_buf).unwrap_or_default();
    Ok((parent, base.to_string_lossy().into_owned()))
}

impl Staging {
    /// Checks `target`, reports and removes stale staging folders beside it,
    /// creates a fresh staging folder and writes `marker` into it first.
    /// An existing `--out` folder without `force`, or one `--force` may not
    /// replace, is an error (exit status 2; nothing touched).
    pub fn begin(target: &Target, marker: &Marker) -> Result<Self> {
        let stamp = chrono::Utc::now().format("%Y%m%dT%H%M%SZ").to_string();
        let (parent, base, only) = match target {
            Target::Exact { path, force } => {
                if fs::symlink_metadata(path).is_ok() {
                    if !force {
                        bail!(
                            "{} exists: pass --force to replace it (only a folder skein wrote is replaced; nothing was written)",
                            path.display()
                        );
                    }
                    if let Some(why) = check_replaceable(path) {
                        bail!("{why}");
                    }
                }
                let (parent, base) = split(path)?;
                (parent, base.clone(), Some(base))
            }
            Target::Fresh { root } => {
                if fs::symlink_metadata(root).is_ok_and(|m| !m.is_dir()) {
                    bail!("{} is not a folder: pass --out to write elsewhere (nothing was written)", root.display());
                }
                // Every stamp folder of this root is this target's, so any stale staging folder in it is.
                (root.clone(), stamp.clone(), None)
            }
        };
        fs::create_dir_all(&parent).map_err(|e| io_failure(e, format!("creating {}", parent.display())))?;
        for line in clean_stale_in(&parent, only.as_deref()) {
            eprintln!("{line}");
        }
        let dir = parent.join(staging_name(&base, marker.pid));
        // A folder with this process's pid was left by an earlier process of the same pid.
        if Marker::read(&dir).is_some_and(|m| m.host == marker.host) {
            fs::remove_dir_all(&dir).map_err(|e| io_failure(e, format!("removing {}", dir.display())))?;
        }
        fs::create_dir(&dir).map_err(|e| io_failure(e, format!("creating {}", dir.display())))?;
        let staging = Self { dir, target: target.clone(), stamp };
        let json = serde_json::to_string_pretty(marker)? + "\n";
        if let Err(e) = fs::write(staging.dir.join(MARKER), json) {
            staging.discard();
            return Err(io_failure(e, format!("writing {MARKER}")));
        }
        Ok(staging)
    }

    /// The staging folder, where the result is written.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Removes the staging folder (a run that wrote nothing worth keeping).
    pub fn discard(self) {
        let _ = fs::remove_dir_all(&self.dir);
    }

    /// Moves the finished result into place without replacing anything
    /// skein did not write; see the module documentation. An error (exit
    /// status 3) leaves the result in the staging folder, named in it.
    pub fn publish(self) -> Result<Placed> {
        let left = format!("the result is left in {}", self.dir.display());
        let keep = move |e: anyhow::Error| e.context(IoFailure(left.clone()));
        match self.target.clone() {
            Target::Exact { path, force } => {
                let (parent, base) = split(&path)?;
                if force && fs::symlink_metadata(&path).is_ok() {
                    return self.replace(&path, &parent, &base).map_err(&keep);
                }
                match move_no_replace(&self.dir, &path).map_err(&keep)? {
                    true => Ok(Placed::At(path)),
                    false => self.keep_elsewhere(&path, &parent, &base),
                }
            }
            Target::Fresh { root } => {
                for k in 1..=1000 {
                    let name = if k == 1 { self.stamp.clone() } else { format!("{}-{k}", self.stamp) };
                    let path = root.join(&name);
                    if move_no_replace(&self.dir, &path).map_err(&keep)? {
                        if let Err(e) = point_latest(&root, &name) {
                            eprintln!("warning: {}: not updated ({e:#})", root.join(LATEST).display());
                        }
                        return Ok(Placed::At(path));
                    }
                }
                Err(keep(anyhow::anyhow!("{}: 1000 folders named {}-K exist", root.display(), self.stamp)))
            }
        }
    }

    /// `--force` onto an existing `path`: swaps the result in atomically when
    /// `path` is still a folder skein may replace, then removes the old one.
    fn replace(self, path: &Path, parent: &Path, base: &str) -> Result<Placed> {
        if check_replaceable(path).is_some() {
            return self.keep_elsewhere(path, parent, base);
        }
        match exchange(&self.dir, path) {
            Ok(()) => {
                // The staging name now holds what was at `path`: verify it is what was checked.
                if let Some(why) = check_replaceable(&self.dir) {
                    exchange(&self.dir, path).with_context(|| format!("restoring {} ({why})", path.display()))?;
                    return self.keep_elsewhere(path, parent, base);
                }
                fs::remove_dir_all(&self.dir)
                    .with_context(|| format!("removing the replaced folder, now at {}", self.dir.display()))?;
                Ok(Placed::At(path.to_path_buf()))
            }
            Err(e) if e.raw_os_error() == Some(rustix::io::Errno::INVAL.raw_os_error()) => {
                // No atomic exchange here: the old folder is moved aside first.
                let aside = parent.join(format!(".{base}.skein-replaced-{}", std::process::id()));
                if !move_no_replace(path, &aside)? {
                    bail!("{} exists", aside.display());
                }
                if check_replaceable(&aside).is_some() {
                    move_no_replace(&aside, path)?;
                    return self.keep_elsewhere(path, parent, base);
                }
                if !move_no_replace(&self.dir, path)? {
                    eprintln!("warning: the folder replaced is kept at {}", aside.display());
                    return self.keep_elsewhere(path, parent, base);
                }
                fs::remove_dir_all(&aside).with_context(|| format!("removing {}", aside.display()))?;
                Ok(Placed::At(path.to_path_buf()))
            }
            Err(e) => Err(e).with_context(|| format!("swapping the result into {}", path.display())),
        }
    }

    /// `wanted` was taken meanwhile: moves the result to `BASE-STAMP[-K]` beside it.
    fn keep_elsewhere(self, wanted: &Path, parent: &Path, base: &str) -> Result<Placed> {
        let why = describe_entry(wanted);
        for k in 1..=1000 {
            let name = if k == 1 { format!("{base}-{}", self.stamp) } else { format!("{base}-{}-{k}", self.stamp) };
            let kept = parent.join(name);
            match move_no_replace(&self.dir, &kept) {
                Ok(true) => return Ok(Placed::Kept { wanted: wanted.to_path_buf(), kept, why }),
                Ok(false) => continue,
                Err(e) => return Err(e.context(IoFailure(format!("the result is left in {}", self.dir.display())))),
            }
        }
        bail!(IoFailure(format!("the result is left in {}: no free name {base}-{}-K", self.dir.display(), self.stamp)))
    }
}

/// What is at `path`, in words (a folder skein wrote, a file, …).
fn describe_entry(path: &Path) -> String {
    match fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => "a symbolic link".into(),
        Ok(m) if !m.is_dir() => "a file".into(),
        Ok(_) => match Marker::read(path) {
            Some(m) => format!("the output of another skein process (pid {}, started {})", m.pid, m.started),
            None => "a folder skein did not write".into(),
        },
        Err(_) => "something that is gone again".into(),
    }
}

/// Renames `from` to `to` unless `to` exists (true: moved; false: `to` exists, nothing moved).
fn move_no_replace(from: &Path, to: &Path) -> Result<bool> {
    match rename_no_replace(from, to) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists || e.kind() == io::ErrorKind::DirectoryNotEmpty => Ok(false),
        Err(e) => Err(io_failure(e, format!("moving {} to {}", from.display(), to.display()))),
    }
}

/// `renameat2(from, to, RENAME_NOREPLACE)`; where the file system lacks it,
/// an exclusive `mkdir(to)` and a rename of the folder `from` onto that
/// empty folder (which fails if anything was put in it meanwhile).
fn rename_no_replace(from: &Path, to: &Path) -> io::Result<()> {
    use rustix::fs::{CWD, RenameFlags, renameat_with};
    match renameat_with(CWD, from, CWD, to, RenameFlags::NOREPLACE) {
        Err(e) if e == rustix::io::Errno::INVAL || e == rustix::io::Errno::NOSYS => {
            fs::create_dir(to)?;
            fs::rename(from, to).inspect_err(|_| {
                let _ = fs::remove_dir(to);
            })
        }
        r => r.map_err(io::Error::from),
    }
}

/// `renameat2(a, b, RENAME_EXCHANGE)`: swaps two existing entries atomically.
fn exchange(a: &Path, b: &Path) -> io::Result<()> {
    use rustix::fs::{CWD, RenameFlags, renameat_with};
    renameat_with(CWD, a, CWD, b, RenameFlags::EXCHANGE).map_err(io::Error::from)
}

/// Points `root/latest` at `name` (a relative symbolic link), replacing
/// `latest` only while it is a symbolic link.
fn point_latest(root: &Path, name: &str) -> Result<()> {
    let latest = root.join(LATEST);
    let fresh = root.join(format!(".{LATEST}.skein-{}", std::process::id()));
    let _ = fs::remove_file(&fresh);
    std::os::unix::fs::symlink(name, &fresh).with_context(|| format!("creating {}", fresh.display()))?;
    let result = (|| -> Result<()> {
        match fs::symlink_metadata(&latest) {
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                if !move_no_replace(&fresh, &latest)? {
                    bail!("it appeared meanwhile");
                }
                Ok(())
            }
            Ok(m) if m.file_type().is_symlink() => {
                exchange(&fresh, &latest).context("swapping the link")?;
                // `fresh` now holds what `latest` was: put it back unless it is a link.
                if !fs::symlink_metadata(&fresh)?.file_type().is_symlink() {
                    exchange(&fresh, &latest)?;
                    bail!("it is not a symbolic link skein made; left as it is");
                }
                Ok(())
            }
            Ok(_) => bail!("it is not a symbolic link skein made; left as it is"),
            Err(e) => Err(e.into()),
        }
    })();
    let _ = fs::remove_file(&fresh);
    result
}

/// Stale staging folders in `parent` (of target `base`, or any): each
/// whose marker names a process of this host that no longer runs is
/// removed; one without a readable marker is left. Returns a line per
/// folder found, saying what was done.
fn clean_stale_in(parent: &Path, base: Option<&str>) -> Vec<String> {
    let mut lines = Vec::new();
    let listed = if parent.as_os_str().is_empty() { Path::new(".") } else { parent };
    let Ok(entries) = fs::read_dir(listed) else { return lines };
    let host = host_name();
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = staging_pid(&name) else { continue };
        if base.is_some_and(|b| name != staging_name(b, pid)) || pid == std::process::id() {
            continue;
        }
        if !e.file_type().is_ok_and(|t| t.is_dir()) {
            continue;
        }
        let path = parent.join(&name);
        match Marker::read(&path) {
            Some(m) if m.pid == pid && m.host == host && !m.writer_running() => match fs::remove_dir_all(&path) {
                Ok(()) => lines.push(format!(
                    "removed {}: the staging folder of a skein run (pid {pid}, started {}) that ended without finishing",
                    path.display(),
                    m.started
                )),
                Err(err) => lines.push(format!("warning: {} is stale but could not be removed: {err}", path.display())),
            },
            Some(_) => {}
            None => lines.push(format!(
                "warning: {} looks like a staging folder but has no readable {MARKER}: left as it is",
                path.display()
            )),
        }
    }
    lines.sort();
    lines
}

/// The start time of process `pid` in clock ticks after boot: field 22 of
/// `/proc/PID/stat` (the fields after the parenthesised command name).
fn process_start(pid: u32) -> Option<u64> {
    let stat = fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let (_, after_name) = stat.rsplit_once(')')?;
    after_name.split_whitespace().nth(19)?.parse().ok()
}

/// This boot's id, where the kernel gives one.
fn boot_id() -> Option<String> {
    Some(fs::read_to_string("/proc/sys/kernel/random/boot_id").ok()?.trim().to_string())
}

/// Whether process `pid` exists (`kill(pid, 0)`; one of another user counts).
fn process_alive(pid: u32) -> bool {
    let Some(p) = i32::try_from(pid).ok().and_then(rustix::process::Pid::from_raw) else { return false };
    rustix::process::test_kill_process(p) != Err(rustix::io::Errno::SRCH)
}

/// `skein clean`: reports and removes the stale staging folders in `root`
/// and the folders up to two levels below it (where the default layout and
/// `--out` put them). Returns a line per staging folder found.
pub fn clean_stale(root: &Path) -> Result<Vec<String>> {
    if !root.is_dir() {
        bail!("{}: expected a folder", root.display());
    }
    let mut lines = Vec::new();
    let mut level = vec![root.to_path_buf()];
    for depth in 0..3 {
        let mut next = Vec::new();
        for dir in &level {
            lines.extend(clean_stale_in(dir, None));
            if depth < 2 {
                let Ok(entries) = fs::read_dir(dir) else { continue };
                for e in entries.flatten() {
                    let hidden = e.file_name().to_string_lossy().starts_with('.');
                    if !hidden && e.file_type().is_ok_and(|t| t.is_dir()) {
                        next.push(e.path());
                    }
                }
            }
        }
        level = next;
    }
    Ok(lines)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn marker() -> Marker {
        Marker::now("run", "t", "00")
    }

    #[test]
    fn staging_names_round_trip() {
        assert_eq!(staging_pid(&staging_name("res", 42)), Some(42));
        assert_eq!(staging_pid(&staging_name("a.skein-staging-1", 7)), Some(7));
        assert_eq!(staging_pid("res"), None);
        assert_eq!(staging_pid(".res.partial-3"), None);
    }

    #[test]
    fn publishing_never_replaces_and_force_swaps_only_skein_folders() {
        let tmp = tempfile::tempdir().unwrap();
        let res = tmp.path().join("res");
        let target = Target::Exact { path: res.clone(), force: false };
        let s = Staging::begin(&target, &marker()).unwrap();
        fs::write(s.dir().join("summary.json"), "1").unwrap();
        // A folder appears meanwhile: it is kept, the result goes beside it.
        fs::create_dir(&res).unwrap();
        fs::write(res.join("notes.txt"), "mine").unwrap();
        let placed = s.publish().unwrap();
        let Placed::Kept { kept, .. } = &placed else { panic!("{placed:?}") };
        assert_eq!(fs::read_to_string(res.join("notes.txt")).unwrap(), "mine");
        assert_eq!(fs::read_to_string(kept.join("summary.json")).unwrap(), "1");
        // --force over a skein folder: replaced.
        let force = Target::Exact { path: kept.clone(), force: true };
        let s = Staging::begin(&force, &marker()).unwrap();
        fs::write(s.dir().join("summary.json"), "2").unwrap();
        assert_eq!(s.publish().unwrap(), Placed::At(kept.clone()));
        assert_eq!(fs::read_to_string(kept.join("summary.json")).unwrap(), "2");
        // --force over the user's folder: refused before anything is written.
        let e = Staging::begin(&Target::Exact { path: res.clone(), force: true }, &marker()).unwrap_err();
        assert!(e.to_string().contains("no .skein-output.json"), "{e}");
        let names: Vec<_> = fs::read_dir(tmp.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 2, "{names:?}");
    }

    #[test]
    fn fresh_folders_get_stamps_and_latest_follows() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join("out/x");
        let mut placed = Vec::new();
        for _ in 0..2 {
            let s = Staging::begin(&Target::Fresh { root: root.clone() }, &marker()).unwrap();
            placed.push(s.publish().unwrap().path().to_path_buf());
        }
        assert_ne!(placed[0], placed[1]);
        assert!(placed.iter().all(|p| Marker::read(p).is_some()));
        assert_eq!(fs::canonicalize(root.join(LATEST)).unwrap(), fs::canonicalize(&placed[1]).unwrap());
        assert_eq!(resolve_latest(&root), root.join(LATEST));
    }

    #[test]
    fn a_staging_folder_whose_pid_was_reused_is_stale() {
        let tmp = tempfile::tempdir().unwrap();
        let mut child = std::process::Command::new("sleep").arg("30").spawn().unwrap();
        let pid = child.id();
        let start = process_start(pid).expect("/proc/PID/stat of a running child");
        assert_eq!(process_start(pid), Some(start));
        let write = |name: &str, start: u64| {
            let dir = tmp.path().join(staging_name(name, pid));
            fs::create_dir(&dir).unwrap();
            let m = Marker { pid, process_start: Some(start), ..marker() };
            fs::write(dir.join(MARKER), serde_json::to_string(&m).unwrap()).unwrap();
            dir
        };
        // The child that wrote it still runs: kept.
        let live = write("live", start);
        // Another process had the pid before (another start time): removed.
        let reused = write("reused", start + 1);
        let lines = clean_stale_in(tmp.path(), None);
        child.kill().unwrap();
        child.wait().unwrap();
        assert!(live.exists() && !reused.exists(), "{lines:?}");
        assert_eq!(lines.len(), 1, "{lines:?}");
        // Once the child is gone, its own folder is stale too.
        assert_eq!(clean_stale_in(tmp.path(), None).len(), 1);
        assert!(!live.exists());
    }

    #[test]
    fn exit_status_tells_io_errors_from_bad_input() {
        let full = anyhow::Error::from(io::Error::from_raw_os_error(28)).context("writing metrics");
        assert_eq!(exit_status(&full), EXIT_IO);
        let missing = anyhow::Error::from(io::Error::from(io::ErrorKind::NotFound)).context("reading s.toml");
        assert_eq!(exit_status(&missing), EXIT_BAD_INPUT);
        assert_eq!(exit_status(&io_failure(io::Error::from(io::ErrorKind::NotFound), "creating /proc/x")), EXIT_IO);
    }
}
