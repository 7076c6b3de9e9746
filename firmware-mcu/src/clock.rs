//! An exact, deterministic instruction counter on QEMU's `mps2-an386`.
//!
//! What the emulated board offers (checked on QEMU 7.2):
//! - `DWT.CYCCNT` is not emulated: it reads 0 even after `DEMCR.TRCENA` and `DWT_CTRL.CYCCNTENA`.
//! - SysTick and the CMSDK APB timers count at the 25 MHz system clock **of QEMU's virtual clock**.
//!   With `-icount shift=N` virtual time advances by exactly `2^N` ns per guest instruction, so a
//!   timer counts `2^N / 40` ticks per instruction. With `shift=7` that is 3.2 ticks, i.e. one tick
//!   is 0.3125 instructions and rounding recovers the exact instruction count.
//!
//! We use APB timer 0 (0x4000_0000), a 32-bit down-counter (SysTick has only 24 bits): it wraps after
//! 2^32 ticks, about 1.34·10^9 instructions at `shift=7`; a wrap is detected and reported. No
//! interrupt is taken (the NVIC line stays disabled), so measuring adds nothing to the stack.
//!
//! These are instruction counts of the emulated Cortex-M4F, not cycles: QEMU models no pipeline,
//! caches or wait states. On silicon, cycles are typically 1–2× the instruction count.

use core::ptr::{read_volatile, write_volatile};

const TIMER0: usize = 0x4000_0000;
const CTRL: usize = TIMER0;
const VALUE: usize = TIMER0 + 0x04;
const RELOAD: usize = TIMER0 + 0x08;
const INTSTATUS: usize = TIMER0 + 0x0C;
const CTRL_ENABLE: u32 = 1 << 0;
const CTRL_IRQEN: u32 = 1 << 3;

/// Iterations of the calibration loop, and the extra instructions the long run executes (two per
/// iteration: `subs` and `bne`).
const CAL_SHORT: u32 = 1_000;
const CAL_LONG: u32 = 101_000;
const CAL_INSTRUCTIONS: u64 = 2 * (CAL_LONG - CAL_SHORT) as u64;

/// The timer, calibrated against a loop of known instruction count.
pub struct InstructionClock {
    /// Timer ticks for `CAL_INSTRUCTIONS` instructions.
    cal_ticks: u64,
}

#[inline(always)]
fn write(reg: usize, v: u32) {
    // SAFETY: `reg` is one of the CMSDK APB timer 0 registers of the mps2-an386 memory map, or
    // a debug register of the Cortex-M4 (DEMCR, DWT).
    unsafe { write_volatile(reg as *mut u32, v) }
}

#[inline(always)]
fn read(reg: usize) -> u32 {
    // SAFETY: as in `write`.
    unsafe { read_volatile(reg as *const u32) }
}

/// Executes exactly `2·n` instructions (plus a constant call overhead).
#[inline(never)]
fn spin(n: u32) {
    // SAFETY: a register-only countdown loop; touches no memory and no stack.
    unsafe {
        core::arch::asm!(
            "1:",
            "subs {0}, #1",
            "bne 1b",
            inout(reg) n.max(1) => _,
            options(nomem, nostack)
        )
    }
}

/// What `DWT.CYCCNT`, the usual Cortex-M cycle counter, counts over a loop of 2000 instructions
/// after enabling it (`DEMCR.TRCENA`, `DWT_CTRL.CYCCNTENA`). Printed at start-up as the reason
/// the harness uses the timer: QEMU does not emulate it.
pub fn dwt_cycles_probe() -> u32 {
    const DEMCR: usize = 0xE000_EDFC;
    const DWT_CTRL: usize = 0xE000_1000;
    const DWT_CYCCNT: usize = 0xE000_1004;
    write(DEMCR, read(DEMCR) | 1 << 24);
    write(DWT_CTRL, read(DWT_CTRL) | 1);
    let before = read(DWT_CYCCNT);
    spin(core::hint::black_box(1000));
    read(DWT_CYCCNT).wrapping_sub(before)
}

impl InstructionClock {
    /// Sets the timer up and calibrates it; fails if it does not count or does not count
    /// deterministically (QEMU started without `-icount`).
    pub fn calibrate() -> Result<Self, &'static str> {
        let mut clock = Self { cal_ticks: 1 };
        let mut cal = [0u64; 2];
        for c in cal.iter_mut() {
            clock.restart();
            spin(core::hint::black_box(CAL_SHORT));
            let short = clock.elapsed().ok_or("timer wrapped during calibration")?;
            clock.restart();
            spin(core::hint::black_box(CAL_LONG));
            let long = clock.elapsed().ok_or("timer wrapped during calibration")?;
            *c = u64::from(long.saturating_sub(short));
        }
        if cal[0] == 0 {
            return Err("APB timer 0 does not count");
        }
        if cal[0].abs_diff(cal[1]) > 1 {
            return Err("timer is not instruction-driven: run QEMU with -icount shift=7");
        }
        clock.cal_ticks = cal[0];
        Ok(clock)
    }

    /// Timer ticks per 1000 instructions (3200 at `-icount shift=7`).
    pub fn ticks_per_kilo_instruction(&self) -> u64 {
        (self.cal_ticks * 1000 + CAL_INSTRUCTIONS / 2) / CAL_INSTRUCTIONS
    }

    /// Restarts the count from zero.
    #[inline(always)]
    pub fn restart(&mut self) {
        write(CTRL, 0);
        write(RELOAD, u32::MAX);
        write(VALUE, u32::MAX);
        write(INTSTATUS, 1);
        write(CTRL, CTRL_ENABLE | CTRL_IRQEN);
    }

    /// Ticks since [`InstructionClock::restart`], or `None` if the counter wrapped.
    #[inline(always)]
    pub fn elapsed(&mut self) -> Option<u32> {
        let v = read(VALUE);
        let wrapped = read(INTSTATUS) & 1 != 0;
        (!wrapped).then_some(u32::MAX - v)
    }

    /// Converts ticks to instructions, rounded to the nearest.
    pub fn instructions(&self, ticks: u32) -> u64 {
        (u64::from(ticks) * CAL_INSTRUCTIONS + self.cal_ticks / 2) / self.cal_ticks
    }
}
