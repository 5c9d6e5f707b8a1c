//! Units as newtypes, so no `f64` leaves the reader guessing what it measures.
//!
//! Each parses from the strings a person writes in a spec (`"8 GiB"`, `"110 MB/s"`,
//! `"1 Gbit/s"`, `"0.2 ms"`) or from a bare number in the base unit (bytes, bytes per
//! second, seconds).

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::ops::{Add, AddAssign, Div, Mul, Sub, SubAssign};

/// A number of bytes.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Bytes(pub u64);

/// A duration or a point on a timeline, in seconds. Totally ordered (`f64::total_cmp`, for
/// equality too); NaN never enters a schedule (constructors reject it).
#[derive(Clone, Copy, Default)]
pub struct Seconds(pub f64);

/// A transfer rate.
#[derive(Clone, Copy, PartialEq, PartialOrd, Default)]
pub struct BytesPerSec(pub f64);

impl Bytes {
    pub const ZERO: Bytes = Bytes(0);
    pub fn as_f64(self) -> f64 {
        self.0 as f64
    }
    pub fn saturating_sub(self, o: Bytes) -> Bytes {
        Bytes(self.0.saturating_sub(o.0))
    }
}

impl Seconds {
    pub const ZERO: Seconds = Seconds(0.0);
    pub const INFINITY: Seconds = Seconds(f64::INFINITY);
    pub fn max(self, o: Seconds) -> Seconds {
        if o.0 > self.0 { o } else { self }
    }
    pub fn min(self, o: Seconds) -> Seconds {
        if o.0 < self.0 { o } else { self }
    }
    pub fn is_finite(self) -> bool {
        self.0.is_finite()
    }
}

impl PartialEq for Seconds {
    fn eq(&self, o: &Self) -> bool {
        self.0.total_cmp(&o.0).is_eq()
    }
}
impl Eq for Seconds {}
impl PartialOrd for Seconds {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Seconds {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0)
    }
}

impl Add for Bytes {
    type Output = Bytes;
    fn add(self, o: Bytes) -> Bytes {
        Bytes(self.0 + o.0)
    }
}
impl AddAssign for Bytes {
    fn add_assign(&mut self, o: Bytes) {
        self.0 += o.0;
    }
}
impl Sub for Bytes {
    type Output = Bytes;
    fn sub(self, o: Bytes) -> Bytes {
        Bytes(self.0 - o.0)
    }
}
impl SubAssign for Bytes {
    fn sub_assign(&mut self, o: Bytes) {
        self.0 -= o.0;
    }
}
impl std::iter::Sum for Bytes {
    fn sum<I: Iterator<Item = Bytes>>(it: I) -> Bytes {
        Bytes(it.map(|b| b.0).sum())
    }
}
impl Add for Seconds {
    type Output = Seconds;
    fn add(self, o: Seconds) -> Seconds {
        Seconds(self.0 + o.0)
    }
}
impl AddAssign for Seconds {
    fn add_assign(&mut self, o: Seconds) {
        self.0 += o.0;
    }
}
impl Sub for Seconds {
    type Output = Seconds;
    fn sub(self, o: Seconds) -> Seconds {
        Seconds(self.0 - o.0)
    }
}
impl Mul<f64> for Seconds {
    type Output = Seconds;
    fn mul(self, k: f64) -> Seconds {
        Seconds(self.0 * k)
    }
}
impl std::iter::Sum for Seconds {
    fn sum<I: Iterator<Item = Seconds>>(it: I) -> Seconds {
        Seconds(it.map(|s| s.0).sum())
    }
}
/// `size / bandwidth = time`.
impl Div<BytesPerSec> for Bytes {
    type Output = Seconds;
    fn div(self, bw: BytesPerSec) -> Seconds {
        Seconds(self.0 as f64 / bw.0)
    }
}

const SIZE_UNITS: &[(&str, f64)] = &[
    ("B", 1.0),
    ("KB", 1e3),
    ("MB", 1e6),
    ("GB", 1e9),
    ("TB", 1e12),
    ("KiB", 1024.0),
    ("MiB", 1048576.0),
    ("GiB", 1073741824.0),
    ("TiB", 1099511627776.0),
];

const RATE_UNITS: &[(&str, f64)] = &[
    ("B/s", 1.0),
    ("KB/s", 1e3),
    ("MB/s", 1e6),
    ("GB/s", 1e9),
    ("KiB/s", 1024.0),
    ("MiB/s", 1048576.0),
    ("GiB/s", 1073741824.0),
    ("bit/s", 0.125),
    ("Kbit/s", 125.0),
    ("Mbit/s", 125e3),
    ("Gbit/s", 125e6),
];

const TIME_UNITS: &[(&str, f64)] = &[("s", 1.0), ("ms", 1e-3), ("us", 1e-6), ("µs", 1e-6), ("ns", 1e-9), ("min", 60.0)];

/// Splits `"12.5 MB/s"` into its number and unit, and scales by the unit's factor.
fn parse_with_units(s: &str, units: &[(&str, f64)], what: &str) -> Result<f64, String> {
    let s = s.trim();
    let split = s.find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == 'E' || c == '-' || c == '+')).unwrap_or(s.len());
    let (num, unit) = s.split_at(split);
    let value: f64 = num.trim().parse().map_err(|_| format!("`{s}` is not a {what}: expected a number and a unit, e.g. {}", example(units)))?;
    let unit = unit.trim();
    if unit.is_empty() {
        return Ok(value);
    }
    units.iter().find(|(u, _)| *u == unit).map(|(_, k)| value * k).ok_or_else(|| {
        let names: Vec<&str> = units.iter().map(|(u, _)| *u).collect();
        format!("unknown unit `{unit}` in `{s}`; use one of {}", names.join(", "))
    })
}

fn example(units: &[(&str, f64)]) -> String {
    format!("\"10 {}\"", units.get(2).map(|u| u.0).unwrap_or(units[0].0))
}

impl std::str::FromStr for Bytes {
    type Err = String;
    fn from_str(s: &str) -> Result<Bytes, String> {
        let v = parse_with_units(s, SIZE_UNITS, "size")?;
        if !(v.is_finite() && v >= 0.0) {
            return Err(format!("size `{s}` must be finite and not negative"));
        }
        Ok(Bytes(v.round() as u64))
    }
}
impl std::str::FromStr for BytesPerSec {
    type Err = String;
    fn from_str(s: &str) -> Result<BytesPerSec, String> {
        let v = parse_with_units(s, RATE_UNITS, "bandwidth")?;
        if !(v.is_finite() && v > 0.0) {
            return Err(format!("bandwidth `{s}` must be finite and positive"));
        }
        Ok(BytesPerSec(v))
    }
}
impl std::str::FromStr for Seconds {
    type Err = String;
    fn from_str(s: &str) -> Result<Seconds, String> {
        let v = parse_with_units(s, TIME_UNITS, "duration")?;
        if !(v.is_finite() && v >= 0.0) {
            return Err(format!("duration `{s}` must be finite and not negative"));
        }
        Ok(Seconds(v))
    }
}

impl fmt::Display for Bytes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0 as f64;
        let (k, u) = if v >= 1073741824.0 {
            (1073741824.0, "GiB")
        } else if v >= 1048576.0 {
            (1048576.0, "MiB")
        } else if v >= 1024.0 {
            (1024.0, "KiB")
        } else {
            return write!(f, "{} B", self.0);
        };
        write!(f, "{:.1} {u}", v / k)
    }
}
impl fmt::Debug for Bytes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{self}")
    }
}
impl fmt::Display for Seconds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        if v.abs() >= 1.0 || v == 0.0 || !v.is_finite() {
            write!(f, "{v:.3} s")
        } else if v.abs() >= 1e-3 {
            write!(f, "{:.3} ms", v * 1e3)
        } else {
            write!(f, "{:.3} µs", v * 1e6)
        }
    }
}
impl fmt::Debug for Seconds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{self}")
    }
}
impl fmt::Display for BytesPerSec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        if v >= 1e9 {
            write!(f, "{:.2} GB/s", v / 1e9)
        } else if v >= 1e6 {
            write!(f, "{:.2} MB/s", v / 1e6)
        } else {
            write!(f, "{:.0} B/s", v)
        }
    }
}
impl fmt::Debug for BytesPerSec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{self}")
    }
}

/// Accepts a string with a unit or a bare number in the base unit.
#[derive(Deserialize)]
#[serde(untagged)]
enum NumOrStr {
    Int(u64),
    Float(f64),
    Str(String),
}

macro_rules! serde_unit {
    ($t:ty, $to_f64:expr, $from_f64:expr) => {
        impl<'de> Deserialize<'de> for $t {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let s = match NumOrStr::deserialize(d)? {
                    NumOrStr::Int(i) => i.to_string(),
                    NumOrStr::Float(x) => x.to_string(),
                    NumOrStr::Str(s) => s,
                };
                s.parse().map_err(serde::de::Error::custom)
            }
        }
        impl Serialize for $t {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let f: fn(&$t) -> f64 = $to_f64;
                s.serialize_f64(f(self))
            }
        }
        impl $t {
            /// From the base unit; panics on NaN, which is a bug in the caller.
            pub fn from_base(v: f64) -> $t {
                assert!(!v.is_nan(), concat!(stringify!($t), " from NaN"));
                let f: fn(f64) -> $t = $from_f64;
                f(v)
            }
        }
    };
}
serde_unit!(Bytes, |b| b.0 as f64, |v| Bytes(v.max(0.0).round() as u64));
serde_unit!(Seconds, |s| s.0, Seconds);
serde_unit!(BytesPerSec, |b| b.0, BytesPerSec);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_units_people_write() {
        assert_eq!("8 GiB".parse::<Bytes>().unwrap(), Bytes(8 << 30));
        assert_eq!("205MB".parse::<Bytes>().unwrap(), Bytes(205_000_000));
        assert_eq!("4096".parse::<Bytes>().unwrap(), Bytes(4096));
        assert_eq!("1 Gbit/s".parse::<BytesPerSec>().unwrap(), BytesPerSec(125e6));
        assert_eq!("110 MB/s".parse::<BytesPerSec>().unwrap(), BytesPerSec(110e6));
        assert!(("0.2 ms".parse::<Seconds>().unwrap().0 - 2e-4).abs() < 1e-15);
        assert_eq!("1e-3".parse::<Seconds>().unwrap(), Seconds(1e-3));
    }

    #[test]
    fn rejects_nonsense_with_a_hint() {
        let e = "8 GiBs".parse::<Bytes>().unwrap_err();
        assert!(e.contains("unknown unit `GiBs`"), "{e}");
        assert!("fast".parse::<BytesPerSec>().is_err());
        assert!("0 MB/s".parse::<BytesPerSec>().is_err());
        assert!("-1 s".parse::<Seconds>().is_err());
    }

    #[test]
    fn time_is_size_over_rate() {
        let t = Bytes(100_000_000) / BytesPerSec(1e8);
        assert_eq!(t, Seconds(1.0));
    }
}
