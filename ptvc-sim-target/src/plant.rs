//! The software robot: the same model as the controller's, with the *true* parameters,
//! integrated with RK4 at a multiple of the control rate, its actuators saturating at the true
//! (possibly velocity dependent) limits.

use nalgebra::SVector;
use ptvc_core::limits::TorqueLimits;
use ptvc_core::linalg::solve_spd;
use ptvc_core::robot::Robot;

/// The simulated robot.
#[derive(Clone, Debug)]
pub struct Plant<R, const N: usize> {
    /// The true robot.
    pub robot: R,
    /// The true actuator limits.
    pub limits: TorqueLimits<f64, N>,
    /// Joint positions (rad).
    pub q: SVector<f64, N>,
    /// Joint velocities (rad/s).
    pub qd: SVector<f64, N>,
    /// Simulated time (s).
    pub time: f64,
    /// Torque commanded by the controller, held over the control period (N m).
    pub command: SVector<f64, N>,
    /// RK4 steps per advance call of one control period.
    pub substeps: usize,
    /// External joint torque, e.g. Jᵀ F of a force on the tool, held like the command (N m).
    pub external: SVector<f64, N>,
}

impl<R: Robot<f64, N>, const N: usize> Plant<R, N> {
    /// A plant at rest at `q`.
    pub fn new(robot: R, limits: TorqueLimits<f64, N>, q: SVector<f64, N>, substeps: usize) -> Self {
        Plant {
            robot,
            limits,
            q,
            qd: SVector::zeros(),
            time: 0.0,
            command: SVector::zeros(),
            substeps: substeps.max(1),
            external: SVector::zeros(),
        }
    }

    /// The torque the actuators deliver for the held command at velocity `qd`: the command
    /// saturated at the true limits.
    pub fn applied(&self, qd: &SVector<f64, N>) -> SVector<f64, N> {
        let (lo, hi) = self.limits.at(qd);
        SVector::from_fn(|i, _| self.command[i].max(lo[i]).min(hi[i]))
    }

    fn acceleration(&self, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> SVector<f64, N> {
        let d = self.robot.dynamics(q, qd);
        solve_spd(&d.mass, &(self.applied(qd) + self.external - d.bias)).unwrap_or_else(SVector::zeros)
    }

    /// Advances by `dt` with `substeps` classic RK4 steps (the command held).
    pub fn advance(&mut self, dt: f64) {
        let h = dt / self.substeps as f64;
        for _ in 0..self.substeps {
            let (q, v) = (self.q, self.qd);
            let k1v = self.acceleration(&q, &v);
            let k1q = v;
            let k2v = self.acceleration(&(q + k1q * (h / 2.0)), &(v + k1v * (h / 2.0)));
            let k2q = v + k1v * (h / 2.0);
            let k3v = self.acceleration(&(q + k2q * (h / 2.0)), &(v + k2v * (h / 2.0)));
            let k3q = v + k2v * (h / 2.0);
            let k4v = self.acceleration(&(q + k3q * h), &(v + k3v * h));
            let k4q = v + k3v * h;
            self.q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0);
            self.qd += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
        }
        self.time += dt;
    }
}
