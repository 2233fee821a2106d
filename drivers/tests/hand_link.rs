//! The in-process simulated hand behind the `HandLink` trait.

use dorsal_core::hand::VelocityCommand;
use dorsal_core::time::Timestamp;
use dorsal_drivers::hand::{HandLink, SimHand, SimHandLink, SimHandLinkParams, SimHandParams};

fn t(k: u64) -> Timestamp {
    Timestamp::from_ns(k * 10_000_000)
}

fn link() -> SimHandLink {
    let hand = SimHand::new(SimHandParams::default()).expect("default parameters are valid");
    SimHandLink::new(hand, SimHandLinkParams::default()).expect("default parameters are valid")
}

#[test]
fn commands_move_the_hand_and_states_come_back() {
    let mut l = link();
    assert!(l.poll_state().is_none());
    assert!(!l.stats().link_up, "no state yet");
    let close = VelocityCommand { palmar_close: 1.0, ..VelocityCommand::default() };
    let mut apertures = Vec::new();
    for k in 0..30 {
        l.send(&close).unwrap();
        l.advance(t(k));
        if let Some(s) = l.poll_state() {
            apertures.push(s.aperture_mm);
        }
        assert!(l.poll_state().is_none(), "each state is delivered once");
    }
    assert_eq!(apertures.len(), 30);
    assert!(apertures.windows(2).all(|w| w[1] <= w[0]));
    assert!(apertures[29] < 80.0, "aperture {}", apertures[29]);
    let s = l.stats();
    assert_eq!((s.sent, s.packets_received, s.malformed), (30, 30, 0));
    assert!(s.link_up);
    assert_eq!(s.last_state_age_secs, Some(0.0));
    // Advancing to the same time makes no new state.
    l.advance(t(29));
    assert!(l.poll_state().is_none());
}

#[test]
fn a_cut_link_goes_down_the_hand_stops_and_both_recover() {
    let mut l = link();
    let close = VelocityCommand { palmar_close: 0.5, ..VelocityCommand::default() };
    for k in 0..10 {
        l.send(&close).unwrap();
        l.advance(t(k));
    }
    assert!(l.stats().link_up);
    l.set_link_cut(true);
    for k in 10..40 {
        l.send(&close).unwrap();
        l.advance(t(k));
        let s = l.stats();
        let age = s.last_state_age_secs.unwrap();
        assert_eq!(s.link_up, age <= 0.1, "tick {k}: age {age}");
        assert!(l.poll_state().is_none());
    }
    assert!(!l.stats().link_up);
    assert!(l.hand().watchdog_tripped(), "commands were lost, the watchdog stopped the hand");
    let parked = l.hand().truth().main_drive_raw;
    l.reconnect().unwrap();
    assert!(!l.stats().link_up, "reconnect does not mend a cut radio");
    l.set_link_cut(false);
    l.send(&close).unwrap();
    l.advance(t(40));
    assert!(l.poll_state().is_some());
    assert!(l.stats().link_up);
    assert_eq!(l.stats().reconnects, 1);
    for k in 41..50 {
        l.send(&close).unwrap();
        l.advance(t(k));
    }
    assert!(l.hand().truth().main_drive_raw < parked, "moves again");
}
