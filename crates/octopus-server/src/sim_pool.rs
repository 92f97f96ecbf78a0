//! The worker threads that step batched environments.
//!
//! A batch's environments are independent, so one `step` of a batch runs
//! them in parallel on a rayon pool. The pool is shared by every batched
//! session of the process, so `Config::sim_threads` bounds the simulation
//! threads however many batches are open (single-environment sessions keep
//! stepping on their own session thread, as before).

use rayon::{ThreadPool, ThreadPoolBuilder};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// A handle to the shared pool of `threads` workers, or `None` for one
/// thread: then a batch steps on its session thread, which spares every
/// step the hand-off to a worker and back.
///
/// NOTE: the pools live in a process-wide table keyed by size rather than in
/// the server: every session of a server then shares one pool without the
/// accept loop knowing about simulation threads, and servers with different
/// settings in one process (the tests) each get the size they asked for.
/// Pools are never torn down; there is one per distinct size.
pub fn shared(threads: usize) -> Result<Option<Arc<ThreadPool>>, rayon::ThreadPoolBuildError> {
    if threads <= 1 {
        return Ok(None);
    }
    static POOLS: OnceLock<Mutex<HashMap<usize, Arc<ThreadPool>>>> = OnceLock::new();
    // A poisoned table still holds valid pools: building one cannot leave
    // it half-updated.
    let mut pools = POOLS
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some(pool) = pools.get(&threads) {
        return Ok(Some(pool.clone()));
    }
    let pool = Arc::new(
        ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(move |i| format!("octopus-sim-{threads}-{i}"))
            .build()?,
    );
    pools.insert(threads, pool.clone());
    Ok(Some(pool))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_pool_per_size() {
        assert!(shared(1).expect("no pool").is_none());
        let a = shared(2).expect("pool").expect("two threads");
        let b = shared(2).expect("pool").expect("two threads");
        assert!(Arc::ptr_eq(&a, &b));
        assert_eq!(a.current_num_threads(), 2);
        let c = shared(3).expect("pool").expect("three threads");
        assert_eq!(c.current_num_threads(), 3);
    }
}
