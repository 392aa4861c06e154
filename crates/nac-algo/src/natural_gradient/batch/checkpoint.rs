//! The learner's checkpoint: everything an iteration starts from, in one versioned file.

use super::learner::BatchNaturalGradient;
use super::params::BatchNgParams;
use crate::error::AlgoError;
use crate::learner::Progress;
use nac_policy::batch::BatchGaussian;
use nac_policy::batch::codec::{ByteReader, ByteWriter, FileError};

/// The magic bytes of a learner checkpoint.
pub const CHECKPOINT_MAGIC: &[u8] = b"nac-batch-ng-checkpoint\0";

/// The checkpoint format this build reads and writes.
pub const CHECKPOINT_FORMAT_VERSION: u32 = 1;

const KIND: &str = "nac checkpoint";

impl BatchNaturalGradient {
    /// The learner between iterations as the bytes of a checkpoint file: the
    /// hyperparameters, `γ`, the policy (with its normalizer and features), the baseline,
    /// the counters, and `extra` (the caller's own state, e.g. its history), so that
    /// [`from_checkpoint`](Self::from_checkpoint) continues to the same bits as an
    /// uninterrupted run when the caller derives each iteration's generator from the
    /// iteration count.
    pub fn to_checkpoint(&self, extra: &[u8]) -> Vec<u8> {
        let mut w = ByteWriter::new(CHECKPOINT_MAGIC, CHECKPOINT_FORMAT_VERSION);
        let params = serde_json::to_vec(&self.params).expect("the parameters serialize");
        w.bytes(&params);
        w.f64(self.gamma);
        self.policy.write_to(&mut w);
        w.f64s(&self.baseline.copy().weights());
        w.usize(self.progress.steps);
        w.usize(self.progress.updates);
        w.bytes(extra);
        w.finish()
    }

    /// A learner from checkpoint bytes, and the caller's `extra`.
    ///
    /// Errors: [`FileError::WrongKind`], [`FileError::Version`], [`FileError::Corrupt`].
    pub fn from_checkpoint(bytes: &[u8]) -> Result<(Self, Vec<u8>), FileError> {
        let mut r = ByteReader::open(bytes, KIND, CHECKPOINT_MAGIC, CHECKPOINT_FORMAT_VERSION)?;
        let params: BatchNgParams =
            serde_json::from_slice(r.bytes()?).map_err(|e| r.corrupt(format!("parameters: {e}")))?;
        let gamma = r.f64()?;
        let policy = BatchGaussian::read_from(&mut r)?;
        let weights = r.f64s(None)?;
        let steps = r.usize(usize::MAX)?;
        let updates = r.usize(usize::MAX)?;
        let extra = r.bytes()?.to_vec();
        r.finish()?;
        let mut l = Self::new(params, policy, gamma)
            .map_err(|e: AlgoError| FileError::Corrupt { kind: KIND, reason: e.to_string() })?;
        if !l.baseline.get_mut().set_weights(&weights) {
            return Err(FileError::Corrupt { kind: KIND, reason: "baseline weights".into() });
        }
        l.progress = Progress { steps, updates };
        Ok((l, extra))
    }
}
