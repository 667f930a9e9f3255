//! Scalar and geometric types shared by the whole crate (world frame: z up, REP-103).

/// A 3-vector in metres.
pub type Vec3 = nalgebra::Vector3<f32>;
/// A point in metres.
pub type Point3 = nalgebra::Point3<f32>;
/// A rigid transform (SE(3)): `parent_from_child`.
pub type Pose = nalgebra::Isometry3<f32>;

/// An axis-aligned box `[min, max]`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Aabb {
    /// Lower corner.
    pub min: Point3,
    /// Upper corner.
    pub max: Point3,
}

impl Aabb {
    /// The box spanned by two corners.
    pub fn new(min: Point3, max: Point3) -> Self {
        Self { min, max }
    }

    /// The smallest box holding every point of `points` (none: an empty, inverted box).
    pub fn from_points(points: impl IntoIterator<Item = Point3>) -> Self {
        let mut b = Self::empty();
        for p in points {
            b.grow(&p);
        }
        b
    }

    /// An inverted box that any point grows into itself.
    pub fn empty() -> Self {
        let inf = f32::INFINITY;
        Self {
            min: Point3::new(inf, inf, inf),
            max: Point3::new(-inf, -inf, -inf),
        }
    }

    /// Extends the box to hold `p`.
    pub fn grow(&mut self, p: &Point3) {
        for i in 0..3 {
            self.min[i] = self.min[i].min(p[i]);
            self.max[i] = self.max[i].max(p[i]);
        }
    }

    /// The union of two boxes.
    pub fn union(&self, o: &Aabb) -> Aabb {
        let mut b = *self;
        b.grow(&o.min);
        b.grow(&o.max);
        b
    }

    /// Whether the two closed boxes share a point.
    pub fn intersects(&self, o: &Aabb) -> bool {
        (0..3).all(|i| self.min[i] <= o.max[i] && o.min[i] <= self.max[i])
    }

    /// The eight corners.
    pub fn corners(&self) -> [Point3; 8] {
        let (a, b) = (self.min, self.max);
        [
            Point3::new(a.x, a.y, a.z),
            Point3::new(b.x, a.y, a.z),
            Point3::new(a.x, b.y, a.z),
            Point3::new(b.x, b.y, a.z),
            Point3::new(a.x, a.y, b.z),
            Point3::new(b.x, a.y, b.z),
            Point3::new(a.x, b.y, b.z),
            Point3::new(b.x, b.y, b.z),
        ]
    }

    /// Moves the box by `d`.
    pub fn translated(&self, d: &Vec3) -> Aabb {
        Aabb {
            min: self.min + d,
            max: self.max + d,
        }
    }
}
