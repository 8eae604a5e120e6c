//! The mechanism that makes each baseline that baseline, checked so that
//! the test fails when the mechanism is removed:
//! - TD3 (Fujimoto et al., 2018): exploration noise of std 0.5 (Table 1)
//!   around `mu(s)`; target-policy smoothing `clip(mu_t(s') + clip(0.2 n,
//!   -0.5, 0.5), -1, 1)` with fresh noise per update; the policy delay.
//! - OAC (Ciosek et al., 2019): `explore` samples around the shifted mean
//!   `mu_E`, which lies `sqrt(2 delta)` from `mu_T` in the policy's metric
//!   (empirically, over many draws).
//! - BRO (Nauman et al., 2024): exploration around `mu_c + shift(s, mu_c)`.
//!
//! f64 backend throughout; ND-TOP's and RedQ's mechanisms, which sit in
//! the TD target, are in `baselines_targets.rs`.

use dac_core::{Agent, Backend, Bro, Oac, Td3};
use dac_core::{BroConfig, OacConfig, TargetUpdate, Td3Config};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

mod common;

use common::baselines::{ACT, BATCH, F, OBS, params, random_batch, small, td3};

/// What [`explore_stats`] measured, per action dimension.
struct Draws {
    /// Mean of the pre-tanh actions `atanh(a)`.
    mean: Vec<f64>,
    /// Their std.
    std: Vec<f64>,
    /// Their median (robust where tanh saturates).
    median: Vec<f64>,
    /// Their std read from the interquartile range (IQR / 1.349).
    iqr_std: Vec<f64>,
    /// The interquartile range of `a - centre` (post-tanh).
    post_iqr: Vec<f64>,
    /// The median of `a - centre`.
    post_median: Vec<f64>,
}

/// Statistics of `n` exploration actions at `obs`.
fn explore_stats(agent: &mut dyn Agent, obs: &[f32], n: usize, centre: &[f64]) -> Draws {
    let mut pre: Vec<Vec<f64>> = (0..ACT).map(|_| Vec::with_capacity(n)).collect();
    let mut post: Vec<Vec<f64>> = (0..ACT).map(|_| Vec::with_capacity(n)).collect();
    let mut a = [0.0f32; ACT];
    for _ in 0..n {
        agent.explore(obs, &mut a);
        for k in 0..ACT {
            assert!((-1.0..=1.0).contains(&a[k]), "{}", a[k]);
            pre[k].push((a[k] as f64).clamp(-0.999_999, 0.999_999).atanh());
            post[k].push(a[k] as f64 - centre[k]);
        }
    }
    let mut d = Draws {
        mean: Vec::new(),
        std: Vec::new(),
        median: Vec::new(),
        iqr_std: Vec::new(),
        post_iqr: Vec::new(),
        post_median: Vec::new(),
    };
    for k in 0..ACT {
        let m = pre[k].iter().sum::<f64>() / n as f64;
        let v = pre[k].iter().map(|x| (x - m).powi(2)).sum::<f64>() / n as f64;
        d.mean.push(m);
        d.std.push(v.sqrt());
        pre[k].sort_by(f64::total_cmp);
        d.median.push(pre[k][n / 2]);
        d.iqr_std
            .push((pre[k][3 * n / 4] - pre[k][n / 4]) / (2.0 * 0.674_489_75));
        post[k].sort_by(f64::total_cmp);
        d.post_iqr.push(post[k][3 * n / 4] - post[k][n / 4]);
        d.post_median.push(post[k][n / 2]);
    }
    d
}

// ---------------------------------------------------------------- TD3

/// Exploration is `clip(mu(s) + N(0, 0.5^2), -1, 1)` (Table 1's sigma)
/// around the actor's output at the observation given: at an observation
/// where `mu(s)` is away from 0 and from the clip, the draws' median is
/// `mu(s)` (noise around 0 or around another state's action fails) and
/// their interquartile range is 2 * 0.6745 * 0.5. At `obs = 0` (zero
/// biases: `mu = 0`) the same. Evaluation is `mu(s)` without noise.
#[test]
fn td3_explores_with_gaussian_noise_of_std_one_half_around_mu_s() {
    let mut agent = td3(
        Td3Config {
            common: small(),
            ..Td3Config::default()
        },
        3,
    );
    let n = 40_000;
    for obs in [[0.0f32; OBS], [0.45, -0.35, 0.4, 0.3]] {
        let mut mu = [0.0f32; ACT];
        agent.act(&obs, &mut mu);
        let mut again = [0.0f32; ACT];
        agent.act(&obs, &mut again);
        assert_eq!(mu, again, "act is deterministic");
        let centre: Vec<f64> = mu.iter().map(|&m| m as f64).collect();
        if obs[0] != 0.0 {
            assert!(
                centre.iter().all(|m| (0.05..0.4).contains(&m.abs())),
                "the test needs mu(s) away from 0 and the clip: {centre:?}"
            );
        }
        let d = explore_stats(&mut agent, &obs, n, &centre);
        // The median's standard error: 1.2533 x 0.5 / sqrt(n) = 0.003.
        for (k, (q, m)) in d.post_iqr.iter().zip(&d.post_median).enumerate() {
            let sd = q / (2.0 * 0.674_489_75);
            assert!(
                (sd - 0.5).abs() < 0.015,
                "dim {k}: exploration std {sd}, want 0.5"
            );
            assert!(
                m.abs() < 0.015,
                "dim {k}: draws centred {m} away from mu(s) = {}",
                centre[k]
            );
        }
    }
}

/// Target-policy smoothing: `a' = clip(mu_t(s') + clip(0.2 n, -0.5, 0.5),
/// -1, 1)` element by element for the standard-normal draws `n` of the
/// update, and every update draws fresh ones.
#[test]
fn td3_target_action_is_the_target_actor_plus_clipped_noise_of_std_0_2() {
    let mut agent = td3(
        Td3Config {
            common: small(),
            ..Td3Config::default()
        },
        4,
    );
    let batch = random_batch(1);
    for t in 0..3 {
        agent.update(&random_batch(10 + t));
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    for x in &mut agent.noise {
        *x = 2.0 * rng.sample::<f64, _>(StandardNormal);
    }
    let noise = agent.noise.clone();
    agent.critic_loss_grad(&batch);
    let mut clipped = 0;
    for ((&a, &mu), &n) in agent
        .next_action
        .iter()
        .zip(&agent.actor.target_action)
        .zip(&noise)
    {
        let eps = (0.2 * n).clamp(-0.5, 0.5);
        clipped += usize::from((0.2 * n).abs() > 0.5);
        let want = (mu + eps).clamp(-1.0, 1.0);
        assert!((a - want).abs() < 1e-12, "a' = {a}, want {want}");
        assert!((a - mu).abs() > 1e-6 || eps.abs() < 1e-6, "no smoothing");
    }
    assert!(clipped > 0, "the draws never reached the noise clip");
    // Fresh standard-normal draws per update.
    let mut all = Vec::new();
    let mut last = agent.noise.clone();
    for t in 0..50 {
        agent.update(&random_batch(100 + t));
        assert_ne!(agent.noise, last, "update {t} reused the smoothing noise");
        last = agent.noise.clone();
        all.extend_from_slice(&agent.noise);
    }
    let m = all.iter().sum::<f64>() / all.len() as f64;
    let sd = (all.iter().map(|x| (x - m).powi(2)).sum::<f64>() / all.len() as f64).sqrt();
    assert!(m.abs() < 0.1 && (sd - 1.0).abs() < 0.1, "noise {m} +- {sd}");
}

/// `new_target = rate theta + (1 - rate) old_target`, tensor by tensor in
/// the snapshots' order, element by element.
fn assert_polyak(
    online: &[(String, Vec<f64>)],
    old: &[(String, Vec<f64>)],
    new: &[(String, Vec<f64>)],
    rate: f64,
) {
    assert_eq!(online.len(), new.len());
    for ((name, th), ((_, o), (_, n))) in online.iter().zip(old.iter().zip(new)) {
        for ((&th, &o), &n) in th.iter().zip(o).zip(n) {
            let want = rate * th + (1.0 - rate) * o;
            assert!((n - want).abs() < 1e-12, "{name}: target {n}, want {want}");
        }
    }
}

/// The policy delay is the config's: with `policy_delay = 3` the actor and
/// the targets move on gradient steps 3, 6, 9 only, the critic on every one.
#[test]
fn td3_policy_delay_moves_the_actor_and_targets_every_d_steps() {
    for (delay, want) in [(3usize, vec![3u64, 6, 9]), (2, vec![2, 4, 6, 8])] {
        let mut agent = td3(
            Td3Config {
                common: small(),
                policy_delay: delay,
                target_update: TargetUpdate::WithActor,
                ..Td3Config::default()
            },
            5,
        );
        let snap = |a: &Td3<F>| {
            let s = a.export_state().tensors;
            [
                params(&s, "critic"),
                params(&s, "actor"),
                params(&s, "critic_target"),
                params(&s, "actor_target"),
            ]
        };
        let mut last = snap(&agent);
        let mut moved: [Vec<u64>; 4] = Default::default();
        for t in 1..=9 {
            agent.update(&random_batch(t));
            let now = snap(&agent);
            for i in 0..4 {
                if now[i] != last[i] {
                    moved[i].push(t);
                }
            }
            // A target that moves takes Table 1's Polyak step 0.005.
            for (online, target) in [(0, 2), (1, 3)] {
                if now[target] != last[target] {
                    assert_polyak(&now[online], &last[target], &now[target], 0.005);
                }
            }
            last = now;
        }
        assert_eq!(moved[0], (1..=9).collect::<Vec<_>>(), "critic, d = {delay}");
        assert_eq!(moved[1], want, "actor, d = {delay}");
        assert_eq!(moved[2], want, "critic target, d = {delay}");
        assert_eq!(moved[3], want, "actor target, d = {delay}");
    }
}

// ---------------------------------------------------------------- OAC

/// OAC with Table 1's values after five updates.
fn trained_oac() -> Oac<F> {
    let config = OacConfig {
        common: small(),
        ..OacConfig::default()
    };
    let mut agent = Oac::new(F::new(1), config.check().unwrap(), OBS, ACT, 5);
    for t in 0..5 {
        agent.update(&random_batch(t));
    }
    agent
}

/// `Q_UB(s, tanh(u)) = mean(Q1, Q2) + beta_UB |Q1 - Q2| / 2` read from the
/// agent's online critic, in f64, at the pre-tanh action `u`.
fn oac_upper_bound(agent: &mut Oac<F>, obs: &[f32], u: &[f64]) -> f64 {
    let a: Vec<f64> = u.iter().map(|x| x.tanh()).collect();
    let core = &mut agent.sac.core;
    core.critic.forward(&core.backend, obs, &a);
    let (q1, q2) = (core.critic.q[0], core.critic.q[1]);
    (q1 + q2) / 2.0 + 4.36 * (q1 - q2).abs() / 2.0
}

/// OAC's shift computed here, independently of the agent: the gradient of
/// `Q_UB(s, tanh(u))` at `u = mu_T` by central differences of the critic's
/// outputs, then `mu_E = mu_T + sqrt(2 delta) Sigma g / ||g||_Sigma`
/// (Ciosek et al. 2019, eq. 12). The agent's `mu_E` is that point (a shift
/// along `-g`, along another direction or of another length fails), and a
/// step along it raises `Q_UB` (the sign).
#[test]
fn oac_shift_follows_the_upper_bounds_gradient_in_sigmas_metric() {
    let c = OacConfig::default();
    assert_eq!((c.optimism, c.kl_bound), (4.36, 3.69), "Table 1");
    let mut agent = trained_oac();
    for j in 0..4 {
        let batch = random_batch(60 + j);
        let obs = &batch.obs[..OBS];
        agent.optimistic_shift(obs);
        let (mu, sd, mu_e) = (
            agent.mean.clone(),
            agent.std.clone(),
            agent.shifted_mean.clone(),
        );
        let h = 1e-6;
        let g: Vec<f64> = (0..ACT)
            .map(|k| {
                let (mut up, mut down) = (mu.clone(), mu.clone());
                up[k] += h;
                down[k] -= h;
                (oac_upper_bound(&mut agent, obs, &up) - oac_upper_bound(&mut agent, obs, &down))
                    / (2.0 * h)
            })
            .collect();
        let norm = (0..ACT).map(|k| (g[k] * sd[k]).powi(2)).sum::<f64>().sqrt();
        assert!(norm > 1e-3, "the test needs a gradient: {g:?}");
        let len = (2.0f64 * 3.69).sqrt();
        for k in 0..ACT {
            // OAC's code adds 1e-5 to the norm before dividing (`norm_eps`).
            let want = mu[k] + len * sd[k] * sd[k] * g[k] / (norm + 1e-5);
            assert!(
                (mu_e[k] - want).abs() < 1e-5 * (1.0 + want.abs()),
                "obs {j} dim {k}: mu_E {} , want {want} (mu_T {}, dQ_UB/du {})",
                mu_e[k],
                mu[k],
                g[k]
            );
        }
        let small_step: Vec<f64> = (0..ACT).map(|k| mu[k] + 1e-3 * (mu_e[k] - mu[k])).collect();
        assert!(
            oac_upper_bound(&mut agent, obs, &small_step) > oac_upper_bound(&mut agent, obs, &mu),
            "obs {j}: the shift lowers Q_UB"
        );
    }
}

/// `explore` samples `tanh(u)`, `u ~ N(mu_E, Sigma)`: over 40,000 draws the
/// pre-tanh mean is `mu_E` (not `mu_T`), the std is pi's, and the mean lies
/// `sqrt(2 delta)` = sqrt(2 * 3.69) from `mu_T` in the metric of Sigma.
#[test]
fn oac_explores_around_the_shifted_mean_at_the_kl_bound() {
    let mut agent = trained_oac();
    let batch = random_batch(50);
    let obs = &batch.obs[..OBS];
    agent.optimistic_shift(obs);
    let (mu, sd, mu_e) = (
        agent.mean.clone(),
        agent.std.clone(),
        agent.shifted_mean.clone(),
    );
    let n = 40_000;
    let d = explore_stats(&mut agent, obs, n, &[0.0; ACT]);
    let (m, s) = (d.mean, d.std);
    for k in 0..ACT {
        let se = sd[k] / (n as f64).sqrt();
        assert!(
            (m[k] - mu_e[k]).abs() < 5.0 * se,
            "dim {k}: sample mean {} vs mu_E {} (mu_T {})",
            m[k],
            mu_e[k],
            mu[k]
        );
        assert!(
            (s[k] / sd[k] - 1.0).abs() < 0.03,
            "dim {k}: std {} vs {}",
            s[k],
            sd[k]
        );
    }
    let maha = (0..ACT)
        .map(|k| ((m[k] - mu[k]) / sd[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    let want = (2.0f64 * 3.69).sqrt();
    assert!(
        (maha - want).abs() < 0.05,
        "the sampled mean lies {maha} from mu_T in Sigma's metric, want sqrt(2 delta) = {want}"
    );
}

// ---------------------------------------------------------------- BRO

/// pi_o explores around `mu_c + shift(s, mu_c)`, the shift computed here
/// from the shift network's parameters (head gain 1, so the shift is many
/// standard errors wide), with 0.75 of pi_c's std (median and quartiles of
/// the pre-tanh draws, robust where a wide std saturates the tanh).
#[test]
fn bro_explores_around_the_shifted_mean() {
    let config = BroConfig {
        shift_gain: 1.0,
        ..common::small_bro(8, 1, BATCH, 5)
    };
    let mut a = Bro::new(F::new(1), config.check().unwrap(), OBS, ACT, 21);
    let b = F::new(1);
    let obs = [0.3f32, -0.2, 0.5, 0.1];
    a.core
        .actor
        .act(&a.core.backend, &obs, &[0.0; ACT], 0.0, &mut [0.0f32; ACT]);
    let (mu_c, sd_c) = (
        a.core.actor.last_act().mean.clone(),
        a.core.actor.last_act().std.clone(),
    );
    let input: Vec<f64> = obs
        .iter()
        .map(|&x| x as f64)
        .chain(mu_c.iter().copied())
        .collect();
    let mut tape = b.new_tape(&a.optimistic.spec);
    let shift = b
        .mlp_forward(&a.optimistic.model.params, &input, 1, &mut tape)
        .to_vec();
    let n = 40_000;
    let d = explore_stats(&mut a, &obs, n, &[0.0; ACT]);
    for k in 0..ACT {
        let sd = 0.75 * sd_c[k];
        // The median's standard error.
        let se = 1.2533 * sd / (n as f64).sqrt();
        assert!(
            shift[k].abs() > 8.0 * se,
            "the test needs a visible shift: {shift:?}, se {se}"
        );
        assert!(
            (d.median[k] - (mu_c[k] + shift[k])).abs() < 5.0 * se,
            "dim {k}: sample median {} vs mu_c + shift = {} (mu_c {})",
            d.median[k],
            mu_c[k] + shift[k],
            mu_c[k]
        );
        assert!(
            (d.iqr_std[k] / sd - 1.0).abs() < 0.03,
            "dim {k}: std {} vs 0.75 std_c = {sd}",
            d.iqr_std[k]
        );
    }
}
