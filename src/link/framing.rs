//! MAVLink framing over byte chunks: [`Decoder`] turns whatever bytes a socket delivered into
//! messages (any number of frames per chunk, frames split across chunks, junk skipped), and
//! [`Framer`] turns messages into MAVLink 2 frames with a per-link sequence number.

use std::collections::VecDeque;
use std::io::{self, Read};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{MAVLinkMessageRaw, MavHeader, MavlinkReader, Message};

/// Bytes received but not yet parsed; reads past the end say "would block", not "end of file",
/// so the crate's reader keeps a partial frame and waits for more.
#[derive(Default)]
struct Pending(VecDeque<u8>);

impl Read for Pending {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if self.0.is_empty() {
            return Err(io::ErrorKind::WouldBlock.into());
        }
        let n = self.0.read(buf)?;
        Ok(n)
    }
}

/// Incremental MAVLink 1/2 decoder for one byte stream (one TCP connection or one UDP peer).
pub struct Decoder {
    reader: MavlinkReader<Pending>,
    /// Frames with a valid CRC that did not decode (unknown id, bad enum value).
    pub rejected: u64,
}

impl Default for Decoder {
    fn default() -> Self {
        Decoder {
            reader: MavlinkReader::new(Pending::default()),
            rejected: 0,
        }
    }
}

impl Decoder {
    /// A decoder with nothing buffered.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends bytes received from the stream.
    pub fn push(&mut self, bytes: &[u8]) {
        self.reader.get_mut().0.extend(bytes);
    }

    /// The next complete message, or `None` until more bytes arrive.
    pub fn next_message(&mut self) -> Option<(MavHeader, MavMessage)> {
        loop {
            match self.next_frame()? {
                Frame::Message(h, m, _) => return Some((h, m)),
                Frame::Undecoded(_) => {}
            }
        }
    }

    /// The next decoded message with its frame's bytes as received (undecodable frames are
    /// skipped and counted): what a `.tlog` tap needs.
    pub fn next_message_with_bytes(&mut self) -> Option<(MavHeader, MavMessage, Vec<u8>)> {
        loop {
            match self.next_frame()? {
                Frame::Message(h, m, b) => return Some((h, m, b)),
                Frame::Undecoded(_) => {}
            }
        }
    }

    /// The next complete frame with a valid CRC: decoded, or kept raw when its content is not
    /// in the dialect (an unknown command number, say), so that it can still be answered; with
    /// the frame's bytes as received (signature included), which checking a signature needs.
    pub fn next_frame(&mut self) -> Option<Frame> {
        loop {
            match self.reader.read_any_raw_message::<MavMessage>() {
                Ok(raw) => {
                    let header = MavHeader {
                        system_id: raw.system_id(),
                        component_id: raw.component_id(),
                        sequence: raw.sequence(),
                    };
                    let bytes = match &raw {
                        MAVLinkMessageRaw::V1(r) => r.raw_bytes().to_vec(),
                        MAVLinkMessageRaw::V2(r) => r.raw_bytes().to_vec(),
                    };
                    match MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) {
                        Ok(msg) => return Some(Frame::Message(header, msg, bytes)),
                        Err(_) => {
                            // A peer speaking a newer dialect must not stall us.
                            self.rejected += 1;
                            return Some(Frame::Undecoded(RawFrame {
                                header,
                                message_id: raw.message_id(),
                                payload: raw.payload().to_vec(),
                                bytes,
                            }));
                        }
                    }
                }
                // Not a frame at all (bad CRC, unknown message id): consumed, counted.
                Err(MessageReadError::Parse(_)) => self.rejected += 1,
                Err(MessageReadError::Io(_)) => return None,
            }
        }
    }
}

/// A frame whose CRC checked but whose content the dialect does not know.
#[derive(Debug, Clone, PartialEq)]
pub struct RawFrame {
    /// The sender's header.
    pub header: MavHeader,
    /// The message id.
    pub message_id: u32,
    /// The payload as received (MAVLink 2 trims trailing zeros; missing bytes read as 0).
    pub payload: Vec<u8>,
    /// The whole frame as received.
    pub bytes: Vec<u8>,
}

impl RawFrame {
    /// Payload byte `i`, 0 past the (trimmed) end.
    pub fn byte(&self, i: usize) -> u8 {
        self.payload.get(i).copied().unwrap_or(0)
    }

    /// Little-endian u16 at payload offset `i`.
    pub fn u16_at(&self, i: usize) -> u16 {
        u16::from_le_bytes([self.byte(i), self.byte(i + 1)])
    }
}

/// One thing the decoder found.
// Frames are taken apart as soon as they are read, never stored in bulk, so the size of the
// Message variant costs nothing worth a Box.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Frame {
    /// A message of the dialect, with the frame's bytes as received.
    Message(MavHeader, MavMessage, Vec<u8>),
    /// A valid frame the dialect cannot decode.
    Undecoded(RawFrame),
}

/// Encodes messages as MAVLink 2 frames from one `(system, component)`.
#[derive(Debug, Clone)]
pub struct Framer {
    system_id: u8,
    component_id: u8,
    sequence: u8,
}

impl Framer {
    /// A framer sending as `system_id`/`component_id`, sequence starting at 0.
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Framer {
            system_id,
            component_id,
            sequence: 0,
        }
    }

    /// A COMMAND_ACK for a command number the dialect has no name for (so the crate cannot
    /// encode it): encoded with a placeholder command, then the number and the CRC patched.
    pub fn command_ack_raw(
        &mut self,
        command: u16,
        result: mavlink::dialects::ardupilotmega::MavResult,
        to: (u8, u8),
    ) -> Vec<u8> {
        use mavlink::dialects::ardupilotmega::{MavCmd, COMMAND_ACK_DATA};
        // COMMAND_ACK's CRC_EXTRA, from the message definition.
        const CRC_EXTRA: u8 = 143;
        let mut bytes = self.frame(&MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            result,
            progress: 0,
            result_param2: 0,
            target_system: to.0,
            target_component: to.1,
        }));
        // MAVLink 2: 10 header bytes, then the payload (command is its first field), then the CRC.
        let len = usize::from(bytes[1]);
        bytes[10..12].copy_from_slice(&command.to_le_bytes());
        let crc = mavlink::calculate_crc(&bytes[1..10 + len], CRC_EXTRA);
        bytes[10 + len..12 + len].copy_from_slice(&crc.to_le_bytes());
        bytes
    }

    /// The frame of a message passed on from another link: its sender's header, unchanged
    /// (a router forwards, it does not re-address).
    pub fn frame_as(header: MavHeader, msg: &MavMessage) -> Vec<u8> {
        let mut out = Vec::with_capacity(64);
        if let Err(e) = mavlink::write_v2_msg(&mut out, header, msg) {
            unreachable!("serialising into memory failed: {e}");
        }
        out
    }

    /// The frame's bytes; the sequence number goes up by one per frame.
    pub fn frame(&mut self, msg: &MavMessage) -> Vec<u8> {
        let header = MavHeader {
            system_id: self.system_id.into(),
            component_id: self.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut out = Vec::with_capacity(64);
        // Writing into a Vec cannot fail, and every dialect message serialises.
        if let Err(e) = mavlink::write_v2_msg(&mut out, header, msg) {
            unreachable!("serialising into memory failed: {e}");
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{ATTITUDE_DATA, HEARTBEAT_DATA};

    #[test]
    fn frames_survive_any_chunking_and_junk() {
        let mut framer = Framer::new(1, 1);
        let msgs = [
            MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: 1234,
                roll: 0.1,
                ..Default::default()
            }),
        ];
        let mut bytes = vec![0x00, 0xfd, 0x13];
        for m in &msgs {
            bytes.extend(framer.frame(m));
        }
        for chunk in [1, 3, 7, bytes.len()] {
            let mut d = Decoder::new();
            let mut got = Vec::new();
            for piece in bytes.chunks(chunk) {
                d.push(piece);
                while let Some((h, m)) = d.next_message() {
                    got.push((h.sequence, m));
                }
            }
            assert_eq!(got.len(), 2, "chunk {chunk}");
            assert_eq!(got[0], (0, msgs[0].clone()));
            assert_eq!(got[1], (1, msgs[1].clone()));
        }
    }
}
