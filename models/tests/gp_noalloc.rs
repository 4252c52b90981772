//! `ForceModel::predict_into` of the GP model allocates nothing (it runs inside the planner's iteration).
#![allow(unsafe_code)] // A counting global allocator needs `unsafe impl GlobalAlloc`.
#![allow(clippy::unwrap_used)] // Test helpers fail loudly on bad fixtures.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use comanip_models::{
    FitSettings, ForceModel, ForcePrediction, HingeSide, MeanSpec, SyntheticContact, fit_mode,
};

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
fn prediction_does_not_allocate() {
    let mut s = FitSettings::new(3, 3);
    s.means[2] = MeanSpec::Hinge {
        input: 2,
        side: Some(HingeSide::Below),
    };
    s.starts = 1;
    let model = fit_mode(
        "press",
        &SyntheticContact::default().demonstrations().unwrap(),
        &s,
    )
    .unwrap();
    let mut out = ForcePrediction::zeros(3, 3);
    let before = ALLOCS.load(Ordering::SeqCst);
    let mut acc = 0.0;
    for i in 0..1000 {
        let x = [0.45 + 1e-4 * i as f64, 0.0, -0.36 + 4e-5 * i as f64];
        model.predict_into(&x, &mut out);
        acc += out.mean[2] + out.variance[0];
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert!(acc.is_finite());
    assert_eq!(after - before, 0, "predict_into allocated");
}
