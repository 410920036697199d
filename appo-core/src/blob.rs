//! The deployment blob: everything a device needs to act, in one checksummed byte string.
//!
//! Layout (version 1, all integers and floats little-endian):
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `APPO` |
//! | 4 | 2 | format version (1) |
//! | 6 | 2 | hidden activation (1 = tanh) |
//! | 8 | 2 | observation size `OBS` |
//! | 10 | 2 | hidden width `H` |
//! | 12 | 2 | action size `ACT` |
//! | 14 | 2 | hidden layers (2) |
//! | 16 | 4 | payload length in bytes (`4 ×` the float count below) |
//! | 20 | … | payload: `f32` values, in this order: normaliser mean `[OBS]`, std `[OBS]`, clip `[1]`; action low `[ACT]`, high `[ACT]`; `W1 [H×OBS]` row-major (out × in), `b1 [H]`, `W2 [H×H]`, `b2 [H]`, `W3 [ACT×H]`, `b3 [ACT]`; log-std `[ACT]` |
//! | end − 4 | 4 | CRC-32 (IEEE) of every byte before it |
//!
//! Decoding trusts nothing: every way the bytes can be wrong has its own [`BlobError`], checked in
//! the order magic → version → length → checksum → architecture → values, and no input panics.

use crate::crc::crc32;
use crate::env::ActionBounds;
use crate::nn::Parameters;
use crate::normalize::Normalizer;
use crate::policy::GaussianPolicy;

/// The four bytes every blob starts with.
pub const MAGIC: [u8; 4] = *b"APPO";
/// The format version this crate writes and reads.
pub const VERSION: u16 = 1;
/// Activation code of tanh.
pub const ACTIVATION_TANH: u16 = 1;
/// Bytes before the payload.
pub const HEADER_LEN: usize = 20;

/// Floats in the payload of a network with these sizes. Computed in `u64`: with sizes up to
/// `u16::MAX` from a hostile header it stays below 2^34, where `usize` arithmetic on a 32-bit
/// target would wrap.
pub const fn payload_floats(obs: usize, hidden: usize, act: usize) -> u64 {
    let (obs, hidden, act) = (obs as u64, hidden as u64, act as u64);
    let network = hidden * obs + hidden + hidden * hidden + hidden + act * hidden + act;
    2 * obs + 1 + 2 * act + network + act
}

/// Total blob length for these sizes.
pub const fn blob_len(obs: usize, hidden: usize, act: usize) -> usize {
    HEADER_LEN + 4 * payload_floats(obs, hidden, act) as usize + 4
}

/// Which architecture field disagrees.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    /// Observation size.
    Obs,
    /// Hidden width.
    Hidden,
    /// Action size.
    Act,
    /// Number of hidden layers.
    Layers,
}

impl Field {
    /// The field's name as the format table writes it.
    pub const fn name(self) -> &'static str {
        match self {
            Field::Obs => "observation size",
            Field::Hidden => "hidden width",
            Field::Act => "action size",
            Field::Layers => "hidden layers",
        }
    }
}

/// Which part of the payload holds an invalid value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Section {
    /// Normaliser mean, std or clip.
    Normalizer,
    /// Action bounds.
    Bounds,
    /// Network weights or log-std.
    Weights,
}

/// Every way a blob can be wrong.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BlobError {
    /// Fewer bytes than the header (or than the header says).
    TooShort {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        found: usize,
    },
    /// The first four bytes are not `APPO`.
    BadMagic([u8; 4]),
    /// A format version this build cannot read.
    UnsupportedVersion(u16),
    /// More bytes than the header says.
    TrailingBytes {
        /// Bytes expected.
        expected: usize,
        /// Bytes given.
        found: usize,
    },
    /// The payload length is not what the sizes in the header imply.
    PayloadLength {
        /// Bytes the sizes imply.
        expected: u64,
        /// Bytes the header declares.
        declared: u64,
    },
    /// The stored checksum does not match the bytes.
    Checksum {
        /// CRC-32 stored in the blob.
        stored: u32,
        /// CRC-32 of the bytes.
        computed: u32,
    },
    /// An activation this build does not implement.
    UnknownActivation(u16),
    /// The blob's network is not the one requested.
    Architecture {
        /// Which size differs.
        field: Field,
        /// The size the caller's network has.
        expected: u16,
        /// The size in the blob.
        found: u16,
    },
    /// A NaN or infinite value.
    NonFinite {
        /// Where.
        section: Section,
        /// Index of the float within the payload.
        index: usize,
    },
    /// A finite value outside its domain (std ≤ 0, clip ≤ 0, low > high).
    InvalidValue {
        /// Where.
        section: Section,
        /// Index of the float within the payload.
        index: usize,
    },
}

impl core::fmt::Display for BlobError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::TooShort { needed, found } => {
                write!(f, "blob too short: {found} bytes, need {needed}")
            }
            Self::BadMagic(m) => write!(f, "not an appo blob (magic {m:02x?})"),
            Self::UnsupportedVersion(v) => {
                write!(
                    f,
                    "blob format version {v} is not supported (this build reads {VERSION})"
                )
            }
            Self::TrailingBytes { expected, found } => {
                write!(f, "blob has {found} bytes, its header says {expected}")
            }
            Self::PayloadLength { expected, declared } => {
                write!(
                    f,
                    "payload length {declared} does not match the sizes ({expected} bytes)"
                )
            }
            Self::Checksum { stored, computed } => {
                write!(
                    f,
                    "checksum mismatch: stored {stored:08x}, computed {computed:08x}"
                )
            }
            Self::UnknownActivation(a) => write!(f, "unknown activation code {a}"),
            Self::Architecture {
                field,
                expected,
                found,
            } => write!(
                f,
                "blob {} is {found}, the network expects {expected}",
                field.name()
            ),
            Self::NonFinite { section, index } => {
                write!(
                    f,
                    "non-finite value in {section:?} at payload float {index}"
                )
            }
            Self::InvalidValue { section, index } => {
                write!(f, "invalid value in {section:?} at payload float {index}")
            }
        }
    }
}

impl core::error::Error for BlobError {}

/// The header of a blob whose bytes checked out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// Format version.
    pub version: u16,
    /// Activation code.
    pub activation: u16,
    /// Observation size.
    pub obs: u16,
    /// Hidden width.
    pub hidden: u16,
    /// Action size.
    pub act: u16,
    /// Hidden layers.
    pub layers: u16,
}

/// A policy ready to act: normaliser, network and action bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct Deployed<const OBS: usize, const H: usize, const ACT: usize> {
    /// Frozen observation normaliser.
    pub normalizer: Normalizer<OBS>,
    /// The policy (its mean is the deployed action).
    pub policy: GaussianPolicy<OBS, H, ACT>,
    /// Bounds the action is clamped to.
    pub bounds: ActionBounds<ACT>,
}

/// An observation the deployed policy refuses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActError {
    /// Component `index` is NaN or infinite.
    NonFiniteObservation {
        /// Offending component.
        index: usize,
    },
}

impl core::fmt::Display for ActError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let Self::NonFiniteObservation { index } = self;
        write!(f, "observation component {index} is not finite")
    }
}

impl core::error::Error for ActError {}

impl<const OBS: usize, const H: usize, const ACT: usize> Deployed<OBS, H, ACT> {
    /// Zero weights, identity normaliser, bounds ±1: storage for [`decode_into`].
    pub fn zeroed() -> Self {
        Self {
            normalizer: Normalizer::identity(),
            policy: GaussianPolicy::zeroed_like(),
            bounds: ActionBounds::symmetric(1.0),
        }
    }

    /// The deterministic action: normalise, run the mean network, clamp into the bounds.
    pub fn act(&self, obs: &[f32; OBS]) -> Result<[f32; ACT], ActError> {
        if let Some(index) = obs.iter().position(|v| !v.is_finite()) {
            return Err(ActError::NonFiniteObservation { index });
        }
        let x = self.normalizer.apply(obs);
        Ok(self.bounds.clamp(&self.policy.mean_action(&x)))
    }

    /// Bytes [`Deployed::encode`] writes.
    pub const LEN: usize = blob_len(OBS, H, ACT);

    /// Writes the blob into `out`; returns the bytes written, or `Err(needed)` when `out` is too
    /// small.
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, usize> {
        let len = Self::LEN;
        if out.len() < len {
            return Err(len);
        }
        let out = &mut out[..len];
        out[0..4].copy_from_slice(&MAGIC);
        let fields = [
            VERSION,
            ACTIVATION_TANH,
            OBS as u16,
            H as u16,
            ACT as u16,
            2,
        ];
        for (i, v) in fields.iter().enumerate() {
            out[4 + 2 * i..6 + 2 * i].copy_from_slice(&v.to_le_bytes());
        }
        const { assert!(OBS <= u16::MAX as usize && H <= u16::MAX as usize && ACT <= u16::MAX as usize) };
        let payload = 4 * payload_floats(OBS, H, ACT);
        out[16..20].copy_from_slice(&(payload as u32).to_le_bytes());
        let mut pos = HEADER_LEN;
        let mut put = |values: &[f32]| {
            for v in values {
                out[pos..pos + 4].copy_from_slice(&v.to_le_bytes());
                pos += 4;
            }
        };
        put(&self.normalizer.mean);
        put(&self.normalizer.std);
        put(&[self.normalizer.clip]);
        put(&self.bounds.low);
        put(&self.bounds.high);
        self.policy.visit(&mut |s| put(s));
        let crc = crc32(&out[..len - 4]);
        out[len - 4..].copy_from_slice(&crc.to_le_bytes());
        Ok(len)
    }
}

fn u16_at(bytes: &[u8], offset: usize) -> u16 {
    u16::from_le_bytes([bytes[offset], bytes[offset + 1]])
}

/// Checks magic, version, length and checksum, and returns the header. Use it to learn a blob's
/// sizes before choosing the network to decode it into.
pub fn inspect(bytes: &[u8]) -> Result<Header, BlobError> {
    if bytes.len() < HEADER_LEN + 4 {
        return Err(BlobError::TooShort {
            needed: HEADER_LEN + 4,
            found: bytes.len(),
        });
    }
    let magic = [bytes[0], bytes[1], bytes[2], bytes[3]];
    if magic != MAGIC {
        return Err(BlobError::BadMagic(magic));
    }
    let version = u16_at(bytes, 4);
    if version != VERSION {
        return Err(BlobError::UnsupportedVersion(version));
    }
    let header = Header {
        version,
        activation: u16_at(bytes, 6),
        obs: u16_at(bytes, 8),
        hidden: u16_at(bytes, 10),
        act: u16_at(bytes, 12),
        layers: u16_at(bytes, 14),
    };
    if header.layers != 2 {
        // The payload layout below assumes two hidden layers.
        return Err(BlobError::Architecture {
            field: Field::Layers,
            expected: 2,
            found: header.layers,
        });
    }
    let declared = u32::from_le_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]) as u64;
    let expected_payload = 4 * payload_floats(
        header.obs as usize,
        header.hidden as usize,
        header.act as usize,
    );
    if declared != expected_payload {
        return Err(BlobError::PayloadLength {
            expected: expected_payload,
            declared,
        });
    }
    // Checked: on a 32-bit target a declared length near u32::MAX would wrap.
    let Some(total) = (declared as usize).checked_add(HEADER_LEN + 4) else {
        return Err(BlobError::TooShort {
            needed: usize::MAX,
            found: bytes.len(),
        });
    };
    if bytes.len() < total {
        return Err(BlobError::TooShort {
            needed: total,
            found: bytes.len(),
        });
    }
    if bytes.len() > total {
        return Err(BlobError::TrailingBytes {
            expected: total,
            found: bytes.len(),
        });
    }
    let stored = u32::from_le_bytes([
        bytes[total - 4],
        bytes[total - 3],
        bytes[total - 2],
        bytes[total - 1],
    ]);
    let computed = crc32(&bytes[..total - 4]);
    if stored != computed {
        return Err(BlobError::Checksum { stored, computed });
    }
    if header.activation != ACTIVATION_TANH {
        return Err(BlobError::UnknownActivation(header.activation));
    }
    Ok(header)
}

/// Decodes a blob into a network of the given sizes. The result is returned by value: on a small
/// device prefer [`decode_into`] into a `static` or long-lived [`Deployed`], which avoids a
/// second copy of the weights on the stack.
pub fn decode<const OBS: usize, const H: usize, const ACT: usize>(
    bytes: &[u8],
) -> Result<Deployed<OBS, H, ACT>, BlobError> {
    let mut out = Deployed::zeroed();
    decode_into(bytes, &mut out)?;
    Ok(out)
}

/// Decodes into existing storage (no large stack temporary on small devices). On error `out`
/// is left unchanged.
pub fn decode_into<const OBS: usize, const H: usize, const ACT: usize>(
    bytes: &[u8],
    out: &mut Deployed<OBS, H, ACT>,
) -> Result<(), BlobError> {
    let header = inspect(bytes)?;
    let checks = [
        (Field::Obs, OBS, header.obs),
        (Field::Hidden, H, header.hidden),
        (Field::Act, ACT, header.act),
        (Field::Layers, 2, header.layers),
    ];
    for (field, expected, found) in checks {
        if expected != found as usize {
            return Err(BlobError::Architecture {
                field,
                expected: expected as u16,
                found,
            });
        }
    }
    let payload = &bytes[HEADER_LEN..bytes.len() - 4];
    let float = |i: usize| {
        f32::from_le_bytes([
            payload[4 * i],
            payload[4 * i + 1],
            payload[4 * i + 2],
            payload[4 * i + 3],
        ])
    };
    // Validate everything before writing anything.
    let norm_end = 2 * OBS + 1;
    let bounds_end = norm_end + 2 * ACT;
    for i in 0..payload.len() / 4 {
        let v = float(i);
        let section = if i < norm_end {
            Section::Normalizer
        } else if i < bounds_end {
            Section::Bounds
        } else {
            Section::Weights
        };
        if !v.is_finite() {
            return Err(BlobError::NonFinite { section, index: i });
        }
        let std_or_clip = i >= OBS && i < norm_end;
        if std_or_clip && v <= 0.0 {
            return Err(BlobError::InvalidValue { section, index: i });
        }
    }
    for j in 0..ACT {
        if float(norm_end + j) > float(norm_end + ACT + j) {
            return Err(BlobError::InvalidValue {
                section: Section::Bounds,
                index: norm_end + j,
            });
        }
    }
    let mut pos = 0;
    let mut take = |dst: &mut [f32]| {
        for d in dst.iter_mut() {
            *d = float(pos);
            pos += 1;
        }
    };
    take(&mut out.normalizer.mean);
    take(&mut out.normalizer.std);
    let mut clip = [0.0];
    take(&mut clip);
    out.normalizer.clip = clip[0];
    take(&mut out.bounds.low);
    take(&mut out.bounds.high);
    out.policy.visit_mut(&mut |s| take(s));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Init, Mlp};
    use crate::rng::Rng;

    fn sample() -> Deployed<3, 4, 2> {
        let mut rng = Rng::new(11);
        Deployed {
            normalizer: Normalizer {
                mean: [0.5, -1.0, 2.0],
                std: [1.0, 0.25, 3.0],
                clip: 5.0,
            },
            policy: GaussianPolicy {
                mean: Mlp::init(Init::KaimingUniform, 1.0, &mut rng),
                log_std: [-0.5, -0.7],
            },
            bounds: ActionBounds {
                low: [-1.0, -2.0],
                high: [1.0, 0.5],
            },
        }
    }

    fn encoded() -> [u8; blob_len(3, 4, 2)] {
        let mut buf = [0u8; blob_len(3, 4, 2)];
        assert_eq!(sample().encode(&mut buf), Ok(buf.len()));
        buf
    }

    /// Rewrites the checksum so a deliberately edited blob passes the CRC check.
    fn reseal(buf: &mut [u8]) {
        let n = buf.len();
        let crc = crc32(&buf[..n - 4]);
        buf[n - 4..].copy_from_slice(&crc.to_le_bytes());
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let buf = encoded();
        let back = decode::<3, 4, 2>(&buf).unwrap();
        assert_eq!(back, sample());
        let mut again = [0u8; blob_len(3, 4, 2)];
        back.encode(&mut again).unwrap();
        assert_eq!(buf, again);
        let obs = [0.3, 0.2, -0.1];
        assert_eq!(
            back.act(&obs).unwrap().map(f32::to_bits),
            sample().act(&obs).unwrap().map(f32::to_bits)
        );
        assert_eq!(
            back.act(&[0.0, f32::NAN, 0.0]),
            Err(ActError::NonFiniteObservation { index: 1 })
        );
    }

    #[test]
    fn every_corruption_has_its_own_error() {
        let good = encoded();
        assert_eq!(
            decode::<3, 4, 2>(&good[..10]),
            Err(BlobError::TooShort {
                needed: 24,
                found: 10
            })
        );
        assert_eq!(
            decode::<3, 4, 2>(&good[..good.len() - 1]),
            Err(BlobError::TooShort {
                needed: good.len(),
                found: good.len() - 1
            })
        );
        let mut long = [0u8; blob_len(3, 4, 2) + 1];
        long[..good.len()].copy_from_slice(&good);
        assert!(matches!(
            decode::<3, 4, 2>(&long),
            Err(BlobError::TrailingBytes { .. })
        ));

        let mut b = good;
        b[0] = b'X';
        assert!(matches!(decode::<3, 4, 2>(&b), Err(BlobError::BadMagic(_))));
        let mut b = good;
        b[4] = 9;
        assert_eq!(decode::<3, 4, 2>(&b), Err(BlobError::UnsupportedVersion(9)));
        let mut b = good;
        b[16] ^= 4;
        assert!(matches!(
            decode::<3, 4, 2>(&b),
            Err(BlobError::PayloadLength { .. })
        ));
        let mut b = good;
        b[40] ^= 1;
        assert!(matches!(
            decode::<3, 4, 2>(&b),
            Err(BlobError::Checksum { .. })
        ));
        let mut b = good;
        b[6] = 7;
        reseal(&mut b);
        assert_eq!(decode::<3, 4, 2>(&b), Err(BlobError::UnknownActivation(7)));

        // A valid blob of another architecture names the differing size.
        assert_eq!(
            decode::<3, 5, 2>(&good).unwrap_err(),
            BlobError::Architecture {
                field: Field::Hidden,
                expected: 5,
                found: 4
            }
        );
        assert_eq!(
            decode::<4, 4, 2>(&good).unwrap_err(),
            BlobError::Architecture {
                field: Field::Obs,
                expected: 4,
                found: 3
            }
        );

        let set = |b: &mut [u8], float: usize, v: f32| {
            let at = HEADER_LEN + 4 * float;
            b[at..at + 4].copy_from_slice(&v.to_le_bytes());
            reseal(b);
        };
        let mut b = good;
        set(&mut b, 20, f32::NAN);
        assert_eq!(
            decode::<3, 4, 2>(&b),
            Err(BlobError::NonFinite {
                section: Section::Weights,
                index: 20
            })
        );
        let mut b = good;
        set(&mut b, 1, f32::INFINITY);
        assert_eq!(
            decode::<3, 4, 2>(&b),
            Err(BlobError::NonFinite {
                section: Section::Normalizer,
                index: 1
            })
        );
        let mut b = good;
        set(&mut b, 4, 0.0);
        assert_eq!(
            decode::<3, 4, 2>(&b),
            Err(BlobError::InvalidValue {
                section: Section::Normalizer,
                index: 4
            })
        );
        let mut b = good;
        set(&mut b, 7, 3.0);
        assert_eq!(
            decode::<3, 4, 2>(&b),
            Err(BlobError::InvalidValue {
                section: Section::Bounds,
                index: 7
            })
        );
    }

    /// Sizes whose product wraps in 32-bit arithmetic (45209 · 60781 · 4 ≡ 48 mod 2^32) must not
    /// pass as a 48-byte payload.
    #[test]
    fn hostile_sizes_do_not_wrap() {
        let mut b = [0u8; HEADER_LEN + 48 + 4];
        b[..4].copy_from_slice(&MAGIC);
        for (at, v) in [
            (4, VERSION),
            (6, ACTIVATION_TANH),
            (8, 45209),
            (10, 60781),
            (12, 1),
            (14, 2),
        ] {
            b[at..at + 2].copy_from_slice(&v.to_le_bytes());
        }
        b[16..20].copy_from_slice(&48u32.to_le_bytes());
        reseal(&mut b);
        assert!(matches!(inspect(&b), Err(BlobError::PayloadLength { .. })));
        let mut b3 = encoded();
        b3[14] = 3;
        reseal(&mut b3);
        assert_eq!(
            inspect(&b3),
            Err(BlobError::Architecture {
                field: Field::Layers,
                expected: 2,
                found: 3
            })
        );
    }

    #[test]
    fn decode_into_leaves_output_untouched_on_error() {
        let mut out = sample();
        let mut b = encoded();
        let at = b.len() - 10;
        b[at] ^= 0xff;
        assert!(decode_into(&b, &mut out).is_err());
        assert_eq!(out, sample());
    }

    #[test]
    fn random_and_mutated_bytes_never_panic() {
        let good = encoded();
        let mut rng = Rng::new(99);
        let mut buf = [0u8; blob_len(3, 4, 2) + 8];
        for round in 0..20_000 {
            let len = rng.below(buf.len() as u32 + 1) as usize;
            if round % 2 == 0 {
                buf[..len]
                    .iter_mut()
                    .for_each(|b| *b = rng.next_u32() as u8);
            } else {
                let len = len.min(good.len());
                buf[..len].copy_from_slice(&good[..len]);
                for _ in 0..1 + rng.below(4) {
                    let i = rng.below(len.max(1) as u32) as usize;
                    if i < len {
                        buf[i] ^= 1 << rng.below(8);
                    }
                }
                if round % 10 == 1 {
                    reseal(&mut buf[..len.max(4)]);
                }
            }
            let _ = decode::<3, 4, 2>(&buf[..len]);
            let _ = inspect(&buf[..len]);
        }
    }
}
