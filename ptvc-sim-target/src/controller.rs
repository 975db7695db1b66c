//! What the board loop and the runner need of a tracker, so that the same experiment runs
//! the core in this process ([`Tracker`]) or on a board at the other end of a serial link
//! ([`crate::qemu::Remote`]).

use ptvc_core::limits::TorqueLimits;
use ptvc_core::robot::Robot;
use ptvc_core::supervision::TickFault;
use ptvc_core::table::Table;
use ptvc_core::tracker::{Command, ConfigError, Measurement, TickError, Tracker, TrackerConfig};
use ptvc_core::Real;

/// A path tracker the board can tick.
pub trait Controller<T: Real, const N: usize> {
    /// One period: [`Tracker::tick`].
    fn tick(&mut self, m: &Measurement<T, N>, dt: T) -> Result<Command<T, N>, TickError<T, N>>;
    /// The table tracked.
    fn table(&self) -> Table<'_, T, N>;
    /// The configuration it runs.
    fn config(&self) -> &TrackerConfig<T, N>;
    /// [`Tracker::set_limits`].
    fn set_limits(&mut self, limits: TorqueLimits<T, N>) -> Result<Option<T>, ConfigError>;
    /// [`Tracker::latched_fault`].
    fn latched_fault(&self) -> Option<TickFault>;
    /// [`Tracker::sigma`].
    fn sigma(&self) -> T;
    /// [`Tracker::sigma_dot`].
    fn sigma_dot(&self) -> T;
    /// [`Tracker::background`]: the idle loop's work after the command is out; none by default.
    fn background(&mut self, _rows: usize) -> usize {
        0
    }
}

impl<T: Real, R: Robot<T, N>, const N: usize, const P: usize> Controller<T, N> for Tracker<'_, T, R, N, P> {
    fn tick(&mut self, m: &Measurement<T, N>, dt: T) -> Result<Command<T, N>, TickError<T, N>> {
        Tracker::tick(self, m, dt)
    }
    fn table(&self) -> Table<'_, T, N> {
        *Tracker::table(self)
    }
    fn config(&self) -> &TrackerConfig<T, N> {
        Tracker::config(self)
    }
    fn set_limits(&mut self, limits: TorqueLimits<T, N>) -> Result<Option<T>, ConfigError> {
        Tracker::set_limits(self, limits)
    }
    fn latched_fault(&self) -> Option<TickFault> {
        Tracker::latched_fault(self)
    }
    fn sigma(&self) -> T {
        Tracker::sigma(self)
    }
    fn sigma_dot(&self) -> T {
        Tracker::sigma_dot(self)
    }
    fn background(&mut self, rows: usize) -> usize {
        Tracker::background(self, rows)
    }
}
