//! What a sweep varies: the axes (joint, ρ, f, onset, rate, guard) from the command line or a
//! sweep file, and the points they span. A list is `a,b,c` or `start:stop:n` (n values, both ends
//! included); an omitted axis takes the config's value.

use ftc_shared::config::control::Guard;
use ftc_shared::model::expression::{Num, Signal, Term};
use serde::Deserialize;
use std::path::Path;

/// Why a sweep cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    #[error("--{axis} `{text}`: {why}")]
    List { axis: &'static str, text: String, why: &'static str },
    #[error("{file}: cannot read: {reason}")]
    Read { file: String, reason: String },
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("--guard `{0}`: the guards are power, product")]
    Guard(String),
    #[error("no --joint or --onset and the config has no [[plant.fault]] to take them from")]
    NoFault,
    #[error("nothing to sweep: every axis is empty")]
    Empty,
}

/// `a,b,c` or `start:stop:n`; negative numbers allowed; never empty.
pub fn parse_list(axis: &'static str, text: &str) -> Result<Vec<f64>, SpecError> {
    let bad = |why| SpecError::List { axis, text: text.to_owned(), why };
    let t = text.trim();
    if t.is_empty() {
        return Err(bad("an empty list"));
    }
    let num = |s: &str| s.trim().parse::<f64>().ok().filter(|v| v.is_finite());
    let parts: Vec<&str> = t.split(':').collect();
    let values = match parts.as_slice() {
        [one] => one
            .split(',')
            .map(num)
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| bad("not a list of numbers"))?,
        [a, b, n] => {
            let (a, b) = (
                num(a).ok_or_else(|| bad("start is not a number"))?,
                num(b).ok_or_else(|| bad("stop is not a number"))?,
            );
            let n: usize = n.trim().parse().map_err(|_| bad("n is not a whole number"))?;
            match n {
                0 => return Err(bad("n = 0 values")),
                1 if a != b => return Err(bad("one value from start to stop: give n ≥ 2, or start = stop")),
                1 => vec![a],
                // Evenly spaced, both ends exact, rounded to 1e-12 so 0.3 is 0.3.
                _ => (0..n)
                    .map(|i| {
                        if i + 1 == n {
                            b
                        } else {
                            ((a + (b - a) * i as f64 / (n - 1) as f64) * 1e12).round() / 1e12
                        }
                    })
                    .collect(),
            }
        }
        _ => return Err(bad("neither a,b,c nor start:stop:n")),
    };
    Ok(values)
}

/// `v` to six significant digits, without trailing zeros.
pub fn short(v: f64) -> String {
    let s = format!("{:.*}", (5 - v.abs().log10().floor().clamp(-6.0, 5.0) as i32).max(0) as usize, v);
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_owned() } else { s };
    if s == "-0" {
        "0".to_owned()
    } else {
        s
    }
}

/// A list of whole numbers (joints, 1-based).
pub fn parse_joints(text: &str) -> Result<Vec<usize>, SpecError> {
    whole_joints(text, &parse_list("joint", text)?)
}

/// Joint values as whole numbers; `text` is what the user wrote, for the error.
fn whole_joints(text: &str, v: &[f64]) -> Result<Vec<usize>, SpecError> {
    let bad = || SpecError::List { axis: "joint", text: text.to_owned(), why: "joints are whole numbers" };
    v.iter().map(|x| if x.fract() == 0.0 && *x >= 0.0 { Ok(*x as usize) } else { Err(bad()) }).collect()
}

/// `power,product`.
pub fn parse_guards(text: &str) -> Result<Vec<Guard>, SpecError> {
    text.split(',')
        .map(|g| match g.trim() {
            "power" => Ok(Guard::Power),
            "product" => Ok(Guard::Product),
            other => Err(SpecError::Guard(other.to_owned())),
        })
        .collect()
}

/// The axes; `None` takes the config's value.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Axes {
    pub joint: Option<Vec<usize>>,
    pub rho: Option<Vec<f64>>,
    pub f_nm: Option<Vec<f64>>,
    pub onset_s: Option<Vec<f64>>,
    pub rate_hz: Option<Vec<f64>>,
    pub guard: Option<Vec<Guard>>,
}

/// A fault's ρ or f at one point: a constant, or a signal (from the config or a sweep file).
#[derive(Debug, Clone, PartialEq)]
pub enum Level {
    Constant(f64),
    Signal { label: String, signal: Signal },
}

impl Level {
    pub fn signal(&self) -> Signal {
        match self {
            Level::Constant(v) => Signal(vec![Term::Constant { value: Num(*v) }]),
            Level::Signal { signal, .. } => signal.clone(),
        }
    }

    /// The CSV cell: the number, or the signal's label.
    pub fn cell(&self) -> String {
        match self {
            Level::Constant(v) => format!("{v}"),
            Level::Signal { label, .. } => label.clone(),
        }
    }

    /// For prose: a constant to six significant digits.
    pub fn short(&self) -> String {
        match self {
            Level::Constant(v) => short(*v),
            Level::Signal { label, .. } => label.clone(),
        }
    }

    pub fn constant(&self) -> Option<f64> {
        match self {
            Level::Constant(v) => Some(*v),
            Level::Signal { .. } => None,
        }
    }
}

/// One point of the sweep: the config's scenario with this one fault, at this rate and guard.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// A sweep file's named point (empty for a point of the axes).
    pub name: String,
    /// 1-based, as in the paper.
    pub joint: usize,
    pub rho: Level,
    pub f_nm: Level,
    pub onset_s: f64,
    pub rate_hz: f64,
    pub guard: Guard,
}

/// What the config gives an omitted axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Defaults {
    /// The config's first fault: joint (1-based), onset, ρ, f.
    pub fault: Option<(usize, f64, Signal, Signal)>,
    pub rate_hz: f64,
    pub guard: Guard,
}

impl Axes {
    /// The points of the axes, in a fixed order (joint, onset, rate, guard, ρ, f; the last varies
    /// fastest).
    pub fn points(&self, d: &Defaults) -> Result<Vec<Point>, SpecError> {
        let fault = d.fault.as_ref();
        let joints = match &self.joint {
            Some(j) => j.clone(),
            None => vec![fault.ok_or(SpecError::NoFault)?.0],
        };
        let onsets = match &self.onset_s {
            Some(o) => o.clone(),
            None => vec![fault.ok_or(SpecError::NoFault)?.1],
        };
        let level = |axis: &Option<Vec<f64>>, config: Option<&Signal>| match axis {
            Some(v) => v.iter().map(|x| Level::Constant(*x)).collect(),
            None => vec![match config {
                Some(s) => Level::Signal { label: "config".into(), signal: s.clone() },
                // No fault in the config and no axis: none.
                None => Level::Constant(0.0),
            }],
        };
        let rhos: Vec<Level> = level(&self.rho, fault.map(|f| &f.2));
        let fs: Vec<Level> = level(&self.f_nm, fault.map(|f| &f.3));
        let rates = self.rate_hz.clone().unwrap_or_else(|| vec![d.rate_hz]);
        let guards = self.guard.clone().unwrap_or_else(|| vec![d.guard]);
        let mut points = Vec::new();
        for &joint in &joints {
            for &onset_s in &onsets {
                for &rate_hz in &rates {
                    for &guard in &guards {
                        for rho in &rhos {
                            for f_nm in &fs {
                                let (rho, f_nm) = (rho.clone(), f_nm.clone());
                                points.push(Point {
                                    name: String::new(),
                                    joint,
                                    rho,
                                    f_nm,
                                    onset_s,
                                    rate_hz,
                                    guard,
                                });
                            }
                        }
                    }
                }
            }
        }
        if points.is_empty() {
            return Err(SpecError::Empty);
        }
        Ok(points)
    }
}

/// A list in a sweep file: `[0, 0.5]`, `0.5`, or `"0:0.9:10"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum FileList {
    Numbers(Vec<f64>),
    Number(f64),
    Text(String),
}

impl FileList {
    fn values(&self, axis: &'static str) -> Result<Vec<f64>, SpecError> {
        match self {
            FileList::Numbers(v) if v.is_empty() => {
                Err(SpecError::List { axis, text: "[]".into(), why: "an empty list" })
            }
            FileList::Numbers(v) => Ok(v.clone()),
            FileList::Number(v) => Ok(vec![*v]),
            FileList::Text(t) => parse_list(axis, t),
        }
    }
}

/// `[[point]]` of a sweep file: a fault given by signals, named.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FilePoint {
    name: String,
    joint: usize,
    onset_s: f64,
    #[serde(default)]
    rho: Signal,
    #[serde(default)]
    f_nm: Signal,
    rate_hz: Option<f64>,
    guard: Option<Guard>,
}

/// A sweep file (`config/sweeps/*.toml`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    joint: Option<FileList>,
    rho: Option<FileList>,
    f_nm: Option<FileList>,
    onset_s: Option<FileList>,
    rate_hz: Option<FileList>,
    guard: Option<Vec<Guard>>,
    tolerance_rad: Option<f64>,
    lost_rad: Option<f64>,
    #[serde(default)]
    point: Vec<FilePoint>,
}

/// A sweep file read: its axes (when it has any), its named points, its thresholds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SpecFile {
    pub axes: Option<Axes>,
    pub named: Vec<Point>,
    pub tolerance_rad: Option<f64>,
    pub lost_rad: Option<f64>,
}

impl SpecFile {
    pub fn load(path: &Path, d: &Defaults) -> Result<Self, SpecError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| SpecError::Read { file: file.clone(), reason: e.to_string() })?;
        let f: SweepFile =
            toml::from_str(&text).map_err(|e| SpecError::Parse { file, message: e.message().to_owned() })?;
        let joints = match &f.joint {
            Some(l) => {
                let v = l.values("joint")?;
                Some(whole_joints(&format!("{v:?} (in the sweep file)"), &v)?)
            }
            None => None,
        };
        let any = f.joint.is_some()
            || f.rho.is_some()
            || f.f_nm.is_some()
            || f.onset_s.is_some()
            || f.rate_hz.is_some()
            || f.guard.is_some();
        let axes = any
            .then(|| -> Result<Axes, SpecError> {
                Ok(Axes {
                    joint: joints,
                    rho: f.rho.as_ref().map(|l| l.values("rho")).transpose()?,
                    f_nm: f.f_nm.as_ref().map(|l| l.values("f-nm")).transpose()?,
                    onset_s: f.onset_s.as_ref().map(|l| l.values("onset")).transpose()?,
                    rate_hz: f.rate_hz.as_ref().map(|l| l.values("rate")).transpose()?,
                    guard: f.guard.clone(),
                })
            })
            .transpose()?;
        let named = f
            .point
            .iter()
            .map(|p| Point {
                name: p.name.clone(),
                joint: p.joint,
                rho: Level::Signal { label: p.name.clone(), signal: p.rho.clone() },
                f_nm: Level::Signal { label: p.name.clone(), signal: p.f_nm.clone() },
                onset_s: p.onset_s,
                rate_hz: p.rate_hz.unwrap_or(d.rate_hz),
                guard: p.guard.unwrap_or(d.guard),
            })
            .collect();
        Ok(SpecFile { axes, named, tolerance_rad: f.tolerance_rad, lost_rad: f.lost_rad })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_and_ranges_parse_with_negative_numbers() {
        assert_eq!(parse_list("f-nm", "-50").unwrap(), vec![-50.0]);
        assert_eq!(parse_list("f-nm", "-40,40").unwrap(), vec![-40.0, 40.0]);
        assert_eq!(parse_list("f-nm", "-100:100:9").unwrap().len(), 9);
        assert_eq!(parse_list("rho", "0:0.9:10").unwrap()[9], 0.9);
        assert_eq!(parse_list("rho", "0.3:0.3:1").unwrap(), vec![0.3]);
        for bad in ["", "a,b", "1,,2", "0:1:0", "0:1", "0:1:x", "0:1:1", "nan"] {
            assert!(parse_list("rho", bad).is_err(), "{bad}");
        }
        assert_eq!(parse_list("rho", "0:0.9:10").unwrap()[3], 0.3);
        assert_eq!(
            (short(-13.333333333333329), short(0.0), short(93.33333333333334), short(1e-3)),
            ("-13.3333".into(), "0".into(), "93.3333".into(), "0.001".into())
        );
        assert!(parse_joints("1.5").is_err());
        assert_eq!(parse_guards("power,product").unwrap(), vec![Guard::Power, Guard::Product]);
        assert!(parse_guards("pid").is_err());
    }
}
