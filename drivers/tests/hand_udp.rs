//! The UDP bridge link against the simulated hand server, over loopback, in real time. Every
//! test picks its own free ports (bind to port 0), so the tests run in parallel.

#![allow(
    clippy::float_cmp,
    reason = "drives stop exactly at their ends and targets: exactness is under test"
)]

use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::sleep;
use std::time::{Duration, Instant};

use dorsal_core::hand::{GraspType, HandState, VelocityCommand};
use dorsal_core::time::MonotonicClock;
use dorsal_drivers::hand::wire::{HandCommand, PositionCommand};
use dorsal_drivers::hand::{
    HandLink, HandSimServer, HandSimServerConfig, UdpBridgeConfig, UdpBridgeLink, run_hand_sim_server,
};

fn server(state_port: u16, command_port: u16) -> HandSimServer {
    HandSimServer::start(HandSimServerConfig { state_port, command_port, ..HandSimServerConfig::default() })
        .expect("the server starts")
}

/// A server and a link wired to each other on free loopback ports.
fn pair(auto_reconnect_secs: Option<f64>) -> (HandSimServer, UdpBridgeLink) {
    let socket = UdpSocket::bind("127.0.0.1:0").expect("a free loopback port");
    let state_port = socket.local_addr().expect("bound").port();
    let srv = server(state_port, 0);
    let config = UdpBridgeConfig {
        command_port: srv.command_port(),
        auto_reconnect_secs,
        ..UdpBridgeConfig::default()
    };
    let link =
        UdpBridgeLink::with_socket(config, socket, Arc::new(MonotonicClock::new())).expect("the link opens");
    (srv, link)
}

/// Polls every 5 ms until `done` holds or `secs` pass; returns the newest state seen.
fn poll_until(
    link: &mut UdpBridgeLink,
    secs: f64,
    mut done: impl FnMut(&UdpBridgeLink, Option<&HandState>) -> bool,
) -> Option<HandState> {
    let start = Instant::now();
    let mut newest = None;
    while start.elapsed().as_secs_f64() < secs {
        if let Some(s) = link.poll_state() {
            newest = Some(s);
        }
        if done(link, newest.as_ref()) {
            return newest;
        }
        sleep(Duration::from_millis(5));
    }
    newest
}

#[test]
fn commands_round_trip_through_the_server_and_move_the_hand() {
    let (srv, mut link) = pair(None);
    let first = poll_until(&mut link, 1.0, |l, _| l.stats().link_up).expect("states arrive");
    assert_eq!(first.main_drive_raw, 255, "starts palmar open");
    assert_eq!(first.grasp_type, GraspType::Palmar);
    assert!(first.emg_counts[0] > 0 && first.emg_counts[0] < 60, "resting EMG {:?}", first.emg_counts);

    let close = VelocityCommand { palmar_close: 1.0, pronation: 1.0, ..VelocityCommand::default() };
    let start = Instant::now();
    let mut newest = first;
    while start.elapsed() < Duration::from_millis(200) {
        link.send(&close).unwrap();
        if let Some(s) = link.poll_state() {
            newest = s;
        }
        sleep(Duration::from_millis(10));
    }
    link.send(&VelocityCommand::default()).unwrap();
    let s = poll_until(&mut link, 0.3, |_, _| false).unwrap_or(newest);
    assert!(s.main_drive_raw < 235, "closed to raw {}", s.main_drive_raw);
    assert!(s.aperture_mm < 100.0);
    assert!(s.wrist_rad > 0.2, "pronated to {} rad", s.wrist_rad);
    let st = srv.stats();
    assert!(st.commands_received >= 10, "{st:?}");
    assert_eq!(st.malformed, 0);
    let ls = link.stats();
    assert!(ls.sent >= 10 && ls.packets_received >= 30 && ls.malformed == 0, "{ls:?}");

    // A position command goes through too.
    let p = PositionCommand {
        grasp_type: GraspType::Palmar,
        closure_percent: 0,
        pronation_percent: 0,
        flexion_percent: 0,
    };
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(150) {
        link.send_command(&HandCommand::Position(p)).unwrap();
        sleep(Duration::from_millis(10));
    }
    let truth = srv.truth().unwrap();
    assert!(truth.main_drive_raw > f32::from(s.main_drive_raw), "opens towards the position target");
    srv.stop().unwrap();
}

#[test]
fn malformed_states_are_counted_and_dropped() {
    let (srv, mut link) = pair(None);
    poll_until(&mut link, 1.0, |l, _| l.stats().link_up).expect("states arrive");
    let before = link.stats().packets_received;
    let intruder = UdpSocket::bind("127.0.0.1:0").unwrap();
    let to = ("127.0.0.1", link.local_state_port());
    let mut bad_grasp = [0u8; 35];
    bad_grasp[5] = 7;
    let mut bad_emg = [0u8; 35];
    bad_emg[15..17].copy_from_slice(&900u16.to_le_bytes());
    for junk in [&[1u8, 2, 3][..], &bad_grasp[..], &bad_emg[..], &[0u8; 100][..], &[][..]] {
        intruder.send_to(junk, to).unwrap();
    }
    let s =
        poll_until(&mut link, 0.5, |l, _| l.stats().malformed >= 5 && l.stats().packets_received > before);
    let st = link.stats();
    assert_eq!(st.malformed, 5, "{st:?}");
    assert!(st.link_up);
    assert!(st.packets_received > before);
    assert_eq!(s.map(|s| s.grasp_type), Some(GraspType::Palmar), "garbage never becomes a state");
    srv.stop().unwrap();
}

#[test]
fn malformed_commands_are_counted_and_never_acted_on() {
    let (srv, mut link) = pair(None);
    poll_until(&mut link, 1.0, |l, _| l.stats().link_up).expect("states arrive");
    let intruder = UdpSocket::bind("127.0.0.1:0").unwrap();
    let to = ("127.0.0.1", srv.command_port());
    let junk: [&[u8]; 5] = [
        &[1, 255, 255],                    // velocity, too short
        &[1, 255, 0, 0, 0, 0, 0, 0, 0, 0], // velocity, too long
        &[9, 255, 0, 0, 0, 0, 0, 0, 0],    // unknown id
        &[2, 0, 101, 0, 0],                // closure out of range
        &[2, 5, 100, 0, 0],                // no such grip
    ];
    for _ in 0..4 {
        for j in junk {
            intruder.send_to(j, to).unwrap();
        }
        sleep(Duration::from_millis(20));
    }
    sleep(Duration::from_millis(100));
    let st = srv.stats();
    assert_eq!((st.malformed, st.commands_received), (20, 0), "{st:?}");
    let truth = srv.truth().unwrap();
    assert_eq!(truth.main_drive_raw, 255.0, "the hand never moved");
    assert_eq!(truth.wrist_rad, 0.0);
    srv.stop().unwrap();
}

#[test]
fn the_server_hand_stops_100_ms_after_the_last_command() {
    let (srv, mut link) = pair(None);
    poll_until(&mut link, 1.0, |l, _| l.stats().link_up).expect("states arrive");
    let slow_close = VelocityCommand { palmar_close: 0.3, ..VelocityCommand::default() };
    link.send(&slow_close).unwrap();
    sleep(Duration::from_millis(350));
    let a = srv.truth().unwrap();
    sleep(Duration::from_millis(200));
    let b = srv.truth().unwrap();
    assert!(a.watchdog_tripped && b.watchdog_tripped);
    assert_eq!(a.main_drive_raw, b.main_drive_raw, "stopped");
    // About 0.1 s at 77 raw/s: a few counts, not the 27 of 350 ms.
    let travelled = 255.0 - b.main_drive_raw;
    assert!(travelled > 2.0 && travelled < 14.0, "travelled {travelled} raw");
    srv.stop().unwrap();
}

#[test]
fn link_loss_is_detected_after_100_ms_and_recovers() {
    let (srv, mut link) = pair(None);
    poll_until(&mut link, 1.0, |l, _| l.stats().link_up).expect("states arrive");
    let command_port = srv.command_port();
    let state_port = link.local_state_port();
    srv.stop().unwrap();
    let lost = Instant::now();
    poll_until(&mut link, 1.0, |l, _| !l.stats().link_up);
    let st = link.stats();
    assert!(!st.link_up);
    let age = st.last_state_age_secs.unwrap();
    assert!(age > 0.1, "age {age}");
    assert!(lost.elapsed() >= Duration::from_millis(50), "not down long before the timeout");
    // Sending while the bridge is gone is not an error (UDP), and does not kill the link.
    link.send(&VelocityCommand::default()).unwrap();
    let srv = server(state_port, command_port);
    poll_until(&mut link, 1.0, |l, _| l.stats().link_up).expect("states arrive again");
    assert!(link.stats().link_up);

    // Re-binding keeps the port and the stream.
    link.reconnect().unwrap();
    assert_eq!(link.local_state_port(), state_port);
    let before = link.stats().packets_received;
    poll_until(&mut link, 1.0, |l, _| l.stats().packets_received > before + 3);
    let st = link.stats();
    assert!(st.link_up && st.reconnects == 1, "{st:?}");
    srv.stop().unwrap();
}

#[test]
fn a_stalled_receiver_is_not_a_link_loss() {
    let (srv, mut link) = pair(Some(0.2));
    poll_until(&mut link, 1.0, |l, _| l.stats().link_up).expect("states arrive");
    let reconnects = link.stats().reconnects;
    // The control thread stops polling for three link timeouts while the hand keeps sending:
    // up as of the last poll, and the states queued in the meantime are there at the next one.
    sleep(Duration::from_millis(300));
    assert!(link.stats().link_up, "nobody looked, so nothing was lost");
    assert!(link.stats().last_state_age_secs.is_some_and(|a| a > 0.25), "the age still grows");
    assert!(link.poll_state().is_some(), "the queued states");
    let st = link.stats();
    assert!(st.link_up && st.last_state_age_secs.is_some_and(|a| a < 0.05), "{st:?}");
    assert_eq!(st.reconnects, reconnects, "no re-bind over a stall: it would throw the queue away");
    assert!(st.max_state_gap_secs.is_some_and(|g| g > 0.25), "the stall shows as the longest gap: {st:?}");
    srv.stop().unwrap();
}

#[test]
fn a_down_link_re_binds_by_itself() {
    let (srv, mut link) = pair(Some(0.2));
    poll_until(&mut link, 1.0, |l, _| l.stats().link_up).expect("states arrive");
    drop(srv);
    poll_until(&mut link, 1.0, |l, _| l.stats().reconnects >= 2);
    let st = link.stats();
    assert!(st.reconnects >= 2, "{st:?}");
    assert!(!st.link_up);
    assert!(link.is_connected());
}

#[test]
fn run_hand_sim_server_serves_until_stopped() {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let state_port = socket.local_addr().unwrap().port();
    socket.set_read_timeout(Some(Duration::from_secs(1))).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let config = HandSimServerConfig { state_port, command_port: 0, ..HandSimServerConfig::default() };
    let thread = {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || run_hand_sim_server(config, stop))
    };
    let mut buf = [0u8; 64];
    let start = Instant::now();
    let mut n = 0;
    while start.elapsed() < Duration::from_millis(300) {
        let (len, _) = socket.recv_from(&mut buf).unwrap();
        assert_eq!(len, 35);
        n += 1;
    }
    // 100 Hz: about 30 states in 300 ms (the loaded 2-core machine may lose a few).
    assert!((15..=40).contains(&n), "{n} states in 300 ms");
    stop.store(true, Ordering::Release);
    thread.join().unwrap().unwrap();
    // Bad configuration is refused before any thread starts.
    let bad = HandSimServerConfig { rate_hz: 0.0, state_port, ..HandSimServerConfig::default() };
    assert!(run_hand_sim_server(bad, Arc::new(AtomicBool::new(false))).is_err());
}
