//! Evaluating the arm and decimating allocate nothing. One test in this binary: the counting allocator sees
//! every thread.
#![allow(unsafe_code)] // A counting global allocator needs `unsafe impl GlobalAlloc`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use comanip_ergonomics::{ArmEvaluator, Decimator};
use comanip_models::HumanArm;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn evaluation_does_not_allocate() {
    let e = ArmEvaluator::new(HumanArm::default(), [1.0; 4]);
    let mut d = Decimator::new(100.0);
    let mut acc = 0.0;
    let before = ALLOCS.load(Ordering::SeqCst);
    for i in 0..5000u64 {
        let s = i as f64 * 1e-3;
        if d.due(i * 1_000_000) {
            // In and out of reach.
            let snap = e.evaluate(&[1.0 - s * 0.2, 0.1, 0.4], &[2.0, 3.0, 10.0]);
            acc += snap.cost + snap.manipulability;
        }
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert!(acc.is_finite() && acc > 0.0);
    assert_eq!(after - before, 0, "the arm evaluation allocated");
}
