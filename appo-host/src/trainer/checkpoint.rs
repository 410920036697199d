//! The training checkpoint: everything the next epoch depends on, in one checksummed file.
//!
//! Layout (version 3, little-endian):
//!
//! | field | encoding |
//! |---|---|
//! | magic | 8 bytes `APPOCKPT` |
//! | version | `u32` (3) |
//! | observation size, action size, hidden width, costs `m` | 4 × `u32` |
//! | resolved config | `u32` length + UTF-8 TOML |
//! | epochs done, environment steps done | `u32`, `u64` |
//! | update RNG state | 4 × `u32` |
//! | objective tag | `u32` length + UTF-8 name (`appo`, `pdo`, …) |
//! | objective state | `u32` length + the bytes of [`Objective::save_state`] |
//! | observation statistics | count `f64`, mean `[f64; OBS]`, m2 `[f64; OBS]` |
//! | policy, reward critic, `m` cost critics | each: parameters, Adam m, Adam v (each `u32` count + `f32`s), Adam step `u32` |
//! | CRC-32 | `u32` over every byte before it |
//!
//! Version 1 (before objectives owned their state: λ, σ, ν, two moments and a step count in
//! fixed fields, one cost) and version 2 (APPO's state before its noise margin) are refused with
//! an error that names them and the commit that reads them.
//!
//! Epochs never carry environment state across their boundary (every slot's episodes start
//! from `reset`), so this is the whole state of a run between two epochs. Files are written
//! atomically: a temporary file in the same folder, fsync, rename, fsync of the folder.

use core::fmt;
use std::fs::{self, File};
use std::io::Write;
use std::path::Path;

use appo_core::agent::Agent;
use appo_core::crc::crc32;
use appo_core::nn::{Adam, Parameters};
use appo_core::normalize::RunningStats;
use appo_core::objective::{Objective, StateError, StateReader, StateWriter};

use super::HIDDEN;
use super::config::Config;

/// First bytes of every checkpoint.
pub const MAGIC: [u8; 8] = *b"APPOCKPT";
/// Format version written and read.
pub const VERSION: u32 = 4;
/// Largest objective state written (bytes); far above any objective's (CPPO-PID with a delay
/// line of 10 per cost and 8 costs needs < 1 KiB).
const MAX_OBJECTIVE_STATE: usize = 64 << 10;
/// File name of the latest checkpoint in a run folder.
pub const FILE_NAME: &str = "checkpoint.bin";

/// The agent this trainer builds: hidden width [`HIDDEN`], `M` costs.
pub type TrainAgent<const OBS: usize, const ACT: usize, const M: usize> =
    Agent<OBS, HIDDEN, ACT, M>;

/// An objective's state as the checkpoint holds it: its tag and its bytes.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ObjectiveState {
    /// [`Objective::name`] of the objective that wrote it.
    pub name: String,
    /// What [`Objective::save_state`] wrote.
    pub bytes: Vec<u8>,
}

impl ObjectiveState {
    /// The state of `objective` now.
    pub fn of<const M: usize>(objective: &dyn Objective<M>) -> Result<Self, StateError> {
        let mut buf = vec![0u8; MAX_OBJECTIVE_STATE];
        let mut w = StateWriter::new(&mut buf);
        objective.save_state(&mut w)?;
        let len = w.len();
        buf.truncate(len);
        Ok(Self {
            name: objective.name().to_string(),
            bytes: buf,
        })
    }

    /// Restores this state into `objective`, which must have the same name.
    pub fn restore<const M: usize>(
        &self,
        objective: &mut dyn Objective<M>,
    ) -> Result<(), CheckpointError> {
        if self.name != objective.name() {
            return Err(CheckpointError::ObjectiveMismatch {
                stored: self.name.clone(),
                expected: objective.name(),
            });
        }
        let mut r = StateReader::new(&self.bytes);
        objective
            .load_state(&mut r)
            .and_then(|()| r.finish())
            .map_err(CheckpointError::ObjectiveState)
    }
}

/// The state of a run between two epochs.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainState<const OBS: usize, const ACT: usize, const M: usize> {
    /// Networks and optimiser states.
    pub agent: Box<TrainAgent<OBS, ACT, M>>,
    /// The objective's state.
    pub objective: ObjectiveState,
    /// Running statistics of raw observations (the next epoch's normaliser).
    pub obs_stats: RunningStats<OBS>,
    /// State of the update's RNG (minibatch shuffles).
    pub update_rng: [u32; 4],
    /// Epochs completed.
    pub epoch: u32,
    /// Environment steps completed.
    pub env_steps: u64,
}

/// Why a checkpoint cannot be used.
#[derive(Clone, Debug, PartialEq)]
pub enum CheckpointError {
    /// The file ends early.
    Truncated,
    /// Not a checkpoint.
    BadMagic,
    /// Written by another format version.
    UnsupportedVersion(u32),
    /// The checkpoint is another objective's.
    ObjectiveMismatch {
        /// The tag stored.
        stored: String,
        /// The objective of this run.
        expected: &'static str,
    },
    /// The objective refused its stored state.
    ObjectiveState(StateError),
    /// The stored checksum does not match (the file is corrupt).
    Checksum {
        /// CRC-32 stored.
        stored: u32,
        /// CRC-32 computed.
        computed: u32,
    },
    /// The checkpoint's network sizes are not this task's.
    Sizes {
        /// `[obs, act, hidden, costs]` this task needs.
        expected: [u32; 4],
        /// `[obs, act, hidden, costs]` in the file.
        found: [u32; 4],
    },
    /// A length field disagrees with the network (a damaged or foreign file).
    Malformed(&'static str),
    /// A value no training produces (a NaN weight, a negative second moment): the file was
    /// damaged before its checksum was computed, or made by hand.
    Invalid {
        /// Which part of the state.
        field: &'static str,
        /// The value.
        value: f64,
    },
}

impl fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Truncated => f.write_str("checkpoint is truncated"),
            Self::BadMagic => f.write_str("not an appo checkpoint (bad magic)"),
            Self::UnsupportedVersion(1) => write!(
                f,
                "checkpoint version 1 (appo before objectives owned their state) is not \
                 supported: this build reads version {VERSION}; resume it with appo at commit \
                 3998d21 or start the run afresh"
            ),
            Self::UnsupportedVersion(2) => write!(
                f,
                "checkpoint version 2 (appo before APPO's noise margin) is not supported: this \
                 build reads version {VERSION}; resume it with appo at commit 8878a10 or start \
                 the run afresh"
            ),
            Self::UnsupportedVersion(3) => write!(
                f,
                "checkpoint version 3 (appo before APPO's damping) is not supported: this build \
                 reads version {VERSION}; resume it with appo at commit 093bf8c or start the run \
                 afresh"
            ),
            Self::UnsupportedVersion(v) => {
                write!(
                    f,
                    "checkpoint version {v} is not supported (this build reads {VERSION})"
                )
            }
            Self::ObjectiveMismatch { stored, expected } => write!(
                f,
                "checkpoint holds the state of objective `{stored}`, this run trains `{expected}`"
            ),
            Self::ObjectiveState(e) => write!(f, "checkpoint objective state: {e}"),
            Self::Checksum { stored, computed } => write!(
                f,
                "checkpoint is corrupt: checksum stored {stored:08x}, computed {computed:08x}"
            ),
            Self::Sizes { expected, found } => write!(
                f,
                "checkpoint sizes [obs, act, hidden, costs] {found:?} do not match the task's \
                 {expected:?}"
            ),
            Self::Malformed(what) => write!(f, "checkpoint is malformed: {what}"),
            Self::Invalid { field, value } => write!(
                f,
                "checkpoint holds {value} in {field}, which no training produces"
            ),
        }
    }
}

impl std::error::Error for CheckpointError {}

struct Writer(Vec<u8>);

impl Writer {
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn bytes(&mut self, v: &[u8]) {
        self.u32(v.len() as u32);
        self.0.extend_from_slice(v);
    }
    fn params<P: Parameters>(&mut self, p: &P) {
        self.u32(p.count() as u32);
        p.visit(&mut |s| s.iter().for_each(|&v| self.f32(v)));
    }
    fn network<P: Parameters>(&mut self, params: &P, opt: &Adam<P>) {
        self.params(params);
        self.params(&opt.m);
        self.params(&opt.v);
        self.u32(opt.step);
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], CheckpointError> {
        let end = self.pos + N;
        let slice = self
            .bytes
            .get(self.pos..end)
            .ok_or(CheckpointError::Truncated)?;
        self.pos = end;
        Ok(slice.try_into().expect("slice of length N"))
    }
    fn u32(&mut self) -> Result<u32, CheckpointError> {
        self.take().map(u32::from_le_bytes)
    }
    fn u64(&mut self) -> Result<u64, CheckpointError> {
        self.take().map(u64::from_le_bytes)
    }
    fn f32(&mut self) -> Result<f32, CheckpointError> {
        self.take().map(f32::from_le_bytes)
    }
    fn f64(&mut self) -> Result<f64, CheckpointError> {
        self.take().map(f64::from_le_bytes)
    }
    fn bytes(&mut self, limit: usize) -> Result<&[u8], CheckpointError> {
        let len = self.u32()? as usize;
        if len > limit {
            return Err(CheckpointError::Malformed("length field"));
        }
        let slice = self
            .bytes
            .get(self.pos..self.pos + len)
            .ok_or(CheckpointError::Truncated)?;
        self.pos += len;
        Ok(slice)
    }
    fn params<P: Parameters>(&mut self, p: &mut P) -> Result<(), CheckpointError> {
        if self.u32()? as usize != p.count() {
            return Err(CheckpointError::Malformed("parameter count"));
        }
        let mut result = Ok(());
        p.visit_mut(&mut |s| {
            for v in s.iter_mut() {
                match self.f32() {
                    Ok(x) => *v = x,
                    Err(e) => result = Err(e),
                }
            }
        });
        result
    }
    fn network<P: Parameters>(
        &mut self,
        params: &mut P,
        opt: &mut Adam<P>,
    ) -> Result<(), CheckpointError> {
        self.params(params)?;
        self.params(&mut opt.m)?;
        self.params(&mut opt.v)?;
        opt.step = self.u32()?;
        Ok(())
    }
}

fn sizes<const OBS: usize, const ACT: usize, const M: usize>() -> [u32; 4] {
    [OBS as u32, ACT as u32, HIDDEN as u32, M as u32]
}

/// The checkpoint bytes of `state` under the resolved `config`.
pub fn encode<const OBS: usize, const ACT: usize, const M: usize>(
    config: &Config,
    state: &TrainState<OBS, ACT, M>,
) -> Vec<u8> {
    let mut w = Writer(Vec::new());
    w.0.extend_from_slice(&MAGIC);
    w.u32(VERSION);
    sizes::<OBS, ACT, M>().iter().for_each(|&s| w.u32(s));
    let toml = config.to_toml();
    w.u32(toml.len() as u32);
    w.0.extend_from_slice(toml.as_bytes());
    w.u32(state.epoch);
    w.u64(state.env_steps);
    state.update_rng.iter().for_each(|&s| w.u32(s));
    w.bytes(state.objective.name.as_bytes());
    w.bytes(&state.objective.bytes);
    let s = &state.obs_stats;
    w.f64(s.count);
    s.mean.iter().for_each(|&v| w.f64(v));
    s.m2.iter().for_each(|&v| w.f64(v));
    let a = &state.agent;
    w.network(&a.policy, &a.policy_opt);
    w.network(&a.reward_critic, &a.reward_opt);
    for (critic, opt) in a.cost_critics.iter().zip(&a.cost_opts) {
        w.network(critic, opt);
    }
    let crc = crc32(&w.0);
    w.u32(crc);
    w.0
}

/// Checks magic, version and checksum; returns the stored configuration's TOML text.
pub fn stored_config(bytes: &[u8]) -> Result<String, CheckpointError> {
    if bytes.len() < MAGIC.len() + 8 {
        return Err(CheckpointError::Truncated);
    }
    if bytes[..8] != MAGIC {
        return Err(CheckpointError::BadMagic);
    }
    let mut r = Reader { bytes, pos: 8 };
    let version = r.u32()?;
    if version != VERSION {
        return Err(CheckpointError::UnsupportedVersion(version));
    }
    let body = bytes.len() - 4;
    let stored = u32::from_le_bytes(bytes[body..].try_into().expect("4 bytes"));
    let computed = crc32(&bytes[..body]);
    if stored != computed {
        return Err(CheckpointError::Checksum { stored, computed });
    }
    let r = &mut Reader {
        bytes: &bytes[..body],
        pos: 12 + 16,
    };
    let len = r.u32()? as usize;
    let text = r
        .bytes
        .get(r.pos..r.pos + len)
        .ok_or(CheckpointError::Truncated)?;
    String::from_utf8(text.to_vec()).map_err(|_| CheckpointError::Malformed("config text"))
}

/// Decodes a checkpoint for a task of these sizes; `fresh` supplies the Adam hyper-parameters
/// (from the config) and is overwritten with the stored networks and moments.
pub fn decode<const OBS: usize, const ACT: usize, const M: usize>(
    bytes: &[u8],
    mut fresh: Box<TrainAgent<OBS, ACT, M>>,
) -> Result<(String, TrainState<OBS, ACT, M>), CheckpointError> {
    let config = stored_config(bytes)?;
    let body = &bytes[..bytes.len() - 4];
    let mut r = Reader {
        bytes: body,
        pos: 12,
    };
    let found = [r.u32()?, r.u32()?, r.u32()?, r.u32()?];
    if found != sizes::<OBS, ACT, M>() {
        return Err(CheckpointError::Sizes {
            expected: sizes::<OBS, ACT, M>(),
            found,
        });
    }
    r.pos += 4 + config.len();
    let epoch = r.u32()?;
    let env_steps = r.u64()?;
    let update_rng = [r.u32()?, r.u32()?, r.u32()?, r.u32()?];
    let name = String::from_utf8(r.bytes(64)?.to_vec())
        .map_err(|_| CheckpointError::Malformed("objective tag"))?;
    let objective = ObjectiveState {
        name,
        bytes: r.bytes(MAX_OBJECTIVE_STATE)?.to_vec(),
    };
    let mut obs_stats = RunningStats::new();
    obs_stats.count = r.f64()?;
    for v in obs_stats.mean.iter_mut() {
        *v = r.f64()?;
    }
    for v in obs_stats.m2.iter_mut() {
        *v = r.f64()?;
    }
    let a = &mut *fresh;
    r.network(&mut a.policy, &mut a.policy_opt)?;
    r.network(&mut a.reward_critic, &mut a.reward_opt)?;
    for (critic, opt) in a.cost_critics.iter_mut().zip(a.cost_opts.iter_mut()) {
        r.network(critic, opt)?;
    }
    if r.pos != body.len() {
        return Err(CheckpointError::Malformed("trailing bytes"));
    }
    let state = TrainState {
        agent: fresh,
        objective,
        obs_stats,
        update_rng,
        epoch,
        env_steps,
    };
    validate(&state)?;
    Ok((config, state))
}

/// Checks that `value` satisfies `ok`, naming `field` if not.
fn check(field: &'static str, value: f64, ok: bool) -> Result<(), CheckpointError> {
    if ok {
        Ok(())
    } else {
        Err(CheckpointError::Invalid { field, value })
    }
}

/// Every parameter finite; with `non_negative`, also at least 0 (Adam's second moments).
fn check_params<P: Parameters>(
    field: &'static str,
    p: &P,
    non_negative: bool,
) -> Result<(), CheckpointError> {
    let mut bad: Option<f32> = None;
    p.visit(&mut |s| {
        let found = s
            .iter()
            .find(|v| !v.is_finite() || (non_negative && **v < 0.0));
        bad = bad.or(found.copied());
    });
    match bad {
        Some(v) => Err(CheckpointError::Invalid {
            field,
            value: v.into(),
        }),
        None => Ok(()),
    }
}

/// Checks the decoded values: the checksum only says the bytes are the ones written, not that
/// what was written can be trained or deployed (a NaN weight would give a blob `eval` refuses).
/// The objective's state is checked by the objective itself when it is restored
/// ([`ObjectiveState::restore`]).
fn validate<const OBS: usize, const ACT: usize, const M: usize>(
    state: &TrainState<OBS, ACT, M>,
) -> Result<(), CheckpointError> {
    let s = &state.obs_stats;
    check(
        "observation count",
        s.count,
        s.count.is_finite() && s.count >= 0.0,
    )?;
    for &v in &s.mean {
        check("observation mean", v, v.is_finite())?;
    }
    for &v in &s.m2 {
        check("observation m2", v, v.is_finite() && v >= 0.0)?;
    }
    let a = &state.agent;
    check_params("policy", &a.policy, false)?;
    check_params("policy Adam m", &a.policy_opt.m, false)?;
    check_params("policy Adam v", &a.policy_opt.v, true)?;
    check_params("reward critic", &a.reward_critic, false)?;
    check_params("reward critic Adam m", &a.reward_opt.m, false)?;
    check_params("reward critic Adam v", &a.reward_opt.v, true)?;
    for (critic, opt) in a.cost_critics.iter().zip(&a.cost_opts) {
        check_params("cost critic", critic, false)?;
        check_params("cost critic Adam m", &opt.m, false)?;
        check_params("cost critic Adam v", &opt.v, true)?;
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    let tmp = dir.join(format!(".{name}.tmp"));
    {
        let mut file = File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
    }
    fs::rename(&tmp, path)?;
    // Make the rename itself durable.
    File::open(dir)?.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;
    use appo_core::agent::AgentConfig;
    use appo_core::rng::Rng;

    fn state() -> TrainState<3, 2, 1> {
        let mut agent = Box::new(Agent::new(&AgentConfig::default(), 5));
        agent.policy_opt.step = 7;
        agent.cost_opts[0].v.l2.bias[3] = 0.25;
        let mut obs_stats = RunningStats::new();
        obs_stats.push(&[1.0, 2.0, 3.0]);
        obs_stats.push(&[0.0, -2.0, 5.0]);
        TrainState {
            agent,
            objective: ObjectiveState {
                name: "appo".into(),
                bytes: vec![1, 2, 3, 4, 5],
            },
            obs_stats,
            update_rng: Rng::new(3).state(),
            epoch: 4,
            env_steps: 4000,
        }
    }

    fn fresh() -> Box<TrainAgent<3, 2, 1>> {
        Box::new(Agent::new(&AgentConfig::default(), 99))
    }

    #[test]
    fn round_trip_is_exact() {
        let config = Config::default();
        let s = state();
        let bytes = encode(&config, &s);
        let (text, back) = decode::<3, 2, 1>(&bytes, fresh()).unwrap();
        assert_eq!(Config::from_toml(&text).unwrap(), config);
        assert_eq!(back, s);
    }

    #[test]
    fn corruption_and_mismatch_are_errors() {
        let bytes = encode(&Config::default(), &state());
        let mut bad = bytes.clone();
        bad[bytes.len() / 2] ^= 1;
        assert!(matches!(
            decode::<3, 2, 1>(&bad, fresh()),
            Err(CheckpointError::Checksum { .. })
        ));
        assert_eq!(
            decode::<3, 2, 1>(&bytes[..20], fresh()),
            Err(CheckpointError::Checksum {
                stored: u32::from_le_bytes(bytes[16..20].try_into().unwrap()),
                computed: crc32(&bytes[..16])
            })
        );
        assert_eq!(
            decode::<3, 2, 1>(&bytes[..5], fresh()),
            Err(CheckpointError::Truncated)
        );
        let mut magic = bytes.clone();
        magic[0] = b'X';
        assert_eq!(
            decode::<3, 2, 1>(&magic, fresh()),
            Err(CheckpointError::BadMagic)
        );
        let other = Box::new(Agent::<4, HIDDEN, 2, 1>::new(&AgentConfig::default(), 1));
        assert!(matches!(
            decode::<4, 2, 1>(&bytes, other),
            Err(CheckpointError::Sizes { .. })
        ));
        // Earlier formats are refused by name, with a valid checksum.
        for (old, commit) in [(1u32, "3998d21"), (2, "8878a10"), (3, "093bf8c")] {
            let mut older = bytes.clone();
            older[8..12].copy_from_slice(&old.to_le_bytes());
            let body = older.len() - 4;
            let crc = crc32(&older[..body]);
            older[body..].copy_from_slice(&crc.to_le_bytes());
            let err = decode::<3, 2, 1>(&older, fresh()).unwrap_err();
            assert_eq!(err, CheckpointError::UnsupportedVersion(old));
            let text = err.to_string();
            assert!(
                text.contains(&format!("version {old}")) && text.contains(commit),
                "{text}"
            );
        }
    }

    type Edit = fn(&mut TrainState<3, 2, 1>);

    /// Re-encodes `state` after `edit` (so the checksum is valid) and decodes it.
    fn decode_edited(edit: impl FnOnce(&mut TrainState<3, 2, 1>)) -> Result<(), CheckpointError> {
        let mut s = state();
        edit(&mut s);
        decode::<3, 2, 1>(&encode(&Config::default(), &s), fresh()).map(|_| ())
    }

    /// The objective's state is validated by the objective when restored: a NaN λ, another
    /// objective's tag, trailing bytes and a short state are each refused, and a good state
    /// round-trips exactly.
    #[test]
    fn objective_state_is_checked_on_restore() {
        use appo_core::objective::{Appo, AppoConfig, Lagrangian, LagrangianConfig};
        let mut appo = Appo::<1>::new(AppoConfig::default()).unwrap();
        appo.set_multipliers([2.5], 0.05);
        let saved = ObjectiveState::of(&appo).unwrap();
        let mut back = Appo::<1>::new(AppoConfig::default()).unwrap();
        saved.restore(&mut back).unwrap();
        assert_eq!(back.state(), appo.state());

        let mut nan = saved.clone();
        nan.bytes[..4].copy_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(
            nan.restore(&mut back),
            Err(CheckpointError::ObjectiveState(StateError::Invalid {
                field: "lambda"
            }))
        );
        assert_eq!(
            back.state(),
            appo.state(),
            "a refused state changes nothing"
        );
        let mut long = saved.clone();
        long.bytes.push(0);
        assert_eq!(
            long.restore(&mut back),
            Err(CheckpointError::ObjectiveState(StateError::Trailing {
                bytes: 1
            }))
        );
        let mut short = saved.clone();
        short.bytes.pop();
        assert_eq!(
            short.restore(&mut back),
            Err(CheckpointError::ObjectiveState(StateError::Truncated))
        );
        let mut pdo = Lagrangian::<1>::new(LagrangianConfig::default());
        assert!(matches!(
            saved.restore(&mut pdo),
            Err(CheckpointError::ObjectiveMismatch { .. })
        ));
    }

    #[test]
    fn values_no_training_produces_are_refused() {
        decode_edited(|_| {}).unwrap();
        let cases: [(&str, Edit); 5] = [
            ("policy", |s| s.agent.policy.mean.l1.weight[0][0] = f32::NAN),
            ("cost critic Adam v", |s| {
                s.agent.cost_opts[0].v.l2.bias[3] = -1.0
            }),
            ("observation mean", |s| s.obs_stats.mean[0] = f64::NAN),
            ("observation m2", |s| s.obs_stats.m2[1] = -2.0),
            ("reward critic", |s| {
                s.agent.reward_critic.l3.bias[0] = f32::NAN
            }),
        ];
        for (field, edit) in cases {
            let err = decode_edited(edit).unwrap_err();
            assert!(
                matches!(err, CheckpointError::Invalid { field: f, .. } if f == field),
                "{field}: {err}"
            );
        }
    }
}
