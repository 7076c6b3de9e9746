//! The bare-metal harness that runs `vesselnav-core` on an emulated Cortex-M4F.
//!
//! A test image (see `tests/qemu_core/`) lists [`Check`]s; [`run`] executes them one by one under
//! QEMU's `mps2-an386` machine, prints one line per check and one per measured core call, and ends
//! with `N passed, N failed` and a semihosting exit status (0 only if all passed).
//!
//! Inside a check, [`Meter::measure`] runs one core entry point and records
//! - its **instruction count**, read from the CMSDK APB timer 0 of the board, which QEMU drives from
//!   its virtual clock; the runner starts QEMU with `-icount shift=7`, so each guest instruction is
//!   exactly 128 ns of virtual time (3.2 timer ticks at 25 MHz) and the count is deterministic and
//!   exact to the instruction (see [`clock`]);
//! - its **peak stack**, by painting the free stack below the caller with a pattern and finding the
//!   lowest word that changed (see [`stack`]).
//!
//! Frame-sized images and workspaces come from an [`Arena`] (zeroed static RAM, reset between
//! checks), never from the stack; each check's line reports how much it used.
//!
//! This crate is firmware test infrastructure: `unsafe` is used for memory-mapped registers,
//! inline assembly and the arena's static block, each with a SAFETY note. The core stays free of it.
#![no_std]

pub mod arena;
pub mod clock;
pub mod stack;

pub use arena::Arena;

use core::fmt;
use cortex_m_semihosting::{debug, hprintln};

/// What one measured call cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cost {
    /// Guest instructions executed by the call, without the harness' own reading overhead.
    pub instructions: u64,
    /// Peak stack of the call in bytes, measured from the caller's stack pointer (includes the
    /// call itself: return address and saved registers), 4-byte resolution.
    pub stack_bytes: u32,
}

/// Why a check failed: the condition that did not hold and where.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Failure {
    /// The condition or a short message.
    pub what: &'static str,
    /// Source file of the failed condition.
    pub file: &'static str,
    /// Line of the failed condition.
    pub line: u32,
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({}:{})", self.what, self.file, self.line)
    }
}

/// The result of one check.
pub type CheckResult = Result<(), Failure>;

/// The body of a check: takes its workspaces from the arena, measures core calls with the meter.
pub type CheckFn = fn(&mut Meter, &Arena) -> CheckResult;

/// One named check: set-up, measured core calls, assertions on their results.
#[derive(Clone, Copy)]
pub struct Check {
    /// Printed name, `module::what`.
    pub name: &'static str,
    /// The check itself.
    pub run: CheckFn,
}

impl Check {
    /// A check named `name` running `run`.
    pub const fn new(name: &'static str, run: CheckFn) -> Self {
        Self { name, run }
    }
}

/// `Some(v)` as `Ok(v)`, `None` as a failure `what` at the caller's line; for `Result`s, pass
/// `.ok()`: `let t = require(triangulate_dlt(..).ok(), "triangulate_dlt failed")?;`.
#[track_caller]
pub fn require<T>(v: Option<T>, what: &'static str) -> Result<T, Failure> {
    let at = core::panic::Location::caller();
    v.ok_or(Failure {
        what,
        file: at.file(),
        line: at.line(),
    })
}

/// Fails the enclosing check (returns `Err(Failure)`) unless the condition holds.
#[macro_export]
macro_rules! ensure {
    ($cond:expr) => {
        $crate::ensure!($cond, stringify!($cond))
    };
    ($cond:expr, $what:expr) => {
        if !$cond {
            return Err($crate::Failure {
                what: $what,
                file: file!(),
                line: line!(),
            });
        }
    };
}

/// Measures core calls inside a check and prints their costs.
pub struct Meter {
    clock: clock::InstructionClock,
    overhead: u64,
    check: &'static str,
    measured: u32,
    failure: Option<Failure>,
}

impl Meter {
    /// Runs `f` once, prints `  cost <label>: N instructions, S B stack` and returns its result.
    ///
    /// Inputs that the optimiser could fold at compile time should pass through
    /// [`core::hint::black_box`] inside `f`, so that the measured code is the real computation.
    pub fn measure<R>(&mut self, label: &str, f: impl FnOnce() -> R) -> R {
        let (r, cost) = self.cost_of(f);
        match cost {
            Ok(cost) => hprintln!(
                "  cost {}: {} instructions, {} B stack",
                label,
                cost.instructions,
                cost.stack_bytes
            ),
            Err(what) => {
                hprintln!("  cost {}: {}", label, what);
                self.failure.get_or_insert(Failure {
                    what,
                    file: file!(),
                    line: line!(),
                });
            }
        }
        self.measured += 1;
        r
    }

    /// Runs `f` once and returns its result and cost, without printing.
    pub fn cost_of<R>(&mut self, f: impl FnOnce() -> R) -> (R, Result<Cost, &'static str>) {
        let painted = stack::paint();
        self.clock.restart();
        let r = call_opaque(f);
        let ticks = self.clock.elapsed();
        let used = stack::peak(&painted);
        let cost = match (ticks, used) {
            (Some(t), Some(s)) => Ok(Cost {
                instructions: self.clock.instructions(t).saturating_sub(self.overhead),
                stack_bytes: s,
            }),
            (None, _) => Err("instruction counter wrapped (more than 2^32 ticks)"),
            (_, None) => Err("stack overflowed the painted area"),
        };
        (r, cost)
    }

    /// The name of the check being run.
    pub fn check_name(&self) -> &'static str {
        self.check
    }
}

/// Calls `f` out of line, so that its stack frame is below the caller's painted stack pointer.
#[inline(never)]
fn call_opaque<R>(f: impl FnOnce() -> R) -> R {
    core::hint::black_box(f())
}

/// Runs every check of every group (one group per core module), prints one line per check and the
/// closing `N passed, N failed` line, and exits QEMU with status 0 if all passed, 1 otherwise.
pub fn run(groups: &[&[Check]]) -> ! {
    let total: usize = groups.iter().map(|g| g.len()).sum();
    let clock = match clock::InstructionClock::calibrate() {
        Ok(c) => c,
        Err(e) => {
            hprintln!("instruction clock unusable: {}", e);
            hprintln!("0 passed, {} failed", total);
            debug::exit(debug::EXIT_FAILURE);
            halt()
        }
    };
    hprintln!(
        "instruction clock: CMSDK APB timer 0, {} ticks per 1000 instructions \
         (DWT.CYCCNT counted {} over 2000 instructions)",
        clock.ticks_per_kilo_instruction(),
        clock::dwt_cycles_probe()
    );
    let mut meter = Meter {
        clock,
        overhead: 0,
        check: "",
        measured: 0,
        failure: None,
    };
    let (_, empty) = meter.cost_of(|| ());
    let empty = empty.unwrap_or(Cost {
        instructions: 0,
        stack_bytes: 0,
    });
    meter.overhead = empty.instructions;
    hprintln!(
        "measuring overhead (subtracted): {} instructions; empty call: {} B stack",
        empty.instructions,
        empty.stack_bytes
    );
    let mut arena = Arena::take();
    let (mut passed, mut failed) = (0u32, 0u32);
    for check in groups.iter().flat_map(|g| g.iter()) {
        meter.check = check.name;
        meter.measured = 0;
        meter.failure = None;
        arena.reset();
        hprintln!("check {}", check.name);
        let result = (check.run)(&mut meter, &arena).and(match meter.failure {
            Some(f) => Err(f),
            None if meter.measured == 0 => Err(Failure {
                what: "the check measured no core call",
                file: file!(),
                line: line!(),
            }),
            None => Ok(()),
        });
        match result {
            Ok(()) => {
                passed += 1;
                hprintln!(
                    "  ok (workspaces: {} KiB)",
                    arena.peak_bytes().div_ceil(1024)
                );
            }
            Err(f) => {
                failed += 1;
                hprintln!("  FAILED: {}", f);
            }
        }
    }
    hprintln!("{} passed, {} failed", passed, failed);
    debug::exit(if failed == 0 {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    halt()
}

fn halt() -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}
