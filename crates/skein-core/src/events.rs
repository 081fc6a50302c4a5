//! # Events: failures, formation changes, leader changes
//!
//! docs/model.md §Events: events are discontinuities of the right-hand side
//! at known times. The driver ([`crate::simulation::Simulation`]) makes the
//! integrator stop exactly on each event time, applies every event due then
//! to its working model ([`crate::model::Model::apply`]) and restarts the
//! integrator from there. Events of one time apply in the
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
//!   its position there;
//! - **appoint** an AA elected outside the model: the recorder of a
//!   distributed run reports the AA the nodes elected ([`Reported`]).

use crate::leader::Mission;
use crate::math::Vector;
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
    /// Agent `0` becomes its alliance's AA, elected outside the model (by
    /// the nodes of a distributed run; [`Reported`]).
    Appoint(usize),
}

/// What an integrator that follows the outside world saw happen during
/// its last step (the recorder of a distributed run: a node that left,
/// the AA its alliance elected over the network); the driver applies it at
/// the step's end as an event ([`crate::integrate::Integrator::take_reported`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reported {
    /// Agent `0` (0-based) is gone.
    Fail(usize),
    /// Agent `0` (0-based) leads its alliance.
    Appoint(usize),
}

impl Reported {
    /// The event's action.
    pub fn action<const D: usize>(self) -> Action<D> {
        match self {
            Reported::Fail(i) => Action::Fail(i),
            Reported::Appoint(i) => Action::Appoint(i),
        }
    }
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
    pub fn pop_due(&mut self, t: f64) -> Option<Event<D>> {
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
