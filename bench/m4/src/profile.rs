//! The instruction profile of the step: deterministic program-counter sampling.
//!
//! SysTick interrupts the step every [`PERIOD_TICKS`] processor-clock ticks of QEMU's `-icount`
//! virtual clock (about every 311 instructions, a prime number of ticks so that no loop beats
//! with it); the handler reads the interrupted PC from the exception frame and the interrupted
//! function's return address from its frame record (`[r7 + 4]`: the thumbv7em targets keep
//! frame pointers, and every function, compiler_builtins' included, starts with
//! `push {…, r7, lr}; add r7, sp, #…`), and counts the pair of 4-byte `.text` bins. So the pairs
//! also say who called a soft-float routine (`__muldf3` from `sinf`, say). Interrupts are enabled only
//! inside the step, so the histogram is the step's alone. `bench/report.py` maps the bins to
//! functions with the image's symbol table. Sampling adds the handler's instructions to the run,
//! so this mode reports shares, not counts.
//!
//! Output: `{"kind":"profile","controller":…,"samples":…}` then one
//! `{"kind":"pair","pc":…,"lr":…,"n":…}` per non-empty pair, for the cascade alone (`ibks`) and
//! for `ibks-sogp`.

use core::ptr::{addr_of, addr_of_mut, write_volatile};

use plumb_firmware::{Controller, FlightCore};

use crate::out::Line;
use crate::{__etext, __stext, CORE, N, addr, canned};

/// SysTick reload: a prime number of 25 MHz ticks (≈ 311 instructions at 3.2 ticks each).
const PERIOD_TICKS: u32 = 997;
/// Slots of the (PC bin, LR bin) table, open addressing; a few ten thousand pairs occur.
const SLOTS: usize = 64 * 1024;
/// LR bin of a return address outside `.text` (an EXC_RETURN value, say).
const NO_BIN: u32 = 0xFFFF;

const SYST_CSR: *mut u32 = 0xE000_E010 as *mut u32;
const SYST_RVR: *mut u32 = 0xE000_E014 as *mut u32;
const SYST_CVR: *mut u32 = 0xE000_E018 as *mut u32;
/// ENABLE | CLKSOURCE (processor clock), with and without TICKINT.
const CSR_RUN: u32 = 0b101;
const CSR_SAMPLE: u32 = 0b111;

/// Keys `(pc_bin << 16 | lr_bin) + 1` (0: empty slot) and their counts.
static mut KEYS: [u32; SLOTS] = [0; SLOTS];
static mut HITS: [u32; SLOTS] = [0; SLOTS];
/// Samples that found the table full (reported; none expected).
static mut LOST: u32 = 0;

// SysTick: pass the stacked PC (word 6 of the exception frame, basic or extended) and the return
// address in the interrupted function's frame record to the Rust side. The step runs on the main
// stack (no RTOS here), so MSP holds the frame; r7 is the interrupted code's frame pointer (the
// hardware does not stack it, and nothing here has touched it). It is dereferenced only if it
// points into RAM (0x2000_0000..0x2040_0000).
core::arch::global_asm!(
    ".section .text.SysTick,\"ax\",%progbits",
    ".global SysTick",
    ".type SysTick,%function",
    ".thumb_func",
    "SysTick:",
    "mrs r2, msp",
    "ldr r0, [r2, #24]",
    "movs r1, #0",
    "mov.w r3, #0x20000000",
    "cmp r7, r3",
    "blo 1f",
    "add.w r3, r3, #0x400000",
    "cmp r7, r3",
    "bhs 1f",
    "ldr r1, [r7, #4]",
    "1:",
    "b plumb_profile_sample",
);

fn bin(a: u32) -> u32 {
    let lo = addr(addr_of!(__stext)) as u32;
    let hi = addr(addr_of!(__etext)) as u32;
    let a = a & !1;
    if a >= lo && a < hi { (a - lo) / 4 } else { NO_BIN }
}

/// Count one sample: interrupted `pc`, and `lr`, the return address of the function it is in.
#[unsafe(no_mangle)]
extern "C" fn plumb_profile_sample(pc: u32, lr: u32) {
    let key = ((bin(pc) << 16) | bin(lr)).wrapping_add(1);
    // SAFETY: single core; the handler is the only user of the table while sampling is on.
    let (keys, hits) = unsafe { (&mut *addr_of_mut!(KEYS), &mut *addr_of_mut!(HITS)) };
    let mut i = (key.wrapping_mul(0x9E37_79B1) >> 16) as usize % SLOTS;
    for _ in 0..SLOTS {
        if keys[i] == key {
            hits[i] += 1;
            return;
        }
        if keys[i] == 0 {
            keys[i] = key;
            hits[i] = 1;
            return;
        }
        i = (i + 1) % SLOTS;
    }
    // SAFETY: as above.
    unsafe { *addr_of_mut!(LOST) += 1 };
}

fn sample(on: bool) {
    // SAFETY: SysTick registers.
    unsafe { write_volatile(SYST_CSR, if on { CSR_SAMPLE } else { CSR_RUN }) };
}

fn fly(c: Controller) {
    // SAFETY: single-threaded; CORE is only reached through this one reference.
    let core = unsafe { (*addr_of_mut!(CORE)).write(FlightCore::new(canned::params(c))) };
    core.arm_in_hover();
    let mut sim = canned::CannedFlight::new(core.gains());
    // SAFETY: sampling is off, so nothing else touches the table.
    let (keys, hits) = unsafe { (&mut *addr_of_mut!(KEYS), &mut *addr_of_mut!(HITS)) };
    keys.fill(0);
    hits.fill(0);
    // SAFETY: as above.
    unsafe { *addr_of_mut!(LOST) = 0 };
    for k in 0..canned::STEPS {
        let _ = core.set_setpoint(canned::setpoint(k));
        let inputs = sim.inputs();
        sample(true);
        let out = crate::step_once(core, &inputs, canned::time(k));
        sample(false);
        sim.advance(&out.motors);
    }
    let lo = addr(addr_of!(__stext)) as u32;
    let total: u32 = hits.iter().sum();
    // SAFETY: sampling is off.
    let lost = unsafe { *addr_of!(LOST) };
    Line::new("profile")
        .s("controller", c.name())
        .u("n", N as u64)
        .u("samples", total)
        .u("lost", lost)
        .u("period_ticks", PERIOD_TICKS)
        .end();
    let at = |b: u32| if b == NO_BIN { 0 } else { lo + 4 * b };
    for (&k, &n) in keys.iter().zip(hits.iter()) {
        if k != 0 {
            let k = k - 1;
            Line::new("pair").u("pc", at(k >> 16)).u("lr", at(k & 0xFFFF)).u("n", n).end();
        }
    }
}

/// Profile the cascade alone and the proposal.
pub fn run() {
    // SAFETY: SysTick registers; counting starts with interrupts off.
    unsafe {
        write_volatile(SYST_RVR, PERIOD_TICKS - 1);
        write_volatile(SYST_CVR, 0);
        write_volatile(SYST_CSR, CSR_RUN);
    }
    fly(Controller::Ibks);
    fly(Controller::IbksSogp);
    // SAFETY: as above.
    unsafe { write_volatile(SYST_CSR, 0) };
}
