//! # Election: a new AA for an alliance, over the network
//!
//! docs/model.md §2: when an AA fails, the surviving members of its
//! alliance elect a new AA by the scenario's takeover rule (`[formation]
//! takeover`: the member nearest the anchor `x_l + c_a`, or the one with
//! the most neighbours in the alliance; ties to the lowest id). The
//! simulator elects at one instant from the true states; here each member
//! decides from the states it holds, and the members agree through
//! **claims** on `skein/<swarm>/alliance/<a>/aa` ([`AaMsg`]).
//!
//! A claim names its claimant and the claimant's standing by the rule when
//! it claimed (`dist2`, `degree`), frozen for the claim's life. Claims are
//! ranked by skein-core's own rule on those numbers
//! ([`TakeoverRule::compare`], ties to the lowest id): a total order that
//! depends on the claims alone, so any two members that hold the same
//! claims rank them the same, at any time and in any order of arrival.
//!
//! One member's protocol ([`Election`]), at every tick of its clock:
//!
//! 1. **Live claims.** A claim is live while its claimant is alive (its
//!    liveliness token is there, it has not left, its state is not stale:
//!    [`Election::gone`]) and has renewed it within [`Timing::timeout`];
//!    a `resign` withdraws it at once.
//! 2. **The AA** the member follows is the best live claim it holds.
//! 3. **Step down.** A member that claims and holds a better live claim
//!    resigns (one `resign` message) and follows the better one.
//! 4. **Elect.** A member that holds no live claim (the AA is gone) ranks
//!    the members it holds alive by the rule, from their states
//!    ([`Candidate`]s the node computes, itself included with its own
//!    state); if it ranks itself first it claims at once. If no live claim
//!    has come after [`Timing::patience`] (the members it ranked first do
//!    not see themselves first: their views differ), it claims itself:
//!    step 3 then leaves the best claimant.
//! 5. **Renew.** A claimant announces its claim at once and every
//!    [`Timing::period`], and at its next tick after hearing a worse claim
//!    (so that the worse claimant resigns without waiting a period).
//!
//! **Why one AA.** The order of claims is total and the same for every
//! member, so once the members of a connected alliance hold the same live
//! claims they follow the same AA, and every other claimant has resigned.
//! Two claimants coexist only until each has heard the other's claim: at
//! most one period (plus the network's delay) after the second claim, or a
//! few periods when renewals are lost; with `period = lease / 4` that is
//! within one lease unless three renewals in a row are lost. A healed
//! partition is the same case: each side's AA hears the other's renewals
//! and the worse resigns, by the same rule.
//!
//! The scenario's AA starts with a claim every member computes alike from
//! the scenario's initial state ([`initial_claim`]); the members' clocks
//! need not agree, since each ages claims by its own clock.
//!
//! This module is pure logic, no I/O: the node hands it what it hears
//! ([`Election::hear`], [`Election::gone`], [`Election::back`]) and
//! publishes what [`Election::tick`] returns.

use std::collections::{BTreeMap, BTreeSet};

use skein_core::math::Vector;
use skein_core::structure::{Candidate, TakeoverRule};

use crate::wire::{AaMsg, FORMAT_VERSION};

/// The protocol's times (s of the node's clock).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// How often a claimant renews its claim.
    pub period: f64,
    /// A claim not renewed within this long is no longer live.
    pub timeout: f64,
    /// How long a member without a live claim waits for another's claim
    /// before it claims itself.
    pub patience: f64,
}

impl Timing {
    /// The times for a link lease of `lease` seconds (of the node's
    /// clock): renewals every quarter lease, claims live for one lease, a
    /// member waits half a lease for another's claim.
    pub fn for_lease(lease: f64) -> Self {
        Self { period: lease / 4.0, timeout: lease, patience: lease / 2.0 }
    }
}

/// A claim on an alliance (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Claim {
    /// The claimant (0-based agent index).
    pub aa: usize,
    /// When it claimed (s).
    pub elected_t: f64,
    /// Its squared distance to the anchor then (m²).
    pub dist2: f64,
    /// Its number of neighbours in the alliance then.
    pub degree: usize,
    /// The AA whose loss it follows (0-based); `None` for the scenario's AA.
    pub replaces: Option<usize>,
}

impl Claim {
    /// The claim as the takeover rule weighs it.
    pub fn candidate(&self) -> Candidate {
        Candidate { index: self.aa, dist2: self.dist2, degree: self.degree }
    }

    /// The message announcing (`resign`: withdrawing) the claim for
    /// alliance `alliance` (0-based), sent at `t`.
    fn message(&self, alliance: usize, seq: u64, t: f64, resign: bool) -> AaMsg {
        AaMsg {
            version: FORMAT_VERSION,
            alliance: alliance as u32 + 1,
            aa: self.aa as u32 + 1,
            seq,
            t,
            status: if resign { "resign" } else { "claim" }.into(),
            elected_t: self.elected_t,
            dist2: self.dist2,
            degree: self.degree as u32,
            replaces: self.replaces.map_or(0, |r| r as u32 + 1),
        }
    }
}

/// Member `index` at position `x` as the rule weighs it, the anchor being
/// `anchor` (`x_l + c_a`): the squared distance as skein-core's
/// `Structure::elect` computes it.
pub fn candidate<const D: usize>(index: usize, x: &Vector<D>, anchor: &Vector<D>, degree: usize) -> Candidate {
    Candidate { index, dist2: (x - anchor).norm_squared(), degree }
}

/// The claim of the scenario's AA `aa`, which every member computes alike
/// from the initial positions: its standing at `t = 0`.
pub fn initial_claim<const D: usize>(aa: usize, x0: &Vector<D>, anchor0: &Vector<D>, degree0: usize) -> Claim {
    let c = candidate(aa, x0, anchor0, degree0);
    Claim { aa, elected_t: 0.0, dist2: c.dist2, degree: c.degree, replaces: None }
}

/// What one tick decided.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Decision {
    /// The AA this member follows (itself when it leads); `None` while
    /// the alliance has none in its view.
    pub aa: Option<usize>,
    /// Whether the AA changed at this tick.
    pub changed: bool,
    /// Messages to publish on the alliance's key, in order.
    pub announce: Vec<AaMsg>,
}

/// A claim as a member holds it: with its own clock's time of the last
/// renewal heard.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Held {
    claim: Claim,
    heard: f64,
}

/// One member's side of its alliance's election (module docs).
#[derive(Debug, Clone)]
pub struct Election {
    rule: TakeoverRule,
    timing: Timing,
    me: usize,
    alliance: usize,
    members: BTreeSet<usize>,
    claims: BTreeMap<usize, Held>,
    gone: BTreeSet<usize>,
    own: Option<Claim>,
    next_renewal: f64,
    vacant_since: Option<f64>,
    aa: Option<usize>,
    last_aa: Option<usize>,
    seq: u64,
}

/// Why a heard message was not taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refused {
    /// A message of another alliance.
    #[error("alliance {found}: this member is in alliance {expected}")]
    Alliance {
        /// The message's alliance (1-based).
        found: u32,
        /// This member's (1-based).
        expected: u32,
    },
    /// A claimant that is not a member of the alliance.
    #[error("agent {0} is not a member of this alliance")]
    NotMember(u32),
    /// A claimant this member holds gone (its claim counts once it is back).
    #[error("agent {0} is gone")]
    Gone(u32),
}

impl Election {
    /// Member `me` (0-based) of alliance `alliance` (0-based) with the
    /// given members, electing by `rule`, at time `t0` with the scenario
    /// AA's claim `initial` ([`initial_claim`]).
    pub fn new(
        rule: TakeoverRule,
        timing: Timing,
        me: usize,
        alliance: usize,
        members: impl IntoIterator<Item = usize>,
        initial: Claim,
        t0: f64,
    ) -> Self {
        let mut e = Self {
            rule,
            timing,
            me,
            alliance,
            members: members.into_iter().collect(),
            claims: BTreeMap::new(),
            gone: BTreeSet::new(),
            own: (initial.aa == me).then_some(initial),
            next_renewal: t0,
            vacant_since: None,
            aa: Some(initial.aa),
            last_aa: Some(initial.aa),
            seq: 0,
        };
        e.claims.insert(initial.aa, Held { claim: initial, heard: t0 });
        e
    }

    /// The AA this member follows now.
    pub fn aa(&self) -> Option<usize> {
        self.aa
    }

    /// Whether this member leads its alliance now.
    pub fn is_aa(&self) -> bool {
        self.own.is_some()
    }

    /// This member's claim, if it leads.
    pub fn own_claim(&self) -> Option<&Claim> {
        self.own.as_ref()
    }

    /// Takes a message heard at `now` (this member's clock) on the
    /// alliance's key: a claim is kept (replacing the claimant's earlier
    /// one), a resignation withdraws it.
    pub fn hear(&mut self, now: f64, m: &AaMsg) -> Result<(), Refused> {
        let expected = self.alliance as u32 + 1;
        if m.alliance != expected {
            return Err(Refused::Alliance { found: m.alliance, expected });
        }
        let who = m.aa as usize - 1;
        if !self.members.contains(&who) || who == self.me {
            return Err(Refused::NotMember(m.aa));
        }
        if self.gone.contains(&who) {
            return Err(Refused::Gone(m.aa));
        }
        if m.status == "resign" {
            self.claims.remove(&who);
        } else {
            let claim = Claim {
                aa: who,
                elected_t: m.elected_t,
                dist2: m.dist2,
                degree: m.degree as usize,
                replaces: m.replaces.checked_sub(1).map(|r| r as usize),
            };
            // A claimant that hears a worse claim renews its own at its
            // next tick: the worse claimant resigns sooner.
            if let Some(own) = &self.own
                && self.rule.compare(&own.candidate(), &claim.candidate()).is_lt()
            {
                self.next_renewal = self.next_renewal.min(now);
            }
            self.claims.insert(who, Held { claim, heard: now });
        }
        Ok(())
    }

    /// Member `who` (0-based) is gone: its liveliness token vanished, it
    /// left, or its state went stale. Its claim is dropped at once.
    pub fn gone(&mut self, who: usize) {
        if who != self.me && self.members.contains(&who) {
            self.gone.insert(who);
            self.claims.remove(&who);
        }
    }

    /// Member `who` is alive again (its token came back): its next claim
    /// counts.
    pub fn back(&mut self, who: usize) {
        self.gone.remove(&who);
    }

    /// Whether this member holds `who` gone.
    pub fn is_gone(&self, who: usize) -> bool {
        self.gone.contains(&who)
    }

    /// The best live claim held (module docs, step 2).
    fn best(&self) -> Option<Claim> {
        let rule = self.rule;
        self.claims.values().map(|h| h.claim).min_by(|a, b| rule.compare(&a.candidate(), &b.candidate()))
    }

    /// One tick at `now` (module docs): `view` is every member this node
    /// holds alive with its standing by the rule now (itself included,
    /// from its own state; others are ignored).
    pub fn tick(&mut self, now: f64, view: &[Candidate]) -> Decision {
        let mut announce = Vec::new();
        let (me, timeout) = (self.me, self.timing.timeout);
        self.claims.retain(|&who, h| who == me || now - h.heard <= timeout);
        if let (Some(own), Some(best)) = (self.own, self.best())
            && best.aa != me
            && self.rule.compare(&best.candidate(), &own.candidate()).is_lt()
        {
            announce.push(own.message(self.alliance, self.next_seq(), now, true));
            self.own = None;
            self.claims.remove(&me);
        }
        if self.best().is_none() {
            let since = *self.vacant_since.get_or_insert(now);
            let alive = view.iter().filter(|c| self.members.contains(&c.index) && !self.gone.contains(&c.index));
            let first = self.rule.choose(alive.copied()).map(|c| c.index);
            let mine = view.iter().find(|c| c.index == me);
            if let Some(mine) = mine
                && (first == Some(me) || now - since >= self.timing.patience)
            {
                let claim = Claim {
                    aa: me,
                    elected_t: now,
                    dist2: mine.dist2,
                    degree: mine.degree,
                    replaces: self.last_aa.filter(|&a| a != me),
                };
                self.own = Some(claim);
                self.claims.insert(me, Held { claim, heard: now });
                self.next_renewal = now;
            }
        }
        if let Some(own) = self.own
            && now >= self.next_renewal
        {
            announce.push(own.message(self.alliance, self.next_seq(), now, false));
            self.next_renewal = now + self.timing.period;
        }
        let aa = self.best().map(|c| c.aa);
        if aa.is_some() {
            self.vacant_since = None;
            self.last_aa = aa;
        }
        let changed = aa != self.aa;
        self.aa = aa;
        Decision { aa, changed, announce }
    }

    fn next_seq(&mut self) -> u64 {
        self.seq += 1;
        self.seq - 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RULE: TakeoverRule = TakeoverRule::NearestAnchor;
    const TIMING: Timing = Timing { period: 0.5, timeout: 2.0, patience: 1.0 };

    fn cand(index: usize, dist2: f64) -> Candidate {
        Candidate { index, dist2, degree: 1 }
    }

    fn scenario_aa(aa: usize) -> Claim {
        Claim { aa, elected_t: 0.0, dist2: 1.0, degree: 2, replaces: None }
    }

    /// Members `0..n` of alliance 0, the scenario's AA `aa`.
    fn members(n: usize, aa: usize) -> Vec<Election> {
        (0..n).map(|me| Election::new(RULE, TIMING, me, 0, 0..n, scenario_aa(aa), 0.0)).collect()
    }

    #[test]
    fn the_scenario_aa_leads_and_renews_its_claim() {
        let mut m = members(3, 1);
        let d = m[1].tick(0.0, &[]);
        assert_eq!(d.aa, Some(1));
        assert!(m[1].is_aa() && !m[0].is_aa());
        assert_eq!(d.announce.len(), 1);
        assert_eq!((d.announce[0].aa, d.announce[0].status.as_str(), d.announce[0].replaces), (2, "claim", 0));
        assert!(m[1].tick(0.2, &[]).announce.is_empty(), "not before one period");
        assert_eq!(m[1].tick(0.5, &[]).announce.len(), 1);
        // A follower keeps the claim while it is renewed, drops it after
        // the timeout and elects.
        let renewal = m[1].tick(1.0, &[]).announce.remove(0);
        m[0].hear(1.0, &renewal).unwrap();
        assert_eq!(m[0].tick(2.9, &[cand(0, 5.0), cand(2, 1.0)]).aa, Some(1));
        let d = m[0].tick(3.1, &[cand(0, 5.0), cand(2, 1.0)]);
        assert_eq!(d.aa, None, "claim expired; member 2 ranks first, member 0 waits");
        assert!(d.changed && d.announce.is_empty());
    }

    #[test]
    fn losing_the_aa_elects_the_member_the_rule_ranks_first() {
        let mut m = members(4, 0);
        // Member 2 is nearest the anchor in every view.
        let view = [cand(1, 4.0), cand(2, 0.25), cand(3, 1.0)];
        for e in &mut m[1..] {
            e.gone(0);
        }
        let d1 = m[1].tick(1.0, &view);
        let d2 = m[2].tick(1.0, &view);
        let d3 = m[3].tick(1.0, &view);
        assert!(d1.announce.is_empty() && d3.announce.is_empty());
        assert_eq!(d2.aa, Some(2));
        let claim = &d2.announce[0];
        assert_eq!((claim.aa, claim.replaces, claim.dist2, claim.elected_t), (3, 1, 0.25, 1.0));
        for k in [1, 3] {
            let e = &mut m[k];
            e.hear(1.01, claim).unwrap();
            let d = e.tick(1.02, &view);
            assert_eq!((d.aa, d.changed), (Some(2), true));
        }
        assert!(m[2].is_aa() && !m[1].is_aa() && !m[3].is_aa());
    }

    #[test]
    fn a_worse_claimant_resigns_when_it_hears_the_better_claim() {
        let mut m = members(3, 0);
        for e in &mut m[1..] {
            e.gone(0);
        }
        // Views differ: each of 1 and 2 sees itself first.
        let c1 = m[1].tick(1.0, &[cand(1, 0.5), cand(2, 0.9)]).announce.remove(0);
        let c2 = m[2].tick(1.0, &[cand(1, 0.7), cand(2, 0.6)]).announce.remove(0);
        assert!(m[1].is_aa() && m[2].is_aa());
        m[1].hear(1.1, &c2).unwrap();
        m[2].hear(1.1, &c1).unwrap();
        let d1 = m[1].tick(1.2, &[]);
        let d2 = m[2].tick(1.2, &[]);
        // Claims rank by their frozen numbers: 0.5 (member 1) < 0.6.
        assert_eq!((d1.aa, d2.aa), (Some(1), Some(1)));
        assert_eq!(d1.announce.len(), 1, "the better claimant rebuts at once");
        assert_eq!((d1.announce[0].status.as_str(), d1.announce[0].aa), ("claim", 2));
        assert_eq!(d2.announce.len(), 1);
        assert_eq!(d2.announce[0].status, "resign");
        assert!(m[1].is_aa() && !m[2].is_aa());
    }

    #[test]
    fn members_that_each_rank_another_first_claim_after_their_patience() {
        let mut m = members(3, 0);
        for e in &mut m[1..] {
            e.gone(0);
        }
        // Member 1 sees 2 first, member 2 sees 1 first: nobody claims.
        assert!(m[1].tick(1.0, &[cand(1, 0.9), cand(2, 0.5)]).announce.is_empty());
        assert!(m[2].tick(1.0, &[cand(1, 0.5), cand(2, 0.9)]).announce.is_empty());
        assert!(m[1].tick(1.9, &[cand(1, 0.9), cand(2, 0.5)]).announce.is_empty());
        let c1 = m[1].tick(2.0, &[cand(1, 0.9), cand(2, 0.5)]).announce.remove(0);
        let c2 = m[2].tick(2.0, &[cand(1, 0.5), cand(2, 0.9)]).announce.remove(0);
        assert_eq!((c1.dist2, c2.dist2), (0.9, 0.9), "each claims with its own standing");
        m[1].hear(2.1, &c2).unwrap();
        m[2].hear(2.1, &c1).unwrap();
        // Equal standing: the lower id leads.
        assert_eq!(m[1].tick(2.2, &[]).aa, Some(1));
        assert_eq!(m[2].tick(2.2, &[]).aa, Some(1));
        assert!(m[1].is_aa() && !m[2].is_aa());
    }

    #[test]
    fn messages_outside_the_alliance_or_from_the_gone_are_refused() {
        let mut m = members(3, 0);
        let mut claim = scenario_aa(1).message(0, 0, 1.0, false);
        claim.alliance = 2;
        assert_eq!(m[0].hear(1.0, &claim), Err(Refused::Alliance { found: 2, expected: 1 }));
        claim.alliance = 1;
        claim.aa = 9;
        assert_eq!(m[0].hear(1.0, &claim), Err(Refused::NotMember(9)));
        claim.aa = 2;
        m[0].gone(1);
        assert_eq!(m[0].hear(1.0, &claim), Err(Refused::Gone(2)));
        m[0].back(1);
        assert_eq!(m[0].hear(1.0, &claim), Ok(()));
    }

    #[test]
    fn highest_degree_ranks_by_degree_first() {
        let mut e: Vec<Election> = (0..3)
            .map(|me| Election::new(TakeoverRule::HighestDegree, TIMING, me, 0, 0..3, scenario_aa(0), 0.0))
            .collect();
        let view = [Candidate { index: 1, dist2: 0.1, degree: 1 }, Candidate { index: 2, dist2: 9.0, degree: 2 }];
        e[1].gone(0);
        e[2].gone(0);
        assert!(e[1].tick(1.0, &view).announce.is_empty());
        let d = e[2].tick(1.0, &view);
        assert_eq!((d.aa, d.announce[0].degree), (Some(2), 2));
    }

    /// The failover preset (AA 1 of alliance 1 fails at 15 s) with the
    /// takeover rule `rule`: the AA the simulator elects, and the one its
    /// three surviving members elect from the same states, each with its
    /// own [`Election`], their claims encoded, sent over a
    /// [`crate::bus::MemoryBus`] and decoded.
    fn failover_twin(rule: &str) -> (Option<usize>, Vec<Option<usize>>) {
        use crate::bus::{Endpoint, MemoryBus};
        use crate::wire::{self, Message};
        use skein_core::events::Record;
        use skein_core::simulation::Simulation;
        use skein_scenario::scenario::BuiltModel;
        use skein_scenario::validate::{ValidateOptions, validate};

        let toml = skein_scenario::presets::find("failover").unwrap().toml;
        let toml = toml.replace("takeover = \"nearest-anchor\"", &format!("takeover = \"{rule}\""));
        let v = validate(&toml, "failover", &ValidateOptions::default()).into_result().unwrap();
        let BuiltModel::D2(built) = v.built else { panic!("failover is 2-D") };
        let (model, t_fail) = (&built.model, 15.0);
        let mut sim = Simulation::new(model, built.integrator, &built.y0).unwrap();
        sim.advance_to(t_fail).unwrap();
        // The state the simulator elects from; the failure is applied as
        // the next step starts.
        let y = sim.y().to_vec();
        sim.step().unwrap();
        let simulated = sim.records().iter().find_map(|r| match r {
            Record::Takeover { alliance: 0, old: 0, new, t } if *t == t_fail => Some(*new),
            _ => None,
        });
        let simulated = simulated.expect("the simulator's takeover at 15 s");

        // Every member computes the scenario AA's claim from the scenario.
        let s = &model.structure;
        let members = s.alliances()[0].members.clone();
        let offset = s.alliances()[0].offset;
        let at = |y: &[f64], i: usize| Vector::<2>::from_column_slice(&y[2 * i..2 * i + 2]);
        let degree = |topo: &skein_core::topology::Topology, i: usize| {
            topo.neighbors(i).filter(|&j| s.alliance_of(j) == 0).count()
        };
        let anchor0 = model.leader.state(0.0).x + offset;
        let initial = initial_claim(0, &at(&built.y0, 0), &anchor0, degree(&model.topology, 0));
        let timing = Timing::for_lease(2.0);
        let the_rule = model.formation.takeover;
        let mut elections: Vec<Election> = members[1..]
            .iter()
            .map(|&me| Election::new(the_rule, timing, me, 0, members.clone(), initial, 0.0))
            .collect();
        let mut bus = MemoryBus::endpoints(elections.len());
        // At the failure each member holds every survivor's state at 15 s
        // (the simulator's, with agent 1 gone from the graph).
        let anchor = model.leader.state(t_fail).x + offset;
        let view: Vec<Candidate> =
            members[1..].iter().map(|&i| candidate(i, &at(&y, i), &anchor, degree(&sim.model().topology, i))).collect();
        for e in &mut elections {
            e.gone(0);
        }
        let mut t = t_fail;
        for _ in 0..4 {
            for (e, ep) in elections.iter_mut().zip(&mut bus) {
                for m in e.tick(t, &view).announce {
                    let msg = Message::Aa(m);
                    ep.publish(&wire::key_of("failover", &msg), wire::encode(&msg)).unwrap();
                }
            }
            t += 0.05;
            for (e, ep) in elections.iter_mut().zip(&mut bus) {
                while let Some((key, bytes)) = ep.recv(std::time::Duration::ZERO).unwrap() {
                    let Message::Aa(m) = wire::decode(&key, &bytes, 2).unwrap() else { panic!("not a claim") };
                    e.hear(t, &m).unwrap();
                }
            }
        }
        (simulated, elections.iter().map(|e| e.aa()).collect())
    }

    #[test]
    fn failover_members_elect_the_simulator_s_aa_by_each_rule() {
        // Agent 3 (index 2) is nearest the anchor; agent 4 (index 3) has
        // two neighbours left in the alliance, agents 2 and 3 one each.
        for (rule, expected) in [("nearest-anchor", 2), ("highest-degree", 3)] {
            let (simulated, elected) = failover_twin(rule);
            assert_eq!(simulated, Some(expected), "{rule}: the simulator");
            assert_eq!(elected, vec![Some(expected); 3], "{rule}: every member follows the simulator's AA");
        }
    }

    /// A deterministic generator for the adversarial schedules below.
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            self.0 >> 33
        }
        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }
    }

    /// A fake network of members: every message reaches each other member
    /// after a random delay in `(0, max_delay]` (so in any order), or is
    /// lost with probability `loss`; `cut(i, j)` says whether a partition
    /// separates `i` and `j` at time `t`.
    struct Net {
        elections: Vec<Election>,
        views: Vec<Vec<Candidate>>,
        inflight: Vec<(f64, usize, AaMsg)>,
        rng: Lcg,
        max_delay: f64,
        loss: u64,
        /// Per tick, the members that claim.
        claimants: Vec<(f64, Vec<usize>)>,
        t: f64,
    }

    impl Net {
        fn run(&mut self, t_end: f64, dt: f64, alive: &[bool], cut: impl Fn(f64, usize, usize) -> bool) {
            let n = self.elections.len();
            while self.t < t_end {
                self.t += dt;
                let t = self.t;
                // Deliver what is due, in the random order of its delays.
                self.inflight.sort_by(|a, b| a.0.total_cmp(&b.0));
                let due: Vec<_> = self.inflight.iter().filter(|m| m.0 <= t).cloned().collect();
                self.inflight.retain(|m| m.0 > t);
                for (_, to, msg) in due {
                    if alive[to] {
                        let _ = self.elections[to].hear(t, &msg);
                    }
                }
                // Liveliness as a partition or a death changes it.
                for i in 0..n {
                    for j in 0..n {
                        if i != j && alive[i] {
                            if !alive[j] || cut(t, i, j) {
                                self.elections[i].gone(j);
                            } else if self.elections[i].is_gone(j) {
                                self.elections[i].back(j);
                            }
                        }
                    }
                }
                for i in (0..n).filter(|&i| alive[i]) {
                    let view: Vec<Candidate> = self.views[i]
                        .iter()
                        .filter(|c| alive[c.index] && (c.index == i || !cut(t, i, c.index)))
                        .copied()
                        .collect();
                    let d = self.elections[i].tick(t, &view);
                    for msg in d.announce {
                        for to in (0..n).filter(|&to| to != i && !cut(t, i, to)) {
                            if self.rng.below(100) >= self.loss {
                                let delay = self.max_delay * (1 + self.rng.below(1000)) as f64 / 1000.0;
                                self.inflight.push((t + delay, to, msg.clone()));
                            }
                        }
                    }
                }
                let claimants = (0..n).filter(|&i| alive[i] && self.elections[i].is_aa()).collect();
                self.claimants.push((t, claimants));
            }
        }

        /// The AA every live member follows, if they all agree and it alone claims.
        fn agreed(&self, alive: &[bool]) -> Option<usize> {
            let live: Vec<&Election> = self.elections.iter().zip(alive).filter(|(_, a)| **a).map(|(e, _)| e).collect();
            let aa = live[0].aa()?;
            let claimants: Vec<usize> = live.iter().filter(|e| e.is_aa()).map(|e| e.me).collect();
            (live.iter().all(|e| e.aa() == Some(aa)) && claimants == [aa]).then_some(aa)
        }
    }

    /// Views that disagree: member `i` sees member `j` at a distance off
    /// by a random ±20 % (stale states), itself exactly.
    fn skewed_views(truth: &[f64], rng: &mut Lcg) -> Vec<Vec<Candidate>> {
        (0..truth.len())
            .map(|i| {
                (0..truth.len())
                    .map(|j| {
                        let skew = if i == j { 1.0 } else { 0.8 + 0.4 * rng.below(1000) as f64 / 1000.0 };
                        Candidate { index: j, dist2: truth[j] * skew, degree: 1 }
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn any_delivery_order_loss_and_view_skew_converge_to_one_aa_within_one_lease() {
        // 6 members, the AA (0) dies at t = 0; the others' distances are
        // close enough that skewed views disagree on who ranks first.
        let truth = [0.0, 1.0, 1.1, 1.2, 1.05, 3.0];
        let alive = [false, true, true, true, true, true];
        for seed in 0..300 {
            let mut rng = Lcg(seed);
            let views = skewed_views(&truth, &mut rng);
            let mut net = Net {
                elections: members(6, 0),
                views,
                inflight: Vec::new(),
                rng,
                max_delay: 0.15,
                loss: if seed % 2 == 0 { 0 } else { 20 },
                claimants: Vec::new(),
                t: 0.0,
            };
            net.run(6.0, 0.02, &alive, |_, _, _| false);
            let aa = net.agreed(&alive).unwrap_or_else(|| panic!("seed {seed}: no agreement"));
            // The AA is the best claim made, by the claimants' own standing.
            assert!((1..6).contains(&aa), "seed {seed}");
            // Two claimants overlap for less than one lease (the timeout).
            let overlap: f64 = net.claimants.iter().filter(|(_, c)| c.len() > 1).count() as f64 * 0.02;
            assert!(overlap < TIMING.timeout, "seed {seed}: two AAs for {overlap} s");
            // And never zero AAs once elected: after the first claim, some member claims.
            let first = net.claimants.iter().position(|(_, c)| !c.is_empty()).unwrap();
            assert!(net.claimants[first..].iter().all(|(_, c)| !c.is_empty()), "seed {seed}");
        }
    }

    #[test]
    fn equal_views_elect_exactly_the_rule_s_choice_in_every_order() {
        let truth = [0.0, 2.0, 0.5, 1.0, 0.5];
        let alive = [false, true, true, true, true];
        let expected = RULE.choose((1..5).map(|i| Candidate { index: i, dist2: truth[i], degree: 1 })).map(|c| c.index);
        assert_eq!(expected, Some(2), "tie at 0.5 goes to the lower id");
        for seed in 0..100 {
            let views = vec![(0..5).map(|j| Candidate { index: j, dist2: truth[j], degree: 1 }).collect(); 5];
            let mut net = Net {
                elections: members(5, 0),
                views,
                inflight: Vec::new(),
                rng: Lcg(seed),
                max_delay: 0.3,
                loss: if seed % 2 == 0 { 0 } else { 10 },
                claimants: Vec::new(),
                t: 0.0,
            };
            net.run(4.0, 0.02, &alive, |_, _, _| false);
            assert_eq!(net.agreed(&alive), expected, "seed {seed}");
            // Without loss nobody but the rule's choice ever claimed (with
            // loss, a member that missed every claim within its patience
            // claims and resigns).
            if net.loss == 0 {
                assert!(net.claimants.iter().all(|(_, c)| c.iter().all(|&i| Some(i) == expected)), "seed {seed}");
            }
        }
    }

    #[test]
    fn a_healed_partition_resolves_to_the_better_of_the_two_aas() {
        // Members 0..6, AA 0. From t = 1 to 6, {0, 1, 2} and {3, 4, 5} are
        // cut apart: the second side elects its own AA (3, nearest there).
        let truth = [0.4, 2.0, 3.0, 0.3, 1.0, 2.5];
        let alive = [true; 6];
        let cut = |t: f64, i: usize, j: usize| (1.0..6.0).contains(&t) && (i < 3) != (j < 3);
        for seed in 0..100 {
            let views = vec![(0..6).map(|j| Candidate { index: j, dist2: truth[j], degree: 1 }).collect(); 6];
            let mut net = Net {
                elections: (0..6)
                    .map(|me| {
                        let c = Claim { aa: 0, elected_t: 0.0, dist2: truth[0], degree: 1, replaces: None };
                        Election::new(RULE, TIMING, me, 0, 0..6, c, 0.0)
                    })
                    .collect(),
                views,
                inflight: Vec::new(),
                rng: Lcg(seed),
                max_delay: 0.1,
                loss: if seed % 2 == 0 { 0 } else { 20 },
                claimants: Vec::new(),
                t: 0.0,
            };
            net.run(5.5, 0.02, &alive, cut);
            // During the partition each side has its own AA.
            assert_eq!(net.elections[1].aa(), Some(0), "seed {seed}");
            assert_eq!(net.elections[4].aa(), Some(3), "seed {seed}");
            assert!(net.elections[0].is_aa() && net.elections[3].is_aa());
            net.run(9.0, 0.02, &alive, cut);
            // Healed: one AA, the better claim (3: 0.3 < 0.4), within one
            // lease of the heal.
            assert_eq!(net.agreed(&alive), Some(3), "seed {seed}");
            let healed_two: f64 = net.claimants.iter().filter(|(t, c)| *t >= 6.0 && c.len() > 1).count() as f64 * 0.02;
            assert!(healed_two < TIMING.timeout, "seed {seed}: two AAs for {healed_two} s after the heal");
        }
    }
}
