//! What the two host callgrind programs share (`firmware/benches/icount.rs`,
//! `mavlink/benches/icount.rs`): the counted region and the thread a case runs on.

/// Stack of the thread a case runs on (the N = 100 SOGP cases hold several copies of the model).
pub const CASE_STACK_BYTES: usize = 64 << 20;

/// The one function callgrind counts in (inclusive of everything it calls).
#[inline(never)]
pub fn plumb_icount_region(f: &mut dyn FnMut()) {
    f();
}

/// `run(case)` on a thread of its own: its stack is a fresh mapping, so where the case's locals
/// fall (and with that the path glibc's memcpy takes, which counts differently with the
/// alignment) does not move with the length of the environment or of the program's path.
pub fn on_case_thread<T: Send + 'static>(case: &str, run: fn(&str) -> Option<T>) -> Option<T> {
    std::thread::Builder::new()
        .stack_size(CASE_STACK_BYTES)
        .spawn({
            let case = case.to_string();
            move || run(&case)
        })
        .ok()
        .and_then(|t| t.join().ok())
        .flatten()
}
