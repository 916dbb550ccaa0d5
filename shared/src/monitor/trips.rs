//! The trips of the bridge (DESIGN.md, "Safe stop, trips and resume"), checked on what the drive
//! measures: following error against the (rejoined) reference, URDF position limits, URDF
//! velocity limits. Real time only: lockstep and `ftcctl sim` have no trips.

use crate::model::dynamics::VecN;
use crate::model::robot::Chain;
use crate::model::trajectory::{Rejoin, Trajectory};
use crate::monitor::deadline::StopCause;
use crate::JOINTS;

/// The trips of DESIGN.md ("Safe stop, trips and resume"): following error against the
/// (rejoined) reference, URDF position limits, URDF velocity limits.
#[derive(Debug)]
pub struct Trips<'a> {
    pub chain: &'a Chain<JOINTS>,
    pub limits: &'a TripLimits,
    pub trajectory: &'a Trajectory<JOINTS>,
    pub rejoin: Option<&'a Rejoin<JOINTS>>,
}

/// What trips, from `[safety]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TripLimits {
    /// Safe stop when |q_ref − q| exceeds this on any joint (rad).
    pub following_error_rad: f64,
    /// Trip on the URDF position limits.
    pub joint_limits: bool,
    /// Trip on the URDF velocity limits.
    pub velocity_limits: bool,
}

impl Trips<'_> {
    /// The trip at cycle k (time `t`) with the measured `q`, if any; the velocity is the encoder's
    /// over the ticks since the previous measurement (Δk·T: periods skipped in a stall count).
    pub fn check(
        &self,
        t: f64,
        q: &VecN<JOINTS>,
        q_prev: Option<(u64, VecN<JOINTS>)>,
        k: u64,
        period_ns: u64,
    ) -> Option<StopCause> {
        let d = self.trajectory.at(t);
        let reference = self.rejoin.map_or(d, |r| r.apply(&d, t));
        for (i, b) in self.chain.bodies.iter().enumerate() {
            let joint = i + 1;
            if (reference.q[i] - q[i]).abs() > self.limits.following_error_rad {
                return Some(StopCause::FollowingError { joint });
            }
            // A joint outside its range trips unless it is moving back into it: after a recovery
            // the controller must be able to bring it back, or auto recovery would trip forever.
            let (above, below) = (q[i] > b.limits.upper_rad, q[i] < b.limits.lower_rad);
            let outward = q_prev.is_none_or(|(_, qp)| (above && q[i] > qp[i]) || (below && q[i] < qp[i]));
            if self.limits.joint_limits && (above || below) && outward {
                return Some(StopCause::JointLimit { joint });
            }
            if let (true, Some((k_prev, qp))) = (self.limits.velocity_limits, q_prev) {
                let dt = (k - k_prev) as f64 * period_ns as f64 / 1e9;
                if dt > 0.0 && ((q[i] - qp[i]) / dt).abs() > b.limits.velocity_rad_s {
                    return Some(StopCause::VelocityLimit { joint });
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RigConfig;

    #[test]
    fn a_joint_outside_its_range_trips_unless_it_moves_back() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper-sim.toml");
        let cfg = RigConfig::load(&path).unwrap();
        let chain = cfg.chain().clone();
        let safety = TripLimits { following_error_rad: 100.0, joint_limits: true, velocity_limits: false };
        let traj = cfg.trajectory().clone();
        let upper = chain.bodies[1].limits.upper_rad;
        let q = |x: f64| VecN::<JOINTS>::new(0.0, x, 0.0);
        let trips = Trips { chain: &chain, limits: &safety, trajectory: &traj, rejoin: None };
        let trip = |now: f64, before: Option<f64>| {
            trips.check(0.0, &q(now), before.map(|b| (0, q(b))), 1, 2_000_000)
        };
        assert_eq!(
            trip(upper + 0.01, Some(upper - 0.01)),
            Some(StopCause::JointLimit { joint: 2 }),
            "leaving"
        );
        assert_eq!(
            trip(upper + 0.02, Some(upper + 0.01)),
            Some(StopCause::JointLimit { joint: 2 }),
            "going on out"
        );
        assert_eq!(trip(upper + 0.01, Some(upper + 0.02)), None, "coming back");
        assert_eq!(trip(upper + 0.01, Some(upper + 0.01)), None, "at rest outside, as after a recovery");
        assert_eq!(trip(upper + 0.01, None), Some(StopCause::JointLimit { joint: 2 }), "no history: trip");
        assert_eq!(trip(upper - 0.01, Some(upper + 0.01)), None);
    }
}
