//! `ActiveSetSolver::solve` allocates nothing after set-up: counted by a
//! global allocator that tallies allocations made on the current thread.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use common::*;
use puma_mpc::qp::{ActiveSetSettings, ActiveSetSolver, DenseRhs, QpData, QpSolver, QpStatus};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

struct CountingAllocator;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn allocations() -> usize {
    ALLOCATIONS.with(|a| a.get())
}

#[test]
fn solves_after_set_up_do_not_allocate() {
    let c = fixture_common();
    let steps: Vec<FixtureStep> = FIXTURE_STEPS.iter().map(|&k| fixture_step(k)).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let random = random_qp(&mut rng, &[6, 6, 6, 7], 30);
    let split = QpData {
        hessian: c.hessian.clone(),
        constraints: c.constraints.clone(),
        row_groups: per_joint_groups(c.m, c.p),
    };
    let coupled = QpData {
        row_groups: vec![],
        ..split.clone()
    };
    for data in [&split, &coupled] {
        let mut solver = ActiveSetSolver::new(data, ActiveSetSettings::default()).unwrap();
        let mut theta = vec![0.0; data.n_var()];
        solver.solve(&steps[0].q, &DenseRhs(&steps[0].omega), false, &mut theta);
        let before = allocations();
        let mut active_seen = 0;
        for round in 0..20 {
            for step in &steps {
                let info =
                    solver.solve(&step.q, &DenseRhs(&step.omega), round % 2 == 0, &mut theta);
                assert_eq!(info.status, QpStatus::Optimal);
                active_seen += info.n_active;
            }
        }
        assert_eq!(allocations() - before, 0, "solve allocated");
        assert!(active_seen > 0);
    }
    let mut solver = ActiveSetSolver::new(&random.data, ActiveSetSettings::default()).unwrap();
    let mut theta = vec![0.0; random.data.n_var()];
    solver.solve(&random.q, &DenseRhs(&random.omega), false, &mut theta);
    let before = allocations();
    for _ in 0..100 {
        solver.solve(&random.q, &DenseRhs(&random.omega), false, &mut theta);
    }
    assert_eq!(allocations() - before, 0, "solve allocated");
}
