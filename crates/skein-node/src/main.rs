//! The `skein-node` command: `agent` (one agent's node), `leader` (the
//! virtual leader's publisher) and `launch` (a whole lockstep run, one
//! process per agent). Everything it does is in the `skein_node` library.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use clap::{Args, Parser, Subcommand};
use skein_node::bus::Endpoint;
use skein_node::launch::{LaunchOptions, agent_name, launch, load_scenario, lockstep_names, rendezvous, swarm_name};
use skein_node::node::{NodeOptions, agent_count, dim, run_agent};
use skein_node::wire::{self, FORMAT_VERSION, LeaderMsg, Message};
use skein_node::zenoh_bus::{DEFAULT_LEASE_MS, ZenohEndpoint, ZenohOptions};
use skein_node::{auth, keys, tls};
use skein_scenario::scenario::BuiltModel;

#[derive(Parser)]
#[command(name = "skein-node", version, about = "One process per vehicle: skein's controller over Eclipse Zenoh")]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

/// How a node joins the network.
#[derive(Args, Clone)]
struct Net {
    /// The swarm's name in key expressions (default: the scenario's name).
    #[arg(long)]
    swarm: Option<String>,
    /// Zenoh mode: peer, or client of a router.
    #[arg(long, default_value = "peer")]
    mode: String,
    /// An endpoint to listen on (repeatable), e.g. tcp/0.0.0.0:7447.
    #[arg(long)]
    listen: Vec<String>,
    /// An endpoint to connect to (repeatable), e.g. tcp/10.0.0.2:7447.
    #[arg(long)]
    connect: Vec<String>,
    /// Link lease in ms (a partitioned node is seen gone within it).
    #[arg(long, default_value_t = DEFAULT_LEASE_MS)]
    lease_ms: u64,
    /// Gossip scouting: peers find each other through those they reach.
    #[arg(long)]
    gossip: bool,
    /// Mutual TLS on every link: the folder of `keys gen --tls` (its ca.pem
    /// and this node's certificate and key); every endpoint must be quic/… or tls/….
    #[arg(long)]
    tls: Option<PathBuf>,
}

impl Net {
    fn zenoh(&self) -> ZenohOptions {
        ZenohOptions {
            mode: self.mode.clone(),
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            lease_ms: self.lease_ms,
            gossip: self.gossip,
            tls: self.tls.clone(),
            ..ZenohOptions::default()
        }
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
        /// Messages per second.
        #[arg(long, default_value_t = 20.0)]
        rate: f64,
        /// Simulated seconds per wall-clock second.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
    },
    /// Run a scenario in lockstep, one process per agent, into an output folder.
    Launch {
        /// The scenario file (integrator rk4, fixed topology).
        scenario: PathBuf,
        /// Lockstep: every stage of every step is one round of messages (the
        /// only clock built so far, so it must be given).
        #[arg(long)]
        lockstep: bool,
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
        /// Node k listens on tcp/127.0.0.1:(BASE_PORT + k): 0 the recorder, k agent k
        /// (default: free ports); an observer can then join the mesh.
        #[arg(long)]
        base_port: Option<u16>,
        /// Authenticate every message with the key folder of `skein-node keys gen`.
        #[arg(long)]
        keys: Option<PathBuf>,
        /// Mutual TLS on every link (quic/127.0.0.1 endpoints): the folder of
        /// `keys gen --tls` (KEYS/tls).
        #[arg(long)]
        tls: Option<PathBuf>,
    },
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
        Cmd::Agent { scenario: path, id, net, deadline_ms, startup_ms, keys, drops_out } => {
            let (scenario, built) = load_scenario(&path)?;
            let n = agent_count(&built);
            if id == 0 || id > n {
                return Err(anyhow!("--id {id}: the scenario has agents 1..={n}"));
            }
            let swarm = net.swarm.clone().unwrap_or_else(|| swarm_name(&scenario));
            wire::check_name("--swarm", &swarm).map_err(|e| anyhow!(e))?;
            let me = agent_name(id);
            let sealed = |e: Box<dyn Endpoint>| match &keys {
                Some(dir) => auth::seal_from_dir(e, dir, &swarm, &me, dim(&built), auth::Policy::lockstep())
                    .map(|(e, c)| (e, Some(c))),
                None => Ok((e, None)),
            };
            let (endpoint, counts) =
                sealed(Box::new(ZenohEndpoint::open(&net.zenoh(), &swarm, &me).map_err(|e| anyhow!("{me}: {e}"))?))?;
            let endpoint = rendezvous(endpoint, &swarm, &me, &lockstep_names(n), Duration::from_millis(startup_ms))?;
            let opts = NodeOptions { swarm, deadline: Duration::from_millis(deadline_ms) };
            let report = run_agent(&scenario, built, id - 1, endpoint, &opts)?;
            eprintln!("skein-node: {me}: ended at t = {} ({} steps)", report.t, report.stats.steps_accepted);
            if let Some(c) = counts {
                let json = serde_json::to_string(&c.snapshot())?;
                eprintln!("skein-node: {me}: accepted {}, dropped {}: {json}", c.accepted(), c.total());
                if let Some(p) = drops_out {
                    std::fs::write(&p, json).map_err(|e| anyhow!("writing {}: {e}", p.display()))?;
                }
            }
            Ok(())
        }
        Cmd::Leader { scenario: path, net, rate, speed } => {
            if !(rate.is_finite() && rate > 0.0 && rate <= 1000.0) {
                return Err(anyhow!("--rate {rate}: expected a number of Hz in (0, 1000]"));
            }
            if !(speed.is_finite() && speed > 0.0) {
                return Err(anyhow!("--speed {speed}: expected a finite number > 0"));
            }
            let (scenario, built) = load_scenario(&path)?;
            let swarm = net.swarm.clone().unwrap_or_else(|| swarm_name(&scenario));
            wire::check_name("--swarm", &swarm).map_err(|e| anyhow!(e))?;
            let mut endpoint =
                ZenohEndpoint::open(&net.zenoh(), &swarm, "leader").map_err(|e| anyhow!("leader: {e}"))?;
            match built {
                BuiltModel::D2(b) => publish_leader(&mut endpoint, &swarm, &b.model, b.settings.t_end, rate, speed),
                BuiltModel::D3(b) => publish_leader(&mut endpoint, &swarm, &b.model, b.settings.t_end, rate, speed),
            }
        }
        Cmd::Launch { scenario, lockstep, out, force, deadline_ms, quiet, base_port, keys, tls } => {
            if !lockstep {
                return Err(anyhow!("launch: only the lockstep clock is built so far: pass --lockstep"));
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
            };
            let (summary, placed) = launch(&scenario, &opts)?;
            println!("{}", skein_cli::run::describe(&summary, placed.path()));
            Ok(())
        }
    }
}

/// Publishes the leader's state `(x_l, v_l, u_l)` at `rate` Hz of wall
/// time, the simulated time running `speed` times faster, until `t_end`.
fn publish_leader<const D: usize>(
    endpoint: &mut ZenohEndpoint,
    swarm: &str,
    model: &skein_core::Model<D>,
    t_end: f64,
    rate: f64,
    speed: f64,
) -> Result<()> {
    let start = Instant::now();
    let key = wire::leader_key(swarm);
    for seq in 0u64.. {
        let t = (seq as f64 / rate * speed).min(t_end);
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
            return Ok(());
        }
        if let Some(wait) =
            (start + Duration::from_secs_f64((seq + 1) as f64 / rate)).checked_duration_since(Instant::now())
        {
            std::thread::sleep(wait);
        }
    }
    Ok(())
}
