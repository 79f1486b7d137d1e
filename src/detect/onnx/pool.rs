//! Sessions of one model, shared by every stream that uses it. ONNX Runtime's `Session::run`
//! takes `&mut self`, so a single session serialises all streams whatever the number of
//! workers; the pool lends each call a session of its own and opens another one (up to `max`)
//! when all are busy, so workers infer in parallel. The time a call waits for a session is
//! returned apart from the run, so latency reports do not count contention as inference.

use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

type Open<T> = Box<dyn Fn() -> Result<T, String> + Send + Sync>;

pub struct Pool<T> {
    state: Mutex<State<T>>,
    returned: Condvar,
    max: usize,
    open: Open<T>,
}

struct State<T> {
    idle: Vec<T>,
    /// Sessions that exist (idle or lent).
    opened: usize,
}

impl<T> Pool<T> {
    /// A pool holding `first` that opens up to `max - 1` more with `open` (`max` >= 1).
    pub fn new(
        first: T,
        max: usize,
        open: impl Fn() -> Result<T, String> + Send + Sync + 'static,
    ) -> Self {
        Self {
            state: Mutex::new(State {
                idle: vec![first],
                opened: 1,
            }),
            returned: Condvar::new(),
            max: max.max(1),
            open: Box::new(open),
        }
    }

    /// Runs `f` on a free session; returns its result and how long the call waited for the
    /// session (including opening one).
    pub fn run<R>(&self, f: impl FnOnce(&mut T) -> R) -> Result<(R, Duration), String> {
        let start = Instant::now();
        let mut lent = Lent {
            pool: self,
            item: Some(self.take()?),
        };
        let waited = start.elapsed();
        let item = lent.item.as_mut().expect("set above");
        Ok((f(item), waited))
    }

    /// Sessions opened so far.
    pub fn opened(&self) -> usize {
        self.lock().opened
    }

    fn lock(&self) -> MutexGuard<'_, State<T>> {
        // A panic while holding the lock cannot leave the list half-changed.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn take(&self) -> Result<T, String> {
        let mut state = self.lock();
        loop {
            if let Some(item) = state.idle.pop() {
                return Ok(item);
            }
            if state.opened < self.max {
                state.opened += 1;
                drop(state);
                // Opened outside the lock: loading takes milliseconds, other calls go on.
                return (self.open)().inspect_err(|_| self.lock().opened -= 1);
            }
            state = self.returned.wait(state).unwrap_or_else(|p| p.into_inner());
        }
    }
}

/// A lent session; goes back to the pool when dropped, also when the call panicked (a
/// session is not left inconsistent by a panic in our decoding code).
struct Lent<'a, T> {
    pool: &'a Pool<T>,
    item: Option<T>,
}

impl<T> Drop for Lent<'_, T> {
    fn drop(&mut self) {
        if let Some(item) = self.item.take() {
            self.pool.lock().idle.push(item);
            self.pool.returned.notify_one();
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::mpsc;
    use std::thread;

    use super::*;

    fn counting_pool(max: usize) -> (Arc<Pool<usize>>, Arc<AtomicUsize>) {
        let made = Arc::new(AtomicUsize::new(1));
        let m = Arc::clone(&made);
        let pool = Pool::new(0, max, move || Ok(m.fetch_add(1, Ordering::SeqCst)));
        (Arc::new(pool), made)
    }

    /// Lends a session to another thread and keeps it until told to finish; returns that
    /// thread, the sender that finishes it and the lent session.
    fn hold<T: Copy + Send + 'static>(
        pool: &Arc<Pool<T>>,
    ) -> (thread::JoinHandle<()>, mpsc::Sender<()>, T) {
        let (release_tx, release_rx) = mpsc::channel::<()>();
        let (inside_tx, inside_rx) = mpsc::channel::<T>();
        let pool = Arc::clone(pool);
        let a = thread::spawn(move || {
            pool.run(|s| {
                inside_tx.send(*s).unwrap();
                release_rx.recv().unwrap();
            })
            .unwrap();
        });
        (a, release_tx, inside_rx.recv().unwrap())
    }

    #[test]
    fn one_caller_reuses_the_first_session() {
        let (pool, _) = counting_pool(4);
        for _ in 0..10 {
            let (id, _) = pool.run(|s| *s).unwrap();
            assert_eq!(id, 0);
        }
        assert_eq!(pool.opened(), 1);
    }

    #[test]
    fn concurrent_callers_get_sessions_of_their_own_up_to_max() {
        let (pool, _) = counting_pool(2);
        // Caller A holds session 0 until told to finish; caller B must get a second session
        // meanwhile instead of waiting for A.
        let (a, release_tx, held) = hold(&pool);
        let (other, _) = pool.run(|s| *s).unwrap();
        assert_ne!(held, other);
        assert_eq!(pool.opened(), 2);
        release_tx.send(()).unwrap();
        a.join().unwrap();
    }

    #[test]
    fn callers_beyond_max_wait_and_the_wait_is_reported() {
        let (pool, _) = counting_pool(1);
        let (a, release_tx, _) = hold(&pool);
        let b = {
            let pool = Arc::clone(&pool);
            thread::spawn(move || pool.run(|s| *s).unwrap())
        };
        thread::sleep(Duration::from_millis(50));
        release_tx.send(()).unwrap();
        a.join().unwrap();
        let (id, waited) = b.join().unwrap();
        assert_eq!(id, 0);
        assert!(waited >= Duration::from_millis(40), "waited {waited:?}");
        assert_eq!(pool.opened(), 1);
    }

    #[test]
    fn a_failed_open_is_not_counted_and_a_later_call_may_retry() {
        let fail = Arc::new(AtomicUsize::new(1));
        let f = Arc::clone(&fail);
        let pool = Arc::new(Pool::new(0usize, 2, move || {
            if f.load(Ordering::SeqCst) > 0 {
                Err("no memory".to_string())
            } else {
                Ok(7)
            }
        }));
        let (a, release_tx, _) = hold(&pool);
        assert_eq!(pool.run(|s| *s).unwrap_err(), "no memory");
        assert_eq!(pool.opened(), 1);
        fail.store(0, Ordering::SeqCst);
        assert_eq!(pool.run(|s| *s).unwrap().0, 7);
        release_tx.send(()).unwrap();
        a.join().unwrap();
    }

    #[test]
    fn a_panicking_call_returns_its_session() {
        let (pool, _) = counting_pool(1);
        let p = Arc::clone(&pool);
        let r = thread::spawn(move || p.run(|_| panic!("decode bug"))).join();
        assert!(r.is_err());
        let (id, _) = pool.run(|s| *s).unwrap();
        assert_eq!(id, 0);
    }
}
