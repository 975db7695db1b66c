//! The chain's description as bytes, for a firmware that keeps its robot's model in a flash
//! sector of its own (as it keeps the trajectory table), written by the host from the URDF.
//!
//! Layout, little-endian: the magic `PTVCCHN2` (8 bytes), the joint count N (u32), then the
//! description as f64 — per joint its frame rotation (9, column-major), translation (3), unit
//! axis (3), mass (1), centre of mass (3) and inertia about it (9, column-major); then the tool
//! rotation (9), tool translation (3) and gravity (3); then each joint's armature (N) — and
//! last the CRC-32C of every byte before it (u32). (`PTVCCHN1` images, without the armature,
//! are refused by their magic.) [`SerialChain::from_image`] gives back the very chain (in f64 the same
//! bits, so the same fingerprint; in f32 the same as [`SerialChain::cast`] of it).

use super::{ChainError, ChainJoint, SerialChain};
use crate::scalar::Real;
use crate::table::CRC32C;
use nalgebra::{Matrix3, Vector3};

/// The first bytes of an image.
pub const CHAIN_IMAGE_MAGIC: [u8; 8] = *b"PTVCCHN2";

/// Numbers per joint (the armature included) and after the joints in an image.
const PER_JOINT: usize = 29;
const TAIL: usize = 15;

/// Why [`SerialChain::from_image`] refused an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ChainImageError {
    /// Fewer bytes than an image of N joints takes (`needed`).
    Short {
        /// Bytes an image of this chain's N takes.
        needed: usize,
    },
    /// The bytes do not start with [`CHAIN_IMAGE_MAGIC`].
    Magic,
    /// The image describes `found` joints, this chain type has `expected`.
    Joints {
        /// The image's joint count.
        found: u32,
        /// N.
        expected: u32,
    },
    /// The stored CRC-32C is not that of the bytes before it.
    Crc {
        /// The stored CRC.
        stored: u32,
        /// The CRC of the bytes.
        computed: u32,
    },
    /// A number of the description is not finite (its index among the f64s).
    NotFinite(usize),
    /// Joint `.0`'s axis is not of unit length (an image holds the axes
    /// [`SerialChain::new`] normalised).
    NotUnitAxis(usize),
    /// The description is not a chain [`SerialChain::new`] accepts.
    Chain(ChainError),
}

impl core::fmt::Display for ChainImageError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ChainImageError::Short { needed } => {
                write!(f, "a chain image of this joint count takes {needed} bytes")
            }
            ChainImageError::Magic => write!(f, "not a chain image (no PTVCCHN1 magic)"),
            ChainImageError::Joints { found, expected } => {
                write!(f, "the image describes {found} joints, the firmware's chain has {expected}")
            }
            ChainImageError::Crc { stored, computed } => {
                write!(f, "chain image CRC mismatch: stored {stored:#010x}, computed {computed:#010x}")
            }
            ChainImageError::NotFinite(i) => write!(f, "chain image number {i} is not finite"),
            ChainImageError::NotUnitAxis(i) => {
                write!(f, "chain image: joint {i}'s axis is not a unit vector")
            }
            ChainImageError::Chain(e) => write!(f, "chain image: {e}"),
        }
    }
}

impl<T: Real, const N: usize> SerialChain<T, N> {
    /// Bytes of this chain's image: magic, N, the description's 29 N + 15 f64, CRC.
    pub const IMAGE_BYTES: usize = CHAIN_IMAGE_MAGIC.len() + 4 + (PER_JOINT * N + TAIL) * 8 + 4;

    /// Writes the chain's image into `out` (at least [`Self::IMAGE_BYTES`]) and returns its
    /// length, or `None` if `out` is too short.
    pub fn write_image(&self, out: &mut [u8]) -> Option<usize> {
        let out = out.get_mut(..Self::IMAGE_BYTES)?;
        out[..8].copy_from_slice(&CHAIN_IMAGE_MAGIC);
        out[8..12].copy_from_slice(&(N as u32).to_le_bytes());
        let body_end = Self::IMAGE_BYTES - 4;
        let mut slots = out[12..body_end].chunks_exact_mut(8);
        let mut put = |x: T| {
            if let Some(slot) = slots.next() {
                slot.copy_from_slice(&x.to_f64().to_le_bytes());
            }
        };
        for j in &self.joints {
            j.rotation.iter().chain(j.translation.iter()).chain(j.axis.iter()).for_each(|&x| put(x));
            put(j.mass);
            j.com.iter().chain(j.inertia.iter()).for_each(|&x| put(x));
        }
        self.tool_rotation
            .iter()
            .chain(self.tool_translation.iter())
            .chain(self.gravity.iter())
            .for_each(|&x| put(x));
        self.armature.iter().for_each(|&x| put(x));
        let sum = CRC32C.checksum(&out[..body_end]);
        out[body_end..].copy_from_slice(&sum.to_le_bytes());
        Some(Self::IMAGE_BYTES)
    }

    /// The chain an image describes (its first [`Self::IMAGE_BYTES`] bytes; what follows is
    /// not read), checked as [`SerialChain::new`] checks a description, and its axes of unit
    /// length as `new` leaves them.
    pub fn from_image(bytes: &[u8]) -> Result<Self, ChainImageError> {
        let needed = Self::IMAGE_BYTES;
        let image = bytes.get(..needed).ok_or(ChainImageError::Short { needed })?;
        let (head, rest) = image.split_at(CHAIN_IMAGE_MAGIC.len() + 4);
        if head[..8] != CHAIN_IMAGE_MAGIC[..] {
            return Err(ChainImageError::Magic);
        }
        let word = |b: &[u8]| u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        let found = word(&head[8..]);
        if found as usize != N {
            return Err(ChainImageError::Joints { found, expected: N as u32 });
        }
        let (body, crc) = rest.split_at(rest.len() - 4);
        let (stored, computed) = (word(crc), CRC32C.checksum(&image[..needed - 4]));
        if stored != computed {
            return Err(ChainImageError::Crc { stored, computed });
        }
        let mut numbers = body
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]));
        let mut index = 0;
        let mut next = || -> Result<f64, ChainImageError> {
            let x = numbers.next().unwrap_or(f64::NAN);
            index += 1;
            if x.is_finite() {
                Ok(x)
            } else {
                Err(ChainImageError::NotFinite(index - 1))
            }
        };
        let matrix = |next: &mut dyn FnMut() -> Result<f64, ChainImageError>| -> Result<Matrix3<f64>, ChainImageError> {
            let mut m = Matrix3::zeros();
            for x in m.iter_mut() {
                *x = next()?;
            }
            Ok(m)
        };
        let vector = |next: &mut dyn FnMut() -> Result<f64, ChainImageError>| -> Result<Vector3<f64>, ChainImageError> {
            Ok(Vector3::new(next()?, next()?, next()?))
        };
        let zero = ChainJoint {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
            axis: Vector3::z(),
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
        };
        let mut joints = [zero; N];
        for j in joints.iter_mut() {
            j.rotation = matrix(&mut next)?;
            j.translation = vector(&mut next)?;
            j.axis = vector(&mut next)?;
            j.mass = next()?;
            j.com = vector(&mut next)?;
            j.inertia = matrix(&mut next)?;
        }
        let tool_rotation = matrix(&mut next)?;
        let tool_translation = vector(&mut next)?;
        let gravity = vector(&mut next)?;
        let mut armature = crate::robot::JointVector::<f64, N>::zeros();
        for a in armature.iter_mut() {
            *a = next()?;
        }
        super::check_armature(&armature).map_err(ChainImageError::Chain)?;
        let checked = SerialChain::<f64, N>::new(joints, tool_rotation, tool_translation, gravity)
            .map_err(ChainImageError::Chain)?;
        // `new` normalised the axes again, which can move their last bits: keep the image's
        // own (so that the model, and its fingerprint, are the bits the host wrote) where
        // they were unit already.
        for (i, (read, unit)) in joints.iter().zip(checked.joints()).enumerate() {
            if (read.axis - unit.axis).amax() > 4.0 * f64::EPSILON {
                return Err(ChainImageError::NotUnitAxis(i));
            }
        }
        Ok(SerialChain::<f64, N>::build_with(joints, tool_rotation, tool_translation, gravity, armature)
            .cast())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::Robot;

    /// An image with the f64 at `index` of the description set to `x`, its CRC made good.
    fn with_number(image: &[u8], index: usize, x: f64) -> [u8; SerialChain::<f64, 6>::IMAGE_BYTES] {
        let mut out = [0u8; SerialChain::<f64, 6>::IMAGE_BYTES];
        out.copy_from_slice(image);
        let at = 12 + 8 * index;
        out[at..at + 8].copy_from_slice(&x.to_le_bytes());
        let end = out.len() - 4;
        let sum = CRC32C.checksum(&out[..end]);
        out[end..].copy_from_slice(&sum.to_le_bytes());
        out
    }

    #[test]
    fn an_image_gives_back_the_chain_bit_for_bit() {
        let armature = crate::robot::JointVector::<f64, 6>::from_fn(|i, _| 0.01 * i as f64);
        let chain = crate::robot::tests::odd_chain().with_armature(&armature).unwrap();
        let mut image = [0u8; SerialChain::<f64, 6>::IMAGE_BYTES + 3];
        assert_eq!(chain.write_image(&mut image[..10]), None, "too short a buffer");
        assert_eq!(chain.write_image(&mut image), Some(SerialChain::<f64, 6>::IMAGE_BYTES));
        let back = SerialChain::<f64, 6>::from_image(&image).unwrap();
        assert_eq!(back, chain);
        assert_eq!(back.fingerprint(), chain.fingerprint());
        // In f32, what the host's f32 copy is.
        let single = SerialChain::<f32, 6>::from_image(&image).unwrap();
        assert_eq!(single, chain.cast::<f32>());
        assert_eq!(single.fingerprint(), chain.cast::<f32>().fingerprint());
    }

    #[test]
    fn a_damaged_or_foreign_image_is_refused_by_name() {
        let chain = crate::robot::tests::odd_chain();
        let mut image = [0u8; SerialChain::<f64, 6>::IMAGE_BYTES];
        chain.write_image(&mut image).unwrap();
        let needed = SerialChain::<f64, 6>::IMAGE_BYTES;
        assert_eq!(
            SerialChain::<f64, 6>::from_image(&image[..needed - 1]),
            Err(ChainImageError::Short { needed })
        );
        let mut other = image;
        other[0] = b'X';
        assert_eq!(SerialChain::<f64, 6>::from_image(&other), Err(ChainImageError::Magic));
        assert!(matches!(
            SerialChain::<f64, 5>::from_image(&image),
            Err(ChainImageError::Joints { found: 6, expected: 5 })
        ));
        let mut flipped = image;
        flipped[100] ^= 0x10;
        assert!(matches!(SerialChain::<f64, 6>::from_image(&flipped), Err(ChainImageError::Crc { .. })));
        // Joint 1's mass (number 28 + 15), its axis (28 + 12), its rotation (28 + 0).
        let nan = with_number(&image, 28 + 15, f64::NAN);
        assert_eq!(SerialChain::<f64, 6>::from_image(&nan), Err(ChainImageError::NotFinite(43)));
        let long_axis = with_number(&image, 28 + 12, 2.0);
        assert_eq!(SerialChain::<f64, 6>::from_image(&long_axis), Err(ChainImageError::NotUnitAxis(1)));
        let skewed = with_number(&image, 28, 1.5);
        assert_eq!(
            SerialChain::<f64, 6>::from_image(&skewed),
            Err(ChainImageError::Chain(ChainError::Rotation(1)))
        );
        // Joint 2's armature, after the joints and the tool (6 × 28 + 15 + 2).
        let negative = with_number(&image, 6 * 28 + 15 + 2, -0.1);
        assert_eq!(
            SerialChain::<f64, 6>::from_image(&negative),
            Err(ChainImageError::Chain(ChainError::Armature(2)))
        );
    }
}
