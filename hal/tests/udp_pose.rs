//! The external pose source over loopback UDP: valid datagrams arrive as odometry;
//! malformed, stale, duplicated and out-of-order ones are refused and counted.

use hal::pose::udp::{Datagram, UdpPoseSource};
use hal::pose::{Pose, PoseReading, PoseSource};
use hal::robot::backends::UdpPoseConfig;
use std::net::UdpSocket;

const NOW: u64 = 1_800_000_000_000_000_000;

fn datagram(sequence: u64, t_ms: f64) -> Datagram {
    // Heading 90° (facing world +y), moving along it at 0.2 m/s, yawing at 0.1 rad/s.
    let h = std::f64::consts::FRAC_PI_2;
    Datagram {
        sequence,
        source_ns: NOW + (t_ms * 1e6) as u64,
        confidence: 3,
        position: [1.0, 2.0 + 0.2 * t_ms / 1000.0, 0.12],
        orientation: [0.0, 0.0, (h / 2.0).sin(), (h / 2.0).cos()],
        velocity: [0.0, 0.2, 0.0],
        angular_velocity: [0.0, 0.0, 0.1],
    }
}

fn body(r: Option<PoseReading>) -> hal::t265::BodyOdometry {
    match r {
        Some(PoseReading {
            pose: Pose::Body(o),
            ..
        }) => o,
        other => panic!("odometry expected, got {other:?}"),
    }
}

#[test]
fn datagrams_become_odometry_and_bad_ones_are_counted_by_reason() {
    let cfg = UdpPoseConfig {
        bind: "127.0.0.1:0".into(),
        max_age_ms: 50.0,
        min_confidence: 1,
        marker: [0.0; 3],
    };
    let mut source = UdpPoseSource::bind(&cfg).unwrap();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    tx.connect(source.local_addr()).unwrap();
    let send = |d: &Datagram| tx.send(&d.encode()).unwrap();
    let settle = || std::thread::sleep(std::time::Duration::from_millis(20));

    send(&datagram(1, 0.0));
    settle();
    let o = body(source.poll(NOW).unwrap());
    assert!(
        (o.head - 0.2).abs() < 1e-12 && o.side.abs() < 1e-12,
        "{o:?}"
    );
    assert!((o.yaw_rate - 0.1).abs() < 1e-12 && o.heading.abs() < 1e-12);
    assert_eq!((o.x, o.y, o.z, o.confidence), (0.0, 0.0, 0.12, 3));

    // Half a second later: 0.1 m along the heading at start, in the odometry frame.
    send(&datagram(2, 500.0));
    settle();
    let o = body(source.poll(NOW + 500_000_000).unwrap());
    assert!((o.x - 0.1).abs() < 1e-9 && o.y.abs() < 1e-9, "{o:?}");

    let at = NOW + 500_000_000;
    send(&datagram(2, 500.0)); // duplicated
    send(&datagram(1, 490.0)); // out of order
    send(&datagram(3, 400.0)); // 100 ms old: stale
    let mut bad = datagram(4, 500.0).encode();
    bad[30..32].copy_from_slice(&[0xFF, 0xFF]); // a NaN in the position
    tx.send(&bad).unwrap();
    tx.send(&bad[..100]).unwrap(); // short
    let lost = Datagram {
        confidence: 0,
        ..datagram(5, 500.0)
    };
    send(&lost);
    settle();
    assert_eq!(source.poll(at).unwrap(), None, "nothing valid arrived");
    let c = source.counters();
    assert_eq!(
        (
            c.accepted,
            c.duplicated,
            c.out_of_order,
            c.stale,
            c.malformed,
            c.low_confidence
        ),
        (2, 1, 1, 1, 2, 1)
    );
    // Several good ones in one tick: the newest is the reading, its age from its source time.
    send(&datagram(6, 510.0));
    send(&datagram(7, 520.0));
    settle();
    let r = source.poll(NOW + 523_000_000).unwrap();
    assert_eq!(r.map(|r| r.age_ns), Some(Some(3_000_000)), "3 ms old");
    let o = body(r);
    assert!((o.x - 0.104).abs() < 1e-9, "{o:?}");
    assert!(
        source.describe().contains("4 datagrams taken, 6 refused"),
        "{}",
        source.describe()
    );
}

#[test]
fn a_marker_off_the_body_origin_is_moved_back_to_it() {
    // The marker 0.1 m ahead of the origin; yawing at 1 rad/s in place: the marker moves
    // sideways at 0.1 m/s, the origin not at all.
    let cfg = UdpPoseConfig {
        bind: "127.0.0.1:0".into(),
        max_age_ms: 50.0,
        min_confidence: 1,
        marker: [0.1, 0.0, 0.0],
    };
    let mut judge = hal::pose::udp::DatagramJudge::new(&cfg);
    let d = Datagram {
        sequence: 1,
        source_ns: NOW,
        confidence: 2,
        position: [0.1, 0.0, 0.1],
        orientation: [0.0, 0.0, 0.0, 1.0],
        velocity: [0.0, 0.1, 0.0],
        angular_velocity: [0.0, 0.0, 1.0],
    };
    let o = body(judge.take(&d.encode(), NOW));
    assert!(o.head.abs() < 1e-12 && o.side.abs() < 1e-12, "{o:?}");
    assert!(o.x.abs() < 1e-12 && (o.z - 0.1).abs() < 1e-12);
}
