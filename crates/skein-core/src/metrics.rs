//! # Metrics
//!
//! What a run is judged by, at each output sample (the columns of
//! `metrics.csv`) and over the whole run:
//!
//! ```text
//! max_velocity_error  = max_i |v_i − v_l|
//! aa_position_error   = max over alliances of |x_AA − (x_l + c_a)|
//! min_pair_distance   = min_{i<j} |x_i − x_j|            (Euclidean)
//! min_obstacle_clearance = min_{i, o} |x_i − c_o| − r_crit,o
//! ```
//!
//! and the energy `J` and its parts ([`crate::energy`]).

use crate::energy::Energy;
use crate::math::vector_at;
use crate::model::Model;

/// The metrics at one output time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleMetrics {
    /// Time.
    pub t: f64,
    /// `J` and its parts.
    pub energy: Energy,
    /// `max_i |v_i − v_l|`.
    pub max_velocity_error: f64,
    /// `max_a |x_AA(a) − (x_l + c_a)|`.
    pub aa_position_error: f64,
    /// Smallest Euclidean distance over all pairs (infinity for one agent).
    pub min_pair_distance: f64,
    /// Smallest clearance to an obstacle's critical ring (infinity with none).
    pub min_obstacle_clearance: f64,
}

impl<const D: usize> Model<D> {
    /// The metrics at time `t`, state `y`.
    pub fn sample_metrics(&self, t: f64, y: &[f64]) -> SampleMetrics {
        let n = self.n();
        let l = self.leader.state(t);
        let mut max_velocity_error: f64 = 0.0;
        let mut min_d2 = f64::INFINITY;
        let mut min_obstacle_clearance = f64::INFINITY;
        let x = &y[..n * D];
        for i in 0..n {
            let xi = vector_at::<D>(y, i);
            max_velocity_error = max_velocity_error.max((self.velocity(y, i) - l.v).norm());
            min_obstacle_clearance = min_obstacle_clearance.min(self.obstacles.clearance(&xi));
        }
        self.for_each_pair_in_range(x, |_, _, d2| min_d2 = min_d2.min(d2));
        if min_d2.is_infinite() {
            // No pair within range: the closest pair is farther; find it by all pairs.
            for i in 0..n {
                let xi = vector_at::<D>(y, i);
                for j in i + 1..n {
                    min_d2 = min_d2.min((vector_at::<D>(y, j) - xi).norm_squared());
                }
            }
        }
        let aa_position_error = self
            .structure
            .alliances()
            .iter()
            .map(|a| (self.position(y, a.aa) - (l.x + a.offset)).norm())
            .fold(0.0, f64::max);
        SampleMetrics {
            t,
            energy: self.energy(t, y),
            max_velocity_error,
            aa_position_error,
            min_pair_distance: min_d2.sqrt(),
            min_obstacle_clearance,
        }
    }
}

/// Run-wide figures folded from the samples in time order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunMetrics {
    /// `J` at the first sample.
    pub energy_initial: f64,
    /// `J` at the last sample.
    pub energy_final: f64,
    /// `max_n (J(t_{n+1}) − J(t_n))` over the output grid, 0 if J never rises.
    pub energy_max_increase: f64,
    /// Smallest pair distance over all samples.
    pub min_pair_distance: f64,
    /// Smallest obstacle clearance over all samples.
    pub min_obstacle_clearance: f64,
    /// The last sample's metrics.
    pub last: Option<SampleMetrics>,
    /// Samples folded.
    pub samples: u64,
}

impl Default for RunMetrics {
    fn default() -> Self {
        Self {
            energy_initial: f64::NAN,
            energy_final: f64::NAN,
            energy_max_increase: 0.0,
            min_pair_distance: f64::INFINITY,
            min_obstacle_clearance: f64::INFINITY,
            last: None,
            samples: 0,
        }
    }
}

impl RunMetrics {
    /// Folds in the next sample.
    pub fn add(&mut self, m: &SampleMetrics) {
        match self.last {
            None => self.energy_initial = m.energy.j,
            Some(prev) => self.energy_max_increase = self.energy_max_increase.max(m.energy.j - prev.energy.j),
        }
        self.energy_final = m.energy.j;
        self.min_pair_distance = self.min_pair_distance.min(m.min_pair_distance);
        self.min_obstacle_clearance = self.min_obstacle_clearance.min(m.min_obstacle_clearance);
        self.last = Some(*m);
        self.samples += 1;
    }
}
