//! The CAN bus as the adapter's cycle sees it: send a frame, take the frames that arrived.
//! [`SocketCanPort`] is a SocketCAN raw socket (the robot, vcan); [`MemoryPort`] a pair of
//! in-process ends, for tests against simulated drives where the kernel has no CAN.

use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};

use gpmp_core::canopen::wire::CanFrame;

/// One thing taken off the bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Received {
    /// A classic data frame with an 11-bit id.
    Frame(CanFrame),
    /// Something this profile never uses: an extended id, a remote frame, an error frame, a
    /// CAN FD frame. Counted, never acted on.
    Foreign(&'static str),
}

/// A CAN interface.
pub trait CanPort: Send {
    /// Queues one frame for the bus.
    fn send(&mut self, f: &CanFrame) -> io::Result<()>;
    /// The next frame that arrived, without waiting; `None` when there is none.
    fn recv(&mut self) -> io::Result<Option<Received>>;
}

/// A SocketCAN raw socket, non-blocking.
pub struct SocketCanPort {
    socket: socketcan::CanSocket,
}

impl SocketCanPort {
    /// Opens interface `name` (`can0`, `vcan0`).
    pub fn open(name: &str) -> io::Result<Self> {
        use socketcan::{Socket, SocketOptions};
        let socket = socketcan::CanSocket::open(name)
            .map_err(|e| io::Error::new(e.kind(), format!("CAN interface '{name}': {e}")))?;
        socket.set_nonblocking(true)?;
        // Error frames are reported (and counted), not hidden.
        socket.set_error_filter_accept_all()?;
        Ok(Self { socket })
    }

    /// Opens interface `name` to send only: the socket takes in no frame (without the filter
    /// an unread socket is handed a copy of every frame on the bus and drops them once its
    /// buffer is full).
    pub fn open_send_only(name: &str) -> io::Result<Self> {
        use socketcan::SocketOptions;
        let port = Self::open(name)?;
        port.socket.set_filter_drop_all()?;
        port.socket.set_error_filter_drop_all()?;
        Ok(port)
    }
}

impl CanPort for SocketCanPort {
    fn send(&mut self, f: &CanFrame) -> io::Result<()> {
        use socketcan::{EmbeddedFrame, Socket, StandardId};
        let id = StandardId::new(f.id())
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "id beyond 11 bits"))?;
        let frame = socketcan::CanFrame::new(id, f.data())
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "frame"))?;
        self.socket.write_frame(&frame)
    }

    fn recv(&mut self) -> io::Result<Option<Received>> {
        use socketcan::{EmbeddedFrame, Id, Socket};
        match self.socket.read_frame() {
            Ok(socketcan::CanFrame::Data(d)) => Ok(Some(match d.id() {
                Id::Standard(s) => match CanFrame::new(s.as_raw(), d.data()) {
                    Ok(f) => Received::Frame(f),
                    Err(_) => Received::Foreign("unusable data frame"),
                },
                Id::Extended(_) => Received::Foreign("extended id"),
            })),
            Ok(socketcan::CanFrame::Remote(_)) => Ok(Some(Received::Foreign("remote frame"))),
            Ok(socketcan::CanFrame::Error(_)) => Ok(Some(Received::Foreign("error frame"))),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(None),
            Err(e) => Err(e),
        }
    }
}

/// An in-process CAN bus: every frame one port sends reaches every other port attached, as
/// on a real bus; ports attach and detach at any time (an adapter restarted on the same
/// drives). Sending takes no lock shared with other ports (each keeps its own list of peers,
/// refreshed when a port attaches or leaves), so a real-time sender is never held up by
/// another port's thread.
#[derive(Clone, Default)]
pub struct MemoryBus {
    ports: Arc<Mutex<Vec<Attached>>>,
    generation: Arc<AtomicU64>,
    next: Arc<AtomicU64>,
}

impl MemoryBus {
    /// An empty bus.
    pub fn new() -> Self {
        Self::default()
    }

    /// A new port on the bus.
    pub fn port(&self) -> MemoryPort {
        let (tx, rx) = mpsc::channel();
        let id = self.next.fetch_add(1, Ordering::SeqCst) + 1;
        self.ports
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push((id, tx));
        self.generation.fetch_add(1, Ordering::SeqCst);
        MemoryPort {
            id,
            bus: self.clone(),
            rx,
            peers: Vec::new(),
            seen: u64::MAX,
        }
    }
}

/// A port's id and the sender of its receive queue.
type Attached = (u64, mpsc::Sender<Received>);

/// One port of a [`MemoryBus`].
pub struct MemoryPort {
    id: u64,
    bus: MemoryBus,
    rx: mpsc::Receiver<Received>,
    peers: Vec<mpsc::Sender<Received>>,
    seen: u64,
}

impl MemoryPort {
    /// Two ports on a bus of their own.
    pub fn pair() -> (MemoryPort, MemoryPort) {
        let bus = MemoryBus::new();
        (bus.port(), bus.port())
    }

    /// Puts something on the bus that is not a frame of this profile (tests).
    pub fn send_foreign(&mut self, what: &'static str) -> io::Result<()> {
        self.broadcast(Received::Foreign(what));
        Ok(())
    }

    fn broadcast(&mut self, r: Received) {
        let g = self.bus.generation.load(Ordering::SeqCst);
        if g != self.seen {
            let ports = self.bus.ports.lock().unwrap_or_else(|p| p.into_inner());
            self.peers = ports
                .iter()
                .filter(|(id, _)| *id != self.id)
                .map(|(_, tx)| tx.clone())
                .collect();
            self.seen = g;
        }
        for p in &self.peers {
            // A peer that has left is dropped at the next refresh.
            let _ = p.send(r);
        }
    }
}

impl CanPort for MemoryPort {
    fn send(&mut self, f: &CanFrame) -> io::Result<()> {
        self.broadcast(Received::Frame(*f));
        Ok(())
    }

    fn recv(&mut self) -> io::Result<Option<Received>> {
        match self.rx.try_recv() {
            Ok(r) => Ok(Some(r)),
            // The bus holds a sender while the port is attached.
            Err(_) => Ok(None),
        }
    }
}

impl Drop for MemoryPort {
    fn drop(&mut self) {
        let id = self.id;
        self.bus
            .ports
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .retain(|(i, _)| *i != id);
        self.bus.generation.fetch_add(1, Ordering::SeqCst);
    }
}
