//! # Key paths
//!
//! A key path names one value of a scenario: keys separated by dots, an
//! array index as a number (`alliances.0.offset`) or in brackets as the
//! diagnostics write it (`alliances[0].offset`). [`check_key_path`] checks
//! one against the schema ([`crate::schema`]); [`set_path`] sets a value at
//! one in a parsed TOML table (as `skein sweep --param` does), after which
//! the edited text is validated as a file is.

use crate::schema::{Field, Kind, SCENARIO, unknown_key};

/// One step of a key path: a key of a table or an index into an array.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PathSegment {
    /// A key of a table.
    Key(String),
    /// An element of an array (0-based).
    Index(usize),
}

/// Parses a key path: keys separated by dots, an array index as a number
/// (`alliances.0.offset`) or in brackets as the diagnostics write it
/// (`alliances[0].offset`).
pub fn parse_key_path(path: &str) -> Result<Vec<PathSegment>, String> {
    let dotted = path.replace('[', ".").replace(']', "");
    if path.trim().is_empty() {
        return Err("found an empty key path, expected a key such as gains.a".into());
    }
    dotted
        .split('.')
        .map(|part| match part {
            "" => Err(format!("found an empty key in {path:?}, expected keys separated by single dots")),
            p if p.bytes().all(|b| b.is_ascii_digit()) => {
                p.parse().map(PathSegment::Index).map_err(|_| format!("found the index {p} in {path:?}, too large"))
            }
            p => Ok(PathSegment::Key(p.to_string())),
        })
        .collect()
}

/// A key path as the diagnostics write it: `alliances[0].offset`.
pub fn display_key_path(path: &[PathSegment]) -> String {
    let mut s = String::new();
    for seg in path {
        match seg {
            PathSegment::Key(k) if s.is_empty() => s.push_str(k),
            PathSegment::Key(k) => {
                s.push('.');
                s.push_str(k);
            }
            PathSegment::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// Where a key path stands in the schema.
#[derive(Clone, Copy)]
enum Node {
    Table(&'static [Field]),
    Tables(&'static [Field]),
    Leaf(&'static Kind),
}

/// Checks a key path against the scenario schema of the validator: every
/// key must be one the file format knows at that place (a missing optional
/// key is fine), every index must be into an array. The value it will hold
/// is checked later, by [`crate::validate()`] on the edited scenario.
pub fn check_key_path(path: &[PathSegment]) -> Result<(), String> {
    const NUMBER: Kind = Kind::Num(crate::schema::Bound::Any);
    const INT: Kind = Kind::Int;
    const VECTOR: Kind = Kind::Vector;
    const IDS: Kind = Kind::Ids;
    const TEXT: Kind = Kind::Text;
    let node = |kind: &'static Kind| match kind {
        Kind::Table(f) => Node::Table(f),
        Kind::Tables(f) => Node::Tables(f),
        k => Node::Leaf(k),
    };
    let mut at = Node::Table(SCENARIO);
    for (k, seg) in path.iter().enumerate() {
        let here = display_key_path(&path[..k]);
        at = match (at, seg) {
            (Node::Table(fields), PathSegment::Key(name)) => match fields.iter().find(|f| f.name == name) {
                Some(f) => node(&f.kind),
                None => {
                    let (message, hint) = unknown_key(name, fields, &here);
                    return Err(match hint {
                        Some(h) => format!("{message}; did you mean {h}?"),
                        None => message,
                    });
                }
            },
            (Node::Tables(fields), PathSegment::Index(_)) => Node::Table(fields),
            (Node::Leaf(Kind::Vector | Kind::Triple), PathSegment::Index(_)) => Node::Leaf(&NUMBER),
            (Node::Leaf(Kind::Box), PathSegment::Index(_)) => Node::Leaf(&VECTOR),
            (Node::Leaf(Kind::Ids), PathSegment::Index(_)) => Node::Leaf(&INT),
            (Node::Leaf(Kind::Edges), PathSegment::Index(_)) => Node::Leaf(&IDS),
            (Node::Leaf(Kind::Texts), PathSegment::Index(_)) => Node::Leaf(&TEXT),
            (at, seg) => {
                let holds = match at {
                    Node::Table(_) => "a table".to_string(),
                    Node::Tables(_) => "an array of tables".to_string(),
                    Node::Leaf(kind) => kind.expected(None),
                };
                let found = match seg {
                    PathSegment::Key(name) => format!("the key `{name}`"),
                    PathSegment::Index(i) => format!("the index {i}"),
                };
                if k == 0 {
                    return Err(format!("found {found} at the top level, expected a key"));
                }
                let expected = match at {
                    Node::Table(_) => "a key of it",
                    Node::Tables(_) => "an index into it",
                    Node::Leaf(_) => "the path to end there",
                };
                return Err(format!("found {found} after `{here}`, which holds {holds}, expected {expected}"));
            }
        };
    }
    Ok(())
}

/// Sets `value` at `path` in `root`, creating the tables on the way that
/// the file leaves out. An index must be into an array the file has.
pub fn set_path(root: &mut toml::Table, path: &[PathSegment], value: toml::Value) -> Result<(), String> {
    if path.is_empty() {
        return Err("found an empty key path, expected a key".into());
    }
    let mut v = toml::Value::Table(std::mem::take(root));
    let result = set_in(&mut v, "", path, value);
    if let toml::Value::Table(t) = v {
        *root = t;
    }
    result
}

/// [`set_path`] below the value `v` found at `at`.
fn set_in(v: &mut toml::Value, at: &str, path: &[PathSegment], value: toml::Value) -> Result<(), String> {
    let (seg, rest) = path.split_first().expect("set_path checks for an empty path");
    let here = match seg {
        PathSegment::Key(k) if at.is_empty() => k.clone(),
        PathSegment::Key(k) => format!("{at}.{k}"),
        PathSegment::Index(i) => format!("{at}[{i}]"),
    };
    let slot = match (seg, v) {
        (PathSegment::Key(k), toml::Value::Table(t)) => {
            if rest.is_empty() {
                t.insert(k.clone(), value);
                return Ok(());
            }
            match (t.contains_key(k), &rest[0]) {
                (true, _) => t.get_mut(k).expect("checked"),
                (false, PathSegment::Key(_)) => t.entry(k.clone()).or_insert(toml::Value::Table(toml::Table::new())),
                (false, PathSegment::Index(i)) => {
                    return Err(format!("`{here}` is not in the scenario, so it has no element {i} to set"));
                }
            }
        }
        (PathSegment::Index(i), toml::Value::Array(a)) => {
            let len = a.len();
            let Some(item) = a.get_mut(*i) else {
                let elements = if len == 1 { "element" } else { "elements" };
                return Err(format!(
                    "found the index {i}, expected one below {len}: `{at}` has {len} {elements} in the scenario"
                ));
            };
            if rest.is_empty() {
                *item = value;
                return Ok(());
            }
            item
        }
        (seg, other) => {
            let found = match seg {
                PathSegment::Key(k) => format!("key `{k}`"),
                PathSegment::Index(i) => format!("element {i}"),
            };
            let place = if at.is_empty() { "the scenario".to_string() } else { format!("`{at}`") };
            return Err(format!("{place} is {} in the file, which has no {found}", article(other.type_str())));
        }
    };
    set_in(slot, &here, rest, value)
}

fn article(t: &str) -> String {
    if t.starts_with(['a', 'e', 'i', 'o', 'u']) { format!("an {t}") } else { format!("a {t}") }
}

#[cfg(test)]
mod tests {
    use super::*;
    use toml::Value::{Float, Integer};

    #[test]
    fn key_paths_follow_the_schema() {
        let check = |p: &str| check_key_path(&parse_key_path(p).unwrap());
        for good in [
            "gains.a",
            "potential.d_a",
            "seed",
            "topology.dwell",
            "alliances.0.offset",
            "alliances[0].offset.1",
            "analysis.settle_tolerance",
            "swarm.position_box.1.0",
            "topology.edges.2.1",
        ] {
            assert_eq!(check(good), Ok(()), "{good}");
        }
        assert_eq!(
            check("gains.aa").unwrap_err(),
            "found an unknown key `aa`, expected one of a, b, k_l, leader_potential in [gains]; did you mean `a`?"
        );
        assert!(check("sede").unwrap_err().contains("at the top level; did you mean `seed`?"));
        assert!(check("alliances[1].ofset").unwrap_err().contains("in [alliances[1]]; did you mean `offset`?"));
        assert_eq!(
            check("gains.a.b").unwrap_err(),
            "found the key `b` after `gains.a`, which holds a number > 0, expected the path to end there"
        );
        assert_eq!(
            check("gains.0").unwrap_err(),
            "found the index 0 after `gains`, which holds a table, expected a key of it"
        );
        assert_eq!(
            check("alliances.aa").unwrap_err(),
            "found the key `aa` after `alliances`, which holds an array of tables, expected an index into it"
        );
        assert_eq!(check("0").unwrap_err(), "found the index 0 at the top level, expected a key");
        assert!(parse_key_path("gains..a").unwrap_err().contains("empty key"));
        assert!(parse_key_path(" ").unwrap_err().contains("empty key path"));
        assert_eq!(display_key_path(&parse_key_path("alliances.0.offset").unwrap()), "alliances[0].offset");
    }

    fn path(p: &str) -> Vec<PathSegment> {
        parse_key_path(p).unwrap()
    }

    #[test]
    fn setting_a_path_creates_missing_tables_only() {
        let mut t: toml::Table = toml::from_str("[gains]\na = 1.0\n[[alliances]]\noffset = [0.0, 0.0]\n").unwrap();
        set_path(&mut t, &path("gains.a"), Float(2.0)).unwrap();
        set_path(&mut t, &path("analysis.settle_tolerance"), Float(0.1)).unwrap();
        set_path(&mut t, &path("alliances.0.offset.1"), Float(3.0)).unwrap();
        set_path(&mut t, &path("seed"), Integer(4)).unwrap();
        let want: toml::Table = toml::from_str(
            "seed = 4\n[gains]\na = 2.0\n[analysis]\nsettle_tolerance = 0.1\n[[alliances]]\noffset = [0.0, 3.0]\n",
        )
        .unwrap();
        assert_eq!(t, want);
        let e = set_path(&mut t, &path("alliances.2.aa"), Integer(1)).unwrap_err();
        assert_eq!(e, "found the index 2, expected one below 1: `alliances` has 1 element in the scenario");
        let e = set_path(&mut t, &path("obstacles.0.detect"), Float(1.0)).unwrap_err();
        assert!(e.contains("`obstacles` is not in the scenario"), "{e}");
        let e = set_path(&mut t, &path("gains.a.b"), Float(1.0)).unwrap_err();
        assert_eq!(e, "`gains.a` is a float in the file, which has no key `b`");
    }
}
