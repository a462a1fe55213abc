//! ULog encoder: PX4's log format (<https://docs.px4.io/main/en/dev_log/ulog_file_format.html>),
//! read by pyulog (`ulog_info`, `ulog_params`), PlotJuggler and Flight Review.
//!
//! No heap and no std: every message goes straight to a [`LogSink`] (a file in SITL, an SD card
//! or flash on a board) as `[u16 size][u8 type][payload]`, little-endian. The file is
//!
//! ```text
//! header (16 B) → flag bits 'B' → definitions: 'I' info, 'P' parameters, 'F' formats
//!               → data: 'A' add-logged, 'D' data, 'L' logged strings
//! ```
//!
//! A topic is a [`Topic`]: a name and PX4's field list (`"uint64_t timestamp;float x;..."`,
//! packed, the first field the timestamp \[µs\]). A data record is built in a [`Record`] and its
//! length is checked against the topic's format, so a reader never sees a short message.

/// ULog magic and version 1 (the first 8 bytes of every file).
pub const MAGIC: [u8; 8] = [b'U', b'L', b'o', b'g', 0x01, 0x12, 0x35, 0x01];

/// Topics one writer can subscribe ('A' messages); sizes are kept for the length check.
/// 32 × 2 B: PX4 logs about 60 topics, Plumb needs a dozen.
pub const MAX_TOPICS: usize = 32;

/// Longest info/parameter key (`"char[N] name"`), the key length being one byte.
const MAX_KEY: usize = 255;

/// Where the bytes go.
pub trait LogSink {
    /// The storage's error.
    type Error;
    /// Write all of `bytes` (a file, a flash page buffer).
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), Self::Error>;
}

/// Why a message was not written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ULogError<E> {
    /// The sink refused the bytes.
    Sink(E),
    /// A message would exceed the 16-bit size field or a key the 8-bit key length.
    TooLong,
    /// A definition ('I', 'P', 'F') after the first subscription, or data before one.
    Order,
    /// A topic field list names an unknown type, or a record's length differs from it.
    Format,
    /// More than [`MAX_TOPICS`] subscriptions, or data for an unknown message id.
    Topic,
}

/// A topic: its name and its packed field list, PX4 style.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    /// Topic name, e.g. `vehicle_local_position`.
    pub name: &'static str,
    /// Fields, `type name;` each, the first `uint64_t timestamp`.
    pub fields: &'static str,
}

impl Topic {
    /// The packed size of one record \[bytes\], or `None` if a type is unknown (only the basic
    /// ULog types: nested formats are not used by Plumb).
    pub fn record_size(&self) -> Option<usize> {
        fields_size(self.fields)
    }
}

fn type_size(t: &str) -> Option<usize> {
    Some(match t {
        "int8_t" | "uint8_t" | "bool" | "char" => 1,
        "int16_t" | "uint16_t" => 2,
        "int32_t" | "uint32_t" | "float" => 4,
        "int64_t" | "uint64_t" | "double" => 8,
        _ => return None,
    })
}

/// The packed size of a field list `"type name;type[n] name;..."`.
pub fn fields_size(fields: &str) -> Option<usize> {
    let mut total = 0usize;
    for field in fields.split(';').filter(|f| !f.is_empty()) {
        let (ty, _name) = field.split_once(' ')?;
        let (base, count) = match ty.split_once('[') {
            Some((b, rest)) => (b, rest.strip_suffix(']')?.parse::<usize>().ok()?),
            None => (ty, 1),
        };
        total = total.checked_add(type_size(base)?.checked_mul(count)?)?;
    }
    Some(total)
}

/// One data record being packed (little-endian, no padding), at most `N` bytes. Writing past
/// `N` marks it overflowed and the writer refuses it.
#[derive(Debug, Clone)]
pub struct Record<const N: usize> {
    buf: [u8; N],
    len: usize,
    overflow: bool,
}

impl<const N: usize> Default for Record<N> {
    fn default() -> Self {
        Self { buf: [0; N], len: 0, overflow: false }
    }
}

impl<const N: usize> Record<N> {
    /// A record starting with its timestamp \[µs\].
    pub fn new(timestamp_us: u64) -> Self {
        let mut r = Self::default();
        r.u64(timestamp_us);
        r
    }

    /// Append raw bytes.
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        match self.buf.get_mut(self.len..self.len.saturating_add(b.len())) {
            Some(dst) => {
                dst.copy_from_slice(b);
                self.len += b.len();
            }
            None => self.overflow = true,
        }
        self
    }

    /// Append a `uint64_t`.
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }
    /// Append a `uint32_t`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }
    /// Append a `uint16_t`.
    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }
    /// Append a `uint8_t`.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.bytes(&[v])
    }
    /// Append a `bool`.
    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.u8(u8::from(v))
    }
    /// Append a `float`.
    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }
    /// Append `float`s (a `float[n]` field).
    pub fn f32s(&mut self, v: &[f32]) -> &mut Self {
        for &x in v {
            self.f32(x);
        }
        self
    }
    /// Append a `double`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }

    /// The packed bytes, or `None` if something did not fit.
    pub fn as_bytes(&self) -> Option<&[u8]> {
        if self.overflow { None } else { self.buf.get(..self.len) }
    }
}

/// A fixed-capacity text buffer for keys (`"float PLB_ATT_WN"`), no heap.
struct Key {
    buf: [u8; MAX_KEY],
    len: usize,
    overflow: bool,
}

impl Key {
    fn new() -> Self {
        Self { buf: [0; MAX_KEY], len: 0, overflow: false }
    }
    fn push(&mut self, s: &[u8]) -> &mut Self {
        match self.buf.get_mut(self.len..self.len.saturating_add(s.len())) {
            Some(dst) => {
                dst.copy_from_slice(s);
                self.len += s.len();
            }
            None => self.overflow = true,
        }
        self
    }
    fn push_usize(&mut self, mut v: usize) -> &mut Self {
        let mut digits = [0u8; 20];
        let mut n = 0;
        loop {
            if let Some(d) = digits.get_mut(n) {
                *d = b'0' + (v % 10) as u8;
            }
            n += 1;
            v /= 10;
            if v == 0 || n == digits.len() {
                break;
            }
        }
        for i in (0..n).rev() {
            let d = digits.get(i).copied().unwrap_or(b'0');
            self.push(&[d]);
        }
        self
    }
    fn get(&self) -> Option<&[u8]> {
        if self.overflow { None } else { self.buf.get(..self.len) }
    }
}

/// Log levels: syslog's, the scale of ULog's 'L' messages (sent as ASCII digits, as PX4 does)
/// and of MAVLink's MAV_SEVERITY (the MAVLink crate's `Severity` is this type).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// '0' EMERG: the system is unusable.
    Emergency,
    /// '1' ALERT: action must be taken immediately.
    Alert,
    /// '2' CRIT: critical condition.
    Critical,
    /// '3' ERR: error condition.
    Error,
    /// '4' WARNING: something may go wrong.
    Warning,
    /// '5' NOTICE: normal but significant.
    Notice,
    /// '6' INFO: informational.
    Info,
    /// '7' DEBUG.
    Debug,
}

impl Level {
    /// The level of a MAVLink `MAV_SEVERITY` (0..7, the same scale).
    pub fn from_severity(s: u8) -> Self {
        match s {
            0 => Level::Emergency,
            1 => Level::Alert,
            2 => Level::Critical,
            3 => Level::Error,
            4 => Level::Warning,
            5 => Level::Notice,
            6 => Level::Info,
            _ => Level::Debug,
        }
    }

    fn ascii(self) -> u8 {
        b'0' + self as u8
    }
}

/// The writer: definitions first, then subscriptions and data.
#[derive(Debug)]
pub struct ULogWriter<S: LogSink> {
    sink: S,
    /// Record sizes of the subscribed topics, by message id.
    sizes: [u16; MAX_TOPICS],
    subscribed: u16,
}

impl<S: LogSink> ULogWriter<S> {
    /// Start a file: the header (with the start time \[µs\]) and the flag bits (none set).
    pub fn new(mut sink: S, start_us: u64) -> Result<Self, ULogError<S::Error>> {
        sink.write_all(&MAGIC).map_err(ULogError::Sink)?;
        sink.write_all(&start_us.to_le_bytes()).map_err(ULogError::Sink)?;
        let mut w = Self { sink, sizes: [0; MAX_TOPICS], subscribed: 0 };
        // 'B': compat[8], incompat[8], appended offsets[3] u64: nothing appended.
        w.message(b'B', &[&[0u8; 40]])?;
        Ok(w)
    }

    /// The sink (to flush it).
    pub fn sink_mut(&mut self) -> &mut S {
        &mut self.sink
    }

    /// Finish: give the sink back.
    pub fn into_sink(self) -> S {
        self.sink
    }

    fn message(&mut self, kind: u8, parts: &[&[u8]]) -> Result<(), ULogError<S::Error>> {
        let size: usize = parts.iter().map(|p| p.len()).sum();
        let size = u16::try_from(size).map_err(|_| ULogError::TooLong)?;
        let [lo, hi] = size.to_le_bytes();
        self.sink.write_all(&[lo, hi, kind]).map_err(ULogError::Sink)?;
        for p in parts {
            self.sink.write_all(p).map_err(ULogError::Sink)?;
        }
        Ok(())
    }

    fn definition(&mut self) -> Result<(), ULogError<S::Error>> {
        if self.subscribed == 0 { Ok(()) } else { Err(ULogError::Order) }
    }

    fn key_value(&mut self, kind: u8, key: &Key, value: &[u8]) -> Result<(), ULogError<S::Error>> {
        let key = key.get().ok_or(ULogError::TooLong)?;
        let len = u8::try_from(key.len()).map_err(|_| ULogError::TooLong)?;
        self.message(kind, &[&[len], key, value])
    }

    /// An 'I' string, e.g. `sys_name` = `Plumb` (key `char[5] sys_name`).
    pub fn info_str(&mut self, name: &str, value: &str) -> Result<(), ULogError<S::Error>> {
        self.definition()?;
        let mut key = Key::new();
        key.push(b"char[").push_usize(value.len()).push(b"] ").push(name.as_bytes());
        self.key_value(b'I', &key, value.as_bytes())
    }

    /// An 'I' 32-bit integer (key `int32_t name`).
    pub fn info_i32(&mut self, name: &str, value: i32) -> Result<(), ULogError<S::Error>> {
        self.definition()?;
        let mut key = Key::new();
        key.push(b"int32_t ").push(name.as_bytes());
        self.key_value(b'I', &key, &value.to_le_bytes())
    }

    /// A 'P' float parameter (key `float NAME`).
    pub fn param_f32(&mut self, name: &str, value: f32) -> Result<(), ULogError<S::Error>> {
        self.definition()?;
        let mut key = Key::new();
        key.push(b"float ").push(name.as_bytes());
        self.key_value(b'P', &key, &value.to_le_bytes())
    }

    /// A 'P' integer parameter (key `int32_t NAME`).
    pub fn param_i32(&mut self, name: &str, value: i32) -> Result<(), ULogError<S::Error>> {
        self.definition()?;
        let mut key = Key::new();
        key.push(b"int32_t ").push(name.as_bytes());
        self.key_value(b'P', &key, &value.to_le_bytes())
    }

    /// An 'F' format: `name:fields`.
    pub fn format(&mut self, topic: &Topic) -> Result<(), ULogError<S::Error>> {
        self.definition()?;
        topic.record_size().ok_or(ULogError::Format)?;
        self.message(b'F', &[topic.name.as_bytes(), b":", topic.fields.as_bytes()])
    }

    /// An 'A' subscription of instance 0 of `topic` (its format written before); returns its
    /// message id for [`ULogWriter::data`]. Ends the definitions.
    pub fn subscribe(&mut self, topic: &Topic) -> Result<u16, ULogError<S::Error>> {
        let size = topic.record_size().ok_or(ULogError::Format)?;
        let size = u16::try_from(size).map_err(|_| ULogError::TooLong)?;
        let id = self.subscribed;
        let slot = self.sizes.get_mut(usize::from(id)).ok_or(ULogError::Topic)?;
        *slot = size;
        self.message(b'A', &[&[0u8], &id.to_le_bytes(), topic.name.as_bytes()])?;
        self.subscribed += 1;
        Ok(id)
    }

    /// A 'D' record of the topic subscribed as `msg_id`.
    pub fn data<const N: usize>(&mut self, msg_id: u16, rec: &Record<N>) -> Result<(), ULogError<S::Error>> {
        if msg_id >= self.subscribed {
            return Err(ULogError::Topic);
        }
        let bytes = rec.as_bytes().ok_or(ULogError::Format)?;
        let expected = self.sizes.get(usize::from(msg_id)).copied().ok_or(ULogError::Topic)?;
        if bytes.len() != usize::from(expected) {
            return Err(ULogError::Format);
        }
        self.message(b'D', &[&msg_id.to_le_bytes(), bytes])
    }

    /// An 'L' logged string (STATUSTEXT's counterpart) at `timestamp_us`.
    pub fn log(&mut self, level: Level, timestamp_us: u64, text: &str) -> Result<(), ULogError<S::Error>> {
        if self.subscribed == 0 {
            return Err(ULogError::Order);
        }
        self.message(b'L', &[&[level.ascii()], &timestamp_us.to_le_bytes(), text.as_bytes()])
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::vec::Vec;

    use super::*;

    struct VecSink(Vec<u8>);
    impl LogSink for VecSink {
        type Error = ();
        fn write_all(&mut self, bytes: &[u8]) -> Result<(), ()> {
            self.0.extend_from_slice(bytes);
            Ok(())
        }
    }

    const POS: Topic = Topic { name: "pos", fields: "uint64_t timestamp;float x;float[2] ye;bool ok" };

    /// Split a file after its header into (type, payload) messages.
    fn messages(file: &[u8]) -> Vec<(u8, Vec<u8>)> {
        let mut out = Vec::new();
        let mut at = 16;
        while at < file.len() {
            let size = usize::from(u16::from_le_bytes([file[at], file[at + 1]]));
            out.push((file[at + 2], file[at + 3..at + 3 + size].to_vec()));
            at += 3 + size;
        }
        assert_eq!(at, file.len(), "a message overran the file");
        out
    }

    #[test]
    fn field_list_sizes_count_arrays_and_refuse_unknown_types() {
        assert_eq!(POS.record_size(), Some(8 + 4 + 8 + 1));
        assert_eq!(fields_size("uint64_t timestamp;vector3 v"), None);
        assert_eq!(fields_size("uint64_t timestamp;float[x] v"), None);
    }

    #[test]
    fn a_file_has_the_header_flags_definitions_then_data_in_order() {
        let mut w = ULogWriter::new(VecSink(Vec::new()), 1234).unwrap();
        w.info_str("sys_name", "Plumb").unwrap();
        w.param_f32("PLB_ATT_WN", 12.0).unwrap();
        w.param_i32("PLB_CTRL", 5).unwrap();
        w.format(&POS).unwrap();
        let id = w.subscribe(&POS).unwrap();
        assert_eq!(w.info_str("late", "x"), Err(ULogError::Order));
        let mut r = Record::<64>::new(10);
        r.f32(1.0).f32s(&[2.0, 3.0]).bool(true);
        w.data(id, &r).unwrap();
        w.log(Level::Info, 10, "Armed").unwrap();
        let file = w.into_sink().0;
        assert_eq!(&file[..8], &MAGIC);
        assert_eq!(u64::from_le_bytes(file[8..16].try_into().unwrap()), 1234);
        let m = messages(&file);
        let kinds: Vec<u8> = m.iter().map(|(k, _)| *k).collect();
        assert_eq!(kinds, b"BIPPFADL");
        assert_eq!(m[1].1, [&[16u8][..], b"char[5] sys_name", b"Plumb"].concat());
        assert_eq!(m[2].1, [&[16u8][..], b"float PLB_ATT_WN", &12.0f32.to_le_bytes()].concat());
        assert_eq!(m[4].1, [&b"pos:"[..], POS.fields.as_bytes()].concat());
        assert_eq!(m[5].1, [&[0u8, 0, 0][..], b"pos"].concat());
        assert_eq!(m[6].1.len(), 2 + 21);
        assert_eq!(m[7].1, [&b"6"[..], &10u64.to_le_bytes(), b"Armed"].concat());
    }

    #[test]
    fn a_record_of_the_wrong_length_or_for_no_topic_is_refused() {
        let mut w = ULogWriter::new(VecSink(Vec::new()), 0).unwrap();
        let r = Record::<64>::new(0);
        assert_eq!(w.data(0, &r), Err(ULogError::Topic));
        w.format(&POS).unwrap();
        let id = w.subscribe(&POS).unwrap();
        assert_eq!(w.data(id, &r), Err(ULogError::Format));
        let mut tiny = Record::<4>::new(0);
        tiny.f32(1.0);
        assert_eq!(tiny.as_bytes(), None);
    }

    #[test]
    fn keys_carry_the_decimal_string_length() {
        let mut k = Key::new();
        k.push_usize(0).push(b" ").push_usize(1207);
        assert_eq!(k.get(), Some(&b"0 1207"[..]));
    }
}
