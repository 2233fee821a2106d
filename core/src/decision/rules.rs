//! The record of one rule of a decision tree (paper 2.4, Figure 3C), kept so that the GUI can
//! show why a grasp type was chosen.

use serde::{Deserialize, Serialize};

/// Which rule of which tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    /// Sphere: diameter `d` below the grasp-size threshold -> lateral.
    SphereDiameter,
    /// Cylinder: approach angle `alpha` (cylinder axis vs camera Z') above the threshold ->
    /// frontal approach, else top approach.
    CylinderApproach,
    /// Cylinder, frontal approach: visible length `l` below the length threshold.
    CylinderLength,
    /// Cylinder, frontal approach: diameter `d` below the grasp-size threshold.
    CylinderDiameter,
    /// Cylinder, top approach: cap diameter `d` below the grasp-size threshold -> lateral.
    CapDiameter,
    /// Cuboid: aimed face length `l` below the length threshold.
    CuboidLength,
    /// Cuboid: aimed face width `w` below the grasp-size threshold.
    CuboidWidth,
}

impl Rule {
    /// A short human-readable name.
    pub fn name(self) -> &'static str {
        match self {
            Self::SphereDiameter => "sphere diameter",
            Self::CylinderApproach => "cylinder approach angle",
            Self::CylinderLength => "cylinder length",
            Self::CylinderDiameter => "cylinder diameter",
            Self::CapDiameter => "cap diameter (top approach)",
            Self::CuboidLength => "face length",
            Self::CuboidWidth => "face width",
        }
    }
}

/// The unit of a compared value. Values are stored in SI units (metres, radians) and shown in
/// millimetres and degrees by [`RuleFired`]'s `Display`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Unit {
    /// Metres (shown in millimetres).
    Metre,
    /// Radians (shown in degrees).
    Radian,
}

/// How the value is compared with the threshold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Comparison {
    /// `value < threshold`.
    Less,
    /// `value > threshold`.
    Greater,
}

impl Comparison {
    /// Applies the comparison.
    pub fn holds(self, value: f32, threshold: f32) -> bool {
        match self {
            Self::Less => value < threshold,
            Self::Greater => value > threshold,
        }
    }

    fn symbol(self) -> &'static str {
        match self {
            Self::Less => "<",
            Self::Greater => ">",
        }
    }
}

/// One evaluated rule: `value <comparison> threshold` gave `outcome`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RuleFired {
    /// Which rule.
    pub rule: Rule,
    /// The measured value, in `unit` (SI).
    pub value: f32,
    /// The threshold, in `unit` (SI).
    pub threshold: f32,
    /// The unit of both.
    pub unit: Unit,
    /// The comparison.
    pub comparison: Comparison,
    /// Whether the comparison held.
    pub outcome: bool,
}

impl RuleFired {
    /// Evaluates `value <comparison> threshold` and records it.
    pub fn evaluate(rule: Rule, value: f32, comparison: Comparison, threshold: f32, unit: Unit) -> Self {
        Self { rule, value, threshold, unit, comparison, outcome: comparison.holds(value, threshold) }
    }
}

impl std::fmt::Display for RuleFired {
    /// For example `cylinder length 132 mm < 80 mm: no`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (scale, unit) = match self.unit {
            Unit::Metre => (1000.0, "mm"),
            Unit::Radian => (180.0 / std::f32::consts::PI, "deg"),
        };
        write!(
            f,
            "{} {:.0} {unit} {} {:.0} {unit}: {}",
            self.rule.name(),
            self.value * scale,
            self.comparison.symbol(),
            self.threshold * scale,
            if self.outcome { "yes" } else { "no" }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluates_and_displays_in_display_units() {
        let r = RuleFired::evaluate(Rule::CylinderLength, 0.132, Comparison::Less, 0.080, Unit::Metre);
        assert!(!r.outcome);
        assert_eq!(r.to_string(), "cylinder length 132 mm < 80 mm: no");
        let a = RuleFired::evaluate(
            Rule::CylinderApproach,
            60f32.to_radians(),
            Comparison::Greater,
            45f32.to_radians(),
            Unit::Radian,
        );
        assert!(a.outcome);
        assert_eq!(a.to_string(), "cylinder approach angle 60 deg > 45 deg: yes");
    }

    #[test]
    fn comparisons_are_strict() {
        assert!(!Comparison::Less.holds(0.05, 0.05));
        assert!(!Comparison::Greater.holds(0.05, 0.05));
        assert!(Comparison::Less.holds(0.049, 0.05));
    }
}
