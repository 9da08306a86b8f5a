//! The hot paths allocate nothing: the model, the QP solver, the MPC step,
//! the closed-loop sample and the real-time loop, each counted by one
//! global allocator that tallies the allocations of the current thread.
//!
//! Per thread, because the harness runs these tests in parallel: a test
//! counts only what its own thread (or the loop thread it watches) does.

#[path = "../common/run_from_root.rs"]
mod run_from_root;

#[path = "../common/closed_loop.rs"]
mod closed_loop;
#[path = "../common/mod.rs"]
mod common;
#[path = "../common/fake_fci.rs"]
mod fake_fci;

mod control_loop_alloc;
mod hw_no_alloc;
mod mpc_no_alloc;
mod qp_alloc;
mod robot_no_alloc;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the slot may be gone while a thread shuts down.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations (and reallocations) made so far on this thread.
pub fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

/// Allocations made on this thread while `f` runs.
pub fn allocations_in(f: impl FnOnce()) -> usize {
    let before = allocations();
    f();
    allocations() - before
}
