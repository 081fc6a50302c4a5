//! # Built-in presets
//!
//! Scenario files kept in `crates/skein-scenario/presets/` and embedded in
//! the library. `skein presets` lists them; `skein preset NAME` prints one.

/// A built-in scenario: name, one-line description, TOML text.
#[derive(Debug)]
pub struct Preset {
    /// Name, as given to `--preset`.
    pub name: &'static str,
    /// One line for `skein presets`.
    pub description: &'static str,
    /// The scenario file.
    pub toml: &'static str,
}

/// Every preset, the default (`paper-fig4`) first.
pub const PRESETS: &[Preset] = &[
    Preset {
        name: "paper-fig4",
        description: "the paper's Fig. 4-6: leader + 4 followers, fixed topology, 50 s (default)",
        toml: include_str!("../presets/paper-fig4.toml"),
    },
    Preset {
        name: "paper-fig4-radio",
        description: "paper-fig4 over a radio: 10 Hz beacons, 50 ms latency, 10 ms jitter, 5 % loss, 50 s",
        toml: include_str!("../presets/paper-fig4-radio.toml"),
    },
    Preset {
        name: "proximity-2x6",
        description: "two alliances of six, proximity topology with dwell-time switching, 30 s",
        toml: include_str!("../presets/proximity-2x6.toml"),
    },
    Preset {
        name: "hierarchy-12",
        description: "the paper's Fig. 2 structure: 12 agents in 3 alliances of 4, AAs 1, 5, 9, 40 s",
        toml: include_str!("../presets/hierarchy-12.toml"),
    },
    Preset {
        name: "failover",
        description: "hierarchy-12 where AA 1 fails at 15 s and a follower takes over, 40 s",
        toml: include_str!("../presets/failover.toml"),
    },
    Preset {
        name: "paper-fig7",
        description: "the paper's Fig. 7: 4 UAVs past 3 point obstacles behind the leader, range 20, 50 s",
        toml: include_str!("../presets/paper-fig7.toml"),
    },
    Preset {
        name: "hierarchy-3d",
        description: "3-D: three alliances of four stacked in altitude, a waypoint mission, a sphere in the path, 60 s",
        toml: include_str!("../presets/hierarchy-3d.toml"),
    },
    Preset {
        name: "corridor",
        description: "a diamond of four narrows to a column between two walls and widens again, 70 s",
        toml: include_str!("../presets/corridor.toml"),
    },
    Preset {
        name: "swarm-10k",
        description: "10,000 agents in 100 alliances, proximity topology, semi-implicit Euler, 10 s",
        toml: include_str!("../presets/swarm-10k.toml"),
    },
    Preset {
        name: "swarm-100k",
        description: "100,000 agents in 1,000 alliances, proximity topology, semi-implicit Euler, 10 s",
        toml: include_str!("../presets/swarm-100k.toml"),
    },
    Preset {
        name: "swarm-1m",
        description: "1,000,000 agents (demonstration), 1 s, summary and metrics only",
        toml: include_str!("../presets/swarm-1m.toml"),
    },
];

/// The preset called `name`.
pub fn find(name: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.name == name)
}

/// A preset name that no preset has, and the name it is likely a typo of.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "no preset named {name:?}{}; `skein presets` lists them",
    suggestion.map(|s| format!(" (did you mean `{s}`?)")).unwrap_or_default()
)]
pub struct UnknownPreset {
    /// The name asked for.
    pub name: String,
    /// The closest preset name, if it is close enough to be a typo.
    pub suggestion: Option<&'static str>,
}

/// The preset called `name`, or why there is none (with a "did you mean").
pub fn lookup(name: &str) -> Result<&'static Preset, UnknownPreset> {
    find(name).ok_or_else(|| {
        let names: Vec<&'static str> = PRESETS.iter().map(|p| p.name).collect();
        UnknownPreset { name: name.to_string(), suggestion: crate::schema::suggest(name, &names) }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mistyped_preset_name_gets_a_suggestion() {
        let e = lookup("paper-fig44").unwrap_err();
        assert_eq!(e.suggestion, Some("paper-fig4"));
        assert_eq!(
            e.to_string(),
            "no preset named \"paper-fig44\" (did you mean `paper-fig4`?); `skein presets` lists them"
        );
        assert_eq!(lookup("swarm-1k").unwrap_err().suggestion, Some("swarm-10k"));
        assert_eq!(lookup("hover").unwrap_err().suggestion, None);
        assert_eq!(lookup("failover").map(|p| p.name), Ok("failover"));
    }
}
