//! Plant and sensor faults for the simulated board: what the robot or its sensors do wrong,
//! and when. Each is named on the command line and in scenario files as `NAME[:PARAM]`.
//!
//! | name | param (default) | what happens |
//! |---|---|---|
//! | `limit-drop` | factor (0.6) | the actuators' true limits drop to factor × limits at the fault time; the drive reports it and the firmware passes it to the tracker ([`ptvc_core::tracker::Tracker::set_limits`]) |
//! | `payload` | factor (1.5) | the last link's true mass is factor × the model's, from the start |
//! | `impulse` | force in N (50) | a force on the tool, along the path normal, for 10 ms from the fault time: τ_ext = Jᵀ F |
//! | `noise` | σ in rad (1e-4) | Gaussian encoder noise (σ on q, 100 σ /s on q̇) and 16.16 fixed-point quantisation |
//! | `delay` | ticks (1) | the sensors deliver the sample of `ticks` periods before |
//! | `stuck-encoder` | joint index (0) | that joint's position reading freezes at the fault time (its velocity still reads true); the tracker's consistency check must catch it |
//!
//! The fault time is half the planned travel time.

use crate::io::JointSensors;
use core::fmt;
use core::str::FromStr;
use ptvc_core::tracker::Measurement;
use ptvc_core::Real;
use std::collections::VecDeque;

/// One fault.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    /// True limits × factor from the fault time on (reported to the tracker).
    LimitDrop {
        /// Remaining fraction of the limits.
        factor: f64,
    },
    /// Last link's true mass × factor.
    Payload {
        /// Mass factor.
        factor: f64,
    },
    /// A force pulse at the tool along the path normal.
    Impulse {
        /// Force (N), held for [`IMPULSE_DURATION_S`].
        force: f64,
    },
    /// Encoder noise and quantisation.
    Noise {
        /// Standard deviation on q (rad).
        sigma: f64,
    },
    /// Sensor latency.
    Delay {
        /// Periods of delay.
        ticks: usize,
    },
    /// A joint's position reading freezes.
    StuckEncoder {
        /// Joint index from 0.
        joint: usize,
    },
}

/// How long the impulse force acts (s).
pub const IMPULSE_DURATION_S: f64 = 0.01;

impl Fault {
    /// Every fault with its default parameter, as `--faults all` runs them.
    pub const ALL: [Fault; 6] = [
        Fault::LimitDrop { factor: 0.6 },
        Fault::Payload { factor: 1.5 },
        Fault::Impulse { force: 50.0 },
        Fault::Noise { sigma: 1e-4 },
        Fault::Delay { ticks: 1 },
        Fault::StuckEncoder { joint: 0 },
    ];

    /// The fault's name.
    pub fn name(&self) -> &'static str {
        match self {
            Fault::LimitDrop { .. } => "limit-drop",
            Fault::Payload { .. } => "payload",
            Fault::Impulse { .. } => "impulse",
            Fault::Noise { .. } => "noise",
            Fault::Delay { .. } => "delay",
            Fault::StuckEncoder { .. } => "stuck-encoder",
        }
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fault::LimitDrop { factor } | Fault::Payload { factor } => write!(f, "{}:{factor}", self.name()),
            Fault::Impulse { force } => write!(f, "{}:{force}", self.name()),
            Fault::Noise { sigma } => write!(f, "{}:{sigma}", self.name()),
            Fault::Delay { ticks } => write!(f, "{}:{ticks}", self.name()),
            Fault::StuckEncoder { joint } => write!(f, "{}:{joint}", self.name()),
        }
    }
}

/// Why a fault string was refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FaultParseError(pub String);

impl fmt::Display for FaultParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for FaultParseError {}

impl FromStr for Fault {
    type Err = FaultParseError;

    /// `NAME` or `NAME:PARAM`, e.g. `limit-drop:0.5`, `stuck-encoder:1`.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let (name, param) = match text.split_once(':') {
            Some((n, p)) => (n.trim(), Some(p.trim())),
            None => (text.trim(), None),
        };
        let err = |why: &str| FaultParseError(format!("fault `{text}`: {why}"));
        let real = |default: f64, ok: fn(f64) -> bool, what: &str| -> Result<f64, FaultParseError> {
            let v = match param {
                None => default,
                Some(p) => p.parse::<f64>().map_err(|_| err(&format!("{what} must be a number")))?,
            };
            if v.is_finite() && ok(v) {
                Ok(v)
            } else {
                Err(err(&format!("{what} out of range")))
            }
        };
        let count = |default: usize, what: &str| -> Result<usize, FaultParseError> {
            param.map_or(Ok(default), |p| {
                p.parse::<usize>().map_err(|_| err(&format!("{what} must be a whole number")))
            })
        };
        match name {
            "limit-drop" => Ok(Fault::LimitDrop { factor: real(0.6, |v| v > 0.0 && v <= 1.0, "factor (0, 1]")? }),
            "payload" => Ok(Fault::Payload { factor: real(1.5, |v| v > 0.0, "mass factor > 0")? }),
            "impulse" => Ok(Fault::Impulse { force: real(50.0, |_| true, "force (N)")? }),
            "noise" => Ok(Fault::Noise { sigma: real(1e-4, |v| v >= 0.0, "σ ≥ 0 (rad)")? }),
            "delay" => Ok(Fault::Delay { ticks: count(1, "delay (ticks)")? }),
            "stuck-encoder" => Ok(Fault::StuckEncoder { joint: count(0, "joint index")? }),
            _ => Err(err(
                "unknown fault; known: limit-drop, payload, impulse, noise, delay, stuck-encoder (NAME[:PARAM])",
            )),
        }
    }
}

/// A small deterministic generator (xorshift64*) with Box–Muller normals, so that noisy runs
/// repeat exactly.
#[derive(Clone, Debug)]
pub struct Gaussian {
    state: u64,
    spare: Option<f64>,
}

impl Gaussian {
    /// A generator from a non-zero seed (0 is replaced).
    pub fn new(seed: u64) -> Self {
        Gaussian { state: seed.max(1), spare: None }
    }

    fn uniform(&mut self) -> f64 {
        self.state ^= self.state >> 12;
        self.state ^= self.state << 25;
        self.state ^= self.state >> 27;
        let x = self.state.wrapping_mul(0x2545_F491_4F6C_DD1D);
        // 53 random bits in (0, 1].
        ((x >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// One standard normal sample.
    pub fn sample(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let (u, v) = (self.uniform(), self.uniform());
        let r = (-2.0 * u.ln()).sqrt();
        let (s, c) = (2.0 * core::f64::consts::PI * v).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

/// Sensors with faults: noise, latency and a stuck joint, around any [`JointSensors`].
pub struct FaultySensors<S, T: Real, const N: usize> {
    inner: S,
    noise: Option<(f64, Gaussian)>,
    delay: usize,
    queue: VecDeque<Measurement<T, N>>,
    stuck: Option<usize>,
    frozen: Option<T>,
    /// Set by the loop at the fault time: the stuck joint freezes from then on.
    pub stuck_now: bool,
}

impl<S, T: Real, const N: usize> FaultySensors<S, T, N> {
    /// `inner` with the sensor faults among `faults` (the others are ignored here).
    pub fn new(inner: S, faults: &[Fault]) -> Self {
        let mut out = FaultySensors {
            inner,
            noise: None,
            delay: 0,
            queue: VecDeque::new(),
            stuck: None,
            frozen: None,
            stuck_now: false,
        };
        for f in faults {
            match *f {
                Fault::Noise { sigma } => out.noise = Some((sigma, Gaussian::new(NOISE_SEED))),
                Fault::Delay { ticks } => out.delay = ticks,
                Fault::StuckEncoder { joint } => out.stuck = Some(joint),
                _ => {}
            }
        }
        out
    }
}

/// Seed of the encoder noise: every noisy run draws the same sequence.
const NOISE_SEED: u64 = 0x9E37_79B9_7F4A_7C15;

impl<S: JointSensors<T, N>, T: Real, const N: usize> JointSensors<T, N> for FaultySensors<S, T, N> {
    fn read(&mut self) -> Measurement<T, N> {
        let mut m = self.inner.read();
        if let Some((sigma, rng)) = &mut self.noise {
            for i in 0..N {
                m.q[i] = T::of(crate::io::quantise(m.q[i].to_f64() + *sigma * rng.sample()));
                m.qd[i] = T::of(crate::io::quantise(m.qd[i].to_f64() + 100.0 * *sigma * rng.sample()));
            }
        }
        if let Some(j) = self.stuck.filter(|&j| j < N) {
            if self.stuck_now {
                let value = *self.frozen.get_or_insert(m.q[j]);
                m.q[j] = value;
            }
        }
        self.queue.push_back(m);
        if self.queue.len() > self.delay + 1 {
            self.queue.pop_front();
        }
        // The oldest kept sample: `delay` periods old once the queue has filled.
        self.queue.front().copied().unwrap_or(m)
    }
}
