//! Objects: rigid sets of primitives (Eq. 3.1), and the fixed-capacity set of known objects.

use crate::distance::gjk_distance;
use crate::math::{Aabb, Point3, Pose, Vec3};
use crate::primitive::Primitive;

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
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Object {
    /// `world_from_object`.
    pub pose: Pose,
    parts: heapless::Vec<Part, MAX_PARTS>,
}

/// The object would have more than [`MAX_PARTS`] primitives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TooManyParts;

impl Object {
    /// An object of one primitive, whose frame is the primitive's.
    pub fn single(p: Primitive) -> Self {
        let mut parts = heapless::Vec::new();
        let _ = parts.push(Part {
            local: Primitive::new(p.shape, Pose::identity()),
        });
        Self {
            pose: p.pose,
            parts,
        }
    }

    /// An object at `pose` made of primitives given in its own frame.
    pub fn from_parts(pose: Pose, local: &[Primitive]) -> Result<Self, TooManyParts> {
        let mut parts = heapless::Vec::new();
        for p in local {
            parts.push(Part { local: *p }).map_err(|_| TooManyParts)?;
        }
        Ok(Self { pose, parts })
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

/// The set of objects the belief knows, indexed by a stable [`ObjectId`].
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ObjectSet {
    objects: heapless::Vec<Object, MAX_OBJECTS>,
}

/// Index of an object in its [`ObjectSet`]; stable for the object's life.
pub type ObjectId = usize;

/// The set is full.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SetFull;

impl ObjectSet {
    /// An empty set.
    pub fn new() -> Self {
        Self {
            objects: heapless::Vec::new(),
        }
    }

    /// Adds an object and returns its id.
    pub fn push(&mut self, o: Object) -> Result<ObjectId, SetFull> {
        self.objects.push(o).map_err(|_| SetFull)?;
        Ok(self.objects.len() - 1)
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
