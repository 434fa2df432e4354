//! A latest-value slot: the hand-off between two threads that drops stale values.
//!
//! The producer [`Slot::put`]s, replacing a value the consumer has not taken yet (and
//! counting it as dropped); the consumer [`Slot::wait_take`]s, sleeping on a condition
//! variable until a value comes, the slot closes, or a timeout passes. So a slow
//! consumer sees the newest value and nothing queues: the slot holds at most one.
//! Closing wakes every waiter; it is how the threads of the live app are told to stop.
//!
//! ```
//! use facemirror::slot::{Slot, Taken};
//! use std::time::Duration;
//! let slot = Slot::new();
//! slot.put(1);
//! slot.put(2); // 1 was never taken: dropped
//! assert_eq!(slot.wait_take(Duration::ZERO), Taken::Value(2));
//! assert_eq!(slot.dropped(), 1);
//! slot.close();
//! assert_eq!(slot.wait_take(Duration::from_secs(1)), Taken::Closed::<i32>);
//! ```

use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// What [`Slot::wait_take`] found.
#[derive(Debug, PartialEq, Eq)]
pub enum Taken<T> {
    Value(T),
    Closed,
    TimedOut,
}

struct Inner<T> {
    value: Option<T>,
    closed: bool,
    put: u64,
    dropped: u64,
}

/// Holds at most one value: the latest put.
pub struct Slot<T> {
    inner: Mutex<Inner<T>>,
    changed: Condvar,
}

impl<T> Default for Slot<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T> Slot<T> {
    pub fn new() -> Self {
        Slot {
            inner: Mutex::new(Inner {
                value: None,
                closed: false,
                put: 0,
                dropped: 0,
            }),
            changed: Condvar::new(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Inner<T>> {
        // A thread that panicked while holding the lock left a value or none: both are
        // fine to go on with.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Stores `value`, replacing one not taken yet. Returns `false` (and drops `value`)
    /// once the slot is closed.
    pub fn put(&self, value: T) -> bool {
        let mut g = self.lock();
        if g.closed {
            return false;
        }
        g.put += 1;
        if g.value.replace(value).is_some() {
            g.dropped += 1;
        }
        drop(g);
        self.changed.notify_all();
        true
    }

    /// Takes the value if there is one, without waiting.
    pub fn take(&self) -> Option<T> {
        self.lock().value.take()
    }

    /// Waits up to `timeout` for a value. A value put before closing is still handed out.
    pub fn wait_take(&self, timeout: Duration) -> Taken<T> {
        let deadline = Instant::now() + timeout;
        let mut g = self.lock();
        loop {
            if let Some(v) = g.value.take() {
                return Taken::Value(v);
            }
            if g.closed {
                return Taken::Closed;
            }
            let now = Instant::now();
            if now >= deadline {
                return Taken::TimedOut;
            }
            g = self
                .changed
                .wait_timeout(g, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// Sleeps for `duration` unless the slot closes first; `true` if it is still open.
    /// (The pacing of a file source: it wakes at once when the app stops.)
    pub fn sleep_while_open(&self, duration: Duration) -> bool {
        let deadline = Instant::now() + duration;
        let mut g = self.lock();
        while !g.closed {
            let now = Instant::now();
            if now >= deadline {
                return true;
            }
            g = self
                .changed
                .wait_timeout(g, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        false
    }

    /// Closes the slot: no more puts, and every waiter wakes.
    pub fn close(&self) {
        self.lock().closed = true;
        self.changed.notify_all();
    }

    pub fn is_closed(&self) -> bool {
        self.lock().closed
    }

    /// Values put so far.
    pub fn put_count(&self) -> u64 {
        self.lock().put
    }

    /// Values replaced before anyone took them.
    pub fn dropped(&self) -> u64 {
        self.lock().dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn a_slow_consumer_sees_the_latest_value_and_the_rest_count_as_dropped() {
        let slot = Slot::new();
        for i in 0..10 {
            assert!(slot.put(i));
        }
        assert_eq!(slot.take(), Some(9));
        assert_eq!(slot.take(), None);
        assert_eq!(slot.put_count(), 10);
        assert_eq!(slot.dropped(), 9);
    }

    #[test]
    fn a_waiter_wakes_on_a_value_from_another_thread() {
        let slot = Arc::new(Slot::new());
        let s = slot.clone();
        let t = std::thread::spawn(move || s.wait_take(Duration::from_secs(10)));
        std::thread::sleep(Duration::from_millis(20));
        slot.put("frame");
        assert_eq!(t.join().unwrap(), Taken::Value("frame"));
    }

    #[test]
    fn closing_wakes_waiters_and_sleepers_at_once() {
        let slot: Arc<Slot<u8>> = Arc::new(Slot::new());
        let (a, b) = (slot.clone(), slot.clone());
        let waiter = std::thread::spawn(move || a.wait_take(Duration::from_secs(30)));
        let sleeper = std::thread::spawn(move || b.sleep_while_open(Duration::from_secs(30)));
        std::thread::sleep(Duration::from_millis(20));
        let start = Instant::now();
        slot.close();
        assert_eq!(waiter.join().unwrap(), Taken::Closed);
        assert!(!sleeper.join().unwrap());
        assert!(start.elapsed() < Duration::from_secs(10));
        assert!(!slot.put(1), "a closed slot takes nothing");
    }

    #[test]
    fn an_empty_open_slot_times_out() {
        let slot: Slot<u8> = Slot::new();
        assert_eq!(slot.wait_take(Duration::from_millis(5)), Taken::TimedOut);
        assert!(slot.sleep_while_open(Duration::from_millis(1)));
    }
}
