//! The trajectory table: the bytes the host writes and the firmware keeps in flash.
//!
//! # Format (version 2, all little-endian)
//!
//! A 36-byte header followed by `rows` fixed-size rows, each sealed by its own CRC.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `b"PTVC"` |
//! | 4 | 2 | format version, `2` |
//! | 6 | 1 | scalar type: bytes per scalar, `4` (f32) or `8` (f64) |
//! | 7 | 1 | joint count N |
//! | 8 | 4 | row count (≥ 2) |
//! | 12 | 4 | row stride in bytes = (16 + 3N) × scalar size + 4 |
//! | 16 | 4 | fingerprint of the robot model the table was planned for |
//! | 20 | 4 | flags: bit 0 [`JOINT_SPACE_PATH`], bit 1 [`TOOL_ORIENTATION`]; every other bit 0 |
//! | 24 | 8 | path length s_f (f64) = s of the last row |
//! | 32 | 4 | CRC-32C of bytes 0..32 |
//!
//! Row k is its payload — the scalars s, b = ṡ², a = s̈ on [s_k, s_k+1] (0 in the last row),
//! f (N), f′ (N), f″ (N), p (3), π (3), n (3), b̂ (3), κ — followed by the CRC-32C of the row
//! index k (u32, little-endian) followed by the payload. The frame (π, n, b̂, κ) of row k
//! describes the curve on [s_k, s_k+1): at a junction of two path segments the row stores the
//! frame of the segment that starts there.
//!
//! # What the CRCs guarantee
//!
//! CRC-32C (Castagnoli, polynomial 0x1EDC6F41) has Hamming distance 6 for data words up to
//! 5 243 bits (Koopman, *32-bit cyclic redundancy codes for Internet applications*, DSN 2002),
//! and its generator has the factor (x + 1) (0x1EDC6F41 plus the x³² term has 18 terms, an
//! even number), so every odd number of flipped bits is detected at any length. A row's data
//! word is its 4 index bytes plus a payload of at most [`MAX_ROW_PAYLOAD`] = 651 bytes:
//! 8 × (4 + 651) = 5 240 ≤ 5 243 bits. Every table the writer produces obeys this bound (the
//! largest row, N = 7 in f64, is 296 bytes). Hence:
//!
//! - any pattern of at most 5 flipped bits *within one row* (payload and CRC) or within the
//!   header is detected, so every table with 1–5 flipped bits anywhere is refused, and more
//!   generally every table in which no row and not the header has more than 5 flips;
//! - every burst of at most 32 bits within a row is detected (degree-32 generator);
//! - a row moved to another position fails its CRC, since the index is part of the CRC input
//!   (a collision has probability 2⁻³²).
//!
//! The weight-2 and weight-4 part of the distance-6 claim is checked exhaustively (all pairs
//! of single-bit syndromes) for the row sizes of both paper robots and for the largest allowed
//! row in this module's tests; odd weights follow from the (x + 1) factor, also tested. Version 1 tables (one CRC-32 over the whole table, which only
//! guaranteed 2 flipped bits at that length) are refused with [`TableError::UnsupportedVersion`].
//!
//! [`Table::from_bytes`] validates everything once; afterwards [`Table::row`] decodes rows
//! in place with bounds-checked, non-panicking access.

use crate::frame::NaturalFrame;
use crate::robot::JointVector;
use crate::sample::Knot;
use crate::scalar::Real;
use core::fmt;
use core::marker::PhantomData;
use nalgebra::Vector3;

/// The table's magic bytes.
pub const MAGIC: [u8; 4] = *b"PTVC";
/// The format version this crate reads and writes.
pub const VERSION: u16 = 2;
/// Size of the header in bytes (its CRC included).
pub const HEADER_BYTES: usize = 36;
/// Bytes of the CRC that seals each row.
pub const ROW_CRC_BYTES: usize = 4;
/// Largest row payload (bytes) for which the row CRC keeps Hamming distance 6 (see the
/// module documentation).
pub const MAX_ROW_PAYLOAD: usize = 651;

/// Header flag: the path was given in joint space (waypoints or a joint CSV), so its
/// Cartesian frames are derived from FK and may be degenerate; PTVC then steers back to the
/// path in joint space ([`crate::control::joint_transversal_velocity`]).
pub const JOINT_SPACE_PATH: u32 = 1;
/// Header flag: the path fixes the tool's orientation as well as its point (a 6D path, paper
/// Section 8.4): f(s) is the inverse kinematics of both, so the reference orientation is
/// R(f(σ)), and PTVC steers the orientation back too
/// ([`crate::control::pose_transversal_velocity`]). Needs a model with a tool frame
/// ([`crate::robot::Robot::tool_frame`]).
pub const TOOL_ORIENTATION: u32 = 2;
/// Every flag this version defines.
pub const KNOWN_FLAGS: u32 = JOINT_SPACE_PATH | TOOL_ORIENTATION;

/// The CRC of the header and of every row: CRC-32C (iSCSI, Castagnoli).
pub const CRC32C: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// Number of scalars in one row for N joints.
pub const fn row_scalars(joints: usize) -> usize {
    16 + 3 * joints
}

/// Bytes of one row's payload (its scalars, without the CRC) for N joints and a scalar of
/// `scalar_bytes` bytes.
pub const fn row_payload_bytes(joints: usize, scalar_bytes: usize) -> usize {
    row_scalars(joints) * scalar_bytes
}

/// Bytes of one row as stored: payload and CRC.
pub const fn row_bytes(joints: usize, scalar_bytes: usize) -> usize {
    row_payload_bytes(joints, scalar_bytes) + ROW_CRC_BYTES
}

/// Total bytes of a table with `rows` rows.
pub const fn table_bytes(rows: usize, joints: usize, scalar_bytes: usize) -> usize {
    HEADER_BYTES + rows * row_bytes(joints, scalar_bytes)
}

/// One table row, decoded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row<T: Real, const N: usize> {
    /// Path coordinate s_k (m).
    pub s: T,
    /// Nominal b_k = ṡ² at s_k (m²/s²).
    pub b: T,
    /// Nominal path acceleration s̈ on [s_k, s_k+1] (m/s²); 0 in the last row.
    pub a: T,
    /// Joint path f(s_k) (rad).
    pub f: JointVector<T, N>,
    /// f′(s_k) (rad/m).
    pub df: JointVector<T, N>,
    /// f″(s_k) (rad/m²).
    pub ddf: JointVector<T, N>,
    /// Cartesian path point p(s_k) (m).
    pub p: Vector3<T>,
    /// Natural frame on [s_k, s_k+1).
    pub frame: NaturalFrame<T>,
}

impl<T: Real, const N: usize> Row<T, N> {
    /// The row's joint path data as an interpolation knot.
    pub fn knot(&self) -> Knot<T, N> {
        Knot { s: self.s, f: self.f, df: self.df, ddf: self.ddf }
    }
}

/// Which row field an error is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Field {
    /// s
    S,
    /// b = ṡ²
    B,
    /// a = s̈
    A,
    /// f
    F,
    /// f′
    Df,
    /// f″
    Ddf,
    /// p
    P,
    /// π
    Tangent,
    /// n
    Normal,
    /// b̂
    Binormal,
    /// κ
    Curvature,
}

/// Why a table was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum TableError {
    /// Fewer bytes than a header.
    TooShort {
        /// Bytes given.
        len: usize,
    },
    /// The first four bytes are not `PTVC`.
    BadMagic,
    /// A format version this crate does not read.
    UnsupportedVersion {
        /// Version found.
        found: u16,
    },
    /// The header's CRC does not match the header.
    HeaderCrcMismatch {
        /// CRC stored in the header.
        stored: u32,
        /// CRC of the header bytes.
        computed: u32,
    },
    /// The table's scalar type is not the tracker's.
    ScalarMismatch {
        /// Scalar bytes the reader expects.
        expected: u8,
        /// Scalar bytes found.
        found: u8,
    },
    /// The table's joint count is not the robot's.
    JointCountMismatch {
        /// Joints the reader expects.
        expected: u8,
        /// Joints found.
        found: u8,
    },
    /// Fewer than two rows.
    TooFewRows {
        /// Rows found.
        rows: u32,
    },
    /// The row size field disagrees with N and the scalar type.
    RowSizeMismatch {
        /// Expected bytes per row.
        expected: u32,
        /// Found bytes per row.
        found: u32,
    },
    /// The header sets a flag this version does not know.
    UnknownFlags {
        /// The flags found.
        flags: u32,
    },
    /// The byte length disagrees with the header.
    LengthMismatch {
        /// Length implied by the header.
        expected: usize,
        /// Bytes given.
        found: usize,
    },
    /// A row's CRC does not match its contents (a corrupted or moved row).
    RowCrcMismatch {
        /// Row index.
        row: u32,
    },
    /// A NaN or infinite value.
    NonFinite {
        /// Row index.
        row: u32,
        /// Field.
        field: Field,
    },
    /// The first row's s is not 0.
    StartNotZero,
    /// s does not strictly increase at this row.
    NotIncreasing {
        /// Row index.
        row: u32,
    },
    /// b = ṡ² < 0.
    NegativeSpeed {
        /// Row index.
        row: u32,
    },
    /// b ≠ 0 in the first or last row (the path starts and ends at rest).
    NotAtRest {
        /// Row index.
        row: u32,
    },
    /// b_k+1 − b_k ≠ 2 a_k (s_k+1 − s_k), the discretised (34).
    InconsistentAcceleration {
        /// Row index.
        row: u32,
    },
    /// A frame vector is not of unit length.
    FrameNotUnit {
        /// Row index.
        row: u32,
        /// Field.
        field: Field,
    },
    /// π, n, b̂ are not an orthonormal right-handed triple.
    FrameNotOrthogonal {
        /// Row index.
        row: u32,
    },
    /// κ < 0.
    NegativeCurvature {
        /// Row index.
        row: u32,
    },
    /// The header's path length is not the last row's s.
    PathLengthMismatch,
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match self {
            Field::S => "s",
            Field::B => "b (ṡ²)",
            Field::A => "a (s̈)",
            Field::F => "f",
            Field::Df => "f′",
            Field::Ddf => "f″",
            Field::P => "p",
            Field::Tangent => "tangent π",
            Field::Normal => "normal n",
            Field::Binormal => "binormal b",
            Field::Curvature => "curvature κ",
        };
        f.write_str(name)
    }
}

impl fmt::Display for TableError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use TableError::*;
        match *self {
            TooShort { len } => write!(f, "table too short: {len} bytes, header needs {HEADER_BYTES}"),
            BadMagic => write!(f, "not a PTVC table (bad magic)"),
            UnsupportedVersion { found } => {
                write!(f, "unsupported table version {found}, this build reads version {VERSION} (plan the table again)")
            }
            HeaderCrcMismatch { stored, computed } => {
                write!(f, "header CRC mismatch: stored {stored:#010x}, computed {computed:#010x}")
            }
            ScalarMismatch { expected, found } => {
                write!(f, "table scalar is {found}-byte, this build reads {expected}-byte")
            }
            JointCountMismatch { expected, found } => {
                write!(f, "table has {found} joints, robot has {expected}")
            }
            TooFewRows { rows } => write!(f, "table has {rows} rows, needs at least 2"),
            RowSizeMismatch { expected, found } => {
                write!(f, "row size field is {found} bytes, expected {expected}")
            }
            UnknownFlags { flags } => write!(f, "the header sets flags {flags:#x} this build does not know"),
            LengthMismatch { expected, found } => {
                write!(f, "table is {found} bytes, header implies {expected}")
            }
            RowCrcMismatch { row } => write!(f, "row {row}: CRC mismatch (corrupted or moved row)"),
            NonFinite { row, field } => write!(f, "row {row}: {field} is not finite"),
            StartNotZero => write!(f, "row 0: s must be 0"),
            NotIncreasing { row } => write!(f, "row {row}: s does not strictly increase"),
            NegativeSpeed { row } => write!(f, "row {row}: b = ṡ² is negative"),
            NotAtRest { row } => {
                write!(f, "row {row}: the path must start and end at rest (b = 0)")
            }
            InconsistentAcceleration { row } => {
                write!(f, "row {row}: b_k+1 − b_k ≠ 2 a_k Δs (eq. 34)")
            }
            FrameNotUnit { row, field } => write!(f, "row {row}: {field} is not a unit vector"),
            FrameNotOrthogonal { row } => {
                write!(f, "row {row}: frame is not orthonormal and right-handed")
            }
            NegativeCurvature { row } => write!(f, "row {row}: curvature is negative"),
            PathLengthMismatch => write!(f, "header path length differs from the last row's s"),
        }
    }
}

impl core::error::Error for TableError {}

/// A writer failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum WriteError {
    /// The output buffer is smaller than [`table_bytes`].
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        given: usize,
    },
    /// More rows or joints than the header can hold, or a row longer than
    /// [`MAX_ROW_PAYLOAD`].
    TooLarge,
}

impl fmt::Display for WriteError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            WriteError::BufferTooSmall { needed, given } => {
                write!(f, "table needs {needed} bytes, buffer has {given}")
            }
            WriteError::TooLarge => write!(f, "too many rows or joints for the table format"),
        }
    }
}

impl core::error::Error for WriteError {}

fn le_u16(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?))
}
fn le_u32(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}
fn le_f64(b: &[u8], at: usize) -> Option<f64> {
    Some(f64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

/// CRC-32C of row `index`: the index (u32 LE) followed by the payload.
pub fn row_crc(index: u32, payload: &[u8]) -> u32 {
    let mut digest = CRC32C.digest();
    digest.update(&index.to_le_bytes());
    digest.update(payload);
    digest.finalize()
}

/// The header of a table, checked on its own (magic, version, header CRC) but not against a
/// scalar type or joint count: what a tool needs to decide how to read the rest.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Header {
    /// Bytes per scalar: 4 (f32) or 8 (f64) in tables this crate writes.
    pub scalar_bytes: u8,
    /// Joint count N.
    pub joints: u8,
    /// Row count.
    pub rows: u32,
    /// Row stride in bytes (payload and CRC).
    pub row_stride: u32,
    /// Fingerprint of the robot model the table was planned for.
    pub fingerprint: u32,
    /// Path length s_f (m).
    pub path_length: f64,
    /// Flags ([`JOINT_SPACE_PATH`]).
    pub flags: u32,
}

impl Header {
    /// Reads and checks the header: length, magic, version and its CRC. No panic.
    pub fn parse(bytes: &[u8]) -> Result<Header, TableError> {
        let short = TableError::TooShort { len: bytes.len() };
        let head = bytes.get(..HEADER_BYTES).ok_or(short)?;
        if head.get(0..4) != Some(&MAGIC[..]) {
            return Err(TableError::BadMagic);
        }
        let version = le_u16(head, 4).ok_or(short)?;
        if version != VERSION {
            return Err(TableError::UnsupportedVersion { found: version });
        }
        let stored = le_u32(head, 32).ok_or(short)?;
        let computed = CRC32C.checksum(head.get(..32).ok_or(short)?);
        if stored != computed {
            return Err(TableError::HeaderCrcMismatch { stored, computed });
        }
        let flags = le_u32(head, 20).ok_or(short)?;
        if flags & !KNOWN_FLAGS != 0 {
            return Err(TableError::UnknownFlags { flags });
        }
        Ok(Header {
            scalar_bytes: *head.get(6).ok_or(short)?,
            joints: *head.get(7).ok_or(short)?,
            rows: le_u32(head, 8).ok_or(short)?,
            row_stride: le_u32(head, 12).ok_or(short)?,
            fingerprint: le_u32(head, 16).ok_or(short)?,
            path_length: le_f64(head, 24).ok_or(short)?,
            flags,
        })
    }
}

/// Recomputes and stores every CRC of a table edited in place (for tools and tests): the
/// header's and, with the stride the header gives, every whole row's. Does nothing on a
/// buffer shorter than the header.
pub fn reseal(bytes: &mut [u8]) {
    let Some(head) = bytes.get_mut(..HEADER_BYTES) else { return };
    let crc = CRC32C.checksum(&head[..32]);
    head[32..36].copy_from_slice(&crc.to_le_bytes());
    let stride = le_u32(bytes, 12).map_or(0, |s| s as usize);
    if stride <= ROW_CRC_BYTES {
        return;
    }
    let body = &mut bytes[HEADER_BYTES..];
    for (k, row) in body.chunks_exact_mut(stride).enumerate() {
        let (payload, crc) = row.split_at_mut(stride - ROW_CRC_BYTES);
        crc.copy_from_slice(&row_crc(k as u32, payload).to_le_bytes());
    }
}

/// Writes a table for a robot with `fingerprint` into `out`; returns the bytes written.
///
/// The writer does not judge the rows (the reader does); it only lays them out and seals
/// them with the CRCs. Allocation-free.
pub fn write_table<T: Real, const N: usize>(
    out: &mut [u8],
    fingerprint: u32,
    rows: &[Row<T, N>],
) -> Result<usize, WriteError> {
    write_table_with_flags(out, fingerprint, 0, rows)
}

/// [`write_table`] with header flags (e.g. [`JOINT_SPACE_PATH`]).
pub fn write_table_with_flags<T: Real, const N: usize>(
    out: &mut [u8],
    fingerprint: u32,
    flags: u32,
    rows: &[Row<T, N>],
) -> Result<usize, WriteError> {
    if flags & !KNOWN_FLAGS != 0 {
        return Err(WriteError::TooLarge);
    }
    let needed = table_bytes(rows.len(), N, T::BYTES);
    let given = out.len();
    let out = out.get_mut(..needed).ok_or(WriteError::BufferTooSmall { needed, given })?;
    if row_payload_bytes(N, T::BYTES) > MAX_ROW_PAYLOAD {
        return Err(WriteError::TooLarge);
    }
    let n_rows = u32::try_from(rows.len()).map_err(|_| WriteError::TooLarge)?;
    let joints = u8::try_from(N).map_err(|_| WriteError::TooLarge)?;
    let row_size = u32::try_from(row_bytes(N, T::BYTES)).map_err(|_| WriteError::TooLarge)?;
    let path_length = rows.last().map_or(0.0, |r| r.s.to_f64());
    let too_small = WriteError::BufferTooSmall { needed, given };
    let head = out.get_mut(..HEADER_BYTES).ok_or(too_small)?;
    head[0..4].copy_from_slice(&MAGIC);
    head[4..6].copy_from_slice(&VERSION.to_le_bytes());
    head[6] = T::TABLE_CODE;
    head[7] = joints;
    head[8..12].copy_from_slice(&n_rows.to_le_bytes());
    head[12..16].copy_from_slice(&row_size.to_le_bytes());
    head[16..20].copy_from_slice(&fingerprint.to_le_bytes());
    head[20..24].copy_from_slice(&flags.to_le_bytes());
    head[24..32].copy_from_slice(&path_length.to_le_bytes());
    let body = out.get_mut(HEADER_BYTES..).ok_or(too_small)?;
    for (row, chunk) in rows.iter().zip(body.chunks_exact_mut(row_bytes(N, T::BYTES))) {
        let mut scalars = chunk.chunks_exact_mut(T::BYTES);
        let mut put = |x: T| {
            if let Some(c) = scalars.next() {
                let _ = x.write_le(c);
            }
        };
        put(row.s);
        put(row.b);
        put(row.a);
        row.f.iter().chain(row.df.iter()).chain(row.ddf.iter()).for_each(|x| put(*x));
        let fr = &row.frame;
        row.p
            .iter()
            .chain(fr.tangent.iter())
            .chain(fr.normal.iter())
            .chain(fr.binormal.iter())
            .for_each(|x| put(*x));
        put(fr.curvature);
    }
    reseal(out);
    Ok(needed)
}

/// A validated, read-in-place view of table bytes for a robot with N joints, computing in T.
#[derive(Clone, Copy, Debug)]
pub struct Table<'a, T: Real, const N: usize> {
    body: &'a [u8],
    header: Header,
    _scalar: PhantomData<T>,
}

impl<'a, T: Real, const N: usize> Table<'a, T, N> {
    /// Validates `bytes` once — header and its CRC, sizes, every row's CRC, finite values, s
    /// strictly increasing from 0, ṡ² ≥ 0 and 0 at both ends, b and a consistent (34), unit
    /// right-handed frames, κ ≥ 0 — and returns a view that reads rows in place. O(rows) work,
    /// no allocation, no panic.
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self, TableError> {
        let len = bytes.len();
        let short = TableError::TooShort { len };
        let header = Header::parse(bytes)?;
        if header.scalar_bytes != T::TABLE_CODE {
            return Err(TableError::ScalarMismatch { expected: T::TABLE_CODE, found: header.scalar_bytes });
        }
        if usize::from(header.joints) != N {
            return Err(TableError::JointCountMismatch { expected: N as u8, found: header.joints });
        }
        if header.rows < 2 {
            return Err(TableError::TooFewRows { rows: header.rows });
        }
        let expected_row = row_bytes(N, T::BYTES) as u32;
        if header.row_stride != expected_row {
            return Err(TableError::RowSizeMismatch { expected: expected_row, found: header.row_stride });
        }
        let expected_len = (header.rows as usize)
            .checked_mul(expected_row as usize)
            .and_then(|b| b.checked_add(HEADER_BYTES))
            .unwrap_or(usize::MAX);
        if len != expected_len {
            return Err(TableError::LengthMismatch { expected: expected_len, found: len });
        }
        let body = bytes.get(HEADER_BYTES..).ok_or(short)?;
        let payload = row_payload_bytes(N, T::BYTES);
        for (k, row) in body.chunks_exact(expected_row as usize).enumerate() {
            let stored = le_u32(row, payload);
            if stored != Some(row_crc(k as u32, row.get(..payload).unwrap_or(&[]))) {
                return Err(TableError::RowCrcMismatch { row: k as u32 });
            }
        }
        let table = Table { body, header, _scalar: PhantomData };
        table.check_rows(header.path_length)?;
        Ok(table)
    }

    fn check_rows(&self, path_length: f64) -> Result<(), TableError> {
        let tol = T::FRAME_TOLERANCE;
        let last = self.rows() - 1;
        let mut prev: Option<Row<T, N>> = None;
        for k in 0..self.rows() {
            let row_id = k as u32;
            let row = self.decode(k).ok_or(TableError::TooShort { len: 0 })?;
            check_finite(&row, row_id)?;
            if k == 0 && row.s != T::zero() {
                return Err(TableError::StartNotZero);
            }
            if row.b < T::zero() {
                return Err(TableError::NegativeSpeed { row: row_id });
            }
            if (k == 0 || k == last) && row.b != T::zero() {
                return Err(TableError::NotAtRest { row: row_id });
            }
            if let Some(p) = prev {
                if !(row.s > p.s) {
                    return Err(TableError::NotIncreasing { row: row_id });
                }
                // (34) discretised: b_k+1 − b_k = 2 a_k Δs, to rounding of the scalar type.
                let (b0, b1) = (p.b.to_f64(), row.b.to_f64());
                let residual = b1 - b0 - 2.0 * p.a.to_f64() * (row.s.to_f64() - p.s.to_f64());
                if residual.abs() > 10.0 * tol * (1.0 + b0.abs() + b1.abs()) {
                    return Err(TableError::InconsistentAcceleration { row: row_id - 1 });
                }
            }
            check_frame(&row.frame, row_id, tol)?;
            prev = Some(row);
        }
        let s_f = prev.map_or(0.0, |r| r.s.to_f64());
        if (path_length - s_f).abs() > tol * (1.0 + s_f.abs()) {
            return Err(TableError::PathLengthMismatch);
        }
        Ok(())
    }

    fn decode(&self, k: usize) -> Option<Row<T, N>> {
        let size = row_bytes(N, T::BYTES);
        let start = k.checked_mul(size)?;
        let chunk = self.body.get(start..start.checked_add(row_payload_bytes(N, T::BYTES))?)?;
        let at = |i: usize| T::read_le(chunk.get(i * T::BYTES..)?);
        let vec_n = |base: usize| -> Option<JointVector<T, N>> {
            let mut v = JointVector::<T, N>::zeros();
            for (i, x) in v.iter_mut().enumerate() {
                *x = at(base + i)?;
            }
            Some(v)
        };
        let vec3 = |base: usize| Some(Vector3::new(at(base)?, at(base + 1)?, at(base + 2)?));
        let b3 = 3 + 3 * N;
        Some(Row {
            s: at(0)?,
            b: at(1)?,
            a: at(2)?,
            f: vec_n(3)?,
            df: vec_n(3 + N)?,
            ddf: vec_n(3 + 2 * N)?,
            p: vec3(b3)?,
            frame: NaturalFrame {
                tangent: vec3(b3 + 3)?,
                normal: vec3(b3 + 6)?,
                binormal: vec3(b3 + 9)?,
                curvature: at(b3 + 12)?,
            },
        })
    }

    /// Row `k`, decoded from the bytes in place; `None` past the end. O(N), no panic.
    pub fn row(&self, k: usize) -> Option<Row<T, N>> {
        if k < self.rows() {
            self.decode(k)
        } else {
            None
        }
    }

    /// Path coordinate of row `k` alone (for searching); `None` past the end.
    pub fn s(&self, k: usize) -> Option<T> {
        if k >= self.rows() {
            return None;
        }
        let at = k.checked_mul(row_bytes(N, T::BYTES))?;
        T::read_le(self.body.get(at..)?)
    }

    /// Number of rows (≥ 2).
    pub fn rows(&self) -> usize {
        self.header.rows as usize
    }

    /// Path length s_f = s of the last row.
    pub fn path_length(&self) -> T {
        self.s(self.rows().saturating_sub(1)).unwrap_or(T::zero())
    }

    /// Fingerprint of the robot model the table was planned for.
    pub fn fingerprint(&self) -> u32 {
        self.header.fingerprint
    }

    /// The validated header.
    pub fn header(&self) -> &Header {
        &self.header
    }
}

fn check_finite<T: Real, const N: usize>(row: &Row<T, N>, row_id: u32) -> Result<(), TableError> {
    let bad = |field| Err(TableError::NonFinite { row: row_id, field });
    let all = |v: &[T]| v.iter().all(|x| x.finite());
    if !row.s.finite() {
        return bad(Field::S);
    }
    if !row.b.finite() {
        return bad(Field::B);
    }
    if !row.a.finite() {
        return bad(Field::A);
    }
    let fr = &row.frame;
    let vectors: [(&[T], Field); 7] = [
        (row.f.as_slice(), Field::F),
        (row.df.as_slice(), Field::Df),
        (row.ddf.as_slice(), Field::Ddf),
        (row.p.as_slice(), Field::P),
        (fr.tangent.as_slice(), Field::Tangent),
        (fr.normal.as_slice(), Field::Normal),
        (fr.binormal.as_slice(), Field::Binormal),
    ];
    for (v, field) in vectors {
        if !all(v) {
            return bad(field);
        }
    }
    if !fr.curvature.finite() {
        return bad(Field::Curvature);
    }
    Ok(())
}

fn check_frame<T: Real>(fr: &NaturalFrame<T>, row: u32, tol: f64) -> Result<(), TableError> {
    for (v, field) in
        [(&fr.tangent, Field::Tangent), (&fr.normal, Field::Normal), (&fr.binormal, Field::Binormal)]
    {
        if (v.norm().to_f64() - 1.0).abs() > tol {
            return Err(TableError::FrameNotUnit { row, field });
        }
    }
    let handed = (fr.tangent.cross(&fr.normal) - fr.binormal).norm().to_f64();
    let dots = [fr.tangent.dot(&fr.normal), fr.tangent.dot(&fr.binormal), fr.normal.dot(&fr.binormal)];
    if handed > 3.0 * tol || dots.iter().any(|d| d.to_f64().abs() > tol) {
        return Err(TableError::FrameNotOrthogonal { row });
    }
    if fr.curvature < T::zero() {
        return Err(TableError::NegativeCurvature { row });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn rows() -> [Row<f64, 2>; 5] {
        let frame = NaturalFrame {
            tangent: Vector3::x(),
            normal: Vector3::y(),
            binormal: Vector3::z(),
            curvature: 0.5,
        };
        let row = |s: f64, b: f64, a: f64| Row {
            s,
            b,
            a,
            f: Vector2::new(0.3 + s, 1.2 - s),
            df: Vector2::new(1.0, -1.0),
            ddf: Vector2::new(0.1, 0.2),
            p: Vector3::new(s, 1.0, 0.0),
            frame,
        };
        [row(0.0, 0.0, 1.0), row(0.1, 0.2, 1.0), row(0.2, 0.4, -1.0), row(0.3, 0.2, -1.0), row(0.4, 0.0, 0.0)]
    }

    fn bytes_of<const R: usize>(rows: &[Row<f64, 2>; R]) -> std::vec::Vec<u8> {
        let mut out = std::vec![0u8; table_bytes(R, 2, 8)];
        assert_eq!(write_table(&mut out, 0xfeed, rows).unwrap(), out.len());
        out
    }

    #[test]
    fn round_trip_f64_and_f32() {
        let r = rows();
        let bytes = bytes_of(&r);
        let t = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        assert_eq!(t.rows(), 5);
        assert_eq!(t.fingerprint(), 0xfeed);
        assert_eq!(t.path_length(), 0.4);
        for (k, row) in r.iter().enumerate() {
            assert_eq!(t.row(k).unwrap(), *row);
            assert_eq!(t.s(k), Some(row.s));
        }
        assert_eq!(t.row(5), None);
        assert_eq!(t.s(5), None);

        let r32: std::vec::Vec<Row<f32, 2>> = r
            .iter()
            .map(|x| Row {
                s: x.s as f32,
                b: x.b as f32,
                a: x.a as f32,
                f: x.f.cast(),
                df: x.df.cast(),
                ddf: x.ddf.cast(),
                p: x.p.cast(),
                frame: NaturalFrame {
                    tangent: x.frame.tangent.cast(),
                    normal: x.frame.normal.cast(),
                    binormal: x.frame.binormal.cast(),
                    curvature: x.frame.curvature as f32,
                },
            })
            .collect();
        let mut out = std::vec![0u8; table_bytes(5, 2, 4)];
        write_table(&mut out, 7, &r32).unwrap();
        let t = Table::<f32, 2>::from_bytes(&out).unwrap();
        assert_eq!(t.row(3).unwrap(), r32[3]);
        assert_eq!(
            Table::<f64, 2>::from_bytes(&out).unwrap_err(),
            TableError::ScalarMismatch { expected: 8, found: 4 }
        );
        assert_eq!((row_payload_bytes(2, 4), row_bytes(2, 4)), (88, 92));
        assert_eq!((row_payload_bytes(3, 8), row_bytes(3, 8)), (200, 204));
    }

    #[test]
    fn every_header_field_is_checked() {
        let good = bytes_of(&rows());
        let edited = |at: usize, value: &[u8], reseal_it: bool| {
            let mut b = good.clone();
            b[at..at + value.len()].copy_from_slice(value);
            if reseal_it {
                reseal(&mut b);
            }
            Table::<f64, 2>::from_bytes(&b).unwrap_err()
        };
        assert_eq!(edited(0, b"PTVD", true), TableError::BadMagic);
        assert_eq!(edited(4, &1u16.to_le_bytes(), true), TableError::UnsupportedVersion { found: 1 });
        assert_eq!(edited(6, &[4], true), TableError::ScalarMismatch { expected: 8, found: 4 });
        assert_eq!(edited(7, &[3], true), TableError::JointCountMismatch { expected: 2, found: 3 });
        assert_eq!(edited(8, &1u32.to_le_bytes(), true), TableError::TooFewRows { rows: 1 });
        assert_eq!(
            edited(8, &4u32.to_le_bytes(), true),
            TableError::LengthMismatch { expected: table_bytes(4, 2, 8), found: good.len() }
        );
        assert_eq!(
            edited(12, &100u32.to_le_bytes(), true),
            TableError::RowSizeMismatch { expected: 180, found: 100 }
        );
        assert_eq!(edited(20, &[4, 0, 0, 0], true), TableError::UnknownFlags { flags: 4 });
        assert!(Table::<f64, 2>::from_bytes(&{
            let mut b = good.clone();
            b[20] = 1;
            reseal(&mut b);
            b
        })
        .is_ok_and(|t| t.header().flags == JOINT_SPACE_PATH));
        assert!(matches!(edited(32, &[0, 0, 0, 0], false), TableError::HeaderCrcMismatch { .. }));
        assert!(matches!(edited(16, &[9], false), TableError::HeaderCrcMismatch { .. }));
        assert_eq!(edited(HEADER_BYTES + 3, &[7], false), TableError::RowCrcMismatch { row: 0 });
        assert_eq!(edited(24, &0.5f64.to_le_bytes(), true), TableError::PathLengthMismatch);
        assert_eq!(Table::<f64, 2>::from_bytes(&good[..35]).unwrap_err(), TableError::TooShort { len: 35 });
        let mut longer = good.clone();
        longer.push(0);
        assert!(matches!(
            Table::<f64, 2>::from_bytes(&longer).unwrap_err(),
            TableError::LengthMismatch { .. }
        ));
        assert!(matches!(
            Table::<f64, 2>::from_bytes(&good[..good.len() - 1]).unwrap_err(),
            TableError::LengthMismatch { .. }
        ));
        assert!(Table::<f64, 3>::from_bytes(&good).is_err());
    }

    #[test]
    fn every_row_field_is_checked() {
        let check = |edit: &dyn Fn(&mut [Row<f64, 2>; 5]), expected: TableError| {
            let mut r = rows();
            edit(&mut r);
            assert_eq!(Table::<f64, 2>::from_bytes(&bytes_of(&r)).unwrap_err(), expected);
        };
        let nan = f64::NAN;
        let nf = |field| TableError::NonFinite { row: 2, field };
        check(&|r| r[2].s = nan, nf(Field::S));
        check(&|r| r[2].b = f64::INFINITY, nf(Field::B));
        check(&|r| r[2].a = nan, nf(Field::A));
        check(&|r| r[2].f[1] = nan, nf(Field::F));
        check(&|r| r[2].df[0] = nan, nf(Field::Df));
        check(&|r| r[2].ddf[1] = f64::NEG_INFINITY, nf(Field::Ddf));
        check(&|r| r[2].p[2] = nan, nf(Field::P));
        check(&|r| r[2].frame.tangent[0] = nan, nf(Field::Tangent));
        check(&|r| r[2].frame.normal[1] = nan, nf(Field::Normal));
        check(&|r| r[2].frame.binormal[2] = nan, nf(Field::Binormal));
        check(&|r| r[2].frame.curvature = nan, nf(Field::Curvature));
        check(&|r| r[0].s = 0.01, TableError::StartNotZero);
        check(&|r| r[2].s = 0.1, TableError::NotIncreasing { row: 2 });
        check(&|r| r[2].b = -0.1, TableError::NegativeSpeed { row: 2 });
        check(
            &|r| {
                r[0].b = 0.1;
                r[0].a = 0.5
            },
            TableError::NotAtRest { row: 0 },
        );
        check(
            &|r| {
                r[4].b = 0.1;
                r[3].a = -0.5
            },
            TableError::NotAtRest { row: 4 },
        );
        check(&|r| r[1].a = 1.5, TableError::InconsistentAcceleration { row: 1 });
        check(
            &|r| r[3].frame.tangent = Vector3::new(1.1, 0.0, 0.0),
            TableError::FrameNotUnit { row: 3, field: Field::Tangent },
        );
        check(
            &|r| r[3].frame.normal = Vector3::new(0.0, 0.9, 0.0),
            TableError::FrameNotUnit { row: 3, field: Field::Normal },
        );
        check(&|r| r[3].frame.binormal = -Vector3::z(), TableError::FrameNotOrthogonal { row: 3 });
        check(&|r| r[3].frame.normal = Vector3::x(), TableError::FrameNotOrthogonal { row: 3 });
        check(&|r| r[3].frame.curvature = -0.1, TableError::NegativeCurvature { row: 3 });
    }

    #[test]
    fn a_flipped_bit_anywhere_is_rejected() {
        let good = bytes_of(&rows());
        for byte in 0..good.len() {
            for bit in 0..8 {
                let mut b = good.clone();
                b[byte] ^= 1 << bit;
                assert!(
                    Table::<f64, 2>::from_bytes(&b).is_err(),
                    "flip of bit {bit} in byte {byte} accepted"
                );
            }
        }
    }

    /// The CRC-32C "syndrome" of each single-bit error in a row of `payload` bytes followed by
    /// its 4 CRC bytes: the change it makes to (computed CRC) ⊕ (stored CRC). An error pattern
    /// goes undetected exactly when the syndromes of its bits XOR to 0 (the CRC is affine).
    fn syndromes(payload: usize) -> std::vec::Vec<u32> {
        let zeros = std::vec![0u8; payload];
        let base = row_crc(0, &zeros);
        let mut out = std::vec::Vec::with_capacity(8 * (payload + 4));
        let mut flipped = zeros.clone();
        for byte in 0..payload {
            for bit in 0..8 {
                flipped[byte] ^= 1 << bit;
                out.push(row_crc(0, &flipped) ^ base);
                flipped[byte] ^= 1 << bit;
            }
        }
        out.extend((0..32).map(|bit| 1u32 << bit));
        out
    }

    /// Hamming distance ≥ 6 of the row CRC at a payload length: no 2 and no 4 bits whose
    /// syndromes cancel (odd weights cannot cancel: the generator has the factor x + 1).
    fn assert_distance_six(payload: usize) {
        let s = syndromes(payload);
        let mut singles = s.clone();
        singles.sort_unstable();
        assert!(singles[0] != 0, "a 1-bit error undetected");
        assert!(singles.windows(2).all(|w| w[0] != w[1]), "a 2-bit error undetected at {payload} B");
        let mut pairs = std::vec::Vec::with_capacity(s.len() * (s.len() - 1) / 2);
        for i in 0..s.len() {
            for j in i + 1..s.len() {
                pairs.push(s[i] ^ s[j]);
            }
        }
        pairs.sort_unstable();
        // Singles are distinct, so two equal pair-XORs come from 4 distinct bits.
        assert!(pairs.windows(2).all(|w| w[0] != w[1]), "a 4-bit error undetected at {payload} B");
    }

    #[test]
    fn crc32c_has_the_factor_x_plus_1() {
        // 0x1EDC6F41 and the x³² term: an even number of terms, so (x + 1) divides it and
        // every odd number of flipped bits changes the CRC.
        assert_eq!(crc::CRC_32_ISCSI.poly, 0x1EDC_6F41);
        assert_eq!((crc::CRC_32_ISCSI.poly.count_ones() + 1) % 2, 0);
        // Checked directly for 3 bits of a short row.
        let s = syndromes(8);
        for i in 0..s.len() {
            for j in i + 1..s.len() {
                for k in j + 1..s.len() {
                    assert_ne!(s[i] ^ s[j] ^ s[k], 0);
                }
            }
        }
    }

    #[test]
    fn row_crc_has_distance_six_for_the_rows_written() {
        // planar2 and anthropomorphic3 in f32 and f64.
        for payload in [
            row_payload_bytes(2, 4),
            row_payload_bytes(3, 4),
            row_payload_bytes(2, 8),
            row_payload_bytes(3, 8),
        ] {
            assert_distance_six(payload);
        }
    }

    #[test]
    fn row_crc_has_distance_six_up_to_the_largest_row_allowed() {
        // About 14 M pair syndromes (0.3 s in release).
        assert_distance_six(MAX_ROW_PAYLOAD);
    }

    #[test]
    fn the_writer_refuses_rows_beyond_the_guarantee() {
        assert!(row_payload_bytes(7, 8) <= MAX_ROW_PAYLOAD, "N = 7 in f64 fits");
        let rows: [Row<f64, 200>; 2] = [Row {
            s: 0.0,
            b: 0.0,
            a: 0.0,
            f: JointVector::zeros(),
            df: JointVector::zeros(),
            ddf: JointVector::zeros(),
            p: Vector3::zeros(),
            frame: rows()[0].frame,
        }; 2];
        let mut out = std::vec![0u8; table_bytes(2, 200, 8)];
        assert_eq!(write_table(&mut out, 0, &rows), Err(WriteError::TooLarge));
    }

    #[test]
    fn a_moved_row_is_refused() {
        let good = bytes_of(&rows());
        let stride = row_bytes(2, 8);
        let mut b = good.clone();
        let (r1, r2) = (HEADER_BYTES + stride, HEADER_BYTES + 2 * stride);
        let row1 = good[r1..r1 + stride].to_vec();
        b[r1..r1 + stride].copy_from_slice(&good[r2..r2 + stride]);
        b[r2..r2 + stride].copy_from_slice(&row1);
        assert_eq!(Table::<f64, 2>::from_bytes(&b).unwrap_err(), TableError::RowCrcMismatch { row: 1 });
    }

    #[test]
    fn header_parses_on_its_own() {
        let good = bytes_of(&rows());
        let h = Header::parse(&good).unwrap();
        assert_eq!((h.scalar_bytes, h.joints, h.rows, h.fingerprint, h.flags), (8, 2, 5, 0xfeed, 0));
        assert_eq!(h.path_length, 0.4);
        assert_eq!(h.row_stride as usize, row_bytes(2, 8));
        assert_eq!(Table::<f64, 2>::from_bytes(&good).unwrap().header(), &h);
    }

    #[test]
    fn writer_needs_room() {
        let mut small = [0u8; 100];
        assert_eq!(
            write_table(&mut small, 0, &rows()),
            Err(WriteError::BufferTooSmall { needed: table_bytes(5, 2, 8), given: 100 })
        );
    }
}
