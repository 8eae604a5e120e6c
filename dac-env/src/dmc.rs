//! The DMC environment loop (dm_control's `control.Environment` +
//! `mujoco.Physics`), shared by every task: reset sequence, legacy stepping,
//! warning/divergence checks, the 1000-step limit and observation output.

use dac_core::env::{ActionSpec, Env, EnvError, EnvSnapshot, ObservationSpec, StepOutcome};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::sim::{N_WARNINGS, Sim, SimError};
use crate::state::{ModelEdit, ModelValues, PhysicsState};

/// The random generator every task draws its initial states from.
pub type TaskRng = Xoshiro256PlusPlus;

/// Control steps per episode (every task here: time limit / control timestep).
pub const EPISODE_STEPS: usize = 1000;

/// A benchmark set of the paper that a task belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PaperSet {
    /// Table 2: the ten tasks of the main results (Figure 1a).
    Table2,
    /// Table 3: DreamerV3's proprioceptive DMC tasks (low replay ratio).
    Table3,
    /// The dog tasks of the TD-MPC comparison (Figures 7 and 12).
    Dog,
}

impl PaperSet {
    /// A short label (`"Table 2"`, `"Table 3"`, `"dog"`).
    pub fn label(self) -> &'static str {
        match self {
            PaperSet::Table2 => "Table 2",
            PaperSet::Table3 => "Table 3",
            PaperSet::Dog => "dog",
        }
    }
}

/// One key of a task's observation dict and its length (scalars count 1),
/// as listed in [`TaskInfo::obs_keys`].
pub type ObsKeyLen = (&'static str, usize);

/// The total length of an observation made of `keys` (for `const` task tables).
pub(crate) const fn obs_len(keys: &[ObsKeyLen]) -> usize {
    let mut i = 0;
    let mut n = 0;
    while i < keys.len() {
        n += keys[i].1;
        i += 1;
    }
    n
}

/// One element of the flattened observation: a key of dm_control's
/// observation dict and where its values sit.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ObsKey {
    /// dm_control's key (`"position"`, `"velocity"`, `"to_target"`, ...).
    pub name: &'static str,
    /// The indices of its values in the flat observation.
    pub range: std::ops::Range<usize>,
}

/// Static facts about one task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TaskInfo {
    /// DMC name, `domain-task` (e.g. `"cheetah-run"`).
    pub name: &'static str,
    /// Length of the flattened observation (the sum of `obs_keys`' lengths).
    pub obs_dim: usize,
    /// The observation dict's keys with their lengths, in dm_control's order.
    pub obs_keys: &'static [ObsKeyLen],
    /// The paper's benchmark sets this task is in (empty for none).
    pub sets: &'static [PaperSet],
    /// Number of action dimensions (actuators).
    pub action_dim: usize,
    /// Physics steps per control step.
    pub n_sub_steps: usize,
    /// Expected compiled sizes `(nq, nv, nu, na)`.
    pub sizes: (usize, usize, usize, usize),
}

impl TaskInfo {
    /// The observation's keys with their index ranges, in dm_control's order.
    pub fn observation_keys(&self) -> Vec<ObsKey> {
        let mut start = 0;
        self.obs_keys
            .iter()
            .map(|&(name, len)| {
                let range = start..start + len;
                start += len;
                ObsKey { name, range }
            })
            .collect()
    }

    /// The paper's sets as one label (`"Table 2, Table 3"`, or `"-"`).
    pub fn sets_label(&self) -> String {
        if self.sets.is_empty() {
            return "-".into();
        }
        let labels: Vec<&str> = self.sets.iter().map(|s| s.label()).collect();
        labels.join(", ")
    }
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
    /// The model values this task edits at each reset (part of the physics
    /// state, see [`DmcEnv::physics_state`]).
    fn model_edits(&self) -> &[ModelEdit] {
        &[]
    }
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

    /// Sets the control steps taken in the current episode (restoring a
    /// mid-episode state together with [`Self::set_physics_state`]); must be
    /// below [`EPISODE_STEPS`].
    pub fn set_step_count(&mut self, steps: usize) -> Result<(), EnvError> {
        if steps >= EPISODE_STEPS {
            return Err(EnvError::Other(format!(
                "{}: step count {steps} must be below {EPISODE_STEPS}",
                self.info.name
            )));
        }
        self.step_count = steps;
        Ok(())
    }

    /// The task's observation of the current simulation state, exactly as
    /// computed (f64; [`Env::step`] hands out the same values rounded to f32).
    pub fn observe_f64(&self, out: &mut [f64]) -> Result<(), EnvError> {
        self.check_obs_len(out.len())?;
        self.task.observe(&self.sim, out);
        Ok(())
    }

    /// The observation's elements (dm_control's dict keys) with their index
    /// ranges in the flat observation, in dm_control's order.
    pub fn observation_keys(&self) -> Vec<crate::dmc::ObsKey> {
        self.info.observation_keys()
    }

    /// The model values this task edits at each reset, in the order
    /// [`PhysicsState::model`] lists them.
    pub fn model_edits(&self) -> &[ModelEdit] {
        self.task.model_edits()
    }

    /// The current physics state: time, qpos, qvel, act, ctrl, the solver's
    /// warm start and the per-episode model edits.
    ///
    /// ```
    /// use dac_core::env::Env;
    /// let mut env = dac_env::make_dmc("reacher-hard", 0)?;
    /// let mut obs = vec![0.0f32; env.info().obs_dim];
    /// env.reset(Some(3), &mut obs)?;
    /// let mut state = env.physics_state();
    /// // E.g. a state recorded in dm_control: arm straight, target 0.02 m
    /// // from the finger (model edit 1 is geom_pos[target]).
    /// state.qpos = vec![0.0, 0.0];
    /// state.model[1].values = vec![0.26, 0.0, 0.01];
    /// env.set_physics_state(&state)?;
    /// let mut exact = vec![0.0f64; env.info().obs_dim];
    /// env.observe_f64(&mut exact)?;
    /// let to_target = env.observation_keys()[1].clone();
    /// assert_eq!(to_target.name, "to_target");
    /// assert!((exact[to_target.range][0] - 0.02).abs() < 1e-12);
    /// assert_eq!(env.reward(), 1.0); // within 0.015 + 0.01
    /// # Ok::<(), dac_core::env::EnvError>(())
    /// ```
    pub fn physics_state(&self) -> PhysicsState {
        let s = &self.sim;
        PhysicsState {
            time: s.time(),
            qpos: s.qpos().to_vec(),
            qvel: s.qvel().to_vec(),
            act: s.act().to_vec(),
            ctrl: s.ctrl().to_vec(),
            qacc_warmstart: s.qacc_warmstart().to_vec(),
            model: self
                .task
                .model_edits()
                .iter()
                .map(|&edit| ModelValues {
                    edit,
                    values: edit.field.read(s, edit.id),
                })
                .collect(),
        }
    }

    /// Puts the task into `state`: writes the model edits and the data
    /// fields, runs `mj_forward` (so positions, velocities, sensors, the
    /// observation and the reward are those of the state; its constraint
    /// solve starts from the state's warm start), then writes the warm start
    /// back (the forward pass may replace it), so the next
    /// [`Env::step`] starts from exactly `state`.
    ///
    /// Afterwards an episode is running (the step count is kept; reset first
    /// to start counting from 0). Lengths must match the model (`qpos` nq,
    /// `qvel` and `qacc_warmstart` nv, `act` na, `ctrl` nu) and `model` must
    /// list this task's [`Self::model_edits`] in order; values must be
    /// finite. Errors name the field and leave the state unchanged.
    ///
    /// Acceleration-stage sensors (touch, force, accelerometer) come from
    /// this `mj_forward`, as after dm_control's `set_state` + `forward`;
    /// after a step they hold the values of the last sub-step instead
    /// (docs/references.md, DMC §1).
    pub fn set_physics_state(&mut self, state: &PhysicsState) -> Result<(), EnvError> {
        self.check_state(state)?;
        for m in &state.model {
            m.edit.field.write(&mut self.sim, m.edit.id, &m.values);
        }
        let s = &mut self.sim;
        s.set_time(state.time);
        s.qpos_mut().copy_from_slice(&state.qpos);
        s.qvel_mut().copy_from_slice(&state.qvel);
        s.act_mut().copy_from_slice(&state.act);
        s.ctrl_mut().copy_from_slice(&state.ctrl);
        // The forward pass's constraint solve starts from the warm start too.
        s.qacc_warmstart_mut()
            .copy_from_slice(&state.qacc_warmstart);
        let before = s.warning_counts();
        s.forward().map_err(sim_err)?;
        s.qacc_warmstart_mut()
            .copy_from_slice(&state.qacc_warmstart);
        if let Some(w) = self.sim.new_warning(&before) {
            return Err(self.diverged(format!("in set_physics_state: {w}")));
        }
        self.running = self.step_count < EPISODE_STEPS;
        Ok(())
    }

    fn check_state(&self, state: &PhysicsState) -> Result<(), EnvError> {
        let name = self.info.name;
        let bad = |what: String| EnvError::Other(format!("{name}: set_physics_state: {what}"));
        let s = &self.sim;
        let fields: [(&str, &[f64], usize); 5] = [
            ("qpos", &state.qpos, s.nq()),
            ("qvel", &state.qvel, s.nv()),
            ("act", &state.act, s.na()),
            ("ctrl", &state.ctrl, s.nu()),
            ("qacc_warmstart", &state.qacc_warmstart, s.nv()),
        ];
        for (field, values, len) in fields {
            if values.len() != len {
                return Err(bad(format!(
                    "{field} has length {}, expected {len}",
                    values.len()
                )));
            }
            if let Some(i) = values.iter().position(|x| !x.is_finite()) {
                return Err(bad(format!(
                    "{field}[{i}] is {} (must be finite)",
                    values[i]
                )));
            }
        }
        if !state.time.is_finite() {
            return Err(bad(format!("time is {} (must be finite)", state.time)));
        }
        let edits = self.task.model_edits();
        let describe = |e: &ModelEdit| format!("{}[{}]", e.field.name(), e.name);
        let expected: Vec<String> = edits.iter().map(describe).collect();
        let got: Vec<String> = state.model.iter().map(|m| describe(&m.edit)).collect();
        if state.model.len() != edits.len()
            || state.model.iter().zip(edits).any(|(m, e)| m.edit != *e)
        {
            return Err(bad(format!(
                "model edits are [{}], expected [{}]",
                got.join(", "),
                expected.join(", ")
            )));
        }
        for m in &state.model {
            let w = m.edit.field.width();
            if m.values.len() != w {
                return Err(bad(format!(
                    "model {} has {} values, expected {w}",
                    describe(&m.edit),
                    m.values.len()
                )));
            }
            if m.values.iter().any(|x| !x.is_finite()) {
                return Err(bad(format!("model {} is not finite", describe(&m.edit))));
            }
        }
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

/// Name of a model edit's entry in an [`EnvSnapshot`].
fn edit_key(edit: &ModelEdit) -> String {
    format!("model.{}.{}", edit.field.name(), edit.name)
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

    /// The [`Self::physics_state`], the step count, whether an episode is
    /// running and the task's generator.
    fn snapshot(&self) -> Option<EnvSnapshot> {
        let p = self.physics_state();
        let mut s = EnvSnapshot::default();
        for (k, v) in [
            ("time", vec![p.time]),
            ("qpos", p.qpos),
            ("qvel", p.qvel),
            ("act", p.act),
            ("ctrl", p.ctrl),
            ("qacc_warmstart", p.qacc_warmstart),
        ] {
            s.f64s.insert(k.into(), v);
        }
        for m in p.model {
            s.f64s.insert(edit_key(&m.edit), m.values);
        }
        s.u64s
            .insert("step_count".into(), vec![self.step_count as u64]);
        s.u64s
            .insert("running".into(), vec![u64::from(self.running)]);
        s.rngs.insert("task".into(), self.rng.clone());
        Some(s)
    }

    /// Through [`Self::set_physics_state`], so lengths and values are
    /// checked and a bad snapshot leaves the state unchanged.
    fn restore(&mut self, s: &EnvSnapshot) -> Result<(), EnvError> {
        let name = self.info.name;
        let model = self
            .task
            .model_edits()
            .iter()
            .map(|&edit| {
                Ok(ModelValues {
                    edit,
                    values: s.f64s(&edit_key(&edit))?.to_vec(),
                })
            })
            .collect::<Result<Vec<_>, EnvError>>()?;
        let state = PhysicsState {
            time: s.f64("time")?,
            qpos: s.f64s("qpos")?.to_vec(),
            qvel: s.f64s("qvel")?.to_vec(),
            act: s.f64s("act")?.to_vec(),
            ctrl: s.f64s("ctrl")?.to_vec(),
            qacc_warmstart: s.f64s("qacc_warmstart")?.to_vec(),
            model,
        };
        let steps = s.u64("step_count")?;
        if steps > EPISODE_STEPS as u64 {
            return Err(EnvError::Other(format!(
                "{name}: snapshot step_count {steps} is past the {EPISODE_STEPS}-step limit"
            )));
        }
        let running = s.u64("running")? != 0;
        let rng = s.rng("task")?.clone();
        let kept = self.step_count;
        self.step_count = steps as usize;
        if let Err(e) = self.set_physics_state(&state) {
            self.step_count = kept;
            return Err(e);
        }
        self.running = running && self.step_count < EPISODE_STEPS;
        self.rng = rng;
        Ok(())
    }
}
