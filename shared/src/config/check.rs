//! What a config error says, and the range checks that name the file and the key.

use crate::model::dynamics::VecN;
use crate::model::robot::RobotModelError;
use serde::{Deserialize, Serialize};

/// What can be wrong with a config file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {reason}")]
    Read { file: String, reason: String },
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: `{key}` = {found} is not allowed: {allowed}")]
    Invalid { file: String, key: String, found: String, allowed: String },
    #[error("{file}: robot model: {source}")]
    Robot { file: String, source: RobotModelError },
}

/// A value given once for all joints or once per joint: `k1 = 80` or `k1 = [80, 80, 110]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PerJoint {
    All(f64),
    Each(Vec<f64>),
}

/// Range checks that name the file and the key.
#[derive(Debug)]
pub struct Checker<'a> {
    pub file: &'a str,
}

impl Checker<'_> {
    pub fn invalid(&self, key: &str, found: impl ToString, allowed: impl ToString) -> ConfigError {
        ConfigError::Invalid {
            file: self.file.to_owned(),
            key: key.to_owned(),
            found: found.to_string(),
            allowed: allowed.to_string(),
        }
    }

    /// `ok` must hold for `value`, else an error saying `allowed`.
    pub fn require(&self, key: &str, value: f64, ok: bool, allowed: &str) -> Result<(), ConfigError> {
        if ok && value.is_finite() {
            Ok(())
        } else {
            Err(self.invalid(key, value, allowed))
        }
    }

    pub fn positive(&self, key: &str, value: f64) -> Result<(), ConfigError> {
        self.require(key, value, value > 0.0, "a finite number > 0")
    }

    pub fn open_unit(&self, key: &str, value: f64) -> Result<(), ConfigError> {
        self.require(key, value, value > 0.0 && value < 1.0, "0 < value < 1")
    }

    /// A per-joint value resolved to N entries, each finite and satisfying `ok`.
    pub fn per_joint<const N: usize>(
        &self,
        key: &str,
        v: &PerJoint,
        ok: impl Fn(f64) -> bool,
        allowed: &str,
    ) -> Result<VecN<N>, ConfigError> {
        let out = match v {
            PerJoint::All(x) => VecN::repeat(*x),
            PerJoint::Each(xs) if xs.len() == N => VecN::from_column_slice(xs),
            PerJoint::Each(xs) => {
                return Err(self.invalid(
                    key,
                    format!("{} values", xs.len()),
                    format!("one value, or {N} (one per joint)"),
                ))
            }
        };
        self.each(key, &out, ok, allowed)?;
        Ok(out)
    }

    /// Every element finite and satisfying `ok`.
    pub fn each<const N: usize>(
        &self,
        key: &str,
        v: &VecN<N>,
        ok: impl Fn(f64) -> bool,
        allowed: &str,
    ) -> Result<(), ConfigError> {
        for (i, x) in v.iter().enumerate() {
            self.require(&format!("{key}[{i}]"), *x, ok(*x), allowed)?;
        }
        Ok(())
    }
}
