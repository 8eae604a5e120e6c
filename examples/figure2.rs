//! The paper's Figure 2 on the pure-Rust pendulum: pessimistic
//! underexploration. DAC trains for 3,000 steps (`--steps`); then, with the
//! state embedded in one dimension as its angle theta (the heat maps are the
//! slice theta_dot = 0 of the state space), the figure draws
//! (a) the critics' disagreement Q_sigma(s, a) over the state-action plane,
//! (b) the conservative policy's density pi_c(a | s) and (c) the optimistic
//! exploration policy's density f_sigma(pi_o)(a | s), with 500 state-action
//! samples gathered by each policy (black: pi_c sampling, red: pi_o
//! exploring) at their visited angles.
//!
//! ```text
//! cargo run --release --example figure2 -- --out runs/figure2
//! cargo run --release --example figure2 -- --steps 5000 --seed 1 --out runs/figure2-s1
//! ```
//!
//! Writes `<out>/figure2.png` and `<out>/figure2.csv` (theta, a, Q_sigma,
//! pi_c density, pi_o density on the grid).

use std::f64::consts::PI;
use std::io::Write;
use std::path::PathBuf;

use dac_core::DacConfig;
use dac_core::config::{CommonConfig, TrainerConfig};
use dac_core::envs::Pendulum;
use dac_core::{Agent, Dac, Env, Trainer};
use dac_nn::Faer;
use dac_run::analysis::plot::{HeatPanel, heatmaps_png};

const USAGE: &str = "figure2 [--steps N] [--seed S] [--out DIR]";
/// Grid cells along theta and along the action.
const NX: usize = 120;
const NY: usize = 100;
/// State-action samples per policy.
const SAMPLES: usize = 500;

type Agent32 = Dac<Faer<f32>>;

/// `[cos th, sin th, 0]` for every grid angle (cell centres).
fn grid_angles() -> Vec<f64> {
    (0..NX)
        .map(|i| -PI + (i as f64 + 0.5) * 2.0 * PI / NX as f64)
        .collect()
}

fn grid_actions() -> Vec<f64> {
    (0..NY)
        .map(|j| -1.0 + (j as f64 + 0.5) * 2.0 / NY as f64)
        .collect()
}

/// Tanh-Normal density of `a` for base Normal (mean, std).
fn density(a: f64, mean: f64, std: f64) -> f64 {
    let u = a.atanh();
    let z = (u - mean) / std;
    (-0.5 * z * z).exp() / (std * (2.0 * PI).sqrt()) / (1.0 - a * a)
}

/// `SAMPLES` (theta, action) pairs from one policy acting in the pendulum.
fn gather(dac: &mut Agent32, optimistic: bool, seed: u64) -> Vec<(f64, f64)> {
    let mut env = Pendulum::new();
    let (mut obs, mut a) = ([0.0f32; 3], [0.0f32; 1]);
    env.reset(Some(seed), &mut obs).unwrap();
    let b = Faer::<f32>::new(1);
    let mut rng = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut out = Vec::with_capacity(SAMPLES);
    while out.len() < SAMPLES {
        if optimistic {
            dac.explore(&obs, &mut a);
        } else {
            // pi_c sampled at temperature 1 (the TD-target policy).
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            let n = normal(rng);
            dac.core.actor.act(&b, &obs, &[n as f32], 1.0, &mut a);
        }
        let theta = (obs[1] as f64).atan2(obs[0] as f64);
        out.push((theta, a[0] as f64));
        if env.step(&a, &mut obs).unwrap().done() {
            env.reset(None, &mut obs).unwrap();
        }
    }
    out
}

/// A standard-normal draw from 64 random bits (Box-Muller).
fn normal(bits: u64) -> f64 {
    let u1 = ((bits >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = ((bits.rotate_left(29) >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

fn main() -> anyhow::Result<()> {
    let (steps, seed, out) = parse_args()?;
    let mut dac = train(steps, seed)?;
    let maps = Maps::of(&mut dac);
    let cons = gather(&mut dac, false, seed + 1_000);
    let opt = gather(&mut dac, true, seed + 2_000);

    std::fs::create_dir_all(&out)?;
    maps.write_csv(&out.join("figure2.csv"))?;
    let picture = out.join("figure2.png");
    maps.draw(&cons, &opt, &picture)?;
    // How far each policy's samples reach into the critics' disagreement.
    let sigma = &maps.sigma;
    let at = |(th, a): (f64, f64)| {
        let ix = (((th + PI) / (2.0 * PI) * NX as f64) as usize).min(NX - 1);
        let iy = (((a + 1.0) / 2.0 * NY as f64) as usize).min(NY - 1);
        sigma[iy * NX + ix]
    };
    let mean_sigma = |s: &[(f64, f64)]| s.iter().map(|&p| at(p)).sum::<f64>() / s.len() as f64;
    println!(
        "mean Q_sigma at the samples' cells (theta_dot = 0 slice): pi_c {:.4}, pi_o {:.4}",
        mean_sigma(&cons),
        mean_sigma(&opt)
    );
    println!(
        "wrote {} and {}",
        picture.display(),
        out.join("figure2.csv").display()
    );
    Ok(())
}

/// `--steps`, `--seed` and `--out`, with their defaults.
fn parse_args() -> anyhow::Result<(u64, u64, PathBuf)> {
    let (mut steps, mut seed, mut out) = (3_000u64, 0u64, PathBuf::from("runs/figure2"));
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let v = args.next().unwrap_or_default();
        match flag.as_str() {
            "--steps" => steps = v.parse()?,
            "--seed" => seed = v.parse()?,
            "--out" => out = PathBuf::from(v),
            _ => anyhow::bail!("usage: {USAGE}"),
        }
    }
    Ok((steps, seed, out))
}

/// DAC with 64-unit networks trained on the pendulum for `steps` steps;
/// prints its last evaluation.
fn train(steps: u64, seed: u64) -> anyhow::Result<Agent32> {
    let config = DacConfig {
        common: CommonConfig {
            actor_hidden: vec![64, 64],
            critic_hidden: vec![64, 64],
            ..CommonConfig::default()
        },
        ..DacConfig::default()
    }
    .check()?;
    let agent = Dac::new(Faer::<f32>::new(1), config, 3, 1, seed);
    let schedule = TrainerConfig {
        total_steps: steps,
        initial_steps: 1_000.min(steps / 2),
        replay_ratio: 1,
        eval_every: steps,
        eval_episodes: 5,
        seed,
        ..TrainerConfig::default()
    }
    .check()?;
    let mut trainer = Trainer::new(schedule, agent, Pendulum::new(), Pendulum::new())?;
    trainer.run(&mut ())?;
    let eval = trainer
        .eval_history()
        .last()
        .map(|r| r.mean)
        .unwrap_or(f64::NAN);
    let dac = trainer.agent;
    println!("trained DAC on the pendulum for {steps} steps: last evaluation {eval:.1}");
    Ok(dac)
}

/// The three heat maps on the (theta, a) grid, theta_dot = 0, cell by cell
/// with theta fastest.
struct Maps {
    thetas: Vec<f64>,
    act: Vec<f32>,
    /// (a) the critics' disagreement Q_sigma.
    sigma: Vec<f64>,
    /// (b) pi_c's density.
    pc: Vec<f64>,
    /// (c) f_sigma(pi_o)'s density.
    po: Vec<f64>,
}

impl Maps {
    fn of(dac: &mut Agent32) -> Maps {
        // The grid: every (theta, a) cell centre, theta_dot = 0.
        let (thetas, actions) = (grid_angles(), grid_actions());
        let mut obs = Vec::with_capacity(NX * NY * 3);
        let mut act = Vec::with_capacity(NX * NY);
        for &a in &actions {
            for &th in &thetas {
                obs.extend([th.cos() as f32, th.sin() as f32, 0.0]);
                act.push(a as f32);
            }
        }
        let b = Faer::<f32>::new(1);
        dac.core.critic.forward(&b, &obs, &act);
        let n = NX * NY;
        let q = &dac.core.critic.q;
        let sigma: Vec<f64> = (0..n)
            .map(|j| (q[j] - q[n + j]).abs() as f64 / 2.0)
            .collect();
        let zero = vec![0.0f32; n];
        let f_sigma = dac.config().std_multiplier;
        dac.core.actor.forward(&b, &obs, &zero, 1.0);
        dac.optimistic.forward(&b, &obs, &zero, 1.0);
        let (c, o) = (&dac.core.actor.sample, &dac.optimistic.sample);
        let (mut pc, mut po) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for (j, &a) in act.iter().enumerate() {
            let a = a as f64;
            pc.push(density(a, c.mean[j] as f64, c.std[j] as f64));
            po.push(density(a, o.mean[j] as f64, f_sigma * o.std[j] as f64));
        }
        Maps {
            thetas,
            act,
            sigma,
            pc,
            po,
        }
    }

    /// `figure2.csv`: theta, a, Q_sigma and the two densities per cell.
    fn write_csv(&self, path: &std::path::Path) -> anyhow::Result<()> {
        let Maps {
            thetas,
            act,
            sigma,
            pc,
            po,
        } = self;
        let mut csv = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(csv, "theta,action,q_sigma,pi_c_density,pi_o_density")?;
        for (j, a) in act.iter().enumerate() {
            let th = thetas[j % NX];
            writeln!(csv, "{th},{a},{},{},{}", sigma[j], pc[j], po[j])?;
        }
        csv.flush()?;
        Ok(())
    }

    /// `figure2.png`: the three panels, each policy's samples as dots.
    fn draw(
        &self,
        cons: &[(f64, f64)],
        opt: &[(f64, f64)],
        picture: &std::path::Path,
    ) -> anyhow::Result<()> {
        let black = ("pi_c samples".to_string(), (0, 0, 0), cons.to_vec());
        let red = ("pi_o samples".to_string(), (220, 30, 30), opt.to_vec());
        let panel = |title: &str, values: Vec<f64>, dots| HeatPanel {
            title: title.to_string(),
            x: (-PI, PI, "theta (theta_dot = 0 slice)"),
            y: (-1.0, 1.0, "action"),
            nx: NX,
            values,
            dots,
        };
        heatmaps_png(
            &[
                panel(
                    "(a) critic std Q_sigma",
                    self.sigma.clone(),
                    vec![black.clone(), red.clone()],
                ),
                panel("(b) pi_c density", self.pc.clone(), vec![black]),
                panel("(c) f_sigma(pi_o) density", self.po.clone(), vec![red]),
            ],
            picture,
        )?;
        Ok(())
    }
}
