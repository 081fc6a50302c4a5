//! # Zenoh transport
//!
//! An [`Endpoint`] on an Eclipse Zenoh session: a **peer** (or a client of
//! a router) with multicast scouting off and explicit endpoints
//! ([`ZenohOptions`]); it subscribes to `skein/<swarm>/**` and publishes
//! each key with a publisher declared once. A lockstep node's publishers
//! block on congestion (a round must not lose a state) and are express
//! (never batched: a round waits for every message); a real-time node's
//! drop a publication that would wait and let Zenoh batch the messages
//! queued under back-pressure ([`ZenohOptions::realtime`]). Payloads larger than
//! [`crate::wire::MAX_MESSAGE_BYTES`] are dropped at reception before they
//! are copied, and at most [`INBOX_CAPACITY`] payloads wait, so a
//! misbehaving peer cannot make a node do unbounded work or hold unbounded
//! memory.
//!
//! Topologies that work with Zenoh 1.9+ (docs/deployment.md): a full mesh
//! of peers (each peer connects to every other, or gossip scouting lets
//! them find each other through the first), and one router per group with
//! its members as **clients** (a router routes between clients, not
//! between peers).
//!
//! With [`ZenohOptions::tls`], every link is mutual TLS with the swarm's
//! CA, over QUIC or TCP ([`crate::tls`]).
//!
//! Each node also declares a liveliness token `skein/<swarm>/alive/<name>`,
//! which the others see vanish when it dies (within the lease):
//! [`Endpoint::departures`] names them.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, RecvTimeoutError, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Locality, Sample, SampleKind};

use crate::auth::RateLimitedLog;
use crate::bus::{Endpoint, TransportError};
use crate::tls::TlsFiles;
use crate::wire::MAX_MESSAGE_BYTES;

/// Default link lease (ms): a silent partition is noticed within about
/// three quarters of it (Zenoh's default is 10 000 ms).
pub const DEFAULT_LEASE_MS: u64 = 2000;

/// Keep-alive messages a node sends per lease on a link that carries
/// nothing else. A link is closed after a whole lease without a message,
/// so with Zenoh's default of 4 an idle link (the recorder's, which only
/// listens) closes when 4 keep-alives in a row are lost: 0.16 % of leases
/// at 20 % loss, and in 2 of 6 runs of the 20 % loss test of
/// `tests/netns.rs` the recorder lost an agent for the rest of the run
/// (over lossy UDP the link does not come back). With 10, 1e-7.
pub const KEEP_ALIVES_PER_LEASE: usize = 10;

/// The most payloads waiting to be received; more are dropped (and logged,
/// at most a line a second), so a flood cannot grow a node's memory. A
/// lockstep round needs one message per agent and stage.
pub const INBOX_CAPACITY: usize = 16_384;

/// How a node joins the Zenoh network.
#[derive(Debug, Clone, PartialEq)]
pub struct ZenohOptions {
    /// `peer` (default), `client` (of a router) or `router`
    /// ([`open_router`]).
    pub mode: String,
    /// Endpoints to listen on (`tcp/127.0.0.1:7447`).
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// Link lease (ms).
    pub lease_ms: u64,
    /// Gossip scouting (peers learn of each other through those they reach).
    pub gossip: bool,
    /// How long opening waits for the `connect` endpoints (ms).
    pub connect_timeout_ms: u64,
    /// Mutual TLS: the TLS folder of `skein-node keys gen --tls`
    /// ([`crate::tls`]); every endpoint must then be `quic/…` or `tls/…`.
    pub tls: Option<PathBuf>,
    /// Real-time links: a publication that would wait for a congested or
    /// cut-off link is dropped instead (as a radio drops it), and the
    /// messages that queue up under back-pressure go out batched (Zenoh's
    /// adaptive batching: none waits more than 1 ms; on an idle link each
    /// goes at once). Lockstep (`false`) blocks, since its rounds need
    /// every message, and sends each message on its own. Batching is what
    /// lets a router forward a swarm's states: a hub of 50 nodes at 20 Hz
    /// used 0.9 % of a core per node with it, and missed 320 of 10 050
    /// deadlines without it (docs/network.md §Cost of real time).
    pub realtime: bool,
}

impl Default for ZenohOptions {
    fn default() -> Self {
        Self {
            mode: "peer".into(),
            listen: Vec::new(),
            connect: Vec::new(),
            lease_ms: DEFAULT_LEASE_MS,
            gossip: false,
            connect_timeout_ms: 30_000,
            tls: None,
            realtime: false,
        }
    }
}

impl ZenohOptions {
    /// The Zenoh configuration of these options for node `name` (whose
    /// certificate a TLS folder holds).
    pub fn config(&self, name: &str) -> Result<zenoh::Config, TransportError> {
        if !matches!(self.mode.as_str(), "peer" | "client" | "router") {
            return Err(TransportError(format!("mode {:?}: expected peer, client or router", self.mode)));
        }
        let json = |v: &[String]| serde_json::to_string(v).expect("strings serialise");
        let mut settings = vec![
            ("mode", format!("{:?}", self.mode)),
            ("scouting/multicast/enabled", "false".into()),
            ("scouting/gossip/enabled", self.gossip.to_string()),
            ("listen/endpoints", json(&self.listen)),
            ("connect/endpoints", json(&self.connect)),
            ("connect/timeout_ms", self.connect_timeout_ms.to_string()),
            ("transport/link/tx/lease", self.lease_ms.to_string()),
            ("transport/link/tx/keep_alive", KEEP_ALIVES_PER_LEASE.to_string()),
        ];
        let mut endpoints =
            self.listen.iter().map(|e| ("--listen", e)).chain(self.connect.iter().map(|e| ("--connect", e)));
        let secure = |e: &str| e.starts_with("quic/") || e.starts_with("tls/");
        match endpoints.find(|(_, e)| secure(e) != self.tls.is_some()) {
            Some((flag, e)) if self.tls.is_some() => {
                return Err(TransportError(format!(
                    "{flag} {e}: with --tls every endpoint must be a quic/<host>:<port> or tls/<host>:<port> one"
                )));
            }
            Some((flag, e)) => {
                return Err(TransportError(format!(
                    "{flag} {e}: a quic/ or tls/ endpoint needs --tls (the folder of keys gen --tls)"
                )));
            }
            None => {}
        }
        if let Some(dir) = &self.tls {
            let files = TlsFiles::of(dir, name).map_err(|e| TransportError(format!("{e:#}")))?;
            let path = |p: &Path| serde_json::to_string(&p.display().to_string()).expect("strings serialise");
            settings.extend([
                ("transport/link/tls/root_ca_certificate", path(&files.ca)),
                ("transport/link/tls/listen_certificate", path(&files.cert)),
                ("transport/link/tls/listen_private_key", path(&files.key)),
                ("transport/link/tls/connect_certificate", path(&files.cert)),
                ("transport/link/tls/connect_private_key", path(&files.key)),
                ("transport/link/tls/enable_mtls", "true".into()),
                ("transport/link/tls/verify_name_on_connect", "true".into()),
            ]);
        }
        let mut c = zenoh::Config::default();
        for (key, value) in settings {
            c.insert_json5(key, &value).map_err(|e| TransportError(format!("zenoh config {key} = {value}: {e}")))?;
        }
        Ok(c)
    }
}

/// A node's Zenoh session, subscribed to its swarm.
pub struct ZenohEndpoint {
    session: zenoh::Session,
    _subscriber: Subscriber<()>,
    _token: LivelinessToken,
    _presence: Subscriber<()>,
    departed: Arc<Mutex<Vec<String>>>,
    inbox: Receiver<(String, Vec<u8>)>,
    publishers: HashMap<String, Publisher<'static>>,
    realtime: bool,
}

impl ZenohEndpoint {
    /// Opens a session with `opts`, subscribes to `skein/<swarm>/**` and
    /// declares the liveliness token of node `name`.
    pub fn open(opts: &ZenohOptions, swarm: &str, name: &str) -> Result<Self, TransportError> {
        let err = |what: &str, e: zenoh::Error| TransportError(format!("{what}: {e}"));
        let session = zenoh::open(opts.config(name)?).wait().map_err(|e| err("opening the zenoh session", e))?;
        let (tx, inbox) = sync_channel(INBOX_CAPACITY);
        let log = std::sync::Mutex::new(RateLimitedLog::new(Duration::from_secs(1)));
        let subscriber = session
            .declare_subscriber(format!("skein/{swarm}/**"))
            .allowed_origin(Locality::Remote)
            .callback(move |s: Sample| {
                let why = if s.payload().len() > MAX_MESSAGE_BYTES {
                    "over the size limit"
                } else {
                    match tx.try_send((s.key_expr().as_str().to_string(), s.payload().to_bytes().into_owned())) {
                        Ok(()) | Err(TrySendError::Disconnected(_)) => return,
                        Err(TrySendError::Full(_)) => "the inbox is full",
                    }
                };
                log.lock().unwrap_or_else(|e| e.into_inner()).note(|| {
                    format!("skein-node: dropped a payload of {} bytes on {}: {why}", s.payload().len(), s.key_expr())
                });
            })
            .wait()
            .map_err(|e| err("declaring the subscriber", e))?;
        let token = session
            .liveliness()
            .declare_token(format!("skein/{swarm}/alive/{name}"))
            .wait()
            .map_err(|e| err("declaring the liveliness token", e))?;
        // Tokens that vanish (a Delete sample) name the nodes gone.
        let departed = Arc::new(Mutex::new(Vec::new()));
        let sink = departed.clone();
        let alive = format!("skein/{swarm}/alive/");
        let presence = session
            .liveliness()
            .declare_subscriber(format!("{alive}*"))
            .callback(move |s: Sample| {
                if s.kind() == SampleKind::Delete
                    && let Some(name) = s.key_expr().as_str().strip_prefix(&alive)
                {
                    let mut d = sink.lock().unwrap_or_else(|e| e.into_inner());
                    if d.len() < 4096 {
                        d.push(name.to_string());
                    }
                }
            })
            .wait()
            .map_err(|e| err("declaring the liveliness subscriber", e))?;
        Ok(Self {
            session,
            _subscriber: subscriber,
            _token: token,
            _presence: presence,
            departed,
            inbox,
            publishers: HashMap::new(),
            realtime: opts.realtime,
        })
    }

    /// The session (for liveliness queries and subscriptions of its own).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }
}

impl Endpoint for ZenohEndpoint {
    fn publish(&mut self, key: &str, payload: Vec<u8>) -> Result<(), TransportError> {
        if !self.publishers.contains_key(key) {
            let p = self
                .session
                .declare_publisher(key.to_string())
                .congestion_control(if self.realtime { CongestionControl::Drop } else { CongestionControl::Block })
                .express(!self.realtime)
                .allowed_destination(Locality::Remote)
                .wait()
                .map_err(|e| TransportError(format!("declaring the publisher of {key}: {e}")))?;
            self.publishers.insert(key.to_string(), p);
        }
        let p = &self.publishers[key];
        p.put(payload).wait().map_err(|e| TransportError(format!("publishing on {key}: {e}")))
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<(String, Vec<u8>)>, TransportError> {
        match self.inbox.recv_timeout(timeout) {
            Ok(m) => Ok(Some(m)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(TransportError("the zenoh subscriber has closed".into())),
        }
    }

    fn departures(&mut self) -> Vec<String> {
        std::mem::take(&mut *self.departed.lock().unwrap_or_else(|e| e.into_inner()))
    }
}

/// A Zenoh router with `opts` (its mode forced to `router`): it routes
/// between its clients and, through the routers it connects to, between
/// theirs (docs/deployment.md §Network set-up). It runs until the session
/// is dropped.
pub fn open_router(opts: &ZenohOptions) -> Result<zenoh::Session, TransportError> {
    let opts = ZenohOptions { mode: "router".into(), ..opts.clone() };
    zenoh::open(opts.config("router")?).wait().map_err(|e| TransportError(format!("opening the zenoh router: {e}")))
}
