//! # Structure: virtual leader, alliances, roles
//!
//! MODEL.md §1 (the paper's §2). Three layers: the virtual leader (node 0, not
//! a vehicle), one active agent (AA) per alliance, which hears the leader and
//! its neighbours, and followers, which hear only their neighbours. Every
//! agent belongs to exactly one alliance; each AA tracks its alliance's anchor
//! `x_l + c_a`, with `c_a` fixed in the world frame (a **\[choice\]**; `c_a = 0`
//! for a single alliance, the paper's case).
//!
//! Agents are indexed `0..N` inside the core; files and output use ids
//! `1..=N`, with id 0 the virtual leader.

use crate::error::ModelError;
use crate::math::Vector;

/// The role of a node in the hierarchy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The virtual leader (node 0).
    Leader,
    /// An active agent: leads an alliance, hears the leader.
    Aa,
    /// A follower: hears only its neighbours.
    Follower,
}

impl Role {
    /// The name used in output files: `leader`, `aa`, `follower`.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Leader => "leader",
            Role::Aa => "aa",
            Role::Follower => "follower",
        }
    }
}

/// One alliance: its AA, its members (AA included) and its anchor offset `c_a`.
#[derive(Debug, Clone, PartialEq)]
pub struct Alliance<const D: usize> {
    /// Index of the active agent (a member).
    pub aa: usize,
    /// Member indices, the AA among them.
    pub members: Vec<usize>,
    /// Offset `c_a` of the anchor from the leader, world frame.
    pub offset: Vector<D>,
}

/// The hierarchy of `n` agents: alliances and, per agent, its alliance and role.
#[derive(Debug, Clone)]
pub struct Structure<const D: usize> {
    n: usize,
    alliances: Vec<Alliance<D>>,
    alliance_of: Vec<usize>,
    is_aa: Vec<bool>,
}

impl<const D: usize> Structure<D> {
    /// Checks that every agent is in exactly one alliance, that each AA is a
    /// member of its alliance, and that there is at least one alliance.
    pub fn new(n: usize, alliances: Vec<Alliance<D>>) -> Result<Self, ModelError> {
        if alliances.is_empty() {
            return Err(ModelError::Structure("no alliance: at least one alliance with an AA is needed".into()));
        }
        let mut alliance_of = vec![usize::MAX; n];
        let mut is_aa = vec![false; n];
        for (a, al) in alliances.iter().enumerate() {
            for &m in &al.members {
                if m >= n {
                    return Err(ModelError::UnknownAgent { context: format!("alliances[{a}].members"), id: m + 1, n });
                }
                if alliance_of[m] != usize::MAX {
                    return Err(ModelError::Structure(format!(
                        "agent {} is in two alliances ({} and {})",
                        m + 1,
                        alliance_of[m],
                        a
                    )));
                }
                alliance_of[m] = a;
            }
            if !al.members.contains(&al.aa) {
                return Err(ModelError::Structure(format!(
                    "alliances[{a}]: the AA {} is not one of its members",
                    al.aa + 1
                )));
            }
            is_aa[al.aa] = true;
        }
        if let Some(i) = alliance_of.iter().position(|&a| a == usize::MAX) {
            return Err(ModelError::Structure(format!("agent {} is in no alliance", i + 1)));
        }
        Ok(Self { n, alliances, alliance_of, is_aa })
    }

    /// Number of agents.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are no agents.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The alliances.
    pub fn alliances(&self) -> &[Alliance<D>] {
        &self.alliances
    }

    /// Index of the alliance of agent `i`.
    #[inline(always)]
    pub fn alliance_of(&self, i: usize) -> usize {
        self.alliance_of[i]
    }

    /// Whether agent `i` is an AA (`b_i > 0`).
    #[inline(always)]
    pub fn is_aa(&self, i: usize) -> bool {
        self.is_aa[i]
    }

    /// The role of agent `i`.
    pub fn role(&self, i: usize) -> Role {
        if self.is_aa[i] { Role::Aa } else { Role::Follower }
    }

    /// The anchor offset `c_a` of agent `i`'s alliance.
    #[inline(always)]
    pub fn offset_of(&self, i: usize) -> &Vector<D> {
        &self.alliances[self.alliance_of[i]].offset
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn al(aa: usize, members: &[usize]) -> Alliance<2> {
        Alliance { aa, members: members.to_vec(), offset: Vector::<2>::zeros() }
    }

    #[test]
    fn roles_and_alliances() {
        let s = Structure::new(5, vec![al(0, &[0, 1, 2]), al(4, &[3, 4])]).unwrap();
        assert_eq!(s.role(0), Role::Aa);
        assert_eq!(s.role(1), Role::Follower);
        assert_eq!(s.role(4), Role::Aa);
        assert_eq!(s.alliance_of(3), 1);
        assert_eq!(Role::Leader.as_str(), "leader");
    }

    #[test]
    fn inconsistent_structures_are_rejected() {
        assert!(Structure::<2>::new(3, vec![]).is_err());
        assert!(Structure::new(3, vec![al(0, &[0, 1])]).unwrap_err().to_string().contains("agent 3 is in no alliance"));
        assert!(
            Structure::new(3, vec![al(0, &[0, 1, 2]), al(2, &[2])]).unwrap_err().to_string().contains("two alliances")
        );
        assert!(
            Structure::new(3, vec![al(2, &[0, 1]), al(2, &[2])])
                .unwrap_err()
                .to_string()
                .contains("not one of its members")
        );
        assert!(matches!(Structure::new(3, vec![al(0, &[0, 1, 7])]), Err(ModelError::UnknownAgent { id: 8, .. })));
    }
}
