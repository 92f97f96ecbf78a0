//! How the server's threads ask the OS scheduler to treat them (Linux; elsewhere nothing).
//!
//! Two kinds of thread share the CPUs: the async runtime's threads (reading requests,
//! writing replies, running the light steps inline, see [`crate::exec`]) and the simulation
//! workers, which keep a CPU busy with whoever's heavy work. A light step's latency is
//! mostly how soon its threads get a CPU when they wake up, so:
//!
//! - the workers run at a lower priority ([`WorkerPriority`], `serve --worker-priority`),
//!   so that a contended core goes to the runtime threads and the clients' own processes;
//! - every server thread asks for a short scheduler slice ([`SCHED_SLICE`]). Since Linux
//!   6.12 the fair scheduler (EEVDF) lets a thread that just got a CPU keep it for its
//!   slice before a waking thread may take it (by default 0.75 ms × (1 + log2 CPUs), 1.5 ms
//!   on 2 cores), whatever their priorities. A worker with a short slice gives its CPU up
//!   within [`SCHED_SLICE`] when a runtime thread or a client wakes; a runtime thread with a
//!   short slice preempts sooner. On the 2-core AMD EPYC guest of BENCHMARKS.md ("Fairness
//!   under hostile load") the short worker slice alone took an honest client's step p99
//!   under the hostile mix from 1.74 ms to 0.87 ms (the `batch` kind).
//!
//! - with exactly as many workers as CPUs the process may use (the default), each worker
//!   keeps to a CPU of its own ([`allowed_cpus`], [`pin_calling_thread`]). Left to the
//!   scheduler, the two workers of the 2-core guest of BENCHMARKS.md shared one CPU for whole
//!   runs while the other idled, so a batch's two parts took turns: a 64-environment step of
//!   `food` took 3.1–3.6 ms in three of four fresh servers with two workers, about what one
//!   worker takes (3.2 ms), and 1.7–2.1 ms in four of four with the workers pinned.
//!
//! All are best effort: a thread may always lower its own priority and choose its slice
//! within the kernel's range (0.1–100 ms), kernels before 6.12 ignore the slice, and where
//! the call is refused (a seccomp filter) the thread runs as it is and nothing else depends
//! on it.

use std::time::Duration;

/// How much lower than the rest of the server the simulation workers run, as a `nice`
/// increment of their threads, with [`WorkerPriority::Low`].
pub const WORKER_NICE: i32 = 10;

/// The scheduler slice every server thread asks for: the kernel's shortest. Costs a few
/// more context switches when threads compete for a CPU, nothing when they do not.
pub const SCHED_SLICE: Duration = Duration::from_micros(100);

/// The CPUs this process may run on (the calling thread's affinity mask), in order; empty
/// where the kernel does not say.
pub fn allowed_cpus() -> Vec<usize> {
    #[cfg(target_os = "linux")]
    {
        use nix::sched::{sched_getaffinity, CpuSet};
        use nix::unistd::Pid;
        if let Ok(set) = sched_getaffinity(Pid::from_raw(0)) {
            return (0..CpuSet::count())
                .filter(|&cpu| set.is_set(cpu).unwrap_or(false))
                .collect();
        }
    }
    Vec::new()
}

/// Keeps the calling thread on `cpu` from now on; false where that was refused (the thread
/// then runs where the scheduler puts it).
pub fn pin_calling_thread(cpu: usize) -> bool {
    #[cfg(target_os = "linux")]
    {
        use nix::sched::{sched_setaffinity, CpuSet};
        use nix::unistd::Pid;
        let mut set = CpuSet::new();
        if set.set(cpu).is_ok() {
            return sched_setaffinity(Pid::from_raw(0), &set).is_ok();
        }
    }
    let _ = cpu;
    false
}

/// The CPU each of `workers` simulation workers keeps to: one each when there are exactly
/// as many as the process may use (and more than one), else none.
pub fn worker_cpus(workers: usize) -> Option<Vec<usize>> {
    let cpus = allowed_cpus();
    (workers > 1 && cpus.len() == workers).then_some(cpus)
}

/// What the simulation workers (the heavy work: makes, long steps, batches) yield to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WorkerPriority {
    /// `nice` + [`WORKER_NICE`]: on a contended core a normal thread gets about nine tenths
    /// of it. The default: heavy work still progresses beside other busy processes (a
    /// learner on the same cores, a build), and so do the tests on a loaded machine.
    #[default]
    Low,
    /// `SCHED_IDLE`: the workers run only on CPU time no normal thread wants, and a waking
    /// normal thread (a runtime thread with a light step, a client) takes their CPU at
    /// once instead of after their slice. For a server whose clients compete (hostile ones
    /// among them): under BENCHMARKS.md's hostile mix it took an honest client's step p99
    /// from 1.13–1.46 ms to 0.72–1.05 ms. The price: beside any other CPU-bound process,
    /// heavy work all but stops (a `SCHED_IDLE` thread weighs 3 against a normal one's 1024).
    Idle,
    /// The same priority as the rest of the server.
    Normal,
}

/// For a simulation worker: lowers the calling thread's priority as `priority` says and
/// (but for `Idle`) asks for the short slice.
pub fn simulation_worker(priority: WorkerPriority) {
    match priority {
        WorkerPriority::Low => set_calling_thread(Policy::Other, WORKER_NICE, SCHED_SLICE),
        // NOTE: no slice: the kernel keeps its own for SCHED_IDLE, and a waking normal
        // thread preempts an idle one whatever its slice.
        WorkerPriority::Idle => set_calling_thread(Policy::Idle, 0, Duration::ZERO),
        WorkerPriority::Normal => set_calling_thread(Policy::Other, 0, SCHED_SLICE),
    }
}

/// For a thread of the async runtime (`on_thread_start`): keeps its priority, asks for the
/// short slice.
pub fn runtime_thread() {
    set_calling_thread(Policy::Other, 0, SCHED_SLICE);
}

/// The scheduling policies used here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Policy {
    /// `SCHED_OTHER`, the fair scheduler's normal class.
    Other,
    /// `SCHED_IDLE`.
    Idle,
}

/// `sched_attr` of `sched_setattr(2)`, its first published size (48 bytes).
#[cfg(target_os = "linux")]
#[repr(C)]
struct SchedAttr {
    size: u32,
    policy: u32,
    flags: u64,
    nice: i32,
    priority: u32,
    /// For `SCHED_OTHER` (Linux ≥ 6.12): the requested slice, in nanoseconds.
    runtime: u64,
    deadline: u64,
    period: u64,
}

/// Puts the calling thread in `policy`, raises its nice value by `nice` and asks for `slice`.
#[allow(unsafe_code)] // sched_setattr and getpriority have no safe wrapper in libc or nix
fn set_calling_thread(policy: Policy, nice: i32, slice: Duration) {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: plain syscalls on the calling thread's own id; `attr` lives across the
        // call and its `size` field says how much of it the kernel may read.
        unsafe {
            let tid = libc::gettid();
            let now = libc::getpriority(libc::PRIO_PROCESS, tid as libc::id_t);
            let attr = SchedAttr {
                size: std::mem::size_of::<SchedAttr>() as u32,
                policy: match policy {
                    Policy::Other => libc::SCHED_OTHER,
                    Policy::Idle => libc::SCHED_IDLE,
                } as u32,
                flags: 0,
                nice: now.saturating_add(nice).min(19),
                priority: 0,
                runtime: u64::try_from(slice.as_nanos()).unwrap_or(u64::MAX),
                deadline: 0,
                period: 0,
            };
            let set = libc::syscall(libc::SYS_sched_setattr, tid, &attr as *const SchedAttr, 0);
            if set != 0 && (nice != 0 || policy == Policy::Idle) {
                // No sched_setattr (a filter refused it): a lower priority still matters.
                let lowest = if policy == Policy::Idle {
                    19
                } else {
                    attr.nice
                };
                let _ = libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, lowest);
            }
            if set != 0 {
                tracing::debug!("could not set the scheduler slice of a server thread");
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (policy, nice, slice);
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    #[test]
    fn a_pinned_thread_keeps_to_its_cpu() {
        let cpus = super::allowed_cpus();
        assert!(
            !cpus.is_empty(),
            "the kernel tells which CPUs the process may use"
        );
        let last = *cpus.last().unwrap();
        let seen = std::thread::spawn(move || {
            assert!(super::pin_calling_thread(last));
            super::allowed_cpus()
        })
        .join()
        .unwrap();
        assert_eq!(seen, [last]);
        // The caller's own mask is untouched.
        assert_eq!(super::allowed_cpus(), cpus);
        assert_eq!(super::worker_cpus(cpus.len()).is_some(), cpus.len() > 1);
        assert_eq!(super::worker_cpus(cpus.len() + 1), None);
    }

    use super::*;

    /// The calling thread's policy, nice value and scheduler slice in ns (0 where the kernel
    /// does not report one: before Linux 6.12).
    #[allow(unsafe_code)]
    fn own_scheduling() -> (u32, i32, u64) {
        let mut attr = SchedAttr {
            size: std::mem::size_of::<SchedAttr>() as u32,
            policy: 0,
            flags: 0,
            nice: 0,
            priority: 0,
            runtime: 0,
            deadline: 0,
            period: 0,
        };
        // SAFETY: the kernel writes at most `size` bytes into `attr`, which outlives the call.
        let got = unsafe {
            libc::syscall(
                libc::SYS_sched_getattr,
                0,
                &mut attr as *mut SchedAttr,
                attr.size,
                0,
            )
        };
        assert_eq!(got, 0, "sched_getattr: {}", std::io::Error::last_os_error());
        (attr.policy, attr.nice, attr.runtime)
    }

    /// Scheduling of a fresh thread before and after `set`.
    fn on_a_thread(set: impl FnOnce() + Send + 'static) -> ((u32, i32, u64), (u32, i32, u64)) {
        std::thread::spawn(move || {
            let before = own_scheduling();
            set();
            (before, own_scheduling())
        })
        .join()
        .unwrap()
    }

    #[test]
    fn workers_yield_as_their_priority_says_runtime_threads_do_not_and_all_ask_for_the_short_slice()
    {
        let other = libc::SCHED_OTHER as u32;
        let cases = [
            (WorkerPriority::Low, other, WORKER_NICE),
            (WorkerPriority::Normal, other, 0),
            (WorkerPriority::Idle, libc::SCHED_IDLE as u32, 0),
        ];
        for (priority, policy, raised) in cases {
            let ((_, nice_before, slice_before), (got_policy, nice, slice)) =
                on_a_thread(move || simulation_worker(priority));
            assert_eq!(got_policy, policy, "{priority:?}");
            assert_eq!(nice, (nice_before + raised).min(19), "{priority:?}");
            // A kernel that reports slices (Linux >= 6.12) must have taken the one asked for
            // (none for SCHED_IDLE, see `simulation_worker`).
            if slice_before != 0 && priority != WorkerPriority::Idle {
                assert_eq!(slice, SCHED_SLICE.as_nanos() as u64, "{priority:?}");
            }
        }
        let ((_, nice_before, slice_before), (policy, nice, slice)) = on_a_thread(runtime_thread);
        assert_eq!((policy, nice), (other, nice_before));
        if slice_before != 0 {
            assert_eq!(slice, SCHED_SLICE.as_nanos() as u64);
        }
        assert_eq!(WorkerPriority::default(), WorkerPriority::Low);
    }
}
