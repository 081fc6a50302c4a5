//! # Real time: every node on its own clock
//!
//! The second clock of a distributed run. Each agent's node runs its own
//! control timer at `rate` ticks per simulated second; at tick `k`
//! (`t_k = k / rate`) it
//!
//! 1. reads its vehicle's state `(x_i, v_i)` ([`Vehicle::state`]);
//! 2. builds what the agent knows ([`AgentInputs`]) from the newest state
//!    it has *received* from every other agent and from the leader, held
//!    by the scenario's rule (`[comm] hold`: `zoh`, or `extrapolate`:
//!    `x̂_j = x_j + v_j (t − t_j)`), and dropped once older than the
//!    staleness of its tier (`[comm] staleness`, 1 s by default), as the
//!    simulator's radio model does (docs/communication.md);
//! 3. computes `u_i` by the simulator's own one-agent controller
//!    ([`skein_core::Model::agent_control`]) and hands it to the vehicle,
//!    which holds it until the next tick (a zero-order hold, as an
//!    autopilot's setpoint);
//! 4. publishes its state (stage [`stage::BEACON`]) at the beacon rate:
//!    the fastest finite rate of the `intra` and `inter` tiers of
//!    `[comm]`, or every tick.
//!
//! Loss, latency and jitter are the network's own here (the real radio, or
//! nftables rules in the fault tests): `[comm]` gives only rates,
//! staleness and the hold rule. The leader's node publishes `(x_l, v_l,
//! u_l)` of the mission at its rate; the formation frame and `u_l` are the
//! mission plan every node knows (docs/model.md).
//!
//! **Time.** Every node's clock is `t = speed · (wall − epoch)`: the
//! coordinator ([`crate::launch`]) publishes the epoch (a UNIX time a
//! little ahead) on the `clock` key once every node is up, or each node is
//! given it (`--start-at`, for nodes on hosts whose clocks are
//! synchronised). `speed > 1` runs the swarm faster than real time for
//! tests.
//!
//! **Failures.** A neighbour whose state is stale, that said it was leaving
//! (stage [`stage::LEAVING`]) or whose liveliness token vanished is gone:
//! it leaves the sums, and if it was its alliance's AA the members elect
//! a new one over the network ([`crate::election`]). A node that holds no
//! usable message at all (every neighbour gone and, for an AA, the leader
//! too) holds its vehicle in place and says so, until a message comes.
//! SIGTERM (or SIGINT) makes a node publish its leaving message, hold its
//! vehicle and end; so does the agent's own failure scheduled in the
//! scenario (`[[events]] fail`), which the others then handle as any lost
//! node. Formation changes of `[[events]]` apply at their times.
//!
//! **Deadlines.** A tick computed later than one tick period (wall) after
//! its time has missed its deadline; [`AgentReport`] counts them and gives
//! the lateness quantiles (the jitter of the control loop).

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Result, anyhow, bail};
use skein_core::comm::{DEFAULT_STALENESS, Hold, Tier};
use skein_core::control::{AgentInputs, LeaderMessage, SensedAgent};
use skein_core::events::{Action, Reported};
use skein_core::integrate::{IntegrateError, Integrator, OdeSystem, Stats};
use skein_core::leader::LeaderState;
use skein_core::math::Vector;
use skein_core::structure::Candidate;
use skein_core::topology::TopologyMode;
use skein_core::vehicle::VehicleModel;
use skein_scenario::scenario::{BuiltModel, Scenario};

use crate::bus::Endpoint;
use crate::election::{Election, Timing, candidate, initial_claim};
use crate::vehicle::{SimVehicle, Vehicle};
use crate::wire::{self, ClockMsg, FORMAT_VERSION, Message, StateMsg, stage};

/// The most payloads a node takes after a tick's time before it computes
/// the tick.
pub const MAX_DRAIN_PER_TICK: usize = 10_000;

/// The clock of a real-time run: simulated seconds since the epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clock {
    /// UNIX time (s) of `t = 0`.
    pub epoch: f64,
    /// Simulated seconds per wall-clock second.
    pub speed: f64,
}

impl Clock {
    /// The time `t = speed · (wall − epoch)` now (negative before the epoch).
    pub fn now(&self) -> f64 {
        self.speed * (unix_now() - self.epoch)
    }

    /// The wall-clock wait until time `t` (zero once it has passed).
    pub fn until(&self, t: f64) -> Duration {
        let wall = (t / self.speed + self.epoch) - unix_now();
        if wall > 0.0 { Duration::from_secs_f64(wall.min(3600.0)) } else { Duration::ZERO }
    }
}

/// Writes `line` and a newline to stderr in one `write` (so that the
/// lines of many node processes sharing one pipe never interleave).
pub fn say(line: &str) {
    use std::io::Write;
    let mut s = String::with_capacity(line.len() + 1);
    s.push_str(line);
    s.push('\n');
    let _ = std::io::stderr().lock().write_all(s.as_bytes());
}

/// The UNIX time now (s).
pub fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// How a real-time node runs.
#[derive(Debug, Clone)]
pub struct RealtimeOptions {
    /// The swarm's name in key expressions.
    pub swarm: String,
    /// Control ticks per simulated second.
    pub rate: f64,
    /// The link lease of the transport (wall s): the election's claims
    /// are renewed every quarter of it ([`Timing::for_lease`]).
    pub lease: f64,
}

/// Checks that a scenario can fly in real time: point-mass agents (the
/// node's simulated vehicle is the double integrator) and a fixed
/// topology (a proximity graph would need every agent's position at every
/// instant).
pub fn check_realtime(scenario: &Scenario, built: &BuiltModel) -> Result<()> {
    if scenario.vehicle_models().contains(&VehicleModel::Quadrotor) {
        bail!(
            "{}: vehicle.model: a node flies its agent as a point mass (the double integrator); \
             quadrotors (docs/vehicles.md) fly in `skein run` and from Python, not yet on nodes",
            scenario.origin
        );
    }
    let proximity = match built {
        BuiltModel::D2(b) => matches!(b.model.topology.mode, TopologyMode::Proximity(_)),
        BuiltModel::D3(b) => matches!(b.model.topology.mode, TopologyMode::Proximity(_)),
    };
    if proximity {
        bail!(
            "{}: topology.mode: nodes need a fixed topology (a proximity graph switches on every agent's \
             exact position)",
            scenario.origin
        );
    }
    Ok(())
}

/// Checks a control rate (ticks per simulated second).
pub fn check_rate(what: &str, rate: f64) -> Result<()> {
    if !(rate.is_finite() && rate > 0.0 && rate <= 10_000.0) {
        bail!("{what} {rate}: expected a number of Hz in (0, 10000]");
    }
    Ok(())
}

/// Checks a clock speed.
pub fn check_speed(speed: f64) -> Result<()> {
    if !(speed.is_finite() && speed > 0.0 && speed <= 1000.0) {
        bail!("--speed {speed}: expected a number in (0, 1000] of simulated seconds per second");
    }
    Ok(())
}

/// Waits up to `timeout` for the coordinator's `start` on the clock key and
/// returns its epoch; other payloads that come meanwhile are kept in
/// `stash` for the run.
pub fn wait_for_start(
    endpoint: &mut dyn Endpoint,
    timeout: Duration,
    stash: &mut VecDeque<(String, Vec<u8>)>,
) -> Result<f64> {
    let until = Instant::now() + timeout;
    while let Some(left) = until.checked_duration_since(Instant::now()) {
        let Some((key, payload)) = endpoint.recv(left).map_err(|e| anyhow!("{e}"))? else { continue };
        match wire::decode(&key, &payload, 2) {
            Ok(Message::Clock(ClockMsg { command, epoch: Some(e), .. })) if command == "start" => return Ok(e),
            Ok(Message::Clock(_) | Message::Hello(_)) => {}
            _ => {
                if stash.len() < 4096 {
                    stash.push_back((key, payload));
                }
            }
        }
    }
    bail!("no start on the clock key within {timeout:?}")
}

/// The coordinator's start: the epoch `lead` seconds from now, published
/// three times on the clock key (every node is up: [`crate::launch::rendezvous`]).
pub fn publish_start(endpoint: &mut dyn Endpoint, swarm: &str, nodes: u32, lead: f64) -> Result<f64> {
    let epoch = unix_now() + lead;
    let msg = Message::Clock(ClockMsg { version: FORMAT_VERSION, command: "start".into(), nodes, epoch: Some(epoch) });
    for _ in 0..3 {
        endpoint.publish(&wire::clock_key(swarm), wire::encode(&msg)).map_err(|e| anyhow!("{e}"))?;
    }
    Ok(epoch)
}

/// What one agent's real-time run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AgentReport {
    /// Ticks computed.
    pub ticks: u64,
    /// Ticks computed more than one period (wall) after their time.
    pub missed: u64,
    /// Lateness of the tick computations (wall ms): median, 99th
    /// percentile and largest.
    pub late_ms: [f64; 3],
    /// Age `t − t_j` of the oldest state (a neighbour's or, for an AA, the
    /// leader's) the control used at a tick, in simulated seconds: the
    /// beacon interval plus the network's delay, in the units of the
    /// latency at which the simulator's radio sweep loses consensus
    /// (docs/communication.md). Median, 99th percentile and largest.
    pub state_age_s: [f64; 3],
    /// States published.
    pub published: u64,
    /// Payloads received.
    pub received: u64,
    /// Payloads rejected by the decoder.
    pub rejected: u64,
    /// Ticks the vehicle was held for lack of any usable message.
    pub held_ticks: u64,
    /// Times this agent became its alliance's AA by an election.
    pub elected: u64,
    /// The time the run ended (s).
    pub t_end: f64,
    /// Ended by a signal (it published its leaving message).
    pub left: bool,
}

impl AgentReport {
    /// A one-line summary.
    pub fn line(&self) -> String {
        format!(
            "{} ticks, {} missed, lateness p50 {:.3} ms p99 {:.3} ms max {:.3} ms, oldest state used p50 {:.3} s \
             p99 {:.3} s max {:.3} s, {} published, {} received ({} rejected), held {} ticks, elected {} times{}",
            self.ticks,
            self.missed,
            self.late_ms[0],
            self.late_ms[1],
            self.late_ms[2],
            self.state_age_s[0],
            self.state_age_s[1],
            self.state_age_s[2],
            self.published,
            self.received,
            self.rejected,
            self.held_ticks,
            self.elected,
            if self.left { ", left on a signal" } else { "" }
        )
    }
}

/// A message held from one sender: its state and send time.
#[derive(Debug, Clone, Copy)]
struct Heard<const D: usize> {
    x: Vector<D>,
    v: Vector<D>,
    sent: f64,
}

impl<const D: usize> Heard<D> {
    /// The position used at `t` by the hold rule.
    fn x_at(&self, hold: Hold, t: f64) -> Vector<D> {
        match hold {
            Hold::Zoh => self.x,
            Hold::Extrapolate => self.x + self.v * (t - self.sent),
        }
    }
}

/// A flag set by SIGTERM or SIGINT.
fn stop_flag() -> Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, flag.clone()).map_err(|e| anyhow!("installing the signal handler: {e}"))?;
    }
    Ok(flag)
}

/// Quantiles `[p50, p99, max]` of `v` (sorted in place).
fn quantiles(v: &mut [f64]) -> [f64; 3] {
    if v.is_empty() {
        return [0.0; 3];
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    [at(0.5), at(0.99), v[v.len() - 1]]
}

/// Runs agent `agent` (0-based) of the scenario in real time on
/// `endpoint` from `clock`'s epoch to the run's end, flying `vehicle`
/// (ready: connected and airborne, [`crate::autopilot::build_vehicle`]) or,
/// with `None`, its simulated vehicle at the scenario's initial state
/// (module docs). A vehicle of the other dimension is refused.
pub fn run_agent(
    built: BuiltModel,
    agent: usize,
    vehicle: Option<crate::autopilot::AgentVehicle>,
    endpoint: Box<dyn Endpoint>,
    clock: Clock,
    opts: &RealtimeOptions,
) -> Result<AgentReport> {
    match (built, vehicle) {
        (BuiltModel::D2(b), v @ (None | Some(crate::autopilot::AgentVehicle::D2(_)))) => {
            let vehicle = match v {
                Some(crate::autopilot::AgentVehicle::D2(v)) => v,
                _ => Box::new(SimVehicle::<2>::from_state(&b.y0, agent)),
            };
            agent_dim::<2>(b.model, &b.y0, b.settings.t_end, agent, endpoint, vehicle, clock, opts)
        }
        (BuiltModel::D3(b), v @ (None | Some(crate::autopilot::AgentVehicle::D3(_)))) => {
            let vehicle = match v {
                Some(crate::autopilot::AgentVehicle::D3(v)) => v,
                _ => Box::new(SimVehicle::<3>::from_state(&b.y0, agent)),
            };
            agent_dim::<3>(b.model, &b.y0, b.settings.t_end, agent, endpoint, vehicle, clock, opts)
        }
        _ => bail!("agent {}: the vehicle's dimension is not the scenario's", agent + 1),
    }
}

/// One agent's real-time loop in `D` dimensions from the scenario's
/// initial state `y0`, flying `vehicle`.
#[allow(clippy::too_many_arguments)]
pub fn agent_dim<const D: usize>(
    mut model: skein_core::Model<D>,
    y0: &[f64],
    t_end: f64,
    agent: usize,
    mut endpoint: Box<dyn Endpoint>,
    mut vehicle: Box<dyn Vehicle<D>>,
    clock: Clock,
    opts: &RealtimeOptions,
) -> Result<AgentReport> {
    let n = model.n();
    if agent >= n {
        bail!("agent {}: the scenario has agents 1..={n}", agent + 1);
    }
    let me = agent + 1;
    let stop = stop_flag()?;
    let comm = model.comm.clone();
    let hold = comm.as_ref().map_or(Hold::Zoh, |c| c.hold);
    let staleness = |tier: Tier| comm.as_ref().map_or(DEFAULT_STALENESS, |c| c.link(tier).staleness);
    let dt = 1.0 / opts.rate;
    let beacon_rate = comm
        .as_ref()
        .map(|c| [c.intra.rate, c.inter.rate].into_iter().filter(|r| r.is_finite()).fold(0.0, f64::max))
        .filter(|&r| r > 0.0)
        .unwrap_or(opts.rate);
    let beacon_dt = 1.0 / beacon_rate;

    // The election of this agent's alliance, from the scenario's AA.
    let a = model.structure.alliance_of(agent);
    let degree_of = |m: &skein_core::Model<D>, i: usize| {
        m.topology.neighbors(i).filter(|&j| m.structure.alliance_of(j) == m.structure.alliance_of(i)).count()
    };
    let aa0 = model.structure.alliances()[a].aa;
    let l0 = model.leader.state(0.0);
    let anchor0 = l0.x + model.structure.alliances()[a].offset;
    let members = model.structure.alliances()[a].members.clone();
    let timing = Timing::for_lease(opts.lease * clock.speed);
    let initial = initial_claim(
        aa0,
        &Vector::<D>::from_column_slice(&y0[aa0 * D..(aa0 + 1) * D]),
        &anchor0,
        degree_of(&model, aa0),
    );
    let mut election = Election::new(model.formation.takeover, timing, agent, a, members.iter().copied(), initial, 0.0);

    let mut held: Vec<Option<Heard<D>>> = vec![None; n];
    let mut gone = vec![false; n];
    let mut leader: Option<Heard<D>> = None;
    let mut report = AgentReport::default();
    let mut samples = TickSamples::default();
    let mut seq = 0u64;
    let mut next_beacon = 0.0;
    let mut holding = false;
    // The view `[x; v]` of every agent, which are fresh, and the election's
    // candidates: buffers kept across ticks.
    let mut y = vec![0.0; 2 * n * D];
    let mut fresh = vec![false; n];
    let mut view: Vec<Candidate> = Vec::with_capacity(members.len());
    let mut sensed: Vec<SensedAgent<D>> = Vec::with_capacity(n);
    let mut neighbors = Vec::with_capacity(n);
    // Agent `j` is gone (left, token vanished, stale): dropped at once.
    let forget = |j: usize, held: &mut [Option<Heard<D>>], gone: &mut [bool], election: &mut Election| {
        held[j] = None;
        if !gone[j] {
            gone[j] = true;
            election.gone(j);
        }
    };
    let log = |what: String| say(&format!("skein-node: agent-{me}: {what}"));

    let mut publish = |endpoint: &mut Box<dyn Endpoint>,
                       model: &skein_core::Model<D>,
                       k: u64,
                       s: u8,
                       t: f64,
                       x: &Vector<D>,
                       v: &Vector<D>|
     -> Result<()> {
        let tag = crate::lockstep::Tag::of(model, agent);
        let msg = Message::State(StateMsg {
            version: FORMAT_VERSION,
            id: me as u32,
            seq,
            step: k,
            stage: s,
            t,
            x: x.as_slice().to_vec(),
            v: v.as_slice().to_vec(),
            role: tag.role.to_string(),
            alliance: tag.alliance,
            slot: tag.slot,
        });
        seq += 1;
        endpoint.publish(&wire::key_of(&opts.swarm, &msg), wire::encode(&msg)).map_err(|e| anyhow!("{e}"))
    };

    let mut events: VecDeque<skein_core::events::Event<D>> = model.events.iter().cloned().collect();
    events.make_contiguous().sort_by(|a, b| a.t.total_cmp(&b.t));
    let last = (t_end * opts.rate).round() as u64;
    for k in 0..=last {
        let t = (k as f64 * dt).min(t_end);
        // Take what comes until the tick's time.
        let mut drained = 0;
        loop {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            let left = clock.until(t);
            let wait = if left.is_zero() { Duration::ZERO } else { left.min(Duration::from_millis(50)) };
            let got = endpoint.recv(wait).map_err(|e| anyhow!("agent-{me}: {e}"))?;
            match got {
                Some((key, payload)) => {
                    report.received += 1;
                    let now = clock.now();
                    match wire::decode(&key, &payload, D) {
                        Ok(Message::State(m)) if (m.id as usize) <= n && m.id as usize != me => {
                            let j = m.id as usize - 1;
                            if m.stage == stage::LEAVING {
                                forget(j, &mut held, &mut gone, &mut election);
                                log(format!("agent {} left at t = {now:.3}", m.id));
                            } else if m.stage == stage::BEACON && held[j].is_none_or(|h| m.t > h.sent) {
                                held[j] = Some(Heard {
                                    x: Vector::<D>::from_column_slice(&m.x),
                                    v: Vector::<D>::from_column_slice(&m.v),
                                    sent: m.t,
                                });
                                if gone[j] {
                                    gone[j] = false;
                                    election.back(j);
                                }
                            }
                        }
                        Ok(Message::Leader(m)) if leader.is_none_or(|h| m.t > h.sent) => {
                            leader = Some(Heard {
                                x: Vector::<D>::from_column_slice(&m.x),
                                v: Vector::<D>::from_column_slice(&m.v),
                                sent: m.t,
                            });
                        }
                        Ok(Message::Aa(m)) if m.alliance as usize == a + 1 => {
                            let _ = election.hear(now, &m);
                        }
                        Ok(Message::Clock(c)) if c.command == "stop" => {
                            log("stop on the clock key".into());
                            report.t_end = now;
                            return finish(report, samples);
                        }
                        Ok(_) => {}
                        Err(e) => {
                            report.rejected += 1;
                            if report.rejected <= 10 {
                                log(format!("rejected a message: {e}"));
                            }
                        }
                    }
                }
                None if left.is_zero() => break,
                None => {}
            }
            for name in endpoint.departures() {
                if let Some(j) = name.strip_prefix("agent-").and_then(|s| s.parse::<usize>().ok())
                    && (1..=n).contains(&j)
                    && j != me
                {
                    forget(j - 1, &mut held, &mut gone, &mut election);
                    log(format!("agent-{j}'s liveliness token is gone at t = {:.3}", clock.now()));
                }
            }
            // Late: what is queued is taken, up to a bound (a flood
            // cannot hold the tick).
            if left.is_zero() {
                drained += 1;
                if drained >= MAX_DRAIN_PER_TICK {
                    break;
                }
            }
        }
        // The scenario's events that are due: this agent's own failure
        // ends its node (the others see it leave); a formation change
        // applies to this node's model; another agent's failure is that
        // agent's node's to act out.
        let mut fails = false;
        while events.front().is_some_and(|e| e.t <= t) {
            let e = events.pop_front().expect("checked");
            match e.action {
                Action::Fail(i) if i == agent => fails = true,
                Action::Fail(_) => {}
                ref action => {
                    model.apply(t, action, &mut y, &mut Vec::new()).map_err(|e| anyhow!("agent-{me}: {e}"))?;
                }
            }
        }
        if stop.load(Ordering::Relaxed) || fails {
            // The last message says where the vehicle holds.
            vehicle.hold(t).map_err(|e| anyhow!("agent-{me}: {e}"))?;
            let state = vehicle.state(t).map_err(|e| anyhow!("agent-{me}: {e}"))?;
            let (x, v) = (Vector::<D>::from(state.position), Vector::<D>::from(state.velocity));
            publish(&mut endpoint, &model, k, stage::LEAVING, t, &x, &v)?;
            let why = if fails { "its scheduled failure ([[events]] fail)" } else { "a signal" };
            log(format!("leaving at t = {t:.3} on {why}; the vehicle holds"));
            report.left = true;
            report.t_end = t;
            return finish(report, samples);
        }
        let state = vehicle.state(t).map_err(|e| anyhow!("agent-{me}: {e}"))?;
        let (x_i, v_i) = (Vector::<D>::from(state.position), Vector::<D>::from(state.velocity));

        // The view: own state true, the others' as held, the stale dropped.
        for j in 0..n {
            if j != agent
                && let Some(h) = held[j]
                && t - h.sent >= staleness(model.tier_between(agent, j))
            {
                forget(j, &mut held, &mut gone, &mut election);
            }
            let (x, v) = match held[j] {
                _ if j == agent => (x_i, v_i),
                Some(h) => (h.x_at(hold, t), h.v),
                None => (Vector::<D>::zeros(), Vector::<D>::zeros()),
            };
            fresh[j] = j == agent || held[j].is_some();
            y[j * D..(j + 1) * D].copy_from_slice(x.as_slice());
            y[(n + j) * D..(n + j + 1) * D].copy_from_slice(v.as_slice());
        }
        let (xs, vs) = y.split_at(n * D);

        // The election: the members this node holds alive, by the rule.
        let l_plan = model.leader.state(t);
        let anchor = l_plan.x + model.structure.alliances()[a].offset;
        view.clear();
        view.extend(members.iter().filter(|&&j| fresh[j]).map(|&j| {
            candidate(j, &Vector::<D>::from_column_slice(&xs[j * D..(j + 1) * D]), &anchor, degree_of(&model, j))
        }));
        let decision = election.tick(t, &view);
        for m in &decision.announce {
            let msg = Message::Aa(m.clone());
            endpoint.publish(&wire::key_of(&opts.swarm, &msg), wire::encode(&msg)).map_err(|e| anyhow!("{e}"))?;
        }
        if decision.changed
            && let Some(new) = decision.aa
        {
            let old = model.structure.alliances()[a].aa;
            if new != old {
                model.structure.set_aa(new);
                log(format!("alliance {}: AA {} -> {} at t = {t:.3}", a + 1, old + 1, new + 1));
                if new == agent {
                    report.elected += 1;
                }
            }
        }

        // The inputs and the control.
        let frame = model.frame(&l_plan);
        sensed.clear();
        sensed.extend((0..n).filter(|&j| j != agent && fresh[j]).map(|j| SensedAgent {
            x: Vector::<D>::from_column_slice(&xs[j * D..(j + 1) * D]),
            alliance: model.structure.alliance_of(j),
        }));
        neighbors.clear();
        neighbors.extend(
            model
                .topology
                .neighbors(agent)
                .filter(|&j| fresh[j])
                .map(|j| model.neighbor_message(agent, j, xs, vs, frame)),
        );
        let leader_input = match leader {
            Some(h) if model.structure.is_aa(agent) && t - h.sent < staleness(Tier::Leader) => {
                let l = LeaderState { x: h.x_at(hold, t), v: h.v, u: l_plan.u };
                Some(LeaderMessage { anchor: model.anchor_of(agent, &l, model.frame(&l)), v: l.v })
            }
            _ => None,
        };
        let isolated = neighbors.is_empty() && leader_input.is_none() && t >= staleness(Tier::Intra);
        if isolated {
            if !holding {
                log(format!("t = {t:.3}: no neighbour and no leader message: the vehicle holds its position"));
                holding = true;
            }
            vehicle.hold(t).map_err(|e| anyhow!("agent-{me}: {e}"))?;
            report.held_ticks += 1;
        } else {
            if holding {
                log(format!("t = {t:.3}: messages again: the controller flies"));
                holding = false;
            }
            // The age of the oldest state the control uses.
            let of_neighbors = model.topology.neighbors(agent).filter_map(|j| held[j]).map(|h| t - h.sent);
            let of_leader = leader.filter(|_| leader_input.is_some()).map(|h| t - h.sent);
            samples.state_age_s.push(of_neighbors.chain(of_leader).fold(0.0, f64::max));
            let own = model.agent_state(agent, t, &y);
            let inputs = AgentInputs { own, sensed: &sensed, neighbors: &neighbors, leader: leader_input };
            let u = model.agent_control(agent, t, &inputs);
            let mut cmd = [0.0; D];
            cmd.copy_from_slice(u.as_slice());
            vehicle.command(t, cmd).map_err(|e| anyhow!("agent-{me}: {e}"))?;
        }
        if t >= next_beacon || k == last {
            publish(&mut endpoint, &model, k, stage::BEACON, t, &x_i, &v_i)?;
            report.published += 1;
            while next_beacon <= t {
                next_beacon += beacon_dt;
            }
        }
        let lateness = (clock.now() - t) / clock.speed;
        samples.late_ms.push(lateness * 1e3);
        if lateness > dt / clock.speed {
            report.missed += 1;
        }
        report.ticks += 1;
        report.t_end = t;
    }
    // The run ends in flight: the leaving message carries the state at
    // `t_end` (the recorder's last sample), and the vehicle holds after it.
    let state = vehicle.state(t_end).map_err(|e| anyhow!("agent-{me}: {e}"))?;
    let (x, v) = (Vector::<D>::from(state.position), Vector::<D>::from(state.velocity));
    publish(&mut endpoint, &model, last + 1, stage::LEAVING, t_end, &x, &v)?;
    vehicle.hold(t_end).map_err(|e| anyhow!("agent-{me}: {e}"))?;
    finish(report, samples)
}

/// What a run samples at each tick, for the report's quantiles.
#[derive(Debug, Default)]
struct TickSamples {
    /// Lateness of the tick computation (wall ms).
    late_ms: Vec<f64>,
    /// Age of the oldest state the control used (simulated s).
    state_age_s: Vec<f64>,
}

fn finish(mut report: AgentReport, mut samples: TickSamples) -> Result<AgentReport> {
    report.late_ms = quantiles(&mut samples.late_ms);
    report.state_age_s = quantiles(&mut samples.state_age_s);
    Ok(report)
}

/// An agent's newest `(x, v, t)` as the recorder holds it.
type Newest = (Vec<f64>, Vec<f64>, f64);

/// The recorder's integrator in real time: no integration, the swarm's
/// state as heard. A step to `t` waits for the clock to reach `t` (at
/// most one recording period `dt` at a time), taking every state that
/// comes, and the state at `t` is each agent's newest message
/// extrapolated to `t` (`x_j + v_j (t − t_j)`; an agent not heard yet
/// keeps its last value). Between steps the output is interpolated
/// linearly. The driver of skein-core then samples, measures and writes
/// exactly as for `skein run`.
///
/// The recorder follows the network's elections, not its own model's
/// ([`Integrator::take_reported`]): a node gone before the end of the
/// mission is reported failed, and its vehicle held where it was (as its
/// node, or its autopilot's failsafe, holds it). A node is gone when it
/// sends `leaving`, or when its liveliness token is lost and it then
/// stays silent for `grace` (two leases) or to the end of the mission: a
/// link that drops and comes back (its keep-alives lost on a lossy
/// radio) loses the token too, and the node flies on. While it is silent
/// its vehicle is held where it was when the token went. An agent whose
/// beacons say `aa` is reported its alliance's AA once the AA the
/// recorder follows is gone, silent since its token went, or says
/// `follower` (a claimant that stepped down). The model then
/// measures every AA error from the AA the swarm flies with, and the
/// summary's `takeovers` are the network's.
pub struct Feed {
    endpoint: Box<dyn Endpoint>,
    stash: VecDeque<(String, Vec<u8>)>,
    clock: Clock,
    n: usize,
    d: usize,
    dt: f64,
    t_end: f64,
    /// Each agent's newest state.
    held: Vec<Option<Newest>>,
    /// Agents gone before the end (reported failed).
    gone: Vec<bool>,
    /// Agents whose liveliness token was lost and who have sent nothing
    /// since: the time (`t`, clock seconds) the loss was seen.
    silent: Vec<Option<f64>>,
    /// How long (clock seconds) a node is silent after its token's loss
    /// before it is gone.
    grace: f64,
    /// Each alliance's AA as the recorder follows it (0-based agent), and
    /// whether its newest beacon still says `aa`.
    aa: Vec<(Option<usize>, bool)>,
    reported: Vec<Reported>,
    t: f64,
    t_prev: f64,
    y: Vec<f64>,
    y_prev: Vec<f64>,
    stats: Stats,
    /// Payloads the decoder rejected.
    pub rejected: u64,
}

impl Feed {
    /// The recorder of a swarm of `n` agents in `d` dimensions on
    /// `endpoint` (with the payloads `stash` already taken from it),
    /// stepping at most `dt` at a time on `clock` until `t_end`; `aas` is
    /// each alliance's AA at the start (0-based agents); `lease` is the
    /// links' lease (wall time).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        endpoint: Box<dyn Endpoint>,
        stash: VecDeque<(String, Vec<u8>)>,
        clock: Clock,
        n: usize,
        d: usize,
        dt: f64,
        t_end: f64,
        aas: &[usize],
        lease: Duration,
    ) -> Self {
        let len = 2 * n * d;
        Self {
            endpoint,
            stash,
            clock,
            n,
            d,
            dt,
            t_end,
            held: vec![None; n],
            gone: vec![false; n],
            silent: vec![None; n],
            grace: 2.0 * lease.as_secs_f64() * clock.speed,
            aa: aas.iter().map(|&i| (Some(i), true)).collect(),
            reported: Vec::new(),
            t: 0.0,
            t_prev: 0.0,
            y: vec![0.0; len],
            y_prev: vec![0.0; len],
            stats: Stats::default(),
            rejected: 0,
        }
    }

    /// Takes one payload.
    fn take(&mut self, key: &str, payload: &[u8]) {
        match wire::decode(key, payload, self.d) {
            Ok(Message::State(m)) if (1..=self.n).contains(&(m.id as usize)) => {
                let i = m.id as usize - 1;
                if self.gone[i] {
                    return;
                }
                if self.silent[i].is_some_and(|since| m.t > since) {
                    // Its token went, but it speaks again: the link came back.
                    self.silent[i] = None;
                    eprintln!("skein-node: recorder: agent-{} speaks again at t = {:.3}", i + 1, m.t);
                }
                match m.stage {
                    stage::BEACON => self.follow_role(i, &m),
                    stage::LEAVING if m.t < self.t_end => {
                        // It left before the end: its message holds the held state.
                        self.held[i] = Some((m.x, m.v, m.t));
                        self.leave(i);
                        return;
                    }
                    stage::LEAVING => {}
                    _ => return,
                }
                let slot = &mut self.held[i];
                if slot.as_ref().is_none_or(|h| m.t >= h.2) {
                    *slot = Some((m.x, m.v, m.t));
                }
            }
            Ok(_) => {}
            Err(e) => {
                self.rejected += 1;
                if self.rejected <= 10 {
                    eprintln!("skein-node: recorder: rejected a message: {e}");
                }
            }
        }
    }

    /// Follows the role agent `i`'s beacon `m` says (struct docs).
    fn follow_role(&mut self, i: usize, m: &StateMsg) {
        let Some(a) = (m.alliance as usize).checked_sub(1).filter(|&a| a < self.aa.len()) else { return };
        let (aa, still) = self.aa[a];
        match m.role.as_str() {
            "aa" if aa == Some(i) => self.aa[a].1 = true,
            "aa" if aa.is_none_or(|k| self.gone[k] || self.silent[k].is_some() || !still) => {
                self.aa[a] = (Some(i), true);
                self.reported.push(Reported::Appoint(i));
            }
            "follower" if aa == Some(i) => self.aa[a].1 = false,
            _ => {}
        }
    }

    /// Agent `i` is gone: reported failed, its vehicle held where it was.
    fn leave(&mut self, i: usize) {
        self.gone[i] = true;
        self.reported.push(Reported::Fail(i));
        if self.silent[i].take().is_none() {
            self.hold(i, self.clock.now().min(self.t_end));
        }
    }

    /// Agent `i`'s vehicle held from `now` where its newest state puts it.
    fn hold(&mut self, i: usize, now: f64) {
        if let Some((x, v, sent)) = &mut self.held[i] {
            for (x, v) in x.iter_mut().zip(v.iter_mut()) {
                *x += *v * (now - *sent).max(0.0);
                *v = 0.0;
            }
            *sent = now;
        }
    }

    /// Takes the departures the transport saw (liveliness tokens lost)
    /// before the end of the mission, and reports gone the nodes silent
    /// since for `grace`, or to the end once the step to `t` ends within
    /// `dt` of it (what a step reports applies when the next one starts,
    /// so the last sample shows it).
    fn take_departures(&mut self, t: f64) {
        for name in self.endpoint.departures() {
            let id = name.strip_prefix("agent-").and_then(|s| s.parse::<usize>().ok());
            let now = self.clock.now();
            if let Some(i) = id.and_then(|j| j.checked_sub(1)).filter(|&i| i < self.n)
                && !self.gone[i]
                && self.silent[i].is_none()
                && now < self.t_end
            {
                self.silent[i] = Some(now);
                self.hold(i, now);
                eprintln!(
                    "skein-node: recorder: agent-{}'s liveliness token is lost at t = {now:.3}: \
                     gone unless it speaks within {:.3}",
                    i + 1,
                    self.grace
                );
            }
        }
        let last = t >= self.t_end - self.dt * (1.0 + 1e-9);
        for i in 0..self.n {
            if self.silent[i].is_some_and(|since| last || t - since >= self.grace) {
                self.leave(i);
            }
        }
    }

    /// Waits until the clock reaches `t`, taking every payload.
    fn wait_until(&mut self, t: f64) -> Result<(), String> {
        while let Some((k, p)) = self.stash.pop_front() {
            self.take(&k, &p);
        }
        loop {
            let left = self.clock.until(t);
            match self.endpoint.recv(left).map_err(|e| e.to_string())? {
                Some((k, p)) => self.take(&k, &p),
                None if left.is_zero() => break,
                None => {}
            }
            if left.is_zero() {
                // Drain what is queued, bounded.
                for _ in 0..100_000 {
                    match self.endpoint.recv(Duration::ZERO).map_err(|e| e.to_string())? {
                        Some((k, p)) => self.take(&k, &p),
                        None => break,
                    }
                }
                break;
            }
        }
        self.take_departures(t);
        Ok(())
    }
}

impl Integrator for Feed {
    fn name(&self) -> &'static str {
        "real-time"
    }

    fn reset(&mut self, _sys: &dyn OdeSystem, t: f64, y: &[f64]) {
        self.y.copy_from_slice(y);
        self.y_prev.copy_from_slice(y);
        self.t = t;
        self.t_prev = t;
    }

    fn step(&mut self, _sys: &dyn OdeSystem, t_stop: f64) -> Result<(), IntegrateError> {
        let t = self.t;
        if t_stop <= t || t_stop.is_nan() {
            return Ok(());
        }
        let mut t_next = (t + self.dt).min(t_stop);
        if t_stop - t_next < 1e-9 * self.dt {
            t_next = t_stop;
        }
        if let Err(e) = self.wait_until(t_next) {
            eprintln!("skein-node: recorder: {e}");
            return Err(IntegrateError::StepTooSmall { t, h: f64::NAN, h_min: f64::NAN });
        }
        std::mem::swap(&mut self.y_prev, &mut self.y);
        self.y.copy_from_slice(&self.y_prev);
        let (n, d) = (self.n, self.d);
        for (j, h) in self.held.iter().enumerate() {
            if let Some((x, v, sent)) = h {
                for c in 0..d {
                    self.y[j * d + c] = x[c] + v[c] * (t_next - sent);
                    self.y[(n + j) * d + c] = v[c];
                }
            }
        }
        self.t_prev = t;
        self.t = t_next;
        self.stats.steps_accepted += 1;
        Ok(())
    }

    fn redo(&mut self, _sys: &dyn OdeSystem, t_new: f64) -> Result<(), IntegrateError> {
        if t_new.is_nan() || t_new <= self.t_prev || t_new >= self.t {
            return Ok(());
        }
        let mut y = vec![0.0; self.y.len()];
        self.interpolate(t_new, &mut y);
        self.y = y;
        self.t = t_new;
        Ok(())
    }

    fn t(&self) -> f64 {
        self.t
    }

    fn t_prev(&self) -> f64 {
        self.t_prev
    }

    fn y(&self) -> &[f64] {
        &self.y
    }

    /// Linear between the last two states.
    fn interpolate(&self, t: f64, out: &mut [f64]) {
        let h = self.t - self.t_prev;
        if h <= 0.0 || t >= self.t {
            out.copy_from_slice(&self.y);
            return;
        }
        let w = ((t - self.t_prev) / h).clamp(0.0, 1.0);
        for ((o, a), b) in out.iter_mut().zip(&self.y_prev).zip(&self.y) {
            *o = a + w * (b - a);
        }
    }

    fn interpolate_range(&self, t: f64, range: std::ops::Range<usize>, out: &mut [f64]) {
        let h = self.t - self.t_prev;
        let w = if h <= 0.0 || t >= self.t { 1.0 } else { ((t - self.t_prev) / h).clamp(0.0, 1.0) };
        for ((o, a), b) in out.iter_mut().zip(&self.y_prev[range.clone()]).zip(&self.y[range]) {
            *o = a + w * (b - a);
        }
    }

    fn stats(&self) -> Stats {
        self.stats
    }

    fn workspace_bytes(&self) -> usize {
        8 * 2 * self.y.len()
    }

    fn take_reported(&mut self, out: &mut Vec<Reported>) {
        out.append(&mut self.reported);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::TransportError;
    use std::sync::Mutex;

    /// The payloads to hand back, and the names whose tokens were lost.
    type Script = (VecDeque<(String, Vec<u8>)>, Vec<String>);

    /// An endpoint whose payloads and lost tokens the test hands in.
    #[derive(Clone, Default)]
    struct Scripted(Arc<Mutex<Script>>);

    impl Endpoint for Scripted {
        fn publish(&mut self, _key: &str, _payload: Vec<u8>) -> Result<(), TransportError> {
            Ok(())
        }

        fn recv(&mut self, timeout: Duration) -> Result<Option<(String, Vec<u8>)>, TransportError> {
            let next = self.0.lock().unwrap().0.pop_front();
            if next.is_none() {
                std::thread::sleep(timeout.min(Duration::from_micros(200)));
            }
            Ok(next)
        }

        fn departures(&mut self) -> Vec<String> {
            std::mem::take(&mut self.0.lock().unwrap().1)
        }
    }

    fn beacon(id: u32, t: f64, role: &str) -> (String, Vec<u8>) {
        let msg = Message::State(StateMsg {
            version: FORMAT_VERSION,
            id,
            seq: (t * 1e3) as u64,
            step: 0,
            stage: stage::BEACON,
            t,
            x: vec![f64::from(id), 0.0],
            v: vec![1.0, 0.0],
            role: role.into(),
            alliance: 1,
            slot: None,
        });
        (wire::key_of("s", &msg), wire::encode(&msg))
    }

    /// A node whose token is lost but which speaks again is not gone; one
    /// that stays silent for the grace (two leases) is, once, held where
    /// it was when the token went; a member's `aa` beacon is followed at
    /// once while the AA is silent.
    #[test]
    fn a_lost_token_is_a_failure_only_when_the_node_stays_silent() {
        let bus = Scripted::default();
        // 1000 simulated seconds per wall second; a 1 ms lease: 2 s of grace.
        let clock = Clock { epoch: unix_now(), speed: 1000.0 };
        let mut feed = Feed::new(
            Box::new(bus.clone()),
            VecDeque::from([beacon(1, 0.0, "aa"), beacon(2, 0.0, "follower")]),
            clock,
            2,
            2,
            0.1,
            1e6,
            &[0],
            Duration::from_millis(1),
        );
        let mut reported = Vec::new();
        feed.wait_until(0.5).unwrap();
        bus.0.lock().unwrap().1.push("agent-1".into());
        feed.wait_until(1.0).unwrap();
        assert!(feed.silent[0].is_some() && !feed.gone[0]);
        assert_eq!(feed.held[0].as_ref().unwrap().1, vec![0.0, 0.0], "held while silent");
        // It speaks again within the grace: back, never reported.
        let back = clock.now() + 0.5;
        bus.0.lock().unwrap().0.push_back(beacon(1, back, "aa"));
        feed.wait_until(back + 4.0).unwrap();
        feed.take_reported(&mut reported);
        assert!(reported.is_empty() && feed.silent[0].is_none() && !feed.gone[0], "{reported:?}");
        // Lost again and silent: agent 2's claim is followed at once, and
        // agent 1 is gone after the grace, once.
        bus.0.lock().unwrap().1.push("agent-1".into());
        feed.wait_until(back + 4.5).unwrap();
        let lost = feed.silent[0].expect("silent");
        let (x_lost, _, _) = feed.held[0].clone().unwrap();
        bus.0.lock().unwrap().0.push_back(beacon(2, clock.now() + 0.1, "aa"));
        feed.wait_until(lost + 1.0).unwrap();
        feed.take_reported(&mut reported);
        assert_eq!(reported, vec![Reported::Appoint(1)]);
        feed.wait_until(lost + 2.5).unwrap();
        feed.wait_until(lost + 5.0).unwrap();
        feed.take_reported(&mut reported);
        assert_eq!(reported, vec![Reported::Appoint(1), Reported::Fail(0)]);
        assert!(feed.gone[0]);
        assert_eq!(feed.held[0].as_ref().unwrap().0, x_lost, "held where it was when the token went");
    }

    /// A node silent since its token went is reported gone by the step
    /// that ends within `dt` of the end (applied when the last step
    /// starts, so the last sample shows it), however long the grace.
    #[test]
    fn a_node_silent_to_the_end_is_gone_in_the_last_sample() {
        let bus = Scripted::default();
        let clock = Clock { epoch: unix_now(), speed: 100.0 };
        // A 10 s lease: 2000 s of grace, longer than the mission.
        let lease = Duration::from_secs(10);
        let stash = VecDeque::from([beacon(1, 0.0, "aa"), beacon(2, 0.0, "follower")]);
        let mut feed = Feed::new(Box::new(bus.clone()), stash, clock, 2, 2, 0.1, 50.0, &[0], lease);
        let mut reported = Vec::new();
        feed.wait_until(0.5).unwrap();
        bus.0.lock().unwrap().1.push("agent-2".into());
        feed.wait_until(40.0).unwrap();
        feed.take_reported(&mut reported);
        assert!(reported.is_empty() && feed.silent[1].is_some(), "{reported:?}");
        feed.wait_until(49.95).unwrap();
        feed.take_reported(&mut reported);
        assert_eq!(reported, vec![Reported::Fail(1)]);
    }
}
