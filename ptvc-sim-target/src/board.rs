//! The firmware loop: read sensors, tick, write actuators, wait for the next period — exactly
//! what a motor-controller main loop does, with the tick's cost measured on the side.

use crate::controller::Controller;
use crate::io::{JointActuators, JointSensors};
use embedded_hal::delay::DelayNs;
use ptvc_core::tracker::{Command, Measurement, TickFault};
use ptvc_core::Real;
use std::time::Instant;

/// What happened in one period.
#[derive(Clone, Copy, Debug)]
pub struct TickRecord<T: Real, const N: usize> {
    /// Tick index from 0.
    pub tick: u64,
    /// The sensors' sample.
    pub measurement: Measurement<T, N>,
    /// The command applied (the safe one when the tick refused its input).
    pub command: Command<T, N>,
    /// Why the tick refused its input, if it did.
    pub fault: Option<TickFault>,
    /// Wall time of the tick call (ns).
    pub tick_ns: u64,
}

/// A board: sensors, actuators and a timer around a tracker.
pub struct Board<S, A, D> {
    /// Joint sensors.
    pub sensors: S,
    /// Joint actuators.
    pub actuators: A,
    /// Timer.
    pub delay: D,
    /// Control period (ns).
    pub period_ns: u32,
}

impl<S, A, D: DelayNs> Board<S, A, D> {
    /// Runs the loop for at most `max_ticks` periods; `observe` sees every period and returns
    /// `false` to stop.
    pub fn run<T, C, const N: usize>(
        &mut self,
        tracker: &mut C,
        max_ticks: u64,
        mut observe: impl FnMut(&TickRecord<T, N>) -> bool,
    ) -> u64
    where
        T: Real,
        C: Controller<T, N>,
        S: JointSensors<T, N>,
        A: JointActuators<T, N>,
    {
        for tick in 0..max_ticks {
            let record = self.step(tracker, tick);
            let go_on = observe(&record);
            self.wait();
            if !go_on {
                return tick + 1;
            }
        }
        max_ticks
    }

    /// The first part of one period: read, tick, write. [`Board::wait`] completes it.
    pub fn step<T, C, const N: usize>(&mut self, tracker: &mut C, tick: u64) -> TickRecord<T, N>
    where
        T: Real,
        C: Controller<T, N>,
        S: JointSensors<T, N>,
        A: JointActuators<T, N>,
    {
        let dt = T::of(f64::from(self.period_ns) * 1e-9);
        let measurement = self.sensors.read();
        let started = Instant::now();
        let result = tracker.tick(&measurement, dt);
        let tick_ns = started.elapsed().as_nanos() as u64;
        let (command, fault) = match result {
            Ok(c) => (c, None),
            Err(e) => (e.safe, Some(e.fault)),
        };
        self.actuators.apply(&command.torque);
        // The idle loop's share of the period, once the command is out: the rows of
        // re-planning the configuration gives each period.
        let rows = tracker.config().extensions.replan.map_or(0, |r| r.rows_per_period as usize);
        tracker.background(rows);
        TickRecord { tick, measurement, command, fault, tick_ns }
    }

    /// The rest of the period: wait for the next one (the simulated robot moves meanwhile).
    pub fn wait(&mut self) {
        self.delay.delay_ns(self.period_ns);
    }
}
