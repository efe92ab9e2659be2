//! The three gyro axes.

use std::fmt;
use std::str::FromStr;

/// One of the gyro's three sensitive axes. Arrays of per-axis values
/// (`[T; 3]`) are indexed by [`Axis::index`]: x 0, y 1, z 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Axis {
    /// Axis x (index 0).
    X,
    /// Axis y (index 1).
    Y,
    /// Axis z (index 2).
    Z,
}

impl Axis {
    /// Every axis, in index order.
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

    /// The index of this axis in a `[T; 3]`.
    #[inline]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The axis of index `i` (`None` beyond 2).
    #[inline]
    pub const fn from_index(i: usize) -> Option<Axis> {
        match i {
            0 => Some(Axis::X),
            1 => Some(Axis::Y),
            2 => Some(Axis::Z),
            _ => None,
        }
    }

    /// Lower-case name: `x`, `y`, `z` (config sections, CLI, service names).
    #[inline]
    pub const fn name(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
        }
    }

    /// Bit of this axis in a valid mask (`StrippedRate::valid`, ICD §7).
    #[inline]
    pub const fn bit(self) -> u16 {
        1 << self.index()
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An axis name that is not `x`, `y` or `z`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownAxis(pub String);

impl fmt::Display for UnknownAxis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown axis `{}` (expected x, y or z)", self.0)
    }
}

impl std::error::Error for UnknownAxis {}

impl FromStr for Axis {
    type Err = UnknownAxis;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "x" => Ok(Axis::X),
            "y" => Ok(Axis::Y),
            "z" => Ok(Axis::Z),
            _ => Err(UnknownAxis(s.to_owned())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_indices_and_bits_round_trip() {
        for (i, a) in Axis::ALL.into_iter().enumerate() {
            assert_eq!(a.index(), i);
            assert_eq!(Axis::from_index(i), Some(a));
            assert_eq!(a.name().parse::<Axis>(), Ok(a));
            assert_eq!(a.bit(), 1 << i);
        }
        assert_eq!(Axis::from_index(3), None);
        assert!("w".parse::<Axis>().is_err());
    }
}
