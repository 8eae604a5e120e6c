//! A tiny fork-join pool owned by a backend: `run(n, f)` calls `f(0..n)`,
//! task `i` on thread `i % threads` (thread 0 is the caller), and returns
//! when all are done.
//!
//! Why not rayon: `ThreadPool::install` from a thread outside the pool pushes
//! onto rayon's global injector, which allocates a queue block every 63
//! jobs; the training loop must not allocate after warm-up. This pool
//! synchronises through one mutex and two condition variables (futex based
//! on Linux, so no allocation) after a short spin, and its static task
//! assignment keeps every member on the same thread across calls.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

/// Type-erased pointer to the job closure of the current generation.
#[derive(Clone, Copy)]
struct JobPtr(*const (dyn Fn(usize) + Sync));

// SAFETY: the closure is `Sync`; the pointer is only dereferenced while the
// `run` call that published it is blocked waiting for the workers.
unsafe impl Send for JobPtr {}

struct State {
    job: Option<JobPtr>,
    tasks: usize,
    shutdown: bool,
}

struct Shared {
    state: Mutex<State>,
    /// Bumped once per published job; workers spin on it before sleeping.
    generation: AtomicU64,
    /// Workers still running the current job.
    pending: AtomicUsize,
    panicked: AtomicBool,
    work: Condvar,
    done: Condvar,
    threads: usize,
}

/// Fork-join pool with `threads - 1` worker threads plus the caller.
pub(crate) struct Pool {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
    /// Serialises concurrent `run` calls on one backend.
    run_lock: Mutex<()>,
}

/// Spin iterations before a thread blocks on a condition variable.
const SPIN: u32 = 1 << 13;

impl Pool {
    pub(crate) fn new(threads: usize) -> Self {
        assert!(threads >= 1, "threads must be >= 1");
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                job: None,
                tasks: 0,
                shutdown: false,
            }),
            generation: AtomicU64::new(0),
            pending: AtomicUsize::new(0),
            panicked: AtomicBool::new(false),
            work: Condvar::new(),
            done: Condvar::new(),
            threads,
        });
        let workers = (1..threads)
            .map(|id| {
                let shared = Arc::clone(&shared);
                std::thread::Builder::new()
                    .name(format!("dac-nn-{id}"))
                    .spawn(move || worker(&shared, id))
                    .expect("spawn dac-nn worker")
            })
            .collect();
        Self {
            shared,
            workers,
            run_lock: Mutex::new(()),
        }
    }

    pub(crate) fn threads(&self) -> usize {
        self.shared.threads
    }

    /// Jobs handed to the worker threads so far (each bumps the generation
    /// once); sequential runs do not count.
    pub(crate) fn parallel_jobs(&self) -> u64 {
        self.shared.generation.load(Ordering::Relaxed)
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
        {
            let mut st = shared.state.lock().unwrap_or_else(|e| e.into_inner());
            st.job = Some(JobPtr(ptr));
            st.tasks = tasks;
            shared.pending.store(active, Ordering::Relaxed);
            shared.generation.fetch_add(1, Ordering::Release);
        }
        shared.work.notify_all();
        let caller = catch_unwind(AssertUnwindSafe(|| {
            let mut i = 0;
            while i < tasks {
                f(i);
                i += threads;
            }
        }));
        // Wait for the workers: spin first, then block.
        let mut spins = 0;
        while shared.pending.load(Ordering::Acquire) != 0 && spins < SPIN {
            std::hint::spin_loop();
            spins += 1;
        }
        {
            let mut st = shared.state.lock().unwrap_or_else(|e| e.into_inner());
            while shared.pending.load(Ordering::Acquire) != 0 {
                st = shared.done.wait(st).unwrap_or_else(|e| e.into_inner());
            }
            st.job = None;
        }
        if let Err(p) = caller {
            std::panic::resume_unwind(p);
        }
        if shared.panicked.swap(false, Ordering::Relaxed) {
            panic!("a dac-nn worker thread panicked");
        }
    }
}

fn worker(shared: &Shared, id: usize) {
    let mut seen = 0u64;
    loop {
        // Spin briefly for the next generation, then sleep on the condvar.
        let mut spins = 0;
        while shared.generation.load(Ordering::Acquire) == seen && spins < SPIN {
            std::hint::spin_loop();
            spins += 1;
        }
        let (job, tasks) = {
            let mut st = shared.state.lock().unwrap_or_else(|e| e.into_inner());
            loop {
                if st.shutdown {
                    return;
                }
                let generation = shared.generation.load(Ordering::Acquire);
                if generation != seen && st.job.is_some() {
                    seen = generation;
                    break;
                }
                st = shared.work.wait(st).unwrap_or_else(|e| e.into_inner());
            }
            (st.job.expect("job"), st.tasks)
        };
        let threads = shared.threads;
        if id < tasks {
            // SAFETY: `run` keeps the closure alive until `pending` is zero.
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
            if shared.pending.fetch_sub(1, Ordering::AcqRel) == 1 {
                let _st = shared.state.lock().unwrap_or_else(|e| e.into_inner());
                shared.done.notify_all();
            }
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        {
            let mut st = self.shared.state.lock().unwrap_or_else(|e| e.into_inner());
            st.shutdown = true;
        }
        self.shared.work.notify_all();
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}
