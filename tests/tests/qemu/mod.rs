//! Building `firmware-example/` for the Cortex-M4F, running it in QEMU, and reading what it prints.
//!
//! The firmware's output format is documented at the top of `firmware-example/src/main.rs`.

use std::collections::BTreeMap;
use std::fmt;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;

/// Seconds QEMU may run before the test gives up (a HardFault hangs the board instead of exiting).
const QEMU_TIMEOUT_SECONDS: u32 = 120;

/// Firmware builds share one target directory and one output path, so they run one at a time.
static FIRMWARE: Mutex<()> = Mutex::new(());

/// The firmware crate's directory.
pub fn firmware_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware-example")
}

/// Where the tests keep their blobs and firmware images (inside the firmware's own target dir).
pub fn scratch_dir() -> PathBuf {
    let dir = firmware_dir().join("target/qemu-test");
    fs::create_dir_all(&dir).expect("create firmware-example/target/qemu-test");
    dir
}

/// A failed firmware build: cargo's stderr.
#[derive(Debug)]
pub struct BuildFailure(pub String);

/// Builds the release firmware with `APPO_BLOB=blob` (or with the committed default blob when
/// `None`) and copies the image to `scratch_dir()/name.elf`.
pub fn build(blob: Option<&Path>, name: &str) -> Result<PathBuf, BuildFailure> {
    let _guard = FIRMWARE
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let dir = firmware_dir();
    let mut cargo = Command::new(env!("CARGO"));
    cargo
        .current_dir(&dir)
        .args(["build", "--release"])
        // The firmware's own .cargo/config.toml picks the target and its linker flags; nothing
        // meant for the host build may leak in (RUSTFLAGS would replace the `-Tlink.x` flag).
        .env("CARGO_TARGET_DIR", dir.join("target"))
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .env_remove("APPO_BLOB")
        .stdin(Stdio::null());
    if let Some(blob) = blob {
        cargo.env("APPO_BLOB", blob);
    }
    let output = cargo.output().expect("run cargo for firmware-example");
    if !output.status.success() {
        return Err(BuildFailure(
            String::from_utf8_lossy(&output.stderr).into_owned(),
        ));
    }
    let image = scratch_dir().join(format!("{name}.elf"));
    fs::copy(
        dir.join("target/thumbv7em-none-eabihf/release/appo-firmware"),
        &image,
    )
    .expect("copy the firmware image");
    Ok(image)
}

/// What a QEMU run returned.
pub struct Run {
    /// QEMU's exit code (semihosting EXIT_SUCCESS → 0, EXIT_FAILURE → 1, timeout → 124).
    pub code: Option<i32>,
    /// Semihosting stdout.
    pub stdout: String,
    /// Semihosting stderr and QEMU's own messages.
    pub stderr: String,
}

/// Boots `image` on QEMU's mps2-an386 (Cortex-M4F). A missing `qemu-system-arm` is a failure,
/// never a skip: `scripts/setup-test-deps.sh` installs it.
pub fn run(image: &Path) -> Run {
    let output = Command::new("timeout")
        .args([
            "--kill-after=5",
            &QEMU_TIMEOUT_SECONDS.to_string(),
            "qemu-system-arm",
        ])
        .args([
            "-machine",
            "mps2-an386",
            "-cpu",
            "cortex-m4",
            "-nographic",
            "-monitor",
            "none",
        ])
        .args([
            "-serial",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
            "-kernel",
        ])
        .arg(image)
        .stdin(Stdio::null())
        .output()
        .expect("run `timeout` (coreutils)");
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(
        output.status.code() != Some(127),
        "qemu-system-arm is not installed: run scripts/setup-test-deps.sh ({stderr})"
    );
    Run {
        code: output.status.code(),
        stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        stderr,
    }
}

/// An `act` record: the action's bit patterns, or the error message the policy returned.
#[derive(Clone, PartialEq, Eq)]
pub enum Action {
    /// `act K BITS…`
    Bits(Vec<u32>),
    /// `act K err MESSAGE`
    Error(String),
}

impl fmt::Debug for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Bits(bits) => {
                f.write_str("bits")?;
                bits.iter().try_for_each(|b| write!(f, " {b:08x}"))
            }
            Self::Error(message) => write!(f, "err {message}"),
        }
    }
}

/// The parsed output of one firmware run.
#[derive(Debug, Default)]
pub struct Output {
    /// `appo-firmware` line: format, obs, hidden, act.
    pub header: BTreeMap<String, String>,
    /// `blob` line: bytes, crc32.
    pub blob: BTreeMap<String, String>,
    /// `obs K …` records, by K.
    pub observations: BTreeMap<usize, Vec<u32>>,
    /// `act K …` records, by K.
    pub actions: BTreeMap<usize, Action>,
    /// `learn I key=value…` records, by I.
    pub learn: BTreeMap<usize, BTreeMap<String, String>>,
    /// The `digest crc32=…` value.
    pub digest: Option<u32>,
    /// Whether the closing `end` line was printed.
    pub complete: bool,
}

/// A line that does not follow the documented format.
#[derive(Debug)]
pub struct ParseError(pub String);

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unparseable firmware line: {:?}", self.0)
    }
}

fn hex(word: &str) -> Option<u32> {
    (word.len() == 8)
        .then(|| u32::from_str_radix(word, 16).ok())
        .flatten()
}

fn pairs<'a>(words: impl Iterator<Item = &'a str>) -> Option<BTreeMap<String, String>> {
    words
        .map(|w| w.split_once('=').map(|(k, v)| (k.to_owned(), v.to_owned())))
        .collect()
}

impl Output {
    /// Parses every line; anything unexpected is an error.
    pub fn parse(text: &str) -> Result<Self, ParseError> {
        let mut out = Output::default();
        for line in text.lines() {
            let bad = || ParseError(line.to_owned());
            let mut words = line.split(' ');
            let tag = words.next().unwrap_or_default();
            let mut index = || {
                words
                    .next()
                    .and_then(|w| w.parse::<usize>().ok())
                    .ok_or_else(bad)
            };
            match tag {
                "appo-firmware" => out.header = pairs(words).ok_or_else(bad)?,
                "blob" => out.blob = pairs(words).ok_or_else(bad)?,
                "obs" => {
                    let k = index()?;
                    let bits = words.map(hex).collect::<Option<Vec<_>>>().ok_or_else(bad)?;
                    out.observations.insert(k, bits);
                }
                "act" => {
                    let k = index()?;
                    let rest: Vec<&str> = words.collect();
                    let action = match rest.split_first() {
                        Some((&"err", message)) => Action::Error(message.join(" ")),
                        _ => Action::Bits(
                            rest.iter()
                                .map(|w| hex(w))
                                .collect::<Option<_>>()
                                .ok_or_else(bad)?,
                        ),
                    };
                    out.actions.insert(k, action);
                }
                "learn" => {
                    let i = index()?;
                    out.learn.insert(i, pairs(words).ok_or_else(bad)?);
                }
                "digest" => {
                    let fields = pairs(words).ok_or_else(bad)?;
                    out.digest = Some(fields.get("crc32").and_then(|v| hex(v)).ok_or_else(bad)?);
                }
                "end" => out.complete = true,
                _ => return Err(bad()),
            }
        }
        Ok(out)
    }
}

/// Collects every difference between the device and the host, so one run reports them all.
#[derive(Default)]
pub struct Differences(Vec<String>);

impl Differences {
    /// Records a difference when `device != host`.
    pub fn check<T: PartialEq + fmt::Debug>(
        &mut self,
        what: impl fmt::Display,
        device: T,
        host: T,
    ) {
        if device != host {
            self.0
                .push(format!("{what}: device {device:?}, host {host:?}"));
        }
    }

    /// Panics with every recorded difference.
    pub fn assert_none(&self, run: &Run) {
        assert!(
            self.0.is_empty(),
            "the firmware in QEMU differs from the host in {} place(s):\n  {}\n--- firmware \
             stdout ---\n{}\n--- stderr ---\n{}",
            self.0.len(),
            self.0.join("\n  "),
            run.stdout,
            run.stderr
        );
    }
}
