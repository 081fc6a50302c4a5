//! # Placement: each node's links, from the command line or the scenario
//!
//! A node's Zenoh mode and endpoints come from its command line
//! (`--listen`, `--connect`, `--mode`) or, where the command line gives
//! no endpoint, from its entry in the scenario's `[network]` section
//! ([`skein_scenario::network`]): `[[network.agents]]` by id,
//! `[network.leader]`, `[network.recorder]`, `[[network.routers]]` by
//! name. The lease and gossip come from the command line, else from
//! `[network]`, else the defaults. A node with no endpoint from either
//! is refused: it could hear no one.

use anyhow::{Result, bail};
use skein_scenario::Scenario;
use skein_scenario::network::NetworkSection;

use crate::zenoh_bus::{DEFAULT_LEASE_MS, ZenohOptions};

/// A node of a run, as `[network]` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role<'a> {
    /// Agent `id` (1-based).
    Agent(usize),
    /// The virtual leader's node.
    Leader,
    /// The recorder (`skein-node launch`).
    Recorder,
    /// The router of this name.
    Router(&'a str),
}

impl Role<'_> {
    /// The node in words: `agent 3`, `the leader`, `router alliance-1`.
    pub fn label(&self) -> String {
        match self {
            Role::Agent(id) => format!("agent {id}"),
            Role::Leader => "the leader".into(),
            Role::Recorder => "the recorder".into(),
            Role::Router(name) => format!("router {name}"),
        }
    }

    /// Where its entry goes in `[network]`.
    pub fn entry(&self) -> String {
        match self {
            Role::Agent(id) => format!("[[network.agents]] id = {id}"),
            Role::Leader => "[network.leader]".into(),
            Role::Recorder => "[network.recorder]".into(),
            Role::Router(name) => format!("[[network.routers]] name = \"{name}\""),
        }
    }
}

/// A node's links as its command line gives them; what it leaves out
/// comes from `[network]` (module docs).
#[derive(Debug, Clone, Default)]
pub struct LinkArgs {
    /// `--mode`.
    pub mode: Option<String>,
    /// `--listen`.
    pub listen: Vec<String>,
    /// `--connect`.
    pub connect: Vec<String>,
    /// `--lease-ms`.
    pub lease_ms: Option<u64>,
    /// `--gossip`.
    pub gossip: bool,
}

/// Whether `[network]` places the agents (lists at least one): then
/// `launch` takes every node's links from it.
pub fn placed_by_scenario(scenario: &Scenario) -> bool {
    scenario.network.as_ref().is_some_and(|n| !n.agents.is_empty())
}

/// The entry of `role` in `net`: mode, listen and connect endpoints.
fn entry<'n>(net: &'n NetworkSection, role: Role) -> Option<(&'static str, &'n [String], &'n [String])> {
    match role {
        Role::Agent(id) => net.agent(id).map(|a| (a.mode.name(), &a.listen[..], &a.connect[..])),
        Role::Leader => net.leader.as_ref().map(|l| (l.mode.name(), &l.listen[..], &l.connect[..])),
        Role::Recorder => net.recorder.as_ref().map(|l| (l.mode.name(), &l.listen[..], &l.connect[..])),
        Role::Router(name) => net.router(name).map(|r| ("router", &r.listen[..], &r.connect[..])),
    }
}

/// The Zenoh options of node `role` of `scenario` with the command line's
/// `args` (module docs).
pub fn zenoh_options(scenario: &Scenario, role: Role, args: &LinkArgs) -> Result<ZenohOptions> {
    let net = scenario.network.as_ref();
    let given = !args.listen.is_empty() || !args.connect.is_empty();
    let (mode, listen, connect) = match net.and_then(|n| entry(n, role)) {
        _ if given => (None, args.listen.clone(), args.connect.clone()),
        Some((mode, listen, connect)) => (Some(mode), listen.to_vec(), connect.to_vec()),
        None => bail!(
            "{}: no endpoint to listen on or connect to: give --listen/--connect, or {} in {}'s [network]",
            role.label(),
            role.entry(),
            scenario.origin
        ),
    };
    let mode = match role {
        Role::Router(_) => "router".to_string(),
        _ => args.mode.clone().or(mode.map(str::to_string)).unwrap_or_else(|| "peer".into()),
    };
    Ok(ZenohOptions {
        mode,
        listen,
        connect,
        lease_ms: args.lease_ms.or(net.map(|n| n.lease_ms)).unwrap_or(DEFAULT_LEASE_MS),
        gossip: args.gossip || net.is_some_and(|n| n.gossip),
        ..ZenohOptions::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use skein_scenario::{ValidateOptions, presets, validate};

    fn with_network(extra: &str) -> Scenario {
        let text = format!("{}\n{extra}", presets::find("paper-fig4").unwrap().toml);
        validate(&text, "fig4.toml", &ValidateOptions::default()).into_result().unwrap().scenario
    }

    const NETWORK: &str = r#"
[network]
lease_ms = 500
[network.leader]
listen = ["udp/10.0.0.100:7447"]
connect = ["udp/10.0.0.1:7447"]
[[network.agents]]
id = 1
listen = ["udp/10.0.0.1:7447"]
[[network.agents]]
id = 2
mode = "client"
connect = ["tcp/10.0.1.254:7447"]
[[network.routers]]
name = "alliance-1"
listen = ["tcp/10.0.1.254:7447"]
"#;

    #[test]
    fn a_node_takes_its_entry_unless_the_command_line_gives_endpoints() {
        let s = with_network(NETWORK);
        let none = LinkArgs::default();
        let leader = zenoh_options(&s, Role::Leader, &none).unwrap();
        assert_eq!((leader.mode.as_str(), leader.lease_ms), ("peer", 500));
        assert_eq!(leader.listen, ["udp/10.0.0.100:7447"]);
        assert_eq!(leader.connect, ["udp/10.0.0.1:7447"]);
        let two = zenoh_options(&s, Role::Agent(2), &none).unwrap();
        assert_eq!((two.mode.as_str(), &two.connect[..]), ("client", &["tcp/10.0.1.254:7447".to_string()][..]));
        let router = zenoh_options(&s, Role::Router("alliance-1"), &none).unwrap();
        assert_eq!((router.mode.as_str(), &router.listen[..]), ("router", &["tcp/10.0.1.254:7447".to_string()][..]));
        // The command line's endpoints replace the entry; its lease replaces the section's.
        let args = LinkArgs { listen: vec!["tcp/127.0.0.1:9000".into()], lease_ms: Some(3000), ..LinkArgs::default() };
        let one = zenoh_options(&s, Role::Agent(1), &args).unwrap();
        assert_eq!((one.listen, one.connect.len(), one.lease_ms), (vec!["tcp/127.0.0.1:9000".to_string()], 0, 3000));
        assert!(placed_by_scenario(&s));
    }

    #[test]
    fn a_node_without_endpoints_is_refused_and_told_where_to_put_them() {
        let s = with_network(NETWORK);
        let e = zenoh_options(&s, Role::Agent(3), &LinkArgs::default()).unwrap_err().to_string();
        assert!(e.contains("agent 3: no endpoint") && e.contains("[[network.agents]] id = 3 in fig4.toml"), "{e}");
        let bare = with_network("");
        assert!(!placed_by_scenario(&bare));
        let e = zenoh_options(&bare, Role::Router("r"), &LinkArgs::default()).unwrap_err().to_string();
        assert!(e.contains("[[network.routers]] name = \"r\""), "{e}");
    }
}
