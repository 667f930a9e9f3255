//! The world's response to the arm for the HIL drives: the jaws close on a true object that lies
//! between them (the segment across the tool centre point along the closing axis meets it;
//! they stop at its width across the jaws, and it slides until it is centred between them), a
//! held object moves with the tool, and it stays where the jaws let it go.

use gpmp_core::geometry::distance::gjk_distance;
use gpmp_core::geometry::math::{Point3, Pose, Vec3};
use gpmp_core::geometry::object::{Object, ObjectSet};
use gpmp_core::geometry::ray::Ray;
use gpmp_core::motion::collision::{capsules, ArmShape, Capsule, MAX_CAPSULES};
use gpmp_core::motion::kinematics::Chain;

/// Jaws this much wider than the object let it go (m).
const RELEASE_GAP: f32 = 0.005;
/// Jaws within this of the object's width hold it (m).
const HOLD_GAP: f32 = 0.002;
/// Contacts kept in full (the count goes on past them).
const MAX_CONTACTS: usize = 64;

/// A run of consecutive world steps in which the same part met the same true object.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Contact {
    /// What met what ("capsule 6 met object 0", "the held object 1 met object 2").
    pub what: String,
    /// Steps it lasted.
    pub steps: usize,
    /// Tool position at its first step (m, world).
    pub tool: [f32; 3],
    /// Jaw opening then (m).
    pub jaw: f32,
    /// The object held then.
    pub held: Option<usize>,
    /// The object between the jaws then (not a collision itself).
    pub between: Option<usize>,
}

/// The true objects and what the gripper holds.
#[derive(Clone, Debug)]
pub struct Physics {
    /// The true objects.
    pub truth: ObjectSet,
    chain: Chain,
    /// The object held, its pose in the tool frame and its width across the jaws.
    held: Option<(usize, Pose, f32)>,
    /// Grasps that took an object.
    pub grasps: usize,
    shape: ArmShape,
    /// Steps in which the arm, or the object it holds, met another true object.
    pub collisions: usize,
    /// The first of them, described.
    pub first_collision: Option<String>,
    /// The contacts, run by run (the first [`MAX_CONTACTS`]).
    pub contacts: Vec<Contact>,
    /// Whether the last step was one of the last contact's run.
    in_contact: bool,
}

/// Width of object `o`'s primitives across direction `y` (unit).
pub fn width_along(truth: &ObjectSet, o: usize, y: &Vec3) -> f32 {
    truth
        .get(o)
        .primitives()
        .map(|p| (p.support(y) - p.support(&-y)).dot(y))
        .fold(0.0, f32::max)
}

/// Object `o` as closing jaws at `tool` leave it: slid along their closing axis until it is
/// centred between them (a parallel gripper's fingers meet it at the same time).
pub fn centred_between_jaws(truth: &ObjectSet, o: usize, tool: &Pose) -> Object {
    let y = tool.rotation * Vec3::y();
    let obj = truth.get(o);
    let (min, max) = obj
        .primitives()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (
                lo.min(p.support(&-y).coords.dot(&y)),
                hi.max(p.support(&y).coords.dot(&y)),
            )
        });
    if !(min.is_finite() && max.is_finite()) {
        return obj.clone();
    }
    let off = 0.5 * (min + max) - tool.translation.vector.dot(&y);
    obj.translated(&(-y * off))
}

/// The true object between jaws `jaw` apart at `tool` (the `jaw`-wide segment across the tool
/// centre point, along the jaws' closing axis, meets it), and its width across them: where
/// closing jaws stop, and what a gripper reports after closing on it.
pub fn between_jaws(truth: &ObjectSet, tool: &Pose, jaw: f32) -> Option<(usize, f32)> {
    let tcp: Point3 = tool.translation.vector.into();
    let y = tool.rotation * Vec3::y();
    let from = tcp - y * (0.5 * jaw);
    let ray = Ray::new(from, y);
    let o = (0..truth.len()).find(|&o| {
        truth.get(o).primitives().any(|p| {
            p.contains(&tcp) || p.contains(&from) || p.ray_entry(&ray).is_some_and(|t| t <= jaw)
        })
    })?;
    Some((o, width_along(truth, o, &y)))
}

impl Physics {
    /// The world of `truth` for an arm of `chain` with collision shape `shape`.
    pub fn new(truth: ObjectSet, chain: Chain, shape: ArmShape) -> Self {
        Self {
            truth,
            chain,
            held: None,
            grasps: 0,
            shape,
            collisions: 0,
            first_collision: None,
            contacts: Vec::new(),
            in_contact: false,
        }
    }

    /// Whether the arm at `q` with the jaws `jaw` apart, or the object it holds, meets a true
    /// object (other than the one held, or the one the jaws are round); counted.
    fn check_collision(&mut self, q: &[f32], tool: &Pose, jaw: f32, round: Option<usize>) {
        let mut caps = [Capsule {
            a: Point3::origin(),
            b: Point3::origin(),
            radius: 0.0,
        }; MAX_CAPSULES];
        let n = capsules(&self.chain, &self.shape.opened(jaw), q, &mut caps);
        let held = self.held.map(|h| h.0).or(round);
        let hit = (0..self.truth.len())
            .filter(|&o| Some(o) != held)
            .find_map(|o| {
                let t = self.truth.get(o);
                let arm = caps[..n]
                    .iter()
                    .position(|c| t.primitives().any(|p| gjk_distance(c, &p) <= 0.0))
                    .map(|c| format!("capsule {c} met object {o}"));
                arm.or_else(|| {
                    let h = self.held.map(|h| h.0)?;
                    let carried = self.truth.get(h);
                    t.primitives()
                        .any(|p| carried.primitives().any(|c| gjk_distance(&c, &p) <= 0.0))
                        .then(|| format!("the held object {h} met object {o}"))
                })
            });
        let Some(what) = hit else {
            self.in_contact = false;
            return;
        };
        self.collisions += 1;
        self.first_collision.get_or_insert_with(|| what.clone());
        let full = self.contacts.len() >= MAX_CONTACTS;
        match self.contacts.last_mut() {
            Some(c) if self.in_contact && c.what == what => c.steps += 1,
            _ if full => {}
            _ => {
                let t = tool.translation.vector;
                self.contacts.push(Contact {
                    what,
                    steps: 1,
                    tool: [t.x, t.y, t.z],
                    jaw,
                    held: self.held.map(|h| h.0),
                    between: round,
                })
            }
        }
        self.in_contact = true;
    }

    /// The object held, if any.
    pub fn held(&self) -> Option<usize> {
        self.held.map(|h| h.0)
    }

    /// One step with the arm at `q` and the jaws `jaw` apart: moves a held object with the
    /// tool, takes or lets go of one. Returns the width below which the jaws cannot close (an
    /// object between them), if any.
    pub fn step(&mut self, q: &[f32], jaw: f32) -> Option<f32> {
        let tool = self.chain.fk(q);
        let between = self.move_world(&tool, jaw);
        // The jaws' own object is between them, not in their way.
        self.check_collision(q, &tool, jaw, between.map(|b| b.0));
        between.map(|b| b.1)
    }

    /// Moves the held object with the tool, lets it go or takes one; the object held or
    /// between the jaws, and its width across them.
    fn move_world(&mut self, tool: &Pose, jaw: f32) -> Option<(usize, f32)> {
        if let Some((i, tool_from_object, w)) = self.held {
            if jaw <= w + RELEASE_GAP {
                self.truth.get_mut(i).pose = tool * tool_from_object;
                return Some((i, w));
            }
            // Let go: it stays where it is, between the jaws until they have left it.
            self.held = None;
        }
        let (inside, w) = between_jaws(&self.truth, tool, jaw)?;
        if jaw <= w + HOLD_GAP {
            let centred = centred_between_jaws(&self.truth, inside, tool);
            *self.truth.get_mut(inside) = centred;
            self.held = Some((inside, tool.inverse() * self.truth.get(inside).pose, w));
            self.grasps += 1;
        }
        Some((inside, w))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gpmp_core::geometry::object::Object;
    use gpmp_core::geometry::primitive::{Primitive, Shape};

    /// A one-joint "arm" whose tool is the prismatic joint's position along x, jaws along y.
    fn slider() -> Chain {
        use gpmp_core::motion::kinematics::{Joint, JointKind};
        let j = Joint {
            kind: JointKind::Prismatic,
            origin: Pose::identity(),
            axis: Vec3::x(),
            lower: -1.0,
            upper: 1.0,
            max_velocity: 1.0,
        };
        Chain::new(Pose::identity(), &[j], Pose::identity()).unwrap()
    }

    #[test]
    fn jaws_close_on_an_object_between_them_carry_it_and_let_it_go() {
        let cube = Object::single(Primitive::new(
            Shape::Box {
                size: [0.04, 0.06, 0.04],
            },
            Pose::translation(0.3, 0.04, 0.0),
        ));
        let mut set = ObjectSet::new();
        set.push(cube).unwrap();
        let mut w = Physics::new(set, slider(), ArmShape::ur5e());
        // Far away, or beside it along the approach: nothing between the jaws.
        assert_eq!(w.step(&[0.0], 0.10), None);
        assert_eq!(w.step(&[0.3 - 0.035], 0.10), None);
        // The tool centre 1 cm beside the box (across the jaws), jaws 10 cm apart: the box is
        // between them though the tool centre is not inside it.
        let stop = w.step(&[0.3], 0.10).unwrap();
        assert!((stop - 0.06).abs() < 1e-4, "{stop}");
        assert_eq!(w.held(), None);
        // Closed on it: held, slid across the jaws until centred between them, and it moves
        // with the tool.
        w.step(&[0.3], 0.061);
        assert_eq!(w.held(), Some(0));
        w.step(&[0.5], 0.061);
        let p = w.truth.get(0).pose.translation.vector;
        let tcp = slider().fk(&[0.5]).translation.vector;
        assert!((p.x - 0.5).abs() < 1e-4, "{p:?}");
        assert!(
            (p.y - tcp.y).abs() < 1e-4,
            "{p:?} against the tool at {tcp:?}"
        );
        assert!(
            (tcp.y - 0.04).abs() > 0.005,
            "the tool is beside the box's centre"
        );
        // Opened: let go where it is, still between the jaws (not met by them) until they
        // have left it.
        let before = w.collisions;
        let stop = w.step(&[0.5], 0.08).unwrap();
        assert!((stop - 0.06).abs() < 1e-4, "{stop}");
        assert_eq!(w.held(), None);
        assert_eq!(
            w.step(&[0.5], 0.09).map(|s| (s - 0.06).abs() < 1e-4),
            Some(true)
        );
        assert_eq!(w.collisions, before, "{:?}", w.contacts);
        w.step(&[0.0], 0.08);
        assert!((w.truth.get(0).pose.translation.vector.x - 0.5).abs() < 1e-4);
        assert_eq!(w.grasps, 1);
    }
}
