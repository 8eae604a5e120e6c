//! A tiny fork-join pool owned by a backend: `run(n, f)` calls `f(0..n)`,
//! task `i` on thread `i % threads` (thread 0 is the caller), and returns
//! when all are done; [`Pool::run_team`] runs one closure on every thread
//! with a [`Team`] handle (its index and a spinning barrier) for passes that
//! the threads share row by row.
//!
//! Why not rayon: `ThreadPool::install` from a thread outside the pool pushes
//! onto rayon's global injector, which allocates a queue block every 63
//! jobs; the training loop must not allocate after warm-up.
//!
//! Why it spins: on this project's 2-core virtual machine a futex wake-up
//! costs tens of microseconds, the length of a whole small GEMM, so the
//! second thread paid nothing when workers slept between parallel regions
//! (issue 15). Workers now spin on a generation counter for [`SPIN_FOR`]
//! after each job and park on a condition variable only after that (when
//! training pauses); the caller publishes a job with two atomic stores and
//! wakes sleepers only if there are any. The hot path takes no lock and
//! makes no system call.

use std::cell::UnsafeCell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle worker (or a caller waiting for workers) spins before
/// it parks: longer than the sequential stretches of an update (losses,
/// the Tanh-Normal, an environment step), short enough that a paused
/// trainer frees the core within a few milliseconds.
pub(crate) const SPIN_FOR: Duration = Duration::from_millis(50);

/// Spin iterations between two clock reads.
const SPINS_PER_CHECK: u32 = 256;

/// Type-erased pointer to the job closure of the current generation.
#[derive(Clone, Copy)]
struct JobPtr(*const (dyn Fn(usize) + Sync));

/// Counter the workers wait on; bumped once per published job.
struct Shared {
    /// The current job; written by `run` before it bumps `generation`
    /// (Release), read by workers after they see the bump (Acquire).
    job: UnsafeCell<Option<JobPtr>>,
    tasks: AtomicUsize,
    generation: AtomicU64,
    /// Workers still running the current job.
    pending: AtomicUsize,
    /// Workers parked (or about to park) on `work`.
    sleepers: AtomicUsize,
    /// The caller parked (or about to park) on `done`.
    caller_parked: AtomicBool,
    panicked: AtomicBool,
    shutdown: AtomicBool,
    lock: Mutex<()>,
    work: Condvar,
    done: Condvar,
    threads: usize,
}

// SAFETY: `job` is only written by the one `run` in flight (serialised by
// `run_lock`) while no worker reads it (before the generation bump, after
// `pending` reached zero); the closure it points to is `Sync`.
unsafe impl Sync for Shared {}
unsafe impl Send for Shared {}

/// Spins until `ready()` or until `SPIN_FOR` has passed; true if ready.
#[inline]
fn spin_until(ready: impl Fn() -> bool) -> bool {
    let start = Instant::now();
    loop {
        for _ in 0..SPINS_PER_CHECK {
            if ready() {
                return true;
            }
            std::hint::spin_loop();
        }
        if start.elapsed() >= SPIN_FOR {
            return ready();
        }
    }
}

/// Fork-join pool with `threads - 1` worker threads plus the caller.
pub(crate) struct Pool {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
    /// Serialises concurrent `run` calls on one backend.
    run_lock: Mutex<()>,
    barrier: SpinBarrier,
}

impl Pool {
    /// A pool of `threads` threads; panics if a worker cannot be spawned
    /// ([`Pool::try_new`] returns the error instead).
    pub(crate) fn new(threads: usize) -> Self {
        Self::try_new(threads).expect("spawn dac-nn worker")
    }

    /// A pool of `threads` threads, or the error of the first worker the
    /// system refused to spawn (the workers spawned before it are stopped
    /// and joined first, so nothing is left spinning).
    pub(crate) fn try_new(threads: usize) -> std::io::Result<Self> {
        assert!(threads >= 1, "threads must be >= 1");
        let shared = Arc::new(Shared {
            job: UnsafeCell::new(None),
            tasks: AtomicUsize::new(0),
            generation: AtomicU64::new(0),
            pending: AtomicUsize::new(0),
            sleepers: AtomicUsize::new(0),
            caller_parked: AtomicBool::new(false),
            panicked: AtomicBool::new(false),
            shutdown: AtomicBool::new(false),
            lock: Mutex::new(()),
            work: Condvar::new(),
            done: Condvar::new(),
            threads,
        });
        let mut pool = Self {
            shared,
            workers: Vec::with_capacity(threads - 1),
            run_lock: Mutex::new(()),
            barrier: SpinBarrier::new(threads),
        };
        for id in 1..threads {
            let shared = Arc::clone(&pool.shared);
            let w = std::thread::Builder::new()
                .name(format!("dac-nn-{id}"))
                .spawn(move || worker(&shared, id))
                .map_err(|e| {
                    std::io::Error::new(
                        e.kind(),
                        format!("spawning dac-nn worker thread {id} of {}: {e}", threads - 1),
                    )
                })?;
            // On an error above, dropping `pool` stops and joins these.
            pool.workers.push(w);
        }
        Ok(pool)
    }

    pub(crate) fn threads(&self) -> usize {
        self.shared.threads
    }

    /// Jobs handed to the worker threads so far (each bumps the generation
    /// once); sequential runs do not count.
    pub(crate) fn parallel_jobs(&self) -> u64 {
        self.shared.generation.load(Ordering::Relaxed)
    }

    /// Runs `f(team)` once on every thread, each with its index in the
    /// team and the pool's barrier. With one thread, `f` runs on the caller
    /// with a team of one (whose barrier is a no-op).
    pub(crate) fn run_team(&self, f: &(dyn Fn(Team<'_>) + Sync)) {
        let size = self.threads();
        let barrier = &self.barrier;
        if size == 1 {
            f(Team::SOLO);
            return;
        }
        let ran = catch_unwind(AssertUnwindSafe(|| {
            self.run(size, &|id| {
                let team = Team {
                    id,
                    size,
                    barrier: Some(barrier),
                };
                // A member that panics never reaches the next barrier: poison
                // it so the others stop waiting and the panic reaches the
                // caller.
                if let Err(p) = catch_unwind(AssertUnwindSafe(|| f(team))) {
                    barrier.poison();
                    std::panic::resume_unwind(p);
                }
            })
        }));
        barrier.reset_poison();
        if let Err(p) = ran {
            std::panic::resume_unwind(p);
        }
    }

    /// Runs `f(i)` for `i in 0..tasks`, task `i` on thread `i % threads`.
    /// Sequential (on the caller) when `tasks <= 1` or the pool has one thread.
    pub(crate) fn run(&self, tasks: usize, f: &(dyn Fn(usize) + Sync)) {
        let threads = self.shared.threads;
        if tasks <= 1 || threads == 1 {
            for i in 0..tasks {
                f(i);
            }
            return;
        }
        let _guard = self.run_lock.lock().unwrap_or_else(|e| e.into_inner());
        let shared = &*self.shared;
        let active = threads.min(tasks) - 1;
        // SAFETY (lifetime erasure): the pointer is cleared below before this
        // function returns, after every worker has finished with it.
        let ptr: *const (dyn Fn(usize) + Sync + '_) = f;
        let ptr: *const (dyn Fn(usize) + Sync + 'static) = unsafe { std::mem::transmute(ptr) };
        // SAFETY: no worker reads `job` until the generation bump below.
        unsafe { *shared.job.get() = Some(JobPtr(ptr)) };
        shared.tasks.store(tasks, Ordering::Relaxed);
        shared.pending.store(active, Ordering::Relaxed);
        shared.generation.fetch_add(1, Ordering::SeqCst);
        if shared.sleepers.load(Ordering::SeqCst) > 0 {
            let _l = shared.lock.lock().unwrap_or_else(|e| e.into_inner());
            shared.work.notify_all();
        }
        let caller = catch_unwind(AssertUnwindSafe(|| {
            let mut i = 0;
            while i < tasks {
                f(i);
                i += threads;
            }
        }));
        // Wait for the workers: spin first, then park.
        let finished = || shared.pending.load(Ordering::Acquire) == 0;
        if !spin_until(finished) {
            let mut l = shared.lock.lock().unwrap_or_else(|e| e.into_inner());
            shared.caller_parked.store(true, Ordering::SeqCst);
            while !finished() {
                l = shared.done.wait(l).unwrap_or_else(|e| e.into_inner());
            }
            shared.caller_parked.store(false, Ordering::SeqCst);
        }
        // SAFETY: every worker is done with the job.
        unsafe { *shared.job.get() = None };
        let worker_panicked = shared.panicked.swap(false, Ordering::Relaxed);
        if let Err(p) = caller {
            std::panic::resume_unwind(p);
        }
        if worker_panicked {
            panic!("a dac-nn worker thread panicked");
        }
    }
}

fn worker(shared: &Shared, id: usize) {
    let mut seen = 0u64;
    loop {
        let fresh = || shared.generation.load(Ordering::Acquire) != seen;
        if !spin_until(fresh) {
            let mut l = shared.lock.lock().unwrap_or_else(|e| e.into_inner());
            shared.sleepers.fetch_add(1, Ordering::SeqCst);
            while !fresh() && !shared.shutdown.load(Ordering::SeqCst) {
                l = shared.work.wait(l).unwrap_or_else(|e| e.into_inner());
            }
            shared.sleepers.fetch_sub(1, Ordering::SeqCst);
        }
        if shared.shutdown.load(Ordering::SeqCst) {
            return;
        }
        seen = shared.generation.load(Ordering::Acquire);
        // SAFETY: `run` wrote the job before the bump we observed and keeps
        // the closure alive until `pending` reaches zero.
        let job = unsafe { (*shared.job.get()).expect("job") };
        let tasks = shared.tasks.load(Ordering::Relaxed);
        let threads = shared.threads;
        if id < tasks {
            let f = unsafe { &*job.0 };
            let result = catch_unwind(AssertUnwindSafe(|| {
                let mut i = id;
                while i < tasks {
                    f(i);
                    i += threads;
                }
            }));
            if result.is_err() {
                shared.panicked.store(true, Ordering::Relaxed);
            }
            if shared.pending.fetch_sub(1, Ordering::AcqRel) == 1
                && shared.caller_parked.load(Ordering::SeqCst)
            {
                let _l = shared.lock.lock().unwrap_or_else(|e| e.into_inner());
                shared.done.notify_all();
            }
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.shared.shutdown.store(true, Ordering::SeqCst);
        {
            let _l = self.shared.lock.lock().unwrap_or_else(|e| e.into_inner());
            self.shared.work.notify_all();
        }
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

/// A sense-counting barrier that spins (yielding now and then, so an
/// oversubscribed machine still makes progress).
pub(crate) struct SpinBarrier {
    size: usize,
    arrived: AtomicUsize,
    generation: AtomicUsize,
    poisoned: AtomicBool,
}

impl SpinBarrier {
    fn new(size: usize) -> Self {
        Self {
            size,
            arrived: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
            poisoned: AtomicBool::new(false),
        }
    }

    /// Waits until all `size` threads have called `wait`.
    fn wait(&self) {
        let generation = self.generation.load(Ordering::Acquire);
        if self.arrived.fetch_add(1, Ordering::AcqRel) + 1 == self.size {
            self.arrived.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
            return;
        }
        let mut spins = 0u32;
        while self.generation.load(Ordering::Acquire) == generation {
            if self.poisoned.load(Ordering::Relaxed) {
                panic!("dac-nn: a thread of this pass panicked");
            }
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(1 << 14) {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
    }

    fn poison(&self) {
        self.poisoned.store(true, Ordering::Relaxed);
    }

    fn reset_poison(&self) {
        if self.poisoned.swap(false, Ordering::Relaxed) {
            self.arrived.store(0, Ordering::Relaxed);
        }
    }
}

/// One thread's place in a pass the pool's threads share: its index, the
/// team size and the barrier between the pass's phases.
#[derive(Clone, Copy)]
pub(crate) struct Team<'a> {
    pub(crate) id: usize,
    pub(crate) size: usize,
    barrier: Option<&'a SpinBarrier>,
}

impl Team<'_> {
    /// A team of one (the caller alone).
    pub(crate) const SOLO: Team<'static> = Team {
        id: 0,
        size: 1,
        barrier: None,
    };

    /// Waits for the whole team (a no-op for a team of one).
    #[inline]
    pub(crate) fn sync(&self) {
        if let Some(b) = self.barrier {
            b.wait();
        }
    }

    /// This thread's even share of `0..n`.
    #[inline]
    pub(crate) fn part(&self, n: usize) -> std::ops::Range<usize> {
        (self.id * n / self.size)..((self.id + 1) * n / self.size)
    }

    /// This thread's row chunks (of [`ROW_CHUNKS`]) of a batch.
    #[inline]
    pub(crate) fn chunks(&self) -> std::ops::Range<usize> {
        self.part(ROW_CHUNKS)
    }

    /// This thread's rows of a `batch`-row pass: whole row chunks, so that
    /// reductions over rows (chunk by chunk, then across chunks in order)
    /// add in the same order for every team size.
    #[inline]
    pub(crate) fn rows(&self, batch: usize) -> std::ops::Range<usize> {
        let c = self.chunks();
        chunk_rows(batch, c.start).start..chunk_rows(batch, c.end - 1).end
    }
}

/// Row chunks of a pass: the unit of work split between threads and the
/// grain of the fixed-order reductions over rows. 16 covers a 16-core node.
pub(crate) const ROW_CHUNKS: usize = 16;

/// Rows of chunk `c` of a `batch`-row pass.
#[inline]
pub(crate) fn chunk_rows(batch: usize, c: usize) -> std::ops::Range<usize> {
    (c * batch / ROW_CHUNKS)..((c + 1) * batch / ROW_CHUNKS)
}

/// Synchronisation costs of the pool on this machine (`dac_nn::probe`).
pub(crate) fn probe_costs(threads: usize, iters: usize) -> super::probe::SyncCosts {
    use std::hint::black_box;
    let pool = Pool::new(threads);
    let per = |d: Duration, n: usize| d.as_secs_f64() * 1e9 / n as f64;
    // Warm the workers up (first spawn, first park).
    for _ in 0..100 {
        pool.run(threads, &|i| {
            black_box(i);
        });
    }
    let t = Instant::now();
    for _ in 0..iters {
        pool.run(threads, &|i| {
            black_box(i);
        });
    }
    let fork_join_ns = per(t.elapsed(), iters);
    let t = Instant::now();
    pool.run_team(&|team| {
        for _ in 0..iters {
            team.sync();
        }
    });
    let barrier_ns = per(t.elapsed(), iters);
    // Wake-up after idle: let the workers park, then time one empty job.
    let wakes = 20.min(iters).max(1);
    let mut total = Duration::ZERO;
    for _ in 0..wakes {
        std::thread::sleep(SPIN_FOR * 2);
        let t = Instant::now();
        pool.run(threads, &|i| {
            black_box(i);
        });
        total += t.elapsed();
    }
    super::probe::SyncCosts {
        threads,
        fork_join_ns,
        barrier_ns,
        wake_after_idle_ns: per(total, wakes),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    #[test]
    fn rows_tile_the_batch_for_every_team_size() {
        for size in 1..=ROW_CHUNKS {
            for batch in [0usize, 1, 3, 17, 256] {
                let mut next = 0;
                for id in 0..size {
                    let t = Team {
                        id,
                        size,
                        barrier: None,
                    };
                    let r = t.rows(batch);
                    assert_eq!(r.start, next, "size {size} batch {batch}");
                    next = r.end;
                }
                assert_eq!(next, batch);
            }
        }
    }

    #[test]
    fn team_runs_every_thread_and_the_barrier_orders_phases() {
        for threads in [1usize, 2, 3] {
            let pool = Pool::new(threads);
            let phase1 = AtomicUsize::new(0);
            let seen = AtomicUsize::new(usize::MAX);
            for _ in 0..200 {
                phase1.store(0, Ordering::SeqCst);
                pool.run_team(&|team| {
                    phase1.fetch_add(1, Ordering::SeqCst);
                    team.sync();
                    // After the barrier every thread has done phase 1.
                    seen.fetch_min(phase1.load(Ordering::SeqCst), Ordering::SeqCst);
                    team.sync();
                });
                assert_eq!(phase1.load(Ordering::SeqCst), threads);
            }
            assert_eq!(seen.load(Ordering::SeqCst), threads);
        }
    }

    #[test]
    fn a_panic_in_a_team_reaches_the_caller_and_the_pool_stays_usable() {
        let pool = Pool::new(2);
        let r = catch_unwind(AssertUnwindSafe(|| {
            pool.run_team(&|team| {
                if team.id == 1 {
                    panic!("boom");
                }
                team.sync();
            })
        }));
        assert!(r.is_err());
        let n = AtomicUsize::new(0);
        pool.run_team(&|team| {
            team.sync();
            n.fetch_add(1, Ordering::SeqCst);
        });
        assert_eq!(n.load(Ordering::SeqCst), 2);
    }

    #[test]
    fn parked_workers_wake_for_the_next_job() {
        let pool = Pool::new(2);
        let n = AtomicUsize::new(0);
        pool.run(2, &|_| {
            n.fetch_add(1, Ordering::SeqCst);
        });
        std::thread::sleep(SPIN_FOR * 3);
        pool.run(2, &|_| {
            n.fetch_add(1, Ordering::SeqCst);
        });
        assert_eq!(n.load(Ordering::SeqCst), 4);
    }
}
