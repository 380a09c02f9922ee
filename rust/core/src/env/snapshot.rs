//! Saving and restoring an env's mutable state exactly: what a planner that branches needs, and what
//! pickling and `copy.deepcopy` of the Python envs are built on.
//!
//! A snapshot holds the simulator state, the generator's position, the episode's domain
//! randomisation, the last and the delayed action, the episode's bookkeeping, the current
//! observation (its sensor noise included), the default law's choice for the current window and the
//! single support in progress (with `thrust_phases="gait"`; its peak figures restart, the env does
//! not report them).
//! Stepping a restored env gives bit for bit what the original gives. Not in it: the NMPC's plan
//! (a restored env's NMPC plans afresh, as after a reset) and the recorded trajectory (it restarts
//! empty when recording is on).

use std::sync::Arc;

use crate::env::{episode_system, Env, ThrustPhases};
use crate::error::BipedError;
use crate::model::{BipedState, Phase, Vector5};
use crate::sim::push::Push;
use crate::sim::single_support::{SsProgress, SsRun};
use crate::sim::start::SeededRng;

/// Layout version of [`Env::snapshot`]'s bytes.
pub const SNAPSHOT_VERSION: u32 = 2;
/// First bytes of every snapshot.
const MAGIC: &[u8; 8] = b"TBIPSNAP";

#[derive(Default)]
struct Writer(Vec<u8>);

impl Writer {
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn flag(&mut self, v: bool) {
        self.0.push(u8::from(v));
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        v.iter().for_each(|&x| self.f64(x));
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
}

fn corrupt(reason: &str) -> BipedError {
    BipedError::InvalidParameter { name: "state", reason: format!("not a snapshot of this env: {reason}") }
}

impl<'a> Reader<'a> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], BipedError> {
        if self.bytes.len() < N {
            return Err(corrupt("too short"));
        }
        let (head, rest) = self.bytes.split_at(N);
        self.bytes = rest;
        Ok(head.try_into().expect("N bytes"))
    }
    fn u32(&mut self) -> Result<u32, BipedError> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn u64(&mut self) -> Result<u64, BipedError> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    fn f64(&mut self) -> Result<f64, BipedError> {
        Ok(f64::from_le_bytes(self.take()?))
    }
    fn flag(&mut self) -> Result<bool, BipedError> {
        match self.take::<1>()?[0] {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(corrupt("a flag is neither 0 nor 1")),
        }
    }
    fn f64s(&mut self, expected: usize) -> Result<Vec<f64>, BipedError> {
        if self.u32()? as usize != expected {
            return Err(corrupt("a vector has the wrong length (another action mode or thruster set?)"));
        }
        (0..expected).map(|_| self.f64()).collect()
    }
    fn vector5(&mut self) -> Result<Vector5, BipedError> {
        let mut v = Vector5::zeros();
        for x in v.iter_mut() {
            *x = self.f64()?;
        }
        Ok(v)
    }
}

impl Env {
    /// The env's mutable state as bytes (see the module docs for what it holds), for
    /// [`Env::restore`] on this env or on another env of the same keywords.
    pub fn snapshot(&self) -> Vec<u8> {
        let mut w = Writer::default();
        w.0.extend_from_slice(MAGIC);
        w.u32(SNAPSHOT_VERSION);
        w.u32(self.spec.obs_dim() as u32);
        w.u32(self.spec.act_dim() as u32);
        let s = &self.state;
        s.qe.iter().chain(s.qde.iter()).for_each(|&x| w.f64(x));
        w.f64(s.stance_anchor);
        w.flag(s.rear_anchor.is_some());
        w.f64(s.rear_anchor.unwrap_or(0.0));
        match s.phase {
            Phase::Window { interval } => {
                w.flag(true);
                w.u32(interval);
            }
            Phase::SingleSupport => {
                w.flag(false);
                w.u32(0);
            }
        }
        w.f64(s.time);
        w.u32(s.gait_steps);
        w.f64(s.governor[0]);
        w.f64(s.governor[1]);
        w.0.extend_from_slice(&self.rng.get_seed());
        w.u64(self.rng.get_stream());
        w.0.extend_from_slice(&self.rng.get_word_pos().to_le_bytes());
        w.flag(self.episode_draws.is_some());
        w.f64s(&self.episode_draws.unwrap_or_default());
        w.f64s(&self.last_action);
        w.flag(self.done);
        w.f64(self.gait_step_start.0);
        w.f64(self.gait_step_start.1);
        w.flag(self.delayed_action.is_some());
        w.f64s(self.delayed_action.as_deref().unwrap_or(&vec![0.0; self.spec.act_dim()]));
        w.u32(self.observation.len() as u32);
        self.observation.iter().for_each(|&x| w.0.extend_from_slice(&x.to_le_bytes()));
        let chosen = self.default_law.chosen_level();
        w.flag(chosen.is_some());
        let (step, start, level) = chosen.unwrap_or((0, 0, 0.0));
        w.u32(step);
        w.u64(start);
        w.f64(level);
        // The single support in progress (`thrust_phases="gait"`): where it stands and its thrust.
        w.flag(self.ss_run.is_some());
        let (progress, thrust) = match &self.ss_run {
            Some(run) => (run.progress(), run.thrust().to_vec()),
            None => (SsProgress { start: 0.0, steps: 0, time_shift: 0.0, armed: false, push: None }, Vec::new()),
        };
        w.f64(progress.start);
        w.u64(progress.steps);
        w.f64(progress.time_shift);
        w.flag(progress.armed);
        w.flag(progress.push.is_some());
        let push = progress.push.unwrap_or(Push { theta: 0.0, impulse: nalgebra::Vector2::zeros() });
        [push.theta, push.impulse[0], push.impulse[1]].iter().for_each(|&x| w.f64(x));
        w.flag(!thrust.is_empty());
        w.f64s(if thrust.is_empty() { &[] } else { &thrust });
        w.0
    }

    /// Restores a [`Env::snapshot`]. Bytes that are not a snapshot of an env with this env's
    /// sizes are an `InvalidParameter`, and then nothing changes.
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), BipedError> {
        let mut r = Reader { bytes };
        if &r.take::<8>()? != MAGIC {
            return Err(corrupt("no snapshot header"));
        }
        let version = r.u32()?;
        if version != SNAPSHOT_VERSION {
            return Err(corrupt(&format!("layout version {version}, this build reads {SNAPSHOT_VERSION}")));
        }
        let (obs_dim, act_dim) = (self.spec.obs_dim(), self.spec.act_dim());
        if r.u32()? as usize != obs_dim || r.u32()? as usize != act_dim {
            return Err(corrupt("the observation or action size differs"));
        }
        let (qe, qde) = (r.vector5()?, r.vector5()?);
        let stance_anchor = r.f64()?;
        let rear = (r.flag()?, r.f64()?);
        let phase = match (r.flag()?, r.u32()?) {
            (true, interval) if interval < self.spec.sys.settings().window_intervals => Phase::Window { interval },
            (false, _) => Phase::SingleSupport,
            _ => return Err(corrupt("window interval out of range")),
        };
        let (time, gait_steps) = (r.f64()?, r.u32()?);
        let governor = nalgebra::Vector2::new(r.f64()?, r.f64()?);
        let state = BipedState { qe, qde, stance_anchor, rear_anchor: rear.0.then_some(rear.1), phase, time, gait_steps, governor };
        state.check_finite().map_err(|_| corrupt("a non-finite state"))?;
        let seed: [u8; 32] = r.take()?;
        let stream = r.u64()?;
        let word_pos = u128::from_le_bytes(r.take()?);
        let has_draws = r.flag()?;
        let draws = r.f64s(7)?;
        let last_action = r.f64s(act_dim)?;
        let done = r.flag()?;
        let gait_step_start = (r.f64()?, r.f64()?);
        let has_delayed = r.flag()?;
        let delayed = r.f64s(act_dim)?;
        if r.u32()? as usize != obs_dim {
            return Err(corrupt("the observation size differs"));
        }
        let observation: Vec<f32> = (0..obs_dim).map(|_| r.take::<4>().map(f32::from_le_bytes)).collect::<Result<_, _>>()?;
        let has_chosen = r.flag()?;
        let chosen = (r.u32()?, r.u64()?, r.f64()?);
        let has_run = r.flag()?;
        let (run_start, run_steps, time_shift, armed) = (r.f64()?, r.u64()?, r.f64()?, r.flag()?);
        let has_push = r.flag()?;
        let push = Push { theta: r.f64()?, impulse: nalgebra::Vector2::new(r.f64()?, r.f64()?) };
        let thrust_on = r.flag()?;
        let thrust = r.f64s(if thrust_on { self.spec.thrust_range.len() } else { 0 })?;
        if !r.bytes.is_empty() {
            return Err(corrupt("trailing bytes"));
        }
        let episode_draws: Option<[f64; 7]> = has_draws.then(|| draws.try_into().expect("seven draws"));
        if episode_draws.is_some() != self.spec.config.randomizes() {
            return Err(corrupt("domain randomisation is on in one env and off in the other"));
        }
        let sys = match &episode_draws {
            Some(u) => Arc::new(episode_system(&self.spec, u)?),
            None => Arc::new(self.spec.sys.clone()),
        };
        let gait = self.spec.config.thrust_phases == ThrustPhases::Gait;
        if has_run != (gait && !done && phase == Phase::SingleSupport) {
            return Err(corrupt("a single support in progress where there is none, or none where there is one"));
        }
        let ss_run = if has_run {
            let progress = SsProgress { start: run_start, steps: run_steps, time_shift, armed, push: has_push.then_some(push) };
            Some(SsRun::resume(&sys, &state, progress, &thrust).map_err(|_| corrupt("a single support that cannot go on"))?)
        } else {
            None
        };
        // Everything read and checked: now change the env.
        let mut rng: SeededRng = rand::SeedableRng::from_seed(seed);
        rng.set_stream(stream);
        rng.set_word_pos(word_pos);
        self.rng = rng;
        self.sys = sys;
        self.state = state;
        self.episode_draws = episode_draws;
        self.last_action = last_action;
        self.done = done;
        self.gait_step_start = gait_step_start;
        self.delayed_action = has_delayed.then_some(delayed);
        self.observation = observation;
        self.default_law.set_chosen_level(has_chosen.then_some(chosen));
        self.ss_run = ss_run;
        self.nmpc = None;
        self.nmpc_memo = None;
        if let Some(t) = self.recording.as_mut() {
            t.samples.clear();
            t.events.clear();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::env::{Env, EnvConfig};
    use crate::policies::action::ActionMode;

    /// A restored env continues bit for bit like the original, with noise, delay, pushes and
    /// randomisation on; garbage is refused without a change.
    #[test]
    fn a_restored_env_continues_like_the_original() {
        let config = EnvConfig {
            action_mode: ActionMode::Full,
            observation_noise_scale: 0.01,
            action_delay: 1,
            push_probability: 0.5,
            push_impulse: 0.02,
            randomize_masses: 0.1,
            randomize_friction: 0.1,
            ..EnvConfig::default()
        };
        let mut a = Env::new(config.clone(), 3).unwrap();
        let mut obs = vec![0.0f32; a.spec().obs_dim()];
        a.reset(Some(9), &mut obs).unwrap();
        for k in 0..7 {
            a.step(&[0.1, 0.05 * k as f64, -0.05], &mut obs).unwrap();
        }
        let saved = a.snapshot();
        let mut b = Env::new(config, 99).unwrap();
        b.restore(&saved).unwrap();
        let (mut oa, mut ob) = (vec![0.0f32; obs.len()], vec![0.0f32; obs.len()]);
        a.observe(&mut oa);
        b.observe(&mut ob);
        assert_eq!(oa, ob);
        for k in 0..40 {
            let action = [0.2, -0.1 + 0.01 * k as f64, 0.05];
            let (ia, ib) = (a.step(&action, &mut oa), b.step(&action, &mut ob));
            assert_eq!(ia, ib);
            assert_eq!(oa, ob);
            if ia.is_err() || ia.as_ref().is_ok_and(|i| i.terminated || i.truncated) {
                a.reset(None, &mut oa).unwrap();
                b.reset(None, &mut ob).unwrap();
                assert_eq!(oa, ob, "the generators continue alike");
            }
        }
        assert_eq!(a.snapshot(), b.snapshot());
        let before = b.snapshot();
        for bad in [&saved[..saved.len() - 1], b"not a snapshot at all", &[]] {
            assert!(b.restore(bad).is_err());
        }
        assert_eq!(b.snapshot(), before, "a refused restore changes nothing");
        let mut thrust_only = Env::new(EnvConfig::default(), 0).unwrap();
        assert!(thrust_only.restore(&saved).is_err(), "another action size is refused");
    }
}
