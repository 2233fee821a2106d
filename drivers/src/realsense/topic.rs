//! RealSense recording topic names (librealsense `ros_topic`): streams are named
//! `/device_<d>/sensor_<s>/<Stream>_<i>/...`, options `/device_<d>/sensor_<s>/option/<Name>/value`.
//! Indices are parsed from the topic, never assumed.

use std::fmt;

/// One depth stream of a recording: device, sensor and stream index from its topic.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct StreamId {
    /// `<d>` in `/device_<d>`.
    pub device: u32,
    /// `<s>` in `/sensor_<s>`.
    pub sensor: u32,
    /// `<i>` in `/Depth_<i>`.
    pub stream: u32,
}

impl StreamId {
    /// `/device_0/sensor_0/Depth_0`, where the D435 puts its depth stream.
    pub const D435_DEPTH: Self = Self { device: 0, sensor: 0, stream: 0 };

    /// The topic prefix of this stream, `/device_<d>/sensor_<s>/Depth_<i>`.
    pub fn prefix(&self) -> String {
        format!("/device_{}/sensor_{}/Depth_{}", self.device, self.sensor, self.stream)
    }

    /// The topic of the sensor's option `name` (spaces written as `_`, as librealsense does).
    pub fn option_topic(&self, name: &str) -> String {
        format!("/device_{}/sensor_{}/option/{}/value", self.device, self.sensor, name.replace(' ', "_"))
    }
}

impl fmt::Display for StreamId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.prefix())
    }
}

/// Parses `<prefix><decimal>` at the start of `s`, returning the number and the rest.
fn number_after<'a>(s: &'a str, prefix: &str) -> Option<(u32, &'a str)> {
    let rest = s.strip_prefix(prefix)?;
    let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
    if digits == 0 {
        return None;
    }
    let n = rest[..digits].parse().ok()?;
    Some((n, &rest[digits..]))
}

/// Splits a topic `/device_<d>/sensor_<s>/<rest>` into device, sensor and `<rest>`.
fn sensor_topic(topic: &str) -> Option<(u32, u32, &str)> {
    let (device, rest) = number_after(topic, "/device_")?;
    let (sensor, rest) = number_after(rest, "/sensor_")?;
    Some((device, sensor, rest.strip_prefix('/')?))
}

/// A depth stream topic `/device_<d>/sensor_<s>/Depth_<i>/<suffix>`: the stream and `<suffix>`
/// (for example `image/data`), or `None` for other topics.
pub fn depth_topic(topic: &str) -> Option<(StreamId, &str)> {
    let (device, sensor, rest) = sensor_topic(topic)?;
    let (stream, rest) = number_after(rest, "Depth_")?;
    Some((StreamId { device, sensor, stream }, rest.strip_prefix('/')?))
}

/// An option value topic `/device_<d>/sensor_<s>/option/<Name>/value`: device, sensor and the
/// option name with `_` read as spaces (`Depth_Units` and `Depth Units` both give `Depth Units`).
pub fn option_topic(topic: &str) -> Option<(u32, u32, String)> {
    let (device, sensor, rest) = sensor_topic(topic)?;
    let name = rest.strip_prefix("option/")?.strip_suffix("/value")?;
    (!name.is_empty() && !name.contains('/')).then(|| (device, sensor, name.replace('_', " ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_stream_and_option_topics() {
        let (id, rest) = depth_topic("/device_0/sensor_12/Depth_3/image/data").unwrap();
        assert_eq!(id, StreamId { device: 0, sensor: 12, stream: 3 });
        assert_eq!(rest, "image/data");
        assert_eq!(id.prefix(), "/device_0/sensor_12/Depth_3");
        assert!(depth_topic("/device_0/sensor_0/Color_0/image/data").is_none());
        assert!(depth_topic("/device_0/sensor_/Depth_0/image/data").is_none());
        assert!(depth_topic("/device_0/sensor_0/Depth_0").is_none());
        assert_eq!(
            option_topic("/device_0/sensor_1/option/Depth_Units/value"),
            Some((0, 1, "Depth Units".to_string()))
        );
        assert_eq!(
            option_topic("/device_0/sensor_1/option/Depth Units/value"),
            Some((0, 1, "Depth Units".to_string()))
        );
        assert!(option_topic("/device_0/sensor_1/option/Depth_Units/description").is_none());
        assert_eq!(id.option_topic("Depth Units"), "/device_0/sensor_12/option/Depth_Units/value");
    }
}
