//! The policy file: a [`BatchGaussian`] with its normalization and features, versioned.

use super::codec::{ByteReader, ByteWriter, FileError, read, write_atomic};
use super::features::{FeatureMap, FourierFeatures};
use super::gaussian::BatchGaussian;
use super::mlp::MlpFeatures;
use super::normalizer::ObsNormalizer;
use std::path::Path;

/// The magic bytes of a policy file.
pub const POLICY_MAGIC: &[u8] = b"nac-policy\0";

/// The policy file format this build reads and writes.
pub const POLICY_FORMAT_VERSION: u32 = 1;

const KIND: &str = "nac policy";
/// No dimension in a policy file exceeds this (a corrupt length is refused, not allocated).
const MAX_DIM: usize = 1 << 24;

impl BatchGaussian {
    /// Appends the policy to a file under construction (the payload of a policy file, also
    /// embedded in learner checkpoints).
    pub fn write_to(&self, w: &mut ByteWriter) {
        let n = self.obs_dim();
        w.u64(match self.feature_map() {
            FeatureMap::Linear => 0,
            FeatureMap::Fourier(_) => 1,
            FeatureMap::Mlp(_) => 2,
        });
        w.usize(n);
        w.usize(self.action_dim());
        let z = self.normalizer();
        w.f64(z.count());
        w.f64s(z.mean());
        w.f64s(z.m2());
        if let FeatureMap::Fourier(f) = self.feature_map() {
            w.f64(f.bandwidth());
            w.f64s(f.projection());
            w.f64s(f.phases());
        }
        if let FeatureMap::Mlp(h) = self.feature_map() {
            let [h1, h2] = h.hidden();
            w.usize(h1);
            w.usize(h2);
        }
        w.f64s(self.params());
    }

    /// Reads a policy written by [`write_to`](BatchGaussian::write_to).
    ///
    /// Errors: [`FileError::Corrupt`] for any inconsistency.
    pub fn read_from(r: &mut ByteReader<'_>) -> Result<Self, FileError> {
        let kind = r.u64()?;
        let n = r.usize(MAX_DIM)?;
        let m = r.usize(MAX_DIM)?;
        let count = r.f64()?;
        let mean = r.f64s(Some(n))?;
        let m2 = r.f64s(Some(n))?;
        let z = ObsNormalizer::from_stats(count, mean, m2).map_err(|e| r.corrupt(e.to_string()))?;
        let features = match kind {
            0 => FeatureMap::Linear,
            1 => {
                let nu = r.f64()?;
                let proj = r.f64s(None)?;
                let phase = r.f64s(None)?;
                FeatureMap::Fourier(
                    FourierFeatures::from_parts(n, proj, phase, nu).map_err(|e| r.corrupt(e.to_string()))?,
                )
            }
            2 => {
                let hidden = [r.usize(MAX_DIM)?, r.usize(MAX_DIM)?];
                FeatureMap::Mlp(MlpFeatures::new(n, hidden).map_err(|e| r.corrupt(e.to_string()))?)
            }
            k => return Err(r.corrupt(format!("unknown feature map {k}"))),
        };
        let theta = r.f64s(None)?;
        BatchGaussian::from_parts(z, features, theta, m).map_err(|e| r.corrupt(e.to_string()))
    }

    /// The policy as the bytes of a policy file (format [`POLICY_FORMAT_VERSION`]).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = ByteWriter::new(POLICY_MAGIC, POLICY_FORMAT_VERSION);
        self.write_to(&mut w);
        w.finish()
    }

    /// A policy from the bytes of a policy file.
    ///
    /// Errors: [`FileError::WrongKind`] (not a policy file), [`FileError::Version`] (another
    /// format version), [`FileError::Corrupt`] (truncated, altered or inconsistent).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, FileError> {
        let mut r = ByteReader::open(bytes, KIND, POLICY_MAGIC, POLICY_FORMAT_VERSION)?;
        let pi = Self::read_from(&mut r)?;
        r.finish()?;
        Ok(pi)
    }

    /// Saves the policy to `path` atomically (temporary file and rename).
    ///
    /// Errors: [`FileError::Io`].
    pub fn save(&self, path: &Path) -> Result<(), FileError> {
        write_atomic(path, &self.to_bytes())
    }

    /// Loads a policy saved by [`save`](BatchGaussian::save).
    ///
    /// Errors: as for [`from_bytes`](BatchGaussian::from_bytes), and [`FileError::Io`].
    pub fn load(path: &Path) -> Result<Self, FileError> {
        Self::from_bytes(&read(path)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_pcg::Pcg64;

    fn trained() -> Vec<BatchGaussian> {
        let mut rng = Pcg64::new(1, 2);
        let mut v = vec![
            BatchGaussian::linear(2, 1, &[-0.5]).unwrap(),
            BatchGaussian::fourier(2, 2, 16, &[0.0, 0.3], &mut rng).unwrap(),
            BatchGaussian::mlp(2, 2, [5, 3], &[0.0, 0.3], &mut rng).unwrap(),
        ];
        for pi in &mut v {
            pi.normalizer_mut().merge_batch(&[1.0, 2.0, 3.0, 5.0, -1.0, 0.25]);
            let t: Vec<f64> = (0..pi.num_params()).map(|k| 0.1 * k as f64 - 0.3).collect();
            pi.set_params(&t).unwrap();
        }
        v
    }

    #[test]
    fn a_saved_policy_loads_to_the_same_bits_and_actions() {
        let dir = std::env::temp_dir().join(format!("nac-policy-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for pi in trained() {
            let path = dir.join(format!("{}.nacpol", pi.feature_map().name()));
            pi.save(&path).unwrap();
            let back = BatchGaussian::load(&path).unwrap();
            assert_eq!(back, pi);
            let (mut s, mut a, mut b) = (vec![0.0; pi.feature_dim()], vec![0.0; 2], vec![0.0; 2]);
            let obs = [0.7, -3.0];
            pi.act(&obs, &mut s, &mut a[..pi.action_dim()]);
            back.act(&obs, &mut s, &mut b[..pi.action_dim()]);
            assert_eq!(
                a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                b.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn other_versions_and_corrupt_files_are_named_errors() {
        let bytes = trained()[1].to_bytes();
        let mut other = bytes.clone();
        other[POLICY_MAGIC.len()] = 2;
        assert!(matches!(
            BatchGaussian::from_bytes(&other),
            Err(FileError::Version { found: 2, supported: 1, .. })
        ));
        for cut in [0, 5, bytes.len() / 2, bytes.len() - 1] {
            assert!(BatchGaussian::from_bytes(&bytes[..cut]).is_err(), "truncated at {cut} was read");
        }
        let mut flipped = bytes.clone();
        flipped[bytes.len() / 2] ^= 0x10;
        assert!(matches!(BatchGaussian::from_bytes(&flipped), Err(FileError::Corrupt { .. })));
        assert!(matches!(BatchGaussian::from_bytes(b"hello, world"), Err(FileError::WrongKind { .. })));
        assert!(BatchGaussian::from_bytes(&bytes).is_ok());
    }
}
