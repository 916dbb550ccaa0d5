//! The expression vocabulary of trajectories and fault schedules (MODEL.md, "Fault schedules and
//! trajectories are data"): a signal is a sum of terms — constants, steps, ramps and sinusoids —
//! with analytic first and second derivatives, so Eq. 32, 34 and 39 are config, not code.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A number in a config file: `0.5`, or a multiple of π written as text (`"pi"`, `"pi/6"`,
/// `"-0.5*pi"`, `"2pi/3"`), so that the paper's `sin(πt/1600)` is written as it is printed.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Num(pub f64);

impl Num {
    /// Parses the text form; `None` when it is not a number nor a multiple of π.
    pub fn parse(text: &str) -> Option<Num> {
        let s: String = text.chars().filter(|c| !c.is_whitespace()).collect();
        if let Ok(v) = s.parse::<f64>() {
            return Some(Num(v));
        }
        let (num, den) = match s.split_once('/') {
            Some((n, d)) => (n, Some(d.parse::<f64>().ok()?)),
            None => (s.as_str(), None),
        };
        let coeff = match num.strip_suffix("pi") {
            Some("") | Some("+") => 1.0,
            Some("-") => -1.0,
            Some(c) => c.strip_suffix('*').unwrap_or(c).parse::<f64>().ok()?,
            None => return None,
        };
        let v = coeff * std::f64::consts::PI / den.unwrap_or(1.0);
        v.is_finite().then_some(Num(v))
    }
}

impl Serialize for Num {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(self.0)
    }
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Num;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number or a multiple of pi such as \"pi/6\"")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Num, E> {
                Ok(Num(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Num, E> {
                Ok(Num(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Num, E> {
                Ok(Num(v as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Num, E> {
                Num::parse(v).ok_or_else(|| {
                    E::custom(format!("`{v}` is not a number nor a multiple of pi (\"pi/6\")"))
                })
            }
        }
        d.deserialize_any(V)
    }
}

/// One term of a signal; t is absolute time in seconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Term {
    /// `value`.
    Constant { value: Num },
    /// `value` for t ≥ `at_s`, else 0.
    Step { at_s: Num, value: Num },
    /// `slope · (t − at_s)` for t ≥ `at_s`, else 0.
    Ramp { at_s: Num, slope: Num },
    /// `amplitude · sin(omega·t + phase)`, omega in rad/s.
    Sin {
        amplitude: Num,
        omega: Num,
        #[serde(default)]
        phase: Num,
    },
    /// `amplitude · cos(omega·t + phase)`, omega in rad/s.
    Cos {
        amplitude: Num,
        omega: Num,
        #[serde(default)]
        phase: Num,
    },
}

/// Value and its first two time derivatives.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    pub value: f64,
    pub rate: f64,
    pub accel: f64,
}

impl Term {
    fn eval(&self, t: f64) -> Sample {
        match *self {
            Term::Constant { value } => Sample { value: value.0, ..Sample::default() },
            Term::Step { at_s, value } if t >= at_s.0 => Sample { value: value.0, ..Sample::default() },
            Term::Ramp { at_s, slope } if t >= at_s.0 => {
                Sample { value: slope.0 * (t - at_s.0), rate: slope.0, accel: 0.0 }
            }
            Term::Step { .. } | Term::Ramp { .. } => Sample::default(),
            Term::Sin { amplitude: a, omega: w, phase: p } => {
                let (s, c) = (w.0 * t + p.0).sin_cos();
                Sample { value: a.0 * s, rate: a.0 * w.0 * c, accel: -a.0 * w.0 * w.0 * s }
            }
            Term::Cos { amplitude: a, omega: w, phase: p } => {
                let (s, c) = (w.0 * t + p.0).sin_cos();
                Sample { value: a.0 * c, rate: -a.0 * w.0 * s, accel: -a.0 * w.0 * w.0 * c }
            }
        }
    }

    fn numbers(&self) -> [f64; 3] {
        match *self {
            Term::Constant { value } => [value.0, 0.0, 0.0],
            Term::Step { at_s, value } => [at_s.0, value.0, 0.0],
            Term::Ramp { at_s, slope } => [at_s.0, slope.0, 0.0],
            Term::Sin { amplitude, omega, phase } | Term::Cos { amplitude, omega, phase } => {
                [amplitude.0, omega.0, phase.0]
            }
        }
    }

    /// The largest value this term can take over all t.
    fn supremum(&self) -> f64 {
        match *self {
            Term::Constant { value } => value.0,
            Term::Step { value, .. } => value.0.max(0.0),
            Term::Ramp { slope, .. } if slope.0 > 0.0 => f64::INFINITY,
            Term::Ramp { .. } => 0.0,
            Term::Sin { amplitude, .. } | Term::Cos { amplitude, .. } => amplitude.0.abs(),
        }
    }
}

/// A sum of terms. An empty signal is identically zero.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Signal(pub Vec<Term>);

impl Signal {
    /// Value, rate and acceleration at time `t` (no allocation).
    pub fn eval(&self, t: f64) -> Sample {
        self.0.iter().fold(Sample::default(), |acc, term| {
            let s = term.eval(t);
            Sample { value: acc.value + s.value, rate: acc.rate + s.rate, accel: acc.accel + s.accel }
        })
    }

    /// Value only.
    pub fn value(&self, t: f64) -> f64 {
        self.eval(t).value
    }

    /// An upper bound of the signal over all t (the sum of the terms' suprema); used to refuse a
    /// loss-of-effectiveness schedule that could reach 1 (MODEL.md, Eq. 4).
    pub fn upper_bound(&self) -> f64 {
        self.0.iter().map(Term::supremum).sum()
    }

    /// True when every number in the signal is finite.
    pub fn is_finite(&self) -> bool {
        self.0.iter().all(|t| t.numbers().iter().all(|v| v.is_finite()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn parses_multiples_of_pi() {
        assert_eq!(Num::parse("pi"), Some(Num(PI)));
        assert_eq!(Num::parse("-pi"), Some(Num(-PI)));
        assert_eq!(Num::parse("pi/6"), Some(Num(PI / 6.0)));
        assert_eq!(Num::parse("pi/1600"), Some(Num(PI / 1600.0)));
        assert_eq!(Num::parse("-0.5*pi"), Some(Num(-0.5 * PI)));
        assert_eq!(Num::parse("2pi/3"), Some(Num(2.0 * PI / 3.0)));
        assert_eq!(Num::parse("1.5"), Some(Num(1.5)));
        assert_eq!(Num::parse("tau"), None);
        assert_eq!(Num::parse("pi/x"), None);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let s = Signal(vec![
            Term::Cos { amplitude: Num(0.5), omega: Num(0.5), phase: Num(0.0) },
            Term::Sin { amplitude: Num(-2.0), omega: Num(3.0), phase: Num(0.3) },
            Term::Ramp { at_s: Num(-1.0), slope: Num(0.7) },
            Term::Constant { value: Num(-0.5) },
        ]);
        let h = 1e-5;
        for &t in &[0.1, 1.3, 4.0] {
            let (a, b, c) = (s.eval(t - h), s.eval(t), s.eval(t + h));
            assert!(((c.value - a.value) / (2.0 * h) - b.rate).abs() < 1e-6);
            assert!(((c.rate - a.rate) / (2.0 * h) - b.accel).abs() < 1e-6);
        }
    }

    #[test]
    fn step_and_bound() {
        let s =
            Signal(vec![Term::Constant { value: Num(0.3) }, Term::Step { at_s: Num(8.0), value: Num(20.0) }]);
        assert_eq!(s.value(7.9), 0.3);
        assert_eq!(s.value(8.0), 20.3);
        assert_eq!(s.upper_bound(), 20.3);
        let r = Signal(vec![Term::Sin { amplitude: Num(-0.4), omega: Num(PI), phase: Num(0.0) }]);
        assert_eq!(r.upper_bound(), 0.4);
    }
}
