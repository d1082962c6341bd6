//! Dynamixel protocol 1.0 packets (<https://emanual.robotis.com/docs/en/dxl/protocol1/>):
//!
//! ```text
//! instruction  FF FF id length instruction params… checksum
//! status       FF FF id length error       params… checksum
//! ```
//!
//! `length` = params + 2, `checksum` = !(id + length + instruction-or-error + Σ params).
//! Encoding writes into a caller's buffer (no allocation on the tick's path); decoding checks
//! everything a status packet can get wrong and says which.

/// Addresses every servo; no status packet comes back.
pub const BROADCAST: u8 = 0xFE;

/// Instructions.
pub mod instruction {
    /// Is anyone there.
    pub const PING: u8 = 0x01;
    /// Read a range of the control table.
    pub const READ: u8 = 0x02;
    /// Write a range of the control table.
    pub const WRITE: u8 = 0x03;
    /// One write to many servos (broadcast, no answer).
    pub const SYNC_WRITE: u8 = 0x83;
}

/// The longest packet this code builds or takes: a SYNC_WRITE of 3 bytes to 18 servos is 62.
pub const MAX_PACKET: usize = 160;

/// Why bytes are not a status packet.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum StatusError {
    /// Fewer bytes than the packet needs.
    #[error("short packet: {0} bytes")]
    Short(usize),
    /// Not starting FF FF.
    #[error("no FF FF header")]
    Header,
    /// The checksum does not match.
    #[error("checksum {found:#04x}, expected {expected:#04x}")]
    Checksum {
        /// In the packet.
        found: u8,
        /// Computed.
        expected: u8,
    },
    /// From another servo than asked.
    #[error("answer from id {found}, expected {expected}")]
    WrongId {
        /// In the packet.
        found: u8,
        /// Asked.
        expected: u8,
    },
    /// Another number of parameters than asked for.
    #[error("{found} parameters, expected {expected}")]
    WrongLength {
        /// In the packet.
        found: usize,
        /// Asked.
        expected: usize,
    },
}

/// The checksum of a packet's body (id … last parameter).
pub fn checksum(body: &[u8]) -> u8 {
    !body.iter().fold(0u8, |s, b| s.wrapping_add(*b))
}

/// Writes an instruction packet into `out`; its length in bytes.
///
/// ```
/// use hal::dynamixel::protocol::{instruction, write_instruction};
/// let mut out = [0u8; 16];
/// // Read 2 bytes at 0x2B of servo 1: the e-manual's own example.
/// let n = write_instruction(&mut out, 1, instruction::READ, &[0x2B, 0x01]);
/// assert_eq!(&out[..n], &[0xFF, 0xFF, 0x01, 0x04, 0x02, 0x2B, 0x01, 0xCC]);
/// ```
pub fn write_instruction(out: &mut [u8], id: u8, instruction: u8, params: &[u8]) -> usize {
    let n = params.len() + 6;
    out[..2].copy_from_slice(&[0xFF, 0xFF]);
    out[2] = id;
    out[3] = (params.len() + 2) as u8;
    out[4] = instruction;
    out[5..5 + params.len()].copy_from_slice(params);
    out[n - 1] = checksum(&out[2..n - 1]);
    n
}

/// Writes a status packet (the emulator's side); its length.
pub fn write_status(out: &mut [u8], id: u8, error: u8, params: &[u8]) -> usize {
    write_instruction(out, id, error, params)
}

/// The length of a status packet carrying `params` bytes.
pub const fn status_len(params: usize) -> usize {
    params + 6
}

/// A status packet, checked: from servo `id`, with `params` parameters. Its error byte and
/// its parameters.
pub fn read_status(bytes: &[u8], id: u8, params: usize) -> Result<(u8, &[u8]), StatusError> {
    if bytes.len() < 6 {
        return Err(StatusError::Short(bytes.len()));
    }
    if bytes[0] != 0xFF || bytes[1] != 0xFF {
        return Err(StatusError::Header);
    }
    let found_len = (bytes[3] as usize).saturating_sub(2);
    if bytes.len() < status_len(found_len) {
        return Err(StatusError::Short(bytes.len()));
    }
    let end = status_len(found_len) - 1;
    let expected = checksum(&bytes[2..end]);
    if bytes[end] != expected {
        return Err(StatusError::Checksum {
            found: bytes[end],
            expected,
        });
    }
    if bytes[2] != id {
        return Err(StatusError::WrongId {
            found: bytes[2],
            expected: id,
        });
    }
    if found_len != params {
        return Err(StatusError::WrongLength {
            found: found_len,
            expected: params,
        });
    }
    Ok((bytes[4], &bytes[5..end]))
}

/// An instruction packet as the emulator parses it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Instruction<'a> {
    /// Addressed servo ([`BROADCAST`]: all).
    pub id: u8,
    /// What to do.
    pub instruction: u8,
    /// Its parameters.
    pub params: &'a [u8],
}

/// The first complete instruction packet in `bytes`, with the bytes it took; `Ok(None)` when
/// more bytes are needed; `Err(n)`: n bytes of garbage or a bad checksum to drop.
pub fn parse_instruction(bytes: &[u8]) -> Result<Option<(Instruction<'_>, usize)>, usize> {
    let Some(start) = bytes.windows(2).position(|w| w == [0xFF, 0xFF]) else {
        // A last FF may start the next packet: kept.
        let drop = bytes.len() - usize::from(bytes.last() == Some(&0xFF));
        return if drop == 0 { Ok(None) } else { Err(drop) };
    };
    if start > 0 {
        return Err(start);
    }
    if bytes.len() < 4 {
        return Ok(None);
    }
    let n = bytes[3] as usize + 4;
    if n < 6 {
        return Err(2);
    }
    if bytes.len() < n {
        return Ok(None);
    }
    if checksum(&bytes[2..n - 1]) != bytes[n - 1] {
        return Err(n);
    }
    Ok(Some((
        Instruction {
            id: bytes[2],
            instruction: bytes[4],
            params: &bytes[5..n - 1],
        },
        n,
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_status_packet_round_trips_and_every_fault_is_named() {
        let mut buf = [0u8; 32];
        let n = write_status(&mut buf, 7, 0x20, &[1, 2, 3, 4, 5, 6]);
        assert_eq!(
            read_status(&buf[..n], 7, 6),
            Ok((0x20, &[1, 2, 3, 4, 5, 6][..]))
        );
        assert_eq!(
            read_status(&buf[..n], 8, 6),
            Err(StatusError::WrongId {
                found: 7,
                expected: 8
            })
        );
        assert!(matches!(
            read_status(&buf[..n], 7, 2),
            Err(StatusError::WrongLength { .. })
        ));
        buf[6] ^= 0x10;
        assert!(matches!(
            read_status(&buf[..n], 7, 6),
            Err(StatusError::Checksum { .. })
        ));
        assert_eq!(read_status(&buf[..4], 7, 6), Err(StatusError::Short(4)));
    }

    #[test]
    fn instructions_parse_after_garbage_and_wait_for_their_tail() {
        let mut buf = [0u8; 32];
        buf[0] = 0x13; // a stray byte
        let n = write_instruction(&mut buf[1..], 3, instruction::WRITE, &[30, 0, 2]);
        assert_eq!(parse_instruction(&buf[..n + 1]), Err(1));
        assert_eq!(parse_instruction(&buf[1..n]), Ok(None), "one byte short");
        let (i, used) = parse_instruction(&buf[1..n + 1]).unwrap().unwrap();
        assert_eq!(
            (i.id, i.instruction, i.params, used),
            (3, 3, &[30, 0, 2][..], n)
        );
        buf[n] ^= 1;
        assert_eq!(parse_instruction(&buf[1..n + 1]), Err(n), "bad checksum");
    }
}
