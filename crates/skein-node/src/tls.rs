//! # Transport security: mutual TLS with a swarm CA
//!
//! The layer below [`crate::auth`]: Zenoh's secure links (`quic/<host>:<port>`
//! endpoints, QUIC with TLS 1.3 inside, or `tls/<host>:<port>`, TLS 1.3
//! over TCP; both through rustls), with **mutual** authentication, so
//! that only holders of a certificate signed by the swarm's own CA can open
//! a link to a node at all, and what crosses the link is encrypted. The
//! message checks above it do not depend on it, and it does not replace
//! them: a certificate proves membership of the swarm, not which member
//! speaks (that is the roster's signature).
//!
//! A TLS folder, written by [`generate`] (`skein-node keys gen --tls`),
//! holds:
//!
//! - `ca.pem`: the swarm CA's certificate (every node needs it);
//! - `ca.key`: the CA's private key, mode 0600 (needed only to sign more
//!   members' certificates: keep it off the vehicles);
//! - `<member>.pem`, `<member>.key`: each member's certificate, signed by
//!   the CA, and its private key, mode 0600.
//!
//! Keys are ECDSA P-256 made by `rcgen` (with `ring`, as rustls uses).
//! A member's certificate names `localhost`, `127.0.0.1` and the hosts
//! given for it (`--host agent-3=10.0.0.3`): a node that connects checks
//! that the certificate of the node it reaches names the host of the
//! endpoint it dialled (Zenoh's `verify_name_on_connect`), and a node that
//! listens accepts only clients whose certificate the swarm CA signed.
//!
//! Zenoh reads the files itself; [`TlsFiles::of`] checks them first, so a
//! missing file or a private key that others may read is a clear error
//! before any session opens.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose,
};

use crate::keys::{check_private_mode, create_new, read_capped};

/// The CA certificate's file in a TLS folder.
pub const CA_CERT: &str = "ca.pem";
/// The CA private key's file in a TLS folder.
pub const CA_KEY: &str = "ca.key";

/// The largest certificate or key file read (bytes).
const MAX_PEM_BYTES: u64 = 64 * 1024;

/// One node's TLS files: the CA to trust and its own certificate and key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    /// The swarm CA's certificate (PEM).
    pub ca: PathBuf,
    /// This node's certificate (PEM), signed by the CA.
    pub cert: PathBuf,
    /// This node's private key (PEM, PKCS#8), mode 0600.
    pub key: PathBuf,
}

impl TlsFiles {
    /// Member `name`'s files in the TLS folder `dir`, checked: each is a
    /// plain file of at most 64 KiB holding a PEM block, and the private
    /// key is readable by its owner only.
    pub fn of(dir: &Path, name: &str) -> Result<TlsFiles> {
        let files = TlsFiles {
            ca: dir.join(CA_CERT),
            cert: dir.join(format!("{name}.pem")),
            key: dir.join(format!("{name}.key")),
        };
        check_private_mode(&files.key)?;
        for (path, what) in [(&files.ca, "CERTIFICATE"), (&files.cert, "CERTIFICATE"), (&files.key, "PRIVATE KEY")] {
            let text = read_capped(path, MAX_PEM_BYTES)?;
            if !text.contains(&format!("-----BEGIN {what}-----")) {
                bail!("{}: expected a PEM file with a {what} block", path.display());
            }
        }
        Ok(files)
    }
}

/// Whether `host` is an IP address or a DNS name (RFC 1123 labels of 1 to
/// 63 letters, digits and `-`, not at a label's ends; at most 253 bytes).
fn is_host(host: &str) -> bool {
    let label = |l: &str| {
        (1..=63).contains(&l.len())
            && l.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-')
            && !l.starts_with('-')
            && !l.ends_with('-')
    };
    host.parse::<std::net::IpAddr>().is_ok() || (host.len() <= 253 && host.split('.').all(label))
}

/// The subject names of a member's certificate: `localhost`, `127.0.0.1`
/// and `hosts`.
fn subject_names(hosts: &[String]) -> Vec<String> {
    let mut names = vec!["localhost".to_string(), "127.0.0.1".to_string()];
    for h in hosts {
        if !names.contains(h) {
            names.push(h.clone());
        }
    }
    names
}

/// Writes a new swarm CA and a certificate for each of `members` into
/// `dir` (created if missing; module docs). `hosts` gives extra names
/// (IP addresses or DNS names) for some members' certificates. Refuses to
/// write if any of the files exists. Returns the paths written.
pub fn generate(dir: &Path, swarm: &str, members: &[String], hosts: &[(String, String)]) -> Result<Vec<PathBuf>> {
    for (member, host) in hosts {
        if !members.contains(member) {
            bail!("--host {member}={host}: {member} is not a member (expected one of {})", members.join(", "));
        }
        if !is_host(host) {
            bail!(
                "--host {member}={host}: expected an IP address or a DNS name \
                 (labels of letters, digits and '-', at most 253 characters)"
            );
        }
    }
    let mut paths = vec![dir.join(CA_CERT), dir.join(CA_KEY)];
    for m in members {
        paths.push(dir.join(format!("{m}.pem")));
        paths.push(dir.join(format!("{m}.key")));
    }
    let existing: Vec<String> =
        paths.iter().filter(|p| std::fs::symlink_metadata(p).is_ok()).map(|p| p.display().to_string()).collect();
    if !existing.is_empty() {
        bail!("refusing to replace existing files: {}", existing.join(", "));
    }

    let cert_err = |what: &str, e: rcgen::Error| anyhow::anyhow!("{what}: {e}");
    let ca_key = KeyPair::generate().map_err(|e| cert_err("generating the CA key", e))?;
    let mut ca = CertificateParams::new(Vec::<String>::new()).map_err(|e| cert_err("the CA", e))?;
    ca.distinguished_name.push(DnType::CommonName, format!("skein swarm {swarm} CA"));
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    let ca_cert = ca.self_signed(&ca_key).map_err(|e| cert_err("signing the CA", e))?;
    let issuer = Issuer::new(ca, &ca_key);

    let mut made = Vec::new();
    for m in members {
        let extra: Vec<String> = hosts.iter().filter(|(who, _)| who == m).map(|(_, h)| h.clone()).collect();
        let key = KeyPair::generate().map_err(|e| cert_err("generating a member key", e))?;
        let mut p = CertificateParams::new(subject_names(&extra))
            .map_err(|e| cert_err(&format!("{m}'s host names {extra:?}"), e))?;
        p.distinguished_name.push(DnType::CommonName, m.clone());
        p.is_ca = IsCa::ExplicitNoCa;
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        let cert = p.signed_by(&key, &issuer).map_err(|e| cert_err(&format!("signing {m}'s certificate"), e))?;
        made.push((m, cert.pem(), key.serialize_pem()));
    }

    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut written = Vec::new();
    create_new(&dir.join(CA_KEY), 0o600, &ca_key.serialize_pem())?;
    written.push(dir.join(CA_KEY));
    for (m, cert, key) in made {
        create_new(&dir.join(format!("{m}.key")), 0o600, &key)?;
        create_new(&dir.join(format!("{m}.pem")), 0o644, &cert)?;
        written.push(dir.join(format!("{m}.key")));
        written.push(dir.join(format!("{m}.pem")));
    }
    create_new(&dir.join(CA_CERT), 0o644, &ca_cert.pem())?;
    written.push(dir.join(CA_CERT));
    Ok(written)
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::PermissionsExt;

    use super::*;

    fn members() -> Vec<String> {
        vec!["leader".into(), "agent-1".into()]
    }

    #[test]
    fn a_generated_folder_checks_and_is_never_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let tls = dir.path().join("tls");
        let hosts = [("agent-1".to_string(), "10.0.0.3".to_string())];
        let written = generate(&tls, "s", &members(), &hosts).unwrap();
        assert_eq!(written.len(), 6);
        let f = TlsFiles::of(&tls, "agent-1").unwrap();
        assert_eq!(f.cert, tls.join("agent-1.pem"));
        for p in [&f.key, &tls.join(CA_KEY)] {
            assert_eq!(std::fs::metadata(p).unwrap().permissions().mode() & 0o777, 0o600, "{}", p.display());
        }
        // Read back by an independent parser (x509-parser): the CA is a CA,
        // each member's certificate is signed by it (and not by another
        // swarm's), is for server and client use, and names localhost,
        // 127.0.0.1 and its own --host only.
        let pem = |dir: &Path, name: &str| std::fs::read(dir.join(format!("{name}.pem"))).unwrap();
        let parsed = |bytes: &[u8]| x509_parser::pem::parse_x509_pem(bytes).unwrap().1;
        let (ca_pem, agent_pem, leader_pem) = (pem(&tls, "ca"), pem(&tls, "agent-1"), pem(&tls, "leader"));
        let (ca_p, agent_p, leader_p) = (parsed(&ca_pem), parsed(&agent_pem), parsed(&leader_pem));
        let (ca, agent, leader) =
            (ca_p.parse_x509().unwrap(), agent_p.parse_x509().unwrap(), leader_p.parse_x509().unwrap());
        assert!(ca.is_ca() && !agent.is_ca());
        agent.verify_signature(Some(ca.public_key())).unwrap();
        let other = dir.path().join("other");
        generate(&other, "s", &members(), &[]).unwrap();
        let other_ca_pem = pem(&other, "ca");
        let other_ca_p = parsed(&other_ca_pem);
        let other_ca = other_ca_p.parse_x509().unwrap();
        assert!(agent.verify_signature(Some(other_ca.public_key())).is_err());
        let eku = agent.extended_key_usage().unwrap().unwrap().value;
        assert!(eku.server_auth && eku.client_auth);
        let names = |c: &x509_parser::certificate::X509Certificate<'_>| -> Vec<String> {
            use x509_parser::extensions::GeneralName;
            let san = c.subject_alternative_name().unwrap().unwrap().value;
            san.general_names
                .iter()
                .map(|g| match g {
                    GeneralName::DNSName(d) => d.to_string(),
                    GeneralName::IPAddress(b) => std::net::Ipv4Addr::from(<[u8; 4]>::try_from(*b).unwrap()).to_string(),
                    g => format!("{g:?}"),
                })
                .collect()
        };
        assert_eq!(names(&agent), ["localhost", "127.0.0.1", "10.0.0.3"]);
        assert_eq!(names(&leader), ["localhost", "127.0.0.1"]);
        let before = std::fs::read(&f.key).unwrap();
        let again = generate(&tls, "s", &members(), &[]).unwrap_err().to_string();
        assert!(again.contains("refusing to replace"), "{again}");
        assert_eq!(std::fs::read(&f.key).unwrap(), before);
    }

    #[test]
    fn bad_folders_and_hosts_are_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let e = TlsFiles::of(dir.path(), "agent-1").unwrap_err().to_string();
        assert!(e.contains("agent-1.key"), "{e}");
        let e = generate(dir.path(), "s", &members(), &[("agent-9".into(), "h".into())]).unwrap_err().to_string();
        assert!(e.contains("agent-9") && e.contains("not a member"), "{e}");
        for bad in ["not a host!", "-a.example", "a..b", "ä.example"] {
            let e = generate(dir.path(), "s", &members(), &[("agent-1".into(), bad.into())]).unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains("DNS name"), "{e}");
        }
        assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none(), "a refused folder was written");
        assert!(is_host("10.0.0.3") && is_host("::1") && is_host("uav-3.swarm.local") && is_host("localhost"));

        let tls = dir.path().join("tls");
        generate(&tls, "s", &members(), &[]).unwrap();
        std::fs::set_permissions(tls.join("agent-1.key"), std::fs::Permissions::from_mode(0o640)).unwrap();
        let e = TlsFiles::of(&tls, "agent-1").unwrap_err().to_string();
        assert!(e.contains("agent-1.key") && e.contains("0640"), "{e}");
        std::fs::write(tls.join("leader.pem"), "not a certificate").unwrap();
        let e = TlsFiles::of(&tls, "leader").unwrap_err().to_string();
        assert!(e.contains("leader.pem") && e.contains("CERTIFICATE"), "{e}");
    }
}
