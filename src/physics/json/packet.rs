//! ArduPilot SITL's servo packet (libraries/SITL/SIM_JSON.h, `servo_packet_16`): what the
//! firmware sends the physics every step, 40 bytes, little endian:
//! `uint16 magic = 18458, uint16 frame_rate, uint32 frame_count, uint16 pwm[16]`.
//!
//! The 32-channel form (magic 29569, SERVO_32_ENABLE) is refused as a bad packet: the firmware
//! this project tests against does not send it, and a boat needs two outputs.

/// The magic number of the 16-channel packet.
pub const MAGIC: u16 = 18458;
/// The packet's length, bytes.
pub const LEN: usize = 40;
/// Outputs in a packet.
pub const CHANNELS: usize = 16;

/// One servo packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoPacket {
    /// ArduPilot's physics rate, Hz (SIM_RATE_HZ): the step this packet asks for is
    /// 1 / frame_rate.
    pub frame_rate: u16,
    /// ArduPilot's frame counter: +1 per answered frame, the same again when it resends, from 0
    /// again when it restarts.
    pub frame_count: u32,
    /// SERVO1..SERVO16 pulses, us (0: no pulse).
    pub pwm: [u16; CHANNELS],
}

/// Why a datagram is not a servo packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    /// Not 40 bytes.
    #[error("{0} bytes, not {LEN}")]
    Length(usize),
    /// The first two bytes are not 18458.
    #[error("magic {0}, not {MAGIC}")]
    Magic(u16),
    /// A frame rate of 0 asks for no step.
    #[error("frame rate 0 Hz")]
    FrameRate,
}

impl ServoPacket {
    /// A packet with no pulse on any output.
    pub fn new(frame_rate: u16, frame_count: u32) -> Self {
        ServoPacket {
            frame_rate,
            frame_count,
            pwm: [0; CHANNELS],
        }
    }

    /// The packet with `pwm` on SERVO`output` (1-based; an output past the 16 is ignored).
    pub fn with_pwm(mut self, output: u8, pwm: u16) -> Self {
        if let Some(p) = self.pwm.get_mut(usize::from(output).wrapping_sub(1)) {
            *p = pwm;
        }
        self
    }

    /// Parses one datagram.
    pub fn parse(bytes: &[u8]) -> Result<Self, PacketError> {
        let Ok(b) = <&[u8; LEN]>::try_from(bytes) else {
            return Err(PacketError::Length(bytes.len()));
        };
        let u16_at = |i: usize| u16::from_le_bytes([b[i], b[i + 1]]);
        let magic = u16_at(0);
        if magic != MAGIC {
            return Err(PacketError::Magic(magic));
        }
        let frame_rate = u16_at(2);
        if frame_rate == 0 {
            return Err(PacketError::FrameRate);
        }
        let frame_count = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
        let mut pwm = [0u16; CHANNELS];
        for (k, p) in pwm.iter_mut().enumerate() {
            *p = u16_at(8 + 2 * k);
        }
        Ok(ServoPacket {
            frame_rate,
            frame_count,
            pwm,
        })
    }

    /// The packet's bytes (as ArduPilot sends them; for tests and tools).
    pub fn to_bytes(&self) -> [u8; LEN] {
        let mut b = [0u8; LEN];
        b[0..2].copy_from_slice(&MAGIC.to_le_bytes());
        b[2..4].copy_from_slice(&self.frame_rate.to_le_bytes());
        b[4..8].copy_from_slice(&self.frame_count.to_le_bytes());
        for (k, p) in self.pwm.iter().enumerate() {
            b[8 + 2 * k..10 + 2 * k].copy_from_slice(&p.to_le_bytes());
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ServoPacket {
        ServoPacket::new(200, 0x0102_0304)
            .with_pwm(1, 1500)
            .with_pwm(4, 1000)
            .with_pwm(16, 2000)
            .with_pwm(17, 1234)
    }

    #[test]
    fn the_firmwares_layout_round_trips() {
        let p = sample();
        let b = p.to_bytes();
        // 18458 = 0x481a, little endian; 200 Hz; frame 0x01020304; SERVO1 1500 = 0x05dc.
        assert_eq!(&b[..10], &[0x1a, 0x48, 200, 0, 4, 3, 2, 1, 0xdc, 0x05]);
        assert_eq!(&b[38..], &2000u16.to_le_bytes());
        assert_eq!(ServoPacket::parse(&b), Ok(p));
    }

    #[test]
    fn wrong_magic_length_and_rate_are_refused() {
        let b = sample().to_bytes();
        assert_eq!(ServoPacket::parse(&b[..39]), Err(PacketError::Length(39)));
        let mut long = b.to_vec();
        long.push(0);
        assert_eq!(ServoPacket::parse(&long), Err(PacketError::Length(41)));
        assert_eq!(ServoPacket::parse(&[]), Err(PacketError::Length(0)));
        let mut m = b;
        m[0] = 0x81; // 29569 = 0x7381: the 32-channel packet's magic, in a 40-byte datagram
        m[1] = 0x73;
        assert_eq!(ServoPacket::parse(&m), Err(PacketError::Magic(29569)));
        let mut r = b;
        r[2] = 0;
        r[3] = 0;
        assert_eq!(ServoPacket::parse(&r), Err(PacketError::FrameRate));
        let garbage: Vec<u8> = (0..40u8).map(|i| i.wrapping_mul(37)).collect();
        assert!(ServoPacket::parse(&garbage).is_err());
        assert!(ServoPacket::parse(b"{\"timestamp\":1.0}").is_err());
    }
}
