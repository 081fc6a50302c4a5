//! # Structure: virtual leader, alliances, roles
//!
//! docs/model.md §2 (the paper's §2). Three layers: the virtual leader (node 0, not
//! a vehicle), one active agent (AA) per alliance, which hears the leader and
//! its neighbours, and followers, which hear only their neighbours. Every
//! agent belongs to exactly one alliance; each AA tracks its alliance's anchor
//! `x_l + c_a`, with `c_a` fixed in the world frame (a **\[choice\]**; `c_a = 0`
//! for a single alliance, the paper's case).
//!
//! Agents are indexed `0..N` inside the core; files and output use ids
//! `1..=N`, with id 0 the virtual leader.
//!
//! An agent can **fail** (it drops out: it is no longer sensed and sends
//! nothing). When an AA fails, its alliance elects a new AA among its
//! surviving members with what members know locally ([`TakeoverRule`], a
//! **\[choice\]**): by default the member nearest the alliance's anchor
//! (docs/model.md §2), ties to the lowest id. An alliance with no survivor has no
//! AA; the others go on.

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
    /// An agent that has failed (dropped out).
    Failed,
}

impl Role {
    /// The name used in output files: `leader`, `aa`, `follower`.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Leader => "leader",
            Role::Aa => "aa",
            Role::Follower => "follower",
            Role::Failed => "failed",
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

/// How an alliance that lost its AA elects a new one (a **\[choice\]**).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TakeoverRule {
    /// The surviving member nearest the alliance's anchor `x_l + c_a`
    /// (docs/model.md §2, default); ties to the lowest id.
    #[default]
    NearestAnchor,
    /// The surviving member with the most communication neighbours in its
    /// alliance; ties to the one nearest the anchor, then the lowest id.
    HighestDegree,
}

/// One surviving member as a [`TakeoverRule`] weighs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// The member's index.
    pub index: usize,
    /// Its squared distance to the alliance's anchor `x_l + c_a` (m²).
    pub dist2: f64,
    /// Its number of communication neighbours in the alliance.
    pub degree: usize,
}

impl TakeoverRule {
    /// How the rule ranks two candidates: `Less` when it prefers `a`.
    /// A total order (distances by [`f64::total_cmp`], ties to the lowest
    /// index), so every agent that ranks the same candidates agrees.
    pub fn compare(self, a: &Candidate, b: &Candidate) -> std::cmp::Ordering {
        match self {
            TakeoverRule::NearestAnchor => a.dist2.total_cmp(&b.dist2).then(a.index.cmp(&b.index)),
            TakeoverRule::HighestDegree => {
                b.degree.cmp(&a.degree).then(a.dist2.total_cmp(&b.dist2)).then(a.index.cmp(&b.index))
            }
        }
    }

    /// The candidate the rule elects ([`TakeoverRule::compare`]'s least);
    /// `None` when there is none.
    pub fn choose(self, candidates: impl IntoIterator<Item = Candidate>) -> Option<Candidate> {
        candidates.into_iter().min_by(|a, b| self.compare(a, b))
    }
}

/// The hierarchy of `n` agents: alliances and, per agent, its alliance,
/// role, slot and whether it has failed.
#[derive(Debug, Clone)]
pub struct Structure<const D: usize> {
    n: usize,
    alliances: Vec<Alliance<D>>,
    alliance_of: Vec<usize>,
    is_aa: Vec<bool>,
    failed: Vec<bool>,
    /// Per agent, its slot in the formation frame (zero in a lattice alliance).
    slot: Vec<Vector<D>>,
    /// Per alliance, whether it flies a shape.
    shaped: Vec<bool>,
    /// Per alliance, whether it has an AA (false once every member failed).
    led: Vec<bool>,
    /// The failed agents, in the order they failed.
    failures: Vec<usize>,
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
        let count = alliances.len();
        Ok(Self {
            n,
            alliances,
            alliance_of,
            is_aa,
            failed: vec![false; n],
            slot: vec![Vector::<D>::zeros(); n],
            shaped: vec![false; count],
            led: vec![true; count],
            failures: Vec::new(),
        })
    }

    /// One alliance of all `n` agents led by AA `aa`, anchor offset zero.
    pub fn single(n: usize, aa: usize) -> Result<Self, ModelError> {
        Self::new(n, vec![Alliance { aa, members: (0..n).collect(), offset: Vector::<D>::zeros() }])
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
        if self.failed[i] {
            Role::Failed
        } else if self.is_aa[i] {
            Role::Aa
        } else {
            Role::Follower
        }
    }

    /// The anchor offset `c_a` of agent `i`'s alliance.
    #[inline(always)]
    pub fn offset_of(&self, i: usize) -> &Vector<D> {
        &self.alliances[self.alliance_of[i]].offset
    }

    /// Whether agent `i` has failed.
    #[inline(always)]
    pub fn is_failed(&self, i: usize) -> bool {
        self.failed[i]
    }

    /// Number of agents that have not failed.
    pub fn alive(&self) -> usize {
        self.n - self.failures.len()
    }

    /// The failed agents, in the order they failed.
    pub fn failed(&self) -> &[usize] {
        &self.failures
    }

    /// Whether alliance `a` has an AA (it has lost it once every member failed).
    pub fn is_led(&self, a: usize) -> bool {
        self.led[a]
    }

    /// Marks agent `i` failed. Returns its alliance if it was that
    /// alliance's AA (which then has none until [`Structure::set_aa`]).
    pub fn fail(&mut self, i: usize) -> Option<usize> {
        if self.failed[i] {
            return None;
        }
        self.failed[i] = true;
        self.failures.push(i);
        let a = self.alliance_of[i];
        if self.is_aa[i] {
            self.is_aa[i] = false;
            self.led[a] = false;
            Some(a)
        } else {
            None
        }
    }

    /// Makes the surviving member `i` the AA of its alliance (the old AA, if
    /// it survives, becomes a follower).
    pub fn set_aa(&mut self, i: usize) {
        let a = self.alliance_of[i];
        let old = self.alliances[a].aa;
        self.is_aa[old] = false;
        self.alliances[a].aa = i;
        self.is_aa[i] = true;
        self.led[a] = true;
    }

    /// The member alliance `a` elects as its AA by `rule`, from the members'
    /// positions `x` (flat), the anchor `x_l + c_a` and each member's number
    /// of communication neighbours in the alliance; `None` if none survives.
    pub fn elect(
        &self,
        a: usize,
        rule: TakeoverRule,
        x: &[f64],
        anchor: &Vector<D>,
        degree: impl Fn(usize) -> usize,
    ) -> Option<usize> {
        let dist2 = |i: usize| (crate::math::vector_at::<D>(x, i) - anchor).norm_squared();
        let alive = self.alliances[a].members.iter().copied().filter(|&i| !self.failed[i]);
        rule.choose(alive.map(|i| Candidate { index: i, dist2: dist2(i), degree: degree(i) })).map(|c| c.index)
    }

    /// Whether alliance `a` flies a shape.
    #[inline(always)]
    pub fn is_shaped(&self, a: usize) -> bool {
        self.shaped[a]
    }

    /// Whether any alliance flies a shape.
    pub fn any_shaped(&self) -> bool {
        self.shaped.iter().any(|&s| s)
    }

    /// The slot of agent `i` in the formation frame, if its alliance flies a shape.
    #[inline(always)]
    pub fn slot(&self, i: usize) -> Option<&Vector<D>> {
        self.shaped[self.alliance_of[i]].then(|| &self.slot[i])
    }

    /// Sets the slots of alliance `a` (in member order; `None`: the lattice).
    pub fn set_slots(&mut self, a: usize, slots: Option<&[Vector<D>]>) -> Result<(), ModelError> {
        match slots {
            None => self.shaped[a] = false,
            Some(p) => {
                let members = &self.alliances[a].members;
                if p.len() != members.len() {
                    return Err(ModelError::Structure(format!(
                        "alliances[{a}]: {} slots for {} members",
                        p.len(),
                        members.len()
                    )));
                }
                for (&m, q) in members.iter().zip(p) {
                    self.slot[m] = *q;
                }
                self.shaped[a] = true;
            }
        }
        Ok(())
    }

    /// Sets the anchor offset `c_a` of alliance `a`.
    pub fn set_offset(&mut self, a: usize, offset: Vector<D>) {
        self.alliances[a].offset = offset;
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

    #[test]
    fn failed_aa_is_replaced_by_rule() {
        let mut s = Structure::new(4, vec![al(0, &[0, 1, 2, 3])]).unwrap();
        // Agents on a line; the anchor at x = 2.4: agent 2 is nearest.
        let x = [0.0, 0.0, 1.0, 0.0, 2.0, 0.0, 3.0, 0.0];
        let anchor = Vector::<2>::new(2.4, 0.0);
        assert_eq!(s.fail(0), Some(0));
        assert!(!s.is_aa(0) && !s.is_led(0) && s.is_failed(0));
        assert_eq!(s.fail(0), None, "failing twice changes nothing");
        assert_eq!(s.elect(0, TakeoverRule::NearestAnchor, &x, &anchor, |_| 0), Some(2));
        // Highest degree: agent 1 has 3 neighbours, the others 1.
        assert_eq!(s.elect(0, TakeoverRule::HighestDegree, &x, &anchor, |i| if i == 1 { 3 } else { 1 }), Some(1));
        // A tie in degree falls back on the nearest.
        assert_eq!(s.elect(0, TakeoverRule::HighestDegree, &x, &anchor, |_| 2), Some(2));
        s.set_aa(2);
        assert!(s.is_aa(2) && s.is_led(0) && s.role(2) == Role::Aa);
        for i in 1..4 {
            s.fail(i);
        }
        assert_eq!(s.elect(0, TakeoverRule::NearestAnchor, &x, &anchor, |_| 0), None);
        assert_eq!(s.alive(), 0);
    }

    #[test]
    fn takeover_rules_rank_candidates_in_a_total_order() {
        let c = |index, dist2, degree| Candidate { index, dist2, degree };
        let (near, far, hub) = (c(4, 0.25, 1), c(1, 4.0, 1), c(7, 9.0, 3));
        let rule = TakeoverRule::NearestAnchor;
        assert_eq!(rule.choose([far, hub, near]), Some(near));
        assert_eq!(TakeoverRule::HighestDegree.choose([far, near, hub]), Some(hub));
        // Equal distances go to the lowest index, whatever the order given.
        assert_eq!(rule.choose([c(5, 1.0, 0), c(2, 1.0, 0)]).map(|c| c.index), Some(2));
        assert_eq!(rule.choose([c(2, 1.0, 0), c(5, 1.0, 0)]).map(|c| c.index), Some(2));
        assert_eq!(rule.compare(&near, &near), std::cmp::Ordering::Equal);
        assert_eq!(rule.choose([]), None);
    }
}
