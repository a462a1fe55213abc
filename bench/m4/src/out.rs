//! The image's JSON lines, written without `core::fmt`.
//!
//! `hprintln!` formats through `core::fmt` (its `write`, `Formatter::pad`, `pad_integral`, the
//! `Display` and `Debug` impls of every argument type, and the `fmt::Arguments` built at each call
//! site): about 9 KB of the image for a harness that only prints integers, booleans and names.
//! [`Line`] builds one `{"kind":…,…}` object in a buffer, with integers in decimal, and writes
//! it to the host's stdout over semihosting in one call.

use cortex_m_semihosting::hio::{self, HostStream};

/// Bytes of one line (the longest, a `tick` object, is about 600).
const CAP: usize = 1024;

/// The host's stdout, opened on the first line.
static mut STDOUT: Option<HostStream> = None;

/// One JSON object, written out by [`Line::end`]. Keys and strings are the program's own (no
/// escaping: none holds a quote or a backslash).
pub struct Line {
    buf: [u8; CAP],
    len: usize,
}

impl Line {
    /// `{"kind":"KIND"`.
    #[inline(never)]
    pub fn new(kind: &str) -> Self {
        let mut l = Line { buf: [0; CAP], len: 0 };
        l.raw(b"{\"kind\":\"");
        l.raw(kind.as_bytes());
        l.raw(b"\"");
        l
    }

    fn raw(&mut self, b: &[u8]) {
        let n = b.len().min(CAP - self.len);
        self.buf[self.len..self.len + n].copy_from_slice(&b[..n]);
        self.len += n;
    }

    fn key(&mut self, k: &str) {
        self.raw(b",\"");
        self.raw(k.as_bytes());
        self.raw(b"\":");
    }

    // Not inlined, and the digits above 2^32 through the library's u64 division (LLVM would
    // otherwise expand each u64 division by 10 in line); the index passes through `black_box`
    // so that LLVM does not unroll the loop twenty times either.
    #[inline(never)]
    fn decimal(&mut self, mut v: u64) {
        let mut d = [0u8; 20];
        let mut i = d.len();
        let ten = core::hint::black_box(10u64);
        loop {
            i = core::hint::black_box(i) - 1;
            d[i] = b'0' + (v % ten) as u8;
            v /= ten;
            if v == 0 {
                break;
            }
        }
        self.raw(&d[i..]);
    }

    /// `,"k":v` for an unsigned integer.
    pub fn u(&mut self, k: &str, v: impl Into<u64>) -> &mut Self {
        self.unsigned(k, v.into())
    }

    #[inline(never)]
    fn unsigned(&mut self, k: &str, v: u64) -> &mut Self {
        self.key(k);
        self.decimal(v);
        self
    }

    /// `,"k":v` for a signed integer.
    #[inline(never)]
    pub fn i(&mut self, k: &str, v: i64) -> &mut Self {
        self.key(k);
        if v < 0 {
            self.raw(b"-");
        }
        self.decimal(v.unsigned_abs());
        self
    }

    /// `,"k":true|false`.
    #[inline(never)]
    pub fn b(&mut self, k: &str, v: bool) -> &mut Self {
        self.key(k);
        self.raw(if v { b"true" } else { b"false" });
        self
    }

    /// `,"k":"v"`.
    #[inline(never)]
    pub fn s(&mut self, k: &str, v: &str) -> &mut Self {
        self.key(k);
        self.raw(b"\"");
        self.raw(v.as_bytes());
        self.raw(b"\"");
        self
    }

    /// `,"k":[a,b,…]`.
    #[inline(never)]
    pub fn list(&mut self, k: &str, v: &[u16]) -> &mut Self {
        self.key(k);
        self.raw(b"[");
        for (j, &x) in v.iter().enumerate() {
            if j > 0 {
                self.raw(b",");
            }
            self.decimal(u64::from(x));
        }
        self.raw(b"]");
        self
    }

    /// Close the object and write the line.
    #[inline(never)]
    pub fn end(&mut self) {
        self.raw(b"}\n");
        write(&self.buf[..self.len]);
    }
}

/// Bytes to the host's stdout (nothing if the host refuses to open it).
pub fn write(bytes: &[u8]) {
    // SAFETY: single-threaded, and no interrupt handler prints: one reference at a time.
    let out = unsafe { &mut *core::ptr::addr_of_mut!(STDOUT) };
    if out.is_none() {
        *out = hio::hstdout().ok();
    }
    if let Some(s) = out.as_mut() {
        let _ = s.write_all(bytes);
    }
}
