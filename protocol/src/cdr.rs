//! CDR encoding with the 4-byte encapsulation header, as ROS 2 puts on the wire.
//!
//! Alignment is relative to the first byte after the header (the CDR rule ROS 2 follows): an `f64` that follows a
//! `u32` at body offset 0 starts at body offset 8.

use byteorder::{BigEndian, LittleEndian};

use crate::{DecodeError, Message, ValidationError};

/// The encapsulation header of plain CDR, little endian (`CDR_LE`), with zero options.
pub const ENCAPSULATION_CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Largest payload [`decode`] accepts, in bytes.
pub const MAX_PAYLOAD: usize = 1 << 20;

/// Validates `message` and encodes it as CDR little endian with the encapsulation header.
pub fn encode<M: Message>(message: &M) -> Result<Vec<u8>, ValidationError> {
    let mut out = Vec::with_capacity(64);
    encode_into(message, &mut out)?;
    Ok(out)
}

/// Like [`encode`], into a buffer that is cleared first; a reused buffer makes encoding allocation-free once it
/// has grown to the message's size.
pub fn encode_into<M: Message>(message: &M, out: &mut Vec<u8>) -> Result<(), ValidationError> {
    message.validate()?;
    out.clear();
    out.extend_from_slice(&ENCAPSULATION_CDR_LE);
    // Writing into a Vec cannot fail and every comanip type has a known length, so the only error left is a
    // sequence longer than u32, which validation has already ruled out.
    cdr_encoding::to_writer::<M, LittleEndian, _>(&mut *out, message)
        .map_err(|e| ValidationError::new("", format!("cannot encode: {e}")))
}

/// Decodes and validates a CDR payload (little or big endian) with its encapsulation header.
///
/// Rejects truncated and oversized payloads, unknown encapsulations, bodies that do not match the type, bytes
/// beyond the at most 3 bytes of alignment padding a sender may append, and messages that fail validation.
pub fn decode<M: Message>(payload: &[u8]) -> Result<M, DecodeError> {
    if payload.len() > MAX_PAYLOAD {
        return Err(DecodeError::TooLarge(payload.len()));
    }
    if payload.len() < 4 {
        return Err(DecodeError::Truncated(payload.len()));
    }
    let body = &payload[4..];
    let (message, used) = match [payload[0], payload[1]] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<M, LittleEndian>(body),
        [0x00, 0x00] => cdr_encoding::from_bytes::<M, BigEndian>(body),
        other => return Err(DecodeError::Encapsulation(other)),
    }
    .map_err(|e| DecodeError::Malformed(e.to_string()))?;
    let rest = &body[used.min(body.len())..];
    if rest.len() > 3 || rest.iter().any(|&b| b != 0) {
        return Err(DecodeError::TrailingBytes(rest.len()));
    }
    message.validate()?;
    Ok(message)
}
