//! The `skein-node` command: `agent` (one agent's node, flying the
//! simulated vehicle or an autopilot), `leader` (the virtual leader's
//! publisher), `router` (a Zenoh router) and `launch` (a whole run, one
//! process per agent). Everything it does is in the `skein_node` library.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Result, anyhow};
use clap::{Args, Parser, Subcommand};
use skein_node::autopilot::{VehicleSpec, build_vehicle};
use skein_node::bus::{Endpoint, Replay};
use skein_node::launch::{
    LEADER, LaunchOptions, RealtimeLaunch, agent_name, launch, load_scenario, lockstep_names, realtime_names,
    rendezvous, swarm_name,
};
use skein_node::node::{NodeOptions, agent_count, dim, run_agent};
use skein_node::placement::{self, LinkArgs, Role};
use skein_node::wire::{self, FORMAT_VERSION, LeaderMsg, Message};
use skein_node::zenoh_bus::{DEFAULT_LEASE_MS, ZenohEndpoint, ZenohOptions};
use skein_node::{auth, keys, realtime, tls};
use skein_scenario::Scenario;
use skein_scenario::scenario::BuiltModel;

#[derive(Parser)]
#[command(name = "skein-node", version, about = "One process per vehicle: skein's controller over Eclipse Zenoh")]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

/// How a node joins the network (what it leaves out comes from the
/// scenario's `[network]`, docs/network.md).
#[derive(Args, Clone)]
struct Net {
    /// The swarm's name in key expressions (default: `[network] swarm`, else the scenario's name).
    #[arg(long)]
    swarm: Option<String>,
    /// Zenoh mode: peer, or client of a router (default: the node's `[network]` entry, else peer).
    #[arg(long)]
    mode: Option<String>,
    /// An endpoint to listen on (repeatable), e.g. tcp/0.0.0.0:7447; with
    /// --connect it replaces the node's `[network]` entry.
    #[arg(long)]
    listen: Vec<String>,
    /// An endpoint to connect to (repeatable), e.g. tcp/10.0.0.2:7447.
    #[arg(long)]
    connect: Vec<String>,
    /// Link lease in ms (a partitioned node is seen gone within it; default:
    /// `[network] lease_ms`, else 2000).
    #[arg(long)]
    lease_ms: Option<u64>,
    /// Gossip scouting: peers find each other through those they reach.
    #[arg(long)]
    gossip: bool,
    /// Mutual TLS on every link: the folder of `keys gen --tls` (its ca.pem
    /// and this node's certificate and key); every endpoint must be quic/… or tls/….
    #[arg(long)]
    tls: Option<PathBuf>,
}

impl Net {
    /// The Zenoh options of node `role` of `scenario`; in real time a
    /// congested link drops (`realtime`).
    fn zenoh(&self, scenario: &Scenario, role: Role, realtime: bool) -> Result<ZenohOptions> {
        let args = LinkArgs {
            mode: self.mode.clone(),
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            lease_ms: self.lease_ms,
            gossip: self.gossip,
        };
        let opts = placement::zenoh_options(scenario, role, &args)?;
        Ok(ZenohOptions { realtime, tls: self.tls.clone(), ..opts })
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// Run one agent's node of a lockstep run.
    Agent {
        /// The scenario file (every node reads the same).
        #[arg(long)]
        scenario: PathBuf,
        /// The agent's 1-based id.
        #[arg(long)]
        id: usize,
        #[command(flatten)]
        net: Net,
        /// Longest wait for one round (ms); a node silent that long counts as lost.
        #[arg(long, default_value_t = 10_000)]
        deadline_ms: u64,
        /// Longest wait for every node to be up (ms).
        #[arg(long, default_value_t = 60_000)]
        startup_ms: u64,
        /// Authenticate every message: the key folder of `skein-node keys gen`
        /// (its roster.toml and this node's private key).
        #[arg(long)]
        keys: Option<PathBuf>,
        /// Write the counters of dropped messages (JSON) to this file at the end.
        #[arg(long)]
        drops_out: Option<PathBuf>,
        #[command(flatten)]
        rt: RealtimeArgs,
        #[command(flatten)]
        vehicle: VehicleArgs,
    },
    /// Key files of a swarm.
    Keys {
        #[command(subcommand)]
        command: KeysCmd,
    },
    /// Publish the virtual leader's state in real time on skein/<swarm>/leader/state.
    Leader {
        /// The scenario file.
        #[arg(long)]
        scenario: PathBuf,
        #[command(flatten)]
        net: Net,
        /// Messages per simulated second.
        #[arg(long, default_value_t = 50.0)]
        rate: f64,
        /// Simulated seconds per wall-clock second.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Start at this UNIX time (s) without waiting for the coordinator
        /// (hosts with synchronised clocks).
        #[arg(long)]
        start_at: Option<f64>,
        /// Longest wait for every node to be up and the start (ms).
        #[arg(long, default_value_t = 60_000)]
        startup_ms: u64,
        /// Authenticate every message: the key folder of `skein-node keys gen`.
        #[arg(long)]
        keys: Option<PathBuf>,
    },
    /// Run a scenario with one process per agent into an output folder: in
    /// real time (a leader node too), or in lockstep.
    Launch {
        /// The scenario file (fixed topology; lockstep: integrator rk4).
        scenario: PathBuf,
        /// Lockstep: every stage of every step is one round of messages, and
        /// the run is the simulator's twin to the bit.
        #[arg(long)]
        lockstep: bool,
        /// Real time: simulated seconds per wall-clock second.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Real time: control ticks per simulated second.
        #[arg(long, default_value_t = 50.0)]
        rate: f64,
        /// Output folder (default out/<name>/<stamp>, as skein run).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace an existing skein output folder at --out.
        #[arg(long)]
        force: bool,
        /// Longest wait for one round (ms).
        #[arg(long, default_value_t = 10_000)]
        deadline_ms: u64,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Node k listens on tcp/127.0.0.1:(BASE_PORT + k): 0 the recorder, k agent k,
        /// then the leader and the routers (default: a free block outside the
        /// kernel's ephemeral port range); an observer can then join the mesh.
        #[arg(long)]
        base_port: Option<u16>,
        /// Authenticate every message with the key folder of `skein-node keys gen`.
        #[arg(long)]
        keys: Option<PathBuf>,
        /// Mutual TLS on every link (quic/127.0.0.1 endpoints): the folder of
        /// `keys gen --tls` (KEYS/tls).
        #[arg(long)]
        tls: Option<PathBuf>,
        /// Real time: agents that fly autopilots, one line each:
        /// `<id> mavlink:<url> px4|ardupilot [E,N,U]` (`#` comments); the others fly sim.
        #[arg(long, value_name = "FILE")]
        vehicles: Option<PathBuf>,
        /// Fault tests: node k (0 the recorder, that is this process, which
        /// must run in namespace PREFIX0; k agent k; N+1 the leader) runs in
        /// network namespace PREFIXk and listens on tcp/SUBNET.(k+1):7447.
        #[arg(long, value_name = "PREFIX", requires = "netns_subnet")]
        netns: Option<String>,
        /// The first three octets of the namespaces' addresses, e.g. 10.77.0.
        #[arg(long, value_name = "SUBNET")]
        netns_subnet: Option<String>,
        /// Real time: UDP links between the nodes (a lost datagram is lost,
        /// as on a radio) instead of TCP.
        #[arg(long)]
        udp: bool,
        /// A Zenoh router per alliance, its agents its clients, the routers
        /// connected to each other (instead of a full mesh of peers).
        #[arg(long)]
        routers: bool,
    },
    /// Run a Zenoh router (its clients' messages routed to each other and
    /// to the routers it connects to) until SIGTERM or SIGINT.
    Router {
        /// The scenario whose `[[network.routers]]` entry --name places it.
        #[arg(long, requires = "name")]
        scenario: Option<PathBuf>,
        /// The router's name in the scenario's `[[network.routers]]`.
        #[arg(long, requires = "scenario")]
        name: Option<String>,
        /// An endpoint to listen on (repeatable), e.g. tcp/0.0.0.0:7447;
        /// it replaces the scenario's entry.
        #[arg(long, required_unless_present = "scenario")]
        listen: Vec<String>,
        /// Another router to connect to (repeatable).
        #[arg(long)]
        connect: Vec<String>,
        /// Link lease in ms (default: `[network] lease_ms`, else 2000).
        #[arg(long)]
        lease_ms: Option<u64>,
    },
}

/// The real-time clock of an agent's node.
#[derive(Args, Clone)]
struct RealtimeArgs {
    /// Run on the real-time clock (default: lockstep).
    #[arg(long)]
    realtime: bool,
    /// Real time: control ticks per simulated second.
    #[arg(long, default_value_t = 50.0)]
    rate: f64,
    /// Real time: simulated seconds per wall-clock second.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Real time: start at this UNIX time (s) without waiting for the
    /// coordinator (hosts with synchronised clocks).
    #[arg(long)]
    start_at: Option<f64>,
}

/// What an agent's node flies.
#[derive(Args, Clone)]
struct VehicleArgs {
    /// sim (the simulated double integrator) or mavlink:<url> (an autopilot:
    /// udpin:HOST:PORT, udpout:HOST:PORT or tcpout:HOST:PORT; needs --realtime).
    #[arg(long, default_value = "sim")]
    vehicle: String,
    /// The autopilot of --vehicle mavlink:<url>: px4 or ardupilot.
    #[arg(long)]
    autopilot: Option<String>,
    /// Mode (a): the vehicle's local origin in the swarm frame, E,N,U (m; default 0,0,0).
    #[arg(long, value_name = "E,N,U", allow_hyphen_values = true)]
    origin: Option<String>,
    /// Mode (b): the swarm frame's origin on WGS-84, LAT,LON,ALT (deg, deg, m AMSL).
    #[arg(long, value_name = "LAT,LON,ALT", allow_hyphen_values = true)]
    geo_ref: Option<String>,
    /// Takeoff altitude (m above the vehicle's local origin); a 2-D swarm flies
    /// at it. Default: 10 m, or in 3-D the agent's initial z.
    #[arg(long, value_name = "M", allow_hyphen_values = true)]
    takeoff_alt: Option<f64>,
}

/// The endpoint and clock of a real-time node: from `--start-at`, or by
/// meeting every node of the run and waiting for the coordinator's start.
fn realtime_start(
    endpoint: Box<dyn Endpoint>,
    swarm: &str,
    me: &str,
    n: usize,
    start_at: Option<f64>,
    speed: f64,
    startup: Duration,
) -> Result<(Box<dyn Endpoint>, realtime::Clock)> {
    if let Some(epoch) = start_at {
        if !(epoch.is_finite() && epoch > 0.0) {
            return Err(anyhow!("--start-at {epoch}: expected a UNIX time in seconds"));
        }
        return Ok((endpoint, realtime::Clock { epoch, speed }));
    }
    let mut endpoint = rendezvous(endpoint, swarm, me, &realtime_names(n), startup)?;
    let mut stash = std::collections::VecDeque::new();
    let epoch = realtime::wait_for_start(&mut *endpoint, startup, &mut stash).map_err(|e| anyhow!("{me}: {e}"))?;
    Ok((Box::new(Replay::new(endpoint, stash.into())), realtime::Clock { epoch, speed }))
}

#[derive(Subcommand)]
enum KeysCmd {
    /// Write a new roster and private keys (mode 0600, never printed) into a folder.
    Gen {
        /// The folder (created if missing; existing key files are never replaced).
        #[arg(long)]
        out: PathBuf,
        /// The swarm's name (as in `--swarm`; default of a launched run: the scenario's name).
        #[arg(long)]
        swarm: String,
        /// Number of agents (members agent-1..=N, besides leader and recorder).
        #[arg(long)]
        agents: usize,
        /// ed25519 (a key per member, the default) or hmac (one swarm key).
        #[arg(long, default_value = "ed25519")]
        mode: String,
        /// Also a swarm CA and a TLS certificate per member, into OUT/tls,
        /// for Zenoh's mutual TLS (`--tls OUT/tls`).
        #[arg(long)]
        tls: bool,
        /// A host name or IP address for a member's TLS certificate, besides
        /// localhost and 127.0.0.1 (repeatable): MEMBER=HOST, e.g. agent-3=10.0.0.3.
        #[arg(long, value_name = "MEMBER=HOST")]
        host: Vec<String>,
    },
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("skein-node: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Cmd::Keys { command: KeysCmd::Gen { out, swarm, agents, mode, tls: with_tls, host } } => {
            let hosts: Vec<(String, String)> = host
                .iter()
                .map(|h| match h.split_once('=') {
                    Some((m, h)) if !m.is_empty() && !h.is_empty() => Ok((m.to_string(), h.to_string())),
                    _ => Err(anyhow!("--host {h}: expected MEMBER=HOST, e.g. agent-3=10.0.0.3")),
                })
                .collect::<Result<_>>()?;
            if !with_tls && !hosts.is_empty() {
                return Err(anyhow!("--host names a TLS certificate's host: it needs --tls"));
            }
            let tls_dir = out.join("tls");
            if with_tls && std::fs::symlink_metadata(&tls_dir).is_ok() {
                return Err(anyhow!("refusing to replace existing files: {}", tls_dir.display()));
            }
            let mut written = keys::generate(&out, &swarm, agents, keys::Mode::parse(&mode)?)?;
            if with_tls {
                written.extend(tls::generate(&tls_dir, &swarm, &keys::member_names(agents), &hosts)?);
            }
            eprintln!("skein-node: wrote {} files into {} (private keys mode 0600)", written.len(), out.display());
            Ok(())
        }
        Cmd::Agent { scenario: path, id, net, deadline_ms, startup_ms, keys, drops_out, rt, vehicle } => {
            let spec = VehicleSpec::parse(
                &vehicle.vehicle,
                vehicle.autopilot.as_deref(),
                vehicle.origin.as_deref(),
                vehicle.geo_ref.as_deref(),
            )?;
            let mavlink = matches!(spec, VehicleSpec::Mavlink(_));
            if mavlink && !rt.realtime {
                return Err(anyhow!(
                    "--vehicle {}: an autopilot flies in real time: add --realtime (lockstep flies only the simulated vehicle)",
                    vehicle.vehicle
                ));
            }
            if mavlink && rt.speed != 1.0 {
                return Err(anyhow!("--speed {}: an autopilot flies in real time: --speed 1", rt.speed));
            }
            if let Some(h) = vehicle.takeoff_alt {
                if !mavlink {
                    return Err(anyhow!("--takeoff-alt {h}: only with --vehicle mavlink:<url>"));
                }
                if !(h.is_finite() && h > 0.0) {
                    return Err(anyhow!("--takeoff-alt {h}: expected metres above the vehicle's local origin, > 0"));
                }
            }
            let (scenario, built) = load_scenario(&path)?;
            if rt.realtime {
                realtime::check_realtime(&scenario, &built)?;
                realtime::check_rate("--rate", rt.rate)?;
                realtime::check_speed(rt.speed)?;
            }
            let policy = if rt.realtime { auth::Policy::real_time() } else { auth::Policy::lockstep() };
            let n = agent_count(&built);
            if id == 0 || id > n {
                return Err(anyhow!("--id {id}: the scenario has agents 1..={n}"));
            }
            let swarm = net.swarm.clone().unwrap_or_else(|| swarm_name(&scenario));
            wire::check_name("--swarm", &swarm).map_err(|e| anyhow!(e))?;
            let me = agent_name(id);
            let zopts = net.zenoh(&scenario, Role::Agent(id), rt.realtime)?;
            let sealed = |e: Box<dyn Endpoint>| match &keys {
                Some(dir) => auth::seal_from_dir(e, dir, &swarm, &me, dim(&built), policy).map(|(e, c)| (e, Some(c))),
                None => Ok((e, None)),
            };
            let (endpoint, counts) =
                sealed(Box::new(ZenohEndpoint::open(&zopts, &swarm, &me).map_err(|e| anyhow!("{me}: {e}"))?))?;
            let startup = Duration::from_millis(startup_ms);
            if rt.realtime {
                // Connected and airborne before the node meets the others, so the
                // takeoff takes none of the run's time.
                let ready = match &spec {
                    VehicleSpec::Sim => None,
                    VehicleSpec::Mavlink(_) => Some(
                        build_vehicle(&spec, &built, id - 1, vehicle.takeoff_alt).map_err(|e| anyhow!("{me}: {e}"))?,
                    ),
                };
                let (endpoint, clock) = realtime_start(endpoint, &swarm, &me, n, rt.start_at, rt.speed, startup)?;
                if ready.is_some() && clock.now() > 0.0 {
                    eprintln!(
                        "skein-node: {me}: warning: the vehicle was ready {:.2} s after the start (--start-at): it catches up",
                        clock.now()
                    );
                }
                let opts = realtime::RealtimeOptions { swarm, rate: rt.rate, lease: zopts.lease_ms as f64 / 1e3 };
                let report = realtime::run_agent(built, id - 1, ready, endpoint, clock, &opts)?;
                realtime::say(&format!("skein-node: {me}: ended at t = {}: {}", report.t_end, report.line()));
            } else {
                let endpoint = rendezvous(endpoint, &swarm, &me, &lockstep_names(n), startup)?;
                let opts = NodeOptions { swarm, deadline: Duration::from_millis(deadline_ms) };
                let report = run_agent(&scenario, built, id - 1, endpoint, &opts)?;
                eprintln!("skein-node: {me}: ended at t = {} ({} steps)", report.t, report.stats.steps_accepted);
            }
            if let Some(c) = counts {
                let json = serde_json::to_string(&c.snapshot())?;
                eprintln!("skein-node: {me}: accepted {}, dropped {}: {json}", c.accepted(), c.total());
                if let Some(p) = drops_out {
                    std::fs::write(&p, json).map_err(|e| anyhow!("writing {}: {e}", p.display()))?;
                }
            }
            Ok(())
        }
        Cmd::Leader { scenario: path, net, rate, speed, start_at, startup_ms, keys } => {
            realtime::check_rate("--rate", rate)?;
            realtime::check_speed(speed)?;
            let (scenario, built) = load_scenario(&path)?;
            let swarm = net.swarm.clone().unwrap_or_else(|| swarm_name(&scenario));
            wire::check_name("--swarm", &swarm).map_err(|e| anyhow!(e))?;
            let zopts = net.zenoh(&scenario, Role::Leader, true)?;
            let endpoint: Box<dyn Endpoint> =
                Box::new(ZenohEndpoint::open(&zopts, &swarm, LEADER).map_err(|e| anyhow!("leader: {e}"))?);
            let endpoint = match &keys {
                Some(dir) => {
                    auth::seal_from_dir(endpoint, dir, &swarm, LEADER, dim(&built), auth::Policy::real_time())?.0
                }
                None => endpoint,
            };
            let n = agent_count(&built);
            let startup = Duration::from_millis(startup_ms);
            let (mut endpoint, clock) = realtime_start(endpoint, &swarm, LEADER, n, start_at, speed, startup)?;
            match built {
                BuiltModel::D2(b) => publish_leader(&mut *endpoint, &swarm, &b.model, b.settings.t_end, rate, clock),
                BuiltModel::D3(b) => publish_leader(&mut *endpoint, &swarm, &b.model, b.settings.t_end, rate, clock),
            }
        }
        Cmd::Router { scenario, name, listen, connect, lease_ms } => {
            let opts = match (&scenario, &name) {
                (Some(path), Some(name)) => {
                    let (scenario, _) = load_scenario(path)?;
                    let args = LinkArgs { listen, connect, lease_ms, ..LinkArgs::default() };
                    placement::zenoh_options(&scenario, Role::Router(name), &args)?
                }
                _ => ZenohOptions {
                    mode: "router".into(),
                    listen,
                    connect,
                    lease_ms: lease_ms.unwrap_or(DEFAULT_LEASE_MS),
                    ..ZenohOptions::default()
                },
            };
            let _session = skein_node::zenoh_bus::open_router(&opts).map_err(|e| anyhow!("router: {e}"))?;
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
                signal_hook::flag::register(sig, stop.clone()).map_err(|e| anyhow!("router: {e}"))?;
            }
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(100));
            }
            Ok(())
        }
        Cmd::Launch {
            scenario,
            lockstep,
            speed,
            rate,
            out,
            force,
            deadline_ms,
            quiet,
            base_port,
            keys,
            tls,
            vehicles,
            netns,
            netns_subnet,
            udp,
            routers,
        } => {
            let netns = match (netns, netns_subnet) {
                (Some(prefix), Some(subnet)) => {
                    let octets: Vec<&str> = subnet.split('.').collect();
                    if octets.len() != 3 || octets.iter().any(|o| o.parse::<u8>().is_err()) {
                        return Err(anyhow!("--netns-subnet {subnet}: expected three octets, e.g. 10.77.0"));
                    }
                    if prefix.is_empty() || prefix.len() > 40 || !prefix.chars().all(|c| c.is_ascii_alphanumeric()) {
                        return Err(anyhow!("--netns {prefix}: expected 1-40 ASCII letters and digits"));
                    }
                    Some(skein_node::launch::Netns { prefix, subnet })
                }
                _ => None,
            };
            if vehicles.is_some() && !lockstep && speed != 1.0 {
                return Err(anyhow!("--speed {speed}: autopilots (--vehicles) fly in real time: --speed 1"));
            }
            let exe = std::env::current_exe().map_err(|e| anyhow!("finding the skein-node executable: {e}"))?;
            let opts = LaunchOptions {
                out,
                force,
                deadline: Duration::from_millis(deadline_ms),
                startup: Duration::from_secs(60),
                exe,
                quiet,
                base_port,
                keys,
                tls,
                realtime: (!lockstep).then_some(RealtimeLaunch { speed, rate }),
                vehicles,
                netns,
                udp,
                routers,
            };
            let (summary, placed) = launch(&scenario, &opts)?;
            println!("{}", skein_cli::run::describe(&summary, placed.path(), None));
            Ok(())
        }
    }
}

/// Publishes the leader's state `(x_l, v_l, u_l)` of the mission `rate`
/// times per simulated second on `clock`, until `t_end`.
fn publish_leader<const D: usize>(
    endpoint: &mut dyn Endpoint,
    swarm: &str,
    model: &skein_core::Model<D>,
    t_end: f64,
    rate: f64,
    clock: realtime::Clock,
) -> Result<()> {
    let key = wire::leader_key(swarm);
    for seq in 0u64.. {
        let t = (seq as f64 / rate).min(t_end);
        std::thread::sleep(clock.until(t));
        let l = model.leader.state(t);
        let msg = Message::Leader(LeaderMsg {
            version: FORMAT_VERSION,
            seq,
            step: seq,
            t,
            x: l.x.as_slice().to_vec(),
            v: l.v.as_slice().to_vec(),
            u: l.u.as_slice().to_vec(),
        });
        endpoint.publish(&key, wire::encode(&msg)).map_err(|e| anyhow!("leader: {e}"))?;
        if t >= t_end {
            break;
        }
    }
    Ok(())
}
