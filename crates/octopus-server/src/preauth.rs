//! Connections that have not authenticated yet, on a server with an access token.
//!
//! They do not hold a session slot (`max_connections`) or a session's memory: only a small
//! read buffer and a place in this pool, which has a cap of its own
//! (`Config::max_unauthenticated`). When the pool is full, a new connection takes the place
//! of the *oldest* one, which is closed. So clients that connect and never authenticate can
//! neither hold the session slots nor keep a real client out: a newcomer always gets in,
//! and keeps its place for as long as it takes `cap` more connections to arrive, far longer
//! than a `hello` takes. Every connection also has a deadline (`Config::auth_timeout`).

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use tokio::sync::oneshot;

/// The pool of unauthenticated connections.
#[derive(Debug)]
pub struct PreAuthPool {
    cap: usize,
    waiting: Mutex<VecDeque<(u64, oneshot::Sender<()>)>>,
}

/// A connection's place in the pool; dropping it (after authenticating, or when the
/// connection ends) leaves the pool.
#[derive(Debug)]
pub struct Ticket {
    pool: Arc<PreAuthPool>,
    id: u64,
    evicted: oneshot::Receiver<()>,
}

impl PreAuthPool {
    /// A pool of at most `cap` connections (at least one).
    pub fn new(cap: usize) -> Arc<PreAuthPool> {
        Arc::new(PreAuthPool {
            cap: cap.max(1),
            waiting: Mutex::new(VecDeque::new()),
        })
    }

    /// Admits connection `id`, closing the oldest waiting connection if the pool is full.
    pub fn admit(self: &Arc<Self>, id: u64) -> Ticket {
        let (tx, rx) = oneshot::channel();
        let mut waiting = self.lock();
        while waiting.len() >= self.cap {
            if let Some((old, evict)) = waiting.pop_front() {
                tracing::debug!(
                    evicted = old,
                    "unauthenticated pool full; closing the oldest"
                );
                let _ = evict.send(());
            }
        }
        waiting.push_back((id, tx));
        Ticket {
            pool: self.clone(),
            id,
            evicted: rx,
        }
    }

    /// Connections waiting now.
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    /// Whether none is waiting.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, VecDeque<(u64, oneshot::Sender<()>)>> {
        self.waiting.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Ticket {
    /// Completes when a newer connection has taken this one's place.
    pub async fn evicted(&mut self) {
        // A dropped sender without a send cannot happen while the ticket is in the pool;
        // treat it as eviction all the same.
        let _ = (&mut self.evicted).await;
    }
}

impl Drop for Ticket {
    fn drop(&mut self) {
        let mut waiting = self.pool.lock();
        if let Some(i) = waiting.iter().position(|(id, _)| *id == self.id) {
            waiting.remove(i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn the_oldest_is_evicted_when_full() {
        let pool = PreAuthPool::new(2);
        let mut a = pool.admit(1);
        let b = pool.admit(2);
        assert_eq!(pool.len(), 2);
        let _c = pool.admit(3);
        assert_eq!(pool.len(), 2);
        tokio::time::timeout(std::time::Duration::from_secs(5), a.evicted())
            .await
            .expect("the oldest is told to go");
        drop(b);
        assert_eq!(pool.len(), 1);
        drop(a);
        assert_eq!(pool.len(), 1);
    }
}
