//! Online adaptation of the model's dynamic parameters (not in the paper): the tracker learns
//! the true arm's masses, first moments and inertias — a payload at the tool among them — on
//! the way, and uses them in the computed torque (36) and the σ̈ bounds (47), so that the
//! admissible set the law works with approaches the true robot's.
//!
//! The dynamics (24) are linear in the parameters θ ([`Parameters`]). In momentum form,
//! p = M(q) q̇ and ṗ = τ + Cᵀ(q, q̇) q̇ − G(q), both sides are linear in θ through the
//! momentum regressor ([`MomentumRegressor`]: p = Y_p θ, Cᵀq̇ − G = Y_d θ), and no q̈ is
//! needed. Over one period, with the torque τ_k held from sample k to k + 1,
//!
//!   u_k θ = τ_k,  u_k = (Y_p,k+1 − Y_p,k)/Δt − (Y_d,k + Y_d,k+1)/2   (the trapezoid rule),
//!
//! and both sides pass through the same second-order low-pass filter (λ/(s + λ))² (the
//! difference quotient of a noisy q̇ is only usable filtered). A filter is linear and starts at
//! zero on both sides, so the filtered relation holds from the first sample on. The estimate
//! is a recursive least-squares fit of θ to it, one joint's row per [`STRIDE`] ticks in turn:
//!
//! - **prior**: θ starts at the model's values with a standard deviation of
//!   [`AdaptationConfig::prior`] × its scale; a row's residual is weighted by a noise of
//!   [`AdaptationConfig::torque_noise`] × the joint's torque range;
//! - **forgetting** with the time constant [`AdaptationConfig::memory`], so that a changed
//!   load is learnt again, and never above the prior's covariance (the trace is bounded:
//!   without excitation the estimator does not wind up);
//! - **excitation**: a row that tells less than a thousandth of its noise about θ
//!   (φᵀPφ < 10⁻³) is skipped, and the model takes the estimate only after the filter's
//!   settling time 5/λ, or at rest once the holding torque is known to within the noise of
//!   a row ([`Estimator::note_holding`]);
//! - **validation**: the estimate replaces the model only as far as it explains the measured
//!   torque better than the model does on the same rows ([`Estimator::trust`]), so an
//!   estimate led astray by noise, delay or an effect outside the model is not used;
//! - **projection** of the least-squares estimate into [`AdaptationConfig::range`] of the
//!   model's values (a mass, [`Parameters::masses`], never below `range[0]` times the
//!   model's), and of the estimate used into the parameters the model can represent with M
//!   positive definite ([`Robot::project_parameters`]).
//!
//! Work: in the tick, every [`STRIDE`]-th one the regressor and 4·N·P filter updates, the
//! others add the torque to a sum; between ticks ([`Estimator::fit_pending`], called by
//! [`crate::Tracker::background`]) one rank-one update of the P × P covariance per sample
//! (P ≤ [`MAX_PARAMETERS`]). No allocation, no panic.

use crate::robot::{JointVector, MomentumRegressor, Parameters, Robot, MAX_PARAMETERS};
use crate::scalar::Real;
use nalgebra::{SMatrix, SVector};

/// Ticks per sample of the estimator: at a 1 kHz tick it samples at 250 Hz, forty times the
/// filter's 6.4 Hz (λ = 40 rad/s), and its cost is spread over the stride.
pub const STRIDE: usize = 4;

/// Which parameters are adapted.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Adaptation {
    /// The model as given (the paper's law).
    Off,
    /// The last link's parameters only: what a payload at the tool changes.
    Payload,
    /// Every parameter the model exposes.
    Full,
}

/// Settings of the estimator.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AdaptationConfig<T> {
    /// What is adapted.
    pub mode: Adaptation,
    /// Bandwidth λ (1/s) of the filter on both sides of the momentum relation.
    pub filter_bandwidth: T,
    /// Forgetting time constant (s): data older than this weigh less than 1/e.
    pub memory: T,
    /// Standard deviation of the model's error, per parameter, as a fraction of its scale.
    pub prior: T,
    /// Standard deviation of a filtered row's residual, as a fraction of the joint's torque
    /// range (what the estimator cannot explain: sensor noise, unmodelled friction).
    pub torque_noise: T,
    /// The estimate of θ_j stays within θ̂_j ∈ θ_j + (k − 1) scale_j for k ∈ `range`, and a
    /// mass ([`Parameters::masses`]) at least `range[0]` θ_j.
    pub range: [T; 2],
}

impl<T: Real> AdaptationConfig<T> {
    /// Off, with the defaults used when it is turned on: λ = 40 rad/s per stage (the two
    /// stages pass ≈ 26 rad/s, three times the position loop's ω0 = 8 rad/s, so the estimate
    /// follows the motion the loop makes; the second stage keeps the q̇ noise it passes
    /// bounded), a memory of 2 s, a prior of 50% of each parameter's scale, a residual of 3%
    /// of the torque range, and a range of ¼ to 4 times the model.
    pub fn off() -> Self {
        AdaptationConfig {
            mode: Adaptation::Off,
            filter_bandwidth: T::of(40.0),
            memory: T::of(2.0),
            prior: T::of(0.5),
            torque_noise: T::of(0.03),
            range: [T::of(0.25), T::of(4.0)],
        }
    }

    /// True when the settings are usable (positive, finite, a non-empty range around 1).
    pub fn is_valid(&self) -> bool {
        let pos = |x: T| x.finite() && x > T::zero();
        pos(self.filter_bandwidth)
            && pos(self.memory)
            && pos(self.prior)
            && pos(self.torque_noise)
            && self.range[0].finite()
            && self.range[1].finite()
            && self.range[0] <= T::one()
            && self.range[1] >= T::one()
    }
}

/// The recursive least-squares estimator of θ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimator<T: Real, const N: usize> {
    config: AdaptationConfig<T>,
    /// The model's parameters (the prior mean).
    nominal: Parameters<T>,
    /// The least-squares estimate, unconstrained (clipping the recursion's own state would
    /// leave its covariance describing another estimate: it then drives into the bounds).
    least_squares: Parameters<T>,
    /// The estimate projected into the range and onto consistent parameters: θ̂.
    projected: Parameters<T>,
    /// Covariance of x = (θ − θ_model) / scale.
    covariance: SMatrix<T, MAX_PARAMETERS, MAX_PARAMETERS>,
    /// Its trace at the start (the bound of the forgetting).
    prior_trace: T,
    /// Regressor at the previous sample, for the difference quotient.
    previous: Option<MomentumRegressor<T, N>>,
    /// Σ of the torques applied since the previous sample, and how many.
    torque_sum: JointVector<T, N>,
    torques: usize,
    /// Position of this tick in the stride ([`STRIDE`]).
    phase: usize,
    /// The last [`Estimator::fit_pending`] fitted a row.
    fitted: bool,
    /// A filtered sample waits for its row's fit, with the torque range and the stride of
    /// its tick.
    pending: bool,
    pending_range: JointVector<T, N>,
    pending_step: T,
    /// u (N × P) and τ through the first stage of the filter, then through both.
    stage: SMatrix<T, N, MAX_PARAMETERS>,
    stage_torque: JointVector<T, N>,
    filtered: SMatrix<T, N, MAX_PARAMETERS>,
    filtered_torque: JointVector<T, N>,
    /// Filtered samples since the estimator was made, saturating. A restart of the filter
    /// does not reset it: the filtered relation holds again from the restart's zero state,
    /// and what the estimate has learnt stays valid.
    samples: u32,
    /// The holding torque at the start point is known ([`Estimator::note_holding`]): the
    /// estimate may replace the model before the filter has settled.
    holding_known: bool,
    /// The joint whose row updates next.
    joint: usize,
    /// Rows used so far.
    updates: u32,
    /// Running mean (over the memory) of the squared, noise-weighted residual of the
    /// estimate and of the model on the same rows.
    residual_estimate: T,
    residual_model: T,
}

impl<T: Real, const N: usize> Estimator<T, N> {
    /// An estimator of the parameters `nominal` (a model's [`Robot::parameters`]); `None`
    /// when adaptation is off or the model has no parameters.
    pub fn new(config: AdaptationConfig<T>, nominal: Parameters<T>) -> Option<Self> {
        let mask = match config.mode {
            Adaptation::Off => return None,
            Adaptation::Payload => nominal.last_link,
            Adaptation::Full => u16::MAX,
        };
        if nominal.len == 0 || nominal.len > MAX_PARAMETERS {
            return None;
        }
        let prior = config.prior * config.prior;
        let covariance = SMatrix::<T, MAX_PARAMETERS, MAX_PARAMETERS>::from_fn(|i, j| {
            if i == j && i < nominal.len && mask & (1 << i) != 0 {
                prior
            } else {
                T::zero()
            }
        });
        Some(Estimator {
            config,
            nominal,
            least_squares: nominal,
            projected: nominal,
            prior_trace: covariance.trace(),
            covariance,
            previous: None,
            torque_sum: JointVector::zeros(),
            torques: 0,
            phase: 0,
            fitted: false,
            pending: false,
            pending_range: JointVector::zeros(),
            pending_step: T::zero(),
            stage: SMatrix::zeros(),
            stage_torque: JointVector::zeros(),
            filtered: SMatrix::zeros(),
            filtered_torque: JointVector::zeros(),
            samples: 0,
            holding_known: false,
            joint: 0,
            updates: 0,
            residual_estimate: T::zero(),
            residual_model: T::zero(),
        })
    }

    /// The current estimate θ̂ (in the range, and parameters the model can represent).
    pub fn estimate(&self) -> &Parameters<T> {
        &self.projected
    }

    /// The model's parameters the estimate started from.
    pub fn nominal(&self) -> &Parameters<T> {
        &self.nominal
    }

    /// Standard deviation of θ̂_j in its own unit (the prior's until data arrive).
    pub fn deviation(&self, j: usize) -> T {
        let j = j.min(MAX_PARAMETERS - 1);
        self.covariance[(j, j)].larger(T::zero()).square_root() * self.nominal.scales[j]
    }

    /// Standard deviation of the torque y·θ that a regressor row `y` (column j for θ_j, as in
    /// [`MomentumRegressor`]; entries from the parameters' `len` on are ignored) predicts with
    /// the model in use, θ + w (θ̂ − θ) for the trust `w` ([`Self::trust`]):
    /// √(yᵀ P y + ((1 − w) y·(θ̂ − θ))²), P the covariance of θ̂ and the second term the part of
    /// the estimate the model has not taken (the model's error, as far as the estimate tells).
    /// With no data yet it is the prior's deviation. O(P²).
    pub fn model_deviation(&self, y: &SVector<T, MAX_PARAMETERS>, trust: T) -> T {
        let len = self.nominal.len.min(MAX_PARAMETERS);
        let used = |j: usize| j < len;
        // P is zero outside the parameters used; x = y scaled, zero there too.
        let x = SVector::<T, MAX_PARAMETERS>::from_fn(|j, _| {
            if used(j) {
                y[j] * self.nominal.scales[j]
            } else {
                T::zero()
            }
        });
        let delta = SVector::<T, MAX_PARAMETERS>::from_fn(|j, _| {
            if used(j) {
                self.projected.values[j] - self.nominal.values[j]
            } else {
                T::zero()
            }
        });
        let variance = x.dot(&(self.covariance * x));
        let rest = (T::one() - trust.larger(T::zero()).smaller(T::one())) * y.dot(&delta);
        (variance.larger(T::zero()) + rest * rest).square_root()
    }

    /// Rows of data the estimate has used.
    pub fn updates(&self) -> u32 {
        self.updates
    }

    /// True once the filter has settled (5/λ of samples, the two stages' settling): the
    /// estimate may replace the model. It stays true through a restart of the filter.
    pub fn settled(&self, dt: T) -> bool {
        T::of((self.samples as usize * STRIDE) as f64) * dt * self.config.filter_bandwidth >= T::of(5.0)
    }

    /// True when the estimate may replace the model: the filter has settled
    /// ([`Self::settled`]), or at rest the holding torque is known
    /// ([`Self::note_holding`]).
    pub fn usable(&self, dt: T) -> bool {
        self.holding_known || self.settled(dt)
    }

    /// At rest at `q`: whether the estimate's holding torque G(q; θ̂) is known as well as one
    /// settled row of data tells a torque, its standard deviation √(yᵀ P y) (y the gravity
    /// regressor of joint i) within the row noise [`AdaptationConfig::torque_noise`] × the
    /// joint's torque range, for every joint. Once it is, the estimate is usable
    /// ([`Self::usable`]) from then on.
    ///
    /// At rest the momentum relation is τ = G(q; θ): the filtered rows are exact from the
    /// first sample (both sides start at zero), and what the filter's settling time adds is
    /// only their size, the information each row carries. This asks for the information
    /// itself: rows taken as the filter rises tell less, and more of them are needed. (The
    /// covariance treats the rows as independent; consecutive filtered rows are not, so it is
    /// the optimistic side of what is known.) The torque range is the one of the last
    /// filtered sample; false before any. One evaluation of the regressor and N quadratic
    /// forms in the parameters.
    pub fn note_holding<R: Robot<T, N>>(&mut self, robot: &R, q: &JointVector<T, N>) -> bool {
        if self.holding_known || self.samples == 0 {
            return self.holding_known;
        }
        let rest = robot.momentum_regressor(q, &JointVector::zeros());
        let known = (0..N).all(|i| {
            // Row i of the drift at rest is −G_i's regressor; the sign does not matter here.
            let noise = self.config.torque_noise * self.pending_range[i];
            self.model_deviation(&rest.drift.row(i).transpose(), T::one()) <= noise
        });
        self.holding_known = known;
        known
    }

    /// How far the estimate is trusted, w ∈ [0, 1]: the model to use is θ + w (θ̂ − θ).
    /// The estimate must earn it on the data: with ρ the ratio of the RMS residuals of the
    /// estimate and of the model over the same rows (the memory), w = 0 for ρ ≥ 1 (the
    /// estimate explains the torque no better than the model) rising to 1 at ρ ≤ ½ (twice
    /// as well). An estimate led astray (noise on the regressor, delayed samples, an
    /// unmodelled effect) is not used; 0 until the estimate is usable ([`Self::usable`]).
    pub fn trust(&self, dt: T) -> T {
        if !self.usable(dt) || !(self.residual_model > T::zero()) {
            return T::zero();
        }
        let rho = (self.residual_estimate / self.residual_model).square_root();
        (T::of(2.0) * (T::one() - rho)).larger(T::zero()).smaller(T::one())
    }

    /// The parameters to use: the model's, moved towards the estimate by [`Self::trust`].
    pub fn blended(&self, dt: T) -> Parameters<T> {
        let w = self.trust(dt);
        let mut p = self.projected;
        for j in 0..self.nominal.len.min(MAX_PARAMETERS) {
            p.values[j] = self.nominal.values[j] + w * (self.projected.values[j] - self.nominal.values[j]);
        }
        p
    }

    /// True when the last [`Estimator::fit_pending`] completed a round of the N joints' rows.
    pub fn round_complete(&self) -> bool {
        self.fitted && self.joint == 0
    }

    /// The torque applied from this tick's sample on, to the next.
    pub fn applied(&mut self, torque: &JointVector<T, N>) {
        self.torque_sum += torque;
        self.torques += 1;
    }

    /// Forgets the motion history (after a refused or missing sample the torque applied no
    /// longer matches the measured motion); the estimate and its covariance are kept.
    pub fn restart(&mut self) {
        self.previous = None;
        self.torque_sum = JointVector::zeros();
        self.torques = 0;
        self.phase = 0;
        self.pending = false;
        self.stage = SMatrix::zeros();
        self.stage_torque = JointVector::zeros();
        self.filtered = SMatrix::zeros();
        self.filtered_torque = JointVector::zeros();
    }

    /// One tick's sample (q, q̇), `dt` after the previous tick; `range` is each joint's
    /// torque range τ_max − τ_min. Every [`STRIDE`]-th tick the sample enters the filters,
    /// and one joint's row then waits for [`Estimator::fit_pending`], the least-squares fit,
    /// which the tracker runs between ticks ([`crate::Tracker::background`]).
    pub fn update<R: Robot<T, N>>(
        &mut self,
        robot: &R,
        q: &JointVector<T, N>,
        qd: &JointVector<T, N>,
        dt: T,
        range: &JointVector<T, N>,
    ) {
        let phase = self.phase;
        self.phase = if phase + 1 >= STRIDE { 0 } else { phase + 1 };
        let step = dt * T::of(STRIDE as f64);
        if phase != 0 {
            return;
        }
        let now = robot.momentum_regressor(q, qd);
        let previous = self.previous.replace(now);
        let torque = self.torque_sum / T::of(STRIDE as f64);
        let whole = self.torques == STRIDE;
        (self.torque_sum, self.torques) = (JointVector::zeros(), 0);
        let Some(before) = previous.filter(|_| whole) else { return };
        // u = ΔY_p/Δt − mean(Y_d) over the stride (the torque's mean over it is exact for a
        // torque held over each tick), then both sides through (λ/(s + λ))², two first-order
        // stages (backward Euler). The second stage matters: the difference quotient of a
        // noisy q̇ leaves one stage with a gain λ up to the Nyquist rate, two roll it off.
        let a = self.config.filter_bandwidth * step;
        let a = a / (T::one() + a);
        let inv_dt = T::one() / step;
        let half = T::of(0.5);
        let len = self.nominal.len.min(MAX_PARAMETERS);
        for j in 0..len {
            for i in 0..N {
                let u = (now.momentum[(i, j)] - before.momentum[(i, j)]) * inv_dt
                    - half * (now.drift[(i, j)] + before.drift[(i, j)]);
                let first = self.stage[(i, j)] + a * (u - self.stage[(i, j)]);
                self.stage[(i, j)] = first;
                let f = self.filtered[(i, j)];
                self.filtered[(i, j)] = f + a * (first - f);
            }
        }
        // The torque the known momentum took (the armature's) is not the parameters' to explain.
        let torque = torque - (now.known - before.known) * inv_dt;
        self.stage_torque += (torque - self.stage_torque) * a;
        self.filtered_torque += (self.stage_torque - self.filtered_torque) * a;
        self.samples = self.samples.saturating_add(1);
        (self.pending, self.pending_range, self.pending_step) = (true, *range, step);
    }

    /// The fit of the row the last filtered sample left (one joint's, the joints in turn):
    /// a rank-one update of the P × P covariance. Returns whether there was one. Work the
    /// control tick need not wait for: the tracker runs it between ticks.
    pub fn fit_pending<R: Robot<T, N>>(&mut self, robot: &R) -> bool {
        self.fitted = false;
        if !self.pending {
            return false;
        }
        self.pending = false;
        let i = self.joint.min(N - 1);
        self.joint = if i + 1 >= N { 0 } else { i + 1 };
        self.fit_row(robot, i, self.pending_range[i], self.pending_step);
        self.fitted = true;
        true
    }

    /// The range of θ_j ([`AdaptationConfig::range`]).
    fn bounds(&self, j: usize) -> (T, T) {
        let j = j.min(MAX_PARAMETERS - 1);
        let (nom, scale) = (self.nominal.values[j], self.nominal.scales[j]);
        let [lo, hi] = self.config.range;
        let mut lower = nom + (lo - T::one()) * scale;
        if self.nominal.masses & (1 << j) != 0 {
            lower = lower.larger(lo * nom);
        }
        (lower, nom + (hi - T::one()) * scale)
    }

    /// The rank-one least-squares update with joint i's filtered row.
    // Index loops over the P parameters: the covariance, φ and g are indexed together.
    #[allow(clippy::needless_range_loop)]
    fn fit_row<R: Robot<T, N>>(&mut self, robot: &R, i: usize, range: T, dt: T) {
        let i = i.min(N - 1);
        let len = self.nominal.len.min(MAX_PARAMETERS);
        let noise = (self.config.torque_noise * range).larger(T::default_epsilon());
        let weight = T::one() / noise;
        // φ_j = u_ij scale_j / noise (for x = (θ − θ_model)/scale), residual e / noise.
        let mut phi = [T::zero(); MAX_PARAMETERS];
        let (mut predicted, mut used, mut modelled) = (T::zero(), T::zero(), T::zero());
        for j in 0..len {
            let u = self.filtered[(i, j)];
            phi[j] = u * self.nominal.scales[j] * weight;
            predicted += u * self.least_squares.values[j];
            used += u * self.projected.values[j];
            modelled += u * self.nominal.values[j];
        }
        let residual = (self.filtered_torque[i] - predicted) * weight;
        let missed_used = (self.filtered_torque[i] - used) * weight;
        let missed = (self.filtered_torque[i] - modelled) * weight;
        let forgetting = T::one() - dt / self.config.memory;
        let keep = forgetting.larger(T::zero());
        self.residual_estimate =
            keep * self.residual_estimate + (T::one() - keep) * missed_used * missed_used;
        self.residual_model = keep * self.residual_model + (T::one() - keep) * missed * missed;
        let mut g = [T::zero(); MAX_PARAMETERS];
        let mut information = T::zero();
        for r in 0..len {
            let mut acc = T::zero();
            for c in 0..len {
                acc += self.covariance[(r, c)] * phi[c];
            }
            g[r] = acc;
            information += phi[r] * acc;
        }
        if !(information >= T::of(1e-3)) {
            return; // Not excited (or not finite): nothing to learn from this row.
        }
        let den = forgetting + information;
        let step = residual / den;
        // P ← (P − g gᵀ/den)/λ_f, symmetric, but never above the prior's trace: the trace
        // after the update is trace P − |g|²/den.
        let mut trace = T::zero();
        let mut gg = T::zero();
        for r in 0..len {
            trace += self.covariance[(r, r)];
            gg += g[r] * g[r];
        }
        let after = (trace - gg / den).larger(T::default_epsilon());
        let rescale = (T::one() / forgetting).smaller(self.prior_trace / after).larger(T::one());
        for r in 0..len {
            for c in r..len {
                let v = (self.covariance[(r, c)] - g[r] * g[c] / den) * rescale;
                self.covariance[(r, c)] = v;
                self.covariance[(c, r)] = v;
            }
            self.covariance[(r, r)] = self.covariance[(r, r)].larger(T::zero());
        }
        // The step, then the projection into the range: of the least-squares estimate itself
        // (an estimate left outside would have to unlearn its excess before it moves the
        // model again), and of the estimate used into what the model can represent.
        let mut theta = self.least_squares;
        for j in 0..len {
            let (lower, upper) = self.bounds(j);
            let v = theta.values[j] + g[j] * step * self.nominal.scales[j];
            theta.values[j] = v.larger(lower).smaller(upper);
        }
        let mut projected = theta;
        robot.project_parameters(&mut projected);
        // The covariance, θ and θ̂ are finite when g and the step are (P was before).
        let finite = step.finite() && g[..len].iter().all(|v| v.finite());
        if finite {
            self.least_squares = theta;
            self.projected = projected;
            self.updates = self.updates.saturating_add(1);
        } else {
            // Round-off ran away: start again from the model.
            *self = Self::new(self.config, self.nominal).unwrap_or(*self);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{Anthropomorphic3, Planar2};
    use nalgebra::{SVector, Vector2};

    /// q̈ of the true robot under τ.
    fn accel<R: Robot<f64, N>, const N: usize>(
        r: &R,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        let d = r.dynamics(q, qd);
        d.mass.cholesky().expect("M positive definite").solve(&(tau - d.bias))
    }

    /// Drives `truth` along q_d(t) = q0 + a sin(ω t) (per joint ω) with the computed torque of
    /// the nominal `model`, 1 kHz, RK4 with 10 substeps, the torque held over each period; the
    /// estimator sees every sample (with `noise` rad of deterministic dither on q). Returns it
    /// after `seconds`.
    fn identify<R: Robot<f64, N> + Copy, const N: usize>(
        model: R,
        truth: R,
        mode: Adaptation,
        seconds: f64,
        noise: f64,
    ) -> Estimator<f64, N> {
        identify_watched(model, truth, mode, seconds, noise, |_| {})
    }

    /// [`identify`], with `watch` called with the estimator after every sample's fit.
    fn identify_watched<R: Robot<f64, N> + Copy, const N: usize>(
        model: R,
        truth: R,
        mode: Adaptation,
        seconds: f64,
        noise: f64,
        mut watch: impl FnMut(&Estimator<f64, N>),
    ) -> Estimator<f64, N> {
        let mut cfg = AdaptationConfig::off();
        cfg.mode = mode;
        let mut est = Estimator::new(cfg, model.parameters()).unwrap();
        let dt = 1e-3;
        let q0 = SVector::<f64, N>::from_fn(|i, _| 0.3 + 0.4 * i as f64);
        let (mut q, mut qd) = (q0, SVector::<f64, N>::zeros());
        let range = SVector::<f64, N>::repeat(80.0);
        for k in 0..(seconds / dt) as usize {
            let t = k as f64 * dt;
            let dither =
                SVector::<f64, N>::from_fn(|i, _| noise * (((k * 7 + i * 3) % 5) as f64 - 2.0) / 2.0);
            est.update(&model, &(q + dither), &qd, dt, &range);
            if est.fit_pending(&model) {
                watch(&est);
            }
            let w = |i: usize| 2.0 + 1.3 * i as f64;
            let qr = SVector::<f64, N>::from_fn(|i, _| q0[i] + 0.8 * (w(i) * t).sin());
            let qdr = SVector::<f64, N>::from_fn(|i, _| 0.8 * w(i) * (w(i) * t).cos());
            let qddr = SVector::<f64, N>::from_fn(|i, _| -0.8 * w(i) * w(i) * (w(i) * t).sin());
            let d = model.dynamics(&q, &qd);
            let tau = d.mass * (qddr + (qdr - qd) * 16.0 + (qr - q) * 64.0) + d.bias;
            est.applied(&tau);
            let h = dt / 10.0;
            for _ in 0..10 {
                let k1v = accel(&truth, &q, &qd, &tau);
                let (q2, v2) = (q + qd * (h / 2.0), qd + k1v * (h / 2.0));
                let k2v = accel(&truth, &q2, &v2, &tau);
                let (q3, v3) = (q + v2 * (h / 2.0), qd + k2v * (h / 2.0));
                let k3v = accel(&truth, &q3, &v3, &tau);
                let (q4, v4) = (q + v3 * h, qd + k3v * h);
                let k4v = accel(&truth, &q4, &v4, &tau);
                q += (qd + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
                qd += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
            }
        }
        est
    }

    fn heavier_planar() -> Planar2<f64> {
        // Links 1.3× and 1.2× heavier, and a payload of 0.5 kg at the tool (folded into link 2).
        let p = Planar2::<f64>::paper();
        let (m2, mp) = (p.m2 * 1.2, 0.5);
        let c2 = (m2 * p.c2 + mp * p.l2) / (m2 + mp);
        let i2 = p.i2 * 1.2 + m2 * (p.c2 - c2).powi(2) + mp * (p.l2 - c2).powi(2);
        Planar2 { m1: p.m1 * 1.3, i1: p.i1 * 1.3, m2: m2 + mp, c2, i2, ..p }
    }

    /// The identifiable combinations of the planar arm's θ: J1 + m2 l1², h1 + m2 l1, h2, J2.
    fn planar_base(theta: &[f64], l1: f64) -> [f64; 4] {
        [theta[0] + theta[2] * l1 * l1, theta[1] + theta[2] * l1, theta[3], theta[4]]
    }

    #[test]
    fn the_planar_arm_is_identified_within_two_percent() {
        let (model, truth) = (Planar2::<f64>::paper(), heavier_planar());
        for noise in [0.0, 1e-4] {
            let est = identify(model, truth, Adaptation::Full, 3.0, noise);
            let got = planar_base(&est.estimate().values, model.l1);
            let want = planar_base(&truth.parameters().values, model.l1);
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() <= 0.02 * w.abs(), "noise {noise}: {got:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn payload_mode_learns_the_last_link_and_leaves_the_rest() {
        let model = Planar2::<f64>::paper();
        let truth = Planar2 { m2: 1.5, c2: 1.2, i2: 1.1, ..model };
        let est = identify(model, truth, Adaptation::Payload, 3.0, 0.0);
        let (got, want) = (est.estimate().values, truth.parameters().values);
        for j in 0..5 {
            if est.nominal().last_link & (1 << j) != 0 {
                assert!((got[j] - want[j]).abs() <= 0.02 * want[j].abs(), "θ_{j}: {got:?} vs {want:?}");
            } else {
                assert_eq!(got[j], model.parameters().values[j], "θ_{j} is not the last link's");
            }
        }
    }

    #[test]
    fn the_anthropomorphic_arm_predicts_the_true_torques() {
        let model = Anthropomorphic3::<f64>::paper();
        let truth = Anthropomorphic3 { m2: 1.3, m3: 1.6, c3: 1.25, inertia3: [0.8, 1.3, 1.2], ..model };
        let est = identify(model, truth, Adaptation::Full, 4.0, 1e-4);
        let mut adapted = model;
        adapted.set_parameters(est.estimate());
        // Where it matters: the inverse dynamics on states the motion did not visit exactly.
        let worst = worst_torque_error(&adapted, &truth);
        assert!(worst <= 0.05, "adapted torques within 5% of the true ones: {worst}");
    }

    /// The largest error of `adapted`'s inverse dynamics against `truth`'s on 50 states the
    /// motion of [`identify`] did not visit exactly, relative to the true torque (or 1 N m).
    fn worst_torque_error<R: Robot<f64, 3>>(adapted: &R, truth: &R) -> f64 {
        let mut worst: f64 = 0.0;
        for k in 0..50 {
            let x = k as f64;
            let q = SVector::<f64, 3>::new(
                (x * 0.37).sin(),
                0.7 + 0.6 * (x * 0.53).cos(),
                0.9 + 0.7 * (x * 0.29).sin(),
            );
            let qd = SVector::<f64, 3>::new((x * 0.41).cos(), (x * 0.23).sin(), (x * 0.61).cos()) * 2.0;
            let qdd = SVector::<f64, 3>::new((x * 0.17).sin(), (x * 0.71).cos(), (x * 0.13).sin()) * 5.0;
            let (a, b) = (adapted.inverse_dynamics(&q, &qd, &qdd), truth.inverse_dynamics(&q, &qd, &qdd));
            worst = worst.max((a - b).amax() / b.amax().max(1.0));
        }
        worst
    }

    /// The drives' armature is known, not learnt: the estimator leaves its torque out of what
    /// the link parameters explain. A chain whose armature is as large as its links' inertias
    /// (a geared arm), with heavier links than the model: the adapted chain predicts the true
    /// torques as the bare one does (the 5% of the closed form's test above). Without the
    /// known momentum the fit takes the armature's torque for link inertia.
    #[test]
    fn a_geared_chain_learns_its_links_and_keeps_its_armature() {
        use crate::robot::SerialChain;
        let armature = SVector::<f64, 3>::new(1.0, 0.8, 0.5);
        let model = SerialChain::anthropomorphic3(&Anthropomorphic3::<f64>::paper())
            .with_armature(&armature)
            .unwrap();
        // Links 2 and 3 1.3× and 1.6× heavier (their inertias with them), within the chain's
        // parameters (a size per inner link, the last link's mass and first moment).
        let truth = model
            .with_joints(|j| {
                for (joint, k) in j.iter_mut().skip(1).zip([1.3, 1.6]) {
                    joint.mass *= k;
                    joint.inertia *= k;
                }
            })
            .unwrap();
        let est = identify(model, truth, Adaptation::Full, 4.0, 1e-4);
        let mut adapted = model;
        adapted.set_parameters(est.estimate());
        assert_eq!(adapted.armature(), &armature, "the armature is the model's, not a parameter");
        let worst = worst_torque_error(&adapted, &truth);
        assert!(worst <= 0.05, "adapted torques within 5% of the true ones: {worst}");
    }

    /// A chain's last link is measured by the arm's mean mass, to leave room for a payload, so
    /// its scale says nothing about how much lighter than the model it can be. Its mass stays
    /// at least ¼ of the model's ([`AdaptationConfig::range`], [`Parameters::masses`]), as
    /// every other link's does: before, the fit could take it, and the last joint's inertia
    /// with it, down to the projection's floor of a thousandth of the arm's mean mass, and
    /// the computed torque then had almost no feedback on that joint (gen-urdf-1-0087-0, a
    /// UR5's wrist, latched its following error). Here the true last link is a tenth of the
    /// model's: the estimate comes down to the bound and stays on it, and the least-squares
    /// estimate itself is kept there (no excess below it left to unlearn).
    #[test]
    fn the_last_links_mass_stays_within_the_range_of_the_models() {
        use crate::robot::SerialChain;
        let lighter = |chain: &SerialChain<f64, 3>, k: f64| {
            chain
                .with_joints(|j| {
                    j[2].mass *= k;
                    j[2].inertia *= k;
                })
                .unwrap()
        };
        // A light last link (a tenth of the paper arm’s): its scale is the mean link mass.
        let model = lighter(&SerialChain::anthropomorphic3(&Anthropomorphic3::<f64>::paper()), 0.1);
        let truth = lighter(&model, 0.1);
        let nominal = model.parameters();
        let last = 2; // The chain's parameters: links 1 and 2's sizes, then the last mass.
        assert!(nominal.masses & (1 << last) != 0 && nominal.scales[last] > 2.0 * nominal.values[last]);
        let floor = AdaptationConfig::<f64>::off().range[0] * nominal.values[last];
        let mut lowest = f64::INFINITY;
        let est = identify_watched(model, truth, Adaptation::Full, 3.0, 1e-4, |e| {
            lowest = lowest.min(e.estimate().values[last]).min(e.least_squares.values[last]);
        });
        assert!(lowest >= floor, "the last link's mass {lowest} kg fell below {floor} kg");
        let end = est.estimate().values[last];
        assert!(end <= 1.01 * floor, "the data take it to the bound: {end} kg against {floor} kg");
    }

    #[test]
    fn a_model_without_parameters_or_adaptation_off_has_no_estimator() {
        let mut cfg = AdaptationConfig::<f64>::off();
        assert!(Estimator::<f64, 2>::new(cfg, Planar2::paper().parameters()).is_none());
        cfg.mode = Adaptation::Full;
        assert!(Estimator::<f64, 2>::new(cfg, Parameters::none()).is_none());
        assert!(Estimator::<f64, 2>::new(cfg, Planar2::paper().parameters()).is_some());
    }

    /// Held at rest by a heavier arm's gravity torque: the holding torque becomes known
    /// (`note_holding`) before the filter's settling time, and once it is, the estimate's
    /// holding torque is the true one to within the row noise it was judged by.
    #[test]
    fn at_rest_the_holding_torque_is_known_before_the_filter_settles() {
        let model = Planar2::<f64>::paper();
        let truth = Planar2 { m2: 1.4 * model.m2, ..model };
        let mut cfg = AdaptationConfig::off();
        cfg.mode = Adaptation::Full;
        let mut est = Estimator::<f64, 2>::new(cfg, model.parameters()).unwrap();
        let (q, qd, dt) = (Vector2::new(0.4, 0.9), Vector2::zeros(), 1e-3);
        let range = Vector2::repeat(80.0);
        assert!(!est.note_holding(&model, &q), "nothing is known before a sample");
        let g = truth.gravity(&q);
        let mut ticks = 0;
        while !est.note_holding(&model, &q) && ticks < 1000 {
            assert!(!est.usable(dt) || est.settled(dt));
            est.update(&model, &q, &qd, dt, &range);
            est.fit_pending(&model);
            est.applied(&g);
            ticks += 1;
        }
        assert!(est.usable(dt) && !est.settled(dt), "known after {ticks} ticks, before 5/λ = 125");
        let mut estimated = model;
        estimated.set_parameters(est.estimate());
        let error = estimated.gravity(&q) - g;
        let noise = cfg.torque_noise * range;
        assert!(error.iter().zip(noise.iter()).all(|(e, n)| e.abs() <= *n), "{error:?} vs {noise:?}");
        // It stays known, and the estimate stays usable through a restart of the filter.
        est.restart();
        assert!(est.note_holding(&model, &q) && est.usable(dt));
    }

    #[test]
    fn without_excitation_the_estimate_stays_and_the_covariance_stays_bounded() {
        let model = Planar2::<f64>::paper();
        let mut cfg = AdaptationConfig::off();
        cfg.mode = Adaptation::Full;
        let mut est = Estimator::<f64, 2>::new(cfg, model.parameters()).unwrap();
        let (q, qd) = (Vector2::new(0.4, 0.9), Vector2::zeros());
        let g = model.gravity(&q);
        for _ in 0..20_000 {
            est.update(&model, &q, &qd, 1e-3, &Vector2::repeat(80.0));
            est.fit_pending(&model);
            est.applied(&g);
        }
        // At rest under the model's own gravity torque: nothing to correct, and 20 s of
        // forgetting (10 memories) did not wind the covariance up beyond the prior's trace.
        let p = model.parameters();
        let mut trace = 0.0;
        for j in 0..5 {
            assert!((est.estimate().values[j] - p.values[j]).abs() < 1e-9);
            trace += (est.deviation(j) / p.scales[j]).powi(2);
        }
        assert!(trace <= 5.0 * cfg.prior * cfg.prior * (1.0 + 1e-9), "trace {trace}");
    }
    #[test]
    fn a_restart_of_the_filter_keeps_the_estimate_in_use() {
        // A refused or missing sample restarts the filter (the torque applied no longer
        // matches the motion), but what the estimate has learnt stays valid: it stays settled
        // and as trusted as before, so the adapted model is kept. (It used to count the
        // settling time 5/λ again, and the tracker's model fell back to the nominal one for
        // that long after every lost frame.)
        let model = Planar2::<f64>::paper();
        let truth = Planar2 { m2: 1.4 * model.m2, ..model };
        let mut est = identify(model, truth, Adaptation::Full, 2.0, 0.0);
        let dt = 1e-3;
        let (trust, estimate) = (est.trust(dt), *est.estimate());
        assert!(est.settled(dt) && trust > 0.5, "trust {trust}");
        est.restart();
        assert!(est.settled(dt));
        assert_eq!(est.trust(dt), trust);
        assert_eq!(est.estimate().values, estimate.values);
    }

    /// Before any data the model's torque deviation is the prior's, √Σ (prior y_j s_j)², and
    /// an estimate the model has not taken adds its whole prediction difference.
    #[test]
    fn before_any_data_the_deviation_is_the_priors() {
        let robot = Planar2::<f64>::paper();
        let mut config = AdaptationConfig::off();
        config.mode = Adaptation::Full;
        let nominal = robot.parameters();
        let e = Estimator::<f64, 2>::new(config, nominal).unwrap();
        let y = SVector::<f64, MAX_PARAMETERS>::from_fn(
            |j, _| if j < nominal.len { 0.3 + j as f64 } else { 0.0 },
        );
        let expected =
            (0..nominal.len).map(|j| (config.prior * y[j] * nominal.scales[j]).powi(2)).sum::<f64>().sqrt();
        assert!((e.model_deviation(&y, 1.0) - expected).abs() <= 1e-12 * expected);
        assert!((e.model_deviation(&y, 0.0) - expected).abs() <= 1e-12 * expected, "θ̂ = θ: nothing untaken");
    }
}
