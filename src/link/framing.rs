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
            match self.reader.read_any_message::<MavMessage>() {
                Ok(m) => return Some(m),
                // The frame was consumed; a peer speaking a newer dialect must not stall us.
                Err(MessageReadError::Parse(_)) => self.rejected += 1,
                Err(MessageReadError::Io(_)) => return None,
            }
        }
    }

    /// The next complete message with the frame's bytes as received (signature included), or
    /// `None` until more bytes arrive: what checking a signature needs.
    pub fn next_frame(&mut self) -> Option<(MavHeader, MavMessage, Vec<u8>)> {
        loop {
            match self.reader.read_any_raw_message::<MavMessage>() {
                Ok(raw) => {
                    let header = MavHeader {
                        system_id: raw.system_id(),
                        component_id: raw.component_id(),
                        sequence: raw.sequence(),
                    };
                    match MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) {
                        Ok(msg) => {
                            let bytes = match &raw {
                                MAVLinkMessageRaw::V1(r) => r.raw_bytes().to_vec(),
                                MAVLinkMessageRaw::V2(r) => r.raw_bytes().to_vec(),
                            };
                            return Some((header, msg, bytes));
                        }
                        Err(_) => self.rejected += 1,
                    }
                }
                Err(MessageReadError::Parse(_)) => self.rejected += 1,
                Err(MessageReadError::Io(_)) => return None,
            }
        }
    }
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
