//! Peak stack by painting: fill the free stack below the caller with a pattern, run the call,
//! find the lowest word that no longer holds the pattern.
//!
//! The painted area is at most [`WINDOW`] bytes below the caller's stack pointer (and never below
//! cortex-m-rt's `_stack_end`, the end of `.bss`/`.uninit`). A call that reaches the bottom of the
//! window is reported as an overflow rather than given a wrong figure.

/// The paint. A word the measured code writes with exactly this value is missed (under-reporting
/// by at most that word's depth), which is unlikely for addresses, integers and floats.
pub const PATTERN: u32 = 0xA5C3_5A3C;

/// The deepest stack a measurement can see, in bytes.
pub const WINDOW: usize = 512 * 1024;

extern "C" {
    /// Lowest address the stack may use (cortex-m-rt's `link.x`).
    static _stack_end: u32;
}

/// The painted range `[bottom, top)`; `top` is the caller's stack pointer.
pub struct Painted {
    bottom: usize,
    top: usize,
}

/// Paints the free stack below the current stack pointer. Inlined into the caller, so `top` is
/// the caller's stack pointer at the point of the measured call.
#[inline(always)]
pub fn paint() -> Painted {
    let top: usize;
    // SAFETY: reads the stack pointer into a register.
    unsafe { core::arch::asm!("mov {0}, sp", out(reg) top, options(nomem, nostack)) };
    // Only the symbol's address is taken (no read).
    let limit = core::ptr::addr_of!(_stack_end) as usize;
    let bottom = top.saturating_sub(WINDOW).max(limit.next_multiple_of(4));
    // SAFETY: `[bottom, top)` is free stack below the stack pointer (nothing live is there; no
    // interrupt is enabled); the loop uses registers only and does not move the stack pointer.
    unsafe {
        core::arch::asm!(
            "1:",
            "cmp {p}, {top}",
            "bhs 2f",
            "str {pat}, [{p}], #4",
            "b 1b",
            "2:",
            p = inout(reg) bottom => _,
            top = in(reg) top,
            pat = in(reg) PATTERN,
            options(nostack)
        )
    };
    Painted { bottom, top }
}

/// Bytes of stack used below `painted.top` since [`paint`], or `None` if the bottom of the
/// painted window was reached (the true peak may be deeper). Inlined, so that it runs without a
/// stack frame of its own below `top`.
#[inline(always)]
pub fn peak(painted: &Painted) -> Option<u32> {
    let mut a = painted.bottom;
    while a < painted.top {
        // SAFETY: `a` lies in the painted, word-aligned range below the caller's stack pointer;
        // the stack is above it by now.
        if unsafe { core::ptr::read_volatile(a as *const u32) } != PATTERN {
            break;
        }
        a += 4;
    }
    if a == painted.bottom && a < painted.top {
        return None;
    }
    Some((painted.top - a) as u32)
}
