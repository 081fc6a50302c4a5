//! # The scenario schema: one declaration per key
//!
//! Every key of a scenario file is one row of a table here: its name, what
//! it holds ([`Kind`], with the one-key bound of a number), whether it is
//! required, its default and a one-line doc. From these rows come the
//! validator's schema pass and its messages ([`crate::validate()`]), the key
//! paths of `skein sweep` ([`crate::keypath::check_key_path`]) and the key
//! reference ([`reference()`], `skein keys`, `docs/keys.md`). The serde
//! structs of [`crate::scenario`] hold the same keys; the tests of this
//! module check, for every table, that the struct has exactly its keys,
//! that a required key is one serde requires, and that the default written
//! here is the value serde fills in.

/// One-key bounds on a number.
#[derive(Debug, Clone, Copy)]
pub enum Bound {
    /// Any finite number.
    Any,
    /// `> 0`.
    Positive,
    /// `≥ 0`.
    NonNegative,
    /// In the open interval (0, 1).
    Open01,
    /// In the closed interval [0, 1].
    Unit,
    /// `> 0`, and `inf` is allowed.
    PositiveOrInf,
}

impl Bound {
    /// Whether `x` (finite) is within the bound.
    pub fn holds(self, x: f64) -> bool {
        match self {
            Bound::Any => true,
            Bound::Positive => x > 0.0,
            Bound::NonNegative => x >= 0.0,
            Bound::Open01 => x > 0.0 && x < 1.0,
            Bound::Unit => (0.0..=1.0).contains(&x),
            Bound::PositiveOrInf => x > 0.0,
        }
    }

    /// Whether `inf` is a value of the key.
    pub fn allows_inf(self) -> bool {
        matches!(self, Bound::PositiveOrInf)
    }

    /// [`Bound::text`] after a space, or nothing.
    pub fn suffix(self) -> String {
        if let Bound::Any = self { String::new() } else { format!(" {}", self.text()) }
    }

    /// The bound in words: `> 0`, `in (0, 1)`.
    pub fn text(self) -> &'static str {
        match self {
            Bound::Any => "",
            Bound::Positive => "> 0",
            Bound::NonNegative => "≥ 0",
            Bound::Open01 => "in (0, 1)",
            Bound::Unit => "in [0, 1]",
            Bound::PositiveOrInf => "> 0 (or inf)",
        }
    }
}

/// What a key holds.
#[derive(Clone, Copy)]
pub enum Kind {
    /// A whole number ≥ 0.
    Int,
    /// `dim`: 2 or 3 (the value is checked by the validator, the type here).
    Dim,
    /// A number (integer or float), finite, within a bound.
    Num(Bound),
    /// One of the strings.
    Choice(&'static [&'static str]),
    /// Any string.
    Text,
    /// `true` or `false`.
    Bool,
    /// `dim` numbers.
    Vector,
    /// Three numbers ≥ 0 (per body or world axis, whatever `dim`).
    Triple,
    /// `[[min…], [max…]]`.
    Box,
    /// `[[…], [… ], …]`: points of `dim` numbers each.
    Points,
    /// Time windows `[[t0, t1], …]`.
    Windows,
    /// Agent ids.
    Ids,
    /// `[[i, j], …]`.
    Edges,
    /// An array of strings.
    Texts,
    /// A table.
    Table(&'static [Field]),
    /// An array of tables.
    Tables(&'static [Field]),
}

impl Kind {
    /// What the key expects, in words; vectors say `dim` numbers when
    /// `dim` is unknown.
    pub fn expected(&self, dim: Option<usize>) -> String {
        let d = dim.map_or_else(|| "dim".to_string(), |d| d.to_string());
        match self {
            Kind::Int => "a whole number ≥ 0".into(),
            Kind::Dim => "2 or 3".into(),
            Kind::Num(Bound::Any) => "a number".into(),
            Kind::Num(b) => format!("a number {}", b.text()),
            Kind::Choice(o) => format!("one of {}", quoted(o)),
            Kind::Text => "a string".into(),
            Kind::Bool => "true or false".into(),
            Kind::Vector => format!("an array of {d} numbers"),
            Kind::Triple => "an array of 3 numbers ≥ 0".into(),
            Kind::Box => format!("a box [[min…], [max…]] of two arrays of {d} numbers"),
            Kind::Points => format!("an array of points, each an array of {d} numbers"),
            Kind::Windows => "an array of windows [[t0, t1], …]".into(),
            Kind::Ids => "an array of agent ids".into(),
            Kind::Edges => "an array of edges [[i, j], …]".into(),
            Kind::Texts => "an array of strings".into(),
            Kind::Table(_) => "a table".into(),
            Kind::Tables(_) => "an array of tables".into(),
        }
    }
}

/// `"a", "b", "c"`.
pub fn quoted(options: &[&str]) -> String {
    options.iter().map(|o| format!("\"{o}\"")).collect::<Vec<_>>().join(", ")
}

/// One key: the declaration every other use of the key derives from.
#[derive(Clone, Copy)]
pub struct Field {
    /// The key's name in its table.
    pub name: &'static str,
    /// What it holds.
    pub kind: Kind,
    /// Whether the table must have it.
    pub required: bool,
    /// The value when left out, as TOML (`1e-6`, `"dopri5"`) or in words
    /// (`none`, `` `k` ``); empty for a required key.
    pub default: &'static str,
    /// One line: what the key means.
    pub doc: &'static str,
}

/// A required key.
pub const fn req(name: &'static str, kind: Kind, doc: &'static str) -> Field {
    Field { name, kind, required: true, default: "", doc }
}

/// An optional key and its default.
pub const fn opt(name: &'static str, kind: Kind, default: &'static str, doc: &'static str) -> Field {
    Field { name, kind, required: false, default, doc }
}

const POS: Kind = Kind::Num(Bound::Positive);
const NONNEG: Kind = Kind::Num(Bound::NonNegative);
pub(crate) const INF_OK: Kind = Kind::Num(Bound::PositiveOrInf);

pub use crate::scenario::COMM_LINK;

/// `[sim]`.
pub const SIM: &[Field] = &[
    req("t_end", POS, "End time (s)."),
    req("output_dt", POS, "Output grid spacing (s), at most t_end."),
    opt(
        "integrator",
        Kind::Choice(&["dopri5", "rk4", "semi-implicit-euler"]),
        "\"dopri5\"",
        "The integrator: adaptive Dormand–Prince 5(4), classical RK4 or semi-implicit Euler (fixed step dt).",
    ),
    opt("rtol", POS, "1e-6", "Relative tolerance of dopri5."),
    opt("atol", POS, "1e-9", "Absolute tolerance of dopri5."),
    opt("dt", POS, "0.01", "Step of the fixed-step integrators (s)."),
    opt(
        "neighbor_search",
        Kind::Choice(&["auto", "verlet", "grid", "all-pairs"]),
        "\"auto\"",
        "How sensed agents are found: auto is Verlet lists from 64 agents on, all pairs below.",
    ),
    opt(
        "verlet_skin",
        POS,
        "0.2",
        "Verlet skin as a fraction of potential.range; speed only, results do not depend on it.",
    ),
];

/// `[potential]`.
pub const POTENTIAL: &[Field] = &[
    opt("k", POS, "10.0", "Gain k of the pair potential."),
    opt("sigma", POS, "1.0", "σ of the σ-norm."),
    opt("h", Kind::Num(Bound::Open01), "0.2", "Bump parameter h (Olfati-Saber 2006)."),
    opt("d_safe", NONNEG, "0.0", "Safety distance, less than d_a."),
    opt("d_a", POS, "1.0", "Desired spacing, less than range."),
    opt("range", POS, "10.0", "Interaction range."),
    opt(
        "between_alliances",
        Kind::Choice(&["repulsive", "full"]),
        "\"repulsive\"",
        "What acts between alliances: the repulsive part of φ_a only, or all of it.",
    ),
    opt("collision_cap", Kind::Num(Bound::Open01), "0.01", "Collision-cap fraction ε."),
    opt("k_obstacle", POS, "`k`", "Obstacle gain k_o."),
    opt(
        "obstacle_model",
        Kind::Choice(&["rings", "literal"]),
        "\"rings\"",
        "Barrier on the obstacle's rings, or the paper's φ_a on the distance to the surface.",
    ),
];

/// `[gains]`.
pub const GAINS: &[Field] = &[
    opt("a", POS, "10.0", "Velocity-consensus weight a*."),
    opt("b", POS, "10.0", "AA leader-velocity gain b*."),
    opt("k_l", POS, "10.0", "Leader potential gain k_l."),
    opt(
        "leader_potential",
        Kind::Choice(&["sigma", "quadratic"]),
        "\"sigma\"",
        "The paper's σ-norm leader potential, or a Euclidean quadratic one.",
    ),
];

/// `[leader]` (and `leader` of `[[events]]`).
pub const LEADER: &[Field] = &[
    opt(
        "mission",
        Kind::Choice(&["constant", "waypoints", "circle", "lemniscate"]),
        "\"constant\"",
        "The virtual leader's mission.",
    ),
    opt("position", Kind::Vector, "none", "Initial position (constant mission); or position_box."),
    opt(
        "position_box",
        Kind::Box,
        "none",
        "A box [[min…], [max…]] to draw the initial position from (constant mission).",
    ),
    opt("velocity", Kind::Vector, "none", "Initial velocity (constant mission; required there)."),
    opt("acceleration", Kind::Vector, "0", "Constant acceleration u_l (constant mission)."),
    opt("waypoints", Kind::Points, "none", "Waypoints, the first one the start (waypoints mission)."),
    opt("speed", POS, "none", "Cruise speed (waypoints, circle)."),
    opt(
        "max_acceleration",
        POS,
        "none",
        "Largest acceleration; turns have radius speed²/max_acceleration (waypoints).",
    ),
    opt("center", Kind::Vector, "none", "Centre (circle, lemniscate)."),
    opt("radius", POS, "none", "Radius (circle)."),
    opt(
        "direction",
        Kind::Choice(&["counterclockwise", "clockwise"]),
        "\"counterclockwise\"",
        "Direction seen from above (circle).",
    ),
    opt(
        "start_angle",
        Kind::Num(Bound::Any),
        "0",
        "Angle of the start on the circle, degrees counterclockwise from +x (circle).",
    ),
    opt("size", POS, "none", "Half-width of the figure eight along x (lemniscate)."),
    opt("period", POS, "none", "Period of one figure eight, s (lemniscate)."),
];

/// `[topology]`.
pub const TOPOLOGY: &[Field] = &[
    req(
        "mode",
        Kind::Choice(&["fixed", "proximity"]),
        "Explicit edges, or proximity neighbours re-sampled at dwell instants.",
    ),
    opt("edges", Kind::Edges, "none", "Fixed mode: undirected edges by agent id (required there)."),
    opt("r_s", POS, "none", "Proximity: sensing range r_s (required there)."),
    opt("r_nb", POS, "none", "Proximity: neighbour radius r_nb, 0 < r_a < r_nb < r_s (required there)."),
    opt("r_a", POS, "none", "Proximity: critical radius r_a (required there)."),
    opt("dwell", POS, "none", "Proximity: dwell time τ_d (required there)."),
    opt("within_alliance", Kind::Bool, "false", "Proximity: neighbours only inside the alliance."),
    opt(
        "crossings",
        Kind::Choice(&["locate", "step-end"]),
        "\"locate\"",
        "Proximity: r_s crossings located by root finding, or switched at the end of the step.",
    ),
];

const SHAPES: &[&str] = &["lattice", "line", "column", "wedge", "diamond", "circle", "custom"];

/// `[[alliances]]`.
pub const ALLIANCE: &[Field] = &[
    req("aa", Kind::Int, "Id of the alliance's active agent (a member)."),
    req("members", Kind::Ids, "Member ids."),
    opt("offset", Kind::Vector, "0", "Anchor offset c_a from the leader."),
    opt("shape", Kind::Choice(SHAPES), "\"lattice\"", "The formation shape."),
    opt("spacing", POS, "`potential.d_a`", "Distance between neighbouring slots."),
    opt("wedge_angle", POS, "45", "Half-angle of a wedge, degrees in (0, 90)."),
    opt("slots", Kind::Points, "none", "Slots of a custom shape, one per member in member order, formation frame."),
];

/// `[[agents]]`.
pub const AGENT: &[Field] = &[
    req("id", Kind::Int, "Id, 1..=N in order."),
    req("position", Kind::Vector, "Initial position."),
    opt("velocity", Kind::Vector, "0", "Initial velocity."),
    opt("max_speed", POS, "`limits.max_speed`", "This agent's largest speed."),
    opt("max_acceleration", POS, "`limits.max_acceleration`", "This agent's largest acceleration."),
    opt("vehicle", Kind::Choice(&["point", "quadrotor"]), "`vehicle.model`", "This agent's dynamics."),
];

/// `[formation]`.
pub const FORMATION: &[Field] = &[
    opt("k_shape", POS, "10.0", "Gain k_f of the shape springs."),
    opt(
        "frame",
        Kind::Choice(&["world", "heading"]),
        "\"world\"",
        "Slots fixed at the leader's initial heading, or turning with it.",
    ),
    opt(
        "takeover",
        Kind::Choice(&["nearest-anchor", "highest-degree"]),
        "\"nearest-anchor\"",
        "Which survivor takes over from a failed AA.",
    ),
    opt("takeover_delay", NONNEG, "0.0", "Seconds from an AA's failure to the election."),
];

/// `[limits]`.
pub const LIMITS: &[Field] = &[
    opt("max_speed", POS, "none", "Largest speed v_max of every agent."),
    opt("max_acceleration", POS, "none", "Largest acceleration u_max of every agent."),
    opt("speed_band", POS, "0.05", "Fraction β of v_max, in (0, 1], over which the outward control fades."),
];

/// `[[events]]`.
pub const EVENT: &[Field] = &[
    req("t", NONNEG, "Time (s), 0 ≤ t < sim.t_end."),
    opt("fail", Kind::Ids, "none", "Agent ids that fail."),
    opt("d_a", POS, "none", "New lattice spacing d_a for every alliance."),
    opt("alliance", Kind::Int, "every alliance", "The alliance (1-based, file order) a shape or offset change is for."),
    opt("shape", Kind::Choice(SHAPES), "none", "New shape."),
    opt("spacing", POS, "`potential.d_a`", "Distance between neighbouring slots of the new shape."),
    opt("wedge_angle", POS, "45", "Half-angle of a new wedge, degrees."),
    opt("slots", Kind::Points, "none", "Slots of a new custom shape."),
    opt("offset", Kind::Vector, "none", "New anchor offset c_a of `alliance`."),
    opt(
        "leader",
        Kind::Table(LEADER),
        "none",
        "New leader mission from t on, from where the leader is (no position, position_box, start_angle).",
    ),
];

/// `[swarm]`.
pub const SWARM: &[Field] = &[
    req("count", Kind::Int, "Number of random agents."),
    req("position_box", Kind::Box, "Box of initial positions."),
    opt("velocity_box", Kind::Box, "all zero", "Box of initial velocities."),
    opt("min_spacing", POS, "none", "Smallest initial distance between agents (dart throwing)."),
    opt(
        "alliance_size",
        Kind::Int,
        "none",
        "Form alliances of about this many agents from tiles of the position box; agents are numbered tile by tile.",
    ),
];

/// `[output]`.
pub const OUTPUT: &[Field] = &[
    opt("trajectory", Kind::Bool, "true", "Write the trajectory table; metrics and summary are always written."),
    opt("trajectory_agents", Kind::Int, "all", "Only the leader and agents 1..=trajectory_agents in the trajectory."),
    opt(
        "format",
        Kind::Choice(&["csv", "parquet", "both"]),
        "\"csv\"",
        "File format of the trajectory and metrics tables.",
    ),
    opt(
        "row_group_rows",
        Kind::Int,
        "65536",
        "Rows per Parquet row group (≥ 1): the most rows a Parquet table holds in memory.",
    ),
];

/// `[analysis]`.
pub const ANALYSIS: &[Field] = &[
    opt("settle_tolerance", POS, "0.01", "Settling tolerance of max_i |v_i − v_l| in summary.json."),
    opt("aa_settle_tolerance", POS, "0.01", "Settling tolerance of the AA position error in summary.json."),
];

/// `[[obstacles]]`.
pub const OBSTACLE: &[Field] = &[
    opt(
        "kind",
        Kind::Choice(&["point", "circle", "sphere", "wall"]),
        "inferred",
        "A point, a circle (2-D), a sphere (3-D) or a wall; inferred from the keys when left out.",
    ),
    opt("center", Kind::Vector, "none", "Centre (point, circle, sphere)."),
    opt("radius", NONNEG, "0", "Body radius (circle, sphere)."),
    req("detect", POS, "Detection radius (outer ring), from the centre or the wall."),
    req("critical", NONNEG, "Critical radius (inner ring), radius ≤ critical < detect."),
    opt("from", Kind::Vector, "none", "One end of a 2-D wall."),
    opt("to", Kind::Vector, "none", "The other end of a 2-D wall."),
    opt("point", Kind::Vector, "none", "A point of a 3-D wall (a plane)."),
    opt("normal", Kind::Vector, "none", "The normal of a 3-D wall (any non-zero length)."),
];

/// `[comm]`'s own keys; beside them, every [`COMM_LINK`] key as the tiers' default.
const COMM_OWN: &[Field] = &[
    opt(
        "hold",
        Kind::Choice(&["zoh", "extrapolate"]),
        "\"zoh\"",
        "Between messages: the last state held, or its position extrapolated with its velocity.",
    ),
    opt(
        "sensing",
        Kind::Choice(&["exact", "sampled"]),
        "\"exact\"",
        "What the pair potential reads: true positions, or positions sampled at sensing_rate.",
    ),
    opt("sensing_rate", POS, "the intra tier's rate", "Sensing rate in Hz with sensing = \"sampled\"."),
    opt("phase", Kind::Choice(&["random", "aligned"]), "\"random\"", "Beacon phases from the seed, or all zero."),
    opt("leader", Kind::Table(COMM_LINK), "`[comm]`", "The virtual leader → AA tier."),
    opt("intra", Kind::Table(COMM_LINK), "`[comm]`", "The tier inside an alliance."),
    opt("inter", Kind::Table(COMM_LINK), "`[comm]`", "The tier between alliances."),
];

/// `a` then `b` as one table, at compile time (`N` = both lengths).
const fn concat<const N: usize>(a: &[Field], b: &[Field]) -> [Field; N] {
    assert!(a.len() + b.len() == N);
    let mut out = [opt("", Kind::Int, "", ""); N];
    let mut k = 0;
    while k < N {
        out[k] = if k < a.len() { a[k] } else { b[k - a.len()] };
        k += 1;
    }
    out
}

/// `[comm]`: the link keys (defaults of every tier), then its own.
pub const COMM: &[Field] = &concat::<{ COMM_LINK.len() + COMM_OWN.len() }>(COMM_LINK, COMM_OWN);

/// The whole file.
pub const SCENARIO: &[Field] = &[
    req("name", Kind::Text, "Name; the default output folder is out/<name>/."),
    req("dim", Kind::Dim, "Dimension: 2 or 3."),
    opt("seed", Kind::Int, "0", "Seed of the random initial conditions and radio draws."),
    req("sim", Kind::Table(SIM), "Time span, output grid and integrator."),
    opt("potential", Kind::Table(POTENTIAL), "the defaults below", "The pair potential (Euclidean lengths)."),
    opt("gains", Kind::Table(GAINS), "the defaults below", "Consensus and leader gains."),
    req("leader", Kind::Table(LEADER), "The virtual leader."),
    req("topology", Kind::Table(TOPOLOGY), "The communication graph."),
    opt("alliances", Kind::Tables(ALLIANCE), "none", "Alliances, each with one AA (or swarm.alliance_size)."),
    opt("agents", Kind::Tables(AGENT), "none", "Explicit agents (or [swarm])."),
    opt("swarm", Kind::Table(SWARM), "none", "Random agents (or [[agents]])."),
    opt("obstacles", Kind::Tables(OBSTACLE), "none", "Obstacles."),
    opt("output", Kind::Table(OUTPUT), "the defaults below", "What skein run writes."),
    opt("analysis", Kind::Table(ANALYSIS), "the defaults below", "Tolerances of the run metrics."),
    opt("formation", Kind::Table(FORMATION), "the defaults below", "Shape gain, slots' frame, take-over rule."),
    opt("limits", Kind::Table(LIMITS), "none", "Vehicle limits of every agent."),
    opt("events", Kind::Tables(EVENT), "none", "Timed events: failures, formation and leader changes."),
    opt(
        "comm",
        Kind::Table(COMM),
        "none (true states)",
        "Radio links; without it every agent knows its neighbours' true states.",
    ),
    opt("tune", Kind::Table(crate::tune::TUNE), "the defaults below", "The objective of skein tune."),
    opt(
        "vehicle",
        Kind::Table(crate::vehicle::VEHICLE),
        "point masses",
        "What flies the formation: point masses or quadrotors (docs/vehicles.md).",
    ),
    opt(
        "network",
        Kind::Table(crate::network::NETWORK),
        "command-line endpoints",
        "Where each node of skein-node listens and connects (docs/network.md); skein run ignores it.",
    ),
];

/// The closest of `options` to `word` by edit distance (Damerau–Levenshtein),
/// if it is close enough to be a typo: at most 1 edit for words of up to 4
/// characters, else at most a third of the word.
pub fn suggest<'o>(word: &str, options: &[&'o str]) -> Option<&'o str> {
    let limit = (word.chars().count() / 3).max(1);
    options
        .iter()
        .map(|o| (strsim::damerau_levenshtein(word, o), *o))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, o)| o)
}

/// For an unknown key `name` in the table at `path` with `fields`: the
/// message (`found an unknown key …, expected one of … in [path]`) and the
/// suggestion (`` `name` ``) where one is close.
pub fn unknown_key(name: &str, fields: &[Field], path: &str) -> (String, Option<String>) {
    let names: Vec<&str> = fields.iter().map(|f| f.name).collect();
    let hint = suggest(name, &names).map(|s| format!("`{s}`"));
    let within = if path.is_empty() { "at the top level".to_string() } else { format!("in [{path}]") };
    (format!("found an unknown key `{name}`, expected one of {} {within}", names.join(", ")), hint)
}

/// Every key of the schema with its path (`sim.t_end`, `alliances[].shape`,
/// `comm.leader.rate`), tables before their keys, in declaration order.
pub fn keys() -> Vec<(String, &'static Field)> {
    fn walk(fields: &'static [Field], path: &str, out: &mut Vec<(String, &'static Field)>) {
        for f in fields {
            let here = if path.is_empty() { f.name.to_string() } else { format!("{path}.{}", f.name) };
            out.push((here.clone(), f));
            match f.kind {
                Kind::Table(t) => walk(t, &here, out),
                Kind::Tables(t) => walk(t, &format!("{here}[]"), out),
                _ => {}
            }
        }
    }
    let mut out = Vec::new();
    walk(SCENARIO, "", &mut out);
    out
}

/// The key reference in Markdown: one section per table, one row per key
/// with what it holds, its default and its meaning. `skein keys` prints
/// it; `docs/keys.md` is it.
pub fn reference() -> String {
    fn table(out: &mut String, title: &str, fields: &'static [Field], path: &str) {
        out.push_str(&format!("\n## {title}\n\n| key | value | default | meaning |\n|---|---|---|---|\n"));
        for f in fields {
            let default = if f.required { "required".to_string() } else { f.default.replace('|', "\\|") };
            let value = f.kind.expected(None).replace('|', "\\|");
            out.push_str(&format!("| `{}` | {value} | {default} | {} |\n", f.name, f.doc.replace('|', "\\|")));
        }
        for f in fields {
            let here = if path.is_empty() { f.name.to_string() } else { format!("{path}.{}", f.name) };
            match f.kind {
                Kind::Table(t) => table(out, &format!("`[{here}]`"), t, &here),
                Kind::Tables(t) => table(out, &format!("`[[{here}]]`"), t, &here),
                _ => {}
            }
        }
    }
    let mut out = String::from(
        "# Scenario keys\n\n\
         Every key of a scenario file (TOML, format v1): what it holds, its default and what it means.\n\
         Generated from the schema of `skein-scenario` (`crates/skein-scenario/src/schema.rs`) by\n\
         `skein keys > docs/keys.md`; do not edit by hand. Vectors hold `dim` numbers; array indices in\n\
         key paths (`alliances[0].offset`, or `alliances.0.offset` for `skein sweep --param`) are 0-based.\n",
    );
    table(&mut out, "The file", SCENARIO, "");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::*;
    use serde::de::DeserializeOwned;

    /// The keys serde's derive gives a struct (its `deny_unknown_fields`
    /// accepts exactly these), read by a deserializer that asks for nothing else.
    fn fields_of<T: DeserializeOwned>() -> Vec<&'static str> {
        #[derive(Debug)]
        struct Found(&'static [&'static str]);
        impl std::fmt::Display for Found {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "{:?}", self.0)
            }
        }
        impl std::error::Error for Found {}
        impl serde::de::Error for Found {
            fn custom<M: std::fmt::Display>(_: M) -> Self {
                Found(&[])
            }
        }
        struct Probe;
        impl<'de> serde::Deserializer<'de> for Probe {
            type Error = Found;
            fn deserialize_any<V: serde::de::Visitor<'de>>(self, _: V) -> Result<V::Value, Found> {
                Err(Found(&[]))
            }
            fn deserialize_struct<V: serde::de::Visitor<'de>>(
                self,
                _: &'static str,
                fields: &'static [&'static str],
                _: V,
            ) -> Result<V::Value, Found> {
                Err(Found(fields))
            }
            serde::forward_to_deserialize_any! {
                bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
                option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier ignored_any
            }
        }
        match T::deserialize(Probe) {
            Err(Found(f)) => f.to_vec(),
            Ok(_) => panic!("a struct"),
        }
    }

    /// A value of `kind` in 2-D; a table holds its required keys only.
    fn sample(kind: &Kind) -> toml::Value {
        use toml::Value as V;
        let v2 = || V::Array(vec![V::Float(0.0), V::Float(1.0)]);
        match kind {
            Kind::Int => V::Integer(1),
            Kind::Dim => V::Integer(2),
            Kind::Num(_) => V::Float(1.0),
            Kind::Choice(o) => V::String(o[0].into()),
            Kind::Text => V::String("x".into()),
            Kind::Bool => V::Boolean(true),
            Kind::Vector => v2(),
            Kind::Triple => V::Array(vec![V::Float(1.0), V::Float(1.0), V::Float(1.0)]),
            Kind::Box | Kind::Points => V::Array(vec![v2(), v2()]),
            Kind::Windows => V::Array(vec![V::Array(vec![V::Float(1.0), V::Float(2.0)])]),
            Kind::Ids => V::Array(vec![V::Integer(1)]),
            Kind::Edges => V::Array(vec![V::Array(vec![V::Integer(1), V::Integer(2)])]),
            Kind::Texts => V::Array(vec![V::String("tcp/127.0.0.1:7447".into())]),
            Kind::Table(f) => V::Table(required(f)),
            Kind::Tables(f) => V::Array(vec![V::Table(required(f))]),
        }
    }

    fn required(fields: &[Field]) -> toml::Table {
        fields.iter().filter(|f| f.required).map(|f| (f.name.to_string(), sample(&f.kind))).collect()
    }

    /// The table `fields` and the serde struct `T` hold the same keys, the
    /// same ones are required, and every default that serde fills in is the
    /// one declared.
    fn agree<T: DeserializeOwned + serde::Serialize>(title: &str, fields: &[Field]) {
        let names: Vec<&str> = fields.iter().map(|f| f.name).collect();
        let mut serde_names = fields_of::<T>();
        let mut sorted = names.clone();
        sorted.sort();
        serde_names.sort();
        assert_eq!(sorted, serde_names, "{title}: schema keys against serde's");
        let minimal = required(fields);
        let value: T = toml::Value::Table(minimal.clone())
            .try_into()
            .unwrap_or_else(|e| panic!("{title}: the required keys alone must parse: {e}"));
        for f in fields.iter().filter(|f| f.required) {
            let mut less = minimal.clone();
            less.remove(f.name);
            let e = toml::Value::Table(less).try_into::<T>().err();
            assert!(e.is_some_and(|e| e.to_string().contains("missing field")), "{title}.{} is required", f.name);
        }
        let back = toml::Table::try_from(&value).unwrap();
        for f in fields.iter().filter(|f| !f.required) {
            let Some(filled) = back.get(f.name) else { continue };
            if filled.is_table() || minimal.contains_key(f.name) {
                continue;
            }
            let declared: Option<toml::Value> =
                toml::from_str::<toml::Table>(&format!("v = {}", f.default)).ok().and_then(|mut t| t.remove("v"));
            assert_eq!(declared.as_ref(), Some(filled), "{title}.{}: declared default {:?}", f.name, f.default);
        }
    }

    #[test]
    fn every_table_matches_its_serde_struct() {
        agree::<Scenario>("the file", SCENARIO);
        agree::<Sim>("sim", SIM);
        agree::<PotentialSection>("potential", POTENTIAL);
        agree::<Gains>("gains", GAINS);
        agree::<LeaderSection>("leader", LEADER);
        agree::<TopologySection>("topology", TOPOLOGY);
        agree::<AllianceSection>("alliances", ALLIANCE);
        agree::<AgentSection>("agents", AGENT);
        agree::<SwarmSection>("swarm", SWARM);
        agree::<ObstacleSection>("obstacles", OBSTACLE);
        agree::<OutputSection>("output", OUTPUT);
        agree::<AnalysisSection>("analysis", ANALYSIS);
        agree::<FormationSection>("formation", FORMATION);
        agree::<LimitsSection>("limits", LIMITS);
        agree::<EventSection>("events", EVENT);
        agree::<CommSection>("comm", COMM);
        agree::<LinkSection>("comm.leader", COMM_LINK);
        agree::<crate::tune::TuneSection>("tune", crate::tune::TUNE);
        agree::<crate::vehicle::VehicleSection>("vehicle", crate::vehicle::VEHICLE);
        agree::<crate::network::NetworkSection>("network", crate::network::NETWORK);
        agree::<crate::network::NodeLinks>("network.leader", crate::network::NODE);
        agree::<crate::network::NodeLinks>("network.recorder", crate::network::NODE);
        agree::<crate::network::AgentLinks>("network.agents", crate::network::AGENT);
        agree::<crate::network::RouterLinks>("network.routers", crate::network::ROUTER);
    }

    /// Sets a sample value at `path` (`alliances[].shape`) below `table`
    /// of `fields`, making the tables and arrays on the way.
    fn insert(table: &mut toml::Table, fields: &[Field], path: &[&str]) {
        let name = path[0].trim_end_matches("[]");
        let f = fields.iter().find(|f| f.name == name).unwrap();
        if path.len() == 1 {
            table.insert(name.into(), sample(&f.kind));
            return;
        }
        let child = table.entry(name.to_string()).or_insert_with(|| sample(&f.kind));
        let sub = match f.kind {
            Kind::Table(sub) | Kind::Tables(sub) => sub,
            _ => panic!("{name} holds a table"),
        };
        let t = match child {
            toml::Value::Table(t) => t,
            toml::Value::Array(a) => a[0].as_table_mut().unwrap(),
            _ => unreachable!(),
        };
        insert(t, sub, &path[1..]);
    }

    #[test]
    fn every_key_of_the_reference_is_parsed_and_every_parsed_key_is_in_it() {
        // Reference → parser: each key, set on top of the required ones, is no unknown field.
        for (path, _) in keys() {
            let mut root = required(SCENARIO);
            insert(&mut root, SCENARIO, &path.split('.').collect::<Vec<_>>());
            if let Err(e) = toml::Value::Table(root).try_into::<Scenario>() {
                assert!(!e.to_string().contains("unknown field"), "{path}: {e}");
            }
        }
        // Parser → reference: the serde structs hold no key the tables lack
        // (every_table_matches_its_serde_struct), and every table of the
        // reference is one of those compared there.
        let compared = [
            "sim",
            "potential",
            "gains",
            "leader",
            "topology",
            "alliances[]",
            "agents[]",
            "swarm",
            "obstacles[]",
            "output",
            "analysis",
            "formation",
            "limits",
            "events[]",
            "events[].leader",
            "comm",
            "comm.leader",
            "comm.intra",
            "comm.inter",
            "tune",
            "vehicle",
            "network",
            "network.leader",
            "network.recorder",
            "network.agents[]",
            "network.routers[]",
        ];
        let tables: Vec<String> = keys()
            .into_iter()
            .filter_map(|(p, f)| match f.kind {
                Kind::Table(_) => Some(p),
                Kind::Tables(_) => Some(format!("{p}[]")),
                _ => None,
            })
            .collect();
        assert_eq!(tables, compared);
    }

    #[test]
    fn docs_keys_md_is_the_reference() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/keys.md");
        let on_disk = std::fs::read_to_string(path).unwrap_or_default();
        assert!(
            on_disk == reference(),
            "docs/keys.md is out of step with the schema: run `cargo run -p skein-cli -- keys > docs/keys.md`"
        );
    }

    #[test]
    fn suggestions_are_typos_only() {
        assert_eq!(suggest("d_saf", &["d_safe", "d_a", "range"]), Some("d_safe"));
        assert_eq!(suggest("rangee", &["d_safe", "d_a", "range"]), Some("range"));
        assert_eq!(suggest("substeps", &["t_end", "dt", "rtol"]), None);
        assert_eq!(suggest("dopri", &["dopri5", "rk4"]), Some("dopri5"));
    }
}
