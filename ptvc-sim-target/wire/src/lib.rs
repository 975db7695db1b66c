//! # ptvc-wire
//!
//! The serial protocol between a PTVC board (the firmware, here in QEMU) and the plant it
//! drives (the software robot on the host), one frame each way per control period.
//!
//! A frame is a [postcard] message followed by its CRC-32C (little endian), COBS-encoded and
//! ended by a zero byte: `COBS(postcard(msg) ‖ crc32c) ‖ 0x00`. COBS keeps zero out of the
//! body, so a reader finds every frame end even after a corrupt or truncated frame, and
//! CRC-32C (the table's code: Hamming distance 6 up to 5 243 bits, far above
//! [`MAX_PAYLOAD`]) refuses any 1–5 flipped bits. Both ends use this crate, so they cannot
//! disagree about the format.
//!
//! The board answers every [`ToBoard`] with one [`FromBoard`]; the plant is the clock (the
//! board ticks once per sample it is sent, as a drive whose loop runs on its sensor sample).
//! A frame that is lost, corrupt or out of sequence is, for the tracker, a missing sample
//! ([`ptvc_core::Tracker::sample_missing`]): a sensor fault with the safe command, never a
//! crash.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

use ptvc_core::limits::TorqueLimits;
use ptvc_core::supervision::TickFault;
use ptvc_core::tracker::{Command, ConfigError, Measurement, TickError, TrackerConfig};
use ptvc_core::Real;
use serde::{Deserialize, Serialize};

/// Largest postcard message (bytes), CRC excluded. The largest message is the configuration:
/// ≈ 400 bytes for 7 joints in f64 (tested), under 150 for the paper's robots in f32.
pub const MAX_PAYLOAD: usize = 512;
/// Largest frame on the wire: payload, CRC, COBS overhead (1 byte per 254) and the delimiter.
pub const MAX_FRAME: usize = MAX_PAYLOAD + 4 + MAX_PAYLOAD.div_ceil(254) + 2;

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// Plant → board.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound(serialize = "T: Serialize", deserialize = "T: Deserialize<'de>"))]
pub enum ToBoard<T: Real, const N: usize> {
    /// Build the tracker with this configuration (again, from the table's start, if it
    /// exists already). Answered by [`FromBoard::Configured`].
    Configure(TrackerConfig<T, N>),
    /// One period's sensor sample, numbered from 0 after `Configure`. Answered by
    /// [`FromBoard::Tick`].
    Sample {
        /// Sequence number.
        seq: u32,
        /// The control period (s).
        dt: T,
        /// The joint sensors' reading.
        m: Measurement<T, N>,
    },
    /// The actuators' limits changed (a drive derated and says so). Answered by
    /// [`FromBoard::LimitsSet`].
    SetLimits(TorqueLimits<T, N>),
    /// Keep a copy of the tracker's state (for measuring one state's tick many times).
    /// Answered by [`FromBoard::Done`].
    Checkpoint,
    /// Go back to the copy kept by `Checkpoint`. Answered by [`FromBoard::Done`].
    Rewind,
    /// End of the run. Answered by [`FromBoard::Report`]; the board then stops.
    Finish,
}

/// Board → plant.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound(serialize = "T: Serialize", deserialize = "T: Deserialize<'de>"))]
pub enum FromBoard<T: Real, const N: usize> {
    /// Sent once at start: the board's table, scalar and joint count, as it validated them.
    Ready(Hello),
    /// The answer to `Configure`.
    Configured(Result<(), ConfigError>),
    /// The answer to a `Sample` (or to a frame that should have been one).
    Tick(TickReply<T, N>),
    /// The answer to `SetLimits`: what [`ptvc_core::Tracker::set_limits`] returned.
    LimitsSet(Result<Option<T>, ConfigError>),
    /// The answer to `Checkpoint` and `Rewind`: whether there was a tracker (a copy) to
    /// keep (to go back to).
    Done(bool),
    /// The answer to `Finish`.
    Report(Report),
    /// A frame that was not understood outside a run (before `Configure`).
    Refused(WireError),
}

/// What a board says when it comes up: what it was built for, and the table it found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Hello {
    /// Fingerprint of the board's robot model, which must be the table's (0: the board could
    /// not read its model, e.g. a chain build's model sector; it stops). With a refused table
    /// (`rows` 0), the fingerprint in the table's header (0 if that is unreadable).
    pub fingerprint: u32,
    /// Table rows; 0 when the board refused the table in its flash sector (it then stops).
    pub rows: u32,
    /// Bytes per scalar of the board's core (4: f32, 8: f64).
    pub scalar_bytes: u8,
    /// Joints.
    pub joints: u8,
}

/// One period's answer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound(serialize = "T: Serialize", deserialize = "T: Deserialize<'de>"))]
pub struct TickReply<T: Real, const N: usize> {
    /// The sequence number the board expected (that of the sample it ticked with).
    pub seq: u32,
    /// What `Tracker::tick` (or `Tracker::sample_missing`) returned.
    pub result: Result<Command<T, N>, TickError<T, N>>,
    /// σ after the tick.
    pub sigma: T,
    /// σ̇ after the tick.
    pub sigma_dot: T,
    /// The latched fault after the tick, if any.
    pub latched: Option<TickFault>,
    /// Cost of the tick on the board, in its counter's units (retired instructions in QEMU
    /// under `-icount`; see the firmware).
    pub cost: u32,
}

/// The board's account of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Report {
    /// Ticks run.
    pub ticks: u32,
    /// Samples that were lost, corrupt or out of sequence.
    pub missing: u32,
    /// Largest tick cost.
    pub max_cost: u32,
    /// Deepest stack seen since reset (bytes), by stack painting.
    pub stack_bytes: u32,
    /// Ticks whose cost exceeded the control period.
    pub overruns: u32,
    /// Rows of re-planning done between ticks (`Tracker::background`).
    pub background_rows: u32,
    /// The total cost of the work between ticks (counts, as `max_cost`).
    pub background_cost: u32,
    /// The largest cost of one period's background work.
    pub background_max: u32,
    /// Periods whose re-planning stopped at the board's deadline for the work between ticks
    /// (the rest waited for the next period).
    pub background_deferred: u32,
}

/// Why a frame was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum WireError {
    /// Longer than [`MAX_FRAME`] before its delimiter.
    Overlong,
    /// Not valid COBS.
    Framing,
    /// The CRC does not match the body.
    Crc,
    /// The body is not a message of this protocol (for this scalar and joint count).
    Message,
    /// The message does not fit [`MAX_PAYLOAD`] or the output buffer.
    TooLarge,
    /// A valid sample, but not the one expected (one was lost, or repeated).
    Sequence,
}

/// Encodes `msg` as one frame into `out` (delimiter included); returns its length.
pub fn encode<M: Serialize>(msg: &M, out: &mut [u8]) -> Result<usize, WireError> {
    let mut n = 0;
    let mut fits = true;
    encode_to(msg, &mut |b| match out.get_mut(n) {
        Some(slot) => {
            *slot = b;
            n += 1;
        }
        None => fits = false,
    })?;
    if fits {
        Ok(n)
    } else {
        Err(WireError::TooLarge)
    }
}

/// Encodes `msg` as one frame, handing its bytes (delimiter included) to `sink` one by one:
/// a UART driver sends them as they come, and the only buffer is the message's.
pub fn encode_to<M: Serialize>(msg: &M, sink: &mut impl FnMut(u8)) -> Result<(), WireError> {
    let mut body = [0u8; MAX_PAYLOAD + 4];
    let len = postcard::to_slice(msg, &mut body[..MAX_PAYLOAD]).map_err(|_| WireError::TooLarge)?.len();
    let crc = CRC.checksum(&body[..len]).to_le_bytes();
    body[len..len + 4].copy_from_slice(&crc);
    cobs_to(&body[..len + 4], sink);
    Ok(())
}

/// COBS-encodes `raw` into `sink`, delimiter included. Each block is a code byte (1 + the
/// count of non-zero bytes that follow, up to 254 of them) and those bytes; a block shorter
/// than 254 stands for a zero after it.
fn cobs_to(raw: &[u8], sink: &mut impl FnMut(u8)) {
    let mut start = 0;
    loop {
        let run = raw[start..].iter().take(254).take_while(|&&b| b != 0).count();
        sink(run as u8 + 1);
        raw[start..start + run].iter().for_each(|&b| sink(b));
        start += run;
        if start == raw.len() {
            break;
        }
        if run < 254 {
            // Skip the zero the block stands for.
            start += 1;
        }
    }
    sink(0);
}

/// Decodes one frame (without its delimiter), in place.
pub fn decode<'a, M: Deserialize<'a>>(frame: &'a mut [u8]) -> Result<M, WireError> {
    let n = cobs::decode_in_place(frame).map_err(|_| WireError::Framing)?;
    let body = frame.get(..n).ok_or(WireError::Framing)?;
    if n < 4 {
        return Err(WireError::Framing);
    }
    let (msg, crc) = body.split_at(n - 4);
    if CRC.checksum(msg).to_le_bytes() != crc {
        return Err(WireError::Crc);
    }
    postcard::from_bytes(msg).map_err(|_| WireError::Message)
}

/// Collects bytes into frames: [`Frames::push`] returns a frame (without its delimiter) at
/// each zero byte, or the error of an overlong one. Fixed memory, no panics.
pub struct Frames {
    buf: [u8; MAX_FRAME],
    len: usize,
    overlong: bool,
}

impl Default for Frames {
    fn default() -> Self {
        Self::new()
    }
}

impl Frames {
    /// An empty collector.
    pub const fn new() -> Self {
        Frames { buf: [0; MAX_FRAME], len: 0, overlong: false }
    }

    /// Takes one byte; at a delimiter, the frame collected since the previous one.
    pub fn push(&mut self, byte: u8) -> Option<Result<&mut [u8], WireError>> {
        if byte == 0 {
            let (len, overlong) = (self.len, self.overlong);
            self.len = 0;
            self.overlong = false;
            return Some(if overlong { Err(WireError::Overlong) } else { Ok(&mut self.buf[..len]) });
        }
        match self.buf.get_mut(self.len) {
            Some(slot) => {
                *slot = byte;
                self.len += 1;
            }
            None => self.overlong = true,
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use ptvc_core::tracker::Mode;

    fn sample() -> ToBoard<f32, 2> {
        ToBoard::Sample {
            seq: 7,
            dt: 1e-3,
            m: Measurement { q: Vector2::new(0.3, -1.2), qd: Vector2::new(0.0, 2.5) },
        }
    }

    fn through(bytes: &[u8]) -> Option<Result<ToBoard<f32, 2>, WireError>> {
        let mut frames = Frames::new();
        let mut last = None;
        for &b in bytes {
            if let Some(f) = frames.push(b) {
                last = Some(f.and_then(decode));
            }
        }
        last
    }

    #[test]
    fn every_message_goes_through_and_the_largest_fits() {
        let mut out = [0u8; MAX_FRAME];
        let n = encode(&sample(), &mut out).unwrap();
        assert_eq!(out[n - 1], 0);
        assert!(out[..n - 1].iter().all(|&b| b != 0), "COBS keeps zero out of the body");
        assert_eq!(through(&out[..n]), Some(Ok(sample())));
        let mut cfg = TrackerConfig::<f64, 7>::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0));
        cfg.extensions.disturbance_observer = Some(8.0);
        cfg.supervision.consistency_tolerance = Some(1e-3);
        cfg.extensions.lookahead = Some(0.5);
        let n = encode(&ToBoard::<f64, 7>::Configure(cfg), &mut out).unwrap();
        let mut frame = out[..n - 1].to_vec();
        assert_eq!(decode::<ToBoard<f64, 7>>(&mut frame), Ok(ToBoard::Configure(cfg)));
    }

    #[test]
    fn every_single_and_double_bit_flip_and_every_truncation_is_refused() {
        let mut out = [0u8; MAX_FRAME];
        let n = encode(&sample(), &mut out).unwrap();
        let good = out[..n].to_vec();
        for i in 0..(n - 1) * 8 {
            for j in i..(n - 1) * 8 {
                let mut bad = good.clone();
                bad[i / 8] ^= 1 << (i % 8);
                if j != i {
                    bad[j / 8] ^= 1 << (j % 8);
                }
                // A flip may create a zero byte (a delimiter): then the last frame is a piece.
                assert!(through(&bad).is_none_or(|r| r.is_err()), "bits {i}, {j}: {:?}", through(&bad));
            }
        }
        for cut in 1..n - 1 {
            let mut short = good[..cut].to_vec();
            short.push(0);
            assert!(through(&short).unwrap().is_err(), "truncated at {cut}");
        }
    }

    #[test]
    fn the_streaming_cobs_encoder_agrees_with_the_cobs_crate_on_zero_runs_and_long_blocks() {
        // Bodies with zeros everywhere, none, and runs of exactly 253, 254 and 255 non-zero
        // bytes (COBS's block boundaries).
        let cases: [&[u8]; 5] = [&[0; 5], &[7; 253], &[7; 254], &[7; 255], &[1, 0, 0, 2, 0]];
        for body in cases {
            let mut with_crc = body.to_vec();
            with_crc.extend_from_slice(&CRC.checksum(body).to_le_bytes());
            // Alone (some end in zero) and with their CRC.
            for raw in [body.to_vec(), with_crc] {
                let mut ours = [0u8; 2 * MAX_FRAME];
                let mut n = 0;
                cobs_to(&raw, &mut |b| {
                    ours[n] = b;
                    n += 1;
                });
                let mut theirs = [0u8; 2 * MAX_FRAME];
                let m = cobs::encode(&raw, &mut theirs);
                assert_eq!(&ours[..n - 1], &theirs[..m], "{} bytes", raw.len());
                assert_eq!(ours[n - 1], 0);
            }
        }
    }

    #[test]
    fn an_overlong_frame_is_refused_and_the_next_one_read() {
        let mut frames = Frames::new();
        for _ in 0..MAX_FRAME + 10 {
            assert!(frames.push(1).is_none());
        }
        assert_eq!(frames.push(0).map(|r| r.err()), Some(Some(WireError::Overlong)));
        let mut out = [0u8; MAX_FRAME];
        let n = encode(&sample(), &mut out).unwrap();
        let got = out[..n].iter().filter_map(|&b| frames.push(b).map(|f| f.and_then(decode))).last();
        assert_eq!(got, Some(Ok(sample())));
    }
}
