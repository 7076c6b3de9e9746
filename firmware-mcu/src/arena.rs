//! Frame-sized workspaces for the checks, in zeroed RAM instead of on the stack.
//!
//! The harness owns one static, 16-byte aligned block of [`ARENA_BYTES`]. Each check gets it empty
//! and takes images and core workspaces from it with [`Arena::zeroed`], which zeroes the memory in
//! place (no value is ever built on the stack) and relies on the type being valid all-zero
//! ([`ZeroInit`], the list the host's `boxed_zeroed` uses too). After the check the arena is
//! reset; the borrow of the arena by every workspace makes that sound. The peak use per check is
//! printed, as the RAM a controller would need for those workspaces.

use crate::Failure;
use core::cell::Cell;
use core::panic::Location;
use vesselnav_drivers::heap::ZeroInit;

/// Size of the arena: the largest set of workspaces one check may hold at once.
pub const ARENA_BYTES: usize = 12 * 1024 * 1024;

const ALIGN: usize = 16;

#[repr(C, align(16))]
struct Block([u8; ARENA_BYTES]);

static mut BLOCK: Block = Block([0; ARENA_BYTES]);

/// A bump allocator over the harness' static block, reset between checks.
pub struct Arena {
    base: *mut u8,
    used: Cell<usize>,
    peak: Cell<usize>,
}

impl Arena {
    /// The arena over the static block. Called once, by [`crate::run`].
    pub(crate) fn take() -> Self {
        use core::sync::atomic::{AtomicBool, Ordering};
        static TAKEN: AtomicBool = AtomicBool::new(false);
        assert!(!TAKEN.swap(true, Ordering::AcqRel), "arena taken twice");
        Self {
            // `TAKEN` makes this the only pointer ever derived from `BLOCK`.
            base: core::ptr::addr_of_mut!(BLOCK).cast(),
            used: Cell::new(0),
            peak: Cell::new(0),
        }
    }

    /// A zeroed `T` from the arena, or a failure naming the caller if the arena is full.
    #[track_caller]
    #[allow(clippy::mut_from_ref)] // a bump allocator: every call hands out fresh, disjoint memory
    pub fn zeroed<T: ZeroInit>(&self) -> Result<&mut T, Failure> {
        let at = Location::caller();
        let full = Failure {
            what: "arena full: raise ARENA_BYTES in firmware-mcu/src/arena.rs",
            file: at.file(),
            line: at.line(),
        };
        let align = core::mem::align_of::<T>().max(ALIGN);
        let start = self.used.get().next_multiple_of(align);
        let end = start.checked_add(core::mem::size_of::<T>()).ok_or(full)?;
        if end > ARENA_BYTES {
            return Err(full);
        }
        self.used.set(end);
        self.peak.set(self.peak.get().max(end));
        // SAFETY: `[start, end)` lies inside the block, is aligned for `T` (the block is 16-byte
        // aligned and `start` a multiple of `T`'s alignment) and was handed out to nobody else
        // since the last `reset`, which needs `&mut self` and so outlives every earlier borrow.
        // Zero bytes are a valid `T` (`ZeroInit`).
        unsafe {
            let p = self.base.add(start);
            core::ptr::write_bytes(p, 0, end - start);
            Ok(&mut *p.cast::<T>())
        }
    }

    /// Bytes in use since the last reset, at their peak.
    pub fn peak_bytes(&self) -> usize {
        self.peak.get()
    }

    /// Frees everything; every workspace taken before is out of scope by now (borrow checker).
    pub(crate) fn reset(&mut self) {
        self.used.set(0);
        self.peak.set(0);
    }
}
