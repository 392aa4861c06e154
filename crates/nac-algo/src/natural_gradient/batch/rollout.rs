//! The learner on the library's executor: `num_envs` copies of a Rust environment.

use super::learner::{BatchNaturalGradient, BatchNgUpdate};
use super::scratch::RolloutScratch;
use crate::error::AlgoError;
use crate::learner::{Iteration, Learner, Progress};
use nac_env::Environment;
use nac_policy::batch::BatchGaussian;
use rand::Rng;

/// One iteration per call: every copy is reset from `rng`, stepped `T` times with actions
/// drawn from `rng` (a copy whose episode ends is reset at once), and the batch updates the
/// policy. Allocation-free per step.
impl<E: Environment + ?Sized> Learner<E> for BatchNaturalGradient {
    type Policy = BatchGaussian;
    type Update = BatchNgUpdate;

    fn next_update<R: Rng + ?Sized>(
        &mut self,
        env: &E,
        rng: &mut R,
        _max_steps: usize,
    ) -> Result<Iteration<BatchNgUpdate>, AlgoError> {
        let (n, m) = (self.policy.obs_dim(), self.policy.action_dim());
        crate::learner::check_env_dims(env, n, m)?;
        let e = self.params.num_envs;
        let mut s = std::mem::replace(&mut self.rollout, RolloutScratch::new(0, 0, 0));
        self.begin_batch();
        for i in 0..e {
            env.reset(rng, &mut s.x[i * n..(i + 1) * n]);
        }
        let res = (|| {
            for _ in 0..self.steps_per_env() {
                self.act(&s.x, rng, &mut s.u)?;
                for i in 0..e {
                    let st = env.step(
                        &s.x[i * n..(i + 1) * n],
                        &s.u[i * m..(i + 1) * m],
                        rng,
                        &mut s.x_next[i * n..(i + 1) * n],
                    );
                    s.r[i] = st.reward;
                    s.term[i] = st.terminated;
                    s.trunc[i] = st.truncated;
                }
                self.observe(&s.r, &s.term, &s.trunc, &s.x_next, None)?;
                for i in 0..e {
                    if s.term[i] || s.trunc[i] {
                        env.reset(rng, &mut s.x[i * n..(i + 1) * n]);
                    } else {
                        s.x[i * n..(i + 1) * n].copy_from_slice(&s.x_next[i * n..(i + 1) * n]);
                    }
                }
            }
            self.update()
        })();
        self.rollout = s;
        Ok(Iteration::updated(res?))
    }

    fn progress(&self) -> Progress {
        self.progress
    }

    fn policy(&self) -> &BatchGaussian {
        &self.policy
    }
}
