//! Where a full-parameter reset falls inside an agent step, and what a run
//! with a reset learns that one without it does not.
//!
//! The DAC authors' `train_parallel.py` runs a step's `agent.update`, then
//! `evaluate_if_time_to`, then `if i in reset_list_: agent.reset()`
//! ([`ResetTiming::AfterEvaluation`], the default); BRO's released code
//! re-initialises inside `update(batches, i)`, before that step's gradient
//! steps ([`ResetTiming::BeforeUpdates`]).

use dac_core::config::{CommonConfig, ResetInit, ResetTiming, TrainerConfig};
use dac_core::envs::Pendulum;
use dac_core::replay::Batch;
use dac_core::{
    Agent, AgentState, Dac, EvalRecord, Observer, Sac, StateError, Trainer, UpdateMetrics,
};
use dac_core::{CopySchedule, DacConfig, SacConfig};
use dac_nn::Faer;

const RESET_AT: u64 = 300;

fn small() -> CommonConfig {
    CommonConfig {
        actor_hidden: vec![16, 16],
        critic_hidden: vec![16, 16],
        batch_size: 32,
        ..CommonConfig::default()
    }
}

fn sac() -> Box<dyn Agent> {
    let c = SacConfig { common: small() }.check().unwrap();
    Box::new(Sac::new(Faer::<f64>::new(1), c, 3, 1, 6))
}

fn dac() -> Box<dyn Agent> {
    let c = DacConfig {
        common: small(),
        copy_schedule: CopySchedule::Never,
        ..DacConfig::default()
    }
    .check()
    .unwrap();
    Box::new(Dac::new(Faer::<f64>::new(1), c, 3, 1, 6))
}

/// What the trainer asked of the agent, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Event {
    Update,
    Act,
    Reset,
    Schedule,
}

/// Delegates to an agent and records the trainer's calls with the agent
/// step counter at which they came.
struct Probe {
    inner: Box<dyn Agent>,
    step: u64,
    events: Vec<(u64, Event)>,
    /// The snapshot taken right after each reset.
    after_reset: Vec<AgentState>,
}

impl Probe {
    fn new(inner: Box<dyn Agent>) -> Self {
        Self {
            inner,
            step: 0,
            events: Vec::new(),
            after_reset: Vec::new(),
        }
    }

    /// The distinct kinds of call at `step`, in the order they first came.
    fn order_at(&self, step: u64) -> Vec<Event> {
        let mut out: Vec<Event> = Vec::new();
        for &(s, e) in &self.events {
            if s == step && out.last() != Some(&e) {
                out.push(e);
            }
        }
        out
    }
}

impl Agent for Probe {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }
    fn batch_size(&self) -> usize {
        self.inner.batch_size()
    }
    fn explore(&mut self, obs: &[f32], action: &mut [f32]) {
        self.inner.explore(obs, action)
    }
    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        self.events.push((self.step, Event::Act));
        self.inner.act(obs, action)
    }
    fn update(&mut self, batch: &Batch) -> &UpdateMetrics {
        self.events.push((self.step, Event::Update));
        self.inner.update(batch)
    }
    fn on_agent_step(&mut self, step: u64) {
        self.step = step;
        self.events.push((step, Event::Schedule));
        self.inner.on_agent_step(step)
    }
    fn reset(&mut self, init: ResetInit, step: u64) {
        // Under BeforeUpdates the reset precedes on_agent_step.
        self.step = step;
        self.events.push((step, Event::Reset));
        self.inner.reset(init, step);
        self.after_reset.push(self.inner.export_state());
    }
    fn export_state(&self) -> AgentState {
        self.inner.export_state()
    }
    fn import_state(&mut self, state: &AgentState) -> Result<(), StateError> {
        self.inner.import_state(state)
    }
}

/// Every gradient step's metrics, by agent step.
#[derive(Default)]
struct Log {
    updates: Vec<(u64, UpdateMetrics)>,
    evals: Vec<EvalRecord>,
}

impl Observer for Log {
    fn on_update(&mut self, step: u64, m: &UpdateMetrics) {
        self.updates.push((step, m.clone()));
    }
    fn on_eval(&mut self, r: &EvalRecord) {
        self.evals.push(r.clone());
    }
}

impl Log {
    fn at(&self, step: u64) -> Vec<&UpdateMetrics> {
        self.updates
            .iter()
            .filter(|(s, _)| *s == step)
            .map(|(_, m)| m)
            .collect()
    }
}

fn schedule(reset_steps: Vec<u64>, timing: ResetTiming) -> dac_core::Checked<TrainerConfig> {
    TrainerConfig {
        total_steps: 500,
        initial_steps: 100,
        replay_ratio: 2,
        eval_every: 100,
        eval_episodes: 1,
        seed: 3,
        reset_steps,
        reset_init: ResetInit::Initial,
        reset_timing: timing,
        ..TrainerConfig::default()
    }
    .check()
    .unwrap()
}

fn run(
    make: fn() -> Box<dyn Agent>,
    resets: Vec<u64>,
    timing: ResetTiming,
) -> (Trainer<Probe, Pendulum>, Log) {
    let mut t = Trainer::new(
        schedule(resets, timing),
        Probe::new(make()),
        Pendulum::new(),
        Pendulum::new(),
    )
    .unwrap();
    let mut log = Log::default();
    t.run(&mut log).unwrap();
    (t, log)
}

/// The default order: the reset step's updates and evaluation belong to
/// the agent that trained up to it (equal to the run without a reset), the
/// reset follows them (the agent leaves the step as a freshly built one),
/// and the next evaluation and the final parameters differ.
#[test]
fn reset_after_the_steps_updates_and_evaluation() {
    for (name, make) in [("sac", sac as fn() -> Box<dyn Agent>), ("dac", dac)] {
        let (with, log) = run(make, vec![RESET_AT], ResetTiming::AfterEvaluation);
        let (without, plain) = run(make, vec![], ResetTiming::AfterEvaluation);
        assert_eq!(
            with.agent.order_at(RESET_AT),
            vec![Event::Schedule, Event::Update, Event::Act, Event::Reset],
            "{name}: the reset step's calls"
        );
        // Updates of steps 101..=300, two each, came before the reset.
        let before = with
            .agent
            .events
            .iter()
            .take_while(|e| e.1 != Event::Reset)
            .filter(|e| e.1 == Event::Update)
            .count();
        assert_eq!(before, 2 * (RESET_AT - 100) as usize, "{name}");
        // What the reset step logs: the pre-reset agent's updates and
        // evaluation, the same as without the reset.
        assert_eq!(
            log.at(RESET_AT),
            plain.at(RESET_AT),
            "{name}: update metrics"
        );
        let eval = |l: &Log, s: u64| l.evals.iter().find(|r| r.step == s).unwrap().clone();
        assert_eq!(eval(&log, RESET_AT), eval(&plain, RESET_AT), "{name}");
        // Right after the reset the agent is the step-0 one.
        let fresh = make().export_state();
        assert!(
            with.agent.after_reset[0].tensors == fresh.tensors,
            "{name}: not re-initialised"
        );
        // The reset changes what the run learns: the next update, the next
        // evaluation and the final parameters differ.
        assert_ne!(log.at(RESET_AT + 1), plain.at(RESET_AT + 1), "{name}");
        assert_ne!(
            eval(&log, RESET_AT + 100).returns,
            eval(&plain, RESET_AT + 100).returns,
            "{name}: the next evaluation ignores the reset"
        );
        assert!(
            with.agent.export_state().tensors != without.agent.export_state().tensors,
            "{name}: the reset left the parameters as without it"
        );
    }
}

/// BRO's order: the reset comes after the step's transition is stored and
/// before its schedule and updates, so the step's updates and evaluation
/// are the re-initialised agent's.
#[test]
fn bro_timing_resets_before_the_steps_updates() {
    let (with, log) = run(sac, vec![RESET_AT], ResetTiming::BeforeUpdates);
    let (_, plain) = run(sac, vec![], ResetTiming::BeforeUpdates);
    assert_eq!(
        with.agent.order_at(RESET_AT),
        vec![Event::Reset, Event::Schedule, Event::Update, Event::Act]
    );
    let before = with
        .agent
        .events
        .iter()
        .take_while(|e| e.1 != Event::Reset)
        .filter(|e| e.1 == Event::Update)
        .count();
    assert_eq!(before, 2 * (RESET_AT - 101) as usize);
    assert_eq!(log.at(RESET_AT - 1), plain.at(RESET_AT - 1));
    assert_ne!(log.at(RESET_AT), plain.at(RESET_AT));
    let eval = |l: &Log| l.evals.iter().find(|r| r.step == RESET_AT).unwrap().clone();
    assert_ne!(eval(&log).returns, eval(&plain).returns);
}
