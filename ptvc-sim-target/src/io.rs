//! The board's I/O: small sensor and actuator traits, embedded-hal 1.0 adapters (torque → PWM
//! duty through `SetDutyCycle`, pacing through `DelayNs`), and fixed-point quantisation of
//! encoders and duty cycles (`fixed`), switchable to ideal.
//!
//! The simulated peripherals share the plant through `Rc<RefCell<…>>`: reading an encoder
//! samples it, setting a duty cycle sets its held torque, and the delay advances its time.

use crate::plant::Plant;
use embedded_hal::delay::DelayNs;
use embedded_hal::pwm::{ErrorType, SetDutyCycle};
use fixed::types::{I16F16, U0F16};
use nalgebra::SVector;
use ptvc_core::robot::Robot;
use ptvc_core::tracker::Measurement;
use ptvc_core::Real;
use std::cell::RefCell;
use std::convert::Infallible;
use std::rc::Rc;

/// Shared handle to the simulated robot.
pub type SharedPlant<R, const N: usize> = Rc<RefCell<Plant<R, N>>>;

/// Joint position and velocity sensors.
pub trait JointSensors<T: Real, const N: usize> {
    /// One sample of every joint.
    fn read(&mut self) -> Measurement<T, N>;
}

/// Joint torque actuators.
pub trait JointActuators<T: Real, const N: usize> {
    /// Commands the torques (N m) until the next call.
    fn apply(&mut self, torque: &SVector<T, N>);
}

impl<T: Real, const N: usize, A: JointActuators<T, N> + ?Sized> JointActuators<T, N> for Box<A> {
    fn apply(&mut self, torque: &SVector<T, N>) {
        (**self).apply(torque)
    }
}

/// Encoders of the simulated robot: ideal, or quantised to the resolution of a 16.16
/// fixed-point register (2⁻¹⁶ rad ≈ 1.5e-5 rad, 2⁻¹⁶ rad/s).
pub struct Encoders<R, const N: usize> {
    plant: SharedPlant<R, N>,
    quantised: bool,
}

impl<R, const N: usize> Encoders<R, N> {
    /// Encoders on `plant`.
    pub fn new(plant: SharedPlant<R, N>, quantised: bool) -> Self {
        Encoders { plant, quantised }
    }
}

/// x rounded to the 16.16 fixed-point grid (saturating).
pub(crate) fn quantise(x: f64) -> f64 {
    I16F16::saturating_from_num(x).to_num::<f64>()
}

impl<T: Real, R: Robot<f64, N>, const N: usize> JointSensors<T, N> for Encoders<R, N> {
    fn read(&mut self) -> Measurement<T, N> {
        let p = self.plant.borrow();
        let conv = |x: f64| T::of(if self.quantised { quantise(x) } else { x });
        Measurement { q: SVector::from_fn(|i, _| conv(p.q[i])), qd: SVector::from_fn(|i, _| conv(p.qd[i])) }
    }
}

/// A simulated PWM channel driving one joint's motor: the duty cycle maps linearly onto
/// [−full_scale, +full_scale] N m with 50% as zero torque.
pub struct SimPwm<R, const N: usize> {
    plant: SharedPlant<R, N>,
    joint: usize,
    full_scale: f64,
    duty: u16,
}

impl<R, const N: usize> SimPwm<R, N> {
    /// Channel for `joint`, whose full duty means `full_scale` N m.
    pub fn new(plant: SharedPlant<R, N>, joint: usize, full_scale: f64) -> Self {
        SimPwm { plant, joint, full_scale, duty: u16::MAX / 2 }
    }
    /// The duty cycle last set.
    pub fn duty(&self) -> u16 {
        self.duty
    }
}

impl<R, const N: usize> ErrorType for SimPwm<R, N> {
    type Error = Infallible;
}

impl<R, const N: usize> SetDutyCycle for SimPwm<R, N> {
    fn max_duty_cycle(&self) -> u16 {
        u16::MAX
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Infallible> {
        self.duty = duty;
        let fraction = f64::from(duty) / f64::from(u16::MAX);
        if let Some(c) = self.plant.borrow_mut().command.get_mut(self.joint) {
            *c = (2.0 * fraction - 1.0) * self.full_scale;
        }
        Ok(())
    }
}

/// Torque actuators behind any embedded-hal PWM channels: τ → duty = (τ/τ_full + 1)/2, rounded
/// to the channel's resolution through an unsigned 0.16 fixed-point fraction.
pub struct PwmTorque<P, const N: usize> {
    channels: [P; N],
    full_scale: [f64; N],
}

impl<P: SetDutyCycle, const N: usize> PwmTorque<P, N> {
    /// Actuators on `channels`, joint i's full duty meaning `full_scale[i]` N m.
    pub fn new(channels: [P; N], full_scale: [f64; N]) -> Self {
        PwmTorque { channels, full_scale }
    }
    /// The channels.
    pub fn channels(&self) -> &[P; N] {
        &self.channels
    }
}

impl<T: Real, P: SetDutyCycle, const N: usize> JointActuators<T, N> for PwmTorque<P, N> {
    fn apply(&mut self, torque: &SVector<T, N>) {
        for (i, ch) in self.channels.iter_mut().enumerate() {
            let fraction = ((torque[i].to_f64() / self.full_scale[i]).clamp(-1.0, 1.0) + 1.0) / 2.0;
            let fixed = U0F16::saturating_from_num(fraction);
            let max = ch.max_duty_cycle();
            let duty = if max == u16::MAX {
                fixed.to_bits()
            } else {
                (fixed.to_num::<f64>() * f64::from(max)).round() as u16
            };
            let _ = ch.set_duty_cycle(duty);
        }
    }
}

/// Ideal torque actuators: the command reaches the plant unquantised.
pub struct IdealTorque<R, const N: usize> {
    plant: SharedPlant<R, N>,
}

impl<R, const N: usize> IdealTorque<R, N> {
    /// Actuators on `plant`.
    pub fn new(plant: SharedPlant<R, N>) -> Self {
        IdealTorque { plant }
    }
}

impl<T: Real, R, const N: usize> JointActuators<T, N> for IdealTorque<R, N> {
    fn apply(&mut self, torque: &SVector<T, N>) {
        self.plant.borrow_mut().command = SVector::from_fn(|i, _| torque[i].to_f64());
    }
}

/// The board's timer: waiting advances the simulated robot by the waited time.
pub struct SimDelay<R, const N: usize> {
    plant: SharedPlant<R, N>,
}

impl<R, const N: usize> SimDelay<R, N> {
    /// Timer of `plant`.
    pub fn new(plant: SharedPlant<R, N>) -> Self {
        SimDelay { plant }
    }
}

impl<R: Robot<f64, N>, const N: usize> DelayNs for SimDelay<R, N> {
    fn delay_ns(&mut self, ns: u32) {
        self.plant.borrow_mut().advance(f64::from(ns) * 1e-9);
    }
}
