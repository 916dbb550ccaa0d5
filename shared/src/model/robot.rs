//! The robot as a serial chain of revolute joints, loaded from a URDF (MODEL.md, "The robot").
//!
//! Fixed joints are merged into the body they hang from; anything that is not a serial chain of
//! revolute/continuous and fixed joints is refused with an error that names the element.

use nalgebra::{Matrix3, Rotation3, Vector3};
use std::collections::HashMap;
use std::path::Path;

/// What can go wrong turning a URDF into a chain.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotModelError {
    #[error("cannot read URDF {path}: {reason}")]
    Read { path: String, reason: String },
    #[error("URDF joint '{joint}' is {kind}: ftc supports revolute, continuous and fixed joints only")]
    UnsupportedJoint { joint: String, kind: String },
    #[error("URDF link '{link}' has {count} child joints ({joints}): ftc supports a serial chain only")]
    Branch { link: String, count: usize, joints: String },
    #[error("URDF joint '{joint}' names link '{link}', which the URDF does not define")]
    UnknownLink { joint: String, link: String },
    #[error("URDF has {count} root links ({links}): a serial chain has exactly one")]
    Roots { count: usize, links: String },
    #[error("URDF moving link '{link}' has no inertial (or zero mass): every moving link needs one")]
    MissingInertial { link: String },
    #[error("URDF link '{link}': inertia is not physical ({reason})")]
    InvalidInertia { link: String, reason: String },
    #[error("URDF joint '{joint}': {reason}")]
    InvalidJoint { joint: String, reason: String },
    #[error("URDF has {found} moving joints, this build handles {expected}")]
    JointCount { expected: usize, found: usize },
}

/// A revolute joint with the body it moves.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    /// The URDF joint that moves this body.
    pub joint: String,
    /// The URDF link (with fixed children merged in).
    pub link: String,
    /// Rotation of the joint frame at q = 0 relative to the parent body's frame.
    pub origin_rotation: Matrix3<f64>,
    /// Joint frame origin in the parent body's frame (m).
    pub origin_position: Vector3<f64>,
    /// Unit rotation axis in the joint frame.
    pub axis: Vector3<f64>,
    pub mass_kg: f64,
    /// Centre of mass in the joint frame (m).
    pub com_m: Vector3<f64>,
    /// Rotational inertia about the centre of mass, joint-frame axes (kg·m²).
    pub inertia_com: Matrix3<f64>,
    pub limits: JointLimits,
}

/// Joint limits from the URDF `<limit>` element (continuous joints: ±∞ position).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    pub lower_rad: f64,
    pub upper_rad: f64,
    pub effort_nm: f64,
    pub velocity_rad_s: f64,
}

/// A fixed frame attached to the last body (the tool flange).
#[derive(Clone, Debug, PartialEq)]
pub struct Tool {
    pub name: String,
    pub rotation: Matrix3<f64>,
    pub position: Vector3<f64>,
}

/// The robot: `N` moving bodies in a serial chain, base fixed in the world, gravity along −z.
#[derive(Clone, Debug, PartialEq)]
pub struct Chain<const N: usize> {
    pub name: String,
    pub bodies: [Body; N],
    pub tool: Option<Tool>,
    /// Gravity in the base frame (m/s²).
    pub gravity: Vector3<f64>,
}

/// Standard gravity along −z (MODEL.md).
pub const GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// The one link no joint has as its child: the chain's root. Every joint must name known links.
fn root<'u>(
    urdf: &'u urdf_rs::Robot,
    links: &HashMap<&str, &urdf_rs::Link>,
) -> Result<&'u str, RobotModelError> {
    for j in &urdf.joints {
        for link in [&j.parent.link, &j.child.link] {
            if !links.contains_key(link.as_str()) {
                return Err(RobotModelError::UnknownLink { joint: j.name.clone(), link: link.clone() });
            }
        }
    }
    let roots: Vec<&str> = urdf
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|name| !urdf.joints.iter().any(|j| j.child.link == *name))
        .collect();
    match roots.as_slice() {
        [one] => Ok(one),
        _ => Err(RobotModelError::Roots { count: roots.len(), links: roots.join(", ") }),
    }
}

/// A revolute (or continuous) joint and its child link as a moving body at `rot`, `pos` in the
/// previous body's frame, its limits checked; its mass and inertia come later, merged.
fn moving_body(
    joint: &urdf_rs::Joint,
    child: &urdf_rs::Link,
    rot: Matrix3<f64>,
    pos: Vector3<f64>,
) -> Result<Body, RobotModelError> {
    let axis = Vector3::from(joint.axis.xyz.0);
    let bad =
        |reason: &str| RobotModelError::InvalidJoint { joint: joint.name.clone(), reason: reason.to_owned() };
    if !(axis.norm() > 1e-9) {
        return Err(bad("its axis is zero"));
    }
    let lim = &joint.limit;
    let (lower, upper) = match joint.joint_type {
        urdf_rs::JointType::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
        _ => (lim.lower, lim.upper),
    };
    if !(lower < upper) {
        return Err(bad("its limit needs lower < upper"));
    }
    if !(lim.effort > 0.0 && lim.effort.is_finite()) {
        return Err(bad("its limit needs a positive, finite effort (N·m)"));
    }
    if !(lim.velocity > 0.0 && lim.velocity.is_finite()) {
        return Err(bad("its limit needs a positive, finite velocity (rad/s)"));
    }
    let body = Body {
        joint: joint.name.clone(),
        link: child.name.clone(),
        origin_rotation: rot,
        origin_position: pos,
        axis: axis.normalize(),
        mass_kg: 0.0,
        com_m: Vector3::zeros(),
        inertia_com: Matrix3::zeros(),
        limits: JointLimits {
            lower_rad: lower,
            upper_rad: upper,
            effort_nm: lim.effort,
            velocity_rad_s: lim.velocity,
        },
    };
    Ok(body)
}

/// The bodies with their merged masses and inertias, checked, as exactly N.
fn with_inertia<const N: usize>(bodies: Vec<(Body, Inertia)>) -> Result<[Body; N], RobotModelError> {
    if bodies.len() != N {
        return Err(RobotModelError::JointCount { expected: N, found: bodies.len() });
    }
    let mut out = Vec::with_capacity(N);
    for (mut body, inertia) in bodies {
        if !(inertia.mass > 0.0 && inertia.mass.is_finite()) {
            return Err(RobotModelError::MissingInertial { link: body.link });
        }
        check_inertia(&body.link, &inertia.about_com)?;
        body.mass_kg = inertia.mass;
        body.com_m = inertia.com;
        body.inertia_com = inertia.about_com;
        out.push(body);
    }
    let bodies: [Body; N] =
        out.try_into().map_err(|v: Vec<Body>| RobotModelError::JointCount { expected: N, found: v.len() })?;
    Ok(bodies)
}

fn pose(p: &urdf_rs::Pose) -> (Matrix3<f64>, Vector3<f64>) {
    let [r, pi, y] = p.rpy.0;
    let rot = Rotation3::from_euler_angles(r, pi, y).into_inner();
    (rot, Vector3::from(p.xyz.0))
}

/// A rigid body's inertia expressed in some frame: mass, centre of mass, inertia about the COM.
struct Inertia {
    mass: f64,
    com: Vector3<f64>,
    about_com: Matrix3<f64>,
}

impl Inertia {
    fn of_link(link: &urdf_rs::Link) -> Inertia {
        let i = &link.inertial.inertia;
        let local = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
        let (rot, com) = pose(&link.inertial.origin);
        Inertia { mass: link.inertial.mass.value, com, about_com: rot * local * rot.transpose() }
    }

    /// This inertia seen from a parent frame in which our frame sits at (rot, pos).
    fn moved(&self, rot: &Matrix3<f64>, pos: &Vector3<f64>) -> Inertia {
        Inertia {
            mass: self.mass,
            com: rot * self.com + pos,
            about_com: rot * self.about_com * rot.transpose(),
        }
    }

    /// Sum of two bodies (parallel-axis theorem about the combined COM).
    fn plus(&self, other: &Inertia) -> Inertia {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return Inertia { mass: 0.0, com: Vector3::zeros(), about_com: Matrix3::zeros() };
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shift = |b: &Inertia| {
            let d = b.com - com;
            b.about_com + b.mass * (Matrix3::identity() * d.dot(&d) - d * d.transpose())
        };
        Inertia { mass, com, about_com: shift(self) + shift(other) }
    }
}

fn check_inertia(link: &str, i: &Matrix3<f64>) -> Result<(), RobotModelError> {
    let bad = |reason: String| RobotModelError::InvalidInertia { link: link.to_owned(), reason };
    if i.iter().any(|v| !v.is_finite()) {
        return Err(bad("non-finite entry".into()));
    }
    let eig = i.symmetric_eigen().eigenvalues;
    let (a, b, c) = (eig[0], eig[1], eig[2]);
    if a <= 0.0 || b <= 0.0 || c <= 0.0 {
        return Err(bad(format!("principal inertias {a:.4}, {b:.4}, {c:.4} must all be positive")));
    }
    let tol = 1e-9 * (a + b + c);
    if a + b < c - tol || b + c < a - tol || a + c < b - tol {
        return Err(bad(format!("principal inertias {a:.4}, {b:.4}, {c:.4} break the triangle inequality")));
    }
    Ok(())
}

impl<const N: usize> Chain<N> {
    /// Reads and checks a URDF file.
    pub fn from_urdf_file(path: &Path) -> Result<Self, RobotModelError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| RobotModelError::Read { path: path.display().to_string(), reason: e.to_string() })?;
        Self::from_urdf_str(&text).map_err(|e| match e {
            RobotModelError::Read { reason, .. } => {
                RobotModelError::Read { path: path.display().to_string(), reason }
            }
            other => other,
        })
    }

    /// Parses and checks URDF text.
    pub fn from_urdf_str(text: &str) -> Result<Self, RobotModelError> {
        let urdf = urdf_rs::read_from_string(text)
            .map_err(|e| RobotModelError::Read { path: "<text>".into(), reason: e.to_string() })?;
        Self::from_urdf(&urdf)
    }

    /// Walks the URDF tree from its root into a serial chain.
    pub fn from_urdf(urdf: &urdf_rs::Robot) -> Result<Self, RobotModelError> {
        let links: HashMap<&str, &urdf_rs::Link> = urdf.links.iter().map(|l| (l.name.as_str(), l)).collect();

        // Moving bodies found so far, each with its merged inertia.
        let mut bodies: Vec<(Body, Inertia)> = Vec::new();
        let mut tool: Option<Tool> = None;
        // Pose of the current link in the frame of the current moving body (or the base).
        let mut at = (Matrix3::identity(), Vector3::zeros());
        let mut link = root(urdf, &links)?;
        loop {
            let children: Vec<&urdf_rs::Joint> =
                urdf.joints.iter().filter(|j| j.parent.link == link).collect();
            let joint = match children.as_slice() {
                [] => break,
                [j] => *j,
                many => {
                    return Err(RobotModelError::Branch {
                        link: link.to_owned(),
                        count: many.len(),
                        joints: many.iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", "),
                    })
                }
            };
            let child = links[joint.child.link.as_str()];
            let (rot, pos) = pose(&joint.origin);
            let (rot, pos) = (at.0 * rot, at.0 * pos + at.1);
            match joint.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let body = moving_body(joint, child, rot, pos)?;
                    bodies.push((body, Inertia::of_link(child)));
                    at = (Matrix3::identity(), Vector3::zeros());
                }
                urdf_rs::JointType::Fixed => {
                    if let Some((_, inertia)) = bodies.last_mut() {
                        *inertia = inertia.plus(&Inertia::of_link(child).moved(&rot, &pos));
                    }
                    if !bodies.is_empty() {
                        tool = Some(Tool { name: child.name.clone(), rotation: rot, position: pos });
                    }
                    at = (rot, pos);
                }
                ref other => {
                    return Err(RobotModelError::UnsupportedJoint {
                        joint: joint.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    })
                }
            }
            link = child.name.as_str();
        }

        let bodies = with_inertia::<N>(bodies)?;
        Ok(Chain { name: urdf.name.clone(), bodies, tool, gravity: GRAVITY })
    }

    /// Effort limits (N·m), joint order.
    pub fn effort_limits(&self) -> [f64; N] {
        std::array::from_fn(|i| self.bodies[i].limits.effort_nm)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LINK: &str = r#"<inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>"#;
    const LIMIT: &str = r#"<limit lower="-1" upper="1" effort="10" velocity="2"/>"#;

    fn link(name: &str) -> String {
        format!(r#"<link name="{name}">{LINK}</link>"#)
    }

    fn joint(name: &str, kind: &str, parent: &str, child: &str) -> String {
        format!(
            r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><axis xyz="0 0 1"/>{LIMIT}</joint>"#
        )
    }

    fn robot(body: &str) -> String {
        format!(r#"<robot name="t">{body}</robot>"#)
    }

    fn two_link(kind2: &str) -> String {
        robot(&format!(
            "{}{}{}{}{}",
            link("base"),
            link("a"),
            link("b"),
            joint("j1", "revolute", "base", "a"),
            joint("j2", kind2, "a", "b")
        ))
    }

    #[test]
    fn loads_a_serial_chain() {
        let c = Chain::<2>::from_urdf_str(&two_link("revolute")).unwrap();
        assert_eq!(c.bodies[1].joint, "j2");
        assert_eq!(c.bodies[0].limits.effort_nm, 10.0);
        assert!(Chain::<2>::from_urdf_str(&two_link("continuous")).is_ok());
    }

    #[test]
    fn refuses_unsupported_joints_by_name() {
        for kind in ["floating", "prismatic", "planar"] {
            let err = Chain::<2>::from_urdf_str(&two_link(kind)).unwrap_err();
            assert_eq!(err, RobotModelError::UnsupportedJoint { joint: "j2".into(), kind: kind.into() });
            assert!(err.to_string().contains("'j2'"), "{err}");
        }
    }

    #[test]
    fn refuses_a_branch() {
        let text = robot(&format!(
            "{}{}{}{}{}",
            link("base"),
            link("a"),
            link("b"),
            joint("j1", "revolute", "base", "a"),
            joint("j2", "revolute", "base", "b")
        ));
        let err = Chain::<2>::from_urdf_str(&text).unwrap_err();
        assert!(matches!(err, RobotModelError::Branch { ref link, count: 2, .. } if link == "base"), "{err}");
    }

    #[test]
    fn refuses_a_moving_link_without_inertial() {
        let text = robot(&format!(
            r#"{}{}<link name="b"/>{}{}"#,
            link("base"),
            link("a"),
            joint("j1", "revolute", "base", "a"),
            joint("j2", "revolute", "a", "b")
        ));
        let err = Chain::<2>::from_urdf_str(&text).unwrap_err();
        assert_eq!(err, RobotModelError::MissingInertial { link: "b".into() });
    }

    #[test]
    fn refuses_bad_limits_inertia_counts_and_links() {
        let no_effort = two_link("revolute").replace(r#"effort="10""#, r#"effort="0""#);
        assert!(matches!(
            Chain::<2>::from_urdf_str(&no_effort).unwrap_err(),
            RobotModelError::InvalidJoint { .. }
        ));
        let bad_inertia = two_link("revolute").replacen(r#"izz="0.1""#, r#"izz="0.5""#, 2);
        assert!(matches!(
            Chain::<2>::from_urdf_str(&bad_inertia).unwrap_err(),
            RobotModelError::InvalidInertia { .. }
        ));
        assert_eq!(
            Chain::<3>::from_urdf_str(&two_link("revolute")).unwrap_err(),
            RobotModelError::JointCount { expected: 3, found: 2 }
        );
        let unknown = two_link("revolute").replace(r#"<child link="b"/>"#, r#"<child link="zz"/>"#);
        assert!(matches!(
            Chain::<2>::from_urdf_str(&unknown).unwrap_err(),
            RobotModelError::UnknownLink { .. }
        ));
        assert!(matches!(Chain::<2>::from_urdf_str("<robot").unwrap_err(), RobotModelError::Read { .. }));
    }

    #[test]
    fn merges_fixed_children_into_their_body() {
        let text = robot(&format!(
            r#"{}{}{}{}{}{}<joint name="t" type="fixed"><parent link="b"/><child link="tool"/><origin xyz="1 0 0"/></joint>"#,
            link("base"),
            link("a"),
            link("b"),
            link("tool"),
            joint("j1", "revolute", "base", "a"),
            joint("j2", "revolute", "a", "b")
        ));
        let c = Chain::<2>::from_urdf_str(&text).unwrap();
        assert_eq!(c.bodies[1].mass_kg, 2.0);
        assert!((c.bodies[1].com_m.x - 0.5).abs() < 1e-12);
        assert_eq!(c.tool.as_ref().map(|t| t.name.as_str()), Some("tool"));
    }
}
