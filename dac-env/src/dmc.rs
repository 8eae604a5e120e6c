//! The DMC environment loop (dm_control's `control.Environment` +
//! `mujoco.Physics`), shared by every task: reset sequence, legacy stepping,
//! warning/divergence checks, the 1000-step limit and observation output.

use dac_core::env::{ActionSpec, Env, EnvError, ObservationSpec, StepOutcome};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::sim::{N_WARNINGS, Sim, SimError};

/// The random generator every task draws its initial states from.
pub type TaskRng = Xoshiro256PlusPlus;

/// Control steps per episode (every task here: time limit / control timestep).
pub const EPISODE_STEPS: usize = 1000;

/// Static facts about one task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TaskInfo {
    /// DMC name, `domain-task` (e.g. `"cheetah-run"`).
    pub name: &'static str,
    /// Length of the flattened observation.
    pub obs_dim: usize,
    /// Number of action dimensions (actuators).
    pub action_dim: usize,
    /// Physics steps per control step.
    pub n_sub_steps: usize,
    /// Expected compiled sizes `(nq, nv, nu, na)`.
    pub sizes: (usize, usize, usize, usize),
}

/// What a task adds to the shared loop: its initial state, observation and reward.
pub(crate) trait Task: Send {
    /// `task.initialize_episode(physics)`: runs after `mj_resetData` + forward
    /// (actuation disabled); a final forward follows it.
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError>;
    /// Writes the flattened observation (`obs_dim` values) into `out`.
    fn observe(&self, sim: &Sim, out: &mut [f64]);
    /// The reward of the current state.
    fn reward(&self, sim: &Sim) -> f64;
}

pub(crate) fn sim_err(e: SimError) -> EnvError {
    EnvError::Other(e.to_string())
}

/// One DMC task on its own MuJoCo model, implementing [`Env`].
pub struct DmcEnv {
    info: TaskInfo,
    sim: Sim,
    task: Box<dyn Task>,
    rng: TaskRng,
    scratch: Vec<f64>,
    action_spec: ActionSpec,
    step_count: usize,
    running: bool,
}

impl std::fmt::Debug for DmcEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DmcEnv")
            .field("task", &self.info.name)
            .field("step_count", &self.step_count)
            .field("running", &self.running)
            .finish()
    }
}

impl DmcEnv {
    pub(crate) fn new(
        info: TaskInfo,
        sim: Sim,
        task: Box<dyn Task>,
        seed: u64,
    ) -> Result<Self, EnvError> {
        let (nq, nv, nu, na) = info.sizes;
        let got = (sim.nq(), sim.nv(), sim.nu(), sim.na());
        if got != (nq, nv, nu, na) {
            return Err(EnvError::Other(format!(
                "{}: compiled sizes (nq, nv, nu, na) = {got:?}, expected {:?}",
                info.name, info.sizes
            )));
        }
        let range = sim.actuator_ctrlrange();
        let action_spec = ActionSpec {
            low: (0..nu).map(|i| range[2 * i] as f32).collect(),
            high: (0..nu).map(|i| range[2 * i + 1] as f32).collect(),
        };
        Ok(DmcEnv {
            info,
            sim,
            task,
            rng: TaskRng::seed_from_u64(seed),
            scratch: vec![0.0; info.obs_dim],
            action_spec,
            step_count: 0,
            running: false,
        })
    }

    /// Static facts about this task.
    pub fn info(&self) -> &TaskInfo {
        &self.info
    }

    /// The simulation (model and data), e.g. to inspect the state.
    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    /// The simulation, mutably (to construct a state by hand; call
    /// [`Sim::forward`] afterwards so derived quantities are up to date).
    pub fn sim_mut(&mut self) -> &mut Sim {
        &mut self.sim
    }

    /// The initial-state generator (serialisable, for checkpoints).
    pub fn rng(&self) -> &TaskRng {
        &self.rng
    }

    /// Replaces the initial-state generator (restoring a checkpoint).
    pub fn set_rng(&mut self, rng: TaskRng) {
        self.rng = rng;
    }

    /// Control steps taken in the current episode.
    pub fn step_count(&self) -> usize {
        self.step_count
    }

    /// The task's observation of the current simulation state, in f64.
    pub fn observe(&self, out: &mut [f64]) -> Result<(), EnvError> {
        self.check_obs_len(out.len())?;
        self.task.observe(&self.sim, out);
        Ok(())
    }

    /// The task's reward for the current simulation state.
    pub fn reward(&self) -> f64 {
        self.task.reward(&self.sim)
    }

    fn check_obs_len(&self, len: usize) -> Result<(), EnvError> {
        if len != self.info.obs_dim {
            return Err(EnvError::Other(format!(
                "{}: observation buffer has length {len}, expected {}",
                self.info.name, self.info.obs_dim
            )));
        }
        Ok(())
    }

    fn diverged(&mut self, reason: String) -> EnvError {
        self.running = false;
        EnvError::Diverged {
            reason: format!("{}: {reason}", self.info.name),
        }
    }

    /// Computes the observation into the scratch buffer, checks it is finite
    /// and copies it out as f32.
    fn emit_observation(&mut self, obs: &mut [f32]) -> Result<(), EnvError> {
        self.task.observe(&self.sim, &mut self.scratch);
        if let Some(i) = self.scratch.iter().position(|x| !x.is_finite()) {
            return Err(self.diverged(format!("non-finite observation entry {i}")));
        }
        for (o, &s) in obs.iter_mut().zip(&self.scratch) {
            *o = s as f32;
        }
        Ok(())
    }

    fn reset_inner(&mut self, obs: &mut [f32]) -> Result<(), EnvError> {
        self.running = false;
        self.step_count = 0;
        self.sim.reset_data().map_err(sim_err)?;
        self.sim.forward_without_actuation().map_err(sim_err)?;
        let clean = [0; N_WARNINGS];
        self.task.initialize_episode(&mut self.sim, &mut self.rng)?;
        self.sim.forward_without_actuation().map_err(sim_err)?;
        if let Some(w) = self.sim.new_warning(&clean) {
            return Err(self.diverged(format!("at reset: {w}")));
        }
        if let Some(what) = self.sim.state_is_finite() {
            return Err(self.diverged(format!("at reset: {what}")));
        }
        self.emit_observation(obs)?;
        self.running = true;
        Ok(())
    }
}

impl Env for DmcEnv {
    fn observation_spec(&self) -> ObservationSpec {
        ObservationSpec {
            dim: self.info.obs_dim,
        }
    }

    fn action_spec(&self) -> ActionSpec {
        self.action_spec.clone()
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.check_obs_len(obs.len())?;
        if let Some(seed) = seed {
            self.rng = TaskRng::seed_from_u64(seed);
        }
        self.reset_inner(obs)
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        if !self.running {
            return Err(EnvError::NeedsReset);
        }
        self.check_obs_len(obs.len())?;
        let nu = self.info.action_dim;
        if action.len() != nu {
            return Err(EnvError::InvalidAction(format!(
                "{}: action has length {}, expected {nu}",
                self.info.name,
                action.len()
            )));
        }
        if let Some(i) = action.iter().position(|a| !a.is_finite()) {
            return Err(EnvError::InvalidAction(format!(
                "{}: action entry {i} is {} (must be finite)",
                self.info.name, action[i]
            )));
        }
        // dm_control copies the action into ctrl unclipped; MuJoCo clamps
        // internally (every actuator here is ctrllimited).
        for (c, &a) in self.sim.ctrl_mut().iter_mut().zip(action) {
            *c = f64::from(a);
        }
        let before = self.sim.warning_counts();
        if let Err(e) = self.sim.legacy_step(self.info.n_sub_steps) {
            self.running = false;
            return Err(sim_err(e));
        }
        if let Some(w) = self.sim.new_warning(&before) {
            return Err(self.diverged(w));
        }
        if let Some(what) = self.sim.state_is_finite() {
            return Err(self.diverged(what.to_string()));
        }
        let reward = self.task.reward(&self.sim);
        if !reward.is_finite() {
            return Err(self.diverged(format!("non-finite reward {reward}")));
        }
        self.emit_observation(obs)?;
        self.step_count += 1;
        let truncated = self.step_count >= EPISODE_STEPS;
        if truncated {
            self.running = false;
        }
        Ok(StepOutcome {
            reward,
            terminated: false,
            truncated,
        })
    }
}
