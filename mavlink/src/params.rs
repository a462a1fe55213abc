//! The parameter service, protocol v1 with PX4 "bytewise" integers.
//!
//! Only MAV_PARAM_TYPE_INT32 and REAL32 are sent. An INT32 travels as its bit pattern in the
//! float field (`1` is 1.4e-45, `-1` is a NaN), so integers are converted with
//! `f32::from_bits`/`to_bits`, never arithmetic. A refused PARAM_SET gets PARAM_ERROR (MAVSDK
//! fails at once instead of retrying for 3 s) followed by the unchanged PARAM_VALUE (QGC and
//! pymavlink see the old value).

use crate::endpoint::{Endpoint, Link, LinkState, PARAM_READ_BITS, Peer};
use crate::vehicle::{ParamKind, ParamSetError, Vehicle};
use crate::wire::RawParamSet;
use crate::{PARAM_LIST_PERIOD_US, PARAM_READS_PER_POLL, PARAMS_PER_POLL_MAX};
use mavlink::MessageData;
use mavlink::dialects::common::{self as mav, MavMessage, MavParamError, MavParamType};
use mavlink::types::CharArray;
use plumb_hal::Instant;

/// Largest integer magnitude an `f32` holds exactly (the vehicle keeps integers in f32).
const MAX_EXACT_INT: i64 = 1 << 24;

/// The float field carrying int `v` bytewise.
pub fn int_to_wire(v: i32) -> f32 {
    f32::from_bits(v as u32)
}

/// The int carried bytewise in float field `wire`.
pub fn wire_to_int(wire: f32) -> i32 {
    wire.to_bits() as i32
}

/// A parameter list in progress on one link: next index, and when it is due.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ParamCursor {
    next: u16,
    due: Instant,
}

/// The wire float and type of a parameter value.
fn encode(kind: ParamKind, value: f32) -> (f32, MavParamType) {
    match kind {
        // The value is an exact integer; `as` saturates and maps NaN to 0.
        ParamKind::Int => (int_to_wire(value as i32), MavParamType::MAV_PARAM_TYPE_INT32),
        ParamKind::Float => (value, MavParamType::MAV_PARAM_TYPE_REAL32),
    }
}

/// The value a PARAM_SET asks for, as the vehicle holds it (integers as exact f32).
///
/// The sender's type decides how the float field is read: REAL32 as a float (so pymavlink's
/// default-typed `param_set_send(name, 1)` works on an integer parameter), any integer type
/// bytewise at its width. 64-bit types do not fit the 4-byte field. A type MAVLink does not
/// define (0, 11, 200, ...) is read as the parameter's own type, as PX4 does (it copies the
/// 4 bytes into the parameter whatever the type says); the answer then tells the sender.
fn decode_set(kind: ParamKind, ty: u8, wire: f32) -> Result<f32, ParamSetError> {
    use MavParamType as T;
    let ty = match ty {
        1..=10 => ty,
        _ if kind == ParamKind::Int => T::MAV_PARAM_TYPE_INT32 as u8,
        _ => T::MAV_PARAM_TYPE_REAL32 as u8,
    };
    let bits = wire.to_bits();
    let int: i64 = match ty {
        t if t == T::MAV_PARAM_TYPE_REAL32 as u8 => {
            if !wire.is_finite() {
                return Err(ParamSetError::NotFinite);
            }
            if kind == ParamKind::Int && libm::truncf(wire) != wire {
                return Err(ParamSetError::NotInteger);
            }
            return Ok(wire);
        }
        6 => i64::from(bits as i32),        // INT32
        5 => i64::from(bits),               // UINT32
        4 => i64::from(bits as u16 as i16), // INT16
        3 => i64::from(bits as u16),        // UINT16
        2 => i64::from(bits as u8 as i8),   // INT8
        1 => i64::from(bits as u8),         // UINT8
        // INT64, UINT64, REAL64
        _ => return Err(ParamSetError::TypeUnsupported),
    };
    if int.abs() > MAX_EXACT_INT {
        return Err(ParamSetError::OutOfRange);
    }
    Ok(int as f32)
}

fn error_code(e: ParamSetError) -> MavParamError {
    match e {
        ParamSetError::DoesNotExist => MavParamError::MAV_PARAM_ERROR_DOES_NOT_EXIST,
        ParamSetError::OutOfRange | ParamSetError::NotFinite | ParamSetError::NotInteger => {
            MavParamError::MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
        }
        ParamSetError::PermissionDenied => MavParamError::MAV_PARAM_ERROR_PERMISSION_DENIED,
        ParamSetError::ReadOnly => MavParamError::MAV_PARAM_ERROR_READ_ONLY,
        ParamSetError::TypeUnsupported => MavParamError::MAV_PARAM_ERROR_TYPE_UNSUPPORTED,
    }
}

/// PARAM_VALUE payload length: param_value, param_count, param_index, param_id, param_type.
const VALUE_LEN: usize = mav::PARAM_VALUE_DATA::ENCODED_LEN;

/// PARAM_VALUE of parameter `index`, as its raw payload in wire order (value, count, index,
/// the name cut to 16 bytes and NUL-padded, no terminator at 16, type): the bytes the typed
/// message serialises to, without building a `MavMessage` for each value of a list or a
/// burst of reads.
fn value_msg(vehicle: &impl Vehicle, index: u16) -> Option<[u8; VALUE_LEN]> {
    let p = vehicle.param(index)?;
    let (param_value, param_type) = encode(p.kind, p.value);
    let mut b = [0u8; VALUE_LEN];
    b[0..4].copy_from_slice(&param_value.to_le_bytes());
    b[4..6].copy_from_slice(&vehicle.param_count().to_le_bytes());
    b[6..8].copy_from_slice(&index.to_le_bytes());
    let name = p.name.as_bytes();
    let name = name.get(..16).unwrap_or(name);
    if let Some(d) = b.get_mut(8..8 + name.len()) {
        d.copy_from_slice(name);
    }
    b[24] = param_type as u8;
    Some(b)
}

/// Queue a PARAM_VALUE payload of [`value_msg`] on one link.
fn push_value(l: &mut LinkState, payload: &[u8; VALUE_LEN]) {
    l.push_raw(mav::PARAM_VALUE_DATA::ID, mav::PARAM_VALUE_DATA::EXTRA_CRC, payload);
}

fn error_msg(to: Peer, param_id: CharArray<16>, param_index: i16, e: ParamSetError) -> MavMessage {
    MavMessage::PARAM_ERROR(mav::PARAM_ERROR_DATA {
        param_index,
        target_system: to.system_id,
        target_component: to.component_id,
        param_id,
        error: error_code(e),
    })
}

/// The parameter a request names: by index when `index >= 0`, else by name.
fn lookup(vehicle: &impl Vehicle, index: i16, name: &CharArray<16>) -> Option<u16> {
    match u16::try_from(index) {
        Ok(i) => (i < vehicle.param_count()).then_some(i),
        Err(_) => param_named(vehicle, name),
    }
}

/// The bytes of a `param_id` that the dialect's `CharArray::to_str` reads: up to its first
/// zero byte.
fn name_bytes(id: &CharArray<16>) -> &[u8] {
    let data: &[u8; 16] = id;
    let len = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    data.get(..len).unwrap_or(&[])
}

/// The parameter named `id`, as [`Vehicle::param_index`] finds it by `id.to_str()`, compared
/// as bytes: the names are ASCII, so a `param_id` that is not UTF-8 names none either way, and
/// the image needs no UTF-8 validation (`to_str` and its table, 0.65 KB of the M4 image, issue 10).
fn param_named(vehicle: &impl Vehicle, id: &CharArray<16>) -> Option<u16> {
    let name = name_bytes(id);
    (0..vehicle.param_count()).find(|&i| vehicle.param(i).is_some_and(|p| p.name.as_bytes() == name))
}

impl Endpoint {
    /// PARAM_REQUEST_LIST: (re)start the paced list on the asking link.
    pub(crate) fn on_param_request_list(&mut self, link: Link, now: Instant) {
        self.link_mut(link).param_cursor = Some(ParamCursor { next: 0, due: now });
    }

    /// PARAM_REQUEST_READ: PARAM_VALUE (marked pending, sent by the next poll: a burst of
    /// reads costs one answer per parameter), or PARAM_ERROR(DOES_NOT_EXIST) at once.
    pub(crate) fn on_param_request_read(
        &mut self,
        link: Link,
        src: Peer,
        m: &mav::PARAM_REQUEST_READ_DATA,
        vehicle: &impl Vehicle,
    ) {
        let Some(index) = lookup(vehicle, m.param_index, &m.param_id) else {
            let msg = error_msg(src, m.param_id, m.param_index, ParamSetError::DoesNotExist);
            return self.queue(link, &msg);
        };
        let i = usize::from(index);
        match self.link_mut(link).param_reads.get_mut(i / 32) {
            Some(word) if i < PARAM_READ_BITS => *word |= 1 << (i % 32),
            _ => {
                if let Some(msg) = value_msg(vehicle, index) {
                    push_value(self.link_mut(link), &msg);
                }
            }
        }
    }

    /// Answer up to [`PARAM_READS_PER_POLL`] pending reads per link, lowest index first.
    pub(crate) fn run_param_reads(&mut self, vehicle: &impl Vehicle) {
        for l in &mut self.links {
            let mut sent = 0;
            let mut w = 0;
            while sent < PARAM_READS_PER_POLL
                && let Some(word) = l.param_reads.get_mut(w)
            {
                if *word == 0 {
                    w += 1;
                    continue;
                }
                let bit = word.trailing_zeros();
                *word &= !(1 << bit);
                let index = (w * 32) as u16 + bit as u16;
                if let Some(msg) = value_msg(vehicle, index) {
                    push_value(l, &msg);
                }
                sent += 1;
            }
        }
    }

    /// PARAM_SET: on success the new value on every link; on refusal PARAM_ERROR and the old
    /// value to the sender.
    pub(crate) fn on_param_set(
        &mut self,
        link: Link,
        src: Peer,
        m: &RawParamSet,
        vehicle: &mut impl Vehicle,
    ) {
        let found = param_named(vehicle, &m.param_id);
        let Some((index, kind)) = found.and_then(|i| vehicle.param(i).map(|p| (i, p.kind))) else {
            self.queue(link, &error_msg(src, m.param_id, -1, ParamSetError::DoesNotExist));
            return;
        };
        // The signing policy itself changes only from an authenticated sender while it is on.
        let guard = if name_bytes(&m.param_id) == crate::signing::SIGN_CFG_NAME.as_bytes()
            && !self.may_change_signing()
        {
            let text = "Signing: MAV_SIGN_CFG changes only over a signed link";
            self.queue_text_all(&crate::vehicle::StatusText::new(crate::vehicle::Severity::Warning, text));
            Err(ParamSetError::PermissionDenied)
        } else {
            Ok(())
        };
        let result = guard
            .and_then(|()| decode_set(kind, m.param_type, m.param_value))
            .and_then(|v| vehicle.param_set(index, v));
        let echo = value_msg(vehicle, index);
        match (result, echo) {
            (Ok(()), Some(echo)) => {
                for l in &mut self.links {
                    push_value(l, &echo);
                }
            }
            (Ok(()), None) => {}
            (Err(e), echo) => {
                let param_index = i16::try_from(index).unwrap_or(-1);
                self.queue(link, &error_msg(src, m.param_id, param_index, e));
                if let Some(echo) = echo {
                    push_value(self.link_mut(link), &echo);
                }
            }
        }
    }

    /// Send the due part of every link's parameter list: one value per
    /// [`PARAM_LIST_PERIOD_US`], at most [`PARAMS_PER_POLL_MAX`] per poll.
    pub(crate) fn run_param_lists(&mut self, now: Instant, vehicle: &impl Vehicle) {
        let count = vehicle.param_count();
        for l in &mut self.links {
            let Some(mut c) = l.param_cursor else { continue };
            let mut sent = 0;
            while c.due <= now && sent < PARAMS_PER_POLL_MAX && c.next < count {
                if let Some(msg) = value_msg(vehicle, c.next) {
                    push_value(l, &msg);
                }
                c.next += 1;
                c.due = c.due.add_micros(PARAM_LIST_PERIOD_US);
                sent += 1;
            }
            if c.due < now {
                c.due = now;
            }
            l.param_cursor = (c.next < count).then_some(c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The bytes compared are those `CharArray::to_str` gives, for any 16 bytes.
        #[test]
        fn name_bytes_are_what_to_str_reads(raw in proptest::array::uniform16(prop_oneof![Just(0u8), Just(b'A'), Just(0xC3u8), Just(0xA9u8), any::<u8>()])) {
            let id = CharArray::<16>::from(raw);
            if let Ok(s) = id.to_str() {
                prop_assert_eq!(name_bytes(&id), s.as_bytes());
            } else {
                prop_assert!(core::str::from_utf8(name_bytes(&id)).is_err());
            }
        }
    }

    #[test]
    fn bytewise_ints_match_the_wire_observations() {
        // mavsdk.md §7: COM_RC_IN_MODE=1 arrives as 1.4e-45, -1 as NaN (0xFFFFFFFF).
        assert_eq!(int_to_wire(1), f32::from_bits(1));
        assert!((int_to_wire(1) - 1.4e-45).abs() < 1e-45);
        assert!(int_to_wire(-1).is_nan());
        assert_eq!(int_to_wire(-1).to_bits(), 0xFFFF_FFFF);
    }

    #[test]
    fn set_values_decode_by_the_senders_type() {
        use MavParamType as T;
        assert_eq!(decode_set(ParamKind::Int, T::MAV_PARAM_TYPE_INT32 as u8, int_to_wire(-1)), Ok(-1.0));
        assert_eq!(decode_set(ParamKind::Int, T::MAV_PARAM_TYPE_REAL32 as u8, 3.0), Ok(3.0));
        assert_eq!(
            decode_set(ParamKind::Int, T::MAV_PARAM_TYPE_REAL32 as u8, 3.5),
            Err(ParamSetError::NotInteger)
        );
        assert_eq!(
            decode_set(ParamKind::Float, T::MAV_PARAM_TYPE_REAL32 as u8, f32::NAN),
            Err(ParamSetError::NotFinite)
        );
        assert_eq!(
            decode_set(ParamKind::Float, T::MAV_PARAM_TYPE_REAL32 as u8, f32::INFINITY),
            Err(ParamSetError::NotFinite)
        );
        assert_eq!(
            decode_set(ParamKind::Int, T::MAV_PARAM_TYPE_INT32 as u8, int_to_wire(1 << 30)),
            Err(ParamSetError::OutOfRange)
        );
        assert_eq!(decode_set(ParamKind::Int, T::MAV_PARAM_TYPE_INT8 as u8, f32::from_bits(0xFF)), Ok(-1.0));
        assert_eq!(
            decode_set(ParamKind::Int, T::MAV_PARAM_TYPE_UINT8 as u8, f32::from_bits(0xFF)),
            Ok(255.0)
        );
        assert_eq!(
            decode_set(ParamKind::Int, T::MAV_PARAM_TYPE_INT64 as u8, 0.0),
            Err(ParamSetError::TypeUnsupported)
        );
    }

    #[test]
    fn an_unknown_param_type_is_read_as_the_parameters_own_type() {
        // Issue 11.6: PARAM_SET with param_type 0, 11 or 200 got no reply at all.
        for ty in [0u8, 11, 200] {
            assert_eq!(decode_set(ParamKind::Float, ty, 2.5), Ok(2.5));
            assert_eq!(decode_set(ParamKind::Int, ty, int_to_wire(3)), Ok(3.0));
        }
    }

    proptest! {
        #[test]
        fn int_bytewise_round_trip(v: i32) {
            prop_assert_eq!(wire_to_int(int_to_wire(v)), v);
            // Through the wire bytes too (as PARAM_VALUE serialises the f32).
            let bytes = int_to_wire(v).to_le_bytes();
            prop_assert_eq!(wire_to_int(f32::from_le_bytes(bytes)), v);
        }

        #[test]
        fn exact_ints_survive_encode_and_decode(v in -(1i32 << 24)..=(1 << 24)) {
            let (wire, ty) = encode(ParamKind::Int, v as f32);
            prop_assert_eq!(ty, MavParamType::MAV_PARAM_TYPE_INT32);
            prop_assert_eq!(decode_set(ParamKind::Int, ty as u8, wire), Ok(v as f32));
        }
    }
}
