//! # `[network]`: where each node of a distributed run listens and connects
//!
//! `skein run` does not read this section; `skein-node` does
//! (docs/network.md). It places every node of a deployment once, in the
//! file every node reads: the swarm's name in key expressions, the link
//! lease, and for each node (every agent by id, the virtual leader, the
//! recorder, each router) its Zenoh mode and its endpoints. A node's own
//! `--listen`/`--connect` on the command line replace its entry.
//!
//! An endpoint is a Zenoh locator `<protocol>/<host>:<port>`, the protocol
//! one of `tcp`, `udp`, `quic`, `tls` (the last two need the swarm's TLS
//! folder), optionally followed by Zenoh's `?metadata` or `#config`
//! (`tcp/10.0.0.2:7447#iface=wlan0`). Two topologies work with Zenoh 1.10
//! (docs/deployment.md): a full mesh of peers (each node listens, and
//! connects to the nodes it must hear), and a router per alliance with its
//! members as clients and the routers connected to each other; a router
//! does not forward between two peers, and peers do not relay.

use serde::{Deserialize, Serialize};

use crate::scenario::KeyProblem;
use crate::schema::{Field, Kind, opt, req};

/// The longest swarm name (bytes): the node's key-expression limit.
pub const MAX_SWARM_NAME: usize = 64;

/// The lease bounds (ms): below the lower one a loaded host drops links
/// that are up; above the upper one a lost node is seen gone after minutes.
pub const LEASE_MS: (u64, u64) = (100, 600_000);

/// The transport protocols an endpoint may name.
pub const PROTOCOLS: [&str; 4] = ["tcp", "udp", "quic", "tls"];

/// `mode` of a node: a peer (of the mesh) or the client of a router.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum NodeMode {
    /// A peer: it listens and connects to other peers.
    #[default]
    Peer,
    /// A client of the router(s) it connects to.
    Client,
}

impl NodeMode {
    /// The mode's name as Zenoh spells it.
    pub fn name(self) -> &'static str {
        match self {
            NodeMode::Peer => "peer",
            NodeMode::Client => "client",
        }
    }
}

/// `[network.leader]`, `[network.recorder]`: one node's links.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NodeLinks {
    /// `peer` or `client`.
    pub mode: NodeMode,
    /// Endpoints it listens on.
    pub listen: Vec<String>,
    /// Endpoints it connects to.
    pub connect: Vec<String>,
}

/// `[[network.agents]]`: agent `id`'s node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentLinks {
    /// The agent's 1-based id.
    pub id: usize,
    /// `peer` or `client`.
    #[serde(default)]
    pub mode: NodeMode,
    /// Endpoints it listens on.
    #[serde(default)]
    pub listen: Vec<String>,
    /// Endpoints it connects to.
    #[serde(default)]
    pub connect: Vec<String>,
}

/// `[[network.routers]]`: a Zenoh router (`skein-node router --name`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouterLinks {
    /// Its name (`skein-node router --scenario S --name NAME`).
    pub name: String,
    /// Endpoints it listens on (at least one).
    pub listen: Vec<String>,
    /// Other routers it connects to.
    #[serde(default)]
    pub connect: Vec<String>,
}

/// `[network]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkSection {
    /// The swarm's name in key expressions (default: the scenario's name).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub swarm: Option<String>,
    /// Link lease (ms): a node cut off is seen gone within it.
    #[serde(default = "default_lease_ms")]
    pub lease_ms: u64,
    /// Gossip scouting: peers learn of each other through those they reach.
    #[serde(default)]
    pub gossip: bool,
    /// The virtual leader's node.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leader: Option<NodeLinks>,
    /// The recorder's node (`skein-node launch`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recorder: Option<NodeLinks>,
    /// Each agent's node.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub agents: Vec<AgentLinks>,
    /// The routers.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub routers: Vec<RouterLinks>,
}

fn default_lease_ms() -> u64 {
    2000
}

const ENDPOINTS: Kind = Kind::Texts;
const MODE: Kind = Kind::Choice(&["peer", "client"]);

/// The keys of `[network.leader]` and `[network.recorder]`.
pub const NODE: &[Field] = &[
    opt("mode", MODE, "\"peer\"", "A peer of the mesh, or the client of the routers it connects to."),
    opt("listen", ENDPOINTS, "[]", "Endpoints it listens on: \"tcp/10.0.0.1:7447\" (tcp, udp, quic, tls)."),
    opt("connect", ENDPOINTS, "[]", "Endpoints it connects to (a client: its routers)."),
];

/// The keys of `[[network.agents]]`.
pub const AGENT: &[Field] = &[
    req("id", Kind::Int, "The agent's id (1-based)."),
    opt("mode", MODE, "\"peer\"", "A peer of the mesh, or the client of the routers it connects to."),
    opt("listen", ENDPOINTS, "[]", "Endpoints it listens on."),
    opt("connect", ENDPOINTS, "[]", "Endpoints it connects to."),
];

/// The keys of `[[network.routers]]`.
pub const ROUTER: &[Field] = &[
    req("name", Kind::Text, "Its name: skein-node router --scenario S --name NAME."),
    req("listen", ENDPOINTS, "Endpoints it listens on (its clients connect to one)."),
    opt("connect", ENDPOINTS, "[]", "Other routers' endpoints it connects to."),
];

/// The keys of `[network]`.
pub const NETWORK: &[Field] = &[
    opt("swarm", Kind::Text, "the scenario's name", "The swarm's name in key expressions skein/<swarm>/…."),
    opt("lease_ms", Kind::Int, "2000", "Link lease (ms): a node cut off is seen gone within it."),
    opt("gossip", Kind::Bool, "false", "Gossip scouting: peers learn of each other through those they reach."),
    opt("leader", Kind::Table(NODE), "command line", "The virtual leader's node."),
    opt("recorder", Kind::Table(NODE), "launch's own", "The recorder's node (skein-node launch)."),
    opt("agents", Kind::Tables(AGENT), "command line", "Each agent's node, by id."),
    opt("routers", Kind::Tables(ROUTER), "none", "Zenoh routers (multi-hop: a router per alliance)."),
];

/// What is wrong with endpoint `e`, if anything: `<protocol>/<host>:<port>`
/// with an optional `?metadata` or `#config` tail.
pub fn endpoint_problem(e: &str) -> Option<String> {
    let expected = "expected <protocol>/<host>:<port> with protocol tcp, udp, quic or tls (\"tcp/10.0.0.2:7447\")";
    let Some((protocol, rest)) = e.split_once('/') else {
        return Some(format!("found \"{e}\", {expected}"));
    };
    if !PROTOCOLS.contains(&protocol) {
        return Some(format!("found the protocol \"{protocol}\" in \"{e}\", {expected}"));
    }
    let address = rest.split(['?', '#']).next().unwrap_or_default();
    let Some((host, port)) = address.rsplit_once(':') else {
        return Some(format!("found \"{e}\" without a port, {expected}"));
    };
    let bracketed = host.starts_with('[') && host.ends_with(']') && host.len() > 2;
    let plain = !host.is_empty() && host.chars().all(|c| c.is_ascii_alphanumeric() || c == '.' || c == '-');
    if !(bracketed || plain) {
        return Some(format!("found the host \"{host}\" in \"{e}\", expected a name, an IPv4 address or [IPv6]"));
    }
    if port.parse::<u16>().is_err() {
        return Some(format!("found the port \"{port}\" in \"{e}\", expected a whole number 0 to 65535"));
    }
    None
}

/// The problems of one node's links at `key`: each endpoint's syntax, and
/// a client's router.
fn check_links(out: &mut Vec<KeyProblem>, key: &str, mode: NodeMode, listen: &[String], connect: &[String]) {
    for (what, list) in [("listen", listen), ("connect", connect)] {
        for (k, e) in list.iter().enumerate() {
            if let Some(m) = endpoint_problem(e) {
                out.push(KeyProblem::new(format!("{key}.{what}[{k}]"), m));
            }
        }
    }
    if mode == NodeMode::Client && connect.is_empty() {
        out.push(KeyProblem::new(
            format!("{key}.connect"),
            "found none, expected the endpoint of a router: a client hears the swarm through its router",
        ));
    }
}

impl NetworkSection {
    /// Agent `id`'s entry.
    pub fn agent(&self, id: usize) -> Option<&AgentLinks> {
        self.agents.iter().find(|a| a.id == id)
    }

    /// The router named `name`.
    pub fn router(&self, name: &str) -> Option<&RouterLinks> {
        self.routers.iter().find(|r| r.name == name)
    }

    /// Every problem of the section in a swarm of `n` agents, by key path.
    pub fn problems(&self, n: usize) -> Vec<KeyProblem> {
        let mut out = Vec::new();
        if let Some(s) = &self.swarm {
            let ok = s.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
            if s.is_empty() || s.len() > MAX_SWARM_NAME || !ok {
                out.push(KeyProblem::new(
                    "network.swarm",
                    format!("found \"{s}\", expected 1 to {MAX_SWARM_NAME} characters of A-Z, a-z, 0-9, - and _"),
                ));
            }
        }
        if !(LEASE_MS.0..=LEASE_MS.1).contains(&self.lease_ms) {
            out.push(KeyProblem::new(
                "network.lease_ms",
                format!("found {}, expected {} to {} ms", self.lease_ms, LEASE_MS.0, LEASE_MS.1),
            ));
        }
        for (name, node) in [("leader", &self.leader), ("recorder", &self.recorder)] {
            if let Some(l) = node {
                check_links(&mut out, &format!("network.{name}"), l.mode, &l.listen, &l.connect);
            }
        }
        let mut seen = vec![false; n];
        for (k, a) in self.agents.iter().enumerate() {
            let key = format!("network.agents[{k}]");
            match a.id.checked_sub(1).and_then(|i| seen.get_mut(i)) {
                None => out.push(KeyProblem::new(
                    format!("{key}.id"),
                    format!("found {}, expected an agent id from 1 to {n}", a.id),
                )),
                Some(s) if *s => out.push(KeyProblem::new(
                    format!("{key}.id"),
                    format!("found agent {} a second time, expected one entry per agent", a.id),
                )),
                Some(s) => *s = true,
            }
            check_links(&mut out, &key, a.mode, &a.listen, &a.connect);
        }
        for (k, r) in self.routers.iter().enumerate() {
            let key = format!("network.routers[{k}]");
            check_links(&mut out, &key, NodeMode::Peer, &r.listen, &r.connect);
            if r.listen.is_empty() {
                out.push(KeyProblem::new(
                    format!("{key}.listen"),
                    "found none, expected an endpoint its clients reach",
                ));
            }
            if self.routers[..k].iter().any(|o| o.name == r.name) {
                out.push(KeyProblem::new(
                    format!("{key}.name"),
                    format!("found \"{}\" a second time, expected one router per name", r.name),
                ));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_checked_as_zenoh_locators() {
        for ok in ["tcp/10.0.0.2:7447", "udp/127.0.0.1:0", "quic/[::1]:7447", "tls/uav-3.local:7447#iface=wlan0"] {
            assert_eq!(endpoint_problem(ok), None, "{ok}");
        }
        for (bad, says) in [
            ("10.0.0.2:7447", "expected <protocol>"),
            ("ws/10.0.0.2:7447", "the protocol \"ws\""),
            ("tcp/10.0.0.2", "without a port"),
            ("tcp/:7447", "the host \"\""),
            ("tcp/10.0.0.2:70000", "the port \"70000\""),
            ("tcp/a b:1", "the host \"a b\""),
        ] {
            let m = endpoint_problem(bad).unwrap_or_else(|| panic!("{bad} accepted"));
            assert!(m.contains(says), "{bad}: {m}");
        }
    }

    #[test]
    fn the_validator_reports_each_problem_at_its_line() {
        use crate::{ValidateOptions, presets, validate};
        let base = presets::find("paper-fig4").unwrap().toml;
        let lines = base.lines().count();
        let text =
            format!("{base}\n[network]\nleases_ms = 5\n[[network.agents]]\nid = 9\nlisten = [\"tcp/10.0.0.1\", 3]\n");
        let Err(e) = validate(&text, "fig4.toml", &ValidateOptions::default()).into_result() else {
            panic!("accepted")
        };
        let (line, text) = at_of(&e, "network.leases_ms");
        assert_eq!(line, Some(lines + 3));
        assert!(text.contains("did you mean `lease_ms`?"), "{text}");
        let (line, text) = at_of(&e, "network.agents[0].listen[1]");
        assert_eq!(line, Some(lines + 6));
        assert!(text.contains("expected a string"), "{text}");
        // The schema pass stops the file at its type errors; fixed, the
        // section's own checks run.
        let text = format!("{base}\n[network]\n[[network.agents]]\nid = 9\nlisten = [\"tcp/10.0.0.1\"]\n");
        let Err(e) = validate(&text, "fig4.toml", &ValidateOptions::default()).into_result() else {
            panic!("accepted")
        };
        let (line, text) = at_of(&e, "network.agents[0].listen[0]");
        assert_eq!(line, Some(lines + 5));
        assert!(text.contains("without a port"), "{text}");
        let (_, text) = at_of(&e, "network.agents[0].id");
        assert!(text.contains("found 9, expected an agent id from 1 to 4"), "{text}");
    }

    /// The `[network]` examples of docs/deployment.md are valid on paper-fig4.
    #[test]
    fn the_deployment_examples_validate() {
        use crate::{ValidateOptions, presets, validate};
        let doc = include_str!("../../../docs/deployment.md");
        let blocks: Vec<&str> = doc.split("```toml\n").skip(1).map(|b| b.split("```").next().unwrap()).collect();
        assert_eq!(blocks.len(), 2, "docs/deployment.md's toml blocks");
        for b in blocks {
            let section = if b.contains("[network]\n") { b.to_string() } else { format!("[network]\n{b}") };
            let text = format!("{}\n{section}", presets::find("paper-fig4").unwrap().toml);
            let v = validate(&text, "docs/deployment.md", &ValidateOptions::default()).into_result();
            let Ok(v) = v else { panic!("{b}: {:?}", v.err().map(|e| e.to_string())) };
            assert!(v.scenario.network.is_some_and(|n| !n.agents.is_empty()));
        }
    }

    fn at_of(e: &crate::ScenarioError, key: &str) -> (Option<usize>, String) {
        let d = e.diagnostics.iter().find(|d| d.key == key).unwrap_or_else(|| panic!("no {key}: {e:?}"));
        (d.position.map(|p| p.0), d.to_string())
    }

    #[test]
    fn problems_name_the_key() {
        let net: NetworkSection = toml::from_str(
            r#"
            swarm = "fig 4"
            lease_ms = 10
            [leader]
            mode = "client"
            [[agents]]
            id = 1
            listen = ["tcp/127.0.0.1:7001"]
            [[agents]]
            id = 5
            [[agents]]
            id = 1
            connect = ["tcp/127.0.0.1"]
            [[routers]]
            name = "r"
            listen = []
            "#,
        )
        .unwrap();
        let problems: Vec<String> = net.problems(4).iter().map(|p| p.to_string()).collect();
        let expect = [
            "network.swarm: found \"fig 4\"",
            "network.lease_ms: found 10, expected 100 to 600000 ms",
            "network.leader.connect: found none, expected the endpoint of a router",
            "network.agents[1].id: found 5, expected an agent id from 1 to 4",
            "network.agents[2].id: found agent 1 a second time",
            "network.agents[2].connect[0]: found \"tcp/127.0.0.1\" without a port",
            "network.routers[0].listen: found none",
        ];
        assert_eq!(problems.len(), expect.len(), "{problems:#?}");
        for (p, e) in problems.iter().zip(expect) {
            assert!(p.starts_with(e), "{p} does not start with {e}");
        }
    }
}
