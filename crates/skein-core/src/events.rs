//! # Events: failures, formation changes, leader changes
//!
//! MODEL.md §11: events are discontinuities of the right-hand side at known
//! times. The driver ([`crate::simulate`]) makes the integrator stop exactly
//! on each event time, applies every event due then ([`Model::apply`]) and
//! restarts the integrator from there. Events of one time apply in the
//! order they were given.
//!
//! - **fail** an agent: it drops out (no longer sensed, sends nothing) and
//!   stays where it failed with zero velocity. If it was an AA, its
//!   alliance elects a new AA ([`crate::structure::TakeoverRule`]) after the
//!   take-over delay (default 0: at once), and the new AA starts hearing
//!   the leader. An alliance that lost every member has no AA; the others
//!   go on.
//! - change the **spacing** `d_a` (the pair potential's `r_1`), an
//!   alliance's **shape** or **anchor offset** `c_a`;
//! - change the **leader's motion** from the event time on, continuing from
//!   its position there.

use crate::error::ModelError;
use crate::leader::Mission;
use crate::math::Vector;
use crate::model::Model;
use crate::shape::ShapeKind;

/// What happens at an event.
#[derive(Debug, Clone, PartialEq)]
pub enum Action<const D: usize> {
    /// Agent (0-based) fails.
    Fail(usize),
    /// The lattice spacing `d_a` (Euclidean) of every alliance becomes this.
    Spacing(f64),
    /// Alliance `alliance` (every alliance if `None`) flies `shape` at
    /// `spacing` (default: the current `d_a`).
    Shape {
        /// 0-based alliance, or all.
        alliance: Option<usize>,
        /// The new shape.
        shape: ShapeKind<D>,
        /// Distance between neighbouring slots (Euclidean).
        spacing: Option<f64>,
    },
    /// Alliance `alliance`'s anchor offset `c_a` becomes `offset`.
    Offset {
        /// 0-based alliance.
        alliance: usize,
        /// The new `c_a`.
        offset: Vector<D>,
    },
    /// The leader flies this mission from its current position on.
    Leader(Mission<D>),
    /// Alliance `0` elects a new AA (scheduled by a failure).
    Elect(usize),
}

/// An action at a time.
#[derive(Debug, Clone, PartialEq)]
pub struct Event<const D: usize> {
    /// Time `t ≥ 0`.
    pub t: f64,
    /// What happens.
    pub action: Action<D>,
}

/// The events of a run in time order, with a cursor on the next one due.
#[derive(Debug, Clone, Default)]
pub struct Schedule<const D: usize> {
    events: Vec<Event<D>>,
    next: usize,
}

impl<const D: usize> Schedule<D> {
    /// A schedule of `events` (sorted by time, stably).
    pub fn new(mut events: Vec<Event<D>>) -> Self {
        events.sort_by(|a, b| a.t.total_cmp(&b.t));
        Self { events, next: 0 }
    }

    /// The time of the next event not yet applied (infinity if none).
    pub fn next_time(&self) -> f64 {
        self.events.get(self.next).map_or(f64::INFINITY, |e| e.t)
    }

    /// Inserts an event after those already due at or before its time.
    pub fn push(&mut self, event: Event<D>) {
        let at = self.next + self.events[self.next..].partition_point(|e| e.t <= event.t);
        self.events.insert(at, event);
    }

    /// Takes the next event if it is due at or before `t`.
    fn pop_due(&mut self, t: f64) -> Option<Event<D>> {
        let e = self.events.get(self.next).filter(|e| e.t <= t)?.clone();
        self.next += 1;
        Some(e)
    }

    /// All events, applied or not.
    pub fn events(&self) -> &[Event<D>] {
        &self.events
    }

    /// Back to the first event (for a fresh run of the same model).
    pub fn rewind(&mut self) {
        self.events.retain(|e| !matches!(e.action, Action::Elect(_)));
        self.next = 0;
    }
}

/// What an applied event did, for the run's record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Record {
    /// An agent failed; `aa` is its alliance if it was that alliance's AA.
    Failure {
        /// Time.
        t: f64,
        /// 0-based agent.
        agent: usize,
        /// Its alliance if it was the AA.
        aa_of: Option<usize>,
    },
    /// An alliance elected a new AA (`None`: no member survives).
    Takeover {
        /// Time of the election.
        t: f64,
        /// 0-based alliance.
        alliance: usize,
        /// The failed AA (0-based).
        old: usize,
        /// The new AA (0-based), if any member survives.
        new: Option<usize>,
    },
    /// A formation or leader change.
    Change {
        /// Time.
        t: f64,
    },
}

impl<const D: usize> Model<D> {
    /// Applies every event due at or before `t` to the model and the state
    /// `y` (a failed agent's velocity is set to zero), appending what
    /// happened to `records`. Returns whether any event applied.
    pub fn apply_due_events(&mut self, t: f64, y: &mut [f64], records: &mut Vec<Record>) -> Result<bool, ModelError> {
        let mut any = false;
        while let Some(e) = self.events.pop_due(t) {
            self.apply(t, &e.action, y, records)?;
            any = true;
        }
        Ok(any)
    }

    /// Applies one action at time `t` (see the module docs).
    pub fn apply(
        &mut self,
        t: f64,
        action: &Action<D>,
        y: &mut [f64],
        records: &mut Vec<Record>,
    ) -> Result<(), ModelError> {
        let n = self.n();
        match action {
            Action::Fail(i) => {
                let i = *i;
                if i >= n {
                    return Err(ModelError::UnknownAgent { context: "events.fail".into(), id: i + 1, n });
                }
                if self.structure.is_failed(i) {
                    return Ok(());
                }
                let aa_of = self.structure.fail(i);
                self.topology.fail(i);
                y[(n + i) * D..(n + i + 1) * D].fill(0.0);
                records.push(Record::Failure { t, agent: i, aa_of });
                if let Some(a) = aa_of {
                    if self.formation.takeover_delay > 0.0 {
                        self.events.push(Event { t: t + self.formation.takeover_delay, action: Action::Elect(a) });
                    } else {
                        self.elect(t, a, i, y, records);
                    }
                }
            }
            Action::Elect(a) => {
                let old = self.structure.alliances()[*a].aa;
                self.elect(t, *a, old, y, records);
            }
            Action::Spacing(d_a) => {
                self.law.pair = self.law.pair.with_spacing(*d_a)?;
                records.push(Record::Change { t });
            }
            Action::Shape { alliance, shape, spacing } => {
                let count = self.structure.alliances().len();
                let d = spacing.unwrap_or_else(|| self.law.pair.spacing());
                let which: Vec<usize> = match alliance {
                    Some(a) if *a >= count => {
                        return Err(ModelError::Structure(format!(
                            "events: alliance {} does not exist (alliances are 1..={count})",
                            a + 1
                        )));
                    }
                    Some(a) => vec![*a],
                    None => (0..count).collect(),
                };
                for a in which {
                    let al = &self.structure.alliances()[a];
                    let slots = shape.slots(&al.members, al.aa, d)?;
                    self.structure.set_slots(a, slots.as_deref())?;
                }
                records.push(Record::Change { t });
            }
            Action::Offset { alliance, offset } => {
                let count = self.structure.alliances().len();
                if *alliance >= count {
                    return Err(ModelError::Structure(format!(
                        "events: alliance {} does not exist (alliances are 1..={count})",
                        alliance + 1
                    )));
                }
                self.structure.set_offset(*alliance, *offset);
                records.push(Record::Change { t });
            }
            Action::Leader(mission) => {
                self.leader.change(t, mission)?;
                records.push(Record::Change { t });
            }
        }
        Ok(())
    }

    /// Alliance `a`, whose AA `old` failed, elects a new AA at time `t`.
    fn elect(&mut self, t: f64, a: usize, old: usize, y: &[f64], records: &mut Vec<Record>) {
        if self.structure.is_led(a) {
            return;
        }
        let l = self.leader.state(t);
        let anchor = l.x + self.structure.alliances()[a].offset;
        let s = &self.structure;
        let topo = &self.topology;
        let degree = |i: usize| topo.neighbors(i).filter(|&j| s.alliance_of(j) == a).count();
        let new = s.elect(a, self.formation.takeover, &y[..self.n() * D], &anchor, degree);
        if let Some(i) = new {
            self.structure.set_aa(i);
        }
        records.push(Record::Takeover { t, alliance: a, old, new });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_keeps_time_order_and_inserts_after_due_events() {
        let e = |t: f64, i: usize| Event::<2> { t, action: Action::Fail(i) };
        let mut s = Schedule::new(vec![e(2.0, 1), e(1.0, 0), e(2.0, 2)]);
        assert_eq!(s.next_time(), 1.0);
        assert_eq!(s.pop_due(0.5), None);
        assert_eq!(s.pop_due(1.0), Some(e(1.0, 0)));
        s.push(e(2.0, 9));
        assert_eq!(s.pop_due(2.0), Some(e(2.0, 1)));
        assert_eq!(s.pop_due(2.0), Some(e(2.0, 2)));
        assert_eq!(s.pop_due(2.0), Some(e(2.0, 9)));
        assert_eq!(s.next_time(), f64::INFINITY);
        s.rewind();
        assert_eq!(s.next_time(), 1.0);
    }
}
