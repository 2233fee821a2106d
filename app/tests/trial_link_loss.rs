//! A dead link: the hand-sim process is killed in the middle of a `--link udp` trial. The trial
//! must stop autonomous motion (no command with motion after the link is declared lost), report
//! the link loss, and end with an ordinary failure, never a panic.

use std::io::Read;
use std::net::UdpSocket;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0").expect("a free port").local_addr().expect("bound").port()
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn killing_the_hand_sim_mid_trial_stops_motion_and_reports_link_loss() {
    let bin = env!("CARGO_BIN_EXE_dorsal");
    let (state, command, sim) = (free_port(), free_port(), free_port());
    let ports = [state.to_string(), command.to_string(), sim.to_string()];
    let hand = Command::new(bin)
        .args(["hand-sim", "--state-port", &ports[0], "--command-port", &ports[1], "--sim-port", &ports[2]])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("hand-sim starts");
    let mut hand = Killed(hand);
    // Wait until it sends states, then free the port for the trial.
    {
        let probe = UdpSocket::bind(("127.0.0.1", state)).expect("state port");
        probe.set_read_timeout(Some(Duration::from_secs(10))).expect("timeout");
        let mut buf = [0u8; 64];
        probe.recv_from(&mut buf).expect("the hand-sim sends states");
    }
    let mut trial = Killed(
        Command::new(bin)
            .args(["trial", "--scene", "phase1/06", "--link", "udp", "--json"])
            .args(["--state-port", &ports[0], "--command-port", &ports[1], "--sim-port", &ports[2]])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("trial starts"),
    );
    // Mid-approach: the wrist is turning towards the lying can.
    std::thread::sleep(Duration::from_millis(1800));
    hand.0.kill().expect("kill the hand-sim");
    let _ = hand.0.wait();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = trial.0.try_wait().expect("wait") {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "the trial must end after a link loss");
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stdout = String::new();
    let mut stderr = String::new();
    trial.0.stdout.take().expect("stdout").read_to_string(&mut stdout).expect("read");
    trial.0.stderr.take().expect("stderr").read_to_string(&mut stderr).expect("read");
    assert_eq!(status.code(), Some(1), "an ordinary failure, not a panic (101): {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.contains("hand link lost"), "{stderr}");
    let v: Value = serde_json::from_str(&stdout).expect("the report is still printed");
    assert_eq!(v["success"], false);
    assert_eq!(v["failure"], "hand link lost");
    assert_eq!(v["link_stats"]["lost"], true);
    assert_eq!(v["link_stats"]["moving_while_down"], 0, "no motion commanded after the loss");
    // Mid-trial: the kill comes 1.8 s after the trial process starts, and the trial's clock starts
    // once the process is up, which took up to 1.2 s on a loaded 2-core machine (a clean-clone CI
    // run next to two benchmark processes reported 0.63 s).
    let lost_at = v["link_stats"]["lost_at_s"].as_f64().expect("when");
    assert!(lost_at > 0.2 && lost_at < 4.0, "lost at {lost_at} s");
    let kinds: Vec<&str> =
        v["events"].as_array().expect("events").iter().filter_map(|e| e["kind"].as_str()).collect();
    assert!(kinds.contains(&"link_lost") && kinds.contains(&"aborted_link_lost"), "{kinds:?}");
    assert!(!kinds.contains(&"mode_holding"), "nothing was grasped: {kinds:?}");
}
