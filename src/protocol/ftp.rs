//! MAVLink FTP (FILE_TRANSFER_PROTOCOL, message 110), vehicle side, as ArduPilot's `GCS_FTP`
//! (libraries/GCS_MAVLink/GCS_FTP.cpp) answers it: the one file there is `@PARAM/param.pck`
//! (packed by [`super::param_pack`], AP_Filesystem_Param.cpp), opened with OpenFileRO and read
//! with ReadFile or BurstReadFile, so MAVProxy (unless `set param_ftp 0`) and QGroundControl
//! download every parameter in one burst instead of the parameter protocol's list.
//!
//! Everything else is answered as ArduPilot answers a file that is not there: a listing, any
//! other path, writes, removals. The rules kept from GCS_FTP.cpp:
//! - a reply has the request's sequence number plus one, its session, `req_opcode` = the
//!   request's opcode (`setup_reply`); a NAK has size 1 and the error in data[0], or size 2
//!   with the errno in data[1] for FailErrno (`error`); a burst's replies count the sequence
//!   number on from there;
//! - five sessions, each bound to a client (system, component) and session id; a request on
//!   an unknown one claims the least recently used slot unless that was active in the last
//!   3 s (then NoSessionsAvailable); an idle session is closed after 20 s; ResetSessions closes
//!   the client's sessions and is always ACKed;
//! - a request whose sequence number is one below the last reply's (same client and session)
//!   is a retry and gets that reply again;
//! - ACKs and NAKs sent to the vehicle are dropped.
//!
//! Socket-free: requests in with the time, replies out; the caller sends them.
//! <https://mavlink.io/en/services/ftp.html>

use mavlink::dialects::ardupilotmega::{MavMessage, FILE_TRANSFER_PROTOCOL_DATA};

use super::param_pack::{self, Query};
use super::{addressed_to, Address, Outgoing};
use crate::params::ParamStore;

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
    /// Unspecified failure (ArduPilot's answer to an opcode it does not implement, and to an
    /// open on a session that has a file open).
    pub const FAIL: u8 = 1;
    /// A failure with the errno in data[1].
    pub const FAIL_ERRNO: u8 = 2;
    /// The request's size field does not fit the data.
    pub const INVALID_DATA_SIZE: u8 = 3;
    /// Every session slot is in use.
    pub const NO_SESSIONS_AVAILABLE: u8 = 5;
    /// A read at or past the end of the file.
    pub const END_OF_FILE: u8 = 6;
    /// No such file or directory (ArduPilot's answer when `stat`/`opendir` gives ENOENT, and
    /// to a read or write with no file open).
    pub const FILE_NOT_FOUND: u8 = 10;
}

/// The errnos a FailErrno NAK carries (Linux numbers, as ArduPilot SITL sends them).
pub mod errno {
    /// No such file (reported as FileNotFound instead).
    pub const ENOENT: u8 = 2;
    /// Invalid argument: a bad query, a read of another size than the first.
    pub const EINVAL: u8 = 22;
    /// Too many open files.
    pub const ENFILE: u8 = 23;
}

/// Sessions the server keeps (GCS_FTP.h, AP_MAVLINK_FTP_MAX_SESSIONS).
pub const MAX_SESSIONS: usize = 5;
/// Files `@PARAM` keeps open at once, over all sessions (AP_Filesystem_Param.h).
pub const MAX_OPEN_FILES: usize = 4;
/// A session idle this long may be taken by another client, and its open file closed by a
/// new OpenFileRO (FTP_SESSION_TIMEOUT).
pub const SESSION_TIMEOUT_MS: u64 = 3000;
/// A session idle this long is closed (FTP_SESSION_KILL_TIMEOUT).
pub const SESSION_KILL_TIMEOUT_MS: u64 = 20_000;
/// Most replies one BurstReadFile sends (GCS_FTP.cpp's transfer_size).
pub const BURST_MAX: u32 = 2000;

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

/// A NAK with `code` (GCS_FTP::error; FailErrno's ENOENT becomes FileNotFound).
fn nak(r: &mut Packet, code: u8, errno: u8) {
    r.opcode = op::NAK;
    r.data[0] = code;
    r.size = 1;
    if code == err::FAIL_ERRNO {
        if errno == errno::ENOENT {
            r.data[0] = err::FILE_NOT_FOUND;
        } else {
            r.data[1] = errno;
            r.size = 2;
        }
    }
}

/// The reply frame for `request` (GCS_FTP::setup_reply): everything zeroed but these.
fn setup_reply(request: &Packet) -> Packet {
    Packet {
        seq: request.seq.wrapping_add(1),
        session: request.session,
        opcode: op::NONE,
        size: 0,
        req_opcode: request.opcode,
        burst_complete: 0,
        offset: 0,
        data: [0; DATA_MAX],
    }
}

/// Whether the name in `request` is well formed: `size` bytes of text, or those and the NUL
/// (GCS_FTP::Session::check_name_len).
fn check_name_len(request: &Packet) -> bool {
    let len = request
        .data
        .iter()
        .position(|&b| b == 0)
        .unwrap_or(DATA_MAX);
    let size = usize::from(request.size);
    size != 0 && (len == size || (size == len + 1 && request.data[DATA_MAX - 1] == 0))
}

/// The path in `request`: the text up to the first NUL, the last data byte counting as one.
fn path(request: &Packet) -> String {
    let data = &request.data[..DATA_MAX - 1];
    let len = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    String::from_utf8_lossy(&data[..len]).into_owned()
}

/// The name inside `@PARAM` when `path` is in that file system (AP_Filesystem's
/// backend_by_path: one leading `/` ignored, the prefix, one `/` after it skipped).
fn param_fs_name(path: &str) -> Option<&str> {
    let p = path.strip_prefix('/').unwrap_or(path);
    let rest = p.strip_prefix("@PARAM")?;
    Some(rest.strip_prefix('/').unwrap_or(rest))
}

/// An open `@PARAM/param.pck`, read as AP_Filesystem_Param reads it.
#[derive(Debug, Clone)]
struct ParamFile {
    query: Query,
    /// The size of the first read: every read must be of it, since the padding follows it.
    read_size: u32,
    /// The file, packed at the first read; None: start past the last parameter.
    packed: Option<Option<Vec<u8>>>,
    /// The position the next read starts at (the request's offset, lseek).
    ofs: u32,
}

impl ParamFile {
    /// Up to `count` bytes at the position, or the errno (AP_Filesystem_Param::read).
    /// Packed once, at the first read, so a gap read again gets the bytes of the burst.
    fn read(&mut self, store: &ParamStore, count: u32) -> Result<Vec<u8>, u8> {
        if self.read_size == 0 && count > 0 {
            self.read_size = count;
        }
        if self.read_size != 0 && self.read_size != count {
            return Err(errno::EINVAL);
        }
        if count == 0 {
            // ArduPilot answers an empty read before packing (and EINVAL in the header when
            // start is past the end).
            if (self.ofs as usize) < param_pack::HEADER_LEN
                && store.len() <= usize::from(self.query.start)
            {
                return Err(errno::EINVAL);
            }
            return Ok(Vec::new());
        }
        let (query, read_size) = (self.query, self.read_size);
        let packed = self
            .packed
            .get_or_insert_with(|| param_pack::pack(store, query, read_size));
        let ofs = self.ofs as usize;
        let Some(file) = packed else {
            // No parameters from start on: the header cannot be read, and past it is EOF.
            return if ofs < param_pack::HEADER_LEN {
                Err(errno::EINVAL)
            } else {
                Ok(Vec::new())
            };
        };
        let end = ofs.saturating_add(count as usize).min(file.len());
        let bytes = file.get(ofs..end).unwrap_or_default().to_vec();
        self.ofs += bytes.len() as u32;
        Ok(bytes)
    }
}

/// One session slot (GCS_FTP::Session).
#[derive(Debug, Clone, Default)]
struct Session {
    /// The client and session id it serves; None: never claimed.
    owner: Option<(Address, u8)>,
    file: Option<ParamFile>,
    /// When it last sent a reply; None: idle (ArduPilot's last_send_ms == 0).
    last_send_ms: Option<u64>,
}

impl Session {
    fn close(&mut self) {
        self.file = None;
        self.last_send_ms = None;
    }

    /// How long since the last reply; a session never used or closed is the idlest.
    fn idle_for(&self, now_ms: u64) -> u64 {
        self.last_send_ms
            .map_or(u64::MAX, |t| now_ms.saturating_sub(t))
    }
}

/// The vehicle's FTP server: its sessions and the last reply (kept to answer a retry).
#[derive(Debug, Clone, Default)]
pub struct FtpServer {
    sessions: [Session; MAX_SESSIONS],
    /// The last reply and its client, as ArduPilot's worker keeps it.
    last: Option<(Address, Packet)>,
}

impl FtpServer {
    /// A server with no session open.
    pub fn new() -> Self {
        FtpServer::default()
    }

    /// The replies to `request` from `client` at `now_ms`, reading `store` for the parameter
    /// file (GCS_FTP::worker).
    pub fn request(
        &mut self,
        now_ms: u64,
        client: Address,
        request: &Packet,
        store: &ParamStore,
    ) -> Vec<Packet> {
        for s in &mut self.sessions {
            if s.last_send_ms.is_some() && s.idle_for(now_ms) > SESSION_KILL_TIMEOUT_MS {
                s.close();
            }
        }
        if request.opcode == op::RESET_SESSIONS {
            for s in &mut self.sessions {
                if s.owner.is_some_and(|(c, _)| c == client) {
                    s.close();
                }
            }
            let mut r = setup_reply(request);
            r.opcode = op::ACK;
            self.last = Some((client, r.clone()));
            return vec![r];
        }
        let found = self
            .sessions
            .iter()
            .position(|s| s.owner == Some((client, request.session)));
        let index = match found {
            Some(i) => i,
            None => {
                // The least recently used slot, taken only when idle.
                let mut oldest = 0;
                for i in 1..MAX_SESSIONS {
                    if self.sessions[i].idle_for(now_ms) > self.sessions[oldest].idle_for(now_ms) {
                        oldest = i;
                    }
                }
                let s = &mut self.sessions[oldest];
                if s.last_send_ms.is_some() && s.idle_for(now_ms) < SESSION_TIMEOUT_MS {
                    let mut r = setup_reply(request);
                    nak(&mut r, err::NO_SESSIONS_AVAILABLE, 0);
                    self.last = Some((client, r.clone()));
                    return vec![r];
                }
                s.close();
                s.owner = Some((client, request.session));
                oldest
            }
        };
        // A retry of the request last answered: the same answer again.
        if let Some((c, last)) = &self.last {
            let retry = *c == client
                && last.session == request.session
                && u32::from(request.seq) + 1 == u32::from(last.seq)
                && last.data[0] != err::NO_SESSIONS_AVAILABLE;
            if retry {
                let again = last.clone();
                self.push(index, now_ms, &again);
                return vec![again];
            }
        }
        let mut reply = setup_reply(request);
        let mut out = Vec::new();
        let skip = self.handle_request(index, now_ms, request, &mut reply, store, &mut out);
        if !skip {
            self.push(index, now_ms, &reply);
            out.push(reply.clone());
        }
        self.last = Some((client, reply));
        out
    }

    /// A reply goes out on session `index` (Session::push_reply).
    fn push(&mut self, index: usize, now_ms: u64, reply: &Packet) {
        let s = &mut self.sessions[index];
        s.last_send_ms = Some(now_ms);
        if reply.req_opcode == op::TERMINATE_SESSION {
            s.last_send_ms = None;
        }
    }

    fn open_files(&self) -> usize {
        self.sessions.iter().filter(|s| s.file.is_some()).count()
    }

    /// GCS_FTP::Session::handle_request; true when the replies are already in `out`.
    fn handle_request(
        &mut self,
        index: usize,
        now_ms: u64,
        request: &Packet,
        reply: &mut Packet,
        store: &ParamStore,
        out: &mut Vec<Packet>,
    ) -> bool {
        if usize::from(request.size) > DATA_MAX {
            nak(reply, err::INVALID_DATA_SIZE, 0);
            return false;
        }
        let open_files = self.open_files();
        let s = &mut self.sessions[index];
        match request.opcode {
            op::NONE => reply.opcode = op::ACK,
            op::TERMINATE_SESSION => {
                s.close();
                reply.opcode = op::ACK;
            }
            op::LIST_DIRECTORY => {
                // The offset is echoed whatever the outcome, for debugging.
                reply.offset = request.offset;
                if !check_name_len(request) {
                    nak(reply, err::INVALID_DATA_SIZE, 0);
                } else {
                    // No directory to list here: opendir fails with ENOENT.
                    nak(reply, err::FAIL_ERRNO, errno::ENOENT);
                }
            }
            op::OPEN_FILE_RO => {
                if s.file.is_some() && s.idle_for(now_ms) > SESSION_TIMEOUT_MS {
                    // The client gave up waiting for the open's reply: close the file.
                    s.close();
                }
                if s.file.is_some() {
                    nak(reply, err::FAIL, 0);
                } else if !check_name_len(request) {
                    nak(reply, err::INVALID_DATA_SIZE, 0);
                } else {
                    let path = path(request);
                    match param_fs_name(&path).filter(|n| param_pack::is_packed_file(n)) {
                        // stat fails: no such file.
                        None => nak(reply, err::FAIL_ERRNO, errno::ENOENT),
                        Some(_) if open_files >= MAX_OPEN_FILES => {
                            nak(reply, err::FAIL_ERRNO, errno::ENFILE)
                        }
                        Some(name) => match param_pack::parse_query(name) {
                            Err(_) => nak(reply, err::FAIL_ERRNO, errno::EINVAL),
                            Ok(query) => {
                                s.file = Some(ParamFile {
                                    query,
                                    read_size: 0,
                                    packed: None,
                                    ofs: 0,
                                });
                                reply.opcode = op::ACK;
                                reply.size = 4;
                                let size = param_pack::size_estimate(store);
                                reply.data[..4].copy_from_slice(&size.to_le_bytes());
                            }
                        },
                    }
                }
            }
            op::READ_FILE => match s.file.as_mut() {
                None => nak(reply, err::FILE_NOT_FOUND, 0),
                Some(f) => {
                    f.ofs = request.offset;
                    let count = u32::from(request.size).min(DATA_MAX as u32);
                    match f.read(store, count) {
                        Err(e) => nak(reply, err::FAIL_ERRNO, e),
                        Ok(bytes) if bytes.is_empty() => nak(reply, err::END_OF_FILE, 0),
                        Ok(bytes) => {
                            reply.data[..bytes.len()].copy_from_slice(&bytes);
                            reply.opcode = op::ACK;
                            reply.offset = request.offset;
                            reply.size = bytes.len() as u8;
                        }
                    }
                }
            },
            op::BURST_READ_FILE => {
                let max_read = if request.size == 0 {
                    DATA_MAX as u32
                } else {
                    u32::from(request.size)
                };
                let Some(f) = s.file.as_mut() else {
                    nak(reply, err::FILE_NOT_FOUND, 0);
                    return false;
                };
                f.ofs = request.offset;
                for i in 0..BURST_MAX {
                    let bytes = match f.read(store, max_read.min(DATA_MAX as u32)) {
                        Ok(b) => b,
                        Err(e) => {
                            nak(reply, err::FAIL_ERRNO, e);
                            break;
                        }
                    };
                    // Don't send any old data.
                    reply.data = [0; DATA_MAX];
                    if bytes.is_empty() {
                        nak(reply, err::END_OF_FILE, 0);
                        break;
                    }
                    let n = bytes.len() as u32;
                    reply.data[..bytes.len()].copy_from_slice(&bytes);
                    reply.opcode = op::ACK;
                    reply.offset = request.offset.wrapping_add(i.wrapping_mul(max_read));
                    reply.burst_complete = u8::from(n < max_read || i == BURST_MAX - 1);
                    reply.size = n as u8;
                    s.last_send_ms = Some(now_ms);
                    out.push(reply.clone());
                    if n < max_read {
                        // The NAK that follows is at the end of the data.
                        reply.offset = reply.offset.wrapping_add(n);
                    }
                    reply.seq = reply.seq.wrapping_add(1);
                }
                // The burst's replies went out; only a NAK is still to send.
                return reply.opcode != op::NAK;
            }
            op::ACK | op::NAK => return true,
            op::OPEN_FILE_WO | op::CREATE_FILE => {
                if s.file.is_some() {
                    nak(reply, err::FAIL, 0);
                } else if !check_name_len(request) {
                    nak(reply, err::INVALID_DATA_SIZE, 0);
                } else if request.opcode == op::CREATE_FILE {
                    // Nothing can be created on this vehicle.
                    nak(reply, err::FAIL, 0);
                } else {
                    // Parameter upload is not served: the file is not there to write.
                    nak(reply, err::FAIL_ERRNO, errno::ENOENT);
                }
            }
            // The only file that opens is read-only (ArduPilot: "must have the file in write
            // mode").
            op::WRITE_FILE if s.file.is_some() => nak(reply, err::FAIL, 0),
            op::WRITE_FILE => nak(reply, err::FILE_NOT_FOUND, 0),
            op::CREATE_DIRECTORY
            | op::REMOVE_DIRECTORY
            | op::REMOVE_FILE
            | op::RENAME
            | op::CALC_FILE_CRC32 => {
                if request.size == 0 || (!check_name_len(request) && request.opcode != op::RENAME) {
                    nak(reply, err::INVALID_DATA_SIZE, 0);
                } else if request.opcode == op::CREATE_DIRECTORY {
                    nak(reply, err::FAIL, 0);
                } else {
                    nak(reply, err::FAIL_ERRNO, errno::ENOENT);
                }
            }
            // TruncateFile and unknown opcodes: "Unsupported FTP".
            _ => nak(reply, err::FAIL, 0),
        }
        false
    }
}

/// The FILE_TRANSFER_PROTOCOL replies to `msg` from `from`, when `msg` is an FTP request for
/// `own`; each is addressed to the asker, as ArduPilot's.
pub fn handle(
    server: &mut FtpServer,
    own: Address,
    now_ms: u64,
    from: Address,
    msg: &MavMessage,
    store: &ParamStore,
) -> Vec<Outgoing> {
    let MavMessage::FILE_TRANSFER_PROTOCOL(m) = msg else {
        return Vec::new();
    };
    if !addressed_to(own, m.target_system, m.target_component) {
        return Vec::new();
    }
    let request = Packet::parse(&m.payload);
    server
        .request(now_ms, from, &request, store)
        .into_iter()
        .map(|r| {
            Outgoing::to(
                from,
                MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                    target_network: 0,
                    target_system: from.0,
                    target_component: from.1,
                    payload: r.encode(),
                }),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::ParamDef;
    use crate::protocol::param_pack::Query;

    static TABLE: &[ParamDef] = &[
        ParamDef::real("SAIL_TRIM", 1.5, 0.0, 10.0, "", "a real"),
        ParamDef::real("SAIL_TRIM_MAX", 2.0, 0.0, 10.0, "", "shares a prefix"),
        ParamDef::int("SAIL_MODE", 3.0, 0.0, 10.0, "an integer"),
        ParamDef::real("RUDDER_GAIN", 0.25, -5.0, 5.0, "", "a gain"),
        ParamDef::real("RUDDER_RATE_MAX", 30.0, 0.0, 90.0, "", "a rate"),
        ParamDef::int("WP_RADIUS", 5.0, 1.0, 100.0, "a radius"),
    ];

    const GCS: Address = (255, 190);
    const PARAM_FILE: &str = "@PARAM/param.pck";

    fn store() -> ParamStore {
        ParamStore::new(&[TABLE]).expect("a valid table")
    }

    fn request(opcode: u8, seq: u16, session: u8, name: &str) -> Packet {
        let mut data = [0; DATA_MAX];
        data[..name.len()].copy_from_slice(name.as_bytes());
        Packet {
            seq,
            session,
            opcode,
            size: name.len() as u8,
            req_opcode: 0,
            burst_complete: 0,
            offset: 0,
            data,
        }
    }

    fn read(opcode: u8, seq: u16, session: u8, offset: u32, size: u8) -> Packet {
        let mut r = request(opcode, seq, session, "");
        r.offset = offset;
        r.size = size;
        r
    }

    /// The one reply to `req`.
    fn one(server: &mut FtpServer, now: u64, req: &Packet) -> Packet {
        let mut out = server.request(now, GCS, req, &store());
        assert_eq!(out.len(), 1, "one reply to {req:?}");
        out.remove(0)
    }

    fn is_nak(r: &Packet, code: u8) -> bool {
        r.opcode == op::NAK && r.size >= 1 && r.data[0] == code
    }

    fn open(server: &mut FtpServer, session: u8, name: &str) -> Packet {
        one(server, 0, &request(op::OPEN_FILE_RO, 0, session, name))
    }

    #[test]
    fn the_parameter_file_opens_with_its_size_estimate_and_reads_at_offsets() {
        let mut ftp = FtpServer::new();
        let r = open(&mut ftp, 3, "@PARAM/param.pck?withdefaults=1");
        assert_eq!((r.seq, r.session), (1, 3), "seq + 1, same session");
        assert_eq!(
            (r.opcode, r.req_opcode, r.size),
            (op::ACK, op::OPEN_FILE_RO, 4)
        );
        assert_eq!(&r.data[..4], &72u32.to_le_bytes(), "12 bytes a parameter");
        let query = Query {
            with_defaults: true,
            ..Query::default()
        };
        let file = param_pack::pack(&store(), query, 16).expect("packed");
        // Out of order, as a client filling gaps reads.
        for (seq, offset) in [(1u16, 16u32), (2, 0), (3, 48), (4, 32)] {
            let r = one(&mut ftp, 0, &read(op::READ_FILE, seq, 3, offset, 16));
            assert_eq!((r.opcode, r.offset, r.seq), (op::ACK, offset, seq + 1));
            let want = &file[offset as usize..(offset as usize + 16).min(file.len())];
            assert_eq!(&r.data[..usize::from(r.size)], want, "at {offset}");
        }
        let end = file.len() as u32;
        let r = one(&mut ftp, 0, &read(op::READ_FILE, 5, 3, end, 16));
        assert!(is_nak(&r, err::END_OF_FILE), "a read at the end: {r:?}");
        let r = one(&mut ftp, 0, &read(op::READ_FILE, 6, 3, end + 100, 16));
        assert!(is_nak(&r, err::END_OF_FILE), "a read past the end");
        // Every read must be of the first one's size: the padding follows it.
        let r = one(&mut ftp, 0, &read(op::READ_FILE, 7, 3, 0, 20));
        assert!(is_nak(&r, err::FAIL_ERRNO) && r.size == 2 && r.data[1] == errno::EINVAL);
    }

    #[test]
    fn a_burst_read_streams_the_file_to_its_end_then_naks_eof() {
        let mut ftp = FtpServer::new();
        open(&mut ftp, 0, PARAM_FILE);
        let out = ftp.request(0, GCS, &read(op::BURST_READ_FILE, 9, 0, 0, 16), &store());
        let file = param_pack::pack(&store(), Query::default(), 16).expect("packed");
        let (acks, last) = out.split_at(out.len() - 1);
        assert_eq!(acks.len(), file.len().div_ceil(16));
        let mut got = Vec::new();
        for (i, r) in acks.iter().enumerate() {
            assert_eq!((r.opcode, r.req_opcode), (op::ACK, op::BURST_READ_FILE));
            assert_eq!((r.seq, r.offset), (10 + i as u16, 16 * i as u32));
            assert_eq!(r.burst_complete == 1, i == acks.len() - 1, "packet {i}");
            got.extend_from_slice(&r.data[..usize::from(r.size)]);
        }
        assert_eq!(got, file);
        let nak = &last[0];
        assert!(is_nak(nak, err::END_OF_FILE), "{nak:?}");
        assert_eq!(nak.seq, 10 + acks.len() as u16, "counted on");
        assert_eq!(nak.offset, file.len() as u32, "at the end of the data");
        assert!(nak.data[1..].iter().all(|&b| b == 0));
        // A burst from the middle; size 0 reads 239 at a time (one packet here).
        let mut ftp = FtpServer::new();
        open(&mut ftp, 0, PARAM_FILE);
        let out = ftp.request(0, GCS, &read(op::BURST_READ_FILE, 1, 0, 10, 0), &store());
        let whole = param_pack::pack(&store(), Query::default(), 239).expect("packed");
        assert_eq!(out.len(), 2);
        assert_eq!(&out[0].data[..usize::from(out[0].size)], &whole[10..]);
        assert!(is_nak(&out[1], err::END_OF_FILE));
    }

    #[test]
    fn terminate_closes_and_unknown_sessions_have_no_file() {
        let mut ftp = FtpServer::new();
        let r = one(&mut ftp, 0, &read(op::READ_FILE, 1, 4, 0, 80));
        assert!(is_nak(&r, err::FILE_NOT_FOUND), "no file on a new session");
        let r = one(&mut ftp, 0, &read(op::BURST_READ_FILE, 1, 5, 0, 80));
        assert!(is_nak(&r, err::FILE_NOT_FOUND));
        open(&mut ftp, 2, PARAM_FILE);
        let r = one(&mut ftp, 0, &read(op::READ_FILE, 1, 2, 0, 80));
        assert_eq!(r.opcode, op::ACK);
        let r = one(&mut ftp, 0, &request(op::OPEN_FILE_RO, 2, 2, PARAM_FILE));
        assert!(is_nak(&r, err::FAIL), "one file a session");
        let r = one(&mut ftp, 0, &request(op::TERMINATE_SESSION, 3, 2, ""));
        assert_eq!((r.opcode, r.req_opcode), (op::ACK, op::TERMINATE_SESSION));
        let r = one(&mut ftp, 0, &read(op::READ_FILE, 4, 2, 0, 80));
        assert!(is_nak(&r, err::FILE_NOT_FOUND), "closed");
        // Another client's session of the same id is not this one.
        open(&mut ftp, 6, PARAM_FILE);
        let other = ftp.request(0, (255, 1), &read(op::READ_FILE, 1, 6, 0, 80), &store());
        assert!(is_nak(&other[0], err::FILE_NOT_FOUND));
        // ResetSessions closes the client's sessions, and is ACKed even with none open.
        let r = one(&mut ftp, 0, &request(op::RESET_SESSIONS, 8, 0, ""));
        assert_eq!(r.opcode, op::ACK);
        let r = one(&mut ftp, 0, &read(op::READ_FILE, 9, 6, 0, 80));
        assert!(is_nak(&r, err::FILE_NOT_FOUND));
    }

    #[test]
    fn a_retried_request_gets_the_last_reply_again() {
        let mut ftp = FtpServer::new();
        let first = open(&mut ftp, 1, PARAM_FILE);
        let again = open(&mut ftp, 1, PARAM_FILE);
        assert_eq!(
            again, first,
            "the lost ACK is sent again, not a second open's Fail"
        );
        let r = one(&mut ftp, 0, &request(op::OPEN_FILE_RO, 1, 1, PARAM_FILE));
        assert!(is_nak(&r, err::FAIL), "a new open on the session");
    }

    #[test]
    fn sessions_run_out_and_free_up_when_idle() {
        let mut ftp = FtpServer::new();
        for session in 0..MAX_SESSIONS as u8 {
            let r = one(&mut ftp, 100, &request(op::NONE, 0, session, ""));
            assert_eq!(r.opcode, op::ACK);
        }
        let r = one(
            &mut ftp,
            100 + SESSION_TIMEOUT_MS - 1,
            &request(op::NONE, 0, 9, ""),
        );
        assert!(is_nak(&r, err::NO_SESSIONS_AVAILABLE), "every slot active");
        let r = one(
            &mut ftp,
            101 + SESSION_TIMEOUT_MS,
            &request(op::NONE, 0, 9, ""),
        );
        assert_eq!(r.opcode, op::ACK, "the oldest was idle for 3 s");
        // Four parameter files at most, over all sessions.
        let mut ftp = FtpServer::new();
        for session in 0..MAX_OPEN_FILES as u8 {
            assert_eq!(open(&mut ftp, session, PARAM_FILE).opcode, op::ACK);
        }
        let r = open(&mut ftp, 4, PARAM_FILE);
        assert!(is_nak(&r, err::FAIL_ERRNO) && r.data[1] == errno::ENFILE);
        // A session idle for 20 s is closed.
        let r = one(
            &mut ftp,
            SESSION_KILL_TIMEOUT_MS + 1,
            &read(op::READ_FILE, 5, 0, 0, 80),
        );
        assert!(is_nak(&r, err::FILE_NOT_FOUND));
    }

    #[test]
    fn other_names_are_missing_and_bad_queries_invalid() {
        let mut ftp = FtpServer::new();
        for name in [
            "@PARAM/param.pckx",
            "@PARAM/other",
            "/fs/param.pck",
            "@SYS/threads.txt",
        ] {
            let r = open(&mut ftp, 0, name);
            assert!(
                is_nak(&r, err::FILE_NOT_FOUND) && r.size == 1,
                "{name}: {r:?}"
            );
        }
        for name in ["/@PARAM/param.pck", "@PARAM/param.pck?start=2&count=3"] {
            let r = one(&mut ftp, 0, &request(op::OPEN_FILE_RO, 7, 7, name));
            assert_eq!(r.opcode, op::ACK, "{name}");
            one(&mut ftp, 0, &request(op::TERMINATE_SESSION, 8, 7, ""));
        }
        // Bytes that are no text are outside input like any other: unknown arguments.
        let mut raw = request(op::OPEN_FILE_RO, 20, 8, "@PARAM/param.pck?");
        raw.data[17..20].copy_from_slice(&[0xFF, 0xC3, b'&']);
        raw.size = 20;
        assert_eq!(one(&mut ftp, 0, &raw).opcode, op::ACK);
        one(&mut ftp, 0, &request(op::TERMINATE_SESSION, 21, 8, ""));
        let r = open(&mut ftp, 0, "@PARAM/param.pck?withdefaults=2");
        assert!(is_nak(&r, err::FAIL_ERRNO) && (r.size, r.data[1]) == (2, errno::EINVAL));
        // A file starting past the last parameter opens, but its header does not read.
        open(&mut ftp, 1, "@PARAM/param.pck?start=6");
        let r = one(&mut ftp, 0, &read(op::READ_FILE, 1, 1, 0, 80));
        assert!(is_nak(&r, err::FAIL_ERRNO) && r.data[1] == errno::EINVAL);
        // The name's size must be the text's, or the text's and the NUL.
        let mut bad = request(op::OPEN_FILE_RO, 0, 2, PARAM_FILE);
        bad.size += 2;
        assert!(is_nak(&one(&mut ftp, 0, &bad), err::INVALID_DATA_SIZE));
        bad.size -= 1;
        bad.seq = 1;
        assert_eq!(one(&mut ftp, 0, &bad).opcode, op::ACK, "with the NUL");
    }

    #[test]
    fn listing_writes_and_the_rest_are_naked_as_for_a_missing_file() {
        let mut ftp = FtpServer::new();
        for opcode in [
            op::LIST_DIRECTORY,
            op::WRITE_FILE,
            op::REMOVE_FILE,
            op::REMOVE_DIRECTORY,
            op::CALC_FILE_CRC32,
            op::OPEN_FILE_WO,
            op::RENAME,
        ] {
            let r = one(&mut ftp, 0, &request(opcode, 9, 0, "/x"));
            assert!(is_nak(&r, err::FILE_NOT_FOUND), "{opcode}: {r:?}");
        }
        for opcode in [op::CREATE_FILE, op::CREATE_DIRECTORY, op::TRUNCATE_FILE, 99] {
            let r = one(&mut ftp, 0, &request(opcode, 9, 1, "/x"));
            assert!(is_nak(&r, err::FAIL), "{opcode}");
        }
        open(&mut ftp, 2, PARAM_FILE);
        let r = one(&mut ftp, 0, &request(op::WRITE_FILE, 5, 2, "abc"));
        assert!(is_nak(&r, err::FAIL), "the file is read-only");
        let r = one(&mut ftp, 0, &request(op::LIST_DIRECTORY, 9, 3, ""));
        assert!(is_nak(&r, err::INVALID_DATA_SIZE), "an empty name");
        let mut big = request(op::READ_FILE, 9, 3, "");
        big.size = 240;
        assert!(is_nak(&one(&mut ftp, 0, &big), err::INVALID_DATA_SIZE));
        assert!(ftp
            .request(0, GCS, &request(op::ACK, 1, 3, ""), &store())
            .is_empty());
        assert!(ftp
            .request(0, GCS, &request(op::NAK, 5, 3, ""), &store())
            .is_empty());
        let r = one(&mut ftp, 0, &request(op::NONE, u16::MAX, 3, ""));
        assert_eq!(r.seq, 0, "the sequence number wraps");
    }

    #[test]
    fn the_payload_round_trips_and_only_requests_for_us_are_answered() {
        let mut p = request(op::LIST_DIRECTORY, 0x1234, 7, "@PARAM");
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
        let mut ftp = FtpServer::new();
        let out = handle(&mut ftp, (1, 1), 0, GCS, &msg(1, 1), &store());
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].target, GCS);
        let MavMessage::FILE_TRANSFER_PROTOCOL(m) = &out[0].msg else {
            panic!("not FTP")
        };
        assert_eq!((m.target_system, m.target_component), GCS);
        let r = Packet::parse(&m.payload);
        assert_eq!(
            (r.opcode, r.offset),
            (op::NAK, 0x0102_0304),
            "a listing echoes the offset"
        );
        let mut ftp = FtpServer::new();
        assert!(handle(&mut ftp, (1, 191), 0, GCS, &msg(1, 1), &store()).is_empty());
        assert!(handle(&mut ftp, (1, 1), 0, GCS, &msg(2, 0), &store()).is_empty());
    }

    #[test]
    fn arbitrary_payloads_never_panic() {
        // A fixed pseudo-random sequence (an LCG): opcodes and sizes near the edges, names
        // with the parameter file's prefix, any bytes after it.
        let mut x: u64 = 0x2545_F491_4F6C_DD1D;
        let mut next = || {
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (x >> 33) as u32
        };
        let mut ftp = FtpServer::new();
        let s = store();
        for n in 0..20_000u64 {
            let mut payload = [0u8; HEADER + DATA_MAX];
            for b in payload.iter_mut() {
                *b = next() as u8;
            }
            payload[3] = [4, 5, 15, 1, 2, 3, 0, 6, 7, 11, 14, 128][next() as usize % 12];
            if next() % 2 == 0 {
                payload[HEADER..HEADER + 16].copy_from_slice(b"@PARAM/param.pck");
                payload[4] = (16 + next() % 12) as u8;
            }
            payload[2] %= 3;
            let p = Packet::parse(&payload);
            let out = ftp.request(n * 7, GCS, &p, &s);
            assert!(out.len() <= BURST_MAX as usize + 1);
        }
    }
}
