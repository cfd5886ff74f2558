//! A small team of worker threads for the tracker's short parallel loops.
//!
//! A CPF frame at 80×60 is 72 blocks of ~27 particle evaluations each, ~100 µs
//! of work per block with a few tens of µs of serial filter work between
//! blocks. rayon's workers go to sleep within that gap and waking them costs
//! more than the gap on this project's (virtualised) machines: measured with
//! rayon, 2 threads were *no faster* than 1 on the 80×60 benchmark (wall time
//! of the scoring loop 8.8 ms/frame against 11.8 ms of CPU work in it). A
//! [`Team`] keeps its workers spinning on an atomic for a short while after
//! each loop (then they park), so starting the next loop costs a cache-line
//! transfer instead of a wake-up.
//!
//! Items are claimed one at a time from a shared counter, so the result of
//! item `i` never depends on which thread ran it or on the thread count.

use std::any::Any;
use std::cell::UnsafeCell;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle worker spins before it parks.
const SPIN: Duration = Duration::from_micros(2000);

/// Spins between two `yield_now` calls while waiting.
const YIELD_EVERY: u32 = 128;

/// Bits of the ticket holding the next item index and the item count.
const INDEX_BITS: u32 = 24;
/// Largest item count one loop can take.
const MAX_ITEMS: usize = (1 << INDEX_BITS) - 1;
const INDEX_MASK: u64 = (1 << INDEX_BITS) - 1;

/// The loop body, its lifetime erased (see the safety note in [`Team::run`]).
type Job = *const (dyn Fn(usize) + Sync + 'static);

struct Shared {
    /// `epoch << 48 | len << 24 | next`: a worker claims item `next` of the
    /// current loop by one compare-exchange, so a claim can never mix one
    /// loop's index with another loop's count.
    ticket: AtomicU64,
    /// The current loop's body; written by the leader before it publishes
    /// the ticket, read by a worker only after a successful claim.
    job: UnsafeCell<Option<Job>>,
    /// Items of the current loop finished (including panicked ones).
    done: AtomicUsize,
    /// The first panic of the current loop.
    panic: Mutex<Option<Box<dyn Any + Send>>>,
    stop: AtomicBool,
    sleepers: AtomicUsize,
    park: Mutex<()>,
    wake: Condvar,
}

// SAFETY: `job` is written only by the leader while no claim of the loop is
// possible (before the ticket is published / after every item is done) and
// read only by a thread holding a claim of the current loop; the pointee is
// `Sync`.
unsafe impl Sync for Shared {}
// SAFETY: as above; the raw pointer is only dereferenced under a claim.
unsafe impl Send for Shared {}

fn epoch_of(t: u64) -> u64 {
    t >> (2 * INDEX_BITS)
}

fn len_of(t: u64) -> usize {
    ((t >> INDEX_BITS) & INDEX_MASK) as usize
}

fn next_of(t: u64) -> usize {
    (t & INDEX_MASK) as usize
}

impl Shared {
    /// Claims and runs items of the current loop until none is left.
    /// Returns whether it ran any.
    fn work(&self) -> bool {
        let mut ran = false;
        let mut t = self.ticket.load(Ordering::Acquire);
        loop {
            let (len, next) = (len_of(t), next_of(t));
            if next >= len {
                return ran;
            }
            match self
                .ticket
                .compare_exchange_weak(t, t + 1, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => {
                    // SAFETY: the claim keeps the loop (and its job) alive:
                    // the leader returns only after `done` reaches `len`,
                    // which needs this item.
                    let job = unsafe { (*self.job.get()).expect("a claimed loop has a job") };
                    // SAFETY: as above, the pointee outlives the claim.
                    let f = unsafe { &*job };
                    if let Err(p) = catch_unwind(AssertUnwindSafe(|| f(next))) {
                        let mut slot = self.panic.lock().unwrap_or_else(|e| e.into_inner());
                        slot.get_or_insert(p);
                    }
                    self.done.fetch_add(1, Ordering::AcqRel);
                    ran = true;
                    t = self.ticket.load(Ordering::Acquire);
                }
                Err(now) => t = now,
            }
        }
    }
}

/// A leader (the calling thread) plus `threads − 1` workers running short
/// parallel loops (see the module docs).
pub struct Team {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
    /// Serialises [`Team::run`] calls from different threads.
    leader: Mutex<()>,
}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Team")
            .field("threads", &self.threads())
            .finish()
    }
}

impl Team {
    /// A team of `threads` threads in all (the caller of [`Team::run`] is
    /// one of them; `threads ≤ 1` spawns nothing and runs loops serially).
    pub fn new(threads: usize) -> Team {
        let shared = Arc::new(Shared {
            ticket: AtomicU64::new(0),
            job: UnsafeCell::new(None),
            done: AtomicUsize::new(0),
            panic: Mutex::new(None),
            stop: AtomicBool::new(false),
            sleepers: AtomicUsize::new(0),
            park: Mutex::new(()),
            wake: Condvar::new(),
        });
        let workers = (1..threads.max(1))
            .filter_map(|k| {
                let s = shared.clone();
                std::thread::Builder::new()
                    .name(format!("cpf-team-{k}"))
                    .spawn(move || worker(&s))
                    .ok()
            })
            .collect();
        Team {
            shared,
            workers,
            leader: Mutex::new(()),
        }
    }

    /// A team as large as the current rayon pool (`RAYON_NUM_THREADS`, or
    /// the installed pool inside `ThreadPool::install`).
    pub fn like_rayon() -> Team {
        Team::new(rayon::current_num_threads())
    }

    /// Threads in the team, the leader included.
    pub fn threads(&self) -> usize {
        self.workers.len() + 1
    }

    /// Calls `f(i)` for every `i` in `0..n`, spread over the team; returns
    /// when all are done. A panic in `f` is re-raised here after the loop.
    pub fn run(&self, n: usize, f: &(dyn Fn(usize) + Sync)) {
        let guard = self.leader.try_lock();
        if self.workers.is_empty() || !(2..=MAX_ITEMS).contains(&n) || guard.is_err() {
            (0..n).for_each(f);
            return;
        }
        let s = &*self.shared;
        // SAFETY: the lifetime of `f` is erased to store it; it is only
        // dereferenced under a claim of this loop, and this function returns
        // only after every item was claimed and finished (`done == n`), after
        // which no claim of this loop can succeed (its ticket is exhausted).
        let job: Job = unsafe {
            std::mem::transmute::<*const (dyn Fn(usize) + Sync + '_), Job>(
                f as *const (dyn Fn(usize) + Sync),
            )
        };
        // SAFETY: no claim is possible now: the previous ticket is exhausted.
        unsafe { *s.job.get() = Some(job) };
        s.done.store(0, Ordering::Relaxed);
        let epoch = (epoch_of(s.ticket.load(Ordering::Relaxed)) + 1) & 0xffff;
        s.ticket.store(
            (epoch << (2 * INDEX_BITS)) | ((n as u64) << INDEX_BITS),
            Ordering::SeqCst,
        );
        if s.sleepers.load(Ordering::SeqCst) > 0 {
            let _g = s.park.lock().unwrap_or_else(|e| e.into_inner());
            s.wake.notify_all();
        }
        s.work();
        // Wait for items still running on workers. Yield now and then: on a
        // busy machine the worker may be descheduled, and spinning here
        // would only delay it.
        let mut spins = 0u32;
        while s.done.load(Ordering::Acquire) < n {
            spins += 1;
            if spins.is_multiple_of(YIELD_EVERY) {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
        // SAFETY: every item is done and the ticket is exhausted.
        unsafe { *s.job.get() = None };
        let panic = s.panic.lock().unwrap_or_else(|e| e.into_inner()).take();
        drop(guard);
        if let Some(p) = panic {
            resume_unwind(p);
        }
    }

    /// Calls `f(i, &mut items[i])` for every item, spread over the team.
    pub fn for_each_mut<T: Send>(&self, items: &mut [T], f: impl Fn(usize, &mut T) + Sync) {
        struct Items<T>(*mut T);
        // SAFETY: each index is handed to exactly one call (see `run`), so
        // the `&mut` made from it are disjoint; `T: Send` lets them move
        // to the thread running that call.
        unsafe impl<T: Send> Sync for Items<T> {}
        let base = Items(items.as_mut_ptr());
        let base = &base;
        self.run(items.len(), &|i| {
            // SAFETY: `i < items.len()` and no other call gets index `i`.
            let item = unsafe { &mut *base.0.add(i) };
            f(i, item)
        });
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        {
            let _g = self.shared.park.lock().unwrap_or_else(|e| e.into_inner());
            self.shared.wake.notify_all();
        }
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

/// A worker: run whatever loop is open, spin a while, then park.
fn worker(s: &Shared) {
    let mut last_work = Instant::now();
    let mut seen = epoch_of(s.ticket.load(Ordering::Acquire));
    loop {
        if s.stop.load(Ordering::Acquire) {
            return;
        }
        let t = s.ticket.load(Ordering::Acquire);
        if epoch_of(t) != seen {
            seen = epoch_of(t);
            s.work();
            last_work = Instant::now();
            continue;
        }
        if last_work.elapsed() < SPIN {
            for _ in 0..YIELD_EVERY {
                std::hint::spin_loop();
            }
            // Give the core away if anything else wants it.
            std::thread::yield_now();
            continue;
        }
        let mut g = s.park.lock().unwrap_or_else(|e| e.into_inner());
        s.sleepers.fetch_add(1, Ordering::SeqCst);
        while epoch_of(s.ticket.load(Ordering::SeqCst)) == seen && !s.stop.load(Ordering::SeqCst) {
            g = s.wake.wait(g).unwrap_or_else(|e| e.into_inner());
        }
        s.sleepers.fetch_sub(1, Ordering::SeqCst);
        drop(g);
        last_work = Instant::now();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU32;

    #[test]
    fn every_item_runs_exactly_once() {
        for threads in [1, 2, 3] {
            let team = Team::new(threads);
            for n in [0, 1, 2, 5, 27, 1000] {
                let hits: Vec<AtomicU32> = (0..n).map(|_| AtomicU32::new(0)).collect();
                team.run(n, &|i| {
                    hits[i].fetch_add(1, Ordering::Relaxed);
                });
                assert!(hits.iter().all(|h| h.load(Ordering::Relaxed) == 1), "n={n}");
            }
        }
    }

    #[test]
    fn for_each_mut_gives_every_item_to_one_call() {
        let team = Team::new(3);
        let mut v = vec![0usize; 100];
        team.for_each_mut(&mut v, |i, x| *x += i * 2);
        assert!(v.iter().enumerate().all(|(i, &x)| x == 2 * i));
    }

    #[test]
    fn loops_after_workers_parked_still_complete() {
        let team = Team::new(2);
        let sum = AtomicUsize::new(0);
        for round in 0..3 {
            team.run(10, &|i| {
                sum.fetch_add(i, Ordering::Relaxed);
            });
            assert_eq!(sum.load(Ordering::Relaxed), 45 * (round + 1));
            std::thread::sleep(SPIN * 3);
        }
    }

    #[test]
    fn a_panic_in_an_item_reaches_the_caller_and_the_team_survives() {
        let team = Team::new(2);
        let r = catch_unwind(AssertUnwindSafe(|| {
            team.run(8, &|i| {
                if i == 5 {
                    panic!("item five");
                }
            })
        }));
        assert!(r.is_err());
        let count = AtomicUsize::new(0);
        team.run(8, &|_| {
            count.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(count.load(Ordering::Relaxed), 8);
    }

    #[test]
    fn concurrent_callers_fall_back_to_serial() {
        let team = Team::new(2);
        let total = AtomicUsize::new(0);
        std::thread::scope(|sc| {
            for _ in 0..3 {
                sc.spawn(|| {
                    for _ in 0..50 {
                        team.run(16, &|_| {
                            total.fetch_add(1, Ordering::Relaxed);
                        });
                    }
                });
            }
        });
        assert_eq!(total.load(Ordering::Relaxed), 3 * 50 * 16);
    }
}
