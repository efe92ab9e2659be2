//! A global allocator for the tests that prove a path allocates nothing.
//!
//! [`Counting`] forwards every call to [`System`] unchanged and counts, per
//! thread, the heap operations of a thread while it runs [`count`]: other
//! threads (the test harness, tests running beside) never enter a count.
//! A test binary installs it with
//!
//! ```
//! #[global_allocator]
//! static GLOBAL: rlg_alloc_count::Counting = rlg_alloc_count::Counting;
//!
//! fn main() {
//!     let (_, n) = rlg_alloc_count::count(|| std::hint::black_box(Box::new(1u8)));
//!     assert_eq!(n.allocs, 1);
//! }
//! ```
//!
//! and wraps the path in [`count`]. Without it installed every count is
//! zero, so each test also checks [`count`] of a known allocation (a
//! positive control).
#![allow(unsafe_code)] // a GlobalAlloc is an unsafe impl

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    // const-initialised, no destructor: touching them allocates nothing
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
    static FREES: Cell<u64> = const { Cell::new(0) };
}

/// Heap operations of one thread inside [`count`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// `alloc`, `alloc_zeroed` and `realloc` calls.
    pub allocs: u64,
    /// `dealloc` calls.
    pub frees: u64,
}

/// `System`, counting the armed thread's operations.
pub struct Counting;

/// Adds one to `c` if this thread is armed (a thread being torn down, whose
/// locals are gone, is not).
#[inline]
fn note(c: &'static std::thread::LocalKey<Cell<u64>>) {
    if ARMED.try_with(Cell::get).unwrap_or(false) {
        let _ = c.try_with(|n| n.set(n.get() + 1));
    }
}

// SAFETY: every call goes to `System` with the caller's arguments; the
// counters are thread-local cells that neither allocate nor touch the
// memory handed out.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(&ALLOCS);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(&ALLOCS);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(&ALLOCS);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note(&FREES);
        // SAFETY: the caller's contract, passed on.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Runs `f` with this thread armed: its result and the heap operations it
/// made on this thread. Nests (an inner count is part of the outer one).
pub fn count<R>(f: impl FnOnce() -> R) -> (R, Counts) {
    let snapshot = || Counts {
        allocs: ALLOCS.with(Cell::get),
        frees: FREES.with(Cell::get),
    };
    let was = ARMED.with(|a| a.replace(true));
    let before = snapshot();
    let r = f();
    let after = snapshot();
    ARMED.with(|a| a.set(was));
    (
        r,
        Counts {
            allocs: after.allocs - before.allocs,
            frees: after.frees - before.frees,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::{count, Counting, Counts};

    #[global_allocator]
    static GLOBAL: Counting = Counting;

    #[test]
    fn counts_this_thread_only_and_nests() {
        let (b, n) = count(|| std::hint::black_box(Box::new(7u64)));
        assert_eq!((n.allocs, n.frees), (1, 0));
        let ((), n) = count(|| drop(b));
        assert_eq!((n.allocs, n.frees), (0, 1));
        // another thread's allocation, made while this thread counts, is not
        // this thread's
        use std::sync::atomic::{AtomicBool, Ordering::SeqCst};
        let (go, done) = (AtomicBool::new(false), AtomicBool::new(false));
        std::thread::scope(|s| {
            s.spawn(|| {
                while !go.load(SeqCst) {
                    std::hint::spin_loop();
                }
                drop(std::hint::black_box(vec![0u8; 64]));
                done.store(true, SeqCst);
            });
            let ((), n) = count(|| {
                go.store(true, SeqCst);
                while !done.load(SeqCst) {
                    std::hint::spin_loop();
                }
            });
            assert_eq!(n, Counts::default());
        });
        // nested: the inner count is part of the outer one
        let ((_, inner), outer) = count(|| count(|| std::hint::black_box(Box::new(1u8))));
        assert_eq!(inner.allocs, 1);
        assert_eq!(outer.allocs, 1);
    }
}
