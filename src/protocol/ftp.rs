//! MAVLink FTP (FILE_TRANSFER_PROTOCOL, message 110), vehicle side, for a vehicle with no files:
//! every request is answered at once the way ArduPilot's `GCS_FTP` answers it when the file is
//! not there, so a ground station that tries FTP first (QGroundControl always, MAVProxy unless
//! `set param_ftp 0`, both for `@PARAM/param.pck`) falls back to PARAM_REQUEST_LIST within a
//! round trip instead of after its FTP timeouts.
//!
//! The reply mirrors ArduPilot's `setup_reply`/`error`: the request's sequence number plus one,
//! its session, `req_opcode` = the request's opcode, opcode NAK (129) with size 1 and the error
//! code in data[0]; offset 0 (a directory listing echoes the request's offset). Session
//! bookkeeping (TerminateSession, ResetSessions, the no-op) is ACKed, as ArduPilot does even
//! when nothing was open, and ACK/NAK sent to the vehicle are dropped, as there.
//! <https://mavlink.io/en/services/ftp.html>

use mavlink::dialects::ardupilotmega::{MavMessage, FILE_TRANSFER_PROTOCOL_DATA};

use super::{addressed_to, Address, Outgoing};

/// Header bytes before the data in the payload.
const HEADER: usize = 12;
/// Data bytes a payload can hold (251 - 12).
pub const DATA_MAX: usize = 239;

/// FTP opcodes (the spec's, as ArduPilot numbers them).
pub mod op {
    /// No operation: ACKed.
    pub const NONE: u8 = 0;
    /// Close the session's file.
    pub const TERMINATE_SESSION: u8 = 1;
    /// Close every session of this client.
    pub const RESET_SESSIONS: u8 = 2;
    /// List a directory.
    pub const LIST_DIRECTORY: u8 = 3;
    /// Open a file to read (what a parameter download starts with).
    pub const OPEN_FILE_RO: u8 = 4;
    /// Read from the open file.
    pub const READ_FILE: u8 = 5;
    /// Create a file.
    pub const CREATE_FILE: u8 = 6;
    /// Write to the open file.
    pub const WRITE_FILE: u8 = 7;
    /// Remove a file.
    pub const REMOVE_FILE: u8 = 8;
    /// Create a directory.
    pub const CREATE_DIRECTORY: u8 = 9;
    /// Remove a directory.
    pub const REMOVE_DIRECTORY: u8 = 10;
    /// Open a file to write.
    pub const OPEN_FILE_WO: u8 = 11;
    /// Truncate a file.
    pub const TRUNCATE_FILE: u8 = 12;
    /// Rename a file.
    pub const RENAME: u8 = 13;
    /// CRC32 of a file.
    pub const CALC_FILE_CRC32: u8 = 14;
    /// Stream the open file.
    pub const BURST_READ_FILE: u8 = 15;
    /// Positive reply.
    pub const ACK: u8 = 128;
    /// Negative reply: data[0] is the error.
    pub const NAK: u8 = 129;
}

/// FTP error codes carried in a NAK's data[0].
pub mod err {
    /// Unspecified failure (ArduPilot's answer to an opcode it does not implement).
    pub const FAIL: u8 = 1;
    /// The request's size field does not fit the data.
    pub const INVALID_DATA_SIZE: u8 = 3;
    /// No such file or directory (ArduPilot's answer when `stat`/`opendir` gives ENOENT, and
    /// to a read or write with no file open).
    pub const FILE_NOT_FOUND: u8 = 10;
}

/// One FTP payload's header fields and data, as the spec lays them out (little-endian).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packet {
    /// Sequence number.
    pub seq: u16,
    /// Session id.
    pub session: u8,
    /// Opcode ([`op`]).
    pub opcode: u8,
    /// Bytes of `data` in use.
    pub size: u8,
    /// In a reply: the opcode it answers.
    pub req_opcode: u8,
    /// In a burst reply: the last of the burst.
    pub burst_complete: u8,
    /// File offset.
    pub offset: u32,
    /// The data bytes.
    pub data: [u8; DATA_MAX],
}

impl Packet {
    /// The fields of a 251-byte FILE_TRANSFER_PROTOCOL payload.
    pub fn parse(payload: &[u8; HEADER + DATA_MAX]) -> Packet {
        let mut data = [0; DATA_MAX];
        data.copy_from_slice(&payload[HEADER..]);
        Packet {
            seq: u16::from_le_bytes([payload[0], payload[1]]),
            session: payload[2],
            opcode: payload[3],
            size: payload[4],
            req_opcode: payload[5],
            burst_complete: payload[6],
            offset: u32::from_le_bytes([payload[8], payload[9], payload[10], payload[11]]),
            data,
        }
    }

    /// The 251-byte payload (byte 7 is padding, 0).
    pub fn encode(&self) -> [u8; HEADER + DATA_MAX] {
        let mut p = [0; HEADER + DATA_MAX];
        p[..2].copy_from_slice(&self.seq.to_le_bytes());
        p[2] = self.session;
        p[3] = self.opcode;
        p[4] = self.size;
        p[5] = self.req_opcode;
        p[6] = self.burst_complete;
        p[8..HEADER].copy_from_slice(&self.offset.to_le_bytes());
        p[HEADER..].copy_from_slice(&self.data);
        p
    }
}

/// The answer to `request` from a vehicle without files, or None when there is none to give
/// (an ACK or NAK sent to the vehicle).
pub fn reply(request: &Packet) -> Option<Packet> {
    // ArduPilot's setup_reply: everything zeroed but these.
    let mut r = Packet {
        seq: request.seq.wrapping_add(1),
        session: request.session,
        opcode: op::ACK,
        size: 0,
        req_opcode: request.opcode,
        burst_complete: 0,
        offset: 0,
        data: [0; DATA_MAX],
    };
    let nak = |r: &mut Packet, code: u8| {
        r.opcode = op::NAK;
        r.size = 1;
        r.data[0] = code;
    };
    // The operations that name a path check the name before anything else (ArduPilot's
    // check_name_len): a size of 0 or beyond the data is malformed whatever the file system.
    let names_a_path = matches!(
        request.opcode,
        op::LIST_DIRECTORY
            | op::OPEN_FILE_RO
            | op::CREATE_FILE
            | op::REMOVE_FILE
            | op::CREATE_DIRECTORY
            | op::REMOVE_DIRECTORY
            | op::OPEN_FILE_WO
            | op::RENAME
            | op::CALC_FILE_CRC32
    );
    match request.opcode {
        op::ACK | op::NAK => return None,
        _ if usize::from(request.size) > DATA_MAX => nak(&mut r, err::INVALID_DATA_SIZE),
        op::NONE | op::TERMINATE_SESSION | op::RESET_SESSIONS => {}
        _ if names_a_path && request.size == 0 => nak(&mut r, err::INVALID_DATA_SIZE),
        // No such path: ENOENT, which ArduPilot reports as FileNotFound. A listing echoes the
        // offset asked for (ArduPilot sets it before any check, for debugging).
        op::LIST_DIRECTORY => {
            r.offset = request.offset;
            nak(&mut r, err::FILE_NOT_FOUND)
        }
        op::OPEN_FILE_RO
        | op::REMOVE_FILE
        | op::REMOVE_DIRECTORY
        | op::OPEN_FILE_WO
        | op::RENAME
        | op::CALC_FILE_CRC32 => nak(&mut r, err::FILE_NOT_FOUND),
        // No file is ever open: ArduPilot's answer to a read or write on a session without one.
        op::READ_FILE | op::BURST_READ_FILE | op::WRITE_FILE => nak(&mut r, err::FILE_NOT_FOUND),
        // Nothing can be created here; TruncateFile and unknown opcodes get ArduPilot's
        // "unsupported" answer.
        _ => nak(&mut r, err::FAIL),
    }
    Some(r)
}

/// The FILE_TRANSFER_PROTOCOL reply to `msg` from `from`, when `msg` is an FTP request for
/// `own`; the reply is addressed to the asker, as ArduPilot's.
pub fn handle(own: Address, from: Address, msg: &MavMessage) -> Option<Outgoing> {
    let MavMessage::FILE_TRANSFER_PROTOCOL(m) = msg else {
        return None;
    };
    if !addressed_to(own, m.target_system, m.target_component) {
        return None;
    }
    let answer = reply(&Packet::parse(&m.payload))?;
    Some(Outgoing::to(
        from,
        MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: from.0,
            target_component: from.1,
            payload: answer.encode(),
        }),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(opcode: u8, seq: u16, name: &str) -> Packet {
        let mut data = [0; DATA_MAX];
        data[..name.len()].copy_from_slice(name.as_bytes());
        Packet {
            seq,
            session: 7,
            opcode,
            size: name.len() as u8,
            req_opcode: 0,
            burst_complete: 0,
            offset: 0,
            data,
        }
    }

    #[test]
    fn opening_the_parameter_file_is_naked_file_not_found() {
        let r = reply(&request(
            op::OPEN_FILE_RO,
            41,
            "@PARAM/param.pck?withdefaults=1",
        ))
        .expect("a reply");
        assert_eq!((r.seq, r.session), (42, 7), "seq + 1, same session");
        assert_eq!((r.opcode, r.req_opcode), (op::NAK, op::OPEN_FILE_RO));
        assert_eq!((r.size, r.data[0]), (1, err::FILE_NOT_FOUND));
        assert_eq!(r.offset, 0);
        assert!(r.data[1..].iter().all(|&b| b == 0));
    }

    #[test]
    fn session_bookkeeping_is_acked_and_replies_are_dropped() {
        for opcode in [op::NONE, op::TERMINATE_SESSION, op::RESET_SESSIONS] {
            let r = reply(&request(opcode, 1, "")).expect("a reply");
            assert_eq!((r.opcode, r.size, r.req_opcode), (op::ACK, 0, opcode));
        }
        assert_eq!(reply(&request(op::ACK, 1, "")), None);
        assert_eq!(reply(&request(op::NAK, 1, "")), None);
    }

    #[test]
    fn reads_writes_and_paths_find_nothing_and_the_rest_fails() {
        for opcode in [
            op::LIST_DIRECTORY,
            op::READ_FILE,
            op::BURST_READ_FILE,
            op::WRITE_FILE,
            op::REMOVE_FILE,
            op::CALC_FILE_CRC32,
            op::OPEN_FILE_WO,
        ] {
            let r = reply(&request(opcode, 9, "/x")).expect("a reply");
            assert_eq!(
                (r.opcode, r.data[0]),
                (op::NAK, err::FILE_NOT_FOUND),
                "{opcode}"
            );
        }
        for opcode in [op::CREATE_FILE, op::CREATE_DIRECTORY, op::TRUNCATE_FILE, 99] {
            let r = reply(&request(opcode, 9, "/x")).expect("a reply");
            assert_eq!((r.opcode, r.data[0]), (op::NAK, err::FAIL), "{opcode}");
        }
        let r = reply(&request(op::OPEN_FILE_RO, 9, "")).expect("a reply");
        assert_eq!(r.data[0], err::INVALID_DATA_SIZE, "an empty name");
        let mut big = request(op::READ_FILE, 9, "");
        big.size = 240;
        assert_eq!(reply(&big).map(|r| r.data[0]), Some(err::INVALID_DATA_SIZE));
        let r = reply(&request(op::NONE, u16::MAX, "")).expect("a reply");
        assert_eq!(r.seq, 0, "the sequence number wraps");
    }

    #[test]
    fn the_payload_round_trips_and_only_requests_for_us_are_answered() {
        let mut p = request(op::LIST_DIRECTORY, 0x1234, "@PARAM");
        p.offset = 0x0102_0304;
        let bytes = p.encode();
        assert_eq!(&bytes[..12], &[0x34, 0x12, 7, 3, 6, 0, 0, 0, 4, 3, 2, 1]);
        assert_eq!(Packet::parse(&bytes), p);
        let msg = |sys, comp| {
            MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                target_network: 0,
                target_system: sys,
                target_component: comp,
                payload: bytes,
            })
        };
        let out = handle((1, 1), (255, 190), &msg(1, 1)).expect("answered");
        assert_eq!(out.target, (255, 190));
        let MavMessage::FILE_TRANSFER_PROTOCOL(m) = out.msg else {
            panic!("not FTP")
        };
        assert_eq!((m.target_system, m.target_component), (255, 190));
        let r = Packet::parse(&m.payload);
        assert_eq!(
            (r.opcode, r.offset),
            (op::NAK, 0x0102_0304),
            "a listing echoes the offset"
        );
        assert!(
            handle((1, 191), (255, 190), &msg(1, 1)).is_none(),
            "for the autopilot"
        );
        assert!(
            handle((1, 1), (255, 190), &msg(2, 0)).is_none(),
            "another vehicle"
        );
    }
}
