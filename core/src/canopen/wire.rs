//! Classic CAN frames and the CiA 301 messages the adapter exchanges with its drives: NMT,
//! SYNC, EMCY, heartbeat, and the process data of the profile (`RPDO1`: controlword and target
//! position; `TPDO1`: statusword and actual position), by the predefined connection set's
//! COB-IDs. Every parse is checked: a frame that is not one of these, or is malformed, is an
//! error, never a panic.

/// A node id on the bus (1–127).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct NodeId(u8);

impl NodeId {
    /// A node id, if `id` is in 1–127.
    pub fn new(id: u8) -> Result<Self, WireError> {
        if (1..=127).contains(&id) {
            Ok(Self(id))
        } else {
            Err(WireError::BadNode(id))
        }
    }

    /// The number.
    pub fn get(self) -> u8 {
        self.0
    }
}

/// A classic CAN data frame with an 11-bit identifier and up to 8 bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CanFrame {
    id: u16,
    len: u8,
    data: [u8; 8],
}

impl CanFrame {
    /// A frame, if `id` fits in 11 bits and `data` in 8 bytes.
    pub fn new(id: u16, data: &[u8]) -> Result<Self, WireError> {
        if id > 0x7FF {
            return Err(WireError::BadId(id));
        }
        if data.len() > 8 {
            return Err(WireError::TooLong(data.len()));
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Ok(Self {
            id,
            len: data.len() as u8,
            data: d,
        })
    }

    /// The 11-bit identifier (COB-ID).
    pub fn id(&self) -> u16 {
        self.id
    }

    /// The payload.
    pub fn data(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }

    /// Bits the frame takes on the wire at worst: [`frame_bits`] of its length.
    pub fn wire_bits(&self) -> u32 {
        frame_bits(self.len as u32)
    }
}

/// Bits a classic CAN frame with `bytes` data bytes (0–8) takes on the wire at worst: 11-bit
/// id, bit stuffing at its bound, interframe space.
///
/// ```
/// use gpmp_core::canopen::wire::frame_bits;
/// assert_eq!(frame_bits(0), 55);
/// assert_eq!(frame_bits(8), 135);
/// ```
pub const fn frame_bits(bytes: u32) -> u32 {
    let unstuffed = 34 + 8 * bytes;
    unstuffed + (unstuffed - 1) / 4 + 13
}

/// Why a frame is not a message of this profile.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WireError {
    /// An identifier wider than 11 bits.
    BadId(u16),
    /// More than 8 data bytes.
    TooLong(usize),
    /// A node id outside 1–127.
    BadNode(u8),
    /// A COB-ID this profile does not use.
    UnknownId(u16),
    /// The right COB-ID with the wrong payload length.
    BadLength {
        /// COB-ID of the frame.
        id: u16,
        /// Its length.
        len: usize,
    },
    /// An NMT command specifier or heartbeat state that CiA 301 does not define.
    BadCode(u8),
}

impl core::fmt::Display for WireError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            WireError::BadId(id) => write!(f, "CAN id {id:#x} is wider than 11 bits"),
            WireError::TooLong(n) => write!(f, "{n} data bytes (a classic CAN frame holds 8)"),
            WireError::BadNode(n) => write!(f, "node id {n} is outside 1-127"),
            WireError::UnknownId(id) => write!(f, "COB-ID {id:#x} is not used by this profile"),
            WireError::BadLength { id, len } => {
                write!(f, "COB-ID {id:#x} with {len} data bytes")
            }
            WireError::BadCode(c) => write!(f, "undefined NMT command or state {c:#x}"),
        }
    }
}

impl core::error::Error for WireError {}

/// NMT commands (CiA 301 7.2.8.3.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NmtCommand {
    /// Enter operational.
    Start,
    /// Enter stopped.
    Stop,
    /// Enter pre-operational.
    EnterPreOperational,
    /// Reset the application.
    ResetNode,
    /// Reset communication.
    ResetCommunication,
}

impl NmtCommand {
    fn code(self) -> u8 {
        match self {
            NmtCommand::Start => 0x01,
            NmtCommand::Stop => 0x02,
            NmtCommand::EnterPreOperational => 0x80,
            NmtCommand::ResetNode => 0x81,
            NmtCommand::ResetCommunication => 0x82,
        }
    }

    fn from_code(c: u8) -> Result<Self, WireError> {
        Ok(match c {
            0x01 => NmtCommand::Start,
            0x02 => NmtCommand::Stop,
            0x80 => NmtCommand::EnterPreOperational,
            0x81 => NmtCommand::ResetNode,
            0x82 => NmtCommand::ResetCommunication,
            _ => return Err(WireError::BadCode(c)),
        })
    }
}

/// A node's NMT state as its heartbeat reports it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NmtState {
    /// The boot-up message.
    BootUp,
    /// Stopped.
    Stopped,
    /// Operational.
    Operational,
    /// Pre-operational.
    PreOperational,
}

impl NmtState {
    fn code(self) -> u8 {
        match self {
            NmtState::BootUp => 0x00,
            NmtState::Stopped => 0x04,
            NmtState::Operational => 0x05,
            NmtState::PreOperational => 0x7F,
        }
    }

    fn from_code(c: u8) -> Result<Self, WireError> {
        Ok(match c {
            0x00 => NmtState::BootUp,
            0x04 => NmtState::Stopped,
            0x05 => NmtState::Operational,
            0x7F => NmtState::PreOperational,
            _ => return Err(WireError::BadCode(c)),
        })
    }
}

/// The CiA 301 messages of this profile (the `Repr`s of the frames).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Message {
    /// NMT command to one node (`node: None`: all nodes).
    Nmt {
        /// The command.
        command: NmtCommand,
        /// The node, or every node.
        node: Option<NodeId>,
    },
    /// SYNC, with the optional counter (1–240).
    Sync {
        /// The counter, if the producer sends one.
        counter: Option<u8>,
    },
    /// An emergency: error code (CiA 301 table 21 / CiA 402), error register, vendor bytes.
    Emcy {
        /// The node that raised it.
        node: NodeId,
        /// The error code; 0x0000 is "error reset / no error".
        code: u16,
        /// Object 0x1001.
        register: u8,
        /// Manufacturer-specific bytes.
        vendor: [u8; 5],
    },
    /// Heartbeat (or boot-up) of a node.
    Heartbeat {
        /// The node.
        node: NodeId,
        /// Its NMT state.
        state: NmtState,
    },
    /// RPDO1 to a drive: controlword (0x6040) and target position (0x607A, counts).
    Target {
        /// The drive.
        node: NodeId,
        /// Controlword.
        control: u16,
        /// Target position (counts).
        position: i32,
    },
    /// TPDO1 from a drive: statusword (0x6041) and actual position (0x6064, counts).
    Actual {
        /// The drive.
        node: NodeId,
        /// Statusword.
        status: u16,
        /// Actual position (counts).
        position: i32,
    },
    /// Expedited SDO download (client → server, 0x600 + node): write `size` (1, 2 or 4) bytes
    /// of `value` to object `index`:`sub` of the node's dictionary.
    SdoWrite {
        /// The server.
        node: NodeId,
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
        /// The value, little-endian in the frame; only its low `size` bytes may be set.
        value: u32,
        /// Bytes written: 1, 2 or 4.
        size: u8,
    },
    /// The server's answer to an SDO request (0x580 + node): the download confirmed, or the
    /// transfer aborted with a CiA 301 abort code.
    SdoReply {
        /// The server.
        node: NodeId,
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
        /// `None`: download confirmed; `Some(code)`: aborted.
        abort: Option<u32>,
    },
    /// Expedited SDO upload request (client → server, 0x600 + node): read object
    /// `index`:`sub` of the node's dictionary.
    SdoRead {
        /// The server.
        node: NodeId,
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
    },
    /// The server's expedited upload response (0x580 + node): the object's `size` (1, 2 or 4)
    /// bytes.
    SdoUploaded {
        /// The server.
        node: NodeId,
        /// Object index.
        index: u16,
        /// Sub-index.
        sub: u8,
        /// The value, little-endian in the frame; only its low `size` bytes may be set.
        value: u32,
        /// Bytes read: 1, 2 or 4.
        size: u8,
    },
}

const NMT: u16 = 0x000;
const SYNC: u16 = 0x080;
const EMCY: u16 = 0x080;
const TPDO1: u16 = 0x180;
const RPDO1: u16 = 0x200;
const HEARTBEAT: u16 = 0x700;
const SDO_TX: u16 = 0x580;
const SDO_RX: u16 = 0x600;
/// SDO command specifier of an initiate-download response.
const SDO_DOWNLOAD_CONFIRM: u8 = 0x60;
/// SDO command specifier of an abort.
const SDO_ABORT: u8 = 0x80;
/// SDO command byte of an initiate-upload request.
const SDO_UPLOAD_REQUEST: u8 = 0x40;

/// The expedited initiate-upload response's command byte for `size` bytes (1, 2 or 4).
fn sdo_upload_command(size: u8) -> u8 {
    0x43 | ((4 - size.clamp(1, 4)) << 2)
}

/// The bytes an expedited command byte (download 0x2F/0x2B/0x23, upload response
/// 0x4F/0x4B/0x43) says it carries; `None` for another command.
fn expedited_size(command: u8, base: u8) -> Option<u8> {
    match command.wrapping_sub(base) {
        0x00 => Some(4),
        0x08 => Some(2),
        0x0C => Some(1),
        _ => None,
    }
}

/// The expedited initiate-download command byte for `size` bytes (1, 2 or 4).
fn sdo_download_command(size: u8) -> u8 {
    0x23 | ((4 - size.clamp(1, 4)) << 2)
}

impl Message {
    /// The message a frame carries; a frame of a known id with the wrong length is refused.
    ///
    /// ```
    /// use gpmp_core::canopen::wire::{CanFrame, Message, NodeId, WireError};
    ///
    /// // RPDO1 of node 3: controlword 0x000F (enable operation), target 1000 counts.
    /// let frame = CanFrame::new(0x203, &[0x0F, 0x00, 0xE8, 0x03, 0x00, 0x00]).unwrap();
    /// let m = Message::parse(&frame).unwrap();
    /// assert_eq!(
    ///     m,
    ///     Message::Target { node: NodeId::new(3).unwrap(), control: 0x000F, position: 1000 }
    /// );
    /// assert_eq!(m.emit(), frame);
    /// // The same id with two bytes missing is no RPDO1.
    /// let short = CanFrame::new(0x203, &[0x0F, 0x00, 0xE8, 0x03]).unwrap();
    /// assert!(matches!(Message::parse(&short), Err(WireError::BadLength { .. })));
    /// ```
    pub fn parse(f: &CanFrame) -> Result<Self, WireError> {
        let (id, d) = (f.id(), f.data());
        let bad = || WireError::BadLength { id, len: d.len() };
        let node = |base: u16| NodeId::new((id - base) as u8);
        match id {
            NMT => {
                if d.len() != 2 {
                    return Err(bad());
                }
                let command = NmtCommand::from_code(d[0])?;
                let node = if d[1] == 0 {
                    None
                } else {
                    Some(NodeId::new(d[1])?)
                };
                Ok(Message::Nmt { command, node })
            }
            SYNC => match d.len() {
                0 => Ok(Message::Sync { counter: None }),
                1 if (1..=240).contains(&d[0]) => Ok(Message::Sync {
                    counter: Some(d[0]),
                }),
                1 => Err(WireError::BadCode(d[0])),
                _ => Err(bad()),
            },
            0x081..=0x0FF => {
                if d.len() != 8 {
                    return Err(bad());
                }
                let mut vendor = [0u8; 5];
                vendor.copy_from_slice(&d[3..8]);
                Ok(Message::Emcy {
                    node: node(EMCY)?,
                    code: u16::from_le_bytes([d[0], d[1]]),
                    register: d[2],
                    vendor,
                })
            }
            0x181..=0x1FF | 0x201..=0x27F => {
                if d.len() != 6 {
                    return Err(bad());
                }
                let word = u16::from_le_bytes([d[0], d[1]]);
                let position = i32::from_le_bytes([d[2], d[3], d[4], d[5]]);
                if id < RPDO1 {
                    Ok(Message::Actual {
                        node: node(TPDO1)?,
                        status: word,
                        position,
                    })
                } else {
                    Ok(Message::Target {
                        node: node(RPDO1)?,
                        control: word,
                        position,
                    })
                }
            }
            0x581..=0x5FF | 0x601..=0x67F => {
                if d.len() != 8 {
                    return Err(bad());
                }
                let index = u16::from_le_bytes([d[1], d[2]]);
                let sub = d[3];
                let value = u32::from_le_bytes([d[4], d[5], d[6], d[7]]);
                let fits = |size: u8| size == 4 || value >> (8 * size) == 0;
                if id >= SDO_RX {
                    let node = node(SDO_RX)?;
                    if d[0] == SDO_UPLOAD_REQUEST {
                        // The request's data bytes are reserved: zero.
                        if value != 0 {
                            return Err(WireError::BadCode(d[0]));
                        }
                        return Ok(Message::SdoRead { node, index, sub });
                    }
                    let size = match expedited_size(d[0], 0x23) {
                        Some(size) if fits(size) => size,
                        _ => return Err(WireError::BadCode(d[0])),
                    };
                    return Ok(Message::SdoWrite {
                        node,
                        index,
                        sub,
                        value,
                        size,
                    });
                }
                let node = node(SDO_TX)?;
                if let Some(size) = expedited_size(d[0], 0x43) {
                    if !fits(size) {
                        return Err(WireError::BadCode(d[0]));
                    }
                    return Ok(Message::SdoUploaded {
                        node,
                        index,
                        sub,
                        value,
                        size,
                    });
                }
                let abort = match d[0] {
                    SDO_DOWNLOAD_CONFIRM if value == 0 => None,
                    SDO_ABORT => Some(value),
                    c => return Err(WireError::BadCode(c)),
                };
                Ok(Message::SdoReply {
                    node,
                    index,
                    sub,
                    abort,
                })
            }
            0x701..=0x77F => {
                if d.len() != 1 {
                    return Err(bad());
                }
                Ok(Message::Heartbeat {
                    node: node(HEARTBEAT)?,
                    state: NmtState::from_code(d[0])?,
                })
            }
            _ => Err(WireError::UnknownId(id)),
        }
    }

    /// The frame that carries the message.
    pub fn emit(&self) -> CanFrame {
        let frame = |id: u16, d: &[u8]| {
            // Ids and lengths below are all in range by construction.
            CanFrame::new(id, d).unwrap_or(CanFrame {
                id: 0,
                len: 0,
                data: [0; 8],
            })
        };
        match *self {
            Message::Nmt { command, node } => {
                frame(NMT, &[command.code(), node.map_or(0, NodeId::get)])
            }
            Message::Sync { counter: None } => frame(SYNC, &[]),
            Message::Sync { counter: Some(c) } => frame(SYNC, &[c]),
            Message::Emcy {
                node,
                code,
                register,
                vendor,
            } => {
                let c = code.to_le_bytes();
                let mut d = [c[0], c[1], register, 0, 0, 0, 0, 0];
                d[3..].copy_from_slice(&vendor);
                frame(EMCY + node.get() as u16, &d)
            }
            Message::Heartbeat { node, state } => {
                frame(HEARTBEAT + node.get() as u16, &[state.code()])
            }
            Message::Target {
                node,
                control,
                position,
            } => pdo(frame, RPDO1 + node.get() as u16, control, position),
            Message::Actual {
                node,
                status,
                position,
            } => pdo(frame, TPDO1 + node.get() as u16, status, position),
            Message::SdoWrite {
                node,
                index,
                sub,
                value,
                size,
            } => sdo(
                frame,
                SDO_RX + node.get() as u16,
                sdo_download_command(size),
                index,
                sub,
                value,
            ),
            Message::SdoReply {
                node,
                index,
                sub,
                abort,
            } => {
                let (command, value) = abort.map_or((SDO_DOWNLOAD_CONFIRM, 0), |c| (SDO_ABORT, c));
                sdo(
                    frame,
                    SDO_TX + node.get() as u16,
                    command,
                    index,
                    sub,
                    value,
                )
            }
            Message::SdoRead { node, index, sub } => sdo(
                frame,
                SDO_RX + node.get() as u16,
                SDO_UPLOAD_REQUEST,
                index,
                sub,
                0,
            ),
            Message::SdoUploaded {
                node,
                index,
                sub,
                value,
                size,
            } => sdo(
                frame,
                SDO_TX + node.get() as u16,
                sdo_upload_command(size),
                index,
                sub,
                value,
            ),
        }
    }
}

fn sdo(
    frame: impl Fn(u16, &[u8]) -> CanFrame,
    id: u16,
    command: u8,
    index: u16,
    sub: u8,
    value: u32,
) -> CanFrame {
    let (i, v) = (index.to_le_bytes(), value.to_le_bytes());
    frame(id, &[command, i[0], i[1], sub, v[0], v[1], v[2], v[3]])
}

fn pdo(frame: impl Fn(u16, &[u8]) -> CanFrame, id: u16, word: u16, position: i32) -> CanFrame {
    let (w, p) = (word.to_le_bytes(), position.to_le_bytes());
    frame(id, &[w[0], w[1], p[0], p[1], p[2], p[3]])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn node() -> impl Strategy<Value = NodeId> {
        (1u8..=127).prop_map(|n| NodeId::new(n).unwrap())
    }

    /// An expedited transfer's node, object, value and size (1, 2 or 4 bytes, the value
    /// within them).
    fn expedited() -> impl Strategy<Value = (NodeId, u16, u8, u32, u8)> {
        (
            node(),
            any::<u16>(),
            any::<u8>(),
            any::<u32>(),
            prop_oneof![Just(1u8), Just(2), Just(4)],
        )
            .prop_map(|(node, index, sub, value, size)| {
                let value = if size == 4 {
                    value
                } else {
                    value & ((1 << (8 * size)) - 1)
                };
                (node, index, sub, value, size)
            })
    }

    fn message() -> impl Strategy<Value = Message> {
        let nmt = prop_oneof![
            Just(NmtCommand::Start),
            Just(NmtCommand::Stop),
            Just(NmtCommand::EnterPreOperational),
            Just(NmtCommand::ResetNode),
            Just(NmtCommand::ResetCommunication),
        ];
        let state = prop_oneof![
            Just(NmtState::BootUp),
            Just(NmtState::Stopped),
            Just(NmtState::Operational),
            Just(NmtState::PreOperational),
        ];
        prop_oneof![
            (nmt, proptest::option::of(node()))
                .prop_map(|(command, node)| Message::Nmt { command, node }),
            proptest::option::of(1u8..=240).prop_map(|counter| Message::Sync { counter }),
            (node(), any::<u16>(), any::<u8>(), any::<[u8; 5]>()).prop_map(
                |(node, code, register, vendor)| Message::Emcy {
                    node,
                    code,
                    register,
                    vendor
                }
            ),
            (node(), state).prop_map(|(node, state)| Message::Heartbeat { node, state }),
            (node(), any::<u16>(), any::<i32>()).prop_map(|(node, control, position)| {
                Message::Target {
                    node,
                    control,
                    position,
                }
            }),
            (node(), any::<u16>(), any::<i32>()).prop_map(|(node, status, position)| {
                Message::Actual {
                    node,
                    status,
                    position,
                }
            }),
            expedited().prop_map(|(node, index, sub, value, size)| Message::SdoWrite {
                node,
                index,
                sub,
                value,
                size,
            }),
            (
                node(),
                any::<u16>(),
                any::<u8>(),
                proptest::option::of(any::<u32>())
            )
                .prop_map(|(node, index, sub, abort)| Message::SdoReply {
                    node,
                    index,
                    sub,
                    abort
                }),
            (node(), any::<u16>(), any::<u8>()).prop_map(|(node, index, sub)| Message::SdoRead {
                node,
                index,
                sub
            }),
            expedited().prop_map(|(node, index, sub, value, size)| Message::SdoUploaded {
                node,
                index,
                sub,
                value,
                size,
            }),
        ]
    }

    proptest! {
        #[test]
        fn every_message_survives_emit_then_parse(m in message()) {
            prop_assert_eq!(Message::parse(&m.emit()), Ok(m));
        }

        #[test]
        fn any_frame_parses_or_is_refused_and_never_panics(
            id in 0u16..0x800,
            data in proptest::collection::vec(any::<u8>(), 0..=8),
        ) {
            let f = CanFrame::new(id, &data).unwrap();
            if let Ok(m) = Message::parse(&f) {
                // What parses emits the same frame back.
                prop_assert_eq!(m.emit(), f);
            }
        }
    }

    #[test]
    fn the_predefined_connection_set() {
        let n = NodeId::new(3).unwrap();
        let t = Message::Target {
            node: n,
            control: 0x000F,
            position: -2,
        }
        .emit();
        assert_eq!(t.id(), 0x203);
        assert_eq!(t.data(), &[0x0F, 0x00, 0xFE, 0xFF, 0xFF, 0xFF]);
        let hb = Message::Heartbeat {
            node: n,
            state: NmtState::Operational,
        }
        .emit();
        assert_eq!((hb.id(), hb.data()), (0x703, &[0x05][..]));
        let start_all = Message::Nmt {
            command: NmtCommand::Start,
            node: None,
        }
        .emit();
        assert_eq!(
            (start_all.id(), start_all.data()),
            (0x000, &[0x01, 0x00][..])
        );
        // Malformed or foreign frames are refused with a reason.
        assert_eq!(
            Message::parse(&CanFrame::new(0x203, &[1, 2, 3]).unwrap()),
            Err(WireError::BadLength { id: 0x203, len: 3 })
        );
        assert_eq!(
            Message::parse(&CanFrame::new(0x383, &[0; 8]).unwrap()),
            Err(WireError::UnknownId(0x383))
        );
        // Mode of operation = CSP, as the adapter sets it up (CiA 301 expedited download).
        let mode = Message::SdoWrite {
            node: n,
            index: 0x6060,
            sub: 0,
            value: 8,
            size: 1,
        }
        .emit();
        assert_eq!(
            (mode.id(), mode.data()),
            (0x603, &[0x2F, 0x60, 0x60, 0x00, 0x08, 0, 0, 0][..])
        );
        // A one-byte write with more bytes set is refused, not truncated.
        assert_eq!(
            Message::parse(&CanFrame::new(0x603, &[0x2F, 0x60, 0x60, 0, 8, 1, 0, 0]).unwrap()),
            Err(WireError::BadCode(0x2F))
        );
        // Reading it back (CiA 301 expedited upload): the request, and the answer of one byte.
        let read = Message::SdoRead {
            node: n,
            index: 0x607D,
            sub: 2,
        }
        .emit();
        assert_eq!(
            (read.id(), read.data()),
            (0x603, &[0x40, 0x7D, 0x60, 0x02, 0, 0, 0, 0][..])
        );
        assert_eq!(
            Message::parse(&CanFrame::new(0x583, &[0x4F, 0x60, 0x60, 0, 8, 0, 0, 0]).unwrap()),
            Ok(Message::SdoUploaded {
                node: n,
                index: 0x6060,
                sub: 0,
                value: 8,
                size: 1
            })
        );
        // A segmented upload (0x41) is not this profile's.
        assert_eq!(
            Message::parse(&CanFrame::new(0x583, &[0x41, 0x60, 0x60, 0, 8, 0, 0, 0]).unwrap()),
            Err(WireError::BadCode(0x41))
        );
        assert_eq!(
            Message::parse(&CanFrame::new(0x000, &[0x07, 1]).unwrap()),
            Err(WireError::BadCode(0x07))
        );
        assert!(CanFrame::new(0x800, &[]).is_err());
        assert!(CanFrame::new(0x100, &[0; 9]).is_err());
        assert!(NodeId::new(0).is_err() && NodeId::new(128).is_err());
    }
}
