//! The table reader against the outside world: random bytes and mutations of a real table
//! (bit flips, truncation, extension, swapped rows, NaN/inf fields, non-monotone s, N or scalar
//! mismatch, another robot's fingerprint). Zero panics; every bad table is refused with its own
//! error. The default 256 cases per property run in CI; a longer run is
//! `PROPTEST_CASES=100000 cargo test --release -p ptvc-tests --test table_fuzz`.

use proptest::prelude::*;
use ptvc_core::limits::TorqueLimits;
use ptvc_core::robot::{Planar2, Robot};
use ptvc_core::table::{reseal, row_bytes, Field, Table, TableError, HEADER_BYTES};
use ptvc_core::tracker::{ConfigError, Mode, Tracker, TrackerConfig};
use ptvc_host::arm::planar2;
use ptvc_host::pipeline;
use ptvc_host::scenario::Scenario;
use std::collections::HashSet;
use std::sync::OnceLock;

/// A real table: s1 planned on 200 intervals, f32.
fn real_table() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let path = format!("{}/../scenarios/s1-circle.toml", env!("CARGO_MANIFEST_DIR"));
        let sc = Scenario::load(std::path::Path::new(&path)).unwrap();
        let arm = planar2(&sc.robot).unwrap();
        pipeline::plan(&sc, arm, Some(200)).unwrap().table::<f32>(arm.fingerprint()).unwrap()
    })
}

const ROW: usize = row_bytes(2, 4);

fn rows() -> usize {
    (real_table().len() - HEADER_BYTES) / ROW
}

fn scalar_at(row: usize, index: usize) -> usize {
    HEADER_BYTES + row * ROW + index * 4
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..4096)) {
        let _ = Table::<f32, 2>::from_bytes(&bytes);
        let _ = Table::<f64, 3>::from_bytes(&bytes);
    }

    #[test]
    fn random_bytes_behind_a_valid_header_never_panic(body in prop::collection::vec(any::<u8>(), 0..2048), rows in 0u32..40) {
        let mut bytes = real_table()[..HEADER_BYTES].to_vec();
        bytes[8..12].copy_from_slice(&rows.to_le_bytes());
        bytes.extend(body);
        reseal(&mut bytes);
        let _ = Table::<f32, 2>::from_bytes(&bytes);
    }

    #[test]
    fn any_flipped_bits_are_refused(flips in prop::collection::vec((0usize..usize::MAX, 0u8..8), 1..6)) {
        let mut bytes = real_table().to_vec();
        let n = bytes.len();
        let mut seen = HashSet::new();
        for (at, bit) in flips {
            if seen.insert((at % n, bit)) {
                bytes[at % n] ^= 1 << bit;
            }
        }
        // An even number of flips of the same bit cancels; only distinct flips count.
        prop_assert!(Table::<f32, 2>::from_bytes(&bytes).is_err());
    }

    #[test]
    fn truncation_and_extension_are_refused(cut in 1usize..4000, extra in prop::collection::vec(any::<u8>(), 1..64)) {
        let bytes = real_table();
        let short = &bytes[..bytes.len().saturating_sub(cut)];
        let e = Table::<f32, 2>::from_bytes(short).unwrap_err();
        prop_assert!(matches!(e, TableError::TooShort { .. } | TableError::LengthMismatch { .. }), "{e:?}");
        let mut long = bytes.to_vec();
        long.extend(&extra);
        prop_assert!(matches!(Table::<f32, 2>::from_bytes(&long).unwrap_err(), TableError::LengthMismatch { .. }), "extension");
    }

    #[test]
    fn swapped_rows_are_refused(a in 0usize..201, b in 0usize..201) {
        prop_assume!(a != b);
        let mut bytes = real_table().to_vec();
        let (a, b) = (a.min(b), a.max(b));
        let row_a = bytes[HEADER_BYTES + a * ROW..HEADER_BYTES + (a + 1) * ROW].to_vec();
        let row_b = bytes[HEADER_BYTES + b * ROW..HEADER_BYTES + (b + 1) * ROW].to_vec();
        bytes[HEADER_BYTES + a * ROW..HEADER_BYTES + (a + 1) * ROW].copy_from_slice(&row_b);
        bytes[HEADER_BYTES + b * ROW..HEADER_BYTES + (b + 1) * ROW].copy_from_slice(&row_a);
        prop_assert_eq!(Table::<f32, 2>::from_bytes(&bytes).unwrap_err(), TableError::RowCrcMismatch { row: a as u32 });
        reseal(&mut bytes);
        let e = Table::<f32, 2>::from_bytes(&bytes).unwrap_err();
        prop_assert!(
            matches!(
                e,
                TableError::StartNotZero
                    | TableError::NotIncreasing { .. }
                    | TableError::NotAtRest { .. }
                    | TableError::InconsistentAcceleration { .. }
            ),
            "{e:?}"
        );
    }

    #[test]
    fn non_finite_fields_are_named(row in 0usize..201, index in 0usize..22, kind in 0usize..3) {
        let mut bytes = real_table().to_vec();
        let value = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][kind];
        let at = scalar_at(row, index);
        bytes[at..at + 4].copy_from_slice(&value.to_le_bytes());
        reseal(&mut bytes);
        let field = match index {
            0 => Field::S, 1 => Field::B, 2 => Field::A, 3..=4 => Field::F, 5..=6 => Field::Df, 7..=8 => Field::Ddf,
            9..=11 => Field::P, 12..=14 => Field::Tangent, 15..=17 => Field::Normal, 18..=20 => Field::Binormal,
            _ => Field::Curvature,
        };
        prop_assert_eq!(Table::<f32, 2>::from_bytes(&bytes).unwrap_err(), TableError::NonFinite { row: row as u32, field });
    }

    #[test]
    fn non_monotone_s_is_refused(row in 1usize..200, back in 0.0f32..1.0) {
        let mut bytes = real_table().to_vec();
        let prev = f32::from_le_bytes(bytes[scalar_at(row - 1, 0)..scalar_at(row - 1, 0) + 4].try_into().unwrap());
        let at = scalar_at(row, 0);
        bytes[at..at + 4].copy_from_slice(&(prev - back).to_le_bytes());
        reseal(&mut bytes);
        prop_assert_eq!(Table::<f32, 2>::from_bytes(&bytes).unwrap_err(), TableError::NotIncreasing { row: row as u32 });
    }
}

/// (row, byte within the row, bit) → byte offset in the table.
fn at(row: usize, byte: usize) -> usize {
    HEADER_BYTES + row * ROW + byte
}

#[test]
fn the_three_bit_pattern_that_format_1_missed_is_refused() {
    // In format 1 (one CRC-32/ISO-HDLC over the 17 720-byte table) flipping byte 44 bit 0,
    // byte 13245 bit 3 and byte 16339 bit 0 of this table went undetected, and row 185's f′
    // was 4× off. The same bits of the same rows now lie in three rows with CRCs of their own.
    // Format 1: header 32 bytes, rows of 88 bytes, CRC over bytes 0..20 and 24..end.
    let v1 = |offset: usize| (offset - 32) / 88;
    assert_eq!([v1(44), v1(13245), v1(16339)], [0, 150, 185]);
    // That pattern is a codeword of CRC-32/ISO-HDLC at format 1's length: proof that the old
    // check could not see it (the CRC is affine: crc(x ⊕ e) = crc(x) ⊕ crc(e) ⊕ crc(0)).
    let crc32 = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
    let mut e = vec![0u8; 17_720 - 4];
    for (offset, bit) in [(44usize, 0u8), (13245, 3), (16339, 0)] {
        e[offset - 4] ^= 1 << bit; // the 4 CRC bytes at 20..24 are not in the CRC input
    }
    assert_eq!(crc32.checksum(&e), crc32.checksum(&vec![0u8; e.len()]), "undetected by format 1");
    let mut bytes = real_table().to_vec();
    for (row, byte, bit) in [(0, 12, 0), (150, 13, 3), (185, 27, 0)] {
        bytes[at(row, byte)] ^= 1 << bit;
    }
    assert_eq!(Table::<f32, 2>::from_bytes(&bytes).unwrap_err(), TableError::RowCrcMismatch { row: 0 });
}

#[test]
fn every_flip_of_one_or_two_bits_in_a_row_is_refused() {
    // Exhaustive: every single bit of the table, and every pair of bits within rows 0, 100 and
    // the last row and within the header (the guarantee is per row: up to 5 flipped bits in
    // any one row or the header, see the format's documentation).
    let good = real_table();
    let mut bytes = good.to_vec();
    for byte in 0..bytes.len() {
        for bit in 0..8 {
            bytes[byte] ^= 1 << bit;
            assert!(Table::<f32, 2>::from_bytes(&bytes).is_err(), "flip of byte {byte} bit {bit} accepted");
            bytes[byte] ^= 1 << bit;
        }
    }
    let last = rows() - 1;
    let spans =
        [(0, HEADER_BYTES), (at(0, 0), at(1, 0)), (at(100, 0), at(101, 0)), (at(last, 0), good.len())];
    for (lo, hi) in spans {
        let bits: Vec<(usize, u8)> = (lo..hi).flat_map(|b| (0..8).map(move |k| (b, k))).collect();
        for (i, &(b1, k1)) in bits.iter().enumerate() {
            for &(b2, k2) in &bits[i + 1..] {
                bytes[b1] ^= 1 << k1;
                bytes[b2] ^= 1 << k2;
                assert!(
                    Table::<f32, 2>::from_bytes(&bytes).is_err(),
                    "flips ({b1},{k1}) ({b2},{k2}) accepted"
                );
                bytes[b1] ^= 1 << k1;
                bytes[b2] ^= 1 << k2;
            }
        }
    }
}

#[test]
fn joint_count_scalar_and_robot_mismatches_are_named() {
    let bytes = real_table();
    assert_eq!(rows(), 201);
    assert_eq!(
        Table::<f64, 2>::from_bytes(bytes).unwrap_err(),
        TableError::ScalarMismatch { expected: 8, found: 4 }
    );
    assert_eq!(
        Table::<f32, 3>::from_bytes(bytes).unwrap_err(),
        TableError::JointCountMismatch { expected: 3, found: 2 }
    );
    let table = Table::<f32, 2>::from_bytes(bytes).unwrap();
    let other = Planar2 { m2: 1.3, ..Planar2::<f32>::paper() };
    let cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0));
    match Tracker::new(other, table, cfg) {
        Err(ConfigError::RobotMismatch { robot, table: t }) => {
            assert_eq!(robot, other.fingerprint());
            assert_eq!(t, Planar2::<f32>::paper().fingerprint());
        }
        Err(other) => panic!("wrong error {other:?}"),
        Ok(_) => panic!("a table for another robot was accepted"),
    }
}
