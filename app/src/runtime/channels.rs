//! Bounded channels between the loop's threads, where the newest value wins.
//!
//! The loop of the paper's Figure 1 runs perception at camera rate and control at 100 Hz; a slow
//! stage must never make a fast one wait or build up a backlog. So no channel here is
//! unbounded:
//!
//! - [`Slot`]: one value. `publish` replaces what is there (counting what was overwritten
//!   unread); the reader either takes it ([`Slot::take`], [`Slot::wait_take`]: the perception
//!   thread takes the newest frame and skips the ones it was too slow for) or peeks at it
//!   ([`Slot::latest`]: the control thread uses the newest result at every tick until a newer
//!   one comes). Every value carries a sequence number so a reader can tell a new value from one
//!   it has already seen.
//! - [`BoundedQueue`]: up to `capacity` values in order; a push onto a full queue drops the
//!   oldest (counted). For parameter updates and display events, where order matters but a
//!   reader that has fallen far behind only needs the newest.
//!
//! Both close: `close` wakes every waiter, later publishes are dropped, and waiting on a closed
//! channel returns at once. A poisoned lock (a thread panicked while holding it) is recovered:
//! the value behind it is plain data and stays valid.

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Counters of a channel.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChannelStats {
    /// Values published (pushed).
    pub published: u64,
    /// Values read (taken or popped).
    pub taken: u64,
    /// Values replaced or dropped before anyone read them.
    pub overwritten: u64,
    /// Publishes refused because the channel was closed.
    pub refused: u64,
}

#[derive(Debug)]
struct SlotState<T> {
    value: Option<(u64, T)>,
    seq: u64,
    closed: bool,
    stats: ChannelStats,
}

/// A newest-wins slot holding at most one value (see the module docs). Cloning gives another
/// handle to the same slot.
#[derive(Debug)]
pub struct Slot<T> {
    inner: Arc<(Mutex<SlotState<T>>, Condvar)>,
}

impl<T> Clone for Slot<T> {
    fn clone(&self) -> Self {
        Self { inner: Arc::clone(&self.inner) }
    }
}

impl<T> Default for Slot<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// What [`Slot::wait_take`] found.
#[derive(Clone, Debug, PartialEq)]
pub enum SlotWait<T> {
    /// A value, with its sequence number.
    Value(u64, T),
    /// Nothing arrived before the timeout.
    TimedOut,
    /// The slot is closed (and empty).
    Closed,
}

impl<T> Slot<T> {
    /// An empty, open slot.
    pub fn new() -> Self {
        let state = SlotState { value: None, seq: 0, closed: false, stats: ChannelStats::default() };
        Self { inner: Arc::new((Mutex::new(state), Condvar::new())) }
    }

    /// Puts `value` in the slot, replacing an unread one, and wakes a waiting reader. Returns
    /// its sequence number (1, 2, ...), or `None` when the slot is closed (the value is dropped).
    pub fn publish(&self, value: T) -> Option<u64> {
        let (m, cv) = &*self.inner;
        let mut s = lock(m);
        if s.closed {
            s.stats.refused += 1;
            return None;
        }
        s.seq += 1;
        let seq = s.seq;
        if s.value.replace((seq, value)).is_some() {
            s.stats.overwritten += 1;
        }
        s.stats.published += 1;
        drop(s);
        cv.notify_all();
        Some(seq)
    }

    /// Takes the value if there is one.
    pub fn take(&self) -> Option<(u64, T)> {
        let mut s = lock(&self.inner.0);
        let v = s.value.take();
        if v.is_some() {
            s.stats.taken += 1;
        }
        v
    }

    /// Waits up to `timeout` for a value and takes it.
    pub fn wait_take(&self, timeout: Duration) -> SlotWait<T> {
        let (m, cv) = &*self.inner;
        let deadline = Instant::now() + timeout;
        let mut s = lock(m);
        loop {
            if let Some((seq, v)) = s.value.take() {
                s.stats.taken += 1;
                return SlotWait::Value(seq, v);
            }
            if s.closed {
                return SlotWait::Closed;
            }
            let now = Instant::now();
            if now >= deadline {
                return SlotWait::TimedOut;
            }
            s = cv.wait_timeout(s, deadline - now).unwrap_or_else(PoisonError::into_inner).0;
        }
    }

    /// Closes the slot: waiters wake, later publishes are refused. A value already in it can
    /// still be taken.
    pub fn close(&self) {
        let (m, cv) = &*self.inner;
        lock(m).closed = true;
        cv.notify_all();
    }

    /// True once closed.
    pub fn is_closed(&self) -> bool {
        lock(&self.inner.0).closed
    }

    /// The sequence number of the newest value published (0 before the first).
    pub fn seq(&self) -> u64 {
        lock(&self.inner.0).seq
    }

    /// The counters.
    pub fn stats(&self) -> ChannelStats {
        lock(&self.inner.0).stats
    }
}

impl<T: Clone> Slot<T> {
    /// A copy of the value in the slot, with its sequence number, leaving it there.
    pub fn latest(&self) -> Option<(u64, T)> {
        lock(&self.inner.0).value.clone()
    }
}

#[derive(Debug)]
struct QueueState<T> {
    items: VecDeque<T>,
    capacity: usize,
    closed: bool,
    stats: ChannelStats,
}

/// A bounded FIFO queue; pushing onto a full queue drops the oldest value (see the module
/// docs). Cloning gives another handle to the same queue.
#[derive(Debug)]
pub struct BoundedQueue<T> {
    inner: Arc<Mutex<QueueState<T>>>,
}

impl<T> Clone for BoundedQueue<T> {
    fn clone(&self) -> Self {
        Self { inner: Arc::clone(&self.inner) }
    }
}

impl<T> BoundedQueue<T> {
    /// An empty queue holding at most `capacity` values (0 is taken as 1).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            inner: Arc::new(Mutex::new(QueueState {
                items: VecDeque::with_capacity(capacity),
                capacity,
                closed: false,
                stats: ChannelStats::default(),
            })),
        }
    }

    /// Appends `value`, dropping the oldest when full. Returns false (and drops `value`) when
    /// the queue is closed.
    pub fn push(&self, value: T) -> bool {
        let mut q = lock(&self.inner);
        if q.closed {
            q.stats.refused += 1;
            return false;
        }
        if q.items.len() >= q.capacity {
            q.items.pop_front();
            q.stats.overwritten += 1;
        }
        q.items.push_back(value);
        q.stats.published += 1;
        true
    }

    /// Removes and returns every value held, oldest first.
    pub fn drain(&self) -> Vec<T> {
        let mut q = lock(&self.inner);
        let out: Vec<T> = q.items.drain(..).collect();
        q.stats.taken += out.len() as u64;
        out
    }

    /// Values held now.
    pub fn len(&self) -> usize {
        lock(&self.inner).items.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The capacity.
    pub fn capacity(&self) -> usize {
        lock(&self.inner).capacity
    }

    /// Refuses later pushes; values held can still be drained.
    pub fn close(&self) {
        lock(&self.inner).closed = true;
    }

    /// The counters.
    pub fn stats(&self) -> ChannelStats {
        lock(&self.inner).stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slot_keeps_only_the_newest_and_counts_what_was_skipped() {
        let slot = Slot::new();
        assert_eq!(slot.take(), None);
        assert_eq!(slot.publish(1), Some(1));
        assert_eq!(slot.publish(2), Some(2));
        assert_eq!(slot.publish(3), Some(3));
        assert_eq!(slot.latest(), Some((3, 3)));
        assert_eq!(slot.take(), Some((3, 3)));
        assert_eq!(slot.take(), None);
        let s = slot.stats();
        assert_eq!((s.published, s.taken, s.overwritten), (3, 1, 2));
        assert_eq!(slot.seq(), 3);
    }

    #[test]
    fn slot_wakes_a_waiter_and_close_always_returns() {
        let slot: Slot<u32> = Slot::new();
        assert_eq!(slot.wait_take(Duration::from_millis(5)), SlotWait::TimedOut);
        let writer = slot.clone();
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(20));
            writer.publish(7);
        });
        assert_eq!(slot.wait_take(Duration::from_secs(5)), SlotWait::Value(1, 7));
        t.join().expect("writer thread");
        let waiter = slot.clone();
        let t = std::thread::spawn(move || waiter.wait_take(Duration::from_secs(30)));
        std::thread::sleep(Duration::from_millis(20));
        let start = Instant::now();
        slot.close();
        assert_eq!(t.join().expect("waiter thread"), SlotWait::Closed);
        assert!(start.elapsed() < Duration::from_secs(5));
        assert_eq!(slot.publish(9), None);
        assert_eq!(slot.stats().refused, 1);
    }

    #[test]
    fn queue_is_bounded_and_drops_the_oldest() {
        let q = BoundedQueue::new(3);
        for i in 0..5 {
            assert!(q.push(i));
        }
        assert_eq!(q.len(), 3);
        assert_eq!(q.drain(), vec![2, 3, 4]);
        assert!(q.is_empty());
        let s = q.stats();
        assert_eq!((s.published, s.taken, s.overwritten), (5, 3, 2));
        q.close();
        assert!(!q.push(9));
        assert_eq!(BoundedQueue::<u8>::new(0).capacity(), 1);
    }
}
