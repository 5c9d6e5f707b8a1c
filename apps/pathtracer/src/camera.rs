//! The pinhole camera, with Mitsuba 3's `perspective` conventions (../shared/REFERENCE.md):
//! `look_at(origin, target, up)`, `fov` the full angle along `fov_axis` (x by default),
//! row 0 at the top, column 0 at the left, ray weight 1.

use glam::Vec3;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FovAxis {
    X,
    Y,
}

#[derive(Clone, Debug)]
pub struct Camera {
    pub origin: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    tan_x: f32,
    tan_y: f32,
    pub width: u32,
    pub height: u32,
    /// What it was built from, to build it again at another size.
    target: Vec3,
    up_hint: Vec3,
    fov_deg: f32,
    axis: FovAxis,
}

/// `Camera::look_at`'s arguments.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraDesc {
    pub origin: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    pub fov_deg: f32,
    pub axis: FovAxis,
    pub width: u32,
    pub height: u32,
}

impl CameraDesc {
    pub fn build(&self) -> Result<Camera, CameraError> {
        Camera::look_at(self.origin, self.target, self.up, self.fov_deg, self.axis, self.width, self.height)
    }
}

/// A camera that cannot be built from what was given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    #[error("the camera looks at its own position")]
    ZeroView,
    #[error("`up` is parallel to the viewing direction")]
    UpParallel,
    #[error("field of view {0}° is not in (0, 180)")]
    Fov(f32),
    #[error("image size {0}x{1} is empty or larger than {MAX_SIDE} on a side")]
    Size(u32, u32),
}

/// The largest image side (the command line's `--res` limit too).
pub const MAX_SIDE: u32 = 16384;

impl Camera {
    pub fn look_at(origin: Vec3, target: Vec3, up: Vec3, fov_deg: f32, axis: FovAxis, width: u32, height: u32) -> Result<Camera, CameraError> {
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(CameraError::Size(width, height));
        }
        if !(fov_deg > 0.0 && fov_deg < 180.0) {
            return Err(CameraError::Fov(fov_deg));
        }
        let f = target - origin;
        if f.length_squared() == 0.0 || !f.is_finite() {
            return Err(CameraError::ZeroView);
        }
        let f = f.normalize();
        let r = f.cross(up);
        if r.length_squared() < 1e-12 {
            return Err(CameraError::UpParallel);
        }
        let r = r.normalize();
        let u = r.cross(f);
        let t = (fov_deg.to_radians() * 0.5).tan();
        let aspect = height as f32 / width as f32;
        let (tan_x, tan_y) = match axis {
            FovAxis::X => (t, t * aspect),
            FovAxis::Y => (t / aspect, t),
        };
        Ok(Camera { origin, forward: f, right: r, up: u, tan_x, tan_y, width, height, target, up_hint: up, fov_deg, axis })
    }

    /// What the camera was built from, to build it again (`look_at`'s arguments).
    pub fn describe(&self) -> CameraDesc {
        CameraDesc {
            origin: self.origin,
            target: self.target,
            up: self.up_hint,
            fov_deg: self.fov_deg,
            axis: self.axis,
            width: self.width,
            height: self.height,
        }
    }

    /// The camera moved on a circle about its target: rotated by `degrees` about the `up`
    /// axis through the target.
    pub fn orbited(&self, degrees: f32) -> Result<Camera, CameraError> {
        let r = glam::Quat::from_axis_angle(self.up_hint.normalize_or_zero(), degrees.to_radians());
        let origin = self.target + r * (self.origin - self.target);
        Camera::look_at(origin, self.target, self.up_hint, self.fov_deg, self.axis, self.width, self.height)
    }

    /// The same camera with its field of view narrowed `factor` times (a telephoto view of
    /// the target).
    pub fn zoomed(&self, factor: f32) -> Result<Camera, CameraError> {
        Camera::look_at(self.origin, self.target, self.up_hint, self.fov_deg / factor.max(1e-3), self.axis, self.width, self.height)
    }

    /// The same camera with an image of `width` × `height`.
    pub fn resized(&self, width: u32, height: u32) -> Result<Camera, CameraError> {
        Camera::look_at(self.origin, self.target, self.up_hint, self.fov_deg, self.axis, width, height)
    }

    /// The unit direction through film point (`px`, `py`) in pixels, (0, 0) the image's
    /// top-left corner.
    pub fn direction(&self, px: f32, py: f32) -> Vec3 {
        let sx = 2.0 * px / self.width as f32 - 1.0;
        let sy = 1.0 - 2.0 * py / self.height as f32;
        (self.forward + sx * self.tan_x * self.right + sy * self.tan_y * self.up).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_mitsubas_conventions() {
        // Looking down -z from z = 5, y up, 90° horizontal: the left edge of the image is at
        // x = -1 per unit of depth, the top edge at y = +h/w.
        let c = Camera::look_at(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, 90.0, FovAxis::X, 320, 200).unwrap();
        let centre = c.direction(160.0, 100.0);
        assert!((centre - Vec3::NEG_Z).length() < 1e-6);
        let left = c.direction(0.0, 100.0);
        assert!((left - Vec3::new(-1.0, 0.0, -1.0).normalize()).length() < 1e-6, "{left}");
        let top = c.direction(160.0, 0.0);
        assert!((top - Vec3::new(0.0, 200.0 / 320.0, -1.0).normalize()).length() < 1e-6, "{top}");
        let y = Camera::look_at(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, 90.0, FovAxis::Y, 320, 200).unwrap();
        assert!((y.direction(160.0, 0.0) - Vec3::new(0.0, 1.0, -1.0).normalize()).length() < 1e-6);
    }

    #[test]
    fn refuses_impossible_cameras() {
        let o = Vec3::new(0.0, 0.0, 5.0);
        assert_eq!(Camera::look_at(o, o, Vec3::Y, 40.0, FovAxis::X, 8, 8).unwrap_err(), CameraError::ZeroView);
        assert_eq!(Camera::look_at(o, Vec3::ZERO, Vec3::Z, 40.0, FovAxis::X, 8, 8).unwrap_err(), CameraError::UpParallel);
        assert_eq!(Camera::look_at(o, Vec3::ZERO, Vec3::Y, 180.0, FovAxis::X, 8, 8).unwrap_err(), CameraError::Fov(180.0));
        assert_eq!(Camera::look_at(o, Vec3::ZERO, Vec3::Y, 40.0, FovAxis::X, 0, 8).unwrap_err(), CameraError::Size(0, 8));
    }
}
