//! The arm from a URDF (parsed with `urdf-rs`) as core's fixed-size kinematic chain: the joints
//! on the path from the base link to the tool link, fixed joints folded into the next
//! actuated joint's origin (or into the tool transform after the last one). Its collision
//! model comes from the links' `<collision>` geometry ([`capsule_radii`]): one capsule per
//! link between successive joint frames, as the planner checks them, with the radius that
//! holds every box, cylinder, capsule and sphere of the links it moves.

use std::collections::{HashMap, HashSet};

use anyhow::{bail, Context, Result};
use gpmp_core::geometry::math::{Point3, Pose, Vec3};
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
    let path = chain_path(&robot, base, tip)?;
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

/// The joints from `base` (default: the tree's root) down to `tip`, in order.
fn chain_path<'a>(
    robot: &'a urdf_rs::Robot,
    base: Option<&str>,
    tip: &str,
) -> Result<Vec<&'a urdf_rs::Joint>> {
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
    Ok(path)
}

/// The vertices of an STL file (binary or ASCII), scaled.
fn stl_vertices(path: &std::path::Path, scale: [f32; 3]) -> Result<Vec<Point3>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let scaled = |x: f32, y: f32, z: f32| Point3::new(x * scale[0], y * scale[1], z * scale[2]);
    let mut out = Vec::new();
    // Binary: an 80-byte header, a u32 count, 50 bytes a triangle (normal, three vertices,
    // attribute) — exactly that long; anything else is read as ASCII.
    let count = bytes
        .get(80..84)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
    if let Some(n) = count.filter(|n| 84 + 50 * n == bytes.len()) {
        let f = |o: usize| f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
        for t in 0..n {
            for v in 0..3 {
                let o = 84 + 50 * t + 12 + 12 * v;
                out.push(scaled(f(o), f(o + 4), f(o + 8)));
            }
        }
    } else {
        let text = std::str::from_utf8(&bytes)
            .map_err(|_| anyhow::anyhow!("{}: neither binary nor ASCII STL", path.display()))?;
        for line in text.lines() {
            let mut w = line.split_whitespace();
            if w.next() != Some("vertex") {
                continue;
            }
            let v: Vec<f32> = w.filter_map(|x| x.parse().ok()).collect();
            if v.len() != 3 {
                bail!(
                    "{}: a vertex line without three numbers: {line:?}",
                    path.display()
                );
            }
            out.push(scaled(v[0], v[1], v[2]));
        }
    }
    if out.is_empty() || out.iter().any(|p| !p.coords.iter().all(|c| c.is_finite())) {
        bail!("{}: no vertices, or one not finite", path.display());
    }
    Ok(out)
}

/// Points of a collision geometry in its link's frame, each with how far the geometry
/// reaches beyond it (a sphere's radius); cylinders' rims sampled, their radius grown so the
/// samples' polygon holds the circle; a mesh's vertices (an STL file, its name relative to
/// `dir`).
fn geometry_points(
    c: &urdf_rs::Collision,
    link: &str,
    at: &Pose,
    dir: Option<&std::path::Path>,
    out: &mut Vec<(Point3, f32)>,
) -> Result<()> {
    let pose = *at * pose_of(&c.origin);
    let mut put =
        |x: f32, y: f32, z: f32, reach: f32| out.push((pose * Point3::new(x, y, z), reach));
    match c.geometry {
        urdf_rs::Geometry::Box { size } => {
            let h = size.0.map(|v| 0.5 * v as f32);
            for k in 0..8 {
                let sign = |b: usize| if k >> b & 1 == 0 { -1.0 } else { 1.0 };
                put(sign(0) * h[0], sign(1) * h[1], sign(2) * h[2], 0.0);
            }
        }
        urdf_rs::Geometry::Cylinder { radius, length } => {
            const N: usize = 64;
            let r = radius as f32 / (std::f32::consts::PI / N as f32).cos();
            for k in 0..N {
                let a = std::f32::consts::TAU * k as f32 / N as f32;
                for z in [-0.5, 0.5] {
                    put(r * a.cos(), r * a.sin(), z * length as f32, 0.0);
                }
            }
        }
        urdf_rs::Geometry::Capsule { radius, length } => {
            for z in [-0.5, 0.5] {
                put(0.0, 0.0, z * length as f32, radius as f32);
            }
        }
        urdf_rs::Geometry::Sphere { radius } => put(0.0, 0.0, 0.0, radius as f32),
        urdf_rs::Geometry::Mesh {
            ref filename,
            scale,
        } => {
            let file = filename.strip_prefix("file://").unwrap_or(filename);
            let (Some(dir), false) = (dir, file.contains("://")) else {
                bail!(
                    "URDF link '{link}': collision mesh '{filename}': only a file path (relative to the URDF) is read, an STL"
                );
            };
            if !file.to_ascii_lowercase().ends_with(".stl") {
                bail!("URDF link '{link}': collision mesh '{filename}' is no STL file");
            }
            let s = scale.map_or([1.0; 3], |v| v.0.map(|x| x as f32));
            let vertices =
                stl_vertices(&dir.join(file), s).with_context(|| format!("URDF link '{link}'"))?;
            for v in vertices {
                out.push((pose * v, 0.0));
            }
        }
    }
    Ok(())
}

/// Distance from `p` to the segment from the origin to `end`.
fn to_segment(p: &Point3, end: &Vec3) -> f32 {
    let l2 = end.norm_squared();
    let t = if l2 > 0.0 {
        (p.coords.dot(end) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.coords - end * t).norm()
}

/// The radius of each capsule the planner puts on the arm of [`named_chain_from_urdf`] (base
/// first: the base link to the first joint, each link from its joint to the next, the last
/// from its joint to the tool), from the `<collision>` geometry of the links each moves with
/// (fixed joints folded in): the least radius about that segment that holds every box,
/// cylinder, capsule and sphere, and every vertex of a mesh (an STL file named relative to
/// `dir`, the URDF's folder; a `package://` name is refused, there being no ROS to resolve
/// it). A link without geometry gives 0 (its segment alone is checked); a URDF with no
/// geometry at all is refused.
pub fn capsule_radii(
    text: &str,
    base: Option<&str>,
    tip: &str,
    dir: Option<&std::path::Path>,
) -> Result<Vec<f32>> {
    let robot = urdf_rs::read_from_string(text).context("URDF")?;
    let path = chain_path(&robot, base, tip)?;
    let link = |name: &str| robot.links.iter().find(|l| l.name == name);
    let mut points: Vec<(Point3, f32)> = Vec::new();
    let add = |name: &str, at: &Pose, points: &mut Vec<(Point3, f32)>| -> Result<()> {
        if let Some(l) = link(name) {
            for c in &l.collision {
                geometry_points(c, name, at, dir, points)?;
            }
        }
        Ok(())
    };
    let root = path.first().map(|j| j.parent.link.as_str()).unwrap_or(tip);
    add(root, &Pose::identity(), &mut points)?;
    let mut pending = Pose::identity();
    let mut radii = Vec::new();
    let mut any = !points.is_empty();
    let radius = |points: &[(Point3, f32)], end: &Vec3| {
        points
            .iter()
            .map(|(p, reach)| to_segment(p, end) + reach)
            .fold(0.0f32, f32::max)
    };
    for j in path {
        let origin = pending * pose_of(&j.origin);
        if j.joint_type == urdf_rs::JointType::Fixed {
            pending = origin;
            add(&j.child.link, &pending, &mut points)?;
        } else {
            radii.push(radius(&points, &origin.translation.vector));
            any |= !points.is_empty();
            points.clear();
            pending = Pose::identity();
            add(&j.child.link, &pending, &mut points)?;
        }
    }
    any |= !points.is_empty();
    radii.push(radius(&points, &pending.translation.vector));
    if !any {
        bail!("URDF: no link from the base to '{tip}' has <collision> geometry: the arm would be checked as bare lines");
    }
    Ok(radii)
}

/// Reads a URDF file's capsule radii ([`capsule_radii`]).
pub fn read_capsule_radii(
    path: &std::path::Path,
    base: Option<&str>,
    tip: &str,
) -> Result<Vec<f32>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    capsule_radii(&text, base, tip, path.parent()).with_context(|| format!("in {}", path.display()))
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

    /// The shipped URDF's cylinders give the planner's reference UR5e capsules
    /// (`ArmShape::ur5e`) to a fraction of a millimetre (the rims' sampling).
    #[test]
    fn the_collision_model_of_the_shipped_urdf_is_the_reference_ur5e() {
        let radii = capsule_radii(UR5E, None, "tcp", None).unwrap();
        let want = gpmp_core::motion::collision::ArmShape::ur5e().radii;
        assert_eq!(radii.len(), 7);
        for (i, r) in radii.iter().enumerate() {
            assert!(
                r >= &want[i] && r - want[i] < 2e-4,
                "capsule {i}: {r} for {}",
                want[i]
            );
        }
        // A box is held by its corners; a sphere off the axis by its distance and radius.
        let boxed = UR5E.replacen(
            "<cylinder radius=\"0.06\" length=\"0.425\"/>",
            "<box size=\"0.1 0.08 0.425\"/>",
            1,
        );
        let r = capsule_radii(&boxed, None, "tcp", None).unwrap();
        assert!((r[2] - (0.05f32.hypot(0.04))).abs() < 1e-5, "{r:?}");
        // A mesh: every vertex of its STL, binary or ASCII, scaled. The forearm as a box of
        // 0.1 × 0.1 m cross-section over its length, in millimetres.
        let dir = std::env::temp_dir().join(format!("gpmp-urdf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let corners: Vec<[f32; 3]> = (0..8)
            .map(|k| {
                let s = |b: usize, h: f32| if k >> b & 1 == 0 { -h } else { h };
                [s(0, 50.0), s(1, 50.0), s(2, 196.1)]
            })
            .collect();
        let mut bin = vec![0u8; 80];
        bin.extend_from_slice(&3u32.to_le_bytes());
        for t in 0..3 {
            bin.extend_from_slice(&[0u8; 12]);
            for v in 0..3 {
                for c in corners[(3 * t + v) % 8] {
                    bin.extend_from_slice(&c.to_le_bytes());
                }
            }
            bin.extend_from_slice(&[0u8; 2]);
        }
        std::fs::write(dir.join("forearm.stl"), &bin).unwrap();
        let ascii: String = corners
            .iter()
            .map(|c| format!("vertex {} {} {}\n", c[0], c[1], c[2]))
            .collect();
        let solid = format!(
            "solid f\nfacet normal 0 0 1\nouter loop\n{ascii}endloop\nendfacet\nendsolid f\n"
        );
        std::fs::write(dir.join("forearm_ascii.stl"), solid).unwrap();
        for file in ["forearm.stl", "forearm_ascii.stl"] {
            let meshed = UR5E.replacen(
                "<cylinder radius=\"0.05\" length=\"0.3922\"/>",
                &format!("<mesh filename=\"{file}\" scale=\"0.001 0.001 0.001\"/>"),
                1,
            );
            let r = capsule_radii(&meshed, None, "tcp", Some(&dir)).unwrap();
            assert!((r[3] - 0.05f32.hypot(0.05)).abs() < 1e-5, "{file}: {r:?}");
        }
        let _ = std::fs::remove_dir_all(&dir);
        // A mesh only ROS could find is refused with its name; a URDF with no geometry too.
        let meshed = UR5E.replacen(
            "<cylinder radius=\"0.05\" length=\"0.1333\"/>",
            "<mesh filename=\"package://ur/wrist1.stl\"/>",
            1,
        );
        let e = format!(
            "{:#}",
            capsule_radii(&meshed, None, "tcp", None).unwrap_err()
        );
        assert!(
            e.contains("wrist_1_link") && e.contains("wrist1.stl"),
            "{e}"
        );
        let bare = "<robot name=\"bare\"><link name=\"a\"/><link name=\"b\"/><joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint></robot>";
        let e = format!("{:#}", capsule_radii(bare, None, "b", None).unwrap_err());
        assert!(e.contains("no link"), "{e}");
    }

    #[test]
    fn bad_urdfs_are_refused_with_a_reason() {
        let cases = [
            (UR5E.replace("<link name=\"forearm_link\">", "<link name=\"forearm\">"), "forearm_link"),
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
