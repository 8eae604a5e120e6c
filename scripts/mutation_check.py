#!/usr/bin/env python3
"""Mutation proof for DAC's tests (docs/validation.md, "Mutation check").

Applies each mutation below to dac-core's sources, one at a time, runs the
fast test subset (dac-core's unit tests and dac-core/tests/dac_behaviour.rs,
dac_ablations.rs, baselines.rs, baselines_targets.rs, defaults.rs, reset_order.rs, bro_update.rs, resets.rs, trainer_loop.rs, crossq_official.rs, crossq.rs, simbav2_official.rs and normalize.rs, release mode), and requires at least one test to fail. The sources are
restored after each mutation, also on Ctrl-C, SIGTERM or an error. Prints which tests
caught each mutation and exits non-zero if any mutation survived, if a
mutation no longer applies (its text is not in the source exactly once), or
if the unmutated baseline is red.

Usage: scripts/mutation-check.sh [--check] [NAME_SUBSTRING ...]  (default: all)
  --check  only verify that every selected mutation still applies (its text
           is in the source exactly once) and that the mutated file differs;
           no build, no tests (what tests/mutation_list.rs runs).
"""

import os
import re
import signal
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TEST_CMD = [
    "cargo", "test", "--release", "--no-fail-fast", "-p", "dac-core",
    "--lib", "--test", "dac_behaviour", "--test", "dac_ablations", "--test", "baselines",
    "--test", "baselines_targets",
    "--test", "defaults", "--test", "reset_order", "--test", "bro_update",
    "--test", "resets", "--test", "trainer_loop", "--test", "crossq_official", "--test", "crossq", "--test", "simbav2_official", "--test", "normalize",
]

# dac-nn's mutations run dac-nn's own tests (thread splits, gradients, the
# conformance suite).
NN_TEST_CMD = [
    "cargo", "test", "--release", "--no-fail-fast", "-p", "dac-nn",
    "--lib", "--test", "properties", "--test", "gradcheck", "--test", "conformance",
]


# dac-cli's mutations run the CLI's unit tests and the sweep-file tests.
CLI_TEST_CMD = [
    "cargo", "test", "--release", "--no-fail-fast", "-p", "dac-run", "--lib",
    "-p", "dac-cli", "--test", "cli_sweepfile", "--test", "cli_limits",
]


# The renderer's mutations run the rendering tests (dac-env's on real
# models, dac-cli's end to end).
RENDER_TESTS = [
    "cargo", "test", "--release", "--no-fail-fast", "-p", "dac-env",
    "--test", "render",
]
CLI_RENDER_TESTS = [
    "cargo", "test", "--release", "--no-fail-fast", "-p", "dac-cli",
    "--test", "cli_render",
]

# The TensorBoard writer's mutations run its unit tests and the run's event
# files read back (the Python suite's tensorboard-package reader catches
# them too: dac-py/tests/python/test_tensorboard.py).
TB_TESTS = [
    "cargo", "test", "--release", "--no-fail-fast", "-p", "dac-run", "--lib",
    "-p", "dac-cli", "--test", "cli_tensorboard",
]

# The aggregate's mutations run `dac aggregate`'s tests.
AGGREGATE_TESTS = [
    "cargo", "test", "--release", "--no-fail-fast", "-p", "dac-cli",
    "--test", "cli_aggregate", "--test", "official_runs",
]


# The allocation-free hot loop's mutations run the counting-allocator test.
ALLOC_TESTS = [
    "cargo", "test", "--release", "--no-fail-fast", "-p", "dac-core",
    "--test", "no_alloc_hot_loop",
]


# The Python package's mutations run its pytest suite through the harness
# (wheel rebuilt, references rewritten).
PY_TESTS = [
    "cargo", "test", "--release", "--no-fail-fast", "-p", "dac-cli",
    "--test", "python_package",
]


# The profiling example's mutations run its tests, the example binary
# rebuilt first (`cargo test --test` alone does not build examples).
PROFILE_TESTS = [
    "bash", "-c",
    "cargo build --release --example profile_update"
    " && cargo test --release --no-fail-fast --test profile_update",
]


def test_cmd(path, name=""):
    """The test subset that guards `path` (for the mutation `name`)."""
    if path == PROFILE_UPDATE:
        return PROFILE_TESTS
    if name.startswith("no-alloc:"):
        return ALLOC_TESTS
    if path.startswith("dac-py/"):
        return PY_TESTS
    if path.startswith("dac-env/"):
        return RENDER_TESTS
    if path == TB or name.startswith("tensorboard:"):
        return TB_TESTS
    if path in (CLI_RENDER, RUN):
        # training.rs also starts runs: cli_limits' full-disk start.
        return CLI_RENDER_TESTS + ["--test", "cli_limits"]
    if path in (AGGREGATE, AGGREGATE_SCORE, AGGREGATE_WRITE, CLI_ANALYSIS, SIDE_BY_SIDE, RUN_SH, TIME_UPDATE):
        return AGGREGATE_TESTS
    if path.startswith("dac-nn/"):
        return NN_TEST_CMD
    if path.startswith("dac-run/") or path.startswith("dac-cli/"):
        return CLI_TEST_CMD
    return TEST_CMD


DAC = "dac-core/src/agents/dac/mod.rs"
SAC = "dac-core/src/agents/sac/mod.rs"
SOFT_CORE = "dac-core/src/agents/soft_core.rs"
LOSSES_KL = "dac-core/src/losses/kl.rs"
LOSSES_CRITIC = "dac-core/src/losses/critic.rs"
LOSSES_ADJUSTERS = "dac-core/src/losses/adjusters.rs"
TRAINER = "dac-core/src/trainer.rs"
FAST = "dac-core/src/fast_f32.rs"
QUANTILE = "dac-core/src/quantile.rs"
BOUNDED = "dac-core/src/bounded.rs"
OPTIM = "dac-core/src/optim.rs"
CONFIG = "dac-core/src/config/common.rs"
TD3_CONFIG = "dac-core/src/agents/td3/config.rs"
OAC_CONFIG = "dac-core/src/agents/oac/config.rs"
REDQ_CONFIG = "dac-core/src/agents/redq/config.rs"
BRO_CONFIG = "dac-core/src/agents/bro/config.rs"
TD3 = "dac-core/src/agents/td3/mod.rs"
OAC = "dac-core/src/agents/oac/mod.rs"
REDQ = "dac-core/src/agents/redq/mod.rs"
BANDIT = "dac-core/src/bandit.rs"
SHIFT = "dac-core/src/nets/shift_actor.rs"
BRO = "dac-core/src/agents/bro/mod.rs"
METRICS = "dac-core/src/agents/metrics.rs"
LAYERNORM = "dac-nn/src/faer/layernorm.rs"
NARROW = "dac-nn/src/faer/narrow.rs"
PRESETS_DAC = "dac-run/src/registry/algorithms/dac.rs"
NN_LAYER = "dac-nn/src/faer/layer.rs"
NN_MLP = "dac-nn/src/faer/mlp.rs"
NN_MACS = "dac-nn/src/faer/macs.rs"
SWEEP = "dac-run/src/sweep/grid.rs"
BRONET = "dac-nn/src/faer/bronet.rs"
RENDER = "dac-env/src/render.rs"
GL = "dac-env/src/gl.rs"
CLI_RENDER = "dac-run/src/render.rs"
AGGREGATE = "dac-run/src/analysis/aggregate/read.rs"
AGGREGATE_SCORE = "dac-run/src/analysis/aggregate/score.rs"
AGGREGATE_WRITE = "dac-run/src/analysis/aggregate/write.rs"
CLI_ANALYSIS = "dac-run/src/cli/analysis.rs"
SIDE_BY_SIDE = "scripts/official/side-by-side.sh"
RUN_SH = "scripts/official/run.sh"
TIME_UPDATE = "scripts/official/time_update.py"
PROFILE_UPDATE = "examples/profile_update.rs"
RUN_CONFIG = "dac-run/src/config/mod.rs"
PLOT = "dac-run/src/analysis/plot/mod.rs"
RUN = "dac-run/src/run/training.rs"
BUILD = "dac-run/src/build.rs"
THREADS = "dac-run/src/threads.rs"
OUTPUT = "dac-run/src/output.rs"
SWEEPFILE = "dac-run/src/sweep/sweepfile/mod.rs"
SWEEPFILE_AXES = "dac-run/src/sweep/sweepfile/axes.rs"
SLURM = "dac-run/src/sweep/slurm.rs"
CLI_MOD = "dac-run/src/cli/mod.rs"
CLI_ARGS = "dac-run/src/cli/args.rs"
TB = "dac-run/src/run/tensorboard/mod.rs"
TB_PROTO = "dac-run/src/run/tensorboard/proto.rs"

CROSSQ = "dac-core/src/agents/crossq/mod.rs"
CROSSQ_OPT_MOD = CROSSQ
CROSSQ_OPT = "dac-core/src/agents/crossq/optimistic.rs"
BRN = "dac-core/src/nets/batch_renorm.rs"
BRN_NET = "dac-core/src/nets/brn_net.rs"

HYPER = "dac-core/src/nets/hyper/mod.rs"
CATEGORICAL = "dac-core/src/losses/categorical.rs"
SIMBAV2 = "dac-core/src/agents/simbav2/mod.rs"
SIMBAV2_CONFIG = "dac-core/src/agents/simbav2/config.rs"
OPT_CORE = "dac-core/src/agents/optimistic_core.rs"

NORMALIZE = "dac-core/src/agents/normalize.rs"

PY_VEC = "dac-py/src/vec_env.rs"
PY_AGENT = "dac-py/src/agent.rs"
PY_TRAIN = "dac-py/src/train.rs"
PY_USER_ENV = "dac-py/src/user_env.rs"
PY_REPLAY = "dac-py/src/replay.rs"

# (name, file, [(original text, mutated text), ...])
MUTATIONS = [
    # Issue 38, item 2: TensorBoard event files.
    ("tensorboard: the CRC mask's constant off by one", TB, [(
        "    crc32c(data).rotate_right(15).wrapping_add(0xa282_ead8)",
        "    crc32c(data).rotate_right(15).wrapping_add(0xa282_ead9)",
    )]),
    ("tensorboard: the CRC rotated the wrong way", TB, [(
        "    crc32c(data).rotate_right(15).wrapping_add(0xa282_ead8)",
        "    crc32c(data).rotate_left(15).wrapping_add(0xa282_ead8)",
    )]),
    ("tensorboard: the length's checksum taken over the data", TB, [(
        "    out.extend_from_slice(&masked_crc32c(&len).to_le_bytes());",
        "    out.extend_from_slice(&masked_crc32c(data).to_le_bytes());",
    )]),
    ("tensorboard: the length big-endian", TB, [(
        "    let len = (data.len() as u64).to_le_bytes();",
        "    let len = (data.len() as u64).to_be_bytes();",
    )]),
    ("tensorboard: session_log under log_message's field number", TB_PROTO, [
        ('#[prost(oneof = "event::What", tags = "3, 5, 7")]',
         '#[prost(oneof = "event::What", tags = "3, 5, 6")]'),
        ('        #[prost(message, tag = "7")]\n        SessionLog(',
         '        #[prost(message, tag = "6")]\n        SessionLog('),
    ]),
    ("tensorboard: a resumed session's START at the checkpoint's step", TB, [(
        "        writer.session_start(step + 1)?;",
        "        writer.session_start(step)?;",
    )]),
    ("tensorboard: no START", TB, [(
        "        writer.session_start(step + 1)?;",
        "",
    )]),
    ("tensorboard: qf_loss summed over the critics", TB, [(
        "m.critic_loss / critics.max(1) as f64",
        "m.critic_loss",
    )]),
    ("tensorboard: the episode length never restarts", TB, [(
        "        let length = step.saturating_sub(self.episode_start) as f64;\n        self.episode_start = step;",
        "        let length = step.saturating_sub(self.episode_start) as f64;",
    )]),
    ("tensorboard: a new file named like the earlier ones", TB, [(
        "                seconds = s + 1;",
        "                seconds = s;",
    )]),
    ("tensorboard: a resumed run counts its episode from step 0", RUN, [(
        "            last_episode_end(&dir.episodes()),",
        "            0,",
    )]),
    ("tensorboard: off by default", RUN_CONFIG, [(
        "            tensorboard: true,\n            trainer: TrainerConfig::default(),",
        "            tensorboard: false,\n            trainer: TrainerConfig::default(),",
    )]),
    ("tensorboard: a resume refuses a changed tensorboard", "dac-run/src/run/resume.rs", [(
        '    "video_every",\n    "tensorboard",\n];',
        '    "video_every",\n    "tensorboard_",\n];',
    )]),
    ("tensorboard: tensorboard = false still writes", RUN, [(
        "    let tensorboard = if config.tensorboard {",
        "    let tensorboard = if !config.tensorboard || true {",
    )]),
    # Issue 27: the quantile Huber loss in interleaved partial sums.
    ("quantile Huber loss: the leftover targets dropped", QUANTILE, [(
        "                for &yj in &yb[body..] {",
        "                for &yj in &yb[n..] {",
    )]),
    ("quantile Huber loss: the clipped error not clipped", QUANTILE, [(
        "    let clip = if small {\n        d\n    } else if neg {",
        "    let clip = if small || true {\n        d\n    } else if neg {",
    )]),
    # Issue 27: the one-output layer's kernels.
    # Issue 34: the benchmarks' FLOPs are the products the backend counts.
    ("macs: a VJP's first-layer input gradient is never counted", NN_MACS, [(
        "        macs += first_per_col * cols;",
        "        macs += 0 * cols;",
    )]),
    ("macs: the input gradient of some columns counted as of all", NN_MACS, [(
        "        macs += first_per_col * cols;",
        "        macs += first_per_col * l0.fan_in + 0 * cols;",
    )]),
    ("input columns: the weight rows of the first input column, not of the asked-for ones", NN_LAYER, [(
        "        let w = &p[lo.weight + self.first * fo..];",
        "        let w = &p[lo.weight..];",
    )]),
    ("product clock: never runs", "dac-nn/src/faer/products.rs", [(
        "    if !TIMING.load(Ordering::Relaxed) {",
        "    if true || !TIMING.load(Ordering::Relaxed) {",
    )]),
    ("product clock: runs while off", "dac-nn/src/faer/products.rs", [(
        "    if !TIMING.load(Ordering::Relaxed) {",
        "    if false && !TIMING.load(Ordering::Relaxed) {",
    )]),
    ("tape_output: faer's returns the tape's input", "dac-nn/src/faer/mod.rs", [(
        "    fn tape_output<'t>(&self, tape: &'t FaerTape<T>) -> &'t [T] {\n        &tape.output",
        "    fn tape_output<'t>(&self, tape: &'t FaerTape<T>) -> &'t [T] {\n        &tape.input",
    )]),
    ("input columns: one column through faer's matrix-vector path, whose order is the CPU's", NN_LAYER, [(
        "        if self.cols == 1 {",
        "        if self.cols == usize::MAX {",
    )]),
    ("input columns: the other members' gradients left out of the sum", "dac-nn/src/faer/ensemble.rs", [(
        "            for m in &tape.members[1..] {",
        "            for m in &tape.members[tape.members.len()..] {",
    )]),
    ("macs: a VJP's weight gradients are never counted", NN_MACS, [(
        "    if weights {\n        macs += all;\n    }",
        "    if weights {\n        macs += all - all;\n    }",
    )]),
    ("narrow: the dot product drops a row's leftover columns", NARROW, [(
        "        for (&x, &v) in row[body..].iter().zip(&w[body..]) {",
        "        for (&x, &v) in row[inner..].iter().zip(&w[inner..]) {",
    )]),
    ("narrow: the weight gradient skips the first column after the vector spans", NARROW, [(
        "    portable_weighted_row_sum(g, x, stride, du, done);",
        "    portable_weighted_row_sum(g, x, stride, du, (done + 1).min(g.len()));",
    )]),
    # Issue 27: the fused LayerNorm loops.
    ("fused LayerNorm VJP: scale gradient without the ReLU's mask", LAYERNORM, [(
        "            ds[j] += dy * x[j];",
        "            ds[j] += g[j] * x[j];",
    )]),
    ("fused bias and mean: the mean of the row before its bias", LAYERNORM, [(
        "            acc[j] += c[j];",
        "            acc[j] += c[j] - b[j];",
    )]),
    # Issue 37: the LayerNorm row sums in AVX2.
    ("vector LayerNorm variance: a fused multiply-add instead of the portable rounding", LAYERNORM, [(
        "                lo = _mm256_add_ps(lo, _mm256_mul_ps(d0, d0));",
        "                lo = _mm256_fmadd_ps(d0, d0, lo);",
    )]),
    ("vector bias and mean: the bias summed instead of the biased row", LAYERNORM, [(
        "                lo = _mm256_add_ps(lo, c0);",
        "                lo = _mm256_add_ps(lo, _mm256_loadu_ps(b));",
    )]),
    ("LayerNorm VJP's last step: the xhat term with the wrong sign", LAYERNORM, [(
        "        *d = r * (*d - m1 - xh * m2);",
        "        *d = r * (*d - m1 + xh * m2);",
    )]),
    # Issue 24: each algorithm's metrics its own.
    ("metrics: BRO's optimism written under DAC's name", METRICS, [(
        '                f("beta_o", Metric::Scalar(b.beta_o));',
        '                f("beta_ub", Metric::Scalar(b.beta_o));',
    )]),
    ("metrics: the optimistic step's KL weight not listed", METRICS, [(
        "            f(tau, Metric::Scalar(o.tau));\n",
        "",
    )]),
    ("metrics: BRO reports its KL weight as its optimism", BRO, [(
        "                beta_o: self.beta_o(),",
        "                beta_o: self.tau(),",
    )]),
    # The Python package (dac-py/tests/python through python_package.rs).
    ("make_vec: no reset on the step after an episode's end", PY_VEC, [(
        "            Autoreset::NextStep => self.needs_reset = self.ended,",
        "            Autoreset::NextStep => self.needs_reset = false,",
    )]),
    ("Agent.update: the batch's rewards dropped", PY_AGENT, [(
        '                    "reward" => &mut self.batch.reward,',
        '                    "reward" => &mut self.batch.mask,',
    )]),
    # Issue 38: a user's Gymnasium environment through the runner.
    ("user env: episodes reset without their seed", PY_USER_ENV, [(
        '        kwargs.set_item("seed", seed)?;',
        '        kwargs.set_item("seed", None::<u64>)?;',
    )]),
    ("user env: a NaN observation let through", PY_USER_ENV, [(
        "        if let Some(i) = values.iter().position(|x| !x.is_finite()) {",
        "        if let Some(i) = values.iter().position(|x| x.is_infinite()) {",
    )]),
    ("user env: the env's exception replaced by a RuntimeError", PY_USER_ENV, [(
        "    caught.lock().expect(\"not poisoned\").get_or_insert(err);\n    text",
        "    drop(err);\n    let _ = caught;\n    text",
    )]),
    ("make_vec: a seed list's entries all given the first seed", PY_VEC, [(
        "                slot.error = slot.env.reset(seeds[i], obs).err();",
        "                slot.error = slot.env.reset(seeds[0], obs).err();",
    )]),
    ("make_vec: automatic threads keep the slower way", PY_VEC, [(
        "                        < PARALLEL_MARGIN * median(std::mem::take(serial));",
        "                        > PARALLEL_MARGIN * median(std::mem::take(serial));",
    )]),
    ("make_vec: automatic threads never time again", PY_VEC, [(
        "                if *since == REPROBE_EVERY {",
        "                if *since == usize::MAX {",
    )]),
    ("user env: get_state never used for a mid-episode checkpoint", PY_USER_ENV, [(
        '        if !env.hasattr("get_state")? || !env.hasattr("set_state")? {',
        '        if true || !env.hasattr("set_state")? {',
    )]),
    ("user env: the mid-episode state not restored", PY_USER_ENV, [(
        '        self.env.bind(py).call_method1("set_state", (state,))?;',
        '        let _ = state;',
    )]),
    ("ReplayBuffer: terminated stored as its negation", PY_REPLAY, [(
        "                    done[i],",
        "                    !done[i],",
    )]),
    ("ReplayBuffer: a NaN entry stored", PY_REPLAY, [(
        "    if let Some(i) = values.iter().position(|x| !x.is_finite()) {",
        "    if let Some(i) = values.iter().position(|x| x.is_infinite()) {",
    )]),
    ("train: Ctrl-C never seen", PY_TRAIN, [(
        "        stop: Some(stop),",
        "        stop: { drop(stop); None::<StopHook> },",
    )]),
    # Issue 28: statistics you can publish and limits that hold.
    ("aggregate: a cut last line of eval.csv is parsed", AGGREGATE, [(
        '    if !bytes.is_empty() && !bytes.ends_with(b"\\n") {\n',
        "    if false {\n",
    )]),
    ("aggregate: a finished run lacking an evaluation counts", AGGREGATE, [(
        "    if let Some(gap) = due.iter().find(|s| kept_steps.binary_search(s).is_err()) {\n",
        "    if let Some(gap) = None::<&u64> {\n",
    )]),
    ("aggregate: a NaN or infinite return counts", AGGREGATE, [(
        "            if !v.is_finite() {\n                bail!(\n",
        "            if false {\n                bail!(\n",
    )]),
    ("aggregate: a copied run directory is one more seed", AGGREGATE, [(
        "    found.check_unique()?;\n",
        "",
    )]),
    ("aggregate: --beside keeps the arms' names (no second arm)", AGGREGATE, [(
        '            r.algo = format!("{} ({label})", r.algo);\n',
        "            let _ = label;\n",
    )]),
    ("aggregate: --beside's runs left out", CLI_ANALYSIS, [(
        "        found.add_beside(aggregate::find_runs(&dir, a.include_incomplete)?, &label)?;\n",
        "        let _ = (dir, label);\n",
    )]),
    ("side-by-side: a complete official run redone", SIDE_BY_SIDE, [(
        """official_done() { grep -qs '"exit_status": 0' "$1/official.json"; }\n""",
        "official_done() { false; }\n",
    )]),
    ("side-by-side: this project's DAC arm without the released preset", SIDE_BY_SIDE, [(
        "ours_preset() { case \"$1\" in DAC) echo released ;;",
        "ours_preset() { case \"$1\" in DAC) echo dac-plus ;;",
    )]),
    ("run.sh: BRO run at an action repeat its script does not have", RUN_SH, [(
        """    [ -z "$AR" ] || [ "$AR" = 1 ] || die "BRO's script has no action repeat (it is 1)"\n""",
        "",
    )]),
    ("time_update.py: a BRO checkout timed as DAC", TIME_UPDATE, [(
        '    marker = "jaxrl/bro" if bro else "jaxrl/agents/dac"\n',
        '    marker = "jaxrl"\n',
    )]),
    ("profile_update: the preset's table left out", PROFILE_UPDATE, [(
        "                dac_run::config::merge(&mut table, own);",
        "                let _ = own;",
    )]),
    ("aggregate: --normalizer 1e-320 accepted", AGGREGATE_SCORE, [(
        "(NORMALIZER_MIN..=NORMALIZER_MAX).contains(&n)",
        "n > 0.0",
    )]),
    ("plot: a cut curves.csv is drawn", AGGREGATE_WRITE, [(
        '        if !bytes.ends_with(b"\\n") {\n',
        "        if false {\n",
    )]),
    ("memory: the replay ring reserved whole is not checked", BUILD, [(
        "    if e.replay_reserved > m.ram + m.swap {\n",
        "    if false {\n",
    )]),
    ("memory: batch and evaluation left out of the estimate", BUILD, [(
        "        self.networks + self.replay + self.batch + self.eval\n",
        "        self.networks + self.replay\n",
    )]),
    ("memory: a sweep's workers are checked one cell at a time", BUILD, [(
        "    let k = workers.min(est.len());\n",
        "    let k = 1.min(est.len());\n",
    )]),
    ("threads: a count above the cores is not capped", THREADS, [(
        "                if n > cores {\n",
        "                if false {\n",
    )]),
    ("output: a full stdout is taken for a closed pipe", OUTPUT, [(
        "            State::Failed(e.to_string())\n",
        "            State::Closed\n",
    )]),
    ("sweep file: a key given twice keeps the last list", SWEEPFILE_AXES, [(
        "                if out.insert(key.clone(), v.clone()).is_some() {\n",
        "                if out.insert(key.clone(), v.clone()).is_some() && false {\n",
    )]),
    ("sweep file: a key in [base] and [axes] accepted", SWEEPFILE, [(
        "            if has_key(&raw.base, key) {\n",
        "            if false {\n",
    )]),
    ("sweep file: another algorithm's key accepted as an axis", SWEEPFILE_AXES, [(
        "        if let Some(arm) = arms.iter().find(|a| other_algo(&key, a.algo)) {\n",
        "        if let Some(arm) = arms.iter().find(|_| false) {\n",
    )]),
    ("slurm: an array above MaxArraySize written as is", SLURM, [(
        "    if top >= o.max_array_size {\n",
        "    if false {\n",
    )]),
    ("sweep: a cell locked by another worker counts as failed", SWEEP, [
        ("    } else if crate::run::lock::is_held(&c.dir) {\n",
         "                    } else if false {\n"),
        ("            Err(_) if crate::run::lock::is_held(&c.dir) => Outcome::RunningElsewhere,\n",
         ""),
    ]),
    ("integers: a seed above i64::MAX cast to a negative", CLI_ARGS, [(
        "        Err(_) => bail!(\n            \"invalid {flag} {x}; allowed: an integer from 0 to {}\",\n",
        "        Err(_) if true => Ok(Value::Integer(x as i64)),\n        Err(_) => bail!(\n            \"invalid {flag} {x}; allowed: an integer from 0 to {}\",\n",
    )]),
    ("train: a start on a full disk leaves its directory behind", RUN, [(
        "        if created {\n",
        "        if false {\n",
    )]),
    ("cli: argument errors exit 2 with several lines", CLI_MOD, [(
        "        Err(e) => return parse_error(e),\n",
        "        Err(e) => e.exit(),\n",
    )]),
    # Resets: where in the step, and whether they happen (reset_order.rs).
    ("reset before the step's updates (not the released order)", TRAINER, [
        ("        if reset && self.config.reset_timing == ResetTiming::BeforeUpdates {",
         "        if reset {"),
        ("        if reset && self.config.reset_timing == ResetTiming::AfterEvaluation {",
         "        if false {"),
    ]),
    ("reset after the step's updates skipped", TRAINER, [(
        "        if reset && self.config.reset_timing == ResetTiming::AfterEvaluation {\n"
        "            self.agent.reset(self.config.reset_init, self.step);\n"
        "        }\n",
        "",
    )]),
    ("BRO's reset timing ignored (resets after the evaluation)", TRAINER, [(
        "        if reset && self.config.reset_timing == ResetTiming::BeforeUpdates {",
        "        if false {",
    )]),
    # Issue 36: the released `reset()` re-runs the construction (resets.rs).
    ("rerun reset: BRO's noise stream runs on", BRO, [(
        "            self.rng = noise_rng(self.seed, NOISE_SALT);",
        "            self.rng = self.rng.clone();",
    )]),
    ("rerun reset: SAC's noise stream runs on", SAC, [(
        "        if init.rewinds_noise() {\n            self.rng = rng;\n        }",
        "        let _ = rng;",
    )]),
    ("rerun reset: DAC's noise stream runs on", DAC, [(
        "            self.rng = noise_rng(self.seed, NOISE_SALT);",
        "            self.rng = self.rng.clone();",
    )]),
    ("rerun reset: TD3's noise stream runs on", TD3, [(
        "            self.rng = noise_rng(self.seed, NOISE_SALT);",
        "            self.rng = self.rng.clone();",
    )]),
    ("rerun reset: RedQ's noise stream runs on", REDQ, [(
        "            self.rng = noise_rng(self.seed, NOISE_SALT);",
        "            self.rng = self.rng.clone();",
    )]),
    ("rerun reset: OAC's exploration stream runs on", OAC, [(
        "            self.rng = noise_rng(self.sac.seed, NOISE_SALT);",
        "            self.rng = self.rng.clone();",
    )]),
    ("released pi_o re-draw at multiples of 25k (one step early)", DAC, [(
        "                if step > 1 && (step - 1).is_multiple_of(*every) =>",
        "                if step.is_multiple_of(*every) =>",
    )]),
    # Issue 36: what a reset restores, in the whole agent state (reset_order.rs).
    ("reset leaves the trained temperature", SOFT_CORE, [(
        "        self.log_alpha = initial_log_alpha(&self.config);\n    }",
        "    }",
    )]),
    ("DAC's reset leaves beta_ub, tau and their Adam states", DAC, [(
        "        self.reset_adjusters();\n        self.init_rng = rng;",
        "        self.init_rng = rng;",
    )]),
    # Issue 36: BRO's scalar steps against the released temperature.py, written out (bro_update.rs).
    ("BRO: alpha stepped against the negated entropy", BRO, [(
        "        self.core.temperature_step(entropy);",
        "        self.core.temperature_step(-entropy);",
    )]),
    ("bounded adjusters: the derivative without tanh's (1 - t^2)", BOUNDED, [(
        "    value(p, lo, hi) * 0.5 * (hi - lo) * (1.0 - t * t)",
        "    value(p, lo, hi) * 0.5 * (hi - lo) * (1.0 - t * t * 0.0)",
    )]),
    # Issue 36: dac aggregate's default and the warnings of unreached settings.
    ("aggregate: --point final by default again", CLI_ANALYSIS, [(
        '    #[arg(long, value_enum, default_value = "max-average")]',
        '    #[arg(long, value_enum, default_value = "final")]',
    )]),
    ("unreached: the default metrics period warned on every short run", RUN_CONFIG, [(
        "        if self.metrics_every != DEFAULT_METRICS_EVERY\n            && self.metrics_every as u128 > self.gradient_steps()",
        "        if self.metrics_every as u128 > self.gradient_steps()",
    )]),
    # Issue 36: a sweep for mechanisms no mutation covered yet.
    ("BRO: pi_o trained at pi_c's full std (no 0.75)", BRO, [(
        "            B::Scalar::of(c.std_multiplier),",
        "            B::Scalar::one(),",
    )]),
    ("DAC: the KL weight never capped", DAC, [(
        "            B::Scalar::of(self.adjusters.tau().min(self.config.kl_weight_cap))",
        "            B::Scalar::of(self.adjusters.tau())",
    )]),
    ("SAC: target entropy +|A| / 2 (sign flipped)", SOFT_CORE, [(
        "            target_entropy: -config.target_entropy_per_dim * action_dim as f64,",
        "            target_entropy: config.target_entropy_per_dim * action_dim as f64,",
    )]),
    ("RedQ: the actor at the critic's pessimism, not actor_pessimism", REDQ, [(
        "            .actor_loss_grad_with(batch, self.config.actor_pessimism)",
        "            .actor_loss_grad_with(batch, self.config.common.pessimism)",
    )]),
    ("TD3: the targets' Polyak rate 1 (hard copies)", TD3, [(
        "            let rate = self.config.common.polyak;",
        "            let rate = 1.0;",
    )]),
    ("DAC: the adjusters fed the whole KL, not KL / |A|", DAC, [(
        "        ((weight * kl - upper).f64(), kl.f64() / dim as f64)",
        "        ((weight * kl - upper).f64(), kl.f64())",
    )]),
    ("trainer: a truncated episode stored as terminal", TRAINER, [(
        "            outcome.reward as f32,\n            outcome.terminated,",
        "            outcome.reward as f32,\n            outcome.done(),",
    )]),
    ("trainer: one uniform warm-up step more than initial_steps", TRAINER, [(
        "        if self.step < self.config.initial_steps {",
        "        if self.step <= self.config.initial_steps {",
    )]),
    ("quantiles: fractions i / n, not midpoints", QUANTILE, [(
        "        *t = T::of((2 * i + 1) as f64 / (2.0 * n));",
        "        *t = T::of((2 * i) as f64 / (2.0 * n));",
    )]),
    # Issue 36: each baseline's mechanism against an independent computation (baselines.rs, baselines_targets.rs).
    ("TD3 explores with noise around 0, not around mu(s)", TD3, [(
        "            *a = (*a as f64 + eps).clamp(-1.0, 1.0) as f32;",
        "            *a = eps.clamp(-1.0, 1.0) as f32;",
    )]),
    ("OAC shifts down the upper bound's gradient", OAC, [(
        "            self.shifted_mean[i] = self.mean[i] + scale * s2 * self.grad[i];",
        "            self.shifted_mean[i] = self.mean[i] - scale * s2 * self.grad[i];",
    )]),
    ("OAC shifts along the gradient scaled by std, not by Sigma", OAC, [(
        "            self.shifted_mean[i] = self.mean[i] + scale * s2 * self.grad[i];",
        "            self.shifted_mean[i] = self.mean[i] + scale * self.std[i] * self.grad[i];",
    )]),
    ("RedQ's target takes the mean of its pair, not the minimum", SOFT_CORE, [(
        "                pessimism: B::Scalar::of(c.pessimism),",
        "                pessimism: B::Scalar::of(if subset.is_some() { 0.0 } else { c.pessimism }),",
    )]),
    # Presets (dac-run's preset tests; tests/preset_defaults.rs).
    ("dac-plus: a reset every 250k to 2.75M", PRESETS_DAC, [(
        '               2000000, 2500000]\\nreset_init = \\"rerun\\"\\n\\\n               [dac]\\ncopy_schedule = { kind = \\"every\\"',
        '               1750000, 2000000, 2250000, 2500000, 2750000]\\nreset_init = \\"rerun\\"\\n\\\n               [dac]\\ncopy_schedule = { kind = \\"every\\"',
    )]),
    ("released: the default 1M replay buffer", PRESETS_DAC, [(
        'script\'s reset list",\n        toml: &[\n            "[trainer]\\ntotal_steps = 3000000\\ninitial_steps = 25000\\nreplay_ratio = 15\\n\\\n               replay_capacity = 3000000\\n\\\n',
        'script\'s reset list",\n        toml: &[\n            "[trainer]\\ntotal_steps = 3000000\\ninitial_steps = 25000\\nreplay_ratio = 15\\n\\\n',
    )]),
    # Defaults against Table 1 and BRO's code (defaults.rs).
    ("TD3: exploration sigma 0.1 (TD3's code, not Table 1)", TD3_CONFIG, [(
        "            exploration_std: 0.5,", "            exploration_std: 0.1,")]),
    ("OAC: beta_UB 4.66 (OAC's script, not Table 1)", OAC_CONFIG, [(
        "            optimism: 4.36,", "            optimism: 4.66,")]),
    ("RedQ: subset of 3", REDQ_CONFIG, [(
        "            target_subset: 2,", "            target_subset: 3,")]),
    ("bandit: learning rate 0.01", BANDIT, [(
        "            learning_rate: 0.1,", "            learning_rate: 0.01,")]),
    ("alpha's Adam beta1 0.5 for every algorithm", CONFIG, [(
        "            temperature_beta1: 0.9,", "            temperature_beta1: 0.5,")]),
    ("BRO: kappa 0.5", BRO_CONFIG, [(
        "            kappa: 1.0,", "            kappa: 0.5,")]),
    # Mechanisms (baselines.rs, baselines_targets.rs).
    ("TD3: exploration noise of TD3's 0.1 whatever the config", TD3, [(
        "        let sd = self.config.exploration_std;", "        let sd = 0.1;")]),
    ("TD3: no target-policy smoothing", TD3, [(
        "            *a = (mu + (sd * n).max(-clip).min(clip)).max(-one).min(one);",
        "            *a = (mu + (sd * n).max(-clip).min(clip) * B::Scalar::zero()).max(-one).min(one);",
    )]),
    ("TD3: smoothing noise drawn once, reused by every update", TD3, [(
        "        fill_noise(&mut self.rng, &mut self.noise);\n        let (critic_loss",
        "        if self.updates == 1 {\n            fill_noise(&mut self.rng, &mut self.noise);\n        }\n        let (critic_loss",
    )]),
    ("TD3: no policy delay (actor every step)", TD3, [(
        "        let actor_step = self.updates.is_multiple_of(self.config.policy_delay as u64);",
        "        let actor_step = true;",
    )]),
    ("TD3: policy delay fixed at 2", TD3, [(
        "        let actor_step = self.updates.is_multiple_of(self.config.policy_delay as u64);",
        "        let actor_step = self.updates.is_multiple_of(2);",
    )]),
    ("OAC: explore around the unshifted mean", OAC, [(
        "action.iter_mut().zip(&self.shifted_mean).zip(&self.std)",
        "action.iter_mut().zip(&self.mean).zip(&self.std)",
    )]),
    ("OAC: shift of length delta (the released code's rule) by default", OAC_CONFIG, [(
        "            OacShift::Sqrt2Delta => (2.0 * self.kl_bound).sqrt(),",
        "            OacShift::Sqrt2Delta => self.kl_bound,",
    )]),
    ("bandit: no decay of the played arm", BANDIT, [(
        "        *w *= self.config.decay;\n", "")]),
    ("bandit: no exp(w) normalisation", BANDIT, [(
        "        *w += self.config.learning_rate * f_hat / w.exp().max(1e-4);",
        "        *w += self.config.learning_rate * f_hat;",
    )]),
    ("ND-TOP: the episode's arm never reaches the learner", TD3, [(
        "            b.update(episode_return);\n            self.beta = b.beta();",
        "            b.update(episode_return);",
    )]),
    ("ND-TOP: the actor's bound at the fixed pessimism", TD3, [(
        "                B::Scalar::of(self.beta),\n                -B::Scalar::one(),",
        "                B::Scalar::of(self.config.common.pessimism),\n                -B::Scalar::one(),",
    )]),
    ("RedQ: one subset for every update", REDQ, [(
        "        self.draw_subset();\n", "        if self.updates == 1 {\n            self.draw_subset();\n        }\n")]),
    ("RedQ: the target over all members, not the subset", REDQ, [(
        "critic_loss_grad_over(batch, Some(&subset[..m]))",
        "critic_loss_grad_over(batch, Some(&subset[..]))",
    )]),
    ("RedQ: actor every gradient step whatever actor_every", REDQ, [(
        "        if self.updates.is_multiple_of(self.config.actor_every as u64) {",
        "        if true {",
    )]),
    ("BRO: pi_o's step before pi_c's", BRO, [
        ("        self.core.actor.model.step(&self.core.backend);\n"
         "        fill_noise(&mut self.rng, &mut self.optimistic_noise);",
         "        fill_noise(&mut self.rng, &mut self.optimistic_noise);"),
        ("        self.optimistic.model.step(&self.core.backend);\n"
         "        self.core.temperature_step(entropy);",
         "        self.optimistic.model.step(&self.core.backend);\n"
         "        self.core.actor.model.step(&self.core.backend);\n"
         "        self.core.temperature_step(entropy);"),
    ]),
    ("BRO: KL without its 1/2", BRO, [(
        "let term = half * s * s * inv_var;", "let term = s * s * inv_var;")]),
    ("BRO: explore without the shift", SHIFT, [(
        "            let u = mean_c[i] + out[i] + multiplier * std_c[i] * noise[i];\n"
        "            *a = u.tanh().f32().clamp(-1.0, 1.0);",
        "            let u = mean_c[i] + out[i] * B::Scalar::zero() + multiplier * std_c[i] * noise[i];\n"
        "            *a = u.tanh().f32().clamp(-1.0, 1.0);",
    )]),
    ("plot: the palette cycles after six colours", PLOT, [(
        "    C[i % C.len()]\n",
        "    C[i % 6]\n",
    )]),
    ("plot: an arm beside its base drawn solid", PLOT, [(
        "            Some(b) => (colour(own[b].unwrap_or(b)), true),\n",
        "            Some(b) => (colour(own[b].unwrap_or(b)), false),\n",
    )]),
    ("plot: an arm beside its base in a colour of its own", PLOT, [(
        "        if base_of(a).is_none() {\n            own[i] = Some(next);",
        "        if true {\n            own[i] = Some(next);",
    )]),
    ("aggregate: --env-steps ignores the action repeat", AGGREGATE, [(
        "steps: self.steps.iter().map(|s| s * self.action_repeat).collect(),",
        "steps: self.steps.clone(),",
    )]),
    ("threads: sweep workers do not share the cores", SWEEP, [(
        "    crate::config::share_cores(workers.min(cells.len().max(1)));\n",
        "",
    )]),
    ("threads: every thread takes the first weight-gradient rows (MLP and BroNet)", NN_LAYER, [(
        "rm(x, batch, fi).subcols(i.start, i.len()),",
        "rm(x, batch, fi).subcols(0, i.len()),",
    )]),
    ("threads: BroNet's residual read from the first rows on every thread", BRONET, [(
        "let skip = unsafe { mv.act[l - 2].rows(fo, r.clone()) };",
        "let skip = unsafe { mv.act[l - 2].rows(fo, 0..n) };",
    )]),
    ("threads: LayerNorm chunk partials not cleared", NN_LAYER, [(
        "            part.fill(T::zero());\n",
        "",
    )]),
    ("threads: one thread's rows of dx skipped", NN_MLP, [(
        "        let dx = unsafe { next.rows_mut(fi, r.clone()) };\n        input_product(dx, du_own, w);",
        "        let dx = unsafe { next.rows_mut(fi, r.clone()) };\n        if team.id == 0 { input_product(dx, du_own, w); }",
    )]),
    ("BRO: quantile loss averaged over the batch only", QUANTILE, [(
        "let inv = T::one() / (T::of((batch * n) as f64) * kappa);",
        "let inv = T::one() / (T::of(batch as f64) * kappa);",
    )]),
    ("BRO: pessimistic (min-like) quantile target", QUANTILE, [(
        "y[b * n + j] = r + scale * (mean + beta * std - ent);",
        "y[b * n + j] = r + scale * (mean - std - ent);",
    )]),
    ("BRO: wrong sign in the optimism adjuster", BOUNDED, [(
        "    derivative(p, lo, hi) * (kl_per_dim - target)\n",
        "    -derivative(p, lo, hi) * (kl_per_dim - target)\n",
    )]),
    ("AdamW without its decay", OPTIM, [(
        "params[i] = p - (step * mi / (vi.sqrt() + eps_hat) + decay * p);",
        "params[i] = p - (step * mi / (vi.sqrt() + eps_hat));",
    )]),
    ("flip the KL direction (KL(N_c || N_o))", LOSSES_KL, [(
        "let term = (lc - lo) + half * ratio + half * dm * dm * inv_var_c - half;",
        "let term = (lo - lc) + half / ratio + half * dm * dm * (-T::of(2.0) * lo).exp() - half;",
    )]),
    ("drop the beta_ub barrier", LOSSES_ADJUSTERS, [(
        "if shifted - 1.0 < OPTIMISM_FLOOR {",
        "if shifted - 1.0 < OPTIMISM_FLOOR && false {",
    )]),
    ("mean instead of min in the TD target", LOSSES_CRITIC, [(
        "let q_lb = mean + pessimism * std;",
        "let q_lb = mean;",
    )]),
    ("wrong sign in the tau adjuster", LOSSES_ADJUSTERS, [(
        "let l = -log_tau.exp() * (kl_per_dim - target_kl);",
        "let l = log_tau.exp() * (kl_per_dim - target_kl);",
    )]),
    ("swap pi_c for pi_o in the TD target", DAC, [(
        "let (critic_loss, q_mean, q_spread) = self.core.critic_loss_grad(batch);",
        "std::mem::swap(&mut self.core.actor, &mut self.optimistic);\n"
        "        let (critic_loss, q_mean, q_spread) = self.core.critic_loss_grad(batch);\n"
        "        std::mem::swap(&mut self.core.actor, &mut self.optimistic);",
    )]),
    ("skip the Polyak step", DAC, [(
        ".update_target(&self.core.backend, self.config.common.polyak);",
        ".members();",
    )]),
    ("copy pi_o into pi_c", DAC, [(
        "            &self.core.actor.model.params,\n"
        "            &mut self.optimistic.model.params,",
        "            &self.optimistic.model.params,\n"
        "            &mut self.core.actor.model.params,",
    )]),
    ("skip the Adam reset on copy", DAC, [(
        "        self.optimistic.model.reset_optimizer(b);\n"
        "        self.reset_adjusters();\n"
        "    }\n\n    /// The released code's variant",
        "        self.reset_adjusters();\n"
        "    }\n\n    /// The released code's variant",
    )]),
    ("keep beta_ub and tau on copy", DAC, [(
        "        self.optimistic.model.reset_optimizer(b);\n"
        "        self.reset_adjusters();\n"
        "    }\n\n    /// The released code's variant",
        "        self.optimistic.model.reset_optimizer(b);\n"
        "    }\n\n    /// The released code's variant",
    )]),
    ("f_sigma on the wrong actor in eq. 7", DAC, [(
        "        core.actor\n"
        "            .forward(b, &batch.obs, &core.noise, B::Scalar::one());\n"
        "        self.optimistic\n"
        "            .forward(b, &batch.obs, &core.noise, B::Scalar::of(c.std_multiplier));",
        "        core.actor\n"
        "            .forward(b, &batch.obs, &core.noise, B::Scalar::of(c.std_multiplier));\n"
        "        self.optimistic\n"
        "            .forward(b, &batch.obs, &core.noise, B::Scalar::one());",
    )]),
    ("explore without f_sigma", DAC, [(
        "let f_sigma = B::Scalar::of(self.config.std_multiplier);",
        "let f_sigma = B::Scalar::one();",
    )]),
    ("explore with pi_c", DAC, [(
        "            &mut self.optimistic\n        };",
        "            &mut self.core.actor\n        };",
    )]),
    ("-pi: explore with pi_o", DAC, [(
        "            &mut self.core.actor\n        } else {",
        "            &mut self.optimistic\n        } else {",
    )]),
    ("-pi: Q_lb in the single actor's loss", DAC, [(
        "return self.core.actor_loss_grad_with(batch, self.beta_ub());",
        "return self.core.actor_loss_grad(batch);",
    )]),
    ("+Det: soft TD target", DAC, [(
        "core.deterministic_target = config.deterministic_conservative;",
        "",
    )]),
    ("+KL: penalty left out of pi_c's loss", SOFT_CORE, [(
        "            penalty = a.weight * kl;",
        "            penalty = a.weight * kl * B::Scalar::zero();",
    )]),
    ("+KL: wrong sign of d KL / d mean_c", LOSSES_KL, [(
        "grad_mean_c[n] = -weight * dm * inv_var_c / bt;",
        "grad_mean_c[n] = weight * dm * inv_var_c / bt;",
    )]),
    ("evaluate with pi_o", DAC, [(
        "        c.actor\n"
        "            .act(&c.backend, obs, &self.act_noise, B::Scalar::zero(), action);",
        "        self.optimistic\n"
        "            .act(&c.backend, obs, &self.act_noise, B::Scalar::zero(), action);",
    )]),
    ("KL against pi_c before its update", DAC, [
        ("        self.core.actor.model.step(&self.core.backend);\n", ""),
        ("        self.optimistic.model.step(&self.core.backend);\n",
         "        self.optimistic.model.step(&self.core.backend);\n"
         "        self.core.actor.model.step(&self.core.backend);\n"),
    ]),
    ("copy after the step's updates", TRAINER, [
        ("        self.agent.on_agent_step(self.step);\n        if self.step > self.config.initial_steps {",
         "        if self.step > self.config.initial_steps {"),
        ("        observer.on_step(self.step);",
         "        self.agent.on_agent_step(self.step);\n        observer.on_step(self.step);"),
    ]),
    ("NaN clamped to 40 in the head kernels", FAST, [(
        "if ax > 40.0 { 40.0 } else { ax }",
        "ax.min(40.0)",
    )]),
    ("render: GL rows not flipped (bottom row first)", RENDER, [(
        "let src = (self.height - 1 - y) * row;",
        "let src = y * row;",
    )]),
    ("render: only the static geoms drawn", RENDER, [(
        "                mr::MJ_CAT_ALL,",
        "                1,",
    )]),
    ("render: free camera for every camera", RENDER, [(
        "cam.type_ = mr::MJ_CAMERA_FIXED;",
        "cam.type_ = mr::MJ_CAMERA_FREE;",
    )]),
    ("dac render: frame time without the action repeat", CLI_RENDER, [(
        "Ok((env, control_dt * config.action_repeat as f64))",
        "Ok((env, control_dt))",
    )]),
    ("video-every: the videos use the training seed, not the evaluation env's", RUN, [(
        "            seed: self.config.trainer.seed.wrapping_add(1),\n",
        "            seed: self.config.trainer.seed,\n",
    )]),
    ("video-every: a video one step after its period", RUN, [(
        "if video > 0 && step.is_multiple_of(video) {",
        "if video > 0 && step % video == 1 {",
    )]),
    ("dac render: MP4 at ffmpeg's default frame rate", CLI_RENDER, [(
        '.args(["-framerate", &format!("{}", 1.0 / frame_seconds)])',
        "",
    )]),
    ("dac render: GIF keeps the changed pixels instead", CLI_RENDER, [(
        ".map(|(&i, &was)| if i == was { KEEP } else { i })",
        ".map(|(&i, &was)| if i == was { i } else { KEEP })",
    )]),
    ("gl: missing-library error without the package", GL, [(
        "                kind.packages(),",
        "                \"the GL packages\",",
    )]),
    # Issue 35: CrossQ against the authors' code (crossq_official.rs) and
    # the batch renormalisation's own checks.
    ("CrossQ: the joint batch's next half with the replayed action", CROSSQ, [(
        "                self.joint[next + od + k] = self.sample.action[j * ad + k];",
        "                self.joint[next + od + k] = B::Scalar::of_f32(batch.action[j * ad + k]);",
    )]),
    ("CrossQ: the actor's loss through the critics' batch statistics", CROSSQ, [(
        "            net.forward(b, pass, &self.joint, n, Stats::Running);\n            q.clear();",
        "            net.forward(b, pass, &self.joint, n, Stats::Train);\n            q.clear();",
    )]),
    ("CrossQ: a' from the actor's batch statistics", CROSSQ, [(
        "            .forward(b, &mut self.actor_pass, &self.obs, n, Stats::Running);",
        "            .forward(b, &mut self.actor_pass, &self.obs, n, Stats::Train);",
    )]),
    ("CrossQ: the actor stepped every update", CROSSQ, [(
        "        if self.updates.is_multiple_of(self.config.policy_delay as u64) {",
        "        if true {",
    )]),
    ("CrossQ: acting through a one-row batch's statistics", CROSSQ, [(
        "            &self.obs,\n            1,\n            Stats::Running,",
        "            &self.obs,\n            1,\n            Stats::Train,",
    )]),
    ("dac-crossq: explores with pi_c", CROSSQ_OPT_MOD, [(
        "        let Some(o) = &mut self.optimistic else {\n            return self.act_with(obs, B::Scalar::one(), action);\n        };",
        "        let Some(o) = &mut self.optimistic else {\n            return self.act_with(obs, B::Scalar::one(), action);\n        };\n        let f = o.core.f_sigma();\n        return self.act_with(obs, f, action);",
    )]),
    # pi_o's KL term and adjusters, shared by dac-crossq and dac-simbav2
    # (optimistic_core.rs): both agents' tests run.
    ("dac on crossq and simbav2: no KL gradient into pi_o", OPT_CORE, [(
        "                mean: Some(&self.kl_grad_mean),\n                log_std: Some(&self.kl_grad_log_std),",
        "                mean: None,\n                log_std: None,",
    )]),
    ("dac on crossq and simbav2: the adjusters stepped against the negated KL", OPT_CORE, [(
        "        self.adjusters.step(kl_per_dim);",
        "        self.adjusters.step(-kl_per_dim);",
    )]),
    ("dac-crossq: the KL anchor from pi_c's running statistics", CROSSQ_OPT, [(
        "            .forward(b, &mut self.actor_pass, &self.obs, n, Stats::Batch);",
        "            .forward(b, &mut self.actor_pass, &self.obs, n, Stats::Running);",
    )]),
    # SimbaV2 against the authors' code (simbav2_official.rs).
    ("SimbaV2: weights left off the sphere after a step", HYPER, [(
        "            m.normalize_weight_columns(backend, &mut self.scratch);",
        "",
    )]),
    ("categorical projection: the upper share one bin up", CATEGORICAL, [(
        "            t[ui] += p[i] * (b - l);",
        "            t[(ui + 1).min(bins - 1)] += p[i] * (b - l);",
    )]),
    ("SimbaV2: a constant learning rate", SIMBAV2_CONFIG, [(
        "        let frac = 1.0 - count.min(steps) as f64 / steps as f64;",
        "        let frac = 1.0 - 0.0 * count.min(steps) as f64 / steps as f64;",
    )]),
    ("SimbaV2: the TD target from the critic, not its target", SIMBAV2, [(
        "        self.target.forward(b, &mut self.target_pass, input, n);",
        "        self.net.forward(b, &mut self.target_pass, input, n);",
    )]),
    ("SimbaV2: the larger member's distribution in the target", SIMBAV2, [(
        "            [a, b] if b.value[row] < a.value[row] => 1,",
        "            [a, b] if b.value[row] > a.value[row] => 1,",
    )]),
    ("dac-simbav2: explores with pi_c", SIMBAV2, [(
        "        o.net.forward(&self.backend, &mut o.act_pass, &self.obs, 1);",
        "        self.actor.forward(&self.backend, &mut o.act_pass, &self.obs, 1);",
    )]),
    # The normalisers (normalize.rs).
    ("normalizer: a transition enters the statistics at once", NORMALIZE, [(
        "        self.pending = Some(p);",
        "        self.apply(&p);\n        self.pending = Some(p);",
    )]),
    ("normalizer: the return runs on across a done", NORMALIZE, [(
        "            let keep = if p.done { 0.0 } else { self.config.discount };",
        "            let keep = self.config.discount;",
    )]),
    ("normalizer: the held transition not restored", NORMALIZE, [(
        "        self.pending = (s[8] != 0.0).then(|| Pending {",
        "        self.pending = (s[8] != 0.0 && false).then(|| Pending {",
    )]),
    ("normalizer: the minibatch's rewards unscaled", NORMALIZE, [(
        "                .map(|&r| (f64::from(r) / divisor) as f32),",
        "                .map(|&r| r),",
    )]),
    ("batch renorm: renormalises one pass early", BRN, [(
        "        self.steps >= self.hyper.warmup",
        "        self.steps + 1 >= self.hyper.warmup",
    )]),
    ("batch renorm: r unclipped", BRN, [(
        "                let r = clip(",
        "                let r = (|x: T, _: T, _: T| x)(",
    )]),
    ("batch renorm: running variance moves by the wrong weight", BRN, [(
        "            self.running_var[j] = p * self.running_var[j] + (T::one() - p) * var;",
        "            self.running_var[j] = (T::one() - p) * self.running_var[j] + p * var;",
    )]),
    ("batch renorm: no gradient through the batch variance", BRN, [(
        "            let d_mu2 = d_var * tape.clamp[j];",
        "            let d_mu2 = d_var * tape.clamp[j] * T::zero();",
    )]),
    ("simbav2 projection: the column norm not rooted", "dac-core/src/nets/model.rs", [(
        "            let norm = sq.sqrt();\n            *sq = if norm > eps { norm } else { eps };",
        "            let norm = *sq;\n            *sq = if norm > eps { norm } else { eps };",
    )]),
    ("simbav2 projection: no floor under a zero column's norm", "dac-core/src/nets/model.rs", [(
        "            *sq = if norm > eps { norm } else { eps };",
        "            *sq = norm;",
    )]),
    ("parameter count: LayerNorm's shift left out", "dac-core/src/backend.rs", [(
        "                per_member += 2 * fan_out;",
        "                per_member += fan_out;",
    )]),
    ("no-alloc: the parameter count through the tensor list", "dac-core/src/backend.rs", [(
        "        let mut fan_in = self.input;\n        let mut per_member = 0;",
        "        if self.ensemble > 0 {\n            return self.tensors().iter().map(TensorInfo::len).sum();\n        }\n        let mut fan_in = self.input;\n        let mut per_member = 0;",
    )]),
    ("no-alloc: the faer layout lists its tensors on every copy", "dac-nn/src/faer/layout.rs", [(
        "        for &(c, i, n) in &self.blocks {",
        "        for &(c, i, n) in &blocks(&self.spec, self.per_member, &self.layers) {",
    )]),
    ("no-alloc: CrossQ's optimistic step cloned into its metrics", CROSSQ, [(
        "                    self.optimistic_step\n                        .copied_into(self.metrics.take_kl_buffer()),",
        "                    self.optimistic_step.clone(),",
    )]),
    ("batch-renorm net: the ReLU's gradient let through", BRN_NET, [(
        "                    if h <= B::Scalar::zero() {",
        "                    if h < B::Scalar::zero() {",
    )]),
]


def run_tests(cmd=TEST_CMD):
    """Runs a subset; returns (returncode, failed test names)."""
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    out = proc.stdout + proc.stderr
    failed = sorted(set(re.findall(r"^test (\S+) \.\.\. FAILED", out, re.M)))
    if proc.returncode != 0 and not failed:
        # A compile error: show it, it means the mutation text is broken.
        tail = "\n".join(out.splitlines()[-30:])
        failed = ["<did not compile>\n" + tail]
    return proc.returncode, failed


def apply(path, edits):
    """Writes the mutated source; returns (path, original text)."""
    original, text = mutated_text(path, edits)
    full = os.path.join(ROOT, path)
    with open(full, "w") as f:
        f.write(text)
    return full, original


def mutated_text(path, edits):
    """The source of `path` with `edits` applied, in memory; exits if an
    edit's text is not in the source exactly once."""
    with open(os.path.join(ROOT, path)) as f:
        original = f.read()
    text = original
    for old, new in edits:
        count = text.count(old)
        if count != 1:
            raise SystemExit(
                f"mutation no longer applies: {count} matches in {path} for:\n{old}")
        text = text.replace(old, new)
    return original, text


def check_only(todo):
    """Verifies each mutation in memory: no file is written."""
    for name, path, edits in todo:
        original, mutated = mutated_text(path, edits)
        if mutated == original:
            raise SystemExit(f"mutation changes nothing: {name}")
        print(f"[applies] {name}")
    print(f"{len(todo)} mutations apply")


def main():
    # SIGTERM (pkill, a CI timeout) unwinds like Ctrl-C, through the
    # `finally` that restores the source.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    args = sys.argv[1:]
    check = "--check" in args
    wanted = [a for a in args if a != "--check"]
    todo = [m for m in MUTATIONS if not wanted or any(w in m[0] for w in wanted)]
    if not todo:
        raise SystemExit(f"no mutation matches {wanted}")
    if check:
        return check_only(todo)
    for cmd in sorted({tuple(test_cmd(m[1], m[0])) for m in todo}):
        print(f"baseline: {' '.join(cmd)}", flush=True)
        code, failed = run_tests(list(cmd))
        if code != 0:
            raise SystemExit(f"baseline is red, fix it first: {failed}")
    survivors, start = [], time.time()
    for name, path, edits in todo:
        t0 = time.time()
        full, original = apply(path, edits)
        try:
            code, failed = run_tests(test_cmd(path, name))
        finally:
            with open(full, "w") as f:
                f.write(original)
        caught = code != 0
        status = "caught" if caught else "SURVIVED"
        print(f"[{status}] {name} ({time.time() - t0:.0f} s)", flush=True)
        for t in failed:
            print(f"    {t}")
        if not caught:
            survivors.append(name)
    # Leave the tree built from the real sources.
    for cmd in sorted({tuple(test_cmd(m[1], m[0])) for m in todo}):
        subprocess.run(list(cmd) + ["--no-run"], cwd=ROOT, capture_output=True)
    print(f"{len(todo) - len(survivors)}/{len(todo)} mutations caught "
          f"in {time.time() - start:.0f} s")
    if survivors:
        raise SystemExit("survived: " + "; ".join(survivors))


if __name__ == "__main__":
    main()
