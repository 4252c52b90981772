//! Allocation accounting of the command path outside the core: encoding into the publisher's reused buffer
//! must allocate nothing; what zenoh's `put` allocates per sample is measured and printed (it copies the
//! payload into its own buffer).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use comanip_bus::{Bus, ConnectArgs};
use comanip_protocol::msgs::RobotCommand;
use comanip_protocol::ros::{Header, Time};
use comanip_protocol::{encode_into, streams};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn encoding_a_command_into_a_reused_buffer_allocates_nothing() {
    let mut msg = RobotCommand {
        header: Header::new(Time::default(), "base"),
        ..RobotCommand::default()
    };
    let mut buffer = Vec::with_capacity(256);
    encode_into(&msg, &mut buffer).expect("valid");
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for k in 0..1000u64 {
        msg.header.stamp = Time::from_nanos(k * 1_000_000);
        msg.pose.position.x = k as f64 * 1e-4;
        msg.sequence = k;
        encode_into(&msg, &mut buffer).expect("valid");
    }
    assert_eq!(ALLOCATIONS.load(Ordering::Relaxed) - before, 0);

    // What the whole publish costs in allocations (zenoh's share is outside our control).
    let bus = Bus::open(&ConnectArgs::in_process()).expect("bus");
    let _sub = bus.channel(&streams::ROBOT_COMMAND, 4096).expect("sub");
    let mut publisher = bus.publisher(&streams::ROBOT_COMMAND).expect("pub");
    std::thread::sleep(std::time::Duration::from_millis(200));
    publisher.put(&msg).expect("put");
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let n = 1000;
    for k in 0..n {
        msg.sequence = k;
        publisher.put(&msg).expect("put");
    }
    let per_put = (ALLOCATIONS.load(Ordering::Relaxed) - before) as f64 / n as f64;
    eprintln!(
        "Publisher::put of a RobotCommand with one local subscriber: {per_put:.1} allocations per call"
    );
}
