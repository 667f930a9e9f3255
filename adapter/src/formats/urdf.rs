//! The arm from a URDF (parsed with `urdf-rs`) as core's fixed-size kinematic chain: the joints
//! on the path from the base link to the tool link, fixed joints folded into the next
//! actuated joint's origin (or into the tool transform after the last one).

use std::collections::{HashMap, HashSet};

use anyhow::{bail, Context, Result};
use gpmp_core::geometry::math::{Pose, Vec3};
use gpmp_core::motion::kinematics::{Chain, Joint, JointKind, MAX_JOINTS};
use nalgebra::{Translation3, UnitQuaternion};

fn pose_of(o: &urdf_rs::Pose) -> Pose {
    let (x, r) = (o.xyz.0, o.rpy.0);
    // URDF rpy: roll about x, then pitch about y, then yaw about z, all fixed axes.
    Pose::from_parts(
        Translation3::new(x[0] as f32, x[1] as f32, x[2] as f32),
        UnitQuaternion::from_euler_angles(r[0] as f32, r[1] as f32, r[2] as f32),
    )
}

/// The chain from `base` (default: the tree's root) to `tip`, mounted at `world_from_base`.
pub fn chain_from_urdf(
    text: &str,
    base: Option<&str>,
    tip: &str,
    world_from_base: Pose,
) -> Result<Chain> {
    Ok(named_chain_from_urdf(text, base, tip, world_from_base)?.0)
}

/// [`chain_from_urdf`], with the URDF names of the chain's actuated joints, base to tip.
pub fn named_chain_from_urdf(
    text: &str,
    base: Option<&str>,
    tip: &str,
    world_from_base: Pose,
) -> Result<(Chain, Vec<String>)> {
    let robot = urdf_rs::read_from_string(text).context("URDF")?;
    let links: HashSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    let mut parent_of: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    for j in &robot.joints {
        for l in [&j.parent.link, &j.child.link] {
            if !links.contains(l.as_str()) {
                bail!("URDF joint '{}': link '{}' is not defined", j.name, l);
            }
        }
        if parent_of.insert(j.child.link.as_str(), j).is_some() {
            bail!(
                "URDF link '{}': more than one joint leads to it (a loop, not a tree)",
                j.child.link
            );
        }
    }
    if !links.contains(tip) {
        bail!("URDF: tool link '{tip}' is not defined");
    }
    // Walk up from the tip; a walk longer than the joint count has gone round a loop.
    let mut path = Vec::new();
    let mut link = tip;
    let mut seen = HashSet::new();
    loop {
        if Some(link) == base {
            break;
        }
        let Some(j) = parent_of.get(link) else {
            if let Some(b) = base {
                bail!("URDF: link '{tip}' does not hang below link '{b}'");
            }
            break;
        };
        if !seen.insert(j.name.as_str()) || path.len() > robot.joints.len() {
            bail!("URDF: the joints above '{tip}' form a loop");
        }
        path.push(*j);
        link = j.parent.link.as_str();
    }
    path.reverse();
    let mut joints: Vec<Joint> = Vec::new();
    let mut names: Vec<String> = Vec::new();
    let mut pending = Pose::identity();
    for j in path {
        let origin = pending * pose_of(&j.origin);
        let kind = match j.joint_type {
            urdf_rs::JointType::Fixed => {
                pending = origin;
                continue;
            }
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => JointKind::Revolute,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            ref other => bail!(
                "URDF joint '{}': type {other:?} is not supported in an arm chain",
                j.name
            ),
        };
        let l = &j.limit;
        let continuous = j.joint_type == urdf_rs::JointType::Continuous;
        if !(l.velocity > 0.0) {
            bail!("URDF joint '{}': no <limit> with a velocity", j.name);
        }
        if !continuous && !(l.lower < l.upper) {
            bail!("URDF joint '{}': <limit> needs lower < upper", j.name);
        }
        let (lower, upper) = if continuous {
            (-std::f32::consts::TAU, std::f32::consts::TAU)
        } else {
            (l.lower as f32, l.upper as f32)
        };
        let a = j.axis.xyz.0;
        names.push(j.name.clone());
        joints.push(Joint {
            kind,
            origin,
            axis: Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32),
            lower,
            upper,
            max_velocity: l.velocity as f32,
        });
        pending = Pose::identity();
    }
    if joints.len() > MAX_JOINTS {
        bail!("URDF: {} actuated joints from base to '{tip}', more than core's capacity of {MAX_JOINTS}", joints.len());
    }
    let chain = Chain::new(world_from_base, &joints, pending).context("URDF")?;
    // A UR5e gets its closed-form IK; any other chain is solved numerically.
    Ok((
        gpmp_core::motion::kinematics::with_ur5e_closed_form(chain),
        names,
    ))
}

/// Reads a URDF file into a chain and its actuated joints' names.
pub fn read(
    path: &std::path::Path,
    base: Option<&str>,
    tip: &str,
    world_from_base: Pose,
) -> Result<(Chain, Vec<String>)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    named_chain_from_urdf(&text, base, tip, world_from_base)
        .with_context(|| format!("in {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    const UR5E: &str = include_str!("../../robots/ur5e_gripper.urdf");

    #[test]
    fn the_shipped_urdf_is_the_dh_arm() {
        let chain = chain_from_urdf(UR5E, None, "tcp", Pose::identity()).unwrap();
        assert_eq!(chain.dof(), 6);
        assert!(
            chain.analytic().is_some(),
            "the shipped UR5e gets the closed form"
        );
        // A longer upper arm is no UR5e: numeric IK.
        let stretched = UR5E.replacen("xyz=\"-0.425 0 0\"", "xyz=\"-0.45 0 0\"", 1);
        assert_ne!(stretched, UR5E);
        let other = chain_from_urdf(&stretched, None, "tcp", Pose::identity()).unwrap();
        assert!(other.analytic().is_none());
        let dh = gpmp_core::motion::kinematics::ur5e(
            Pose::identity(),
            Pose::translation(0.0, 0.0, 0.15),
        );
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        for _ in 0..100 {
            let q: Vec<f32> = (0..6).map(|_| rng.random_range(-3.0..3.0)).collect();
            let (a, b) = (chain.fk(&q), dh.fk(&q));
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-5);
            assert!(a.rotation.angle_to(&b.rotation) < 1e-4);
        }
    }

    #[test]
    fn bad_urdfs_are_refused_with_a_reason() {
        let cases = [
            (UR5E.replace("<link name=\"forearm_link\"/>", ""), "forearm_link"),
            (UR5E.replacen("<limit lower=\"-6.283185\" upper=\"6.283185\" effort=\"150\" velocity=\"3.141593\"/>", "", 1), "limit"),
            (UR5E.replace("<parent link=\"base_link\"/>", "<parent link=\"wrist_3_link\"/>"), "loop"),
        ];
        for (text, want) in cases {
            let e = format!(
                "{:#}",
                chain_from_urdf(&text, None, "tcp", Pose::identity()).unwrap_err()
            );
            assert!(e.contains(want), "wanted {want:?} in {e:?}");
        }
        assert!(format!(
            "{:#}",
            chain_from_urdf(UR5E, None, "nope", Pose::identity()).unwrap_err()
        )
        .contains("nope"));
        // Nine actuated joints in a row: more than core holds.
        let mut long = String::from("<robot name=\"long\"><link name=\"l0\"/>");
        for i in 1..=9 {
            long += &format!("<link name=\"l{i}\"/><joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{}\"/><child link=\"l{i}\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>", i - 1);
        }
        long += "</robot>";
        assert!(format!(
            "{:#}",
            chain_from_urdf(&long, None, "l9", Pose::identity()).unwrap_err()
        )
        .contains("capacity"));
        assert!(chain_from_urdf("<robot", None, "tcp", Pose::identity()).is_err());
    }
}
