//! The lens a test set is made through: OpenCV's distortion models written out (forward, and
//! inverted by Newton's method), independently of OpenCV, and one eye's pinhole around it.

use nalgebra::Vector3;

/// How a lens bends the rays: OpenCV's models, in the coefficient order of its `D`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Distortion {
    /// `plumb_bob` (k4–k6 zero) and `rational_polynomial`: radial
    /// `(1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)` and tangential p1, p2.
    Polynomial {
        /// k1–k6.
        k: [f64; 6],
        /// p1, p2.
        p: [f64; 2],
    },
    /// `equidistant` (OpenCV's fisheye): `θd = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)`.
    Equidistant {
        /// k1–k4.
        k: [f64; 4],
    },
}

impl Distortion {
    /// The ROS `distortion_model` name.
    pub fn model(&self) -> &'static str {
        match self {
            Self::Polynomial { k, .. } if k[3..].iter().all(|&v| v == 0.0) => "plumb_bob",
            Self::Polynomial { .. } => "rational_polynomial",
            Self::Equidistant { .. } => "equidistant",
        }
    }

    /// The coefficients in `D`'s order.
    pub fn coefficients(&self) -> Vec<f64> {
        match *self {
            Self::Polynomial { k, p } if self.model() == "plumb_bob" => {
                vec![k[0], k[1], p[0], p[1], k[2]]
            }
            Self::Polynomial { k, p } => vec![k[0], k[1], p[0], p[1], k[2], k[3], k[4], k[5]],
            Self::Equidistant { k } => k.to_vec(),
        }
    }

    /// Where the ray through `(x, y, 1)` lands on the normalised image plane.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        match *self {
            Self::Polynomial { k, p } => {
                let r2 = x * x + y * y;
                let radial = (1.0 + r2 * (k[0] + r2 * (k[1] + r2 * k[2])))
                    / (1.0 + r2 * (k[3] + r2 * (k[4] + r2 * k[5])));
                (
                    x * radial + 2.0 * p[0] * x * y + p[1] * (r2 + 2.0 * x * x),
                    y * radial + p[0] * (r2 + 2.0 * y * y) + 2.0 * p[1] * x * y,
                )
            }
            Self::Equidistant { k } => {
                let r = x.hypot(y);
                if r < 1e-12 {
                    return (x, y);
                }
                let theta = r.atan();
                let t2 = theta * theta;
                let theta_d = theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))));
                (x * theta_d / r, y * theta_d / r)
            }
        }
    }

    /// The ray `(x, y, 1)` that lands at `(xd, yd)`; `None` where no ray in front of the eye
    /// does.
    pub fn undistort(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        match *self {
            Self::Polynomial { .. } => {
                let (mut x, mut y) = (xd, yd);
                for _ in 0..50 {
                    let (fx, fy) = self.distort(x, y);
                    let (ex, ey) = (fx - xd, fy - yd);
                    if ex.hypot(ey) < 1e-14 {
                        return Some((x, y));
                    }
                    let h = 1e-7;
                    let (ax, ay) = self.distort(x + h, y);
                    let (bx, by) = self.distort(x, y + h);
                    let j = [(ax - fx) / h, (bx - fx) / h, (ay - fy) / h, (by - fy) / h];
                    let det = j[0] * j[3] - j[1] * j[2];
                    if det.abs() < 1e-12 {
                        return None;
                    }
                    x -= (j[3] * ex - j[1] * ey) / det;
                    y -= (-j[2] * ex + j[0] * ey) / det;
                }
                let (fx, fy) = self.distort(x, y);
                ((fx - xd).hypot(fy - yd) < 1e-10).then_some((x, y))
            }
            Self::Equidistant { k } => {
                let theta_d = xd.hypot(yd);
                if theta_d < 1e-12 {
                    return Some((xd, yd));
                }
                let mut theta = theta_d;
                for _ in 0..50 {
                    let t2 = theta * theta;
                    let g = theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
                        - theta_d;
                    let dg = 1.0
                        + t2 * (3.0 * k[0]
                            + t2 * (5.0 * k[1] + t2 * (7.0 * k[2] + t2 * 9.0 * k[3])));
                    if dg <= 0.0 {
                        return None;
                    }
                    theta -= g / dg;
                }
                if !(0.0..std::f64::consts::FRAC_PI_2 - 1e-3).contains(&theta) {
                    return None;
                }
                let r = theta.tan();
                Some((xd * r / theta_d, yd * r / theta_d))
            }
        }
    }
}

/// One eye: its pinhole intrinsics and lens.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eye {
    /// Focal lengths and principal point, px.
    pub fx: f64,
    /// Vertical focal length, px.
    pub fy: f64,
    /// Principal point's column, px.
    pub cx: f64,
    /// Principal point's row, px.
    pub cy: f64,
    /// The lens.
    pub distortion: Distortion,
}

impl Eye {
    /// The pixel a point in this eye's optical frame (x right, y down, z forward) lands on.
    pub fn project(&self, p: &Vector3<f64>) -> Option<[f64; 2]> {
        if p.z <= 1e-9 {
            return None;
        }
        let (x, y) = self.distortion.distort(p.x / p.z, p.y / p.z);
        Some([self.fx * x + self.cx, self.fy * y + self.cy])
    }

    /// The direction (z = 1) of the ray seen at pixel `(u, v)`.
    pub(super) fn ray(&self, u: f64, v: f64) -> Option<Vector3<f64>> {
        let (x, y) = self
            .distortion
            .undistort((u - self.cx) / self.fx, (v - self.cy) / self.fy)?;
        Some(Vector3::new(x, y, 1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_lens_model_undistorts_what_it_distorts() {
        let lenses = [
            Distortion::Polynomial {
                k: [-0.28, 0.074, -0.005, 0.0, 0.0, 0.0],
                p: [2e-4, -1e-4],
            },
            Distortion::Polynomial {
                k: [0.4, -0.05, 0.01, 0.75, 0.05, 0.01],
                p: [1e-4, 1e-4],
            },
            Distortion::Equidistant {
                k: [0.01, -0.005, 0.001, 0.0],
            },
        ];
        for lens in lenses {
            for (x, y) in [(0.0, 0.0), (0.3, -0.2), (-0.8, 0.5), (1.1, 0.9)] {
                let (xd, yd) = lens.distort(x, y);
                let (bx, by) = lens.undistort(xd, yd).expect("a ray");
                assert!(
                    (bx - x).abs() < 1e-9 && (by - y).abs() < 1e-9,
                    "{lens:?} at {x},{y}"
                );
            }
        }
    }
}
