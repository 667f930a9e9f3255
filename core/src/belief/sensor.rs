//! The structured-light depth sensor's error model (Kinect / ASUS Xtion class), shared by the
//! simulated camera and the inlier tests of perception.
//!
//! - Axial and lateral noise: C. V. Nguyen, S. Izadi, D. Lovell, "Modeling Kinect Sensor
//!   Noise for Improved 3D Reconstruction and Tracking", 3DIMPVT 2012, Eqs. (5)–(6):
//!   σ_z(z, θ) = 0.0012 + 0.0019 (z − 0.4)² + (0.0001 / √z) · θ² / (π/2 − θ)² m,
//!   σ_L(θ) = 0.8 + 0.035 · θ / (π/2 − θ) px, with θ the angle between the ray and the
//!   surface normal.
//! - Quantisation: K. Khoshelham, S. O. Elberink, "Accuracy and Resolution of Kinect Depth
//!   Data for Indoor Mapping Applications", Sensors 12(2), 2012: depth comes from disparity
//!   measured in 1/8 pixel over a 7.5 cm baseline at f ≈ 580 px, so depth steps grow with z².

/// Parameters of the sensor model.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SensorModel {
    /// Projector–camera baseline (m).
    pub baseline: f32,
    /// Focal length the disparity is measured at (px).
    pub focal: f32,
    /// Disparity step (px).
    pub disparity_step: f32,
    /// Nearest range returned (m).
    pub min_range: f32,
    /// Farthest range returned (m).
    pub max_range: f32,
    /// Incidence angle beyond which no return comes back (rad).
    pub max_incidence: f32,
}

impl Default for SensorModel {
    fn default() -> Self {
        Self {
            baseline: 0.075,
            focal: 580.0,
            disparity_step: 0.125,
            min_range: 0.45,
            max_range: 4.0,
            max_incidence: 75f32.to_radians(),
        }
    }
}

impl SensorModel {
    /// Axial standard deviation (m) at depth `z` (m) and incidence angle `theta` (rad).
    pub fn axial_sigma(&self, z: f32, theta: f32) -> f32 {
        let th = theta.clamp(0.0, core::f32::consts::FRAC_PI_2 - 0.05);
        let g = th / (core::f32::consts::FRAC_PI_2 - th);
        0.0012 + 0.0019 * (z - 0.4) * (z - 0.4) + 0.0001 / libm::sqrtf(z.max(0.1)) * g * g
    }

    /// Lateral standard deviation (px) at incidence angle `theta` (rad).
    pub fn lateral_sigma_px(&self, theta: f32) -> f32 {
        let th = theta.clamp(0.0, core::f32::consts::FRAC_PI_2 - 0.05);
        0.8 + 0.035 * th / (core::f32::consts::FRAC_PI_2 - th)
    }

    /// The depth the sensor reports for true depth `z` (m): rounded to its disparity step.
    pub fn quantise(&self, z: f32) -> f32 {
        if z <= 0.0 {
            return 0.0;
        }
        let fb = self.focal * self.baseline;
        let d = fb / z;
        let dq = libm::roundf(d / self.disparity_step) * self.disparity_step;
        if dq <= 0.0 {
            0.0
        } else {
            fb / dq
        }
    }

    /// The depth step at depth `z` (m): z² · step / (f · b).
    pub fn depth_step(&self, z: f32) -> f32 {
        z * z * self.disparity_step / (self.focal * self.baseline)
    }

    /// The tolerance a measured point at depth `z` and incidence `theta` deserves: `k` axial
    /// standard deviations, plus half a quantisation step.
    pub fn tolerance(&self, z: f32, theta: f32, k: f32) -> f32 {
        k * self.axial_sigma(z, theta) + 0.5 * self.depth_step(z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn magnitudes_match_the_papers() {
        let m = SensorModel::default();
        // Nguyen et al.: about 1.5 mm at 1 m head-on, growing with z².
        assert!((m.axial_sigma(1.0, 0.0) - 0.001884).abs() < 1e-6);
        assert!(m.axial_sigma(3.0, 0.0) > 0.0125);
        assert!(m.axial_sigma(1.0, 1.2) > m.axial_sigma(1.0, 0.3));
        // Khoshelham & Elberink: ~ 3 mm steps at 1 m, ~ 2.6 cm at 3 m.
        assert!((m.depth_step(1.0) - 0.00287).abs() < 1e-4);
        assert!((m.quantise(1.0) - 1.0).abs() < m.depth_step(1.0));
        assert!(m.lateral_sigma_px(0.0) == 0.8);
    }
}
