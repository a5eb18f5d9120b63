//! The filter's update on one frame: each marker's range from the disparity and its
//! rigid-body relation, gated and applied.

use super::*;

impl MarkerFilter {
    /// The displacement at `stamp_s` from this frame's tracks (those seen in it), the IMU
    /// attitude at the frame's stamp and the accelerometer's motion since the previous frame.
    pub fn update(
        &mut self,
        stamp_s: f64,
        tracks: &[Track],
        seen_now: &BTreeSet<u64>,
        attitude: &UnitQuaternion<f64>,
        motion: Option<VerticalMotion>,
        rig: &RigGeometry,
    ) -> (Option<f64>, Flags) {
        let mut flags = Flags::default();
        let usable = self.usable_tracks(tracks, seen_now, rig);
        match self.last_stamp {
            None if usable.is_empty() => {
                flags.marker_lost = true;
                return (None, flags);
            }
            None => self.start(),
            Some(t) => self.predict((stamp_s - t).max(0.0), motion),
        }
        self.last_stamp = Some(stamp_s);
        let live: BTreeSet<u64> = tracks.iter().map(|t| t.id).collect();
        self.forget(&live);
        // Rays are turned by the mount as estimated now, and each height row carries its
        // slope against the mount's error.
        let mount_at = MOUNT.map(|i| self.x[i]);
        let attitude = &corrected(attitude, mount_at);
        let frame = Frame {
            stamp_s,
            attitude,
            mount_at,
            theta_sin: pitch_up(attitude).sin(),
            rig,
        };
        let mut measured = BTreeSet::new();
        for t in usable {
            if self.measure(t, &frame) {
                measured.insert(t.id);
            }
        }
        // Keep P symmetric against round-off.
        let sym = (&self.p + self.p.transpose()) * 0.5;
        self.p = sym;
        self.frame_outcome(stamp_s, measured, flags)
    }

    /// The tracks seen now that the filter measures: seen for [`FilterSettings::min_frames`],
    /// not clipped, and, while the agreement tries level markers, tried or off the level.
    fn usable_tracks<'t>(
        &self,
        tracks: &'t [Track],
        seen_now: &BTreeSet<u64>,
        rig: &RigGeometry,
    ) -> Vec<&'t Track> {
        tracks
            .iter()
            .filter(|t| seen_now.contains(&t.id) && t.seen >= self.settings.min_frames)
            .filter(|t| {
                // Level markers wait until the agreement has tried them (a cone on the bump
                // would pull the common height until found out).
                self.settings.level_markers_m.is_none()
                    || !self.trying
                    || self.tried_level.contains(&t.id)
                    || self.off_level.contains(&t.id)
            })
            .filter(|t| {
                let m = t.last().marker;
                !rig.clipped(&m.left) && !rig.clipped(&m.right)
            })
            .collect()
    }

    /// Measures track `t` in `frame`, entering it first if new: its range and rigid-body rows,
    /// applied if both pass the gate. Whether it was measured (a marker failing the gate
    /// [`FilterSettings::strikes`] frames in a row is dropped).
    fn measure(&mut self, t: &Track, frame: &Frame) -> bool {
        let (rig, theta_sin) = (frame.rig, frame.theta_sin);
        let beta = self.settings.centroid_drop_m;
        let obs = t.last().marker;
        let p = obs.position_m;
        let edge = rig.edge_weight(obs.left.u, obs.left.v);
        if edge < 0.05 {
            return false;
        }
        let look = Look::new(p, frame.attitude, rig);
        let range = p[2] * look.ray_forward + look.eye_forward;
        let k = match self.slot_of(t.id) {
            Some(k) => k,
            None => {
                let guess = self.x[D] + look.height(range) + beta * look.depression_sin;
                self.enter(
                    t.id,
                    frame.stamp_s,
                    guess,
                    range - self.x[KAPPA] * theta_sin,
                );
                self.slots.len() - 1
            }
        };
        let b = self.block(k);
        let tau = frame.stamp_s - self.slots[k].1.t0;
        let model = MarkerModel {
            b,
            tau,
            theta_sin,
            look,
            beta,
            mount_slope: self.mount_slope(p, frame, b, tau),
            mount_at: frame.mount_at,
        };
        let z = p[2];
        let measurement = Measurement {
            // Range from the disparity: f(τ) = range.
            range,
            range_row: model.range_row(),
            sigma_f: (z * z * self.settings.disparity_sigma / (rig.focal_px * rig.baseline_m))
                .max(0.01)
                / edge,
            height_row: model.height_row(self.settings.mount_sigma_rad > 0.0),
            sigma_h: (z * self.settings.pixel_sigma / rig.focal_px / edge)
                .hypot(z * self.settings.tilt_noise_rad),
            model,
        };
        self.apply_gated(k, &measurement)
    }

    /// ∂(h + β·sin ε)/∂mount of the marker at `p` (block `b`, `tau` into its track) at its
    /// modelled range, by forward differences; zero when the mount is not estimated.
    fn mount_slope(&self, p: [f64; 3], frame: &Frame, b: usize, tau: f64) -> [f64; 2] {
        if self.settings.mount_sigma_rad > 0.0 {
            let beta = self.settings.centroid_drop_m;
            let f_hat = Self::modelled_range(&self.x, b, tau, frame.theta_sin);
            let seen = |m: [f64; 2]| {
                let l = Look::new(p, &corrected(frame.attitude, m), frame.rig);
                l.height(f_hat) + beta * l.depression_sin
            };
            let at = seen([0.0, 0.0]);
            let eps = 1e-6;
            [(seen([eps, 0.0]) - at) / eps, (seen([0.0, eps]) - at) / eps]
        } else {
            [0.0, 0.0]
        }
    }

    /// Applies marker `k`'s two rows if both pass the gate, the range first; else counts a
    /// strike against the marker, dropping it at [`FilterSettings::strikes`]. Whether they were
    /// applied.
    fn apply_gated(&mut self, k: usize, m: &Measurement) -> bool {
        let Measurement {
            range,
            ref range_row,
            sigma_f,
            ref model,
            ref height_row,
            sigma_h,
        } = *m;
        // Both must pass the gate before either is used.
        let range_innovation = range - model.modelled(&self.x);
        let (ph_f, s_f) = self.project(range_row, sigma_f * sigma_f);
        let s_h = self.project(height_row, sigma_h * sigma_h).1;
        if self.gated(range_innovation, s_f) || self.gated(model.innovation(&self.x), s_h) {
            self.slots[k].1.strikes += 1;
            if self.slots[k].1.strikes >= self.settings.strikes {
                self.remove_slot(k);
            }
            return false;
        }
        self.slots[k].1.strikes = 0;
        self.slots[k].1.frames += 1;
        self.apply(&ph_f, s_f, range_innovation);
        let (ph_h, s_h) = self.project(height_row, sigma_h * sigma_h);
        let innovation = model.innovation(&self.x);
        self.apply(&ph_h, s_h, innovation);
        true
    }

    /// The frame's output and flags once the markers in `measured` are: the displacement while
    /// the last measurement is no older than [`FilterSettings::coast_s`], the marker lost
    /// where none was measured, a hand-over where the set measured changed.
    fn frame_outcome(
        &mut self,
        stamp_s: f64,
        measured: BTreeSet<u64>,
        mut flags: Flags,
    ) -> (Option<f64>, Flags) {
        if measured.is_empty() {
            flags.marker_lost = true;
        } else {
            self.last_measured = Some(stamp_s);
        }
        if !measured.is_empty() && !self.behind.is_empty() && measured != self.behind {
            flags.handover = true;
        }
        if !measured.is_empty() {
            self.behind = measured;
        }
        let fresh = self
            .last_measured
            .is_some_and(|t| stamp_s - t <= self.settings.coast_s);
        (fresh.then(|| self.x[D]), flags)
    }
}

/// What [`MarkerFilter::update`] measures every marker of a frame under.
struct Frame<'a> {
    stamp_s: f64,
    /// The IMU attitude turned by the mount as estimated at the frame's start.
    attitude: &'a UnitQuaternion<f64>,
    /// That mount, pitch and roll, rad.
    mount_at: [f64; 2],
    /// The sine of the attitude's pitch (nose up).
    theta_sin: f64,
    rig: &'a RigGeometry,
}

/// One marker's two measurements in a frame.
struct Measurement {
    /// The range from the disparity, its row and its standard deviation.
    range: f64,
    range_row: Vec<(usize, f64)>,
    sigma_f: f64,
    /// The marker's model, its rigid-body row and that row's standard deviation.
    model: MarkerModel,
    height_row: Vec<(usize, f64)>,
    sigma_h: f64,
}

/// What a marker's rows in one frame are built from: its block `b` and time `tau` into its
/// track, the sine of the pitch, its look under the frame's attitude, the centroid drop β, and
/// the slope of its seen height against the mount's error at `mount_at`.
struct MarkerModel {
    b: usize,
    tau: f64,
    theta_sin: f64,
    look: Look,
    beta: f64,
    mount_slope: [f64; 2],
    mount_at: [f64; 2],
}

impl MarkerModel {
    /// The marker's forward range under state `x`.
    fn modelled(&self, x: &DVector<f64>) -> f64 {
        MarkerFilter::modelled_range(x, self.b, self.tau, self.theta_sin)
    }

    /// The range row: f(τ) = a + b·τ + c·τ² + κ·sin θ.
    fn range_row(&self) -> Vec<(usize, f64)> {
        let (b, tau) = (self.b, self.tau);
        let basis = [1.0, tau, tau * tau];
        let mut range_row: Vec<(usize, f64)> = basis
            .iter()
            .enumerate()
            .map(|(i, e)| (b + 1 + i, *e))
            .collect();
        range_row.push((KAPPA, self.theta_sin));
        range_row
    }

    /// The rigid-body row, 0 = H − d − h(ray, f) − β·sin ε, linear in the range's
    /// coefficients through the ray's slope, and in the mount's error where `estimate_mount`.
    fn height_row(&self, estimate_mount: bool) -> Vec<(usize, f64)> {
        let (b, tau) = (self.b, self.tau);
        let basis = [1.0, tau, tau * tau];
        let slope = self.look.slope();
        let mut height_row: Vec<(usize, f64)> = vec![(b, 1.0), (D, -1.0)];
        height_row.extend(
            basis
                .iter()
                .enumerate()
                .map(|(i, e)| (b + 1 + i, -slope * e)),
        );
        height_row.push((KAPPA, -slope * self.theta_sin));
        if estimate_mount {
            height_row.extend(MOUNT.iter().zip(self.mount_slope).map(|(&i, j)| (i, -j)));
        }
        height_row
    }

    /// The rigid-body relation's innovation under state `x`: −(H − d − h(ray, f̂) − the mount's
    /// step since `mount_at` − β·sin ε).
    fn innovation(&self, x: &DVector<f64>) -> f64 {
        let f_hat = self.modelled(x);
        let mount_step: f64 = (0..2)
            .map(|i| self.mount_slope[i] * (x[MOUNT[i]] - self.mount_at[i]))
            .sum();
        -(x[self.b]
            - x[D]
            - self.look.height(f_hat)
            - mount_step
            - self.beta * self.look.depression_sin)
    }
}
