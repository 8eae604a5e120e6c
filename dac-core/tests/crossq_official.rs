//! CrossQ's update against the authors' code: fixtures recorded by
//! `scripts/official/crossq/record_fixture.py` from github.com/adityab/CrossQ
//! (`sbx/sac/policies.py`, `sbx/sac/sac.py`, `train.py --algo crossq`), in
//! float64. The official initial parameters and batch statistics are loaded
//! into the agent, the recorded batches and normal draws fed to it, and after
//! each of six updates (the actor and temperature at the third and sixth)
//! every loss, gradient, parameter, running statistic, pass counter and the
//! temperature are compared with the official values. One fixture starts in
//! batch norm's warm-up, the other one training pass before it ends, so its
//! updates cross into renormalisation (with `r` and `d` at their clips).

use dac_core::agents::CrossQ;
use dac_core::nets::BrnNet;
use dac_core::replay::Batch;
use dac_core::state::TensorData;
use dac_core::{Agent, CrossQConfig};
use dac_nn::Faer;
use serde_json::Value;

mod common;
use common::fixture::{self, close_with, floats, load, tensor};

type F = Faer<f64>;

fn close(what: &str, ours: &[f64], official: &[f64], tol: f64) {
    close_with(what, ours, official, tol, 0.0)
}

/// Member `i`'s slice of a vmapped (leading critic axis) array, or the
/// whole array for the actor (`None`).
fn member(v: &Value, i: Option<usize>) -> Vec<f64> {
    match i {
        Some(i) => floats(&v[i]),
        None => floats(v),
    }
}

fn config(fx: &Value) -> CrossQConfig {
    let s = &fx["sizes"];
    let h = &fx["hyper"];
    let widths = |v: &Value| floats(v).iter().map(|&x| x as usize).collect::<Vec<_>>();
    let mut c = CrossQConfig::default();
    c.common.actor_hidden = widths(&s["actor"]);
    c.common.critic_hidden = widths(&s["critic"]);
    c.common.num_critics = s["critics"].as_u64().unwrap() as usize;
    c.common.batch_size = s["batch"].as_u64().unwrap() as usize;
    c.common.learning_rate = h["lr"].as_f64().unwrap();
    c.common.discount = h["gamma"].as_f64().unwrap();
    c.adam_beta1 = h["beta1"].as_f64().unwrap();
    c.batch_renorm.momentum = h["momentum"].as_f64().unwrap();
    c.policy_delay = s["policy_delay"].as_u64().unwrap() as usize;
    c
}

/// Where each official array lives in the agent's snapshot: (official
/// module, key, our tensor) for net `name` with `layers` dense layers, the
/// actor's two heads being our last layer's two column halves.
fn entries(layers: usize) -> Vec<(String, &'static str, String)> {
    let mut e = Vec::new();
    for l in 0..layers {
        for (key, ours) in [("scale", "scale"), ("bias", "bias")] {
            e.push((format!("BatchRenorm_{l}"), key, format!("norm{l}.{ours}")));
        }
    }
    e
}

/// The official dense kernel and bias of our layer `l` (the actor's last
/// layer joins the mean and log-std heads column-wise).
fn dense(
    params: &Value,
    l: usize,
    layers: usize,
    i: Option<usize>,
    actor: bool,
) -> (Vec<f64>, Vec<f64>) {
    let get = |n: usize, key: &str| {
        let v = &params[format!("Dense_{n}")][key];
        (
            member(v, i),
            match i {
                Some(i) => &v[i],
                None => v,
            }
            .clone(),
        )
    };
    if actor && l + 1 == layers {
        let (km, km_v) = get(l, "kernel");
        let (ks, _) = get(l + 1, "kernel");
        let rows = km_v.as_array().unwrap().len();
        let (cm, cs) = (km.len() / rows, ks.len() / rows);
        let mut k = Vec::new();
        for r in 0..rows {
            k.extend_from_slice(&km[r * cm..(r + 1) * cm]);
            k.extend_from_slice(&ks[r * cs..(r + 1) * cs]);
        }
        let mut b = get(l, "bias").0;
        b.extend(get(l + 1, "bias").0);
        (k, b)
    } else {
        (get(l, "kernel").0, get(l, "bias").0)
    }
}

/// One of the agent's nets: its snapshot name, its member of the official
/// vmapped critic (`None`: the actor), its dense layers, whether it is the
/// actor (two official heads in our last layer).
struct Net {
    name: String,
    member: Option<usize>,
    layers: usize,
    actor: bool,
}

/// The agent's net `net` in snapshot form, from the official trees.
fn write_net(state: &mut dac_core::AgentState, net: &Net, params: &Value, stats: &Value) {
    let Net {
        name,
        member: i,
        layers,
        actor,
    } = net;
    let (i, layers, actor) = (*i, *layers, *actor);
    let root = |v: &Value| {
        if i.is_some() {
            v["VmapCritic_0"].clone()
        } else {
            v.clone()
        }
    };
    let (params, stats) = (root(params), root(stats));
    for l in 0..layers {
        let (k, b) = dense(&params, l, layers, i, actor);
        let w = &state.tensors[&format!("{name}.dense{l}.layer0.weight")]
            .shape
            .clone();
        state.tensors.insert(
            format!("{name}.dense{l}.layer0.weight"),
            tensor(k, w.clone()),
        );
        let bs = state.tensors[&format!("{name}.dense{l}.layer0.bias")]
            .shape
            .clone();
        state
            .tensors
            .insert(format!("{name}.dense{l}.layer0.bias"), tensor(b, bs));
    }
    for (module, key, ours) in entries(layers) {
        let v = member(&params[&module][key], i);
        state
            .tensors
            .insert(format!("{name}.{ours}"), tensor(v.clone(), vec![v.len()]));
    }
    for l in 0..layers {
        let m = &stats[format!("BatchRenorm_{l}")];
        for (key, ours) in [("mean", "running_mean"), ("var", "running_var")] {
            let v = member(&m[key], i);
            state.tensors.insert(
                format!("{name}.norm{l}.{ours}"),
                tensor(v.clone(), vec![v.len()]),
            );
        }
        let steps = member(&m["steps"], i)[0] as u64;
        state
            .meta
            .optimizer_steps
            .insert(format!("{name}.norm{l}.passes"), steps);
    }
}

/// The parameters' absolute floor: Adam divides a gradient by `|g| + eps`,
/// so for an entry whose gradient is round-off itself (a bias before a
/// renormalisation, ~1e-16) the two sides' steps differ by up to
/// `lr * 1e-16 / eps`, about 1e-11.
const PARAMETER_FLOOR: f64 = 1e-10;

/// Every tensor of `net` against the official trees.
fn compare_net(state: &dac_core::AgentState, net: &Net, params: &Value, stats: &Value, what: &str) {
    let (name, layers) = (&net.name, net.layers);
    let mut expect = state.clone();
    write_net(&mut expect, net, params, stats);
    for (key, t) in &expect.tensors {
        if key.starts_with(&format!("{name}.")) && !key.contains("adam_") {
            let TensorData::F64(want) = &t.data else {
                unreachable!()
            };
            let TensorData::F64(got) = &state.tensors[key].data else {
                unreachable!()
            };
            close_with(&format!("{what} {key}"), got, want, 1e-9, PARAMETER_FLOOR);
        }
    }
    for l in 0..layers {
        let k = format!("{name}.norm{l}.passes");
        assert_eq!(
            state.meta.optimizer_steps[&k], expect.meta.optimizer_steps[&k],
            "{what} {k}"
        );
    }
}

/// Our net's gradients in official order against the recorded ones.
fn compare_grads(net: &BrnNet<F>, b: &F, grads: &Value, i: Option<usize>, actor: bool, what: &str) {
    let root = if i.is_some() {
        grads["VmapCritic_0"].clone()
    } else {
        grads.clone()
    };
    let layers = net.dense.len();
    for l in 0..layers {
        let (k, bias) = dense(&root, l, layers, i, actor);
        let ours = net.dense[l].grads_to_host(b);
        close(
            &format!("{what} dense{l} kernel grad"),
            &ours[..k.len()],
            &k,
            1e-9,
        );
        close(
            &format!("{what} dense{l} bias grad"),
            &ours[k.len()..],
            &bias,
            1e-9,
        );
        let (gs, gb) = net.norm_grads(l);
        close(
            &format!("{what} norm{l} scale grad"),
            gs,
            &member(&root[format!("BatchRenorm_{l}")]["scale"], i),
            1e-9,
        );
        close(
            &format!("{what} norm{l} bias grad"),
            gb,
            &member(&root[format!("BatchRenorm_{l}")]["bias"], i),
            1e-9,
        );
    }
}

fn batch_of(v: &Value, obs: usize, act: usize) -> Batch {
    fixture::batch_of(v, obs, act, ["obs", "action", "reward", "done", "next_obs"])
}

fn run(name: &str) {
    let fx = load(name);
    let s = &fx["sizes"];
    let (obs, act) = (
        s["obs"].as_u64().unwrap() as usize,
        s["action"].as_u64().unwrap() as usize,
    );
    let critics = s["critics"].as_u64().unwrap() as usize;
    let b = F::new(1);
    let mut agent = CrossQ::new(F::new(1), config(&fx).check().unwrap(), obs, act, 0);
    let (cl, al) = (
        floats(&s["critic"]).len() + 1,
        floats(&s["actor"]).len() + 1,
    );
    let critic = |i: usize| Net {
        name: format!("critic{i}"),
        member: Some(i),
        layers: cl,
        actor: false,
    };
    let actor = Net {
        name: "actor".into(),
        member: None,
        layers: al,
        actor: true,
    };
    let init = &fx["initial"];
    let mut state = agent.export_state();
    for i in 0..critics {
        write_net(
            &mut state,
            &critic(i),
            &init["critic"],
            &init["critic_stats"],
        );
    }
    write_net(&mut state, &actor, &init["actor"], &init["actor_stats"]);
    agent.import_state(&state).unwrap();
    for (n, u) in fx["updates"].as_array().unwrap().iter().enumerate() {
        let batch = batch_of(&u["batch"], obs, act);
        let critic_noise = floats(&u["critic_noise"]);
        let actor_noise = if u.get("actor_noise").is_some() {
            floats(&u["actor_noise"])
        } else {
            vec![]
        };
        let m = agent
            .update_with_noise(&batch, &critic_noise, &actor_noise)
            .clone();
        let what = format!("{name} update {}", n + 1);
        close(
            &format!("{what} critic loss"),
            &[m.critic_loss],
            &[u["critic_loss"].as_f64().unwrap()],
            1e-10,
        );
        for i in 0..critics {
            compare_grads(
                &agent.critics[i],
                &b,
                &u["critic_grads"],
                Some(i),
                false,
                &format!("{what} critic{i}"),
            );
        }
        let state = agent.export_state();
        for i in 0..critics {
            compare_net(&state, &critic(i), &u["critic"], &u["critic_stats"], &what);
        }
        if u.get("actor_loss").is_some() {
            close(
                &format!("{what} actor loss"),
                &[m.actor_loss],
                &[u["actor_loss"].as_f64().unwrap()],
                1e-10,
            );
            compare_grads(
                &agent.actor,
                &b,
                &u["actor_grads"],
                None,
                true,
                &format!("{what} actor"),
            );
            compare_net(&state, &actor, &u["actor"], &u["actor_stats"], &what);
            close(
                &format!("{what} log alpha"),
                &[agent.log_alpha.value],
                &[u["log_ent_coef"].as_f64().unwrap()],
                1e-10,
            );
        }
    }
}

#[test]
fn update_matches_the_official_code_during_the_warm_up() {
    run("crossq_warmup.json");
}

#[test]
fn update_matches_the_official_code_into_renormalisation() {
    run("crossq_renorm.json");
}
