//! A global allocator that counts the allocations of each thread, for the tests that prove a real-time path
//! (the driver tick, an MPC iteration, a GP prediction, a belief update) allocates nothing.
//!
//! Only the calling thread's own allocations count, so the test harness's threads (which allocate whenever they
//! like) cannot make such a test fail. In the test binary:
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: comanip_alloc_counter::Counting = comanip_alloc_counter::Counting;
//!
//! let before = comanip_alloc_counter::this_thread();
//! hot_path();
//! assert_eq!(comanip_alloc_counter::this_thread() - before, 0);
//! ```
// A global allocator is an `unsafe impl`; each call is forwarded unchanged to the system allocator.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    // Const-initialised and without a destructor: reading it never allocates and never fails.
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
}

/// Allocations (and reallocations) made by the calling thread so far.
pub fn this_thread() -> u64 {
    ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
}

/// The system allocator, counting each thread's allocations; install it with `#[global_allocator]`.
pub struct Counting;

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[global_allocator]
    static GLOBAL: Counting = Counting;

    #[test]
    fn counts_this_threads_allocations_only() {
        let before = this_thread();
        let v: Vec<u64> = Vec::with_capacity(16);
        assert_eq!(this_thread() - before, 1);
        drop(v);
        // Another thread allocating meanwhile does not count here.
        let barrier = std::sync::Arc::new(std::sync::Barrier::new(2));
        let b = std::sync::Arc::clone(&barrier);
        let other = std::thread::spawn(move || {
            b.wait();
            for i in 0..100u8 {
                drop(std::hint::black_box(vec![i; 64]));
            }
            b.wait();
        });
        let before = this_thread();
        barrier.wait();
        barrier.wait();
        assert_eq!(this_thread() - before, 0);
        other.join().ok();
    }
}
