//! Pinhole camera with OpenCV plumb_bob distortion.

use nalgebra::{Matrix2, Vector2, Vector3};
use vlp_core::CameraInfo;

/// Undistortion did not converge: the point lies where the distortion
/// polynomial is not invertible (far outside the calibrated field).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("cannot undistort pixel ({u:.3}, {v:.3}): outside the region where the lens model is invertible")]
pub struct UndistortError {
    /// Column.
    pub u: f64,
    /// Row.
    pub v: f64,
}

/// Intrinsics and distortion of one camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    /// Focal length along u, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Skew, pixels (0 on real sensors).
    pub skew: f64,
    /// Principal point, pixels.
    pub cx: f64,
    /// Principal point, pixels.
    pub cy: f64,
    /// `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl CameraModel {
    /// The model of a camera file.
    pub fn from_info(info: &CameraInfo) -> Self {
        Self {
            fx: info.fx(),
            fy: info.fy(),
            skew: info.skew(),
            cx: info.cx(),
            cy: info.cy(),
            distortion: info.distortion,
            width: info.width,
            height: info.height,
        }
    }

    /// Applies plumb_bob distortion to normalized coordinates.
    pub fn distort(&self, p: Vector2<f64>) -> Vector2<f64> {
        self.distort_with_jacobian(p).0
    }

    /// Distortion and its 2x2 Jacobian d(distorted)/d(normalized).
    pub fn distort_with_jacobian(&self, p: Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        // d(radial)/d(r2)
        let dradial = k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3);
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let dxd_dx = radial + x * dradial * 2.0 * x + 2.0 * p1 * y + p2 * 6.0 * x;
        let dxd_dy = x * dradial * 2.0 * y + 2.0 * p1 * x + p2 * 2.0 * y;
        let dyd_dx = y * dradial * 2.0 * x + p1 * 2.0 * x + 2.0 * p2 * y;
        let dyd_dy = radial + y * dradial * 2.0 * y + p1 * 6.0 * y + 2.0 * p2 * x;
        (Vector2::new(xd, yd), Matrix2::new(dxd_dx, dxd_dy, dyd_dx, dyd_dy))
    }

    /// Distorted normalized coordinates to pixels.
    pub fn to_pixel(&self, d: Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.fx * d.x + self.skew * d.y + self.cx, self.fy * d.y + self.cy)
    }

    /// Pixels to distorted normalized coordinates.
    pub fn from_pixel(&self, px: Vector2<f64>) -> Vector2<f64> {
        let yd = (px.y - self.cy) / self.fy;
        let xd = (px.x - self.cx - self.skew * yd) / self.fx;
        Vector2::new(xd, yd)
    }

    /// Projects a point of the camera frame to distorted pixels; `None`
    /// when it is not in front of the camera.
    pub fn project(&self, p_camera: &Vector3<f64>) -> Option<Vector2<f64>> {
        if p_camera.z <= 0.0 || !p_camera.z.is_finite() {
            return None;
        }
        let n = Vector2::new(p_camera.x / p_camera.z, p_camera.y / p_camera.z);
        Some(self.to_pixel(self.distort(n)))
    }

    /// Inverts the distortion of distorted normalized coordinates by Newton's
    /// method (converges to machine precision within the lens's field).
    pub fn undistort_normalized(&self, d: Vector2<f64>) -> Option<Vector2<f64>> {
        self.undistort_normalized_from(d, d)
    }

    /// [`Self::undistort_normalized`] from a starting guess: the answer for
    /// a nearby point (its offset applied to `d`) saves most iterations
    /// along an outline. The result does not depend on the guess within the
    /// lens's field, where the inverse is unique.
    pub fn undistort_normalized_from(&self, d: Vector2<f64>, guess: Vector2<f64>) -> Option<Vector2<f64>> {
        if self.distortion == [0.0; 5] {
            return Some(d);
        }
        let mut p = guess;
        let (mut dp, mut j) = self.distort_with_jacobian(p);
        for _ in 0..50 {
            let r = dp - d;
            if r.norm() < 1e-15 * (1.0 + d.norm()) {
                return Some(p);
            }
            // The closed-form 2x2 inverse: this runs for every edge point.
            let mut step = j.try_inverse()? * r;
            // Newton's full step can overshoot where the lens compresses
            // strongly (near the edge of its field, from a guess far inside):
            // halve it until the residual falls. Near the answer the first
            // try is taken, so the usual cost is one evaluation per step.
            let mut next = None;
            for _ in 0..40 {
                let q = p - step;
                if !q.x.is_finite() || !q.y.is_finite() {
                    return None;
                }
                let (dq, jq) = self.distort_with_jacobian(q);
                if (dq - d).norm() < r.norm() {
                    next = Some((q, dq, jq));
                    break;
                }
                step *= 0.5;
            }
            // No step lowers the residual: it is as small as it will get.
            let Some((q, dq, jq)) = next else { break };
            (p, dp, j) = (q, dq, jq);
            // A step below double precision's resolution: the residual is
            // as small as it will get (it may stall just above the test).
            if step.norm() <= 1e-16 * (1.0 + p.norm()) {
                break;
            }
        }
        // Accept a result that is as good as double precision allows here.
        let r = self.distort(p) - d;
        (r.norm() < 1e-12).then_some(p)
    }

    /// A pixel's viewing ray as normalized coordinates `(Xc/Zc, Yc/Zc)`.
    pub fn unproject(&self, px: Vector2<f64>) -> Result<Vector2<f64>, UndistortError> {
        self.undistort_normalized(self.from_pixel(px))
            .ok_or(UndistortError { u: px.x, v: px.y })
    }

    /// A distorted pixel to the pixel an ideal (distortion-free) camera with
    /// the same intrinsic matrix would see.
    pub fn undistort_pixel(&self, px: Vector2<f64>) -> Result<Vector2<f64>, UndistortError> {
        let n = self.unproject(px)?;
        Ok(Vector2::new(
            self.fx * n.x + self.skew * n.y + self.cx,
            self.fy * n.y + self.cy,
        ))
    }

    /// An ideal (distortion-free) pixel to the distorted pixel this camera
    /// sees it at: the inverse of [`Self::undistort_pixel`].
    pub fn distort_pixel(&self, ideal_px: Vector2<f64>) -> Vector2<f64> {
        self.to_pixel(self.distort(self.from_pixel(ideal_px)))
    }

    /// The largest squared normalized radius `(X/Z)^2 + (Y/Z)^2` up to which
    /// the radial distortion is monotonic (the lens model's valid field);
    /// beyond it the polynomial folds back and projections are meaningless.
    /// Capped at 100 (84 degrees off axis).
    pub fn field_limit_r2(&self) -> f64 {
        let [k1, k2, _, _, k3] = self.distortion;
        // d(r * radial(r^2))/dr = 1 + 3 k1 r^2 + 5 k2 r^4 + 7 k3 r^6.
        let slope = |r2: f64| 1.0 + r2 * (3.0 * k1 + r2 * (5.0 * k2 + r2 * 7.0 * k3));
        let (mut r2, step) = (0.0, 1e-3);
        while r2 < 100.0 {
            if slope(r2 + step) <= 0.0 {
                return r2;
            }
            r2 += step;
        }
        100.0
    }

    /// True when the pixel lies inside the image (pixel centres from 0 to
    /// width-1, so the image spans [-0.5, width-0.5)).
    pub fn contains(&self, px: Vector2<f64>) -> bool {
        px.x >= -0.5 && px.y >= -0.5 && px.x < f64::from(self.width) - 0.5 && px.y < f64::from(self.height) - 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lens() -> CameraModel {
        CameraModel {
            fx: 1100.0,
            fy: 1101.0,
            skew: 0.0,
            cx: 1030.0,
            cy: 760.0,
            distortion: [-0.08, 0.012, 2e-4, -1e-4, -0.001],
            width: 2048,
            height: 1536,
        }
    }

    #[test]
    fn undistort_near_the_edge_of_a_strong_lens_field() {
        // A wide lens with strong barrel distortion: from the distorted
        // point as its guess, Newton's full step once overshot and the
        // inverse gave up well inside the lens's valid field.
        let cam = CameraModel {
            fx: 300.0,
            fy: 300.0,
            skew: 0.0,
            cx: 1023.5,
            cy: 767.5,
            distortion: [
                -0.2604477699393423,
                0.0063590565545106155,
                0.0008186111418017779,
                -0.0008289765229612398,
                0.007806807996978189,
            ],
            width: 2048,
            height: 1536,
        };
        let a: f64 = 5.141713757090624;
        let r = (cam.field_limit_r2().min(3.0) * 0.81).sqrt() * 0.9861626557659414;
        let n = Vector2::new(a.cos(), a.sin()) * r;
        let back = cam.undistort_normalized(cam.distort(n)).unwrap();
        assert!((back - n).norm() * cam.fx < 1e-6, "{back} vs {n}");
    }

    #[test]
    fn pinhole_projection_by_hand() {
        let mut cam = lens();
        cam.distortion = [0.0; 5];
        // (0.26, -0.13, 2.6) -> normalized (0.1, -0.05)
        let px = cam.project(&Vector3::new(0.26, -0.13, 2.6)).unwrap();
        assert!((px.x - (1100.0 * 0.1 + 1030.0)).abs() < 1e-9);
        assert!((px.y - (1101.0 * -0.05 + 760.0)).abs() < 1e-9);
        assert!(cam.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn distortion_by_hand() {
        let mut cam = lens();
        cam.distortion = [-0.1, 0.0, 0.0, 0.0, 0.0];
        // r^2 = 0.25 -> radial 0.975
        let d = cam.distort(Vector2::new(0.3, 0.4));
        assert!((d.x - 0.3 * 0.975).abs() < 1e-15);
        assert!((d.y - 0.4 * 0.975).abs() < 1e-15);
        cam.distortion = [0.0, 0.0, 0.01, 0.02, 0.0];
        let (x, y) = (0.3, 0.4);
        let d = cam.distort(Vector2::new(x, y));
        assert!((d.x - (x + 2.0 * 0.01 * x * y + 0.02 * (0.25 + 2.0 * x * x))).abs() < 1e-15);
        assert!((d.y - (y + 0.01 * (0.25 + 2.0 * y * y) + 2.0 * 0.02 * x * y)).abs() < 1e-15);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let cam = lens();
        let p = Vector2::new(0.4, -0.3);
        let (_, j) = cam.distort_with_jacobian(p);
        let h = 1e-7;
        for k in 0..2 {
            let mut e = Vector2::zeros();
            e[k] = h;
            let num = (cam.distort(p + e) - cam.distort(p - e)) / (2.0 * h);
            for r in 0..2 {
                assert!((num[r] - j[(r, k)]).abs() < 1e-7, "{num} vs {j}");
            }
        }
    }

    #[test]
    fn field_limit_of_strong_barrel_lenses() {
        let mut cam = lens();
        // 1 - 0.24 r^2 + 0.06 r^4 - 0.007 r^6 turns negative near r^2 = 6.65,
        // far beyond the image corners (r^2 ~ 1.4).
        assert!((cam.field_limit_r2() - 6.65).abs() < 0.01, "{}", cam.field_limit_r2());
        cam.distortion = [-0.08, 0.012, 0.0, 0.0, 0.0];
        assert_eq!(cam.field_limit_r2(), 100.0, "the paper's lens is monotonic");
        // 1 + 3 k1 r^2 = 0 at r^2 = 1/0.9 for k1 = -0.3.
        cam.distortion = [-0.3, 0.0, 0.0, 0.0, 0.0];
        assert!((cam.field_limit_r2() - 1.0 / 0.9).abs() < 2e-3);
    }

    #[test]
    fn undistortion_is_exact_to_a_micropixel_over_the_whole_image() {
        let cam = lens();
        let mut worst: f64 = 0.0;
        for v in (0..=1536).step_by(16) {
            for u in (0..=2048).step_by(16) {
                let px = Vector2::new(f64::from(u) - 0.5, f64::from(v) - 0.5);
                let n = cam.unproject(px).unwrap();
                let back = cam.to_pixel(cam.distort(n));
                worst = worst.max((back - px).norm());
            }
        }
        assert!(worst < 1e-6, "worst round trip {worst} px");
    }
}
