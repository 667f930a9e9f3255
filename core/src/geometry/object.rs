//! Objects: rigid sets of primitives (Eq. 3.1), and the fixed-capacity set of known objects.

use crate::geometry::distance::gjk_distance;
use crate::geometry::math::{Aabb, Point3, Pose, Vec3};
use crate::geometry::primitive::{Primitive, ShapeError};

/// Most primitives one object is made of.
pub const MAX_PARTS: usize = 4;
/// Most objects a scene holds.
pub const MAX_OBJECTS: usize = 32;

/// One primitive of an object: its shape and its constant pose `M_j` in the object frame.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Part {
    /// The primitive in the object's frame.
    pub local: Primitive,
}

/// A rigid object: a pose and primitives fixed in its frame.
///
/// A *fixture* (a shelf rack, 3.8's cabinet) is known structure the robot never moves: it
/// blocks rays, placements and the arm like any object, but no action picks it and tasks do
/// not count it among the objects to handle.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "ObjectFields")
)]
pub struct Object {
    /// `world_from_object`.
    pub pose: Pose,
    parts: heapless::Vec<Part, MAX_PARTS>,
    #[cfg_attr(feature = "serde", serde(default))]
    fixed: bool,
}

/// Why stored objects (a checkpoint's) do not make an object or a set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObjectError {
    /// An object of no primitive.
    NoParts,
    /// A pose that is not finite, or whose rotation is not a unit quaternion.
    BadPose,
    /// A primitive's shape.
    BadShape(ShapeError),
    /// A set with another number of tracks than objects.
    TrackCount {
        /// Objects.
        objects: usize,
        /// Tracks.
        tracks: usize,
    },
    /// A track given twice (or the next one to give already in use).
    DuplicateTrack(Track),
}

impl core::fmt::Display for ObjectError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ObjectError::NoParts => write!(f, "an object needs at least one primitive"),
            ObjectError::BadPose => {
                write!(f, "a pose must be finite, its rotation a unit quaternion")
            }
            ObjectError::BadShape(e) => write!(f, "a primitive's shape: {e}"),
            ObjectError::TrackCount { objects, tracks } => {
                write!(f, "{objects} objects but {tracks} tracks")
            }
            ObjectError::DuplicateTrack(t) => write!(f, "track {t} is given twice"),
        }
    }
}

impl core::error::Error for ObjectError {}

/// Whether `p` is finite with a rotation of unit length (within 1e-3).
#[cfg(feature = "serde")]
fn pose_ok(p: &Pose) -> bool {
    let q = p.rotation.quaternion();
    p.translation.vector.iter().all(|c| c.is_finite())
        && q.coords.iter().all(|c| c.is_finite())
        && libm::fabsf(q.norm() - 1.0) < 1e-3
}

/// An object's stored fields, checked into an [`Object`].
#[cfg(feature = "serde")]
#[derive(serde::Deserialize)]
struct ObjectFields {
    pose: Pose,
    parts: heapless::Vec<Part, MAX_PARTS>,
    #[serde(default)]
    fixed: bool,
}

#[cfg(feature = "serde")]
impl TryFrom<ObjectFields> for Object {
    type Error = ObjectError;
    fn try_from(f: ObjectFields) -> Result<Self, ObjectError> {
        if f.parts.is_empty() {
            return Err(ObjectError::NoParts);
        }
        if !pose_ok(&f.pose) || f.parts.iter().any(|p| !pose_ok(&p.local.pose)) {
            return Err(ObjectError::BadPose);
        }
        for p in &f.parts {
            p.local.shape.validate().map_err(ObjectError::BadShape)?;
        }
        let renormalized = |mut p: Pose| {
            p.rotation.renormalize();
            p
        };
        let mut parts = f.parts;
        for p in parts.iter_mut() {
            p.local.pose = renormalized(p.local.pose);
        }
        Ok(Self {
            pose: renormalized(f.pose),
            parts,
            fixed: f.fixed,
        })
    }
}

/// The object would have more than [`MAX_PARTS`] primitives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TooManyParts;

impl Object {
    /// An object of one primitive, whose frame is the primitive's.
    pub fn single(p: Primitive) -> Self {
        let mut parts = heapless::Vec::new();
        // The first part of an empty object: MAX_PARTS ≥ 1.
        let _ = parts.push(Part {
            local: Primitive::new(p.shape, Pose::identity()),
        });
        Self {
            pose: p.pose,
            parts,
            fixed: false,
        }
    }

    /// An object at `pose` made of primitives given in its own frame.
    pub fn from_parts(pose: Pose, local: &[Primitive]) -> Result<Self, TooManyParts> {
        let mut parts = heapless::Vec::new();
        for p in local {
            parts.push(Part { local: *p }).map_err(|_| TooManyParts)?;
        }
        Ok(Self {
            pose,
            parts,
            fixed: false,
        })
    }

    /// A fixture at `pose` made of primitives given in its own frame: structure never moved.
    pub fn fixture(pose: Pose, local: &[Primitive]) -> Result<Self, TooManyParts> {
        let mut o = Self::from_parts(pose, local)?;
        o.fixed = true;
        Ok(o)
    }

    /// Whether it is a fixture (never picked).
    pub fn is_fixed(&self) -> bool {
        self.fixed
    }

    /// Adds primitive `p` (given in the world frame) as a part that moves with the object.
    pub fn push_part(&mut self, p: Primitive) -> Result<(), TooManyParts> {
        let local = Primitive::new(p.shape, self.pose.inverse() * p.pose);
        self.parts.push(Part { local }).map_err(|_| TooManyParts)
    }

    /// How many primitives it has.
    pub fn part_count(&self) -> usize {
        self.parts.len()
    }

    /// Its `i`-th primitive in the world frame.
    pub fn primitive(&self, i: usize) -> Primitive {
        let l = &self.parts[i].local;
        Primitive::new(l.shape, self.pose * l.pose)
    }

    /// Its primitives in the world frame.
    pub fn primitives(&self) -> impl Iterator<Item = Primitive> + '_ {
        (0..self.parts.len()).map(move |i| self.primitive(i))
    }

    /// World bounding box.
    pub fn aabb(&self) -> Aabb {
        let mut b = Aabb::empty();
        for p in self.primitives() {
            b = b.union(&p.aabb());
        }
        b
    }

    /// A ball around the whole object.
    pub fn bounding_ball(&self) -> (Point3, f32) {
        let bb = self.aabb();
        let c = nalgebra::center(&bb.min, &bb.max);
        let r = self
            .primitives()
            .map(|p| {
                let (pc, pr) = p.bounding_ball();
                (pc - c).norm() + pr
            })
            .fold(0.0f32, f32::max);
        (c, r)
    }

    /// The same object moved by a world translation.
    pub fn translated(&self, d: &Vec3) -> Object {
        let mut o = self.clone();
        o.pose.translation.vector += d;
        o
    }

    /// Whether a world point lies inside one of its primitives.
    pub fn contains(&self, p: &Point3) -> bool {
        self.primitives().any(|q| q.contains(p))
    }
}

/// How far apart (m) one object's bottom and another's top may be for the first to rest on the
/// second, and how far their outlines must overlap.
pub const RESTING_GAP: f32 = 0.02;

/// An object resting on `k`: one whose bottom lies within [`RESTING_GAP`] of `k`'s top, above
/// the middle of `k`, and whose outline seen from above overlaps `k`'s by at least that much
/// both ways (world z up; the objects' bounding boxes). A pick of `k` would carry it along, so
/// the planner leaves `k` until it is gone. Fixtures carry nothing and rest on nothing here.
///
/// ```
/// use gpmp_core::geometry::object::{resting_on, Object, ObjectSet};
/// use gpmp_core::{Pose, Primitive, Shape};
///
/// let boxed = |size: [f32; 3], z: f32| {
///     Object::single(Primitive::new(Shape::Box { size }, Pose::translation(0.5, 0.2, z)))
/// };
/// let mut set = ObjectSet::new();
/// let below = set.push(boxed([0.2, 0.15, 0.06], 0.03)).unwrap();
/// let above = set.push(boxed([0.08, 0.1, 0.1], 0.11)).unwrap();
/// assert_eq!(resting_on(&set, below), Some(above));
/// assert_eq!(resting_on(&set, above), None);
/// ```
pub fn resting_on(objects: &ObjectSet, k: ObjectId) -> Option<ObjectId> {
    let base = objects.get(k);
    if base.is_fixed() {
        return None;
    }
    let b = base.aabb();
    let middle = 0.5 * (b.min.z + b.max.z);
    let overlap = |lo: f32, hi: f32, lo2: f32, hi2: f32| hi.min(hi2) - lo.max(lo2) >= RESTING_GAP;
    (0..objects.len()).find(|&j| {
        let o = objects.get(j);
        let a = o.aabb();
        j != k
            && !o.is_fixed()
            && (a.min.z - b.max.z).abs() <= RESTING_GAP
            && a.min.z > middle
            && overlap(a.min.x, a.max.x, b.min.x, b.max.x)
            && overlap(a.min.y, a.max.y, b.min.y, b.max.y)
    })
}

/// Surface-to-surface distance between two objects: the least over their primitive pairs
/// (0 when they touch or overlap).
pub fn object_distance(a: &Object, b: &Object) -> f32 {
    let mut d = f32::INFINITY;
    for p in a.primitives() {
        for q in b.primitives() {
            d = d.min(gjk_distance(&p, &q));
        }
    }
    d
}

/// `min(object_distance(a, b), cap)`, skipping GJK when the bounding balls are already `cap`
/// apart (then the true distance is too, so the result is the same).
pub fn object_distance_capped(a: &Object, b: &Object, cap: f32) -> f32 {
    let (ca, ra) = a.bounding_ball();
    let (cb, rb) = b.bounding_ball();
    if (ca - cb).norm() - ra - rb >= cap {
        return cap;
    }
    object_distance(a, b).min(cap)
}

/// The set of objects the belief knows, indexed by [`ObjectId`]. Each object also has a
/// [`Track`], given when it is added and never reused: an index changes only when an object
/// before it leaves the set ([`ObjectSet::remove`]); its track never does.
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "ObjectSetFields")
)]
pub struct ObjectSet {
    objects: heapless::Vec<Object, MAX_OBJECTS>,
    tracks: heapless::Vec<Track, MAX_OBJECTS>,
    next_track: Track,
}

/// A set's stored fields, checked into an [`ObjectSet`]: one track per object, none twice.
#[cfg(feature = "serde")]
#[derive(serde::Deserialize)]
struct ObjectSetFields {
    objects: heapless::Vec<Object, MAX_OBJECTS>,
    tracks: heapless::Vec<Track, MAX_OBJECTS>,
    next_track: Track,
}

#[cfg(feature = "serde")]
impl TryFrom<ObjectSetFields> for ObjectSet {
    type Error = ObjectError;
    fn try_from(f: ObjectSetFields) -> Result<Self, ObjectError> {
        if f.tracks.len() != f.objects.len() {
            return Err(ObjectError::TrackCount {
                objects: f.objects.len(),
                tracks: f.tracks.len(),
            });
        }
        for (i, t) in f.tracks.iter().enumerate() {
            if f.tracks[..i].contains(t) || *t == f.next_track {
                return Err(ObjectError::DuplicateTrack(*t));
            }
        }
        Ok(Self {
            objects: f.objects,
            tracks: f.tracks,
            next_track: f.next_track,
        })
    }
}

/// Index of an object in its [`ObjectSet`]; stable while no object before it is removed.
pub type ObjectId = usize;

/// An object's identity for its whole life in a set.
pub type Track = u32;

/// The set is full.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SetFull;

impl ObjectSet {
    /// An empty set.
    pub const fn new() -> Self {
        Self {
            objects: heapless::Vec::new(),
            tracks: heapless::Vec::new(),
            next_track: 0,
        }
    }

    /// Adds an object and returns its id.
    pub fn push(&mut self, o: Object) -> Result<ObjectId, SetFull> {
        self.objects.push(o).map_err(|_| SetFull)?;
        // `tracks` has the capacity of `objects` and one entry per object: the push above succeeded, so this one does.
        let _ = self.tracks.push(self.next_track);
        self.next_track = self.next_track.wrapping_add(1);
        Ok(self.objects.len() - 1)
    }

    /// Takes object `id` out of the set: the objects after it move down one index and keep
    /// their tracks. Returns its track (`None` for an id out of range).
    pub fn remove(&mut self, id: ObjectId) -> Option<Track> {
        if id >= self.objects.len() {
            return None;
        }
        self.objects.remove(id);
        Some(self.tracks.remove(id))
    }

    /// The track of object `id`.
    pub fn track(&self, id: ObjectId) -> Track {
        self.tracks[id]
    }

    /// The object with this track, if it is still in the set.
    pub fn find_track(&self, t: Track) -> Option<ObjectId> {
        self.tracks.iter().position(|&x| x == t)
    }

    /// Number of objects.
    pub fn len(&self) -> usize {
        self.objects.len()
    }

    /// Whether it holds no object.
    pub fn is_empty(&self) -> bool {
        self.objects.is_empty()
    }

    /// The object with id `i`.
    pub fn get(&self, i: ObjectId) -> &Object {
        &self.objects[i]
    }

    /// Mutable access to object `i`.
    pub fn get_mut(&mut self, i: ObjectId) -> &mut Object {
        &mut self.objects[i]
    }

    /// All objects in id order.
    pub fn iter(&self) -> impl Iterator<Item = &Object> {
        self.objects.iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::math::Pose;
    use crate::geometry::primitive::Shape;

    #[test]
    fn tracks_survive_removal_and_are_never_reused() {
        let ball = |x: f32| {
            Object::single(Primitive::new(
                Shape::Sphere { radius: 0.05 },
                Pose::translation(x, 0.0, 0.05),
            ))
        };
        let mut set = ObjectSet::new();
        for i in 0..4 {
            set.push(ball(i as f32)).unwrap();
        }
        assert_eq!(set.remove(1), Some(1));
        assert_eq!(set.len(), 3);
        // Index 1 is now what was index 2, with its track.
        assert_eq!(set.track(1), 2);
        assert_eq!(set.get(1).pose.translation.vector.x, 2.0);
        assert_eq!(set.find_track(3), Some(2));
        assert_eq!(set.find_track(1), None);
        let id = set.push(ball(9.0)).unwrap();
        assert_eq!(set.track(id), 4);
        assert_eq!(set.remove(7), None);
    }
}
