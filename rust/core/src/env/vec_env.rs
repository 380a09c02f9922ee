//! `num_envs` environments stepped in parallel (rayon) with autoreset.
//!
//! Autoreset NEXT_STEP (Gymnasium's default): the step after a sub-environment terminated or
//! truncated resets it (its generator continues, no reseeding) and ignores its action. SAME_STEP
//! autoreset is built from [`VecEnv::reset_where`]; a time limit kept by the caller from
//! [`VecEnv::end_episodes`]. Sub-environment `i` of a vector reset with seed `s` is seeded `s + i`,
//! so it reproduces the single env reset with seed `s + i` bit for bit.

use std::sync::Arc;

use rayon::prelude::*;

use crate::env::{Env, EnvConfig, EnvSpec, NmpcOptions, StepInfo};
use crate::error::BipedError;
use crate::policies::action::validate_action;
use crate::policies::nmpc::{LabelConvergence, NmpcDecision, NmpcLabel};
use crate::sim::system::Biped;

/// Most sub-environments of one vector env (a few kB of state each): a larger `num_envs` is an
/// `InvalidParameter`, not an allocation that aborts the process.
pub const MAX_NUM_ENVS: usize = 1 << 16;

/// What one sub-environment did in a [`VecEnv::step`].
#[derive(Clone, Debug, PartialEq)]
pub struct VecStep {
    /// Its step's report (the default, all zeros, when it was reset instead).
    pub info: StepInfo,
    /// It was reset by this step (autoreset NEXT_STEP) and its action ignored.
    pub was_reset: bool,
}

/// `num_envs` environments sharing one [`EnvSpec`], stepped in parallel.
#[derive(Debug)]
pub struct VecEnv {
    envs: Vec<Env>,
    /// Sub-environments to reset at their next step.
    pending_reset: Vec<bool>,
}

impl VecEnv {
    /// `num_envs` environments of the default system with the keyword parameters `config`,
    /// sub-environment `i` seeded `seed + i`.
    pub fn new(config: EnvConfig, num_envs: usize, seed: u64) -> Result<Self, BipedError> {
        Self::with_spec(Arc::new(EnvSpec::new(Biped::default(), config)?), num_envs, seed)
    }

    /// `num_envs` environments of `spec`, sub-environment `i` seeded `seed + i`.
    pub fn with_spec(spec: Arc<EnvSpec>, num_envs: usize, seed: u64) -> Result<Self, BipedError> {
        if !(1..=MAX_NUM_ENVS).contains(&num_envs) {
            return Err(BipedError::InvalidParameter {
                name: "num_envs",
                reason: format!("must be in [1, {MAX_NUM_ENVS}], got {num_envs}"),
            });
        }
        let envs = (0..num_envs).map(|i| Env::with_spec(Arc::clone(&spec), seed.wrapping_add(i as u64))).collect();
        Ok(Self { envs, pending_reset: vec![false; num_envs] })
    }

    /// Number of sub-environments.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// The shared spec.
    pub fn spec(&self) -> &Arc<EnvSpec> {
        self.envs[0].spec()
    }

    /// The sub-environments.
    pub fn envs(&self) -> &[Env] {
        &self.envs
    }

    /// Turns the recording of every integration step on or off in every sub-environment
    /// ([`Env::set_recording`]: each recording restarts at its sub-environment's reset).
    pub fn set_recording(&mut self, on: bool) {
        for env in &mut self.envs {
            env.set_recording(on);
        }
    }

    /// Which sub-environments will be reset by the next [`VecEnv::step`].
    pub fn pending_reset(&self) -> &[bool] {
        &self.pending_reset
    }

    fn check_len(&self, what: &'static str, got: usize, per_env: usize) -> Result<(), BipedError> {
        let expected = self.envs.len() * per_env;
        if got == expected {
            Ok(())
        } else {
            Err(BipedError::WrongLength { what, expected, got })
        }
    }

    /// Resets every sub-environment, `seeds[i]` reseeding sub-environment `i` (None: its generator
    /// continues), and writes the observations row by row into `obs` (`num_envs * obs_dim`).
    pub fn reset(&mut self, seeds: &[Option<u64>], obs: &mut [f32]) -> Result<(), BipedError> {
        let dim = self.spec().obs_dim();
        self.check_len("seeds", seeds.len(), 1)?;
        self.check_len("observations", obs.len(), dim)?;
        self.envs.par_iter_mut().zip(obs.par_chunks_mut(dim)).zip(seeds.par_iter()).try_for_each(|((env, o), seed)| env.reset(*seed, o))?;
        self.pending_reset.fill(false);
        Ok(())
    }

    /// Resets the sub-environments where `mask` is true right away (their generators continue)
    /// and clears their pending autoreset; writes every sub-environment's current observation.
    pub fn reset_where(&mut self, mask: &[bool], obs: &mut [f32]) -> Result<(), BipedError> {
        let dim = self.spec().obs_dim();
        self.check_len("mask", mask.len(), 1)?;
        self.check_len("observations", obs.len(), dim)?;
        self.envs.par_iter_mut().zip(obs.par_chunks_mut(dim)).zip(mask.par_iter()).try_for_each(|((env, o), &reset)| {
            if reset {
                env.reset(None, o)
            } else {
                env.observe(o);
                Ok(())
            }
        })?;
        for (p, &m) in self.pending_reset.iter_mut().zip(mask) {
            *p &= !m;
        }
        Ok(())
    }

    /// Ends the episodes of the sub-environments where `mask` is true (a time limit kept by the
    /// caller): their next step resets them and ignores their action, as after a truncation.
    pub fn end_episodes(&mut self, mask: &[bool]) -> Result<(), BipedError> {
        self.check_len("mask", mask.len(), 1)?;
        for (pending, &end) in self.pending_reset.iter_mut().zip(mask) {
            *pending |= end;
        }
        Ok(())
    }

    /// Steps every sub-environment with its row of `actions` (`num_envs * act_dim`), writing the
    /// observations into `obs`. Every row that will be used is checked before any
    /// sub-environment moves, so a refused call changes nothing.
    pub fn step(&mut self, actions: &[f64], obs: &mut [f32]) -> Result<Vec<VecStep>, BipedError> {
        let spec = Arc::clone(self.spec());
        let (dim, act) = (spec.obs_dim(), spec.act_dim());
        self.check_len("actions", actions.len(), act)?;
        self.check_len("observations", obs.len(), dim)?;
        for (i, row) in actions.chunks(act).enumerate() {
            if !self.pending_reset[i] {
                validate_action(spec.sys.model(), spec.config.action_mode, row)
                    .map_err(|e| BipedError::InvalidParameter { name: "actions", reason: format!("row {i}: {e}") })?;
            }
        }
        let steps: Vec<VecStep> = self
            .envs
            .par_iter_mut()
            .zip(obs.par_chunks_mut(dim))
            .zip(actions.par_chunks(act))
            .zip(self.pending_reset.par_iter())
            .map(|(((env, o), a), &reset)| {
                if reset {
                    env.reset(None, o)?;
                    Ok(VecStep { info: StepInfo::default(), was_reset: true })
                } else {
                    Ok(VecStep { info: env.step(a, o)?, was_reset: false })
                }
            })
            .collect::<Result<_, BipedError>>()?;
        for (pending, s) in self.pending_reset.iter_mut().zip(&steps) {
            *pending = !s.was_reset && (s.info.terminated || s.info.truncated);
        }
        Ok(steps)
    }

    /// Every sub-environment's [`Env::snapshot`] and the pending autoresets: the vector env's
    /// mutable state, for [`VecEnv::restore`].
    pub fn snapshot(&self) -> (Vec<Vec<u8>>, Vec<bool>) {
        (self.envs.iter().map(Env::snapshot).collect(), self.pending_reset.clone())
    }

    /// Restores a [`VecEnv::snapshot`] of a vector env with this one's keywords and size; on an
    /// error nothing changes.
    pub fn restore(&mut self, snapshots: &[Vec<u8>], pending_reset: &[bool]) -> Result<(), BipedError> {
        self.check_len("snapshots", snapshots.len(), 1)?;
        self.check_len("pending resets", pending_reset.len(), 1)?;
        let spec = Arc::clone(self.spec());
        let restored = snapshots
            .iter()
            .map(|bytes| {
                let mut env = Env::with_spec(Arc::clone(&spec), 0);
                env.restore(bytes)?;
                Ok(env)
            })
            .collect::<Result<Vec<Env>, BipedError>>()?;
        for (env, mut new) in self.envs.iter_mut().zip(restored) {
            new.set_recording(env.trajectory().is_some());
            *env = new;
        }
        self.pending_reset.copy_from_slice(pending_reset);
        Ok(())
    }

    /// The default thrust law's actions (`num_envs * act_dim`); zeros for a sub-environment
    /// waiting for its autoreset.
    pub fn default_law_actions(&mut self) -> Result<Vec<f64>, BipedError> {
        let act = self.spec().act_dim();
        let rows: Vec<Vec<f64>> = self
            .envs
            .par_iter_mut()
            .zip(self.pending_reset.par_iter())
            .map(|(env, &reset)| if reset { Ok(vec![0.0; act]) } else { env.default_law_action() })
            .collect::<Result<_, BipedError>>()?;
        Ok(rows.concat())
    }

    /// The reference NMPC's decisions with `options` ([`Env::nmpc_decision`]); None for a
    /// sub-environment waiting for its autoreset (its action is ignored by the next step).
    pub fn nmpc_decisions(&mut self, options: &NmpcOptions) -> Result<Vec<Option<NmpcDecision>>, BipedError> {
        self.envs
            .par_iter_mut()
            .zip(self.pending_reset.par_iter())
            .map(|(env, &reset)| if reset { Ok(None) } else { env.nmpc_decision(options).map(Some) })
            .collect()
    }

    /// The NMPC's history-independent labels ([`Env::nmpc_label`]); None for a sub-environment
    /// waiting for its autoreset.
    pub fn nmpc_labels(&self, options: &NmpcOptions, convergence: &LabelConvergence) -> Result<Vec<Option<NmpcLabel>>, BipedError> {
        self.envs
            .par_iter()
            .zip(self.pending_reset.par_iter())
            .map(|(env, &reset)| if reset { Ok(None) } else { env.nmpc_label(options, convergence).map(Some) })
            .collect()
    }

    /// Every sub-environment's current observation, row by row, into `obs` (`num_envs * obs_dim`).
    pub fn observe(&self, obs: &mut [f32]) {
        let dim = self.spec().obs_dim();
        for (env, row) in self.envs.iter().zip(obs.chunks_mut(dim)) {
            env.observe(row);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sub-environment `i` seeded `s + i` is the single env seeded `s + i`, autoresets included.
    #[test]
    fn sub_environments_are_single_envs_with_autoreset() {
        let config = EnvConfig { max_gait_steps: 1, ..EnvConfig::default() };
        let mut v = VecEnv::new(config.clone(), 3, 0).unwrap();
        let dim = v.spec().obs_dim();
        let mut obs = vec![0.0f32; 3 * dim];
        v.reset(&[Some(5), Some(6), Some(7)], &mut obs).unwrap();
        let mut single = Env::new(config, 0).unwrap();
        let mut o = vec![0.0f32; dim];
        single.reset(Some(6), &mut o).unwrap();
        assert_eq!(&obs[dim..2 * dim], &o[..]);
        let mut resets = 0;
        for _ in 0..25 {
            let steps = v.step(&[0.0, 0.0, 0.0], &mut obs).unwrap();
            if steps[1].was_reset {
                resets += 1;
                single.reset(None, &mut o).unwrap();
            } else {
                assert_eq!(steps[1].info, single.step(&[0.0], &mut o).unwrap());
            }
            assert_eq!(&obs[dim..2 * dim], &o[..]);
        }
        assert!(resets >= 1, "a one-step episode ends within 25 env steps");
        assert!(v.step(&[0.0, f64::NAN, 0.0], &mut obs).is_err() || v.pending_reset()[1]);
        assert!(VecEnv::new(EnvConfig::default(), 0, 0).is_err());
        assert!(VecEnv::new(EnvConfig::default(), MAX_NUM_ENVS + 1, 0).is_err());
    }
}
