//! The tennicam source against its emulator over ZeroMQ (ZMTP) on loopback.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lbic_core::testing::wait_until;
use std::time::{Duration, Instant};

use lbic_hw::tennicam::FrameTransform;
use lbic_hw::tennicam_net::{TennicamSubscriber, VisionEmulator, VisionOptions};

const RATE_HZ: f64 = 180.0;

/// World-frame ball: a line towards -y, no ball detected for 0.2 s <= t < 0.3 s.
fn ball(t: f64) -> Option<[f64; 3]> {
    if (0.2..0.3).contains(&t) {
        None
    } else {
        Some([0.5 + 0.1 * t, 2.5 - 3.0 * t, 1.0 + 0.5 * t])
    }
}

#[test]
fn frames_arrive_once_in_the_world_frame() {
    let transform = FrameTransform {
        rotation_rad: [0.1, -0.2, 0.3],
        translation_m: [0.1058, 3.1864, 0.453],
    };
    let emu = VisionEmulator::spawn(
        Box::new(ball),
        VisionOptions {
            bind: "tcp://127.0.0.1:*".into(),
            rate_hz: RATE_HZ,
            transform,
            duplicate: 0.3,
            seed: 5,
        },
    )
    .unwrap();
    let mut sub = TennicamSubscriber::connect(emu.endpoint(), transform).unwrap();
    let mut last = -1;
    let mut nulls = 0;
    let mut got = 0;
    let mut latencies = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(5) && got < 120 {
        let Some(s) = sub.recv_timeout(Duration::from_millis(500)).unwrap() else {
            continue;
        };
        assert!(s.num > last, "each frame once, in order");
        last = s.num;
        got += 1;
        latencies.push(s.latency_ns as f64 * 1e-6);
        let want = ball(s.num as f64 / RATE_HZ);
        match (s.position_m, want) {
            (Some(p), Some(w)) => {
                for i in 0..3 {
                    assert!(
                        (p[i] - w[i]).abs() < 1e-9,
                        "frame {}: {p:?} vs {w:?}",
                        s.num
                    );
                }
            }
            (None, None) => nulls += 1,
            other => panic!("frame {}: {other:?}", s.num),
        }
    }
    let st = sub.stats();
    let sent = emu.stop();
    assert!(got >= 120, "received {got} new frames");
    assert!(st.duplicates > 10, "{st:?}");
    assert_eq!(st.frames, got as u64);
    assert!(
        nulls > 0 || last < (0.2 * RATE_HZ) as i64,
        "nulls passed on as None"
    );
    latencies.sort_by(f64::total_cmp);
    eprintln!(
        "tennicam over ZeroMQ: {got} frames, {} repeats dropped, {sent} messages sent; latency ms p50 {:.3} p99 {:.3} max {:.3}",
        st.duplicates,
        latencies[latencies.len() / 2],
        latencies[latencies.len() * 99 / 100],
        latencies[latencies.len() - 1]
    );
}

#[test]
fn a_silent_publisher_times_out() {
    let mut sub =
        TennicamSubscriber::connect("tcp://127.0.0.1:1", FrameTransform::identity()).unwrap();
    let t = Instant::now();
    assert!(
        sub.recv_timeout(Duration::from_millis(100))
            .unwrap()
            .is_none()
    );
    assert!(t.elapsed() >= Duration::from_millis(100));
    assert!(TennicamSubscriber::connect("nonsense", FrameTransform::identity()).is_err());
}

#[test]
fn frames_queued_during_a_reset_are_drained_and_left_out_of_the_latency() {
    use lbic_hw::tennicam::Frame;
    use lbic_hw::tennicam_net::{TennicamPublisher, unix_ns};
    let publisher = TennicamPublisher::bind("tcp://127.0.0.1:*").unwrap();
    let mut sub =
        TennicamSubscriber::connect(publisher.endpoint(), FrameTransform::identity()).unwrap();
    let frame = |num: i64, time: i64| Frame {
        num,
        time,
        proc_time: None,
        obs: Some([0.0, 2.5, 1.0]),
    };
    // Frame 0 once the subscription is in place (a publish before it reaches nobody).
    wait_until("the subscription", || {
        publisher.publish(&frame(0, unix_ns())) == 1
    });
    wait_until("frame 0 queued", || sub.queued() == 1);
    let first = sub.recv_timeout(Duration::from_secs(5)).unwrap().unwrap();
    assert_eq!(first.num, 0);
    // A reset: 50 frames queue while nobody reads. Their time stamps are 1 ns after the
    // epoch, so that their latency (56 years) would show in any figure that counted them.
    for k in 1..=50 {
        assert_eq!(publisher.publish(&frame(k, 1)), 1);
    }
    wait_until("50 frames queued", || sub.queued() == 50);
    assert_eq!(sub.drain(), 50);
    assert_eq!(sub.queued(), 0);
    // After the drain: a repeat of a drained id is refused; 30 new frames pass, in order.
    assert_eq!(publisher.publish(&frame(40, unix_ns())), 1);
    for k in 51..=80 {
        assert_eq!(publisher.publish(&frame(k, unix_ns())), 1);
    }
    let mut got = Vec::new();
    while got.len() < 30 {
        let s = sub
            .recv_timeout(Duration::from_secs(5))
            .unwrap()
            .expect("the frames published after the drain");
        got.push(s.num);
    }
    assert_eq!(got, (51..=80).collect::<Vec<_>>());
    let st = sub.stats();
    assert_eq!((st.drains, st.drained), (1, 50));
    assert_eq!(st.out_of_order, 1, "the drained id 40 sent again");
    assert_eq!(st.frames, 31);
    assert_eq!(st.fresh + st.stale, 31);
    assert_eq!(st.latency.samples, st.fresh);
    assert_eq!(st.messages, 1 + 50 + 1 + 30);
    // No drained frame in the figures: none of them is an hour old, let alone 56 years.
    assert!(st.latency.max_ms < 3.6e6, "{st:?}");
    assert!(st.latency.mean_ms < 3.6e6, "{st:?}");
    eprintln!(
        "fresh {} stale {} drained {}; latency ms mean {:.3} p99 {:.3} max {:.3}; queue delay ms max {:.3}",
        st.fresh,
        st.stale,
        st.drained,
        st.latency.mean_ms,
        st.latency.p99_ms,
        st.latency.max_ms,
        st.queue_delay.max_ms
    );
}
