//! The core on an emulated Cortex-M4F: the firmware (`ptvc-sim-target/firmware`) runs in
//! `qemu-system-arm -machine mps2-an386` with its table loaded into the table sector, and
//! [`Remote`] is its end of the serial link ([`ptvc_wire`]): a [`Controller`] whose every
//! tick is a sample frame to the board and a command frame back. The runner and the plant
//! stay on the host, unchanged, so a run over the wire and a native run are the same
//! experiment.
//!
//! Timing: QEMU runs with `-icount shift=3,sleep=off`, so every guest instruction advances
//! the board's virtual clock by 2³ = 8 ns and an idle board jumps to its next timer event;
//! the firmware's 25 MHz TIMER1 then advances one count per 5 instructions. The board
//! measures each tick on that counter and sends the count back: [`Remote::instructions`].

use crate::controller::Controller;
use ptvc_core::limits::TorqueLimits;
use ptvc_core::supervision::TickFault;
use ptvc_core::table::Table;
use ptvc_core::tracker::{Command, ConfigError, Measurement, Status, TickError, TrackerConfig};
use ptvc_core::Real;
use ptvc_wire::{decode, encode, Frames, FromBoard, Hello, Report, TickReply, ToBoard, MAX_FRAME};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::fmt;
use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, Stdio};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

/// QEMU's `-icount` shift: 2^shift ns of virtual time per instruction.
pub const ICOUNT_SHIFT: u32 = 3;
/// The board's timer clock (Hz).
const TIMER_HZ: f64 = 25e6;
/// Longest the host waits for one answer (real time) before it calls the link dead.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(20);

/// How to start the board.
#[derive(Clone, Debug)]
pub struct QemuOptions {
    /// The firmware ELF (built for the table's robot and scalar).
    pub firmware: PathBuf,
    /// Where the board's defmt log (semihosting output) goes; `None`: discarded.
    pub defmt_log: Option<PathBuf>,
    /// Corrupt one bit of every k-th sample frame on its way to the board (k ≥ 1), to
    /// exercise the link's fault path.
    pub corrupt_every: Option<u32>,
    /// The robot's model for the board's model sector: a chain build's
    /// (`ptvc_core::robot::SerialChain::write_image`); `None` for the paper robots' builds,
    /// whose model is built in.
    pub model_image: Option<Vec<u8>>,
}

/// Where the board's linker script puts the table's and the model's flash sectors.
const TABLE_ADDRESS: u32 = 0x0020_0000;
const MODEL_ADDRESS: u32 = 0x0030_0000;

/// The firmware ELF that `scripts/firmware build` writes for `robot` ("planar2",
/// "anthropomorphic3", or "chain5", "chain6" and "chain7" for URDF arms of 5–7 joints) and `scalar` ("f32", "f64"), under this workspace's `target/`.
pub fn default_firmware(robot: &str, scalar: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../target/firmware/ptvc-firmware-{robot}-{scalar}.elf"))
}

/// What went wrong with the board or the link.
#[derive(Debug)]
pub enum QemuError {
    /// QEMU could not be started.
    Launch(String),
    /// The board sent something else than the protocol expects, or nothing in time.
    Link(String),
    /// The board runs another robot, scalar or joint count than the table.
    Mismatch(String),
    /// The board refused the configuration.
    Config(ConfigError),
}

impl fmt::Display for QemuError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            QemuError::Launch(e) => write!(f, "cannot start the board in QEMU: {e}"),
            QemuError::Link(e) => write!(f, "board link: {e}"),
            QemuError::Mismatch(e) => write!(f, "wrong firmware for this table: {e}"),
            QemuError::Config(e) => write!(f, "the board refused the configuration: {e}"),
        }
    }
}

impl std::error::Error for QemuError {}

/// The host's end of the link to a board in QEMU, ticking like a local tracker.
pub struct Remote<'t, T: Real, const N: usize> {
    child: Child,
    to_board: UnixStream,
    from_board: Receiver<Vec<u8>>,
    pending: std::collections::VecDeque<u8>,
    frames: Frames,
    table: Table<'t, T, N>,
    config: TrackerConfig<T, N>,
    _files: Vec<TempFile>,
    seq: u32,
    sigma: T,
    sigma_dot: T,
    latched: Option<TickFault>,
    costs: Vec<u32>,
    corrupted: u32,
    corrupt_every: Option<u32>,
    link_error: Option<QemuError>,
}

impl<'t, T: Real + Serialize + DeserializeOwned, const N: usize> Remote<'t, T, N> {
    /// Starts QEMU with `options.firmware` and the table `bytes` (which `table` views) in the
    /// board's table sector, checks that the board runs this table's robot, scalar and joint
    /// count, and configures it with `config`.
    pub fn launch(
        options: &QemuOptions,
        bytes: &[u8],
        table: Table<'t, T, N>,
        config: TrackerConfig<T, N>,
    ) -> Result<Self, QemuError> {
        if !options.firmware.is_file() {
            return Err(QemuError::Launch(format!(
                "no firmware at {} (build it with `scripts/firmware build`)",
                options.firmware.display()
            )));
        }
        let table_file =
            TempFile::write(bytes, "ptvc").map_err(|e| QemuError::Launch(format!("table file: {e}")))?;
        let model_file = match &options.model_image {
            Some(image) => Some(
                TempFile::write(image, "model").map_err(|e| QemuError::Launch(format!("model file: {e}")))?,
            ),
            None => None,
        };
        // The link: a Unix socket this side listens on and QEMU's UART0 connects to. QEMU's
        // standard output carries the board's semihosting output (its defmt log).
        let socket = TempFile::reserve("sock");
        let listener =
            UnixListener::bind(&socket.0).map_err(|e| QemuError::Launch(format!("link socket: {e}")))?;
        let log = match &options.defmt_log {
            Some(p) => Stdio::from(
                std::fs::File::create(p).map_err(|e| QemuError::Launch(format!("{}: {e}", p.display())))?,
            ),
            None => Stdio::null(),
        };
        let mut child = Process::new("qemu-system-arm")
            .args(["-machine", "mps2-an386", "-cpu", "cortex-m4", "-display", "none", "-monitor", "none"])
            .arg("-chardev")
            .arg(format!("socket,id=link,path={}", socket.0.display()))
            .args(["-serial", "chardev:link", "-semihosting-config", "enable=on,target=native"])
            .arg("-icount")
            .arg(format!("shift={ICOUNT_SHIFT},sleep=off"))
            .arg("-kernel")
            .arg(&options.firmware)
            .arg("-device")
            .arg(format!("loader,file={},addr={TABLE_ADDRESS:#010x},force-raw=on", table_file.0.display()))
            .args(model_file.iter().flat_map(|f| {
                [
                    "-device".to_string(),
                    format!("loader,file={},addr={MODEL_ADDRESS:#010x},force-raw=on", f.0.display()),
                ]
            }))
            // Extra QEMU arguments, e.g. `-d exec,nochain -D trace.log` to profile the board.
            .args(std::env::var("PTVC_QEMU_ARGS").unwrap_or_default().split_whitespace())
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                QemuError::Launch(format!(
                    "qemu-system-arm: {e} (install the Debian package qemu-system-arm)"
                ))
            })?;
        let stream = accept(&listener, &mut child)?;
        let to_board = stream.try_clone().map_err(|e| QemuError::Launch(format!("link socket: {e}")))?;
        let mut out = stream;
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = out.read(&mut buf) {
                if n == 0 || tx.send(buf[..n].to_vec()).is_err() {
                    break;
                }
            }
        });
        let mut remote = Remote {
            child,
            to_board,
            from_board: rx,
            pending: std::collections::VecDeque::new(),
            frames: Frames::new(),
            table,
            config,
            _files: [Some(table_file), model_file, Some(socket)].into_iter().flatten().collect(),
            seq: 0,
            sigma: T::zero(),
            sigma_dot: T::zero(),
            latched: None,
            costs: Vec::new(),
            corrupted: 0,
            corrupt_every: options.corrupt_every.filter(|&k| k > 0),
            link_error: None,
        };
        match remote.receive()? {
            FromBoard::Ready(hello) => remote.check(&hello)?,
            other => return Err(QemuError::Link(format!("expected the board's hello, got {other:?}"))),
        }
        match remote.exchange(&ToBoard::Configure(config))? {
            FromBoard::Configured(Ok(())) => {}
            FromBoard::Configured(Err(e)) => return Err(QemuError::Config(e)),
            other => {
                return Err(QemuError::Link(format!("expected the configuration's answer, got {other:?}")))
            }
        }
        Ok(remote)
    }

    fn check(&self, hello: &Hello) -> Result<(), QemuError> {
        let want = (self.table.fingerprint(), std::mem::size_of::<T>() as u8, N as u8);
        let got = (hello.fingerprint, hello.scalar_bytes, hello.joints);
        if hello.rows == 0 {
            return Err(QemuError::Mismatch(format!(
                "the board refused the table (it runs {} joints in {}-byte scalars; the table has {} joints, {}-byte scalars, robot {:#010x})",
                got.2, got.1, want.2, want.1, want.0
            )));
        }
        if hello.fingerprint == 0 {
            return Err(QemuError::Mismatch(
                "the board could not read its robot model (a chain build reads it from its model sector: \
                 see `QemuOptions::model_image`)"
                    .into(),
            ));
        }
        if want != got {
            return Err(QemuError::Mismatch(format!(
                "the board runs robot {:#010x} with {} joints in {}-byte scalars; the table needs {:#010x}, {} joints, {}-byte scalars",
                got.0, got.2, got.1, want.0, want.2, want.1
            )));
        }
        Ok(())
    }

    fn send(&mut self, msg: &ToBoard<T, N>, corrupt: bool) -> Result<(), QemuError> {
        let mut out = [0u8; MAX_FRAME];
        let n = encode(msg, &mut out).map_err(|e| QemuError::Link(format!("encode: {e:?}")))?;
        if corrupt {
            // One flipped bit in the body, never one that makes a delimiter (which would
            // split the frame in two and the board answer twice).
            let i = n / 2;
            out[i] ^= if out[i] == 1 { 2 } else { 1 };
        }
        self.to_board
            .write_all(&out[..n])
            .and_then(|()| self.to_board.flush())
            .map_err(|e| QemuError::Link(format!("write: {e}")))
    }

    fn receive(&mut self) -> Result<FromBoard<T, N>, QemuError> {
        let deadline = Instant::now() + ANSWER_TIMEOUT;
        loop {
            while let Some(byte) = self.pending.pop_front() {
                if let Some(frame) = self.frames.push(byte) {
                    let frame = frame.map_err(|e| QemuError::Link(format!("frame: {e:?}")))?;
                    return decode(frame).map_err(|e| QemuError::Link(format!("answer refused: {e:?}")));
                }
            }
            let left = deadline.saturating_duration_since(Instant::now());
            match self.from_board.recv_timeout(left) {
                Ok(bytes) => self.pending.extend(bytes),
                Err(RecvTimeoutError::Timeout) => {
                    return Err(QemuError::Link(format!("no answer in {} s", ANSWER_TIMEOUT.as_secs())))
                }
                Err(RecvTimeoutError::Disconnected) => {
                    let status = self.child.try_wait().ok().flatten();
                    return Err(QemuError::Link(format!("the board stopped ({status:?})")));
                }
            }
        }
    }

    fn exchange(&mut self, msg: &ToBoard<T, N>) -> Result<FromBoard<T, N>, QemuError> {
        self.send(msg, false)?;
        self.receive()
    }

    fn remote_tick(&mut self, m: &Measurement<T, N>, dt: T) -> Result<TickReply<T, N>, QemuError> {
        let seq = self.seq;
        let corrupt = self.corrupt_every.is_some_and(|k| seq % k == k - 1);
        self.corrupted += u32::from(corrupt);
        self.send(&ToBoard::Sample { seq, dt, m: *m }, corrupt)?;
        match self.receive()? {
            FromBoard::Tick(reply) if reply.seq == seq => {
                self.seq += 1;
                Ok(reply)
            }
            other => Err(QemuError::Link(format!("expected the answer to sample {seq}, got {other:?}"))),
        }
    }

    /// Keeps a copy of the board's tracker state ([`Remote::rewind`] goes back to it).
    pub fn checkpoint(&mut self) -> Result<(), QemuError> {
        match self.exchange(&ToBoard::Checkpoint)? {
            FromBoard::Done(true) => Ok(()),
            other => Err(QemuError::Link(format!("checkpoint: got {other:?}"))),
        }
    }

    /// Puts the board's tracker back to the state [`Remote::checkpoint`] kept.
    pub fn rewind(&mut self) -> Result<(), QemuError> {
        match self.exchange(&ToBoard::Rewind)? {
            FromBoard::Done(true) => Ok(()),
            other => Err(QemuError::Link(format!("rewind: got {other:?}"))),
        }
    }

    /// Ends the run: the board's report (ticks, lost samples, worst cost, stack depth), then
    /// QEMU exits.
    pub fn finish(mut self) -> Result<Report, QemuError> {
        if let Some(e) = self.link_error.take() {
            return Err(e);
        }
        let report = match self.exchange(&ToBoard::Finish)? {
            FromBoard::Report(r) => r,
            other => return Err(QemuError::Link(format!("expected the report, got {other:?}"))),
        };
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return Ok(report);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Err(QemuError::Link("the board did not stop after its report".into()))
    }

    /// The first link failure of a tick, if any (ticks after it return the safe refusal).
    pub fn link_error(&self) -> Option<&QemuError> {
        self.link_error.as_ref()
    }

    /// Every tick's cost in board timer counts, in order.
    pub fn costs(&self) -> &[u32] {
        &self.costs
    }

    /// Retired instructions per board timer count (5 at shift 3: 25 MHz against 8 ns).
    pub fn instructions_per_count() -> f64 {
        1e9 / TIMER_HZ / f64::from(1u32 << ICOUNT_SHIFT)
    }

    /// Every tick's cost in retired Thumb-2 instructions (resolution: one timer count).
    pub fn instructions(&self) -> Vec<f64> {
        self.costs.iter().map(|&c| f64::from(c) * Self::instructions_per_count()).collect()
    }

    /// Sample frames corrupted on purpose so far.
    pub fn corrupted(&self) -> u32 {
        self.corrupted
    }

    /// The refusal the runner sees once the link has failed: zero torque, σ held.
    fn dead_link(&self) -> TickError<T, N> {
        let diagnostics = ptvc_core::tracker::Diagnostics {
            sigma: self.sigma,
            sigma_dot: T::zero(),
            sigma_ddot: T::zero(),
            gamma: T::zero(),
            s_dot_nominal: T::zero(),
            bounds: ptvc_core::control::AccelerationBounds {
                lower: T::zero(),
                upper: T::zero(),
                lower_joint: None,
                upper_joint: None,
            },
            bounds_empty: false,
            torque_clipped: false,
            transversal: nalgebra::SVector::zeros(),
            feedback_scale: T::zero(),
            empty_bound_ticks: 0,
            feedback_scaled_ticks: 0,
        };
        TickError {
            fault: TickFault::MissingSample,
            safe: Command { torque: nalgebra::SVector::zeros(), status: Status::Faulted, diagnostics },
        }
    }
}

impl<T: Real, const N: usize> Drop for Remote<'_, T, N> {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

impl<T: Real + Serialize + DeserializeOwned, const N: usize> Controller<T, N> for Remote<'_, T, N> {
    fn tick(&mut self, m: &Measurement<T, N>, dt: T) -> Result<Command<T, N>, TickError<T, N>> {
        if self.link_error.is_some() {
            return Err(self.dead_link());
        }
        match self.remote_tick(m, dt) {
            Ok(reply) => {
                self.sigma = reply.sigma;
                self.sigma_dot = reply.sigma_dot;
                self.latched = reply.latched;
                self.costs.push(reply.cost);
                reply.result
            }
            Err(e) => {
                self.link_error = Some(e);
                Err(self.dead_link())
            }
        }
    }
    fn table(&self) -> Table<'_, T, N> {
        self.table
    }
    fn config(&self) -> &TrackerConfig<T, N> {
        &self.config
    }
    fn set_limits(&mut self, limits: TorqueLimits<T, N>) -> Result<Option<T>, ConfigError> {
        match self.exchange(&ToBoard::SetLimits(limits)) {
            Ok(FromBoard::LimitsSet(result)) => {
                if result.is_ok() {
                    self.config.limits = limits;
                }
                result
            }
            Ok(other) => {
                self.link_error =
                    Some(QemuError::Link(format!("expected the limits' answer, got {other:?}")));
                Err(ConfigError::InvalidParameter)
            }
            Err(e) => {
                self.link_error = Some(e);
                Err(ConfigError::InvalidParameter)
            }
        }
    }
    fn latched_fault(&self) -> Option<TickFault> {
        self.latched
    }
    fn sigma(&self) -> T {
        self.sigma
    }
    fn sigma_dot(&self) -> T {
        self.sigma_dot
    }
}

/// Waits (10 s at most) for QEMU to connect to the link socket; QEMU's complaint if it exits
/// first.
fn accept(listener: &UnixListener, child: &mut Child) -> Result<UnixStream, QemuError> {
    listener.set_nonblocking(true).map_err(|e| QemuError::Launch(format!("link socket: {e}")))?;
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        match listener.accept() {
            Ok((stream, _)) => {
                stream.set_nonblocking(false).map_err(|e| QemuError::Launch(format!("link socket: {e}")))?;
                return Ok(stream);
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => return Err(QemuError::Launch(format!("link socket: {e}"))),
        }
        if let Ok(Some(status)) = child.try_wait() {
            let mut why = String::new();
            if let Some(mut err) = child.stderr.take() {
                let _ = err.read_to_string(&mut why);
            }
            return Err(QemuError::Launch(format!("QEMU exited ({status}): {}", why.trim())));
        }
        if Instant::now() > deadline {
            return Err(QemuError::Launch("QEMU did not connect to the link in 10 s".into()));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// A path in the temporary directory, removed when dropped (the table QEMU's loader reads,
/// the link's socket).
struct TempFile(PathBuf);

impl TempFile {
    fn reserve(extension: &str) -> Self {
        use std::sync::atomic::{AtomicU32, Ordering};
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        TempFile(std::env::temp_dir().join(format!("ptvc-board-{}-{n}.{extension}", std::process::id())))
    }

    fn write(bytes: &[u8], extension: &str) -> std::io::Result<Self> {
        let file = Self::reserve(extension);
        std::fs::write(&file.0, bytes)?;
        Ok(file)
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}
