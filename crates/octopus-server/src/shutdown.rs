//! The shutdown signal, as in mini-redis.
//!
//! The listener holds a `broadcast::Sender<()>`; every connection handler
//! holds a [`Shutdown`] wrapping a receiver. Dropping the sender (or sending
//! on it) tells every handler to stop after its current request.

use tokio::sync::broadcast;

/// Listens for the server's shutdown signal.
#[derive(Debug)]
pub struct Shutdown {
    /// Set once the signal has been seen, so `recv` returns at once after.
    is_shutdown: bool,
    notify: broadcast::Receiver<()>,
}

impl Shutdown {
    /// Wraps a receiver of the listener's broadcast channel.
    pub fn new(notify: broadcast::Receiver<()>) -> Shutdown {
        Shutdown {
            is_shutdown: false,
            notify,
        }
    }

    /// Whether the signal has been received.
    pub fn is_shutdown(&self) -> bool {
        self.is_shutdown
    }

    /// Waits for the signal (returns immediately if it was already seen).
    /// Cancel safe.
    pub async fn recv(&mut self) {
        if self.is_shutdown {
            return;
        }
        // A lagged or closed channel also means "stop": only one value is
        // ever sent, and dropping the sender is the usual way to signal.
        let _ = self.notify.recv().await;
        self.is_shutdown = true;
    }
}
