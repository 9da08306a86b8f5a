//! Independent, CPU-bound checks run a few at a time inside one test.
//!
//! libtest runs tests in parallel, but a test that loops over many
//! independent cases (the docs check's shell blocks, the qp binary's
//! closed-loop sequences) runs them one after another: on CI's two cores
//! the longest such test is then a binary's wall time on its own.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// `f` of every item, `workers` at a time, handed out in the items' order;
/// the results in that order. A panic in `f` fails the caller, as it would
/// in a plain loop (after the other workers finish their items).
pub fn map_in_parallel<T: Sync, R: Send>(
    items: &[T],
    workers: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let results: Vec<Mutex<Option<R>>> = items.iter().map(|_| Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..workers.clamp(1, items.len().max(1)) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(i) else { break };
                let r = f(item);
                *results[i].lock().unwrap() = Some(r);
            });
        }
    });
    results
        .into_iter()
        .map(|r| r.into_inner().unwrap().expect("every item was mapped"))
        .collect()
}
