//! Cortex-M instruction counts of the Plumb flight core, on QEMU's `mps2-an386` (Cortex-M4F) or
//! `mps2-an500` (Cortex-M7), a board-less image that reports over semihosting.
//!
//! It flies the canned flight (`bench/canned.rs`, shared with the host benchmarks) with each of
//! the six configurations in closed loop and counts the instructions of every
//! `FlightCore::step`, then counts the SOGP alone at its worst case (full budget, add + delete),
//! and the cost of single floating-point operations (the M4's FPU is single precision: every f64
//! operation is a call into compiler-builtins).
//!
//! How it counts: QEMU does not model the DWT cycle counter, so `bench/run.sh` runs QEMU with
//! `-icount shift=7`: every guest instruction advances the virtual clock by exactly 2^7 ns. The
//! CMSDK APB timer 0 (0x4000_0000) counts down at the 25 MHz peripheral clock of that virtual
//! clock, 3.2 ticks per instruction, so an instruction count is `ticks / 3.2` rounded — exact to
//! the instruction (a tick is less than half an instruction). The ratio is not assumed: it is
//! calibrated at start-up on a loop of known length (two instructions per iteration), and the
//! cost of reading the timer is subtracted. These are instructions, not cycles: a real M4 takes
//! about 1–1.5 cycles per instruction on this code (more with flash wait states).
//!
//! Two images: the flight image (the default) flies the canned flight through the flight core and
//! through the whole autopilot tick, what a board runs every 10 ms, and its flash is the figure of
//! issue 10; the `micro` image (`--features micro`) holds the measurements that are not part of a
//! flight: the SOGP alone at its worst case (with the search for it), the single-flop costs (f64 in
//! software), MAVLink signing, the geofence check at its budget and the FPU square root's check
//! against libm. Keeping them out of the flight image keeps their code (~8 KB: soft-float f64
//! division, libm's f64 `sqrt` and `exp`, the SOGP fill and search, sign) out of its flash.
//!
//! Output: one JSON object per line (`"kind"`: meta, step, tick, size, end; the micro image: meta,
//! sogp, signing, flop, fence, sqrt_check, size_micro, end), which `bench/run.sh` collects. With
//! the `profile` feature it samples the program counter instead (see [`profile`]) and prints the
//! samples.
#![no_std]
#![no_main]
// The profile and micro images use only part of the flight image's code, and the flight image
// none of the micro image's.
#![allow(dead_code)]

use core::hint::black_box;
use core::mem::{MaybeUninit, size_of};
use core::ptr::{addr_of, addr_of_mut, read_volatile, write_volatile};
use core::sync::atomic::{Ordering, compiler_fence};

use cortex_m_rt::{ExceptionFrame, entry, exception};
use cortex_m_semihosting::debug;
use plumb_firmware::gp_obs::GP_INPUTS;
use plumb_firmware::sogp::{Sogp, Update};
use plumb_firmware::{Controller, FlightCore};

#[path = "../../canned.rs"]
mod canned;

mod out;
#[cfg(feature = "profile")]
mod profile;
mod tick;

use out::Line;

#[cfg(any(
    all(feature = "budget-16", feature = "budget-32"),
    all(feature = "budget-16", feature = "budget-100"),
    all(feature = "budget-32", feature = "budget-100")
))]
compile_error!("choose at most one budget-* feature");

#[cfg(all(feature = "micro", feature = "profile"))]
compile_error!("the micro image does not sample: choose one of micro and profile");

/// The SOGP budget of this image.
#[cfg(feature = "budget-16")]
const N: usize = 16;
#[cfg(feature = "budget-32")]
const N: usize = 32;
#[cfg(feature = "budget-100")]
const N: usize = 100;
#[cfg(not(any(feature = "budget-16", feature = "budget-32", feature = "budget-100")))]
const N: usize = plumb_firmware::flight::DEFAULT_GP_BUDGET;

/// CMSDK APB timer 0 of the MPS2 FPGA images: CTRL, VALUE, RELOAD.
const TIMER0_CTRL: *mut u32 = 0x4000_0000 as *mut u32;
const TIMER0_VALUE: *mut u32 = 0x4000_0004 as *mut u32;
const TIMER0_RELOAD: *mut u32 = 0x4000_0008 as *mut u32;
/// System control block CPUID.
const CPUID: *const u32 = 0xE000_ED00 as *const u32;
/// Stack paint, to find the deepest stack use of the step.
const PAINT: u32 = 0xA5C3_5A3C;

/// diag Q entries of a maintenance quantum (as `plumb_firmware::gp_obs`).
const MAINTENANCE_ROWS: usize = 6;

/// Instructions of the calibration loop: 100 000 iterations of `subs` + `bne`.
const CAL_INSNS: u64 = 200_000;

/// The flight core of this image: a static (three N = 100 GPs are ~480 KB), written in place.
static mut CORE: MaybeUninit<FlightCore<N>> = MaybeUninit::uninit();
/// Per-step counts of the current configuration.
static mut COUNTS: [u32; canned::STEPS] = [0; canned::STEPS];
/// The full SOGP of the worst case, and room for the copy that a measured update consumes.
static mut FULL: MaybeUninit<canned::FullSogp<N>> = MaybeUninit::uninit();
static mut SCRATCH: MaybeUninit<Sogp<N, GP_INPUTS>> = MaybeUninit::uninit();

unsafe extern "C" {
    // From cortex-m-rt's link.x.
    static __stext: u32;
    static __etext: u32;
    static __srodata: u32;
    static __erodata: u32;
    static __sdata: u32;
    static __edata: u32;
    static __sbss: u32;
    static __ebss: u32;
    static __suninit: u32;
    static __euninit: u32;
    static _stack_end: u32;
    static _stack_start: u32;
}

fn addr(p: *const u32) -> usize {
    p as usize
}

/// The timer's down-counter.
#[inline(always)]
fn ticks() -> u32 {
    compiler_fence(Ordering::SeqCst);
    // SAFETY: a read of a device register of the MPS2 images, no memory is touched.
    let v = unsafe { read_volatile(TIMER0_VALUE) };
    compiler_fence(Ordering::SeqCst);
    v
}

/// Exactly `2 n` instructions (n ≥ 1).
#[inline(never)]
fn spin(n: u32) {
    // SAFETY: register-only loop.
    unsafe {
        core::arch::asm!("2:", "subs {0}, {0}, #1", "bne 2b", inout(reg) n => _, options(nomem, nostack));
    }
}

/// Ticks → instructions, calibrated.
#[derive(Clone, Copy)]
struct Meter {
    /// Ticks of [`CAL_INSNS`] instructions.
    cal_ticks: u64,
    /// Instructions of an empty measurement.
    overhead: u64,
}

impl Meter {
    fn calibrate() -> Self {
        let ta = Self::raw(|| spin(1_000));
        let tb = Self::raw(|| spin(101_000));
        let mut m = Meter { cal_ticks: u64::from(tb - ta), overhead: 0 };
        m.overhead = m.insns_of_ticks(Self::raw(|| ()));
        m
    }

    #[inline(always)]
    fn raw(f: impl FnOnce()) -> u32 {
        let t0 = ticks();
        f();
        let t1 = ticks();
        t0.wrapping_sub(t1)
    }

    // Not inlined: it runs after the second timer read, and one copy is enough.
    #[inline(never)]
    fn insns_of_ticks(&self, t: u32) -> u64 {
        (u64::from(t) * CAL_INSNS + self.cal_ticks / 2) / self.cal_ticks
    }

    /// Instructions executed by `f` (the call included, the timer reads excluded).
    #[inline(always)]
    fn count<R>(&self, f: impl FnOnce() -> R) -> (R, u64) {
        let t0 = ticks();
        let r = f();
        let t1 = ticks();
        (r, self.insns_of_ticks(t0.wrapping_sub(t1)).saturating_sub(self.overhead))
    }
}

fn cpu_name() -> &'static str {
    // SAFETY: a read of the CPUID register.
    let id = unsafe { read_volatile(CPUID) };
    match (id >> 4) & 0xFFF {
        0xC24 => "cortex-m4",
        0xC27 => "cortex-m7",
        _ => "unknown",
    }
}

/// Sort ascending (Shell's sort, Ciura's gaps): the harness's percentiles. core's
/// `sort_unstable` would bring ~5 KB of code into the image for a few thousand counts.
pub fn sort_counts(v: &mut [u32]) {
    for gap in [701usize, 301, 132, 57, 23, 10, 4, 1] {
        for i in gap..v.len() {
            let x = v[i];
            let mut j = i;
            while j >= gap && v[j - gap] > x {
                v[j] = v[j - gap];
                j -= gap;
            }
            v[j] = x;
        }
    }
}

/// Paint the free stack below the caller's stack pointer (inlined, so that is the caller's
/// frame); returns the painted top. What a non-inlined callee then uses is measured to within the
/// 16-byte margin.
#[inline(always)]
fn paint_stack() -> usize {
    let lo = addr(addr_of!(_stack_end));
    let top = cortex_m::register::msp::read() as usize - 16;
    let mut a = lo;
    while a < top {
        // SAFETY: [lo, top) is the unused part of the stack (below the live frames).
        unsafe { write_volatile(a as *mut u32, PAINT) };
        a += 4;
    }
    top
}

/// Bytes of stack used below `top` since [`paint_stack`].
fn stack_used(top: usize) -> usize {
    let mut a = addr(addr_of!(_stack_end));
    // SAFETY: reads of the painted region.
    while a < top && unsafe { read_volatile(a as *const u32) } == PAINT {
        a += 4;
    }
    top - a
}

/// One step, as a board's loop calls it (not inlined, so its stack use is measurable).
#[inline(never)]
fn step_once(
    core: &mut FlightCore<N>,
    inputs: &plumb_firmware::Inputs,
    now: plumb_hal::Instant,
) -> plumb_firmware::Outputs {
    core.step(inputs, now)
}

fn fly(meter: &Meter, c: Controller) {
    // SAFETY: single-threaded; CORE is only reached through this one reference.
    let core = unsafe { (*addr_of_mut!(CORE)).write(FlightCore::new(canned::params(c))) };
    // SAFETY: as above.
    let counts = unsafe { &mut *addr_of_mut!(COUNTS) };
    core.arm_in_hover();
    let mut sim = canned::CannedFlight::new(core.gains());
    let top = paint_stack();
    let mut gp = plumb_firmware::gp_obs::GpStats::default();
    for (k, slot) in counts.iter_mut().enumerate() {
        let _ = core.set_setpoint(canned::setpoint(k));
        let inputs = sim.inputs();
        let now = canned::time(k);
        let (out, n) = meter.count(|| step_once(core, &inputs, now));
        *slot = n as u32;
        gp = out.telemetry.gp;
        sim.advance(&out.motors);
    }
    let stack = stack_used(top);
    let sum: u64 = counts.iter().map(|&n| u64::from(n)).sum();
    let (worst_k, worst) =
        counts.iter().enumerate().fold((0, 0), |b, (k, &n)| if n > b.1 { (k, n) } else { b });
    let hover: u64 = counts[..canned::FIRST_STEP_AT].iter().map(|&n| u64::from(n)).sum();
    sort_counts(counts);
    let pct = |p: usize| counts[(canned::STEPS - 1) * p / 100];
    Line::new("step")
        .s("controller", c.name())
        .u("steps", canned::STEPS as u64)
        .u("mean", sum / canned::STEPS as u64)
        .u("hover_mean", hover / canned::FIRST_STEP_AT as u64)
        .u("p50", pct(50))
        .u("p99", pct(99))
        .u("worst", worst)
        .u("worst_k", worst_k as u64)
        .u("best", counts[0])
        .u("stack_bytes", stack as u64)
        .list("basis", &gp.basis)
        .u("updates", gp.updates)
        .end();
}

fn sogp(meter: &Meter) {
    // SAFETY: single-threaded; each static is reached through one reference.
    let full = unsafe {
        (*addr_of_mut!(FULL)).write(canned::FullSogp {
            gp: canned::empty_sogp(),
            x: [0.0; GP_INPUTS],
            y: 0.0,
        })
    };
    // SAFETY: as above.
    let scratch = unsafe { (*addr_of_mut!(SCRATCH)).write(canned::empty_sogp()) };
    canned::fill_sogp(full, scratch);
    let (_, predict) = meter.count(|| black_box(full.gp.predict(black_box(&full.x))));
    scratch.clone_from(&full.gp);
    let top = paint_stack();
    let (r, update) = meter.count(|| black_box(scratch.update(black_box(&full.x), full.y)));
    let stack = stack_used(top);
    let worst = matches!(r, Ok(Update::AddedAndDeleted { deleted }) if deleted < N);
    let slot = match r {
        Ok(Update::AddedAndDeleted { deleted }) => deleted,
        _ => N,
    };
    // The flight core's quanta (gp_obs): the same update split in two, and a maintenance one.
    scratch.clone_from(&full.gp);
    let (r1, begin) = meter.count(|| black_box(scratch.update_deferred(black_box(&full.x), full.y)));
    let (r2, complete) = meter.count(|| black_box(scratch.complete_pending()));
    let split_ok = r1 == Ok(Update::DeletionPending) && r2 == Some(r);
    let (_, predict_mean) = meter.count(|| black_box(full.gp.predict_mean(black_box(&full.x))));
    let (_, maintain) = meter.count(|| black_box(scratch.refresh_qdiag(MAINTENANCE_ROWS)));
    Line::new("sogp")
        .u("n", N as u64)
        .u("predict", predict)
        .u("predict_mean", predict_mean)
        .u("update_worst", update)
        .b("is_add_delete", worst)
        .u("update_stack_bytes", stack as u64)
        .u("quantum_update", begin)
        .u("quantum_delete", complete)
        .u("quantum_maintain", maintain)
        .b("split_same", split_ok)
        .u("deleted_slot", slot as u64)
        .end();
}

/// Instructions per operation of a chain of 64 dependent operations (loop included).
fn flops(meter: &Meter) {
    const K: u64 = 64;
    let a = black_box(1.000_1f64);
    let b = black_box(0.25f64);
    let af = black_box(1.000_1f32);
    let bf = black_box(0.25f32);
    let report = |op: &str, n: u64| {
        Line::new("flop").s("op", op).u("insns_x10", n * 10 / K).end();
    };
    macro_rules! chain {
        ($name:expr, $x0:expr, |$x:ident| $e:expr) => {{
            let (_, n) = meter.count(|| {
                let mut $x = $x0;
                for _ in 0..K {
                    $x = black_box($e);
                }
                $x
            });
            report($name, n);
        }};
    }
    chain!("f32_add", af, |x| x + bf);
    chain!("f32_mul", af, |x| x * af);
    chain!("f32_div", af, |x| x / af);
    chain!("f32_sqrt", af, |x| libm::sqrtf(x + bf));
    chain!("f32_sqrt_fpu", af, |x| plumb_firmware::math::sqrt(x + bf));
    chain!("f32_exp", bf, |x| libm::expf(-x));
    chain!("f64_add", a, |x| x + b);
    chain!("f64_mul", a, |x| x * a);
    chain!("f64_div", a, |x| x / a);
    chain!("f64_sqrt", a, |x| libm::sqrt(x + b));
    chain!("f64_exp", b, |x| libm::exp(-x));
}

/// The geofence check at the navigator's budget (`plumb_firmware::nav::fence`): 8 shapes, 64
/// vertices (a 40-vertex inclusion ring, three 8-vertex exclusion polygons, four exclusion
/// circles) and both distance limits, at a point inside the ring and outside every exclusion,
/// so every edge and circle is visited: the worst a step or a setpoint check does.
fn fence(meter: &Meter) {
    use nalgebra::{Vector2, Vector3};
    use plumb_firmware::nav::{Fence, FenceAction, FenceConfig, FenceKind};
    let mut f = Fence::new();
    let ring = |c: Vector2<f32>, r: f32, n: usize, out: &mut [Vector2<f32>]| {
        for (k, v) in out.iter_mut().enumerate().take(n) {
            let a = k as f32 * core::f32::consts::TAU / n as f32;
            *v = c + Vector2::new(r * libm::cosf(a), r * libm::sinf(a));
        }
    };
    let mut buf = [Vector2::zeros(); 40];
    ring(Vector2::zeros(), 500.0, 40, &mut buf);
    let mut ok = f.push_polygon(FenceKind::Inclusion, &buf).is_ok();
    for k in 0..3 {
        let mut hole = [Vector2::zeros(); 8];
        ring(Vector2::new(-200.0 + 100.0 * k as f32, 200.0), 20.0, 8, &mut hole);
        ok &= f.push_polygon(FenceKind::Exclusion, &hole).is_ok();
    }
    for k in 0..4 {
        ok &= f
            .push_circle(FenceKind::Exclusion, Vector2::new(-200.0 + 100.0 * k as f32, -200.0), 20.0)
            .is_ok();
    }
    let cfg = FenceConfig { action: FenceAction::Hold, max_hor_m: Some(800.0), max_ver_m: Some(120.0) };
    let home = Vector3::zeros();
    let p = black_box(Vector3::new(30.0, 40.0, -10.0));
    let (r, check) = meter.count(|| black_box(f.check(&cfg, black_box(&home), &p)));
    Line::new("fence")
        .u("shapes", f.shapes().len() as u64)
        .u("check", check)
        .b("inside", r.is_ok())
        .b("built", ok)
        .u("fence_bytes", size_of::<Fence>() as u64)
        .end();
}

/// `plumb_firmware::math::sqrt` (the FPU's `vsqrt.f32`) against libm's software `sqrtf`, bit for
/// bit, over one in 8,191 of the non-negative f32 bit patterns (both are correctly rounded).
fn sqrt_check() {
    const STEP: u32 = 8_191;
    let (mut checked, mut mismatches) = (0u32, 0u32);
    let mut bits = 0u32;
    while bits <= 0x7f80_0000 {
        let x = black_box(f32::from_bits(bits));
        checked += 1;
        if plumb_firmware::math::sqrt(x).to_bits() != libm::sqrtf(x).to_bits() {
            mismatches += 1;
        }
        bits += STEP;
    }
    Line::new("sqrt_check").u("checked", checked).u("mismatches", mismatches).end();
}

/// The cost of MAVLink 2 signing (`plumb_mavlink::signing`, SHA-256 of `sha2` without default
/// features): sign, then verify, one COMMAND_LONG (MAV_CMD_COMPONENT_ARM_DISARM) as a ground
/// station sends it.
fn signing(meter: &Meter) {
    use mavlink::MessageData;
    use mavlink::dialects::common::COMMAND_LONG_DATA as CMD;
    use plumb_mavlink::frame::FrameWriter;
    use plumb_mavlink::signing::{IFLAG_SIGNED, SecretKey, Signing, Verdict};
    const HEADER: usize = 10;
    // 2026-12-16 00:00 UTC in 10 µs since 2015.
    const T0: u64 = 40_884_480_000_000;
    let key = SecretKey([0x5a; 32]);
    let mut p = [0u8; 33];
    p[0..4].copy_from_slice(&1.0f32.to_le_bytes());
    p[28..30].copy_from_slice(&400u16.to_le_bytes());
    p[30] = 1;
    p[31] = 1;
    let mut frame = [0u8; 280];
    let Some(n) = FrameWriter::new(255, 190).encode_raw(CMD::ID, CMD::EXTRA_CRC, &p, &mut frame) else {
        return;
    };
    let body = n - 2;
    frame[2] = IFLAG_SIGNED;
    let crc = mavlink::calculate_crc(&frame[1..body], CMD::EXTRA_CRC).to_le_bytes();
    let (header, payload) = frame[..body].split_at(HEADER);
    let mut signer = Signing::new(key.clone(), T0);
    let (trailer, sign) = meter.count(|| black_box(signer.sign(black_box(header), payload, crc, 0)));
    let mut verifier = Signing::new(key, T0);
    let (verdict, verify) =
        meter.count(|| black_box(verifier.verify(black_box(header), payload, crc, Some(&trailer))));
    // The same frame again: a replay, refused after the same hash.
    let (replay, verify_replay) =
        meter.count(|| black_box(verifier.verify(black_box(header), payload, crc, Some(&trailer))));
    Line::new("signing")
        .s("message", "COMMAND_LONG")
        .u("payload_bytes", payload.len() as u64)
        .u("sign", sign)
        .u("verify", verify)
        .b("verify_ok", verdict == Verdict::Ok)
        .u("verify_replay", verify_replay)
        .b("replay_refused", replay == Verdict::Replay)
        .end();
}

/// The image's sections, and the sizes of what a board holds; `bench_statics` is the bytes of the
/// harness's own statics in this image (not the board's).
fn sizes(kind: &str, bench_statics: usize) {
    let span = |a: *const u32, b: *const u32| addr(b) - addr(a);
    let text = span(addr_of!(__stext), addr_of!(__etext));
    let rodata = span(addr_of!(__srodata), addr_of!(__erodata));
    let data = span(addr_of!(__sdata), addr_of!(__edata));
    let bss = span(addr_of!(__sbss), addr_of!(__ebss));
    let uninit = span(addr_of!(__suninit), addr_of!(__euninit));
    let ram = span(addr_of!(__sdata), addr_of!(_stack_start));
    Line::new(kind)
        .u("n", N as u64)
        .u("vector_table", addr(addr_of!(__stext)) as u64)
        .u("text", text as u64)
        .u("rodata", rodata as u64)
        .u("data", data as u64)
        .u("bss", bss as u64)
        .u("uninit", uninit as u64)
        .u("ram_total", ram as u64)
        .u("core_bytes", size_of::<FlightCore<N>>() as u64)
        .u("sogp_bytes", size_of::<Sogp<N, GP_INPUTS>>() as u64)
        .u("autopilot_bytes", tick::autopilot_bytes() as u64)
        .u("bench_statics_bytes", bench_statics as u64)
        .end();
}

#[entry]
fn main() -> ! {
    // SAFETY: device registers of the MPS2 timer: free-running down-counter from 2^32 − 1.
    unsafe {
        write_volatile(TIMER0_RELOAD, u32::MAX);
        write_volatile(TIMER0_VALUE, u32::MAX);
        write_volatile(TIMER0_CTRL, 1);
    }
    let meter = Meter::calibrate();
    let (_, spin_check) = meter.count(|| spin(1_000));
    Line::new("meta")
        .s("cpu", cpu_name())
        .u("n", N as u64)
        .u("steps", canned::STEPS as u64)
        .u("cal_ticks_per_200k", meter.cal_ticks)
        .u("overhead", meter.overhead)
        .u("spin_2000_check", spin_check)
        .end();
    #[cfg(feature = "profile")]
    profile::run();
    #[cfg(not(any(feature = "profile", feature = "micro")))]
    {
        for c in Controller::ALL {
            fly(&meter, c);
        }
        for c in Controller::ALL {
            tick::fly(&meter, c);
        }
        sizes("size", size_of::<[u32; canned::STEPS]>() + tick::harness_bytes());
    }
    #[cfg(feature = "micro")]
    {
        sogp(&meter);
        signing(&meter);
        flops(&meter);
        fence(&meter);
        sqrt_check();
        sizes("size_micro", size_of::<canned::FullSogp<N>>() + size_of::<Sogp<N, GP_INPUTS>>());
    }
    Line::new("end").end();
    debug::exit(debug::EXIT_SUCCESS);
    loop {
        cortex_m::asm::bkpt();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    // The location only: formatting the message would pull every panic payload's Display into flash.
    // `msg` as "file:line": the location's parts, without core::fmt.
    let mut line = [0u8; 10];
    let (file, at) = match info.location() {
        Some(l) => (l.file(), digits(l.line(), &mut line)),
        None => ("?", 0),
    };
    out::write(b"{\"kind\":\"panic\",\"msg\":\"");
    out::write(file.as_bytes());
    if at < line.len() {
        out::write(b":");
        out::write(&line[at..]);
    }
    out::write(b"\"}\n");
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::bkpt();
    }
}

unsafe extern "C" {
    // cortex-m-rt's default handler (an endless loop), what every unused vector points at.
    fn DefaultHandler();
}

/// The external interrupt vectors of the MPS2 boards (32, the CMSDK peripherals'), all to the
/// default handler: the harness enables no interrupt (the profile samples with SysTick, an
/// exception). cortex-m-rt's generic table, without its `device` feature, has 240 entries:
/// 832 bytes more of a vector table that no board of this image has.
#[unsafe(link_section = ".vector_table.interrupts")]
#[unsafe(no_mangle)]
pub static __INTERRUPTS: [unsafe extern "C" fn(); 32] = [DefaultHandler; 32];

#[exception]
unsafe fn HardFault(ef: &ExceptionFrame) -> ! {
    let mut pc = [0u8; 10];
    let at = hex(ef.pc(), &mut pc);
    out::write(b"{\"kind\":\"panic\",\"msg\":\"hard fault at pc 0x");
    out::write(&pc[at..]);
    out::write(b"\"}\n");
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::bkpt();
    }
}

/// `v` in decimal at the end of `buf`; returns where the digits start.
fn digits(mut v: u32, buf: &mut [u8; 10]) -> usize {
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            return i;
        }
    }
}

/// `v` in lower-case hexadecimal at the end of `buf`; returns where the digits start.
fn hex(mut v: u32, buf: &mut [u8; 10]) -> usize {
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b"0123456789abcdef"[(v & 0xF) as usize];
        v >>= 4;
        if v == 0 {
            return i;
        }
    }
}
