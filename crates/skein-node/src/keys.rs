//! # Keys and the swarm roster
//!
//! A swarm's members are named nodes: `leader`, `recorder` (the
//! coordinator of a lockstep run) and `agent-<id>`. The **roster** lists
//! them, with each member's Ed25519 public key in the default mode
//! ([`Mode::Ed25519`]), or only their names in the per-swarm key mode
//! ([`Mode::Hmac`], every member holds the same secret). A roster file is
//! TOML:
//!
//! ```toml
//! swarm = "paper-fig4"
//! mode = "ed25519"
//!
//! [public_keys]          # mode = "ed25519": member → 64 hex digits
//! leader = "3b6a27bc…"
//! recorder = "…"
//! agent-1 = "…"
//!
//! # mode = "hmac": members = ["leader", "recorder", "agent-1", …]
//! ```
//!
//! A **secret** is a file of 64 hex digits (32 bytes) and a newline: an
//! Ed25519 seed (`<member>.key`) or the swarm's HMAC-SHA-256 key
//! (`swarm.key`). [`generate`] writes them with mode 0600 and never prints
//! them; [`load_secret`] refuses a secret that its group or others may read
//! (mode `& 0o077 ≠ 0`) or that is not a plain file. Keys come from the
//! operating system's generator (`getrandom`); signing and MACs are
//! `ed25519-dalek`'s and `hmac`/`sha2`'s (docs/security.md).

use std::collections::BTreeMap;
use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use ed25519_dalek::{SigningKey, VerifyingKey};
use serde::{Deserialize, Serialize};

use crate::wire;

/// How messages are authenticated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Each member signs with its own Ed25519 key; the roster holds every
    /// public key (the default for deployment: a captured vehicle's key
    /// speaks only for that vehicle).
    Ed25519,
    /// Every member holds the swarm's HMAC-SHA-256 key (simpler, faster;
    /// any member's key can speak for every member).
    Hmac,
}

impl Mode {
    /// `ed25519` or `hmac`.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Ed25519 => "ed25519",
            Mode::Hmac => "hmac",
        }
    }

    /// The mode named `s`.
    pub fn parse(s: &str) -> Result<Mode> {
        match s {
            "ed25519" => Ok(Mode::Ed25519),
            "hmac" => Ok(Mode::Hmac),
            _ => bail!("mode {s:?}: expected ed25519 or hmac"),
        }
    }
}

/// The roster file's fields (module docs).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RosterFile {
    swarm: String,
    mode: Mode,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    public_keys: BTreeMap<String, String>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    members: Vec<String>,
}

/// The members of a swarm and how their messages are checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Roster {
    /// The swarm's name (key expressions `skein/<swarm>/…`).
    pub swarm: String,
    /// The mode.
    pub mode: Mode,
    /// Each member's public key (`None` in [`Mode::Hmac`]).
    members: BTreeMap<String, Option<VerifyingKey>>,
}

/// A member's secret.
#[derive(Clone)]
pub enum Secret {
    /// An Ed25519 signing key.
    Ed25519(SigningKey),
    /// The swarm's HMAC-SHA-256 key.
    Hmac([u8; 32]),
}

impl std::fmt::Debug for Secret {
    /// Never the key bytes.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Secret::Ed25519(k) => write!(f, "Secret::Ed25519(public {})", hex::encode(k.verifying_key().as_bytes())),
            Secret::Hmac(_) => write!(f, "Secret::Hmac(…)"),
        }
    }
}

/// A member's name and secret: what a node signs with.
#[derive(Debug, Clone)]
pub struct Identity {
    /// The member (`agent-3`, `leader`, `recorder`).
    pub name: String,
    /// Its secret.
    pub secret: Secret,
}

/// The names of a swarm's members: `leader`, `recorder`, `agent-1..=agents`.
pub fn member_names(agents: usize) -> Vec<String> {
    ["leader".to_string(), "recorder".to_string()]
        .into_iter()
        .chain((1..=agents).map(|i| format!("agent-{i}")))
        .collect()
}

/// 32 bytes from the operating system's generator.
fn random_bytes() -> Result<[u8; 32]> {
    let mut b = [0u8; 32];
    getrandom::fill(&mut b).map_err(|e| anyhow!("the operating system's random generator: {e}"))?;
    Ok(b)
}

impl Roster {
    /// A roster of `names` in `mode` with fresh secrets, in memory (tests
    /// and benchmarks; [`generate`] writes them to files).
    pub fn generate(swarm: &str, mode: Mode, names: &[String]) -> Result<(Roster, Vec<Identity>)> {
        wire::check_name("swarm", swarm).map_err(|e| anyhow!(e))?;
        let shared = random_bytes()?;
        let mut members = BTreeMap::new();
        let mut ids = Vec::new();
        for name in names {
            wire::check_name("member", name).map_err(|e| anyhow!(e))?;
            let secret = match mode {
                Mode::Ed25519 => Secret::Ed25519(SigningKey::from_bytes(&random_bytes()?)),
                Mode::Hmac => Secret::Hmac(shared),
            };
            let public = match &secret {
                Secret::Ed25519(k) => Some(k.verifying_key()),
                Secret::Hmac(_) => None,
            };
            members.insert(name.clone(), public);
            ids.push(Identity { name: name.clone(), secret });
        }
        Ok((Roster { swarm: swarm.to_string(), mode, members }, ids))
    }

    /// Whether `name` is a member.
    pub fn contains(&self, name: &str) -> bool {
        self.members.contains_key(name)
    }

    /// `name`'s public key (`None` for a non-member, and for every member
    /// in [`Mode::Hmac`]).
    pub fn public_key(&self, name: &str) -> Option<&VerifyingKey> {
        self.members.get(name).and_then(|k| k.as_ref())
    }

    /// The members' names, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.members.keys().map(|s| s.as_str())
    }

    /// The roster file's text (module docs).
    pub fn to_toml(&self) -> String {
        let file = RosterFile {
            swarm: self.swarm.clone(),
            mode: self.mode,
            public_keys: self
                .members
                .iter()
                .filter_map(|(n, k)| k.map(|k| (n.clone(), hex::encode(k.as_bytes()))))
                .collect(),
            members: match self.mode {
                Mode::Hmac => self.members.keys().cloned().collect(),
                Mode::Ed25519 => Vec::new(),
            },
        };
        toml::to_string(&file).expect("a roster serialises")
    }

    /// Parses a roster file's text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Roster> {
        let file: RosterFile = toml::from_str(text).map_err(|e| anyhow!("{origin}: {e}"))?;
        wire::check_name("swarm", &file.swarm).map_err(|e| anyhow!("{origin}: {e}"))?;
        let mut members = BTreeMap::new();
        match file.mode {
            Mode::Ed25519 => {
                if !file.members.is_empty() {
                    bail!("{origin}: members: mode ed25519 lists its members in [public_keys]");
                }
                for (name, hexkey) in &file.public_keys {
                    wire::check_name("member", name).map_err(|e| anyhow!("{origin}: public_keys: {e}"))?;
                    let bytes: [u8; 32] = hex::decode(hexkey)
                        .ok()
                        .and_then(|b| b.try_into().ok())
                        .ok_or_else(|| anyhow!("{origin}: public_keys.{name}: expected 64 hex digits"))?;
                    let key = VerifyingKey::from_bytes(&bytes)
                        .map_err(|e| anyhow!("{origin}: public_keys.{name}: not an Ed25519 public key: {e}"))?;
                    members.insert(name.clone(), Some(key));
                }
            }
            Mode::Hmac => {
                if !file.public_keys.is_empty() {
                    bail!("{origin}: public_keys: mode hmac has one swarm key, list the names in members");
                }
                for name in &file.members {
                    wire::check_name("member", name).map_err(|e| anyhow!("{origin}: members: {e}"))?;
                    members.insert(name.clone(), None);
                }
            }
        }
        if members.is_empty() {
            bail!("{origin}: the roster lists no member");
        }
        Ok(Roster { swarm: file.swarm, mode: file.mode, members })
    }

    /// Reads a roster file (at most 1 MiB).
    pub fn load(path: &Path) -> Result<Roster> {
        let text = read_capped(path, 1 << 20)?;
        Roster::parse(&text, &path.display().to_string())
    }
}

/// The file of `name`'s secret in a key folder: `<name>.key` (Ed25519) or
/// `swarm.key` (HMAC, shared).
pub fn secret_path(dir: &Path, mode: Mode, name: &str) -> PathBuf {
    match mode {
        Mode::Ed25519 => dir.join(format!("{name}.key")),
        Mode::Hmac => dir.join("swarm.key"),
    }
}

/// The roster file of a key folder.
pub fn roster_path(dir: &Path) -> PathBuf {
    dir.join("roster.toml")
}

/// Reads a text file of at most `cap` bytes.
pub(crate) fn read_capped(path: &Path, cap: u64) -> Result<String> {
    let meta = std::fs::metadata(path).with_context(|| format!("reading {}", path.display()))?;
    if !meta.is_file() {
        bail!("{}: not a plain file", path.display());
    }
    if meta.len() > cap {
        bail!("{}: {} bytes, over the limit of {cap}", path.display(), meta.len());
    }
    std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))
}

/// Checks that the private key at `path` is a plain file that only its
/// owner may read (mode `& 0o077 = 0`).
pub(crate) fn check_private_mode(path: &Path) -> Result<()> {
    let meta =
        std::fs::symlink_metadata(path).with_context(|| format!("reading the private key {}", path.display()))?;
    if !meta.is_file() {
        bail!("{}: the private key must be a plain file (not a link or a folder)", path.display());
    }
    let bits = meta.permissions().mode() & 0o777;
    if bits & 0o077 != 0 {
        bail!(
            "{}: private key with mode {bits:04o}, which lets its group or others read it; \
             expected 0600 (chmod 600 {})",
            path.display(),
            path.display()
        );
    }
    Ok(())
}

/// Reads a secret of `mode` (module docs), refusing one that its group or
/// others may read.
pub fn load_secret(path: &Path, mode: Mode) -> Result<Secret> {
    check_private_mode(path)?;
    let text = read_capped(path, 256)?;
    let bytes: [u8; 32] = hex::decode(text.trim())
        .ok()
        .and_then(|b| b.try_into().ok())
        .ok_or_else(|| anyhow!("{}: expected 64 hex digits (a 32-byte key)", path.display()))?;
    Ok(match mode {
        Mode::Ed25519 => Secret::Ed25519(SigningKey::from_bytes(&bytes)),
        Mode::Hmac => Secret::Hmac(bytes),
    })
}

/// `name`'s identity from a key folder written by [`generate`], checked
/// against the roster (in mode ed25519 the key must be the roster's).
pub fn load_identity(dir: &Path, roster: &Roster, name: &str) -> Result<Identity> {
    if !roster.contains(name) {
        bail!("{name} is not a member of the roster of swarm {}", roster.swarm);
    }
    let path = secret_path(dir, roster.mode, name);
    let secret = load_secret(&path, roster.mode)?;
    if let Secret::Ed25519(k) = &secret
        && roster.public_key(name) != Some(&k.verifying_key())
    {
        bail!("{}: not the key the roster lists for {name}", path.display());
    }
    Ok(Identity { name: name.to_string(), secret })
}

/// Creates `path` (which must not exist) with `mode` bits and `text`.
pub(crate) fn create_new(path: &Path, mode: u32, text: &str) -> Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .open(path)
        .with_context(|| format!("creating {}", path.display()))?;
    f.write_all(text.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    f.sync_all().with_context(|| format!("writing {}", path.display()))
}

/// Writes a new roster of the swarm's members (`leader`, `recorder`,
/// `agent-1..=agents`) and their secrets into `dir` (created if missing):
/// `roster.toml` (mode 0644) and the secrets (mode 0600, module docs).
/// Refuses to write if any of these files exists. Returns the paths written.
pub fn generate(dir: &Path, swarm: &str, agents: usize, mode: Mode) -> Result<Vec<PathBuf>> {
    if agents == 0 {
        bail!("--agents 0: a swarm has at least one agent");
    }
    let names = member_names(agents);
    let (roster, ids) = Roster::generate(swarm, mode, &names)?;
    let mut secrets: Vec<(PathBuf, &Secret)> = Vec::new();
    for id in &ids {
        let p = secret_path(dir, mode, &id.name);
        if !secrets.iter().any(|(q, _)| q == &p) {
            secrets.push((p, &id.secret));
        }
    }
    let roster_file = roster_path(dir);
    let existing: Vec<String> = std::iter::once(&roster_file)
        .chain(secrets.iter().map(|(p, _)| p))
        .filter(|p| std::fs::symlink_metadata(p).is_ok())
        .map(|p| p.display().to_string())
        .collect();
    if !existing.is_empty() {
        bail!("refusing to replace existing files: {}", existing.join(", "));
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut written = Vec::new();
    for (p, secret) in secrets {
        let bytes = match secret {
            Secret::Ed25519(k) => k.to_bytes(),
            Secret::Hmac(b) => *b,
        };
        create_new(&p, 0o600, &format!("{}\n", hex::encode(bytes)))?;
        written.push(p);
    }
    create_new(&roster_file, 0o644, &roster.to_toml())?;
    written.push(roster_file);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_folder_loads_back_and_is_never_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let keys = dir.path().join("keys");
        let written = generate(&keys, "s1", 3, Mode::Ed25519).unwrap();
        assert_eq!(written.len(), 6, "{written:?}");
        let roster = Roster::load(&roster_path(&keys)).unwrap();
        assert_eq!(roster.names().collect::<Vec<_>>(), ["agent-1", "agent-2", "agent-3", "leader", "recorder"]);
        for name in member_names(3) {
            let p = secret_path(&keys, Mode::Ed25519, &name);
            assert_eq!(std::fs::metadata(&p).unwrap().permissions().mode() & 0o777, 0o600);
            load_identity(&keys, &roster, &name).unwrap();
        }
        // Another key of the same name is refused against the roster.
        let other = dir.path().join("other");
        generate(&other, "s1", 3, Mode::Ed25519).unwrap();
        std::fs::copy(secret_path(&other, Mode::Ed25519, "agent-2"), dir.path().join("agent-2.key")).unwrap();
        let e = load_identity(dir.path(), &roster, "agent-2").unwrap_err().to_string();
        assert!(e.contains("not the key the roster lists"), "{e}");
        // Nothing is replaced: every file is named, and the old ones stay.
        let before = std::fs::read(roster_path(&keys)).unwrap();
        let e = generate(&keys, "s1", 3, Mode::Ed25519).unwrap_err().to_string();
        assert!(e.contains("refusing to replace") && e.contains("roster.toml") && e.contains("agent-3.key"), "{e}");
        assert_eq!(std::fs::read(roster_path(&keys)).unwrap(), before);
    }

    #[test]
    fn a_readable_private_key_is_refused_by_name_and_mode() {
        let dir = tempfile::tempdir().unwrap();
        generate(dir.path(), "s1", 1, Mode::Hmac).unwrap();
        let p = secret_path(dir.path(), Mode::Hmac, "agent-1");
        assert!(p.ends_with("swarm.key"));
        load_secret(&p, Mode::Hmac).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o640)).unwrap();
        let e = load_secret(&p, Mode::Hmac).unwrap_err().to_string();
        assert!(e.contains("swarm.key") && e.contains("mode 0640") && e.contains("chmod 600"), "{e}");
    }

    #[test]
    fn bad_rosters_are_errors_naming_the_place() {
        let bad = [
            ("swarm = \"s\"\nmode = \"rsa\"\n", "mode"),
            ("swarm = \"s\"\nmode = \"ed25519\"\n[public_keys]\nleader = \"00\"\n", "public_keys.leader"),
            ("swarm = \"s\"\nmode = \"hmac\"\n", "no member"),
            ("swarm = \"a/b\"\nmode = \"hmac\"\nmembers = [\"x\"]\n", "swarm"),
            ("swarm = \"s\"\nmode = \"hmac\"\nmembers = [\"x\"]\nextra = 1\n", "extra"),
        ];
        for (text, what) in bad {
            let e = Roster::parse(text, "r.toml").unwrap_err().to_string();
            assert!(e.contains("r.toml") && e.contains(what), "{text:?}: {e}");
        }
    }

    #[test]
    fn the_secret_is_never_in_debug_output() {
        let (_, ids) = Roster::generate("s", Mode::Hmac, &member_names(1)).unwrap();
        let Secret::Hmac(b) = &ids[0].secret else { panic!("hmac") };
        assert!(!format!("{:?}", ids[0]).contains(&hex::encode(b)));
    }
}
