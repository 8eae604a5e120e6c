//! The streamed checkpoint of a live trainer (replay buffer written from
//! where it lies) is the same file as the snapshot path's, and reads back
//! to the trainer's exact state.

use dac_run::build::make_trainer;
use dac_run::config::{RunConfig, parse_override};
use dac_run::run::checkpoint::{self, RunInfo};

#[test]
fn streamed_checkpoint_equals_the_snapshot_and_reads_back() {
    let o: Vec<_> = [
        "task=pendulum",
        "trainer.total_steps=1000",
        "trainer.initial_steps=100",
        "trainer.replay_capacity=350",
        "agent.common.actor_hidden=[8]",
        "agent.common.critic_hidden=[8]",
        "agent.common.batch_size=8",
    ]
    .iter()
    .map(|s| parse_override(s).unwrap())
    .collect();
    let config = RunConfig::resolve(None, &o).unwrap();
    let mut t = make_trainer(&config).unwrap();
    // Two episodes and a half: the 350-row ring has wrapped (next != len).
    for _ in 0..450 {
        t.advance(&mut ()).unwrap();
    }
    while !t.at_episode_boundary() {
        t.advance(&mut ()).unwrap();
    }
    assert!(t.buffer().len() == 350 && t.buffer().next_row() != 0);
    let info = RunInfo {
        task: "pendulum".into(),
        algo: "dac".into(),
        backend: "faer".into(),
        obs_dim: 3,
        action_dim: 1,
        metrics_bytes: 0,
        eval_bytes: 0,
        episodes_bytes: 0,
        updates: 0,
        train_seconds: 0.0,
        config: Some(config.to_toml()),
    };
    let dir = std::env::temp_dir().join(format!("dac-stream-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b) = (dir.join("a.safetensors"), dir.join("b.safetensors"));
    let state = t.state().unwrap();
    checkpoint::save_trainer(&a, &state, &info).unwrap();
    let agent = t.agent.export_state();
    checkpoint::save_checkpoint(&b, &t.meta().unwrap(), &agent, t.buffer(), &info).unwrap();
    assert!(std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap());
    let (back, info2) = checkpoint::load_trainer(&b).unwrap();
    assert_eq!(back, state);
    assert_eq!(info2, info);
    std::fs::remove_dir_all(&dir).unwrap();
}
