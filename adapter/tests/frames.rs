//! The camera link over real iceoryx2 shared memory: good frames are read in place, every bad
//! one is rejected with its reason, and a publisher that vanishes, restarts or publishes
//! another type is waited out — the link keeps running throughout.

use std::time::Duration;

use gpmp_adapter::io::frame_ipc::{
    now_ns, CameraLink, DepthFrameHeader, FramePublisher, Polled, Reject,
};
use gpmp_core::belief::camera::Intrinsics;

fn k() -> Intrinsics {
    gpmp_core::scenes::tabletop::depth_intrinsics()
}

fn service(name: &str) -> String {
    format!("gpmp/test/{name}/{}", std::process::id())
}

fn header() -> DepthFrameHeader {
    DepthFrameHeader::new(0, now_ns(), &k(), 0.001)
}

/// Polls until something other than `Nothing` arrives (or 2 s).
fn poll(link: &mut CameraLink, rejects: &mut Vec<Reject>) -> Polled {
    for _ in 0..400 {
        match link.poll(rejects) {
            Polled::Nothing => std::thread::sleep(Duration::from_millis(5)),
            p => return p,
        }
    }
    Polled::Nothing
}

#[test]
fn good_frames_arrive_in_place_and_bad_ones_are_rejected_with_a_reason() {
    let svc = service("bad");
    let mut link = CameraLink::new(&svc, k(), Duration::from_millis(500)).unwrap();
    let mut rejects = Vec::new();
    // No driver yet: waited out with a reason.
    match link.poll(&mut rejects) {
        Polled::Waiting(why) => assert!(why.contains("no camera driver"), "{why}"),
        _ => panic!("expected to wait for a driver"),
    }
    let mut pubr = FramePublisher::new(&svc, 640 * 480).unwrap();
    let depth: Vec<u16> = (0..640 * 480).map(|i| (i % 3000) as u16).collect();
    pubr.publish(header(), &depth, false).unwrap();
    match poll(&mut link, &mut rejects) {
        Polled::Frame(f) => {
            assert_eq!(f.depth(), &depth[..]);
            assert_eq!(f.header().frame_id, 1);
        }
        _ => panic!("a good frame was not delivered"),
    }
    // Wrong size, intrinsics, scale, age; a repeated id.
    let bad: [(DepthFrameHeader, usize, bool); 5] = [
        (header(), 640 * 479, false),
        (
            DepthFrameHeader {
                fx: 500.0,
                ..header()
            },
            640 * 480,
            false,
        ),
        (
            DepthFrameHeader {
                depth_scale: 0.0,
                ..header()
            },
            640 * 480,
            false,
        ),
        (
            DepthFrameHeader {
                stamp_ns: now_ns() - 5_000_000_000,
                ..header()
            },
            640 * 480,
            false,
        ),
        (
            DepthFrameHeader {
                frame_id: 1,
                ..header()
            },
            640 * 480,
            true,
        ),
    ];
    for (h, n, keep_id) in bad {
        pubr.publish(h, &depth[..n], keep_id).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        rejects.clear();
        match link.poll(&mut rejects) {
            Polled::Frame(_) => panic!("a bad frame was delivered: {h:?}, {n} values"),
            _ => assert_eq!(rejects.len(), 1, "{h:?}"),
        }
    }
    assert_eq!(link.counters.rejected, 5);
    assert_eq!(link.counters.accepted, 1);
    // After all that, a good frame still gets through.
    pubr.publish(header(), &depth, false).unwrap();
    assert!(matches!(poll(&mut link, &mut rejects), Polled::Frame(_)));
}

#[test]
fn a_vanished_publisher_is_waited_for_and_a_restarted_one_is_taken_from_its_first_frame() {
    let svc = service("restart");
    let mut link = CameraLink::new(&svc, k(), Duration::from_millis(500)).unwrap();
    let mut rejects = Vec::new();
    let depth = vec![1000u16; 640 * 480];
    {
        let mut p = FramePublisher::new(&svc, 640 * 480).unwrap();
        for _ in 0..3 {
            p.publish(header(), &depth, false).unwrap();
        }
        match poll(&mut link, &mut rejects) {
            // Only the newest is kept.
            Polled::Frame(f) => assert_eq!(f.header().frame_id, 3),
            _ => panic!("no frame"),
        }
        // The older ones were dropped: by the subscriber buffer (2 deep) or by the link.
        assert!(link.counters.superseded >= 1);
    }
    // The driver is gone.
    let mut waited = false;
    for _ in 0..100 {
        if let Polled::Waiting(why) = link.poll(&mut rejects) {
            assert!(why.contains("no camera driver"), "{why}");
            waited = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(waited, "a vanished publisher was not noticed");
    // It restarts and counts from 1 again: taken, not refused as a repeated id.
    let mut p = FramePublisher::new(&svc, 640 * 480).unwrap();
    p.publish(header(), &depth, false).unwrap();
    match poll(&mut link, &mut rejects) {
        Polled::Frame(f) => assert_eq!(f.header().frame_id, 1),
        _ => panic!("the restarted publisher's frame was not taken: {rejects:?}"),
    }
    assert_eq!(link.counters.restarts, 1);
    assert!(rejects.is_empty(), "{rejects:?}");
}

#[test]
fn a_service_of_another_type_is_waited_out_with_its_reason() {
    use iceoryx2::prelude::*;
    let svc = service("type");
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let name: ServiceName = svc.as_str().try_into().unwrap();
    // A driver publishing 8-bit images under the service name.
    let other = node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .open_or_create()
        .unwrap();
    let _p = other.publisher_builder().create().unwrap();
    let mut link = CameraLink::new(&svc, k(), Duration::from_millis(500)).unwrap();
    let mut rejects = Vec::new();
    for _ in 0..3 {
        match link.poll(&mut rejects) {
            Polled::Waiting(why) => assert!(why.contains("gpmp::DepthFrameHeader"), "{why}"),
            _ => panic!("a service of another type was opened"),
        }
    }
}

#[test]
fn frames_drained_while_none_is_wanted_are_dropped_when_old_and_rejected_when_bad() {
    let svc = service("drain");
    let mut link = CameraLink::new(&svc, k(), Duration::from_millis(500)).unwrap();
    let mut pubr = FramePublisher::new(&svc, 640 * 480).unwrap();
    let depth = vec![1000u16; 640 * 480];
    let mut rejects = Vec::new();
    let _ = link.poll(&mut rejects);
    // An old frame while the arm moves: dropped, no rejection.
    let old = DepthFrameHeader {
        stamp_ns: now_ns() - 5_000_000_000,
        ..header()
    };
    pubr.publish(old, &depth, false).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    let _ = link.drain(&mut rejects);
    assert!(rejects.is_empty(), "{rejects:?}");
    assert_eq!(link.counters.rejected, 0);
    assert_eq!(link.counters.superseded, 1);
    // A frame of another camera is still rejected, with its reason.
    let other = DepthFrameHeader {
        fx: 500.0,
        ..header()
    };
    pubr.publish(other, &depth, false).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    let _ = link.drain(&mut rejects);
    assert!(
        matches!(rejects[..], [Reject::Intrinsics(_)]),
        "{rejects:?}"
    );
    // The same old frame when one is wanted: rejected as old.
    rejects.clear();
    pubr.publish(old, &depth, false).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    assert!(!matches!(link.poll(&mut rejects), Polled::Frame(_)));
    assert!(matches!(rejects[..], [Reject::Stale { .. }]), "{rejects:?}");
}
