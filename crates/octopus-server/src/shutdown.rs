//! Shutdown: the signal handlers wait for, and the set of running connection tasks.
//!
//! As in mini-redis, every handler holds a [`Shutdown`] and stops after its current request
//! once it fires. Unlike mini-redis, the server does not wait for handlers forever: [`Tasks`]
//! keeps an abort handle of every connection task, so what is still running when the grace
//! period ends is cancelled (dropping a task drops its work in flight, see
//! [`crate::exec`]).

use std::collections::HashMap;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{watch, Notify};
use tokio::task::AbortHandle;

/// A handler's view of the shutdown signal.
#[derive(Debug, Clone)]
pub struct Shutdown {
    draining: watch::Receiver<bool>,
}

impl Shutdown {
    /// True once shutdown has been signalled.
    pub fn is_shutdown(&self) -> bool {
        *self.draining.borrow()
    }

    /// Completes once shutdown is signalled (at once if it already was).
    pub async fn recv(&mut self) {
        // An error means the sender is gone, which also means "stop".
        let _ = self.draining.wait_for(|&d| d).await;
    }
}

#[derive(Debug, Default)]
struct Registry {
    running: HashMap<u64, AbortHandle>,
    next_detached: u64,
}

/// Takes a task out of the registry when it ends, however it ends.
struct Unregister {
    tasks: Tasks,
    id: u64,
}

impl Drop for Unregister {
    fn drop(&mut self) {
        self.tasks.lock().running.remove(&self.id);
        self.tasks.finished.notify_waiters();
    }
}

/// The connection tasks of a server.
#[derive(Debug, Clone)]
pub struct Tasks {
    registry: Arc<Mutex<Registry>>,
    finished: Arc<Notify>,
    draining: Arc<watch::Sender<bool>>,
}

impl Default for Tasks {
    fn default() -> Self {
        Tasks::new()
    }
}

impl Tasks {
    /// No tasks, not draining.
    pub fn new() -> Tasks {
        let (tx, _) = watch::channel(false);
        Tasks {
            registry: Arc::default(),
            finished: Arc::new(Notify::new()),
            draining: Arc::new(tx),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Registry> {
        self.registry.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A handle on the shutdown signal for a new handler.
    pub fn shutdown(&self) -> Shutdown {
        Shutdown {
            draining: self.draining.subscribe(),
        }
    }

    /// Spawns connection task `id`; it leaves the set when it ends.
    pub fn spawn(&self, id: u64, task: impl Future<Output = ()> + Send + 'static) {
        let tasks = self.clone();
        // Hold the lock while spawning, so the task cannot end (and unregister) before it
        // is registered.
        let mut registry = self.lock();
        let handle = tokio::spawn(async move {
            // Dropped when the task ends or is aborted.
            let _unregister = Unregister { tasks, id };
            task.await;
        });
        registry.running.insert(id, handle.abort_handle());
    }

    /// Spawns a short task that is not a session (a `busy` reply), tracked the same way.
    pub fn spawn_detached(&self, task: impl Future<Output = ()> + Send + 'static) {
        let id = {
            let mut registry = self.lock();
            registry.next_detached += 1;
            u64::MAX - registry.next_detached
        };
        self.spawn(id, task);
    }

    /// Tasks running now.
    pub fn len(&self) -> usize {
        self.lock().running.len()
    }

    /// Whether none is running.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Signals every handler to stop after its current request.
    pub fn drain(&self) {
        self.draining.send_replace(true);
    }

    /// Waits until every task has ended, for at most `limit`; true if they all did.
    pub async fn wait(&self, limit: Duration) -> bool {
        let all_done = async {
            loop {
                let notified = self.finished.notified();
                if self.is_empty() {
                    return;
                }
                // A task that ends between the check and here has notified nobody; the
                // timeout below bounds the wait, and the next end wakes us anyway.
                let _ = tokio::time::timeout(Duration::from_millis(100), notified).await;
            }
        };
        tokio::time::timeout(limit, all_done).await.is_ok()
    }

    /// Cancels every task still running; returns how many there were. A cancelled task is
    /// dropped at its next await point, which drops its work in flight.
    pub fn abort_all(&self) -> usize {
        let registry = self.lock();
        for handle in registry.running.values() {
            handle.abort();
        }
        registry.running.len()
    }
}
