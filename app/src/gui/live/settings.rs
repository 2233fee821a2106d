//! What the workbench user sets and gets back next session: the scene, the hand link, every
//! stage's parameters, the point colouring and the virtual hand's key speeds. Saved with
//! eframe's persistence and to / from JSON files (File menu).

use std::net::{IpAddr, Ipv4Addr};

use serde::{Deserialize, Serialize};

use crate::runtime::trial::TrialParams;
use dorsal_drivers::hand::UdpBridgeConfig;

/// Storage key of the settings in eframe's persistence.
pub const SETTINGS_KEY: &str = "dorsal_live_settings";

/// How the cloud is coloured.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointColoring {
    /// Segmented voxels by LCCP label, the rest of the frame dim grey.
    #[default]
    Segment,
    /// Every point by its depth along the camera's optical axis.
    Depth,
    /// One colour.
    Plain,
}

/// Which hand the loop talks to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkKind {
    /// The simulated Michelangelo in-process.
    #[default]
    Simulated,
    /// The Michelangelo bridge's UDP protocol (`dorsal hand-sim` or the real bridge).
    UdpBridge,
}

impl LinkKind {
    /// Display name.
    pub fn label(self) -> &'static str {
        match self {
            Self::Simulated => "Simulated hand",
            Self::UdpBridge => "UDP bridge",
        }
    }
}

/// The UDP bridge's addresses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct UdpSettings {
    /// The bridge's host (commands go there). Default 127.0.0.1 (facts.md: the bridge runs on
    /// the same PC).
    pub host: String,
    /// Local port the 35-byte states arrive on. Default 8052 (facts.md).
    pub state_port: u16,
    /// The bridge's command port. Default 8051 (facts.md).
    pub command_port: u16,
    /// The `dorsal hand-sim` simulation-control port (object contact and muscles for the
    /// simulated hand); 0 = none (a real hand needs no physics). Default 0.
    pub sim_port: u16,
}

impl Default for UdpSettings {
    fn default() -> Self {
        let d = UdpBridgeConfig::default();
        Self { host: d.host.to_string(), state_port: d.state_port, command_port: d.command_port, sim_port: 0 }
    }
}

impl UdpSettings {
    /// The link configuration, or an error naming the bad field.
    pub fn config(&self) -> Result<UdpBridgeConfig, String> {
        let host: IpAddr =
            self.host.trim().parse().map_err(|_| format!("host: '{}' is not an IP address", self.host))?;
        let bind_ip = if host.is_loopback() { IpAddr::V4(Ipv4Addr::LOCALHOST) } else { IpAddr::V4(Ipv4Addr::UNSPECIFIED) };
        Ok(UdpBridgeConfig {
            host,
            bind_ip,
            state_port: self.state_port,
            command_port: self.command_port,
            ..UdpBridgeConfig::default()
        })
    }
}

/// Speeds of the virtual hand under the keys.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct HandKeyParams {
    /// Translation speed while a move key is held, m/s. Default 0.10 m/s: the 0.4 m of an
    /// approach (0.6 m to 0.2 m) in 4 s, slow enough to watch perception follow at 5-16 Hz.
    pub translate_m_per_s: f32,
    /// Rotation speed while a turn key is held, deg/s. Default 30 deg/s: a 45 deg aim
    /// correction in 1.5 s.
    pub turn_deg_per_s: f32,
    /// Muscle activation a held E or F key gives, fraction of a maximum contraction. Default
    /// 0.8: well above the takeover threshold and below the simulator's saturation.
    pub key_activation: f32,
}

impl Default for HandKeyParams {
    fn default() -> Self {
        Self { translate_m_per_s: 0.10, turn_deg_per_s: 30.0, key_activation: 0.8 }
    }
}

/// Everything the user sets (persisted; saved and loaded as JSON).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LiveSettings {
    /// The simulated scene, e.g. `"phase1/01"` or `"phase2/A"`.
    pub scene: String,
    /// The target place in the scene (1 in Phase I, 1-4 in Phase II).
    pub place: u8,
    /// Seed of every noise source.
    pub seed: u64,
    /// The hand link chosen.
    pub link: LinkKind,
    /// The UDP bridge's addresses.
    pub udp: UdpSettings,
    /// Every stage's parameters.
    pub params: TrialParams,
    /// Point colouring.
    pub coloring: PointColoring,
    /// Virtual hand key speeds.
    pub keys: HandKeyParams,
    /// Where recordings go and how much the ring keeps.
    pub recording: RecordingSettings,
    /// The trial runner's subject, protocol and table.
    pub trials: super::trials::TrialSettings,
}

/// Recording from the workbench.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RecordingSettings {
    /// Folder of saved rings and session files (created when first needed). Default
    /// `recordings` (relative to where Dorsal was started: the repository's sample folder).
    pub dir: std::path::PathBuf,
    /// Length of the ring buffer, seconds; 0 turns it off. Default 30 s: every trial is saved
    /// from it when it ends, and the paper's slowest trial times stay under 30 s (Figures 8-10);
    /// about 130 MB of memory at 90 fps (recording at 261 MB per minute).
    pub ring_secs: f64,
}

impl Default for RecordingSettings {
    fn default() -> Self {
        Self { dir: "recordings".into(), ring_secs: 30.0 }
    }
}

impl Default for LiveSettings {
    fn default() -> Self {
        Self {
            scene: "phase1/01".into(),
            place: 1,
            seed: 1,
            link: LinkKind::Simulated,
            udp: UdpSettings::default(),
            params: TrialParams::default(),
            coloring: PointColoring::Segment,
            keys: HandKeyParams::default(),
            recording: RecordingSettings::default(),
            trials: super::trials::TrialSettings::default(),
        }
    }
}

impl LiveSettings {
    /// The settings as pretty JSON.
    pub fn to_json(&self) -> Result<String, String> {
        serde_json::to_string_pretty(self).map_err(|e| format!("cannot write the settings as JSON: {e}"))
    }

    /// Settings from JSON; fields left out take their defaults.
    pub fn from_json(text: &str) -> Result<Self, String> {
        serde_json::from_str(text).map_err(|e| format!("not a Dorsal settings file: {e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_round_trip_through_json_and_tolerate_missing_fields() {
        let mut s = LiveSettings { scene: "phase2/B".into(), place: 3, ..Default::default() };
        s.params.perception.pipeline.segmentation.voxel.leaf_m = 0.003;
        let back = LiveSettings::from_json(&s.to_json().unwrap()).unwrap();
        assert_eq!(back, s);
        let partial = LiveSettings::from_json(r#"{"scene": "phase1/04"}"#).unwrap();
        assert_eq!(partial.scene, "phase1/04");
        assert_eq!(partial.params, TrialParams::default());
        assert!(LiveSettings::from_json("[1, 2]").is_err());
    }

    #[test]
    fn udp_settings_name_a_bad_host() {
        let bad = UdpSettings { host: "not-an-ip".into(), ..Default::default() };
        assert!(bad.config().unwrap_err().contains("host"));
        let good = UdpSettings::default().config().unwrap();
        assert_eq!((good.state_port, good.command_port), (8052, 8051));
    }
}
