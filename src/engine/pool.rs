//! Working buffers kept from step to step: a pass lends one to each rayon job (with
//! `for_each_init(|| pool.lend(), ...)`) and gets it back when the job ends, so that the
//! buffers grow to the run once instead of being allocated again at every step.
//!
//! rayon makes a job per split of a loop, a few dozen a pass, and a job runs to its end
//! on one thread (the passes' closures start no parallel work of their own), so a pool
//! holds about one buffer per thread; a lock per job is nothing against its work.

use std::ops::{Deref, DerefMut};
use std::sync::{Mutex, PoisonError};

/// Buffers of type `T` not lent out at the moment.
pub struct Pool<T> {
    free: Mutex<Vec<T>>,
}

impl<T> Default for Pool<T> {
    fn default() -> Self {
        Pool {
            free: Mutex::new(Vec::new()),
        }
    }
}

/// A copy starts empty: what a pool holds is scratch, not state.
impl<T> Clone for Pool<T> {
    fn clone(&self) -> Self {
        Pool::default()
    }
}

impl<T> std::fmt::Debug for Pool<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pool")
            .field("free", &self.free().len())
            .finish()
    }
}

impl<T> Pool<T> {
    /// The free list. A job that panicked while holding the lock left it whole (pushes and
    /// pops do not panic midway), so a poisoned lock is still a valid list.
    fn free(&self) -> std::sync::MutexGuard<'_, Vec<T>> {
        self.free.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

impl<T: Default> Pool<T> {
    /// A buffer from the pool, or a new one if all are lent out; it comes back on drop.
    pub fn lend(&self) -> Lent<'_, T> {
        let item = self.free().pop().unwrap_or_default();
        Lent {
            pool: self,
            item: Some(item),
        }
    }
}

/// A buffer lent by a `Pool`, given back when dropped.
pub struct Lent<'a, T> {
    pool: &'a Pool<T>,
    /// Always `Some` until the drop takes it.
    item: Option<T>,
}

impl<T> Deref for Lent<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.item
            .as_ref()
            .expect("a lent buffer is held until dropped")
    }
}

impl<T> DerefMut for Lent<'_, T> {
    fn deref_mut(&mut self) -> &mut T {
        self.item
            .as_mut()
            .expect("a lent buffer is held until dropped")
    }
}

impl<T> Drop for Lent<'_, T> {
    fn drop(&mut self) {
        if let Some(item) = self.item.take() {
            self.pool.free().push(item);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    #[test]
    fn buffers_come_back_and_are_lent_again() {
        let pool: Pool<Vec<u64>> = Pool::default();
        {
            let mut a = pool.lend();
            a.reserve(100);
            let b = pool.lend();
            assert_eq!(b.capacity(), 0, "a buffer lent out is not lent twice");
        }
        // Both came back; the grown one is lent again with its capacity.
        let grown = (0..2).map(|_| pool.lend().capacity()).max();
        assert!(grown >= Some(100));
        // A parallel loop over rayon's jobs leaves at most one buffer per job in flight,
        // and a second loop finds them grown.
        let work = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let pass = || {
            let fresh = std::sync::atomic::AtomicUsize::new(0);
            (0..10_000).into_par_iter().for_each_init(
                || pool.lend(),
                |buffer, i| {
                    if buffer.capacity() == 0 {
                        fresh.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    }
                    buffer.clear();
                    buffer.extend(0..64 + i % 3);
                },
            );
            fresh.into_inner()
        };
        work.install(|| {
            pass();
            let held = pool.free().len();
            assert!(held <= 2 + 2, "{held} buffers for 2 threads");
            assert_eq!(pass(), 0, "the second pass allocated buffers");
        });
    }
}
