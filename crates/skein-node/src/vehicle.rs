//! # Vehicles: what a node flies
//!
//! A node's controller computes an acceleration for its own agent
//! (docs/model.md §Control law); a [`Vehicle`] is what carries it out and
//! reports where the agent is. The back ends are a simulated double
//! integrator (the default, the model's own vehicle) and an autopilot
//! reached over MAVLink. Every quantity is in the swarm frame of the
//! scenario: east-north-up, metres, seconds, with the scenario's
//! dimension `D` (2 or 3; a 2-D swarm flies at a constant altitude).

/// A vehicle back end failed: no state, or a command it could not send.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("vehicle: {0}")]
pub struct VehicleError(pub String);

/// The position and velocity of one vehicle in the swarm frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState<const D: usize> {
    /// Position `q_i` (m).
    pub position: [f64; D],
    /// Velocity `p_i` (m/s).
    pub velocity: [f64; D],
}

/// One agent's vehicle, as its node sees it.
///
/// The node calls [`Vehicle::state`] at every control tick, computes the
/// control `u_i` from it and its neighbours' messages, and hands `u_i` to
/// [`Vehicle::command`], which holds it until the next command. Times are
/// the node's clock in scenario seconds.
pub trait Vehicle<const D: usize>: Send {
    /// The vehicle's state at time `t`.
    fn state(&mut self, t: f64) -> Result<VehicleState<D>, VehicleError>;

    /// Commands the acceleration `u` (m/s²) from time `t` on.
    fn command(&mut self, t: f64, u: [f64; D]) -> Result<(), VehicleError>;

    /// Holds the vehicle at its current position (a hover) from time `t`
    /// on, until the next [`Vehicle::command`]; calling it again is
    /// harmless.
    fn hold(&mut self, t: f64) -> Result<(), VehicleError>;
}

/// The simulated vehicle: the model's double integrator `ẋ = v, v̇ = u`,
/// integrated exactly under a command held between calls
/// (`x += v h + u h²/2`, `v += u h`). A hold stops it where it is.
#[derive(Debug, Clone, PartialEq)]
pub struct SimVehicle<const D: usize> {
    x: [f64; D],
    v: [f64; D],
    u: [f64; D],
    t: f64,
}

impl<const D: usize> SimVehicle<D> {
    /// At rest-or-moving state `(x, v)` at `t = 0`.
    pub fn new(x: [f64; D], v: [f64; D]) -> Self {
        Self { x, v, u: [0.0; D], t: 0.0 }
    }

    /// Agent `i`'s vehicle at the initial state `y0 = [x; v]` of a swarm.
    pub fn from_state(y0: &[f64], i: usize) -> Self {
        let n = y0.len() / (2 * D);
        let (mut x, mut v) = ([0.0; D], [0.0; D]);
        x.copy_from_slice(&y0[i * D..(i + 1) * D]);
        v.copy_from_slice(&y0[(n + i) * D..(n + i + 1) * D]);
        Self::new(x, v)
    }

    /// Moves the state on to `t` under the held command.
    fn advance(&mut self, t: f64) {
        let h = t - self.t;
        if h > 0.0 {
            for c in 0..D {
                self.x[c] += self.v[c] * h + 0.5 * self.u[c] * h * h;
                self.v[c] += self.u[c] * h;
            }
            self.t = t;
        }
    }
}

impl<const D: usize> Vehicle<D> for SimVehicle<D> {
    fn state(&mut self, t: f64) -> Result<VehicleState<D>, VehicleError> {
        self.advance(t);
        Ok(VehicleState { position: self.x, velocity: self.v })
    }

    fn command(&mut self, t: f64, u: [f64; D]) -> Result<(), VehicleError> {
        if u.iter().any(|c| !c.is_finite()) {
            return Err(VehicleError(format!("command {u:?} at t = {t}: not finite")));
        }
        self.advance(t);
        self.u = u;
        Ok(())
    }

    fn hold(&mut self, t: f64) -> Result<(), VehicleError> {
        self.advance(t);
        self.v = [0.0; D];
        self.u = [0.0; D];
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_simulated_vehicle_integrates_a_held_command_exactly() {
        let mut s = SimVehicle::<2>::new([1.0, 2.0], [0.5, 0.0]);
        s.command(0.0, [2.0, -1.0]).unwrap();
        let st = s.state(0.4).unwrap();
        // x = x0 + v0 t + u t²/2, v = v0 + u t.
        let close = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12;
        assert!(close(st.position, [1.36, 1.92]), "{:?}", st.position);
        assert!(close(st.velocity, [1.3, -0.4]), "{:?}", st.velocity);
        s.hold(0.4).unwrap();
        let held = s.state(10.0).unwrap();
        assert_eq!(held.position, st.position);
        assert_eq!(held.velocity, [0.0, 0.0]);
        assert!(s.command(10.0, [f64::NAN, 0.0]).is_err());
    }
}
