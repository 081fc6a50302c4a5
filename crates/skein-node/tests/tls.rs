//! Zenoh's mutual TLS with the swarm's own CA (`keys gen --tls`, `--tls`),
//! on QUIC and on TLS-over-TCP links: a member's link carries messages; a
//! peer holding another swarm's certificate, a peer without a certificate,
//! the plain transport on the secure port and a certificate that does not
//! name the dialled host get nothing through; and a lockstep launch over
//! QUIC records `skein run`'s bytes.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use skein_node::bus::Endpoint;
use skein_node::zenoh_bus::{ZenohEndpoint, ZenohOptions};
use zenoh::Wait;

mod common;
use common::EXE;

/// `skein-node keys gen --tls` for swarm `s` of 2 agents into `dir`, with
/// `extra` arguments; returns the TLS folder.
fn keys_gen(dir: &Path, extra: &[&str]) -> PathBuf {
    let out = Command::new(EXE)
        .args(["keys", "gen", "--tls", "--swarm", "s", "--agents", "2", "--out"])
        .arg(dir)
        .args(extra)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let key = std::fs::read_to_string(dir.join("tls/agent-1.key")).unwrap();
    for text in [&out.stdout, &out.stderr] {
        assert!(!String::from_utf8_lossy(text).contains(key.lines().nth(1).unwrap()), "a private key was printed");
    }
    dir.join("tls")
}

/// A port free for both TCP and UDP on loopback, outside the ephemeral
/// range.
fn free_port() -> u16 {
    skein_node::ports::free_ports(1).unwrap()
}

/// A node `name` of swarm `s` connecting to `connect` with `tls`.
fn dial(name: &str, connect: String, tls: Option<&Path>) -> ZenohEndpoint {
    let opts = ZenohOptions {
        connect: vec![connect],
        tls: tls.map(Path::to_path_buf),
        connect_timeout_ms: 2000,
        ..ZenohOptions::default()
    };
    ZenohEndpoint::open(&opts, "s", name).unwrap()
}

/// Whether `listener` hears what `talk` publishes within `wait`.
fn heard(listener: &mut ZenohEndpoint, talk: &mut dyn FnMut(), wait: Duration) -> bool {
    while listener.recv(Duration::ZERO).unwrap().is_some() {}
    let start = Instant::now();
    while start.elapsed() < wait {
        talk();
        if let Some((key, payload)) = listener.recv(Duration::from_millis(100)).unwrap() {
            assert_eq!((key.as_str(), payload.as_slice()), ("skein/s/agent/2/state", &b"hello"[..]));
            return true;
        }
    }
    false
}

fn hello(e: &mut ZenohEndpoint) -> impl FnMut() + '_ {
    move || e.publish("skein/s/agent/2/state", b"hello".to_vec()).unwrap()
}

/// The checks of [`only_the_swarms_certificates_open_a_link`] on links of
/// `protocol` (`quic`, or `tls` over TCP), whose plain counterpart is
/// `plain` (`udp`, `tcp`).
fn only_certificates_of_the_swarm(protocol: &str, plain_protocol: &str) {
    let dir = tempfile::tempdir().unwrap();
    let ours = keys_gen(&dir.path().join("ours"), &["--host", "agent-1=127.0.0.2"]);
    let theirs = keys_gen(&dir.path().join("theirs"), &[]);
    let port = free_port();
    let opts = ZenohOptions {
        listen: vec![format!("{protocol}/0.0.0.0:{port}")],
        tls: Some(ours.clone()),
        ..ZenohOptions::default()
    };
    let mut listener = ZenohEndpoint::open(&opts, "s", "agent-1").unwrap();
    let long = Duration::from_secs(20);
    let short = Duration::from_secs(3);

    // A member, by the names its certificate holds (127.0.0.2 from --host).
    for host in ["127.0.0.1", "localhost", "127.0.0.2"] {
        let mut member = dial("agent-2", format!("{protocol}/{host}:{port}"), Some(&ours));
        assert!(
            heard(&mut listener, &mut hello(&mut member), long),
            "{protocol}: a member through {host} was not heard"
        );
    }
    // Another swarm's certificate (the listener refuses it), and another
    // swarm's CA trusting ours (the member would refuse that listener).
    let mut rogue = dial("agent-2", format!("{protocol}/127.0.0.1:{port}"), Some(&theirs));
    assert!(
        !heard(&mut listener, &mut hello(&mut rogue), short),
        "{protocol}: another swarm's certificate got through"
    );
    drop(rogue);
    // A host the listener's certificate does not name (it listens on every
    // address, but its certificate names 127.0.0.1, 127.0.0.2 and localhost).
    let mut misnamed = dial("agent-2", format!("{protocol}/127.0.0.3:{port}"), Some(&ours));
    assert!(
        !heard(&mut listener, &mut hello(&mut misnamed), short),
        "{protocol}: a certificate for another host was accepted"
    );
    drop(misnamed);
    // The plain transport on the secure port.
    let mut plain = dial("agent-2", format!("{plain_protocol}/127.0.0.1:{port}"), None);
    assert!(!heard(&mut listener, &mut hello(&mut plain), short), "plain {plain_protocol} got through");
    drop(plain);
    // TLS trusting the swarm's CA but showing no certificate of its own.
    let mut c = zenoh::Config::default();
    let ca = serde_json::to_string(&ours.join("ca.pem").display().to_string()).unwrap();
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        ("scouting/multicast/enabled", "false".into()),
        ("connect/endpoints", format!("[\"{protocol}/127.0.0.1:{port}\"]")),
        ("connect/timeout_ms", "2000".into()),
        ("transport/link/tls/root_ca_certificate", ca),
    ] {
        c.insert_json5(k, &v).unwrap();
    }
    let anonymous = zenoh::open(c).wait().unwrap();
    let publisher = anonymous.declare_publisher("skein/s/agent/2/state").wait().unwrap();
    let mut talk = || publisher.put(b"hello".to_vec()).wait().unwrap();
    assert!(!heard(&mut listener, &mut talk, short), "{protocol}: a peer without a certificate got through");
    drop(publisher);
    drop(anonymous);
    // The listener still takes members.
    let mut member = dial("agent-2", format!("{protocol}/127.0.0.1:{port}"), Some(&ours));
    assert!(
        heard(&mut listener, &mut hello(&mut member), long),
        "{protocol}: the member was not heard after the refusals"
    );
}

/// QUIC (TLS 1.3 inside) and TLS over TCP, both mutual with the swarm CA.
#[test]
fn only_the_swarms_certificates_open_a_link() {
    only_certificates_of_the_swarm("quic", "udp");
    only_certificates_of_the_swarm("tls", "tcp");
}

#[test]
fn endpoints_and_files_that_do_not_fit_tls_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let tls = keys_gen(dir.path(), &[]);
    let with = |listen: &str, tls: Option<&Path>| ZenohOptions {
        listen: vec![listen.to_string()],
        tls: tls.map(Path::to_path_buf),
        ..ZenohOptions::default()
    };
    let e = with("tcp/127.0.0.1:0", Some(&tls)).config("agent-1").unwrap_err().0;
    assert!(e.contains("--listen tcp/127.0.0.1:0") && e.contains("quic/"), "{e}");
    for secure in ["tls/127.0.0.1:0", "quic/127.0.0.1:0"] {
        let e = with(secure, None).config("agent-1").unwrap_err().0;
        assert!(e.contains(secure) && e.contains("needs --tls"), "{e}");
        with(secure, Some(&tls)).config("agent-1").unwrap();
    }
    let e = with("tls/127.0.0.1:0", Some(&tls)).config("agent-9").unwrap_err().0;
    assert!(e.contains("agent-9.key"), "{e}");

    // keys gen: --host without --tls, a bad --host, and never replacing.
    let out = Command::new(EXE)
        .args(["keys", "gen", "--swarm", "s", "--agents", "2", "--host", "agent-1=10.0.0.1", "--out"])
        .arg(dir.path().join("other"))
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("needs --tls"));
    let out = Command::new(EXE)
        .args(["keys", "gen", "--tls", "--swarm", "s", "--agents", "2", "--host", "agent-7=10.0.0.1", "--out"])
        .arg(dir.path().join("other"))
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("agent-7"));
    let before = std::fs::read(tls.join("ca.key")).unwrap();
    let out = Command::new(EXE)
        .args(["keys", "gen", "--tls", "--swarm", "s", "--agents", "2", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("refusing to replace"));
    assert_eq!(std::fs::read(tls.join("ca.key")).unwrap(), before);
}

#[test]
fn a_lockstep_launch_over_mutual_tls_on_quic_gives_skein_runs_bytes() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let path = common::fig4_rk4(dir.path(), 2.0);
    let keys = dir.path().join("keys");
    let made = common::keys_gen(&keys, &["--tls"]);
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let sim = common::skein_run(&path, dir.path());
    let net = dir.path().join("net");
    let out = common::launch(&path, &net, [Path::new("--keys"), &keys, Path::new("--tls"), &keys.join("tls")]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in ["trajectory.csv", "metrics.csv"] {
        let (a, b) = (std::fs::read(sim.join(f)).unwrap(), std::fs::read(net.join(f)).unwrap());
        assert!(a.len() > 1000 && a == b, "{f} differs from skein run's");
    }

    // A private key that others may read stops the launch before any process starts.
    std::fs::set_permissions(keys.join("tls/agent-3.key"), std::fs::Permissions::from_mode(0o644)).unwrap();
    let out = common::launch(&path, &dir.path().join("refused"), [Path::new("--tls"), &keys.join("tls")]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("agent-3.key") && stderr.contains("0644"), "{stderr}");
    assert!(!dir.path().join("refused").exists());
}
