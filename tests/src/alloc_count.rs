//! A global allocator that counts, per thread, the heap operations made inside a measured scope.
//!
//! A test binary installs it and wraps the call under test:
//! ```
//! use vesselnav_tests::alloc_count::{count_allocations, CountingAllocator};
//!
//! #[global_allocator]
//! static ALLOC: CountingAllocator = CountingAllocator;
//!
//! fn main() {
//!     let (boxed, seen) = count_allocations(|| Box::new([7u8; 64]));
//!     assert_eq!((seen.ops, seen.bytes), (1, 64));
//!     let (_, seen) = count_allocations(|| drop(boxed));
//!     assert_eq!((seen.ops, seen.bytes), (1, 0)); // a free counts too
//!     let (_, seen) = count_allocations(|| [1.0f32; 64].iter().sum::<f32>());
//!     assert_eq!(seen.ops, 0);
//! }
//! ```
//! The call under test goes into [`count_allocations`] (or [`assert_no_alloc`]). Counting is
//! per thread, so the test harness' own threads (output capture, other tests running in parallel)
//! never show up in a measurement. Every operation counts: `alloc`, `alloc_zeroed`, `realloc` and
//! `dealloc` (freeing memory inside a per-frame call is as much a heap dependency as allocating).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

thread_local! {
    // `const` initialisers without destructors: reading them never allocates, which matters
    // inside the allocator itself.
    static ACTIVE: Cell<bool> = const { Cell::new(false) };
    static OPS: Cell<u64> = const { Cell::new(0) };
    static BYTES: Cell<u64> = const { Cell::new(0) };
}

/// Heap operations observed in one scope.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Allocations {
    /// Number of `alloc`, `alloc_zeroed`, `realloc` and `dealloc` calls.
    pub ops: u64,
    /// Bytes requested by `alloc`, `alloc_zeroed` and `realloc` (new size).
    pub bytes: u64,
}

/// The system allocator, counting the operations of threads inside [`count_allocations`].
pub struct CountingAllocator;

// Counting of every thread's operations ([`count_allocations_all_threads`]).
static ALL_ACTIVE: AtomicBool = AtomicBool::new(false);
static ALL_OPS: AtomicU64 = AtomicU64::new(0);
static ALL_BYTES: AtomicU64 = AtomicU64::new(0);

fn note(bytes: usize) {
    if ALL_ACTIVE.load(Ordering::Relaxed) {
        ALL_OPS.fetch_add(1, Ordering::Relaxed);
        ALL_BYTES.fetch_add(bytes as u64, Ordering::Relaxed);
    }
    // `try_with`: thread-locals may already be gone while a thread shuts down.
    let _ = ACTIVE.try_with(|active| {
        if active.get() {
            let _ = OPS.try_with(|c| c.set(c.get() + 1));
            let _ = BYTES.try_with(|c| c.set(c.get() + bytes as u64));
        }
    });
}

// SAFETY: every method forwards to `System` with the same arguments; the counting touches only
// `const`-initialised thread-locals, which never allocate.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note(0);
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Runs `f` and returns its result with the heap operations this thread made meanwhile.
///
/// Only meaningful in a binary that installs [`CountingAllocator`] as its global allocator;
/// otherwise it always reports zero (the `counter_sees_allocations` test guards against that).
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (R, Allocations) {
    OPS.with(|c| c.set(0));
    BYTES.with(|c| c.set(0));
    ACTIVE.with(|a| a.set(true));
    let r = std::hint::black_box(f());
    ACTIVE.with(|a| a.set(false));
    let seen = Allocations {
        ops: OPS.with(Cell::get),
        bytes: BYTES.with(Cell::get),
    };
    (r, seen)
}

/// Runs `f` and panics, naming `what`, if it made any heap operation; returns its result.
pub fn assert_no_alloc<R>(what: &str, f: impl FnOnce() -> R) -> R {
    let (r, seen) = count_allocations(f);
    assert_eq!(
        seen,
        Allocations::default(),
        "{what} used the heap ({} operations, {} bytes)",
        seen.ops,
        seen.bytes
    );
    r
}

/// Runs `f` and returns its result with the heap operations that every thread of the process
/// made meanwhile: for calls that hand work to other threads (a thread pool). Only meaningful
/// in a test binary whose other threads are idle meanwhile (one test in the binary, nothing
/// printed inside `f`).
pub fn count_allocations_all_threads<R>(f: impl FnOnce() -> R) -> (R, Allocations) {
    ALL_OPS.store(0, Ordering::SeqCst);
    ALL_BYTES.store(0, Ordering::SeqCst);
    ALL_ACTIVE.store(true, Ordering::SeqCst);
    let r = std::hint::black_box(f());
    ALL_ACTIVE.store(false, Ordering::SeqCst);
    let seen = Allocations {
        ops: ALL_OPS.load(Ordering::SeqCst),
        bytes: ALL_BYTES.load(Ordering::SeqCst),
    };
    (r, seen)
}
