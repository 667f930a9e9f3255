//! Depth frames over iceoryx2 shared memory: the wire contract between a camera driver and the
//! adapter, the checks a frame must pass before anything acts on it, and the two ends.
//!
//! The service is publish-subscribe with a user header [`DepthFrameHeader`] (type name
//! [`HEADER_TYPE_NAME`]) and a payload slice of `u16` depth values (row-major, `width ×
//! height`, `depth_scale` metres per unit, 0 = no return). A driver in C, C++ or Python
//! publishes it with iceoryx2's own bindings by declaring the same `#[repr(C)]` header under
//! the same type name. The adapter reads the depth in place from shared memory: a
//! [`Frame`] borrows the received sample.
#![allow(unsafe_code)] // `#[derive(ZeroCopySend)]` expands to an `unsafe impl`.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use gpmp_core::belief::camera::Intrinsics;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

/// The service the camera driver publishes on (the config may name another).
pub const SERVICE_NAME: &str = "gpmp/camera/depth";
/// The iceoryx2 type name of the header; drivers in other languages declare it too.
pub const HEADER_TYPE_NAME: &str = "gpmp::DepthFrameHeader";
/// The header layout this adapter reads.
pub const LAYOUT_VERSION: u32 = 1;
/// The largest frame the service carries (pixels): 1280 × 1024.
pub const MAX_PIXELS: usize = 1280 * 1024;

/// The header in front of every depth frame: 48 bytes, 8-aligned, no padding.
///
/// | offset | field | type |
/// |---|---|---|
/// | 0 | `frame_id` | u64, +1 per frame from a publisher's first |
/// | 8 | `stamp_ns` | u64, capture time, ns since the Unix epoch (CLOCK_REALTIME) |
/// | 16 | `layout_version` | u32 = 1 |
/// | 20 | `width` | u32, pixels |
/// | 24 | `height` | u32, pixels |
/// | 28 | `depth_scale` | f32, metres per depth unit (0.001: millimetres) |
/// | 32 | `fx` `fy` `cx` `cy` | 4 × f32, pixels (ROS camera_info K) |
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("gpmp::DepthFrameHeader")]
pub struct DepthFrameHeader {
    /// Frame counter of the publisher.
    pub frame_id: u64,
    /// Capture time (ns since the Unix epoch).
    pub stamp_ns: u64,
    /// [`LAYOUT_VERSION`].
    pub layout_version: u32,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Metres per depth unit.
    pub depth_scale: f32,
    /// Focal length x (px).
    pub fx: f32,
    /// Focal length y (px).
    pub fy: f32,
    /// Principal point x (px).
    pub cx: f32,
    /// Principal point y (px).
    pub cy: f32,
}

const _: () = assert!(core::mem::size_of::<DepthFrameHeader>() == 48);

impl DepthFrameHeader {
    /// A header for a frame of camera `k`.
    pub fn new(frame_id: u64, stamp_ns: u64, k: &Intrinsics, depth_scale: f32) -> Self {
        Self {
            frame_id,
            stamp_ns,
            layout_version: LAYOUT_VERSION,
            width: k.width as u32,
            height: k.height as u32,
            depth_scale,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
        }
    }
}

/// Now, in the header's clock (ns since the Unix epoch).
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Why a frame is not acted on.
#[derive(Clone, Debug, PartialEq)]
pub enum Reject {
    /// A header layout this adapter does not read.
    Layout(u32),
    /// The payload does not hold width × height values.
    Size {
        /// width × height.
        expected: usize,
        /// Values in the payload.
        got: usize,
    },
    /// The frame's size or intrinsics are not the configured camera's.
    Intrinsics(String),
    /// The depth scale is not a positive number.
    DepthScale(f32),
    /// The frame id is not after the last frame's.
    Repeated {
        /// This frame's id.
        id: u64,
        /// The last accepted id.
        last: u64,
    },
    /// Older than the age bound, or from the future.
    Stale {
        /// Age (ms; negative: from the future).
        age_ms: f64,
    },
}

impl std::fmt::Display for Reject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Reject::Layout(v) => {
                write!(f, "header layout {v}, this adapter reads {LAYOUT_VERSION}")
            }
            Reject::Size { expected, got } => {
                write!(f, "payload of {got} values for a {expected}-pixel frame")
            }
            Reject::Intrinsics(s) => write!(f, "not the configured camera: {s}"),
            Reject::DepthScale(s) => write!(f, "depth scale {s} is not a positive number"),
            Reject::Repeated { id, last } => {
                write!(f, "frame id {id} is not after the last frame's ({last})")
            }
            Reject::Stale { age_ms } => write!(f, "frame is {age_ms:.0} ms old"),
        }
    }
}

/// Whether a frame may be acted on: its layout, size and camera are the configured ones, its
/// id follows the last accepted (`last_id`) and it is at most `max_age` old (and not more than
/// that bound ahead of this clock).
pub fn check_frame(
    h: &DepthFrameHeader,
    values: usize,
    camera: &Intrinsics,
    last_id: Option<u64>,
    now_ns: u64,
    max_age: Duration,
) -> Result<(), Reject> {
    if h.layout_version != LAYOUT_VERSION {
        return Err(Reject::Layout(h.layout_version));
    }
    let expected = h.width as usize * h.height as usize;
    if values != expected {
        return Err(Reject::Size {
            expected,
            got: values,
        });
    }
    if h.width != camera.width as u32 || h.height != camera.height as u32 {
        return Err(Reject::Intrinsics(format!(
            "{} × {} pixels, configured {} × {}",
            h.width, h.height, camera.width, camera.height
        )));
    }
    let close = |a: f32, b: f32| a.is_finite() && (a - b).abs() <= 1e-3 * b.abs().max(1.0);
    for (name, got, want) in [
        ("fx", h.fx, camera.fx),
        ("fy", h.fy, camera.fy),
        ("cx", h.cx, camera.cx),
        ("cy", h.cy, camera.cy),
    ] {
        if !close(got, want) {
            return Err(Reject::Intrinsics(format!(
                "{name} = {got}, configured {want}"
            )));
        }
    }
    if !(h.depth_scale.is_finite() && h.depth_scale > 0.0) {
        return Err(Reject::DepthScale(h.depth_scale));
    }
    if let Some(last) = last_id {
        if h.frame_id <= last {
            return Err(Reject::Repeated {
                id: h.frame_id,
                last,
            });
        }
    }
    let age_ms = (now_ns as f64 - h.stamp_ns as f64) / 1e6;
    if age_ms.abs() > max_age.as_secs_f64() * 1e3 {
        return Err(Reject::Stale { age_ms });
    }
    Ok(())
}

/// A received sample: the header and the depth, in shared memory.
pub type FrameSample = Sample<ipc::Service, [u16], DepthFrameHeader>;

/// The service's port factory.
type FrameService = iceoryx2::service::port_factory::publish_subscribe::PortFactory<
    ipc::Service,
    [u16],
    DepthFrameHeader,
>;

/// An accepted frame, borrowed in place from shared memory.
pub struct Frame {
    sample: FrameSample,
}

impl Frame {
    /// The header.
    pub fn header(&self) -> &DepthFrameHeader {
        self.sample.user_header()
    }

    /// The depth values, row-major (in shared memory, not copied).
    pub fn depth(&self) -> &[u16] {
        self.sample.payload()
    }
}

/// What one poll of the camera gave.
pub enum Polled {
    /// The newest frame, checked.
    Frame(Frame),
    /// Nothing new.
    Nothing,
    /// Not connected to a publisher, for this reason (logged once per change).
    Waiting(String),
}

/// Counters of the camera link.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameCounters {
    /// Frames accepted.
    pub accepted: u64,
    /// Frames rejected by [`check_frame`].
    pub rejected: u64,
    /// Frames dropped because a newer one was already there, or too old while none was
    /// wanted ([`CameraLink::drain`]).
    pub superseded: u64,
    /// Publisher restarts seen.
    pub restarts: u64,
}

/// The adapter's end: opens the service when it exists (retrying while it does not, or is of
/// another type), checks every frame and keeps only the newest.
pub struct CameraLink {
    node: Node<ipc::Service>,
    service_name: String,
    service: Option<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<
            ipc::Service,
            [u16],
            DepthFrameHeader,
        >,
    >,
    subscriber: Option<Subscriber<ipc::Service, [u16], DepthFrameHeader>>,
    camera: Intrinsics,
    max_age: Duration,
    last_id: Option<u64>,
    last_origin: Option<String>,
    /// Counters.
    pub counters: FrameCounters,
}

/// The service as both ends open it (the QoS a driver must match).
fn service_builder(node: &Node<ipc::Service>, name: &str) -> Result<FrameService, String> {
    let name: ServiceName = name
        .try_into()
        .map_err(|e| format!("service name '{name}': {e:?}"))?;
    node.service_builder(&name)
        .publish_subscribe::<[u16]>()
        .user_header::<DepthFrameHeader>()
        .subscriber_max_buffer_size(2)
        .subscriber_max_borrowed_samples(4)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| format!("{e:?}"))
}

impl CameraLink {
    /// The link to `service`, for frames of camera `camera` at most `max_age` old.
    pub fn new(service: &str, camera: Intrinsics, max_age: Duration) -> Result<Self, String> {
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| format!("iceoryx2 node: {e:?}"))?;
        let mut link = Self {
            node,
            service_name: service.into(),
            service: None,
            subscriber: None,
            camera,
            max_age,
            last_id: None,
            last_origin: None,
            counters: FrameCounters::default(),
        };
        // Subscribe now if the service can be opened, so no frame published from here on is
        // missed; else every poll tries again.
        let _ = link.connect();
        Ok(link)
    }

    fn connect(&mut self) -> Result<(), String> {
        if self.subscriber.is_some() {
            return Ok(());
        }
        let service = service_builder(&self.node, &self.service_name).map_err(|e| {
            format!(
                "cannot open service '{}' as [u16] frames with header '{HEADER_TYPE_NAME}': {e}",
                self.service_name
            )
        })?;
        let sub = service
            .subscriber_builder()
            .create()
            .map_err(|e| format!("subscriber: {e:?}"))?;
        self.subscriber = Some(sub);
        self.service = Some(service);
        Ok(())
    }

    /// The newest checked frame since the last poll, if any. Every older frame is dropped;
    /// every frame that fails [`check_frame`] is counted and its reason returned in `rejects`.
    pub fn poll(&mut self, rejects: &mut Vec<Reject>) -> Polled {
        self.receive(rejects, true)
    }

    /// Takes every frame waiting, while none is wanted (the arm moves): as [`CameraLink::poll`],
    /// but a frame that is only too old is dropped as superseded, not rejected — no frame
    /// taken now would be used, however fresh.
    pub fn drain(&mut self, rejects: &mut Vec<Reject>) -> Polled {
        self.receive(rejects, false)
    }

    fn receive(&mut self, rejects: &mut Vec<Reject>, stale_rejected: bool) -> Polled {
        if let Err(e) = self.connect() {
            return Polled::Waiting(e);
        }
        let publishers = self
            .service
            .as_ref()
            .map_or(0, |s| s.dynamic_config().number_of_publishers());
        let mut newest: Option<FrameSample> = None;
        while let Some(sub) = self.subscriber.as_ref() {
            match sub.receive() {
                Ok(Some(s)) => {
                    let origin = format!("{:?}", s.origin());
                    if self.last_origin.as_deref() != Some(origin.as_str()) {
                        if self.last_origin.is_some() {
                            // A new publisher (a restarted driver) counts its frames anew.
                            self.counters.restarts += 1;
                            self.last_id = None;
                        }
                        self.last_origin = Some(origin);
                    }
                    let h = *s.user_header();
                    match check_frame(
                        &h,
                        s.payload().len(),
                        &self.camera,
                        self.last_id,
                        now_ns(),
                        self.max_age,
                    ) {
                        Ok(()) => {
                            self.last_id = Some(h.frame_id);
                            if newest.replace(s).is_some() {
                                self.counters.superseded += 1;
                            }
                        }
                        Err(Reject::Stale { .. }) if !stale_rejected => {
                            self.counters.superseded += 1;
                        }
                        Err(r) => {
                            self.counters.rejected += 1;
                            rejects.push(r);
                        }
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    // The connection broke: reopen on the next poll.
                    self.subscriber = None;
                    self.service = None;
                    return Polled::Waiting(format!("receive: {e:?}"));
                }
            }
        }
        match newest {
            Some(sample) => {
                self.counters.accepted += 1;
                Polled::Frame(Frame { sample })
            }
            None if publishers == 0 => Polled::Waiting(format!(
                "no camera driver publishes on '{}'",
                self.service_name
            )),
            None => Polled::Nothing,
        }
    }
}

/// A camera driver's end (hil's camera, tests, benches): publishes frames of one camera.
pub struct FramePublisher {
    _node: Node<ipc::Service>,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, [u16], DepthFrameHeader>,
    next_id: u64,
}

impl FramePublisher {
    /// A publisher on `service` for frames of up to `max_pixels` values.
    pub fn new(service: &str, max_pixels: usize) -> Result<Self, String> {
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| format!("iceoryx2 node: {e:?}"))?;
        let svc = service_builder(&node, service)?;
        let publisher = svc
            .publisher_builder()
            .initial_max_slice_len(max_pixels.min(MAX_PIXELS))
            .max_loaned_samples(2)
            .create()
            .map_err(|e| format!("publisher: {e:?}"))?;
        Ok(Self {
            _node: node,
            publisher,
            next_id: 1,
        })
    }

    /// Publishes `depth` under `header` (its frame id replaced by this publisher's next one
    /// unless `keep_id`).
    pub fn publish(
        &mut self,
        mut header: DepthFrameHeader,
        depth: &[u16],
        keep_id: bool,
    ) -> Result<u64, String> {
        if !keep_id {
            header.frame_id = self.next_id;
        }
        self.next_id = header.frame_id + 1;
        let mut sample = self
            .publisher
            .loan_slice_uninit(depth.len())
            .map_err(|e| format!("loan: {e:?}"))?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_slice(depth);
        sample.send().map_err(|e| format!("send: {e:?}"))?;
        Ok(header.frame_id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k() -> Intrinsics {
        gpmp_core::scenes::tabletop::depth_intrinsics()
    }

    #[test]
    fn the_header_layout_is_the_documented_one() {
        let h = DepthFrameHeader::new(7, 9, &k(), 0.001);
        let base = &h as *const _ as usize;
        assert_eq!(&h.frame_id as *const _ as usize - base, 0);
        assert_eq!(&h.stamp_ns as *const _ as usize - base, 8);
        assert_eq!(&h.layout_version as *const _ as usize - base, 16);
        assert_eq!(&h.width as *const _ as usize - base, 20);
        assert_eq!(&h.height as *const _ as usize - base, 24);
        assert_eq!(&h.depth_scale as *const _ as usize - base, 28);
        assert_eq!(&h.cy as *const _ as usize - base, 44);
        assert_eq!(core::mem::align_of::<DepthFrameHeader>(), 8);
        assert_eq!(
            unsafe { <DepthFrameHeader as ZeroCopySend>::type_name() },
            HEADER_TYPE_NAME
        );
    }

    #[test]
    fn every_bad_header_is_refused_with_its_reason() {
        let now = 1_000_000_000_000;
        let age = Duration::from_millis(500);
        let good = DepthFrameHeader::new(5, now - 1_000_000, &k(), 0.001);
        let n = 640 * 480;
        assert_eq!(check_frame(&good, n, &k(), Some(4), now, age), Ok(()));
        type Case = (DepthFrameHeader, usize, Option<u64>, fn(&Reject) -> bool);
        let cases: [Case; 8] = [
            (good, n - 1, None, |r| matches!(r, Reject::Size { .. })),
            (
                DepthFrameHeader {
                    layout_version: 2,
                    ..good
                },
                n,
                None,
                |r| matches!(r, Reject::Layout(2)),
            ),
            (
                DepthFrameHeader {
                    width: 320,
                    height: 240,
                    ..good
                },
                320 * 240,
                None,
                |r| matches!(r, Reject::Intrinsics(_)),
            ),
            (DepthFrameHeader { fx: 600.0, ..good }, n, None, |r| {
                matches!(r, Reject::Intrinsics(_))
            }),
            (
                DepthFrameHeader {
                    depth_scale: f32::NAN,
                    ..good
                },
                n,
                None,
                |r| matches!(r, Reject::DepthScale(_)),
            ),
            (good, n, Some(5), |r| matches!(r, Reject::Repeated { .. })),
            (
                DepthFrameHeader {
                    stamp_ns: now - 2_000_000_000,
                    ..good
                },
                n,
                None,
                |r| matches!(r, Reject::Stale { .. }),
            ),
            (
                DepthFrameHeader {
                    stamp_ns: now + 2_000_000_000,
                    ..good
                },
                n,
                None,
                |r| matches!(r, Reject::Stale { .. }),
            ),
        ];
        for (i, (h, values, last, is)) in cases.iter().enumerate() {
            let r = check_frame(h, *values, &k(), *last, now, age).unwrap_err();
            assert!(is(&r), "case {i}: {r}");
        }
    }
}
