//! SimbaV2's update against the authors' code: fixtures recorded by
//! `scripts/official/simbav2/record_fixture.py` from github.com/dojeon-ai/SimbaV2
//! (`scale_rl/agents/simbaV2`), in float64. The official initial parameters
//! are loaded into the agent, the recorded batches and normal draws fed to
//! it, and after each of four updates the actor's and critic's losses, every
//! gradient, every parameter of the actor, the critic and its target (all on
//! their spheres after the projection) and the temperature are compared
//! with the official values, on the learning-rate schedule's decay. One
//! fixture is DMC's single critic, the other clipped double Q.

use dac_core::nets::HyperNet;
use dac_core::replay::Batch;
use dac_core::state::TensorData;
use dac_core::{Agent, AgentState, SimbaV2, SimbaV2Config};
use dac_nn::Faer;
use serde_json::Value;

mod common;
use common::fixture::{self, close_with as close, floats, load, tensor};

type F = Faer<f64>;

fn usize_of(v: &Value) -> usize {
    v.as_u64().unwrap() as usize
}

fn config(fx: &Value) -> SimbaV2Config {
    let (s, h) = (&fx["sizes"], &fx["hyper"]);
    let mut c = SimbaV2Config::default();
    c.actor.hidden = usize_of(&s["actor_hidden"]);
    c.actor.blocks = usize_of(&s["actor_blocks"]);
    c.critic.hidden = usize_of(&s["critic_hidden"]);
    c.critic.blocks = usize_of(&s["critic_blocks"]);
    c.bins = usize_of(&s["bins"]);
    c.clipped_double_q = s["cdq"].as_bool().unwrap();
    c.common.batch_size = usize_of(&s["batch"]);
    c.g_max = h["g_max"].as_f64().unwrap();
    c.common.discount = h["gamma"].as_f64().unwrap();
    c.common.polyak = h["tau"].as_f64().unwrap();
    c.common.init_temperature = h["temp_init"].as_f64().unwrap();
    c.learning_rate_init = h["lr_init"].as_f64().unwrap();
    c.learning_rate_end = h["lr_end"].as_f64().unwrap();
    c.learning_rate_decay_steps = h["lr_steps"].as_u64().unwrap();
    c
}

/// Where our net's pieces live in an official tree: per dense layer the
/// kernel's path and, for a head's last layer, the bias's; per scaler its
/// path. `heads`: the official predictor's branch prefixes (`""` for the
/// critic's value head, `"mean_"`, `"std_"` for the actor).
struct Paths {
    dense: Vec<(String, Option<String>)>,
    scalers: Vec<String>,
}

fn paths(blocks: usize, heads: &[&str], value_bias: &str) -> Paths {
    let mut dense = vec![("embedder/w/hyper_dense/kernel".to_string(), None)];
    let mut scalers = vec!["embedder/scaler/scaler".to_string()];
    for b in 0..blocks {
        for w in ["w1", "w2"] {
            dense.push((
                format!("encoder/layers_{b}/mlp/{w}/hyper_dense/kernel"),
                None,
            ));
        }
        scalers.push(format!("encoder/layers_{b}/mlp/scaler/scaler"));
        scalers.push(format!("encoder/layers_{b}/alpha_scaler/scaler"));
    }
    for h in heads {
        dense.push((format!("predictor/{h}w1/hyper_dense/kernel"), None));
        let bias = if h.is_empty() {
            value_bias.to_string()
        } else {
            format!("predictor/{h}bias")
        };
        dense.push((format!("predictor/{h}w2/hyper_dense/kernel"), Some(bias)));
        scalers.push(format!("predictor/{h}scaler/scaler"));
    }
    Paths { dense, scalers }
}

/// The official array at `path`, member `i` of a vmapped critic.
fn at(tree: &Value, path: &str, member: Option<usize>) -> Vec<f64> {
    let mut v = tree;
    if member.is_some() {
        v = &v["VmapSimbaV2Critic_0"];
    }
    for k in path.split('/') {
        v = &v[k];
    }
    match member {
        Some(i) => floats(&v[i]),
        None => floats(v),
    }
}

/// The snapshot entries of our net `name` from an official tree.
fn write_net(state: &mut AgentState, name: &str, tree: &Value, p: &Paths, member: Option<usize>) {
    for (l, (kernel, bias)) in p.dense.iter().enumerate() {
        let w = format!("{name}.dense{l}.layer0.weight");
        let shape = state.tensors[&w].shape.clone();
        state
            .tensors
            .insert(w, tensor(at(tree, kernel, member), shape));
        if let Some(bias) = bias {
            let b = format!("{name}.dense{l}.layer0.bias");
            let shape = state.tensors[&b].shape.clone();
            state
                .tensors
                .insert(b, tensor(at(tree, bias, member), shape));
        }
    }
    for (l, path) in p.scalers.iter().enumerate() {
        let v = at(tree, path, member);
        state.tensors.insert(
            format!("{name}.scaler{l}"),
            tensor(v.clone(), vec![v.len()]),
        );
    }
}

/// The parameters' absolute floor, for Adam's division of round-off
/// gradients by `|g| + eps`: `lr * delta_g / eps` for a gradient whose
/// round-off `delta_g` reaches 1e-14 (`1e-4 * 1e-14 / 1e-8`).
const PARAMETER_FLOOR: f64 = 1e-10;

fn compare_net(
    state: &AgentState,
    name: &str,
    tree: &Value,
    p: &Paths,
    member: Option<usize>,
    what: &str,
) {
    let mut expect = state.clone();
    write_net(&mut expect, name, tree, p, member);
    for (key, t) in &expect.tensors {
        if key.starts_with(&format!("{name}.")) && !key.contains("adam_") {
            let (TensorData::F64(want), TensorData::F64(got)) = (&t.data, &state.tensors[key].data)
            else {
                unreachable!()
            };
            close(&format!("{what} {key}"), got, want, 1e-9, PARAMETER_FLOOR);
        }
    }
}

fn compare_grads(
    net: &HyperNet<F>,
    b: &F,
    grads: &Value,
    p: &Paths,
    member: Option<usize>,
    what: &str,
) {
    for (l, (kernel, bias)) in p.dense.iter().enumerate() {
        let ours = net.dense[l].grads_to_host(b);
        let k = at(grads, kernel, member);
        close(
            &format!("{what} dense{l} kernel grad"),
            &ours[..k.len()],
            &k,
            1e-9,
            0.0,
        );
        if let Some(bias) = bias {
            close(
                &format!("{what} dense{l} bias grad"),
                &ours[k.len()..],
                &at(grads, bias, member),
                1e-9,
                0.0,
            );
        }
    }
    for (l, path) in p.scalers.iter().enumerate() {
        close(
            &format!("{what} scaler{l} grad"),
            &net.scalers[l].grad,
            &at(grads, path, member),
            1e-9,
            0.0,
        );
    }
}

fn batch_of(v: &Value, obs: usize, act: usize) -> Batch {
    let keys = [
        "observation",
        "action",
        "reward",
        "terminated",
        "next_observation",
    ];
    fixture::batch_of(v, obs, act, keys)
}

fn run(name: &str) {
    let fx = load(name);
    let s = &fx["sizes"];
    let (obs, act) = (usize_of(&s["obs"]), usize_of(&s["action"]));
    let cdq = s["cdq"].as_bool().unwrap();
    let members: Vec<Option<usize>> = if cdq {
        vec![Some(0), Some(1)]
    } else {
        vec![None]
    };
    let b = F::new(1);
    let mut agent = SimbaV2::new(F::new(1), config(&fx).check().unwrap(), obs, act, 0);
    let actor_paths = paths(usize_of(&s["actor_blocks"]), &["mean_", "std_"], "");
    let critic_paths = paths(usize_of(&s["critic_blocks"]), &[""], "predictor/value_bias");
    let init = &fx["initial"];
    let mut state = agent.export_state();
    write_net(&mut state, "actor", &init["actor"], &actor_paths, None);
    for (i, &m) in members.iter().enumerate() {
        write_net(
            &mut state,
            &format!("critic{i}"),
            &init["critic"],
            &critic_paths,
            m,
        );
        write_net(
            &mut state,
            &format!("critic{i}_target"),
            &init["target"],
            &critic_paths,
            m,
        );
    }
    let mut log_alpha = state.meta.scalars["log_alpha"];
    log_alpha.value = floats(&init["temperature"]["log_temp"])[0];
    state.meta.scalars.insert("log_alpha".into(), log_alpha);
    agent.import_state(&state).unwrap();
    for (n, u) in fx["updates"].as_array().unwrap().iter().enumerate() {
        let batch = batch_of(&u["batch"], obs, act);
        let m = agent
            .update_with_noise(
                &batch,
                &floats(&u["actor_noise"]),
                &floats(&u["critic_noise"]),
            )
            .clone();
        let what = format!("{name} update {}", n + 1);
        let scalar = |k: &str| u[k].as_f64().unwrap();
        close(
            &format!("{what} actor loss"),
            &[m.actor_loss],
            &[scalar("actor_loss")],
            1e-10,
            0.0,
        );
        close(
            &format!("{what} critic loss"),
            &[m.critic_loss],
            &[scalar("critic_loss")],
            1e-10,
            0.0,
        );
        compare_grads(
            &agent.actor,
            &b,
            &u["actor_grads"],
            &actor_paths,
            None,
            &format!("{what} actor"),
        );
        for (i, &mem) in members.iter().enumerate() {
            let (net, _) = agent.critic(i);
            compare_grads(
                net,
                &b,
                &u["critic_grads"],
                &critic_paths,
                mem,
                &format!("{what} critic{i}"),
            );
        }
        let state = agent.export_state();
        compare_net(&state, "actor", &u["actor"], &actor_paths, None, &what);
        for (i, &mem) in members.iter().enumerate() {
            compare_net(
                &state,
                &format!("critic{i}"),
                &u["critic"],
                &critic_paths,
                mem,
                &what,
            );
            compare_net(
                &state,
                &format!("critic{i}_target"),
                &u["target"],
                &critic_paths,
                mem,
                &what,
            );
        }
        let log_temp = floats(&u["temperature"]["log_temp"])[0];
        close(
            &format!("{what} log alpha"),
            &[agent.log_alpha.value],
            &[log_temp],
            1e-10,
            0.0,
        );
    }
}

#[test]
fn update_matches_the_official_code_with_one_critic() {
    run("simbav2_dmc.json");
}

#[test]
fn update_matches_the_official_code_with_clipped_double_q() {
    run("simbav2_cdq.json");
}

/// A snapshot taken mid-training (the schedule's count, the targets and the
/// scalers' Adam states included) loaded into an agent of another seed
/// continues bit for bit.
#[test]
fn a_snapshot_restores_the_agent_exactly() {
    let fx = load("simbav2_cdq.json");
    let make = |seed| SimbaV2::new(F::new(1), config(&fx).check().unwrap(), 4, 2, seed);
    let batches: Vec<Batch> = fx["updates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|u| batch_of(&u["batch"], 4, 2))
        .collect();
    let mut a = make(1);
    for b in &batches[..2] {
        a.update(b);
    }
    let mut b = make(2);
    b.import_state(&a.export_state()).unwrap();
    for batch in &batches[2..] {
        let (x, y) = (a.update(batch).clone(), b.update(batch).clone());
        assert_eq!(x.critic_loss.to_bits(), y.critic_loss.to_bits());
    }
    assert_eq!(a.export_state().tensors, b.export_state().tensors);
    let (mut x, mut y) = ([0.0f32; 2], [0.0f32; 2]);
    a.explore(&[0.1, 0.2, 0.3, 0.4], &mut x);
    b.explore(&[0.1, 0.2, 0.3, 0.4], &mut y);
    assert_eq!(x, y);
}

/// `dac-simbav2`: SimbaV2 with DAC's optimistic actor, on two critics.
fn dac_agent(seed: u64, f_sigma: f64, kl_weight: f64, target_kl: f64) -> SimbaV2<F> {
    let fx = load("simbav2_cdq.json");
    let mut c = config(&fx);
    c.optimism = Some(dac_core::OptimismConfig {
        std_multiplier: f_sigma,
        init_kl_weight: kl_weight,
        kl_weight_cap: kl_weight.max(20.0),
        target_kl,
        ..Default::default()
    });
    SimbaV2::new(F::new(1), c.check().unwrap(), 4, 2, seed)
}

fn cdq_batches() -> Vec<Batch> {
    let fx = load("simbav2_cdq.json");
    let mut v: Vec<Batch> = Vec::new();
    for _ in 0..4 {
        for u in fx["updates"].as_array().unwrap() {
            v.push(batch_of(&u["batch"], 4, 2));
        }
    }
    v
}

/// Exploration samples pi_o: after pi_o has moved away from pi_c, a plain
/// SimbaV2 agent given pi_o's parameters as its actor, and the same noise
/// stream, explores to the same action (at f_sigma = 1, its own
/// temperature), and not to pi_c's.
#[test]
fn dac_simbav2_explores_with_the_optimistic_actor() {
    let mut a = dac_agent(3, 1.0, 1.0, 0.5);
    for b in &cdq_batches()[..6] {
        a.update(b);
    }
    let s = a.export_state();
    let mut plain_config = config(&load("simbav2_cdq.json"));
    plain_config.clipped_double_q = true;
    let mut plain = SimbaV2::new(F::new(1), plain_config.check().unwrap(), 4, 2, 3);
    let mut p = plain.export_state();
    p.meta.rngs = s.meta.rngs.clone();
    for (k, t) in &s.tensors {
        if let Some(rest) = k.strip_prefix("optimistic.") {
            p.tensors.insert(format!("actor.{rest}"), t.clone());
        }
    }
    let mut c = p.clone();
    for (k, t) in &s.tensors {
        if k.starts_with("actor.") {
            c.tensors.insert(k.clone(), t.clone());
        }
    }
    plain.import_state(&p).unwrap();
    let obs = [0.3f32, -0.2, 0.8, 0.1];
    let (mut x, mut y) = ([0.0f32; 2], [0.0f32; 2]);
    a.explore(&obs, &mut x);
    plain.explore(&obs, &mut y);
    assert_eq!(x, y);
    plain.import_state(&c).unwrap();
    plain.explore(&obs, &mut y);
    assert_ne!(x, y, "pi_o never moved from pi_c");
}

/// Eqs. 9-10's signs: with the KL below its target beta_ub rises and tau
/// falls after the first update; with a target below it, the reverse.
#[test]
fn dac_simbav2_adjusters_follow_the_kl_against_its_target() {
    let batches = cdq_batches();
    for (target, rises) in [(1e3, true), (1e-9, false)] {
        let mut a = dac_agent(5, 1.25, 1.0, target);
        let m = a.update(&batches[0]).clone();
        let dac_core::AlgoMetrics::Dac(d) = &m.own else {
            panic!("{:?}", m.own)
        };
        let step = d.optimistic.as_ref().unwrap();
        assert!(step.kl > 0.0);
        assert_eq!(
            d.beta_ub > 0.0,
            rises,
            "beta_ub {} at target {target}",
            d.beta_ub
        );
        assert_eq!(step.tau < 1.0, rises, "tau {} at target {target}", step.tau);
    }
}

/// The KL penalty anchors pi_o to pi_c: a heavy weight keeps the measured
/// KL below a negligible one's over the same updates.
#[test]
fn dac_simbav2_kl_penalty_pulls_pi_o_towards_pi_c() {
    let batches = cdq_batches();
    let kl_after = |weight: f64| {
        let mut a = dac_agent(6, 1.25, weight, 0.5);
        let mut kl = 0.0;
        for b in &batches {
            if let dac_core::AlgoMetrics::Dac(d) = &a.update(b).own {
                kl = d.optimistic.as_ref().unwrap().kl;
            }
        }
        kl
    };
    let (heavy, light) = (kl_after(1e3), kl_after(1e-6));
    assert!(
        heavy < 0.5 * light,
        "KL with a heavy penalty {heavy}, with a negligible one {light}"
    );
}

/// A `dac-simbav2` snapshot (pi_o, beta_ub, tau included) restores exactly.
#[test]
fn a_dac_simbav2_snapshot_restores_the_agent_exactly() {
    let batches = cdq_batches();
    let mut a = dac_agent(7, 1.25, 1.0, 0.5);
    for b in &batches[..3] {
        a.update(b);
    }
    let mut b = dac_agent(70, 1.25, 1.0, 0.5);
    b.import_state(&a.export_state()).unwrap();
    for batch in &batches[3..6] {
        a.update(batch);
        b.update(batch);
    }
    assert_eq!(a.export_state().tensors, b.export_state().tensors);
    assert_eq!(a.export_state().meta.scalars, b.export_state().meta.scalars);
}

/// `optimism` without clipped double Q is refused by name.
#[test]
fn dac_simbav2_needs_two_critics() {
    let mut c = config(&load("simbav2_dmc.json"));
    c.optimism = Some(dac_core::OptimismConfig::default());
    let e = c.check().unwrap_err();
    assert_eq!(e.field, "clipped_double_q");
}

/// The projection (`Model::normalize_weight_columns`, which sweeps along
/// the rows) gives, bit for bit, each weight column divided by its norm
/// summed down the column in row order, the bias untouched, in f32 and f64
/// (a zero column divided by the floor 1e-8).
#[test]
fn the_projection_is_each_column_over_its_norm_bit_for_bit() {
    use dac_core::nets::Model;
    use dac_core::optim::AdamHyper;
    use dac_core::{Backend, MlpSpec};

    fn check<T: dac_nn::FaerScalar>() {
        let (rows, cols) = (37, 13);
        let spec = MlpSpec {
            ensemble: 1,
            input: rows,
            hidden: vec![],
            output: cols,
            layer_norm: false,
            residual: false,
            output_bias: true,
        };
        let mut values: Vec<T> = (0..spec.num_params())
            .map(|k| T::of((((k * 7919) % 211) as f64 - 105.0) / 37.0))
            .collect();
        for i in 0..rows {
            values[i * cols + 4] = T::zero();
        }
        let b = Faer::<T>::new(1);
        let mut model = Model::new(&b, &spec, &values, AdamHyper::NETWORK);
        let mut scratch = Vec::new();
        model.normalize_weight_columns(&b, &mut scratch);
        let mut got = vec![T::zero(); spec.num_params()];
        b.params_to_host(&model.params, &mut got);
        let mut want = values.clone();
        for j in 0..cols {
            let mut sq = T::zero();
            for i in 0..rows {
                sq += values[i * cols + j] * values[i * cols + j];
            }
            let norm = sq.sqrt();
            let norm = if norm > T::of(1e-8) {
                norm
            } else {
                T::of(1e-8)
            };
            for i in 0..rows {
                want[i * cols + j] = values[i * cols + j] / norm;
            }
        }
        let bits = |v: &[T]| v.iter().map(|x| x.f64().to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&got), bits(&want));
        assert!(
            got[rows * cols..] == values[rows * cols..],
            "the bias moved"
        );
    }
    check::<f32>();
    check::<f64>();
}
