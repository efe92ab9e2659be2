//! CAN frame layout of the counter messages, read from a DBC file (ICD §6).
//!
//! [`FrameLayout`] holds the two messages `RLG_COUNTERS` and `VF_COUNTERS`
//! with their signals `seq`, `x`, `y`, `z`. Only this module knows about
//! bit positions; everything downstream works on [`DecodedFrame`] (raw
//! unsigned signal values plus their widths).
//!
//! Identifier convention: a standard (11-bit) identifier is its plain value;
//! an extended (29-bit) identifier carries [`CAN_EFF_FLAG`] (bit 31), as in
//! Linux SocketCAN's `can_id` and in `can_dbc::MessageId::raw`.

use can_dbc::{ByteOrder, Dbc, MessageId, MultiplexIndicator, ValueType};
use thiserror::Error;

/// The default layout file, `config/rlg.dbc`, embedded at build time.
pub const DEFAULT_DBC: &str = include_str!("../../../config/rlg.dbc");

/// Flag bit marking an extended (29-bit) CAN identifier in a `u32` id.
pub const CAN_EFF_FLAG: u32 = 0x8000_0000;

/// Name of the RLG counter message in the DBC.
pub const RLG_MESSAGE: &str = "RLG_COUNTERS";
/// Name of the V/F counter message in the DBC.
pub const VF_MESSAGE: &str = "VF_COUNTERS";
/// Signal names looked up in both messages: sequence, then axes x, y, z.
pub const SIGNAL_NAMES: [&str; 4] = ["seq", "x", "y", "z"];

/// Valid payload lengths of a CAN / CAN FD frame.
const CAN_LENGTHS: [u64; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// Error building a [`FrameLayout`] from DBC text.
#[derive(Debug, Error)]
pub enum DbcError {
    /// The text is not valid DBC.
    #[error("DBC parse error: {0}")]
    Parse(String),
    /// A required message is absent.
    #[error("DBC: message `{0}` not found")]
    MissingMessage(&'static str),
    /// A required signal is absent from a message.
    #[error("DBC: message `{message}`: signal `{signal}` not found")]
    MissingSignal {
        /// Message name.
        message: &'static str,
        /// Signal name.
        signal: &'static str,
    },
    /// A message or signal definition cannot be used.
    #[error("DBC: message `{message}`: {reason}")]
    Invalid {
        /// Message name.
        message: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// Byte order of a signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SignalOrder {
    /// Intel, little-endian (`@1`): start bit is the least significant bit.
    Intel,
    /// Motorola, big-endian (`@0`): start bit is the most significant bit.
    Motorola,
}

/// Placement of one signal inside a frame payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SignalLayout {
    /// DBC start bit.
    pub start_bit: u16,
    /// Width in bits, 1..=32.
    pub size: u8,
    /// Byte order.
    pub order: SignalOrder,
    /// Declared signed in the DBC (informational: counters are taken as
    /// raw bits and wrap modulo 2^size either way).
    pub signed: bool,
    /// First payload byte touched by the signal.
    first_byte: u8,
    /// Number of payload bytes touched (1..=5).
    nbytes: u8,
    /// Right shift of the gathered window to the signal's LSB.
    shift: u8,
}

impl SignalLayout {
    /// Computes the placement of a signal; `len` is the payload length.
    fn new(
        start_bit: u64,
        size: u64,
        order: SignalOrder,
        signed: bool,
        len: u64,
    ) -> Result<Self, String> {
        if size == 0 || size > 32 {
            return Err(format!("size {size} bits not in 1..=32"));
        }
        let total_bits = len * 8;
        if start_bit >= total_bits {
            return Err(format!(
                "start bit {start_bit} outside the {len}-byte payload"
            ));
        }
        let byte = start_bit / 8;
        let bit = start_bit % 8;
        let (first_byte, last_byte, shift) = match order {
            SignalOrder::Intel => {
                let end = start_bit + size - 1;
                (byte, end / 8, bit)
            }
            SignalOrder::Motorola => {
                if size <= bit + 1 {
                    (byte, byte, bit + 1 - size)
                } else {
                    let rem = size - (bit + 1);
                    (byte, byte + rem.div_ceil(8), (8 - rem % 8) % 8)
                }
            }
        };
        if last_byte >= len {
            return Err(format!(
                "signal at start bit {start_bit}, {size} bits, runs past the {len}-byte payload"
            ));
        }
        Ok(Self {
            start_bit: start_bit as u16,
            size: size as u8,
            order,
            signed,
            first_byte: first_byte as u8,
            nbytes: (last_byte - first_byte + 1) as u8,
            shift: shift as u8,
        })
    }

    /// Bit mask of the signal's value, `2^size - 1`.
    pub fn mask(&self) -> u32 {
        mask_bits(self.size)
    }

    fn window(&self, data: &[u8]) -> u64 {
        let bytes = &data[self.first_byte as usize..][..self.nbytes as usize];
        match self.order {
            SignalOrder::Intel => bytes
                .iter()
                .rev()
                .fold(0u64, |w, &b| (w << 8) | u64::from(b)),
            SignalOrder::Motorola => bytes.iter().fold(0u64, |w, &b| (w << 8) | u64::from(b)),
        }
    }

    fn store_window(&self, data: &mut [u8], w: u64) {
        let n = self.nbytes as usize;
        let bytes = &mut data[self.first_byte as usize..][..n];
        for (i, b) in bytes.iter_mut().enumerate() {
            let byte_index = match self.order {
                SignalOrder::Intel => i,
                SignalOrder::Motorola => n - 1 - i,
            };
            *b = (w >> (8 * byte_index)) as u8;
        }
    }

    /// Extracts the raw value from a payload already checked to be long enough.
    fn extract(&self, data: &[u8]) -> u32 {
        ((self.window(data) >> self.shift) as u32) & self.mask()
    }

    /// Inserts the raw value (masked to `size` bits) into a payload.
    fn insert(&self, data: &mut [u8], value: u32) {
        let m = u64::from(self.mask()) << self.shift;
        let w = (self.window(data) & !m) | ((u64::from(value) << self.shift) & m);
        self.store_window(data, w);
    }
}

fn mask_bits(size: u8) -> u32 {
    if size >= 32 {
        u32::MAX
    } else {
        (1u32 << size) - 1
    }
}

/// Which of the two counter messages a frame is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameKind {
    /// `RLG_COUNTERS`.
    Rlg,
    /// `VF_COUNTERS`.
    Vf,
}

/// Layout of one counter message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageLayout {
    /// CAN identifier ([`CAN_EFF_FLAG`] set for extended ids).
    pub id: u32,
    /// Payload length in bytes (the DBC message size).
    pub len: usize,
    /// The `seq` signal.
    pub seq: SignalLayout,
    /// The `x`, `y`, `z` counter signals.
    pub counters: [SignalLayout; 3],
}

impl MessageLayout {
    fn from_dbc(dbc: &Dbc, name: &'static str) -> Result<Self, DbcError> {
        let msg = dbc
            .messages
            .iter()
            .find(|m| m.name == name)
            .ok_or(DbcError::MissingMessage(name))?;
        let invalid = |reason: String| DbcError::Invalid {
            message: name,
            reason,
        };
        if !CAN_LENGTHS.contains(&msg.size) {
            return Err(invalid(format!(
                "size {} bytes is not a CAN / CAN FD payload length",
                msg.size
            )));
        }
        let id = match msg.id {
            MessageId::Standard(id) if id <= 0x7FF => u32::from(id),
            MessageId::Standard(id) => {
                return Err(invalid(format!("standard id {id:#x} exceeds 11 bits")))
            }
            MessageId::Extended(id) => id | CAN_EFF_FLAG,
        };
        let mut sigs = [None; 4];
        for (slot, sig_name) in sigs.iter_mut().zip(SIGNAL_NAMES) {
            let sig =
                msg.signals
                    .iter()
                    .find(|s| s.name == sig_name)
                    .ok_or(DbcError::MissingSignal {
                        message: name,
                        signal: sig_name,
                    })?;
            if sig.multiplexer_indicator != MultiplexIndicator::Plain {
                return Err(invalid(format!(
                    "signal `{sig_name}` must not be multiplexed"
                )));
            }
            let order = match sig.byte_order {
                ByteOrder::LittleEndian => SignalOrder::Intel,
                ByteOrder::BigEndian => SignalOrder::Motorola,
            };
            let signed = sig.value_type == ValueType::Signed;
            let layout = SignalLayout::new(sig.start_bit, sig.size, order, signed, msg.size)
                .map_err(|r| invalid(format!("signal `{sig_name}`: {r}")))?;
            *slot = Some(layout);
        }
        let [Some(seq), Some(x), Some(y), Some(z)] = sigs else {
            // Every slot was filled above or the loop returned an error.
            return Err(invalid("internal: signal lookup incomplete".into()));
        };
        Ok(Self {
            id,
            len: msg.size as usize,
            seq,
            counters: [x, y, z],
        })
    }

    /// Widths of the `x`, `y`, `z` counters in bits.
    pub fn counter_bits(&self) -> [u8; 3] {
        self.counters.map(|c| c.size)
    }
}

/// One decoded counter frame: raw (unsigned, masked) signal values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecodedFrame {
    /// Which message.
    pub kind: FrameKind,
    /// Raw `seq` value, `< 2^seq_bits`.
    pub seq: u32,
    /// Width of `seq` in bits.
    pub seq_bits: u8,
    /// Raw latched counters x, y, z, each `< 2^bits[i]`.
    pub counters: [u32; 3],
    /// Widths of the counters in bits.
    pub bits: [u8; 3],
}

/// Error decoding a frame whose id belongs to the layout.
#[derive(Debug, Clone, Error, PartialEq, Eq)]
pub enum FrameError {
    /// Payload length differs from the DBC message size.
    #[error("CAN id {id:#x}: payload of {got} bytes, layout expects {expected}")]
    WrongDlc {
        /// CAN id of the frame.
        id: u32,
        /// Length from the DBC.
        expected: usize,
        /// Length received.
        got: usize,
    },
}

/// An encoded frame, ready to be sent or logged (no heap allocation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EncodedFrame {
    /// CAN identifier ([`CAN_EFF_FLAG`] set for extended ids).
    pub id: u32,
    /// Payload length.
    pub len: usize,
    /// Payload buffer; bytes `len..` are zero.
    pub buf: [u8; 64],
}

impl EncodedFrame {
    /// The payload bytes.
    pub fn data(&self) -> &[u8] {
        &self.buf[..self.len.min(64)]
    }

    /// Whether the id is extended (29-bit).
    pub fn is_extended(&self) -> bool {
        self.id & CAN_EFF_FLAG != 0
    }

    /// Whether the payload needs a CAN FD frame (more than 8 bytes).
    pub fn is_fd(&self) -> bool {
        self.len > 8
    }
}

/// Frame layout of the two counter messages (ICD §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameLayout {
    /// `RLG_COUNTERS`.
    pub rlg: MessageLayout,
    /// `VF_COUNTERS`.
    pub vf: MessageLayout,
}

impl FrameLayout {
    /// Reads the layout from DBC text: messages `RLG_COUNTERS` and
    /// `VF_COUNTERS`, signals `seq`, `x`, `y`, `z` (Intel or Motorola,
    /// 1..=32 bits). Both `seq` signals must have the same width and the
    /// two ids must differ.
    pub fn from_dbc_str(text: &str) -> Result<Self, DbcError> {
        let dbc = Dbc::try_from(text).map_err(|e| DbcError::Parse(one_line(&e.to_string())))?;
        let rlg = MessageLayout::from_dbc(&dbc, RLG_MESSAGE)?;
        let vf = MessageLayout::from_dbc(&dbc, VF_MESSAGE)?;
        if rlg.id == vf.id {
            return Err(DbcError::Invalid {
                message: VF_MESSAGE,
                reason: format!("id {:#x} is also the id of {RLG_MESSAGE}", vf.id),
            });
        }
        if rlg.seq.size != vf.seq.size {
            return Err(DbcError::Invalid {
                message: VF_MESSAGE,
                reason: format!(
                    "signal `seq` is {} bits but {} in {RLG_MESSAGE}",
                    vf.seq.size, rlg.seq.size
                ),
            });
        }
        Ok(Self { rlg, vf })
    }

    /// The ICD default layout, from the embedded copy of `config/rlg.dbc`.
    pub fn default_layout() -> Self {
        // The embedded file is part of the build and covered by tests.
        Self::from_dbc_str(DEFAULT_DBC).expect("embedded config/rlg.dbc is valid")
    }

    /// Layout of one message.
    pub fn message(&self, kind: FrameKind) -> &MessageLayout {
        match kind {
            FrameKind::Rlg => &self.rlg,
            FrameKind::Vf => &self.vf,
        }
    }

    /// Width of `seq` in bits (same in both messages).
    pub fn seq_bits(&self) -> u8 {
        self.rlg.seq.size
    }

    /// Decodes a frame: `Ok(None)` if `id` is neither message,
    /// `Err` if the payload length differs from the DBC message size.
    pub fn decode(&self, id: u32, data: &[u8]) -> Result<Option<DecodedFrame>, FrameError> {
        let (kind, msg) = if id == self.rlg.id {
            (FrameKind::Rlg, &self.rlg)
        } else if id == self.vf.id {
            (FrameKind::Vf, &self.vf)
        } else {
            return Ok(None);
        };
        if data.len() != msg.len {
            return Err(FrameError::WrongDlc {
                id,
                expected: msg.len,
                got: data.len(),
            });
        }
        Ok(Some(DecodedFrame {
            kind,
            seq: msg.seq.extract(data),
            seq_bits: msg.seq.size,
            counters: msg.counters.map(|c| c.extract(data)),
            bits: msg.counter_bits(),
        }))
    }

    /// Encodes a frame; values are reduced modulo 2^size of their signal.
    pub fn encode(&self, kind: FrameKind, seq: u32, counters: [u32; 3]) -> EncodedFrame {
        let msg = self.message(kind);
        let mut buf = [0u8; 64];
        let len = msg.len.min(64);
        msg.seq.insert(&mut buf[..len], seq);
        for (sig, v) in msg.counters.iter().zip(counters) {
            sig.insert(&mut buf[..len], v);
        }
        EncodedFrame {
            id: msg.id,
            len,
            buf,
        }
    }
}

impl Default for FrameLayout {
    fn default() -> Self {
        Self::default_layout()
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_layout_matches_icd() {
        let l = FrameLayout::default_layout();
        assert_eq!(l.rlg.id, 0x100);
        assert_eq!(l.vf.id, 0x101);
        assert_eq!(l.rlg.len, 8);
        assert_eq!(l.seq_bits(), 16);
        let f = l
            .decode(0x100, &[0x01, 0x00, 0x76, 0x00, 0x12, 0x00, 0x0C, 0x00])
            .unwrap()
            .unwrap();
        assert_eq!(f.kind, FrameKind::Rlg);
        assert_eq!(f.seq, 1);
        assert_eq!(f.counters, [0x76, 0x12, 0x0C]);
        assert_eq!(f.bits, [16; 3]);
        let e = l.encode(FrameKind::Rlg, 1, [0x76, 0x12, 0x0C]);
        assert_eq!(e.data(), &[0x01, 0x00, 0x76, 0x00, 0x12, 0x00, 0x0C, 0x00]);
    }

    #[test]
    fn unknown_id_and_wrong_dlc() {
        let l = FrameLayout::default_layout();
        assert_eq!(l.decode(0x123, &[0; 8]), Ok(None));
        assert_eq!(
            l.decode(0x101, &[0; 7]),
            Err(FrameError::WrongDlc {
                id: 0x101,
                expected: 8,
                got: 7
            })
        );
        assert_eq!(l.decode(0x100 | CAN_EFF_FLAG, &[0; 8]), Ok(None));
    }

    fn custom(sig: &str, size: u32) -> String {
        format!(
            "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: A\n\n\
             BO_ 2147483905 RLG_COUNTERS: {size} A\n SG_ seq : {s0} A\n SG_ x : {s1} A\n SG_ y : {s2} A\n SG_ z : {s3} A\n\n\
             BO_ 2147483906 VF_COUNTERS: {size} A\n SG_ seq : {s0} A\n SG_ x : {s1} A\n SG_ y : {s2} A\n SG_ z : {s3} A\n",
            s0 = sig.replace("{}", "7|8@0+ (1,0) [0|0] \"\""),
            s1 = "15|24@0- (1,0) [0|0] \"\"",
            s2 = "39|32@0+ (1,0) [0|0] \"\"",
            s3 = "75|13@1+ (1,0) [0|0] \"\"",
        )
    }

    #[test]
    fn motorola_and_odd_sizes_round_trip() {
        let text = custom("{}", 12);
        let l = FrameLayout::from_dbc_str(&text).unwrap();
        assert_eq!(l.rlg.id, 0x101 | CAN_EFF_FLAG);
        assert_eq!(l.rlg.counter_bits(), [24, 32, 13]);
        for &(seq, c) in &[
            (0u32, [0u32, 0, 0]),
            (255, [0xFF_FFFF, u32::MAX, 0x1FFF]),
            (0xA5, [0x12_3456, 0x89AB_CDEF, 0x1234]),
        ] {
            let e = l.encode(FrameKind::Vf, seq, c);
            assert_eq!(e.len, 12);
            assert!(e.is_fd());
            let d = l.decode(e.id, e.data()).unwrap().unwrap();
            assert_eq!(d.kind, FrameKind::Vf);
            assert_eq!(d.seq, seq);
            assert_eq!(d.counters, [c[0] & 0xFF_FFFF, c[1], c[2] & 0x1FFF]);
        }
        // Motorola 24 bits at start bit 15: bytes 1..=3 big-endian.
        let e = l.encode(FrameKind::Rlg, 0x5A, [0x12_3456, 0, 0]);
        assert_eq!(&e.data()[..4], &[0x5A, 0x12, 0x34, 0x56]);
    }

    #[test]
    fn bad_layouts_are_errors() {
        assert!(matches!(
            FrameLayout::from_dbc_str("garbage"),
            Err(DbcError::Parse(_))
        ));
        let t = DEFAULT_DBC.replace("VF_COUNTERS", "VF_OTHER");
        assert!(matches!(
            FrameLayout::from_dbc_str(&t),
            Err(DbcError::MissingMessage("VF_COUNTERS"))
        ));
        let t = DEFAULT_DBC.replacen(" SG_ z :", " SG_ w :", 1);
        let e = FrameLayout::from_dbc_str(&t).unwrap_err();
        assert!(e.to_string().contains("signal `z`"), "{e}");
        let t = DEFAULT_DBC.replacen("48|16@1+", "56|16@1+", 1);
        let e = FrameLayout::from_dbc_str(&t).unwrap_err();
        assert!(e.to_string().contains("runs past"), "{e}");
        let t = DEFAULT_DBC.replacen("48|16@1+", "0|33@1+", 1);
        assert!(FrameLayout::from_dbc_str(&t).is_err());
        let t = DEFAULT_DBC.replacen("BO_ 257", "BO_ 256", 1);
        assert!(FrameLayout::from_dbc_str(&t).is_err());
    }
}
