//! appo's deployed policy on a Cortex-M4F.
//!
//! Decodes the policy blob embedded at build time, prints the action it takes on each of the
//! fixed [`probe`] observations, runs a few APPO updates on the core's two-context bandit
//! ([`learn`]) and prints a digest of the learned weights, all over semihosting. It exits with
//! `EXIT_SUCCESS`, or `EXIT_FAILURE` on any error or panic, so QEMU's exit status is the verdict.
//!
//! Output, one record per line, every float as the hex of its IEEE-754 bits (`{:08x}` of
//! `f32::to_bits`):
//!
//! ```text
//! appo-firmware format=1 obs=60 hidden=64 act=2
//! blob bytes=33308 crc32=1a2b3c4d
//! obs 0 00000000 00000000 …
//! act 0 3c23d70a bd4ccccd
//! act 3 err observation component 59 is not finite
//! learn 0 return=bd9ae54e cost=3ea5b959 lambda=3d8b3518 sigma=3f800000 epochs=10
//! digest crc32=89abcdef
//! end
//! ```
//!
//! `blob` gives the embedded blob's length and the CRC-32 of all its bytes but the 4-byte trailer
//! (the checksum the blob stores; the CRC of a whole blob, trailer included, is one constant).
//! `obs K` has one word per observation component, `act K` one per action dimension, or `err` and
//! the policy's error. `learn I` describes update `I` of the on-device run; `digest` is the CRC-32
//! of the learned weights.
//!
//! With the `measure` feature each `act` line is followed by `stack K bytes=N`, the peak stack of
//! that inference by stack painting, and the inferences run between two marker functions that the
//! instruction-counting QEMU plugin in `qemu-plugin/` keys on (see `measure.sh`).
#![no_std]
#![no_main]
#![deny(unsafe_code)]
#![deny(missing_docs)]

mod learn;
#[cfg(feature = "measure")]
mod measure;
mod probe;
mod sizes;

use core::fmt::{self, Write as _};
use core::hint::black_box;

use appo_core::blob::{self, BlobError, Deployed};
use appo_core::crc::crc32;
use appo_core::env::ActionBounds;
use appo_core::nn::Parameters;
use appo_core::normalize::Normalizer;
use appo_core::policy::GaussianPolicy;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hio};
use heapless::String;

use learn::LearnError;
use sizes::{ACT, HIDDEN, OBS};

/// The policy blob chosen by `build.rs`, which has already checked that it decodes with [`sizes`].
static BLOB: &[u8] = include_bytes!(env!("APPO_BLOB_PATH"));

/// Longest output line: a tag, an index and one hex word per observation component.
const LINE_CAPACITY: usize = 32 + 9 * OBS;

/// Why the firmware stopped early.
#[derive(Debug)]
enum FirmwareError {
    /// The semihosting console could not be opened or written.
    Console,
    /// A line did not fit in [`LINE_CAPACITY`].
    LineTooLong,
    /// The embedded blob did not decode (build.rs decoded it already, so this would be a bug).
    Blob(BlobError),
    /// The on-device learning run failed.
    Learn(LearnError),
}

impl fmt::Display for FirmwareError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Console => f.write_str("semihosting console unavailable"),
            Self::LineTooLong => write!(f, "output line longer than {LINE_CAPACITY} bytes"),
            Self::Blob(e) => write!(f, "embedded blob: {e}"),
            Self::Learn(e) => write!(f, "on-device learning: {e}"),
        }
    }
}

/// Line-buffered semihosting output: one host call per line.
struct Console {
    stream: hio::HostStream,
    line: String<LINE_CAPACITY>,
}

impl Console {
    fn stdout() -> Result<Self, FirmwareError> {
        let stream = hio::hstdout().map_err(|()| FirmwareError::Console)?;
        Ok(Self {
            stream,
            line: String::new(),
        })
    }

    /// Writes one line.
    fn line(&mut self, args: fmt::Arguments<'_>) -> Result<(), FirmwareError> {
        self.line.clear();
        self.line
            .write_fmt(args)
            .map_err(|_| FirmwareError::LineTooLong)?;
        self.line
            .push('\n')
            .map_err(|_| FirmwareError::LineTooLong)?;
        self.stream
            .write_all(self.line.as_bytes())
            .map_err(|()| FirmwareError::Console)
    }

    /// Writes `tag index` followed by the bit pattern of each value.
    fn bits(&mut self, tag: &str, index: usize, values: &[f32]) -> Result<(), FirmwareError> {
        self.line(format_args!("{tag} {index}{}", Bits(values)))
    }
}

/// Formats floats as ` {:08x}` of their bits.
struct Bits<'a>(&'a [f32]);

impl fmt::Display for Bits<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0
            .iter()
            .try_for_each(|v| write!(f, " {:08x}", v.to_bits()))
    }
}

fn run() -> Result<(), FirmwareError> {
    let mut out = Console::stdout()?;
    out.line(format_args!(
        "appo-firmware format=1 obs={OBS} hidden={HIDDEN} act={ACT}"
    ))?;
    // Without the trailer: the CRC of a whole blob, trailer included, is the same for every blob.
    let body = &BLOB[..BLOB.len().saturating_sub(4)];
    out.line(format_args!(
        "blob bytes={} crc32={:08x}",
        BLOB.len(),
        crc32(body)
    ))?;

    probe_policy(&mut out)?;
    learn_on_device(&mut out)?;
    out.line(format_args!("end"))
}

/// Decodes the embedded blob and prints its action on every probe observation.
// Not inlined, so that the decoded policy (33 KiB at 64×64) and the learning run's buffers are
// not on the stack at the same time.
#[inline(never)]
fn probe_policy(out: &mut Console) -> Result<(), FirmwareError> {
    // Decoded in place: `blob::decode` returns the policy by value, which costs a second copy of
    // it on the stack.
    let mut deployed = Deployed::<OBS, HIDDEN, ACT> {
        normalizer: Normalizer::identity(),
        policy: GaussianPolicy::zeroed_like(),
        bounds: ActionBounds::symmetric(1.0),
    };
    blob::decode_into(black_box(BLOB), &mut deployed).map_err(FirmwareError::Blob)?;
    for k in 0..probe::COUNT {
        let obs = black_box(probe::observation::<OBS>(k));
        out.bits("obs", k, &obs)?;
        #[cfg(feature = "measure")]
        let (action, stack) = measure::inference(|| deployed.act(&obs));
        #[cfg(not(feature = "measure"))]
        let action = deployed.act(&obs);
        match black_box(action) {
            Ok(action) => out.bits("act", k, &action)?,
            Err(e) => out.line(format_args!("act {k} err {e}"))?,
        }
        #[cfg(feature = "measure")]
        out.line(format_args!("stack {k} bytes={stack}"))?;
    }
    Ok(())
}

/// Runs the on-device APPO updates and prints what they learned.
#[inline(never)]
fn learn_on_device(out: &mut Console) -> Result<(), FirmwareError> {
    #[cfg(feature = "measure")]
    let report = measure::window(learn::run);
    #[cfg(not(feature = "measure"))]
    let report = learn::run();
    let report = report.map_err(FirmwareError::Learn)?;
    for (i, it) in report.iterations.iter().enumerate() {
        out.line(format_args!(
            "learn {i} return={:08x} cost={:08x} lambda={:08x} sigma={:08x} epochs={}",
            it.episode_return.to_bits(),
            it.episode_cost.to_bits(),
            it.lambda.to_bits(),
            it.sigma.to_bits(),
            it.epochs,
        ))?;
    }
    out.line(format_args!("digest crc32={:08x}", report.digest))
}

#[entry]
fn main() -> ! {
    let status = match run() {
        Ok(()) => debug::EXIT_SUCCESS,
        Err(e) => {
            if let Ok(mut err) = hio::hstderr() {
                let _ = writeln!(err, "error: {e}");
            }
            debug::EXIT_FAILURE
        }
    };
    debug::exit(status);
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    if let Ok(mut err) = hio::hstderr() {
        let _ = writeln!(err, "panic: {info}");
    }
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
