//! Put memory.x and device.x where the linker finds them (the cortex-m-rt convention; device.x,
//! which cortex-m-rt's `device` feature includes, names no interrupt handler: every vector of
//! the image's `__INTERRUPTS` is the default handler).
use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    fs::copy("memory.x", out.join("memory.x")).expect("memory.x is beside build.rs");
    fs::copy("device.x", out.join("device.x")).expect("device.x is beside build.rs");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=device.x");
    println!("cargo:rerun-if-changed=build.rs");
}
