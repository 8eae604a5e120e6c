//! The floor an update is measured against, and the updates against it
//! (docs/performance.md, "The floor"). Prints, on one thread:
//!
//! 1. this core's peak f32 FMA throughput on each vector unit it has (AVX-512
//!    and AVX2), over several counts of independent accumulator chains;
//! 2. the products' rate at the shapes the updates multiply (every layer's
//!    `x W`, `du W^T` and `x^T du` at batch 256 and 128 and in blocks of
//!    64 and 32 rows, BRO's 512-wide
//!    layers and 100-quantile head), by faer's GEMM and by the backend's own
//!    choice (faer or a narrow kernel), through the backend's row-major
//!    views, against the 256^3 GEMM and the FMA peak;
//! 3. the hidden layer's products, the critic's input layer and the heads
//!    with their operands in cache, out of L2 (rotating over copies that
//!    together fill 16 MiB, about an update's working set) and out of the
//!    last-level cache (96 MiB), as they are inside an update whose other
//!    passes evict them;
//! 4. every registered algorithm's update (its registry defaults; FLOPs
//!    counted by the backend) at cheetah-run and humanoid sizes,
//!    timed in rounds interleaved with the 256^3 GEMM so that a change of
//!    the host's load hits both alike: each update's median time, its rate
//!    as a fraction of that round's GEMM rate (median over rounds) and of
//!    the FMA peak, and the targets of docs/performance.md;
//! 5. every update again beside a copy of itself that updates without pause
//!    on another core (how several seeds share a machine: private L1 and L2,
//!    a shared last-level cache and memory): its fraction of the 256^3 GEMM
//!    rate of section 4 beside the copy, and the updates per second of the
//!    two together over one run's alone;
//! 6. where each update's time goes, with the backend's product clock on
//!    (`dac_nn::probe::time_products`): the share of the update's time
//!    inside its layers' products (faer's GEMM with its packing, and the
//!    narrow kernels), the products' rate there as a fraction of the 256^3
//!    GEMM rate (the update's fraction if the work outside the products
//!    took no time: the bound the products set), and the time outside.
//!
//! Run it on a quiet machine: `cargo bench --bench floor` (or `-- --quick`).

mod common;

use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};
use std::time::Instant;

use common::*;
use dac_core::Agent;
use dac_nn::Faer;
use dac_nn::probe::{self, GemmKind, LayerGemm, VectorUnit, fma_peak, fma_rate};
use dac_run::Algo;
use dac_run::backend::AnyBackend;

/// `(label, rows, fan_in, fan_out)` of the layers the updates multiply.
const SHAPES: [(&str, usize, usize, usize); 16] = [
    ("reference 256^3", 256, 256, 256),
    ("hidden, batch 128", 128, 256, 256),
    // Row blocks of a hidden layer: what a pass in blocks of rows through
    // faer's GEMM would multiply (docs/performance.md).
    ("hidden, 64-row block", 64, 256, 256),
    ("hidden, 32-row block", 32, 256, 256),
    ("critic input, cheetah (17+6)", 256, 23, 256),
    ("critic input, humanoid (67+21)", 256, 88, 256),
    ("actor input, cheetah", 256, 17, 256),
    ("actor input, humanoid", 256, 67, 256),
    ("critic head", 256, 256, 1),
    ("actor head, cheetah (2x6)", 256, 256, 12),
    ("actor head, humanoid (2x21)", 256, 256, 42),
    ("TD3 actor head, cheetah", 256, 256, 6),
    ("BRO critic input, cheetah", 128, 23, 512),
    ("BRO critic hidden 512", 128, 512, 512),
    ("BRO quantile head (100)", 128, 512, 100),
    ("BRO actor hidden 256", 128, 256, 256),
];

/// Bytes the "past L2" rows rotate over: about one DAC update's working
/// set (docs/performance.md), more than a core's L2, within a last-level
/// cache of 32 MiB.
const PAST_L2: usize = 16 << 20;

/// Bytes the "past L3" rows rotate over: more than the last-level cache.
const PAST_L3: usize = 96 << 20;

/// `(label, rows, fan_in, fan_out, product)` timed in and out of cache.
const COLD_SHAPES: [(&str, usize, usize, usize, GemmKind); 8] = [
    ("hidden", 256, 256, 256, GemmKind::Forward),
    ("hidden", 256, 256, 256, GemmKind::InputGrad),
    ("hidden", 256, 256, 256, GemmKind::WeightGrad),
    ("critic input, cheetah", 256, 23, 256, GemmKind::Forward),
    ("critic head", 256, 256, 1, GemmKind::Forward),
    ("critic head", 256, 256, 1, GemmKind::InputGrad),
    ("critic head", 256, 256, 1, GemmKind::WeightGrad),
    ("actor head, cheetah", 256, 256, 12, GemmKind::InputGrad),
];

/// Updates per second of two runs side by side over one run's alone that
/// the project targets (docs/performance.md).
const BESIDE_TARGET: f64 = 1.9;

/// The update targets (fraction of the 256^3 GEMM rate, one thread).
fn target(algo: &str) -> f64 {
    match algo {
        "dac" => 0.85,
        "bro" => 0.80,
        _ => 0.90,
    }
}

/// The median; of an even count, the mean of the middle two (not the upper
/// one, which would pick the slower time and the better fraction of two).
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n.is_multiple_of(2) {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    } else {
        v[n / 2]
    }
}

struct Case {
    name: String,
    algo: Algo,
    obs: usize,
    act: usize,
    flops: u64,
    agent: Box<dyn Agent>,
    batch: dac_core::replay::Batch,
    ms: Vec<f64>,
    of_gemm: Vec<f64>,
}

fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    for (size, obs, act) in SIZES {
        for &algo in algorithms() {
            let make = |backend| agent(backend, obs, act, algo);
            let agent = make(AnyBackend::Faer(Faer::<f32>::new(1)));
            out.push(Case {
                name: format!("{} update, {size}", algo.name()),
                algo,
                obs,
                act,
                flops: update_flops(make, obs, act),
                batch: random_batch_of(agent.batch_size(), obs, act),
                agent,
                ms: Vec::new(),
                of_gemm: Vec::new(),
            });
        }
    }
    out
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let (seconds, reps) = if quick { (0.005, 1) } else { (0.2, 5) };
    println!("cpu: {}", cpu_model());
    let (peak, widest) = peak_section(seconds, reps);
    let mut reference = LayerGemm::new(GemmKind::Forward, 256, 256, 256);
    products_section(seconds, reps, peak, &mut reference);
    cache_section(seconds, reps);
    let mut cases = updates_section(quick, seconds, peak, &mut reference, widest);
    beside_section(quick, &mut cases, &mut reference);
    time_split_section(quick, &mut cases, &mut reference);
}

/// Section 1: each vector unit's FMA peak. Returns the widest unit's best
/// rate (the floor) and that unit with its best chain count.
fn peak_section(seconds: f64, reps: usize) -> (f64, Option<(VectorUnit, usize)>) {
    println!("\n## Peak f32 FMA throughput, one thread (GFLOP/s, 2 per FMA lane)\n");
    println!("| unit | lanes | chains: GFLOP/s | best |");
    println!("|---|---|---|---|");
    let mut peak = None;
    let mut widest = None;
    for unit in VectorUnit::available() {
        let p = fma_peak(unit, seconds, reps).expect("the unit was detected");
        let row: Vec<String> = p
            .per_chains
            .iter()
            .map(|(c, g)| format!("{c}: {g:.1}"))
            .collect();
        let (chains, best) = p.best();
        println!(
            "| {} | {} | {} | **{best:.1}** ({chains} chains) |",
            unit.name(),
            unit.lanes(),
            row.join(", ")
        );
        // The widest unit is the floor (available() lists it first).
        peak.get_or_insert(best);
        widest.get_or_insert((unit, chains));
    }
    (peak.unwrap_or(f64::NAN), widest)
}

/// Section 2: faer's and the backend's products at the updates' shapes,
/// each row against the 256^3 `reference` timed just before it.
fn products_section(seconds: f64, reps: usize, peak: f64, reference: &mut LayerGemm) {
    println!("\n## The products at the updates' shapes, one thread\n");
    println!(
        "Each row: faer's GEMM, then the backend's product where it runs a narrow kernel \
         instead, as GFLOP/s (of the 256^3 rate timed just before, of the FMA peak).\n"
    );
    println!("| layer (rows x in -> out) | product | faer | backend |");
    println!("|---|---|---|---|");
    let cell = |rate: f64, reference: f64| {
        format!(
            "{rate:.1} ({:.0}%, {:.0}%)",
            100.0 * rate / reference,
            100.0 * rate / peak
        )
    };
    for (label, rows, fan_in, fan_out) in SHAPES {
        let ref_rate = reference.rate(seconds, reps);
        for kind in GemmKind::ALL {
            let faer = LayerGemm::new(kind, rows, fan_in, fan_out).through_faer();
            let faer_rate = cell(faer.rate_of(seconds, reps), ref_rate);
            let ours = LayerGemm::new(kind, rows, fan_in, fan_out);
            let ours_rate = if ours.runs_faer() {
                "(faer)".to_string()
            } else {
                cell(ours.rate_of(seconds, reps), ref_rate)
            };
            println!(
                "| {label} ({rows} x {fan_in} -> {fan_out}) | {} | {faer_rate} | {ours_rate} |",
                kind.name()
            );
        }
    }
}

/// Section 3: the backend's kernels with their operands in cache, past L2
/// and past the last-level cache.
fn cache_section(seconds: f64, reps: usize) {
    println!("\n## In cache and out of it, one thread\n");
    println!(
        "GFLOP/s through the backend's kernels with one operand set reused (in cache), and \
         with copies taken in turn that together fill {} MiB (past L2: about an update's \
         working set) or {} MiB (past the last-level cache).\n",
        PAST_L2 >> 20,
        PAST_L3 >> 20
    );
    println!("| layer | product | kernel | set size | in cache | past L2 | past L3 |");
    println!("|---|---|---|---|---|---|---|");
    for (label, rows, fan_in, fan_out, kind) in COLD_SHAPES {
        let hot = LayerGemm::new(kind, rows, fan_in, fan_out);
        let bytes = hot.bytes();
        let kernel = if hot.runs_faer() { "faer" } else { "backend" };
        let hot = hot.rate_of(seconds, reps);
        let rate_over = |total: usize| {
            LayerGemm::new(kind, rows, fan_in, fan_out)
                .cold_over(total)
                .rate_of(seconds, reps)
        };
        let (l2, l3) = (rate_over(PAST_L2), rate_over(PAST_L3));
        println!(
            "| {label} ({rows} x {fan_in} -> {fan_out}) | {} | {kernel} | {:.0} KiB | {hot:.1} | \
             {l2:.1} ({:.0}%) | {l3:.1} ({:.0}%) |",
            kind.name(),
            bytes as f64 / 1024.0,
            100.0 * l2 / hot,
            100.0 * l3 / hot
        );
    }
}

/// Section 4: every registered algorithm's update, timed in rounds
/// interleaved with the `reference` GEMM and the `widest` unit's FMA rate.
fn updates_section(
    quick: bool,
    seconds: f64,
    peak: f64,
    reference: &mut LayerGemm,
    widest: Option<(VectorUnit, usize)>,
) -> Vec<Case> {
    let (rounds, per_round) = rounds(quick);
    let mut cases = cases();
    for c in &mut cases {
        for _ in 0..if quick { 1 } else { 5 } {
            c.agent.update(&c.batch);
        }
    }
    let (mut gemm_rates, mut peak_rates) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        let gemm = reference.rate(seconds / 2.0, 1);
        gemm_rates.push(gemm);
        // The widest unit at its best chain count, this round.
        if let Some((unit, chains)) = widest
            && let Some(p) = fma_rate(unit, chains, seconds / 2.0, 1)
        {
            peak_rates.push(p);
        }
        for c in &mut cases {
            let t = Instant::now();
            for _ in 0..per_round {
                c.agent.update(&c.batch);
            }
            let ms = t.elapsed().as_secs_f64() * 1e3 / per_round as f64;
            c.ms.push(ms);
            c.of_gemm.push(c.flops as f64 / (ms * 1e-3) * 1e-9 / gemm);
        }
    }
    let gemm = median(&mut gemm_rates);
    let peak = if peak_rates.is_empty() {
        peak
    } else {
        median(&mut peak_rates)
    };
    println!(
        "\n## Updates, one thread, {rounds} rounds of {per_round} interleaved with the 256^3 GEMM \
         (median {gemm:.1} GFLOP/s) and the FMA peak (median {peak:.1} GFLOP/s)\n"
    );
    println!(
        "| update | GFLOP | ms | GFLOP/s | of 256^3 GEMM rate | of FMA peak | target | reached |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for c in &mut cases {
        let ms = median(&mut c.ms);
        let of_gemm = median(&mut c.of_gemm);
        let rate = c.flops as f64 / (ms * 1e-3) * 1e-9;
        let goal = target(c.algo.name());
        println!(
            "| {} | {:.3} | {ms:.2} | {rate:.1} | {:.0}% | {:.0}% | {:.0}% | {} |",
            c.name,
            c.flops as f64 * 1e-9,
            100.0 * of_gemm,
            100.0 * rate / peak,
            100.0 * goal,
            if of_gemm >= goal { "yes" } else { "no" }
        );
    }
    cases
}

/// Rounds and updates per round of sections 4 and 5: whole cycles of every
/// update per round (with one update a round, TD3's rounds alternated
/// between critic-only and full updates against its averaged FLOPs).
fn rounds(quick: bool) -> (usize, usize) {
    let cycle = COUNTED_UPDATES as usize;
    if quick { (3, cycle) } else { (7, 2 * cycle) }
}

/// Section 5: each update timed while a copy of it (its own agent and
/// batch) updates without pause on another core, in rounds that alternate
/// with the same update alone (the copy paused), each phase after its own
/// 256^3 GEMM: a change of the host's load hits both phases alike. Both
/// rates are fractions of the GEMM rate alone, so the `beside` column says
/// what sharing the machine costs the update; `together` is the updates per
/// second of both runs over one run's alone.
fn beside_section(quick: bool, cases: &mut [Case], reference: &mut LayerGemm) {
    let Some((here, other)) = two_cpus() else {
        println!("\n## Updates beside a second run: skipped (one CPU allowed to this process)");
        return;
    };
    let (rounds, per_round) = rounds(quick);
    let seconds = if quick { 0.005 } else { 0.2 };
    println!(
        "\n## Updates beside a second run, one thread each (CPUs {here} and {other}), {rounds} \
         rounds of {per_round} alone and {per_round} beside\n"
    );
    println!(
        "Medians over rounds; fractions of the 256^3 GEMM rate timed alone in the same round; \
         `together`: the updates per second of both runs over one run's alone (target \
         {BESIDE_TARGET}x).\n"
    );
    println!(
        "| update | ms alone | ms beside | of GEMM rate alone | beside | target | together | \
         GEMM alone, beside (GFLOP/s) | reached |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for c in cases.iter_mut() {
        let copy = Companion::default();
        let mut m = BesideRounds::default();
        std::thread::scope(|s| {
            let (obs, act, algo) = (c.obs, c.act, c.algo);
            let copy = &copy;
            s.spawn(move || copy.run(other, obs, act, algo));
            for _ in 0..rounds {
                copy.pause();
                let gemm = reference.rate(seconds / 2.0, 1);
                m.gemm_alone.push(gemm);
                let ms = time_updates(c, per_round);
                m.ms_alone.push(ms);
                m.alone.push(c.flops as f64 / (ms * 1e-3) * 1e-9 / gemm);
                copy.resume();
                m.gemm_beside.push(reference.rate(seconds / 2.0, 1));
                let (t, before) = (Instant::now(), copy.updates());
                let ms = time_updates(c, per_round);
                m.copy_rate
                    .push((copy.updates() - before) as f64 / t.elapsed().as_secs_f64());
                m.ms_beside.push(ms);
                m.beside.push(c.flops as f64 / (ms * 1e-3) * 1e-9 / gemm);
                let alone_rate = 1e3 / m.ms_alone[m.ms_alone.len() - 1];
                let copy_rate = m.copy_rate[m.copy_rate.len() - 1];
                m.together.push((1e3 / ms + copy_rate) / alone_rate);
            }
            copy.stop();
        });
        let beside = median(&mut m.beside);
        let together = median(&mut m.together);
        let goal = target(c.algo.name());
        println!(
            "| {} | {:.2} | {:.2} | {:.0}% | {:.0}% | {:.0}% | {together:.2}x | {:.1}, {:.1} | {} |",
            c.name,
            median(&mut m.ms_alone),
            median(&mut m.ms_beside),
            100.0 * median(&mut m.alone),
            100.0 * beside,
            100.0 * goal,
            median(&mut m.gemm_alone),
            median(&mut m.gemm_beside),
            if beside >= goal && together >= BESIDE_TARGET {
                "yes"
            } else {
                "no"
            }
        );
    }
}

/// Section 6: each update's time split between its products and the rest,
/// the product clock on, in rounds after the 256^3 GEMM (medians over
/// rounds).
fn time_split_section(quick: bool, cases: &mut [Case], reference: &mut LayerGemm) {
    let (rounds, per_round) = rounds(quick);
    let seconds = if quick { 0.005 } else { 0.2 };
    println!(
        "\n## Where the time goes, one thread, {rounds} rounds of {per_round}, the product clock on\n"
    );
    println!(
        "`in products`: the share of the update's time inside its layers' products (GEMM and \
         packing, narrow kernels); `products, of GEMM rate`: their rate there over the 256^3 \
         GEMM's of the same round, the update's fraction if the rest took no time.\n"
    );
    println!(
        "| update | ms | in products | products, of GEMM rate | outside products, ms | target |"
    );
    println!("|---|---|---|---|---|---|");
    for c in cases.iter_mut() {
        let (mut ms, mut share, mut of_gemm, mut outside) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for _ in 0..rounds {
            let gemm = reference.rate(seconds / 2.0, 1);
            probe::time_products(true);
            let before = probe::product_nanos();
            let t = time_updates(c, per_round);
            let products = (probe::product_nanos() - before) as f64 * 1e-6 / per_round as f64;
            probe::time_products(false);
            ms.push(t);
            share.push(products / t);
            of_gemm.push(c.flops as f64 / (products * 1e-3) * 1e-9 / gemm);
            outside.push(t - products);
        }
        println!(
            "| {} | {:.2} | {:.0}% | {:.0}% | {:.2} | {:.0}% |",
            c.name,
            median(&mut ms),
            100.0 * median(&mut share),
            100.0 * median(&mut of_gemm),
            median(&mut outside),
            100.0 * target(c.algo.name()),
        );
    }
}

/// Milliseconds per update of `n` updates of case `c`.
fn time_updates(c: &mut Case, n: usize) -> f64 {
    let t = Instant::now();
    for _ in 0..n {
        c.agent.update(&c.batch);
    }
    t.elapsed().as_secs_f64() * 1e3 / n as f64
}

/// Section 5's samples, one per round.
#[derive(Default)]
struct BesideRounds {
    ms_alone: Vec<f64>,
    ms_beside: Vec<f64>,
    alone: Vec<f64>,
    beside: Vec<f64>,
    together: Vec<f64>,
    copy_rate: Vec<f64>,
    gemm_alone: Vec<f64>,
    gemm_beside: Vec<f64>,
}

/// The second run of section 5: a copy of an update on its own thread,
/// which the timing thread pauses (waiting until it is idle) and resumes.
#[derive(Default)]
struct Companion {
    /// 0 run, 1 pause, 2 stop.
    state: AtomicU8,
    /// Whether the copy is between updates, paused.
    idle: AtomicBool,
    /// Updates the copy has finished.
    done: AtomicU64,
}

impl Companion {
    const RUN: u8 = 0;
    const PAUSE: u8 = 1;
    const STOP: u8 = 2;

    /// The copy's loop, pinned to `cpu`: builds its agent, then updates
    /// while running, idles while paused, until stopped.
    fn run(&self, cpu: usize, obs: usize, act: usize, algo: Algo) {
        pin_to(cpu);
        let mut copy = agent(AnyBackend::Faer(Faer::<f32>::new(1)), obs, act, algo);
        let batch = random_batch_of(copy.batch_size(), obs, act);
        copy.update(&batch);
        loop {
            match self.state.load(Ordering::Acquire) {
                Self::RUN => {
                    self.idle.store(false, Ordering::Release);
                    copy.update(&batch);
                    self.done.fetch_add(1, Ordering::Release);
                }
                Self::PAUSE => {
                    self.idle.store(true, Ordering::Release);
                    std::thread::sleep(std::time::Duration::from_micros(100));
                }
                _ => return,
            }
        }
    }

    /// Pauses the copy and waits until it is idle.
    fn pause(&self) {
        self.state.store(Self::PAUSE, Ordering::Release);
        while !self.idle.load(Ordering::Acquire) {
            std::thread::yield_now();
        }
    }

    /// Lets the copy update again and waits until it has started.
    fn resume(&self) {
        self.state.store(Self::RUN, Ordering::Release);
        while self.idle.load(Ordering::Acquire) {
            std::thread::yield_now();
        }
    }

    fn stop(&self) {
        self.state.store(Self::STOP, Ordering::Release);
    }

    fn updates(&self) -> u64 {
        self.done.load(Ordering::Acquire)
    }
}

/// The CPU this thread runs on, pinned to it, and another CPU this process
/// may use; `None` where it may use only one (or the OS will not say).
fn two_cpus() -> Option<(usize, usize)> {
    // SAFETY: `set` is a plain bit set the calls fill or read.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return None;
        }
        let here = usize::try_from(libc::sched_getcpu()).ok()?;
        let other =
            (0..libc::CPU_SETSIZE as usize).find(|&c| c != here && libc::CPU_ISSET(c, &set))?;
        pin_to(here);
        Some((here, other))
    }
}

/// Pins the calling thread to CPU `cpu` (best effort: a refusal leaves the
/// thread where the OS puts it).
fn pin_to(cpu: usize) {
    // SAFETY: as in `two_cpus`.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}
