//! # Launch: every node as its own OS process
//!
//! [`launch`] runs a scenario in lockstep, or in real time with a
//! `skein-node leader` process too ([`crate::realtime`]), with one
//! `skein-node agent` process per agent on this machine, connected in a full mesh of Zenoh
//! peers over loopback TCP (or QUIC with mutual TLS, [`LaunchOptions::tls`]), and the recorder in its own process (the
//! launcher): node `k` listens on its own port and connects to every node
//! started before it. It supervises the agents (a child that exits with an
//! error is reported at once; every child it started is killed, by its
//! pid, if the run fails) and writes the output folder as `skein run` does
//! ([`crate::node::record`]).
//!
//! With [`LaunchOptions::routers`] the nodes are instead the clients of a
//! Zenoh router per alliance (`skein-node router`), the routers connected
//! to each other: the second topology that works (docs/deployment.md).
//! A scenario whose `[network]` lists the agents places every node
//! itself ([`crate::placement`]): the launcher starts its routers, and
//! each node reads its own links from the file.
//!
//! In real time the launcher is also the coordinator: once every node is
//! up it publishes the clock's epoch, and an agent lost during the run
//! (killed, crashed) is reported while the others fly on.
//!
//! Before the first round the nodes meet ([`rendezvous`]): each publishes a
//! hello with the number of other nodes it has heard, until it has heard
//! every other node say it has heard everyone. Then every route of the
//! mesh is up, and no state of the first round can be lost to a
//! subscription not yet known (Zenoh delivers only to subscribers known at
//! publication).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use skein_cli::outdir::{Placed, Target};
use skein_cli::run::Summary;
use skein_scenario::scenario::{BuiltModel, Scenario};
use skein_scenario::validate::{ValidateOptions, validate};

use crate::auth;
use crate::bus::{Endpoint, Replay};
use crate::node::{NodeOptions, agent_count, dim, lockstep_dt, record, record_realtime};
use crate::placement::{LinkArgs, Role, placed_by_scenario, zenoh_options};
use crate::wire::{self, FORMAT_VERSION, HelloMsg, Message};
use crate::zenoh_bus::{ZenohEndpoint, ZenohOptions};

/// The name of agent `id`'s node (1-based id): `agent-<id>`.
pub fn agent_name(id: usize) -> String {
    format!("agent-{id}")
}

/// The recorder's node name.
pub const RECORDER: &str = "recorder";

/// The leader's node name.
pub const LEADER: &str = "leader";

/// The names of the nodes of a lockstep run of `n` agents with a recorder.
pub fn lockstep_names(n: usize) -> Vec<String> {
    std::iter::once(RECORDER.to_string()).chain((1..=n).map(agent_name)).collect()
}

/// The names of the nodes of a real-time run of `n` agents: the recorder,
/// the agents and the leader.
pub fn realtime_names(n: usize) -> Vec<String> {
    let mut names = lockstep_names(n);
    names.push(LEADER.to_string());
    names
}

/// Network namespaces for the nodes of a launched run: node `k` (0 the
/// recorder, that is the launcher itself, which must run in namespace
/// `<prefix>0`; `id` agent `id`; `n + 1` the leader) runs in namespace
/// `<prefix>k` (`ip netns exec`) and listens on `tcp/<subnet>.(k+1):7447`.
/// The namespaces and their links are the caller's (the fault tests make
/// them with veth pairs on a bridge, crates/skein-node/tests/netns.rs).
#[derive(Debug, Clone, PartialEq)]
pub struct Netns {
    /// The namespaces' common prefix.
    pub prefix: String,
    /// The first three octets of the nodes' IPv4 addresses, e.g. `10.77.0`.
    pub subnet: String,
}

/// The real-time clock of a launched run ([`crate::realtime`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RealtimeLaunch {
    /// Simulated seconds per wall-clock second.
    pub speed: f64,
    /// Control ticks per simulated second (also the leader's and the
    /// recorder's rate).
    pub rate: f64,
}

/// Meets the other nodes `all` (this node is `me`) before the first round
/// (module docs); fails after `timeout` naming the nodes not heard. Returns
/// the endpoint with the run's messages that came meanwhile (a node that
/// has met everyone starts publishing while others still wait for hellos)
/// still to be received.
pub fn rendezvous(
    mut endpoint: Box<dyn Endpoint>,
    swarm: &str,
    me: &str,
    all: &[String],
    timeout: Duration,
) -> Result<Box<dyn Endpoint>> {
    let others: Vec<&String> = all.iter().filter(|n| n.as_str() != me).collect();
    let everyone = others.len() as u32;
    let mut heard: BTreeMap<String, u32> = BTreeMap::new();
    let mut stash = Vec::new();
    let start = Instant::now();
    let period = Duration::from_millis(50);
    loop {
        let count = others.iter().filter(|n| heard.contains_key(n.as_str())).count() as u32;
        let hello = Message::Hello(HelloMsg { version: FORMAT_VERSION, name: me.to_string(), heard: count });
        endpoint.publish(&wire::key_of(swarm, &hello), wire::encode(&hello)).map_err(|e| anyhow!("{e}"))?;
        if count == everyone && others.iter().all(|n| heard.get(n.as_str()) == Some(&everyone)) {
            return Ok(Box::new(Replay::new(endpoint, stash)));
        }
        if start.elapsed() > timeout {
            let silent: Vec<&str> =
                others.iter().filter(|n| heard.get(n.as_str()) != Some(&everyone)).map(|n| n.as_str()).collect();
            bail!("{me}: nodes not ready after {timeout:?}: {}", silent.join(", "));
        }
        let until = Instant::now() + period;
        while let Some(left) = until.checked_duration_since(Instant::now()) {
            let Some((key, payload)) = endpoint.recv(left).map_err(|e| anyhow!("{e}"))? else { break };
            // Dimension 2 or 3 does not matter for a hello.
            match wire::decode(&key, &payload, 2) {
                Ok(Message::Hello(h)) if all.contains(&h.name) => {
                    let e = heard.entry(h.name).or_insert(0);
                    *e = (*e).max(h.heard);
                }
                Ok(Message::Hello(_)) => {}
                _ => stash.push((key, payload)),
            }
        }
    }
}

/// What [`launch`] runs.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// The output folder (`None`: `out/<name>/<stamp>` as `skein run`).
    pub out: Option<PathBuf>,
    /// Replace an existing skein folder at `out`.
    pub force: bool,
    /// Longest wait for one round.
    pub deadline: Duration,
    /// Longest wait for every node to be up.
    pub startup: Duration,
    /// The `skein-node` executable the agents run.
    pub exe: PathBuf,
    /// No progress bar.
    pub quiet: bool,
    /// Node `k` (0: the recorder, `id`: agent `id`) listens on
    /// `base_port + k` (with [`LaunchOptions::routers`], the routers on the
    /// ports after the nodes'); `None`: a block of free ports outside the
    /// kernel's ephemeral range ([`crate::ports`]).
    pub base_port: Option<u16>,
    /// Authenticate every message with this key folder
    /// ([`crate::keys::generate`]); the drop counters of every node go into
    /// `summary.json`.
    pub keys: Option<PathBuf>,
    /// Mutual TLS on every link with this TLS folder ([`crate::tls`]):
    /// the nodes listen on `quic/127.0.0.1:<port>` (Zenoh 1.10's `tls/`
    /// link lost lockstep messages, docs/security.md).
    pub tls: Option<PathBuf>,
    /// `None`: lockstep; otherwise the real-time clock, with a leader node.
    pub realtime: Option<RealtimeLaunch>,
    /// Every node in its own network namespace (fault tests); `None`:
    /// every node on loopback.
    pub netns: Option<Netns>,
    /// Real time: UDP links (a lost datagram is lost, as on a radio)
    /// instead of TCP (which retransmits, and stalls behind a lost segment).
    pub udp: bool,
    /// A Zenoh router per alliance instead of a full mesh of peers: the
    /// alliance's agents are its clients, the routers connect to each
    /// other, the recorder and the leader are clients of the first.
    pub routers: bool,
    /// Real time: the vehicles file, one line per agent that flies an
    /// autopilot (`<id> mavlink:<url> px4|ardupilot [E,N,U]`,
    /// [`crate::autopilot::parse_vehicles_file`]); the agents not listed fly
    /// the simulated vehicle. Checked before any process starts.
    pub vehicles: Option<PathBuf>,
}

/// Reads and validates a scenario file; the error lists every diagnostic.
pub fn load_scenario(path: &Path) -> Result<(Scenario, BuiltModel)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let origin = path.display().to_string();
    let v = validate(&text, &origin, &ValidateOptions::default()).into_result().map_err(|e| {
        let lines: Vec<String> = e.diagnostics.iter().map(|d| d.to_string()).collect();
        anyhow!("{}", lines.join("\n"))
    })?;
    Ok((v.scenario, v.built))
}

/// Ports `first..`: `nodes` for the nodes, then `routers` for the routers.
fn block(first: u16, nodes: usize, routers: usize) -> (Vec<u16>, Vec<u16>) {
    let port = |k: usize| first + k as u16;
    ((0..nodes).map(port).collect(), (nodes..nodes + routers).map(port).collect())
}

/// The swarm name of a scenario: `[network] swarm`, else its name with
/// every character outside `[A-Za-z0-9_-]` replaced by `_`, cut to the
/// name limit.
pub fn swarm_name(scenario: &Scenario) -> String {
    if let Some(name) = scenario.network.as_ref().and_then(|n| n.swarm.clone()) {
        return name;
    }
    let s: String = scenario
        .name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' })
        .take(wire::MAX_NAME_BYTES)
        .collect();
    if s.is_empty() { "swarm".into() } else { s }
}

/// The agent processes, killed (each by its pid) unless they have ended.
struct Children(Vec<(usize, Child)>);

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            if matches!(c.try_wait(), Ok(None)) {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

/// Runs `scenario_path` with one process per agent (module docs), in
/// lockstep or, with [`LaunchOptions::realtime`], in real time with a
/// leader node.
pub fn launch(scenario_path: &Path, opts: &LaunchOptions) -> Result<(Summary, Placed)> {
    let (scenario, built) = load_scenario(scenario_path)?;
    match opts.realtime {
        None => drop(lockstep_dt(&scenario, &built)?),
        Some(rt) => {
            crate::realtime::check_realtime(&scenario, &built)?;
            crate::realtime::check_rate("--rate", rt.rate)?;
            crate::realtime::check_speed(rt.speed)?;
        }
    }
    let n = agent_count(&built);
    let vehicles = match &opts.vehicles {
        None => BTreeMap::new(),
        Some(_) if opts.realtime.is_none() => {
            bail!(
                "--vehicles: autopilots fly in real time only (lockstep flies the simulated vehicle); drop --lockstep"
            )
        }
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("--vehicles: reading {}", p.display()))?;
            crate::autopilot::parse_vehicles_file(&text, &p.display().to_string(), n)?
        }
    };
    let swarm = swarm_name(&scenario);
    let names = if opts.realtime.is_some() { realtime_names(n) } else { lockstep_names(n) };
    // Node k listens on ports[k]: 0 the recorder, id agent id, n + 1 the
    // leader; with --routers, alliance a's router on router_ports[a].
    let count = names.len();
    let alliance_of = alliances_of(&built);
    let router_count = if opts.routers { alliance_of.iter().max().map_or(0, |a| a + 1) } else { 0 };
    let (ports, router_ports): (Vec<u16>, Vec<u16>) = match opts.base_port {
        Some(p) if p as usize + count + router_count - 1 > u16::MAX as usize => {
            let what = if router_count > 0 {
                format!("{count} nodes and {router_count} router{}", if router_count == 1 { "" } else { "s" })
            } else {
                format!("{count} nodes")
            };
            bail!("--base-port {p}: {what} need ports up to {}", p as usize + count + router_count - 1)
        }
        Some(p) => block(p, count, router_count),
        None => {
            let first = crate::ports::free_ports(count + router_count).context("choosing the nodes' ports")?;
            block(first, count, router_count)
        }
    };
    let protocol = match (&opts.tls, opts.udp) {
        (Some(_), _) => "quic",
        (None, true) => "udp",
        (None, false) => "tcp",
    };
    if opts.udp && (opts.realtime.is_none() || opts.tls.is_some()) {
        bail!("--udp: best-effort links are for real-time runs without --tls (lockstep needs every message)");
    }
    // Node k's endpoint: its own port on loopback, or its namespace's address.
    let endpoint = |k: usize| match &opts.netns {
        Some(ns) => format!("{protocol}/{}.{}:7447", ns.subnet, k + 1),
        None => format!("{protocol}/127.0.0.1:{}", ports[k]),
    };
    // Node k's command: the node's executable, in its namespace if any.
    let command = |k: usize| match &opts.netns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.arg("netns").arg("exec").arg(format!("{}{k}", ns.prefix)).arg(&opts.exe);
            c
        }
        None => Command::new(&opts.exe),
    };
    if let Some(dir) = &opts.tls {
        // Every node's files are checked here, before any process starts.
        for name in &names {
            crate::tls::TlsFiles::of(dir, name)?;
        }
    }

    if opts.routers && (opts.netns.is_some() || opts.tls.is_some()) {
        bail!("--routers: the routers run on loopback without TLS (drop --netns and --tls)");
    }
    let by_scenario = placed_by_scenario(&scenario);
    if by_scenario {
        check_placement(&scenario, n, opts)?;
    }
    // The routers (one per alliance) first: a client cannot open before
    // its router is up.
    let mut routers = Children(Vec::new());
    let router_ep = |a: usize| format!("tcp/127.0.0.1:{}", router_ports[a]);
    if by_scenario {
        // The scenario's routers, each placed by its own entry.
        let listed = scenario.network.as_ref().map_or(&[][..], |net| &net.routers[..]);
        for (k, r) in listed.iter().enumerate() {
            let mut cmd = Command::new(&opts.exe);
            cmd.arg("router").arg("--scenario").arg(scenario_path).arg("--name").arg(&r.name).stdin(Stdio::null());
            let child = cmd.spawn().with_context(|| format!("starting router {}", r.name))?;
            routers.0.push((k + 1, child));
            for e in &r.listen {
                if let Some(port) = loopback_tcp_port(e) {
                    wait_for_port(port, opts.startup).with_context(|| format!("router {} never listened", r.name))?;
                }
            }
        }
    }
    for a in 0..router_ports.len() {
        let mut cmd = Command::new(&opts.exe);
        cmd.arg("router").arg("--listen").arg(router_ep(a)).stdin(Stdio::null());
        for b in 0..a {
            cmd.arg("--connect").arg(router_ep(b));
        }
        let child = cmd.spawn().with_context(|| format!("starting the router of alliance {}", a + 1))?;
        routers.0.push((a + 1, child));
        wait_for_port(router_ports[a], opts.startup)
            .with_context(|| format!("the router of alliance {} never listened", a + 1))?;
    }
    let zopts = match router_ports.first() {
        _ if by_scenario => ZenohOptions {
            tls: opts.tls.clone(),
            realtime: opts.realtime.is_some(),
            ..zenoh_options(&scenario, Role::Recorder, &LinkArgs::default())?
        },
        Some(_) => ZenohOptions {
            mode: "client".into(),
            connect: vec![router_ep(0)],
            realtime: opts.realtime.is_some(),
            ..ZenohOptions::default()
        },
        None => ZenohOptions {
            listen: vec![endpoint(0)],
            tls: opts.tls.clone(),
            realtime: opts.realtime.is_some(),
            ..ZenohOptions::default()
        },
    };
    let recorder: Box<dyn Endpoint> =
        Box::new(ZenohEndpoint::open(&zopts, &swarm, RECORDER).map_err(|e| anyhow!("recorder: {e}"))?);
    let policy = if opts.realtime.is_some() { auth::Policy::real_time() } else { auth::Policy::lockstep() };
    let (recorder, counts) = match &opts.keys {
        Some(dir) => {
            let (e, c) = auth::seal_from_dir(recorder, dir, &swarm, RECORDER, dim(&built), policy)?;
            (e, Some(c))
        }
        None => (recorder, None),
    };
    if let Some(dir) = &opts.keys {
        // Every agent's key is checked here, so that a bad one stops the run
        // before any process starts.
        let roster = crate::keys::Roster::load(&crate::keys::roster_path(dir))?;
        for id in 1..=n {
            crate::keys::load_identity(dir, &roster, &agent_name(id))?;
        }
    }
    let drops_file = |id: usize| std::env::temp_dir().join(format!("skein-drops-{}-{id}.json", std::process::id()));
    let mut children = Children(Vec::new());
    for id in 1..=n {
        let mut cmd = command(id);
        cmd.arg("agent")
            .arg("--scenario")
            .arg(scenario_path)
            .arg("--id")
            .arg(id.to_string())
            .arg("--swarm")
            .arg(&swarm)
            .arg("--deadline-ms")
            .arg(opts.deadline.as_millis().to_string())
            .arg("--startup-ms")
            .arg(opts.startup.as_millis().to_string())
            .stdin(Stdio::null());
        if by_scenario {
            // The agent reads its links from the scenario.
        } else if router_ports.is_empty() {
            cmd.arg("--listen").arg(endpoint(id));
            for k in 0..id {
                cmd.arg("--connect").arg(endpoint(k));
            }
        } else {
            cmd.args(["--mode", "client", "--connect"]).arg(router_ep(alliance_of[id - 1]));
        }
        if let Some(dir) = &opts.keys {
            cmd.arg("--keys").arg(dir).arg("--drops-out").arg(drops_file(id));
        }
        if let Some(dir) = &opts.tls {
            cmd.arg("--tls").arg(dir);
        }
        if let Some(rt) = opts.realtime {
            cmd.arg("--realtime").arg("--rate").arg(rt.rate.to_string()).arg("--speed").arg(rt.speed.to_string());
        }
        if let Some(line) = vehicles.get(&id) {
            cmd.args(line.agent_args());
        }
        let child = cmd.spawn().with_context(|| format!("starting {} for agent {id}", opts.exe.display()))?;
        children.0.push((id, child));
    }
    if let Some(rt) = opts.realtime {
        let mut cmd = command(n + 1);
        cmd.arg("leader")
            .arg("--scenario")
            .arg(scenario_path)
            .arg("--swarm")
            .arg(&swarm)
            .arg("--rate")
            .arg(rt.rate.to_string())
            .arg("--speed")
            .arg(rt.speed.to_string())
            .arg("--startup-ms")
            .arg(opts.startup.as_millis().to_string())
            .stdin(Stdio::null());
        if by_scenario {
            // The leader reads its links from the scenario.
        } else if router_ports.is_empty() {
            cmd.arg("--listen").arg(endpoint(n + 1));
            for k in 0..=n {
                cmd.arg("--connect").arg(endpoint(k));
            }
        } else {
            cmd.args(["--mode", "client", "--connect"]).arg(router_ep(0));
        }
        if let Some(dir) = &opts.keys {
            cmd.arg("--keys").arg(dir);
        }
        if let Some(dir) = &opts.tls {
            cmd.arg("--tls").arg(dir);
        }
        let child = cmd.spawn().with_context(|| format!("starting {} for the leader", opts.exe.display()))?;
        children.0.push((0, child));
    }
    let mut recorder = rendezvous(recorder, &swarm, RECORDER, &names, opts.startup)?;
    let target = Target::new(opts.out.clone(), opts.force, PathBuf::from("out").join(&scenario.name));
    let node = NodeOptions { swarm: swarm.clone(), deadline: opts.deadline };
    let result = match opts.realtime {
        None => record(&scenario, built, recorder, &node, &target, opts.quiet),
        Some(rt) => {
            // Every node is up: the epoch half a second (wall) ahead.
            let epoch = crate::realtime::publish_start(&mut *recorder, &swarm, count as u32, 0.5)?;
            let clock = crate::realtime::Clock { epoch, speed: rt.speed };
            let stash = std::collections::VecDeque::new();
            let lease = Duration::from_millis(zopts.lease_ms);
            record_realtime(&scenario, built, recorder, stash, clock, rt.rate, lease, &target, opts.quiet)
        }
    };
    // Every agent ends with the run; one that does not within the deadline is killed.
    let until = Instant::now() + opts.deadline;
    let mut failed = Vec::new();
    for (id, c) in &mut children.0 {
        let status = loop {
            match c.try_wait()? {
                Some(s) => break Some(s),
                None if Instant::now() > until => break None,
                None => std::thread::sleep(Duration::from_millis(20)),
            }
        };
        match status {
            Some(s) if s.success() => {}
            Some(s) => failed.push(format!("{} exited with {s}", node_label(*id))),
            None => failed.push(format!("{} did not end and was killed", node_label(*id))),
        }
    }
    let mut placed = result?;
    if let Some(c) = counts {
        let mut sum = c.snapshot();
        for id in 1..=n {
            let p = drops_file(id);
            let read = std::fs::read(&p).ok().and_then(|b| serde_json::from_slice::<BTreeMap<String, u64>>(&b).ok());
            let _ = std::fs::remove_file(&p);
            match read {
                Some(m) => auth::add_counts(&mut sum, &m),
                None => failed.push(format!("agent {id} wrote no drop counters")),
            }
        }
        placed.0.dropped = Some(sum);
        let json = serde_json::to_string_pretty(&placed.0)?;
        std::fs::write(placed.1.path().join("summary.json"), json + "\n").context("writing summary.json")?;
    }
    if !failed.is_empty() && opts.realtime.is_some() {
        // In real time the swarm flies on without a lost node, as it would
        // without a lost vehicle: the run is complete and says so.
        eprintln!("skein-node: launch: lost during the run: {} (the swarm flew on)", failed.join("; "));
    } else if !failed.is_empty() {
        bail!("{} (the output folder {} is complete)", failed.join("; "), placed.1.path().display());
    }
    Ok(placed)
}

/// How the supervisor names child `id` (0: the leader).
fn node_label(id: usize) -> String {
    if id == 0 { LEADER.to_string() } else { format!("agent {id}") }
}

/// Each agent's 0-based alliance.
fn alliances_of(built: &BuiltModel) -> Vec<usize> {
    fn of<const D: usize>(m: &skein_core::Model<D>) -> Vec<usize> {
        (0..m.n()).map(|i| m.structure.alliance_of(i)).collect()
    }
    match built {
        BuiltModel::D2(b) => of(&b.model),
        BuiltModel::D3(b) => of(&b.model),
    }
}

/// Checks that the scenario's `[network]` places every node `launch`
/// starts, and that no option places them too.
fn check_placement(scenario: &Scenario, n: usize, opts: &LaunchOptions) -> Result<()> {
    let origin = &scenario.origin;
    let clash = [
        ("--base-port", opts.base_port.is_some()),
        ("--routers", opts.routers),
        ("--netns", opts.netns.is_some()),
        ("--udp", opts.udp),
    ];
    if let Some((flag, _)) = clash.iter().find(|(_, on)| *on) {
        bail!("{flag}: the [network] section of {origin} places every node (drop {flag}, or the section's agents)");
    }
    let Some(net) = &scenario.network else { return Ok(()) };
    let mut missing: Vec<String> =
        (1..=n).filter(|&id| net.agent(id).is_none()).map(|id| Role::Agent(id).entry()).collect();
    if opts.realtime.is_some() && net.leader.is_none() {
        missing.push(Role::Leader.entry());
    }
    if net.recorder.is_none() {
        missing.push(Role::Recorder.entry());
    }
    if !missing.is_empty() {
        bail!("{origin}: [network] places some nodes, and launch starts them all: add {}", missing.join(", "));
    }
    Ok(())
}

/// The port of a `tcp/127.0.0.1:<port>` or `tcp/localhost:<port>` endpoint.
fn loopback_tcp_port(endpoint: &str) -> Option<u16> {
    let rest = endpoint.strip_prefix("tcp/")?;
    let address = rest.split(['?', '#']).next()?;
    let (host, port) = address.rsplit_once(':')?;
    matches!(host, "127.0.0.1" | "localhost").then(|| port.parse().ok()).flatten()
}

/// Waits until something listens on TCP port `port` of loopback.
fn wait_for_port(port: u16, timeout: Duration) -> Result<()> {
    let until = Instant::now() + timeout;
    let addr = std::net::SocketAddr::from(([127, 0, 0, 1], port));
    while std::net::TcpStream::connect_timeout(&addr, Duration::from_millis(200)).is_err() {
        if Instant::now() > until {
            bail!("nothing listens on 127.0.0.1:{port} after {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}
