//! The markers' agreement on a tilt correction: the pitch and roll that make one frame's markers
//! agree on their heights, with its covariance.

use super::*;

/// The markers' agreement on a tilt correction: the correction and its covariance, and the
/// weighted means it is taken about.
pub(super) struct Agreement {
    pub(super) delta: Vector2<f64>,
    pub(super) cov: Matrix2<f64>,
    pub(super) y_mean: f64,
    pub(super) j_mean: Vector2<f64>,
    pub(super) wsum: f64,
}

/// One marker's row of the agreement: y = H − h − β·sin ε, which is d for every marker (for
/// level markers y = −h − β·sin ε = d − H, H their common height), its derivative ∂y/∂δ over
/// the tilt correction, and its weight.
type Row = (f64, Vector2<f64>, f64);

/// The rows of the markers that take part in one frame's agreement, in track order.
struct Rows {
    /// Per marker, its row on the range the agreement weighs the tilt on.
    rows: Vec<Row>,
    /// Per marker, its track id.
    ids: Vec<u64>,
    /// Level markers only: per marker, its row on the filter's range for it where it has one,
    /// on which its standing level is weighed; else the same as in `rows`.
    evidence: Vec<Row>,
}

/// What a marker's row is taken from: where the frame sees it and what it is assumed to be.
struct Sight<'a> {
    /// Its position in the left eye's optical frame, m.
    position: [f64; 3],
    /// The standard deviation of its height from the ray's pixel noise, m.
    sigma: f64,
    /// Its height as assumed (its learnt one, or 0 for level markers).
    height: f64,
    /// The tip centroid's drop per unit sine of depression, m.
    beta: f64,
    attitude: &'a UnitQuaternion<f64>,
    rig: &'a RigGeometry,
}

impl Sight<'_> {
    /// The marker's row on forward range `modelled` (`None`: the frame's own, from its
    /// disparity under the attitude tried), `variance` added to the ray's; ∂y/∂δ by forward
    /// differences of the attitude.
    fn row(&self, modelled: Option<f64>, variance: f64) -> Row {
        let eps = 1e-6;
        let z = self.position[2];
        let y = |q: &UnitQuaternion<f64>| {
            let look = Look::new(self.position, q, self.rig);
            let range = modelled.unwrap_or(z * look.ray_forward + look.eye_forward);
            self.height - look.height(range) - self.beta * look.depression_sin
        };
        let y0 = y(self.attitude);
        let j = Vector2::new(
            (y(&corrected(self.attitude, [eps, 0.0])) - y0) / eps,
            (y(&corrected(self.attitude, [0.0, eps])) - y0) / eps,
        );
        (y0, j, 1.0 / (self.sigma * self.sigma + variance))
    }
}

/// The weighted least-squares tilt correction that makes `rows` agree on one displacement
/// (the displacement eliminated by centring on the weighted means); `None` without spread.
fn fit(rows: &[Row]) -> Option<Agreement> {
    let wsum: f64 = rows.iter().map(|r| r.2).sum();
    let y_mean = rows.iter().map(|r| r.0 * r.2).sum::<f64>() / wsum;
    let j_mean = rows.iter().map(|r| r.1 * r.2).sum::<Vector2<f64>>() / wsum;
    let (mut a, mut g) = (Matrix2::zeros(), Vector2::zeros());
    for (y, j, w) in rows {
        let dj = j - j_mean;
        a += dj * dj.transpose() * *w;
        g += dj * (y - y_mean) * *w;
    }
    let cov = a.try_inverse()?;
    Some(Agreement {
        delta: -(cov * g),
        cov,
        y_mean,
        j_mean,
        wsum,
    })
}

/// Marker `k` of `rows` against the common height the others agree on: its residual in
/// standard deviations. It is left out of the fit, so that a marker off the level cannot tilt
/// the fit towards itself (with the cones alternating sides, one high cone is otherwise half
/// absorbed by a roll).
fn left_out(rows: &[Row], k: usize) -> Option<f64> {
    let mut others = rows.to_vec();
    let (y, j, w) = others.swap_remove(k);
    let f = fit(&others)?;
    let dj = j - f.j_mean;
    let residual = (y - f.y_mean) + dj.dot(&f.delta);
    let variance = 1.0 / w + 1.0 / f.wsum + (dj.transpose() * f.cov * dj)[0];
    Some(residual / variance.sqrt())
}

impl MarkerFilter {
    /// The pitch and roll correction (nose up, left side up; rad) of `attitude` that makes the
    /// markers seen now agree, with its covariance — the displacement eliminated, so only their
    /// spread in range and sideways informs it. With [`FilterSettings::level_markers_m`] they
    /// agree on one common height (an absolute tilt measurement; markers that stand out are left
    /// out one by one), otherwise each settled marker on its learnt height (only changes of the
    /// tilt show). `None` with fewer than [`Self::AGREEING_MARKERS`] of them or no spread.
    pub fn agreement(
        &mut self,
        stamp_s: f64,
        tracks: &[Track],
        seen_now: &BTreeSet<u64>,
        attitude: &UnitQuaternion<f64>,
        rig: &RigGeometry,
    ) -> Option<(Vector2<f64>, Matrix2<f64>)> {
        let level = self.settings.level_markers_m;
        let Rows {
            mut rows,
            mut ids,
            evidence,
        } = self.agreement_rows(stamp_s, tracks, seen_now, attitude, rig);
        if level.is_some() && rows.len() > Self::AGREEING_MARKERS {
            self.weigh_level_evidence(&evidence, &ids);
            self.trying = true;
            self.tried_level.clear();
            self.keep_tried_level(&mut rows, &mut ids);
        } else {
            self.trying = false;
        }
        loop {
            if rows.len() < Self::AGREEING_MARKERS {
                return None;
            }
            let all = fit(&rows)?;
            if level.is_none() {
                return Some((all.delta, all.cov));
            }
            let Some((worst, score)) = (0..rows.len())
                .filter_map(|k| left_out(&rows, k).map(|z| (k, z.abs())))
                .max_by(|a, b| a.1.total_cmp(&b.1))
            else {
                return Some((all.delta, all.cov));
            };
            if score <= Self::LEVEL_GATE_SIGMAS {
                return Some((all.delta, all.cov));
            }
            rows.swap_remove(worst);
        }
    }

    /// The agreement's rows of the markers seen now that can take part: not clipped, not off
    /// the level, and with level markers seen for [`FilterSettings::min_frames`], otherwise
    /// settled in the filter ([`FilterSettings::settle_frames`]).
    fn agreement_rows(
        &self,
        stamp_s: f64,
        tracks: &[Track],
        seen_now: &BTreeSet<u64>,
        attitude: &UnitQuaternion<f64>,
        rig: &RigGeometry,
    ) -> Rows {
        let theta_sin = pitch_up(attitude).sin();
        let beta = self.settings.centroid_drop_m;
        let mut rows: Vec<Row> = Vec::new();
        let mut ids: Vec<u64> = Vec::new();
        let mut evidence: Vec<Row> = Vec::new();
        let level = self.settings.level_markers_m;
        for t in tracks
            .iter()
            .filter(|t| seen_now.contains(&t.id) && !self.off_level.contains(&t.id))
        {
            let obs = t.last().marker;
            if rig.clipped(&obs.left) || rig.clipped(&obs.right) {
                continue;
            }
            let z = obs.position_m[2];
            let Some((height, modelled, variance)) =
                self.marker_prior(t, stamp_s, attitude, rig, theta_sin)
            else {
                continue;
            };
            let sight = Sight {
                position: obs.position_m,
                sigma: z * self.settings.pixel_sigma / rig.focal_px,
                height,
                beta,
                attitude,
                rig,
            };
            rows.push(sight.row(modelled, variance));
            ids.push(t.id);
            // Whether a level marker stands level is weighed on the filter's range for it
            // (fitted over its frames, far better than one frame's disparity; it does not
            // depend on the tilt) where it has one.
            if let Some(spread) = level {
                evidence.push(match self.filter_range(t.id, stamp_s, theta_sin) {
                    Some((f, var)) => {
                        let slope = Look::new(obs.position_m, attitude, rig).slope();
                        sight.row(Some(f), spread * spread + var * slope * slope)
                    }
                    None => *rows.last().expect("just pushed"),
                });
            }
        }
        Rows {
            rows,
            ids,
            evidence,
        }
    }

    /// Track `t`'s height, forward range (`None`: from this frame's disparity under the
    /// attitude tried) and the variance they add to its row; `None` where it cannot take part
    /// yet. Level markers share one height (0 here: the common height goes with the
    /// displacement) and take the frame's own range, so nothing the filter learnt under earlier
    /// corrections feeds back; otherwise each settled marker's own height and modelled range.
    fn marker_prior(
        &self,
        t: &Track,
        stamp_s: f64,
        attitude: &UnitQuaternion<f64>,
        rig: &RigGeometry,
        theta_sin: f64,
    ) -> Option<(f64, Option<f64>, f64)> {
        let obs = t.last().marker;
        let z = obs.position_m[2];
        match self.settings.level_markers_m {
            Some(spread) => {
                if t.seen < self.settings.min_frames {
                    return None;
                }
                let sigma_f =
                    z * z * self.settings.disparity_sigma / (rig.focal_px * rig.baseline_m);
                let slope = Look::new(obs.position_m, attitude, rig).slope();
                Some((0.0, None, spread * spread + (sigma_f * slope).powi(2)))
            }
            None => {
                let k = self.slot_of(t.id)?;
                if self.slots[k].1.frames < self.settings.settle_frames {
                    return None;
                }
                let b = self.block(k);
                let tau = stamp_s - self.slots[k].1.t0;
                let f = Self::modelled_range(&self.x, b, tau, theta_sin);
                Some((self.x[b], Some(f), self.p[(b, b)]))
            }
        }
    }

    /// The filter's forward range for marker `id` at `stamp_s` and its variance (from the
    /// range coefficients' and κ's covariance), where it has been measured for
    /// [`FilterSettings::min_frames`].
    fn filter_range(&self, id: u64, stamp_s: f64, theta_sin: f64) -> Option<(f64, f64)> {
        self.slot_of(id).and_then(|k| {
            let slot = &self.slots[k].1;
            (slot.frames >= self.settings.min_frames).then(|| {
                let b = self.block(k);
                let tau = stamp_s - slot.t0;
                let h = [
                    (b + 1, 1.0),
                    (b + 2, tau),
                    (b + 3, tau * tau),
                    (KAPPA, theta_sin),
                ];
                let var: f64 = h
                    .iter()
                    .flat_map(|&(i, hi)| h.iter().map(move |&(j, hj)| (i, j, hi * hj)))
                    .map(|(i, j, w)| w * self.p[(i, j)])
                    .sum();
                (Self::modelled_range(&self.x, b, tau, theta_sin), var)
            })
        })
    }

    /// Adds each level marker's left-out residual on its `evidence` row to its [`Evidence`],
    /// and releases the one whose evidence stands out most beyond
    /// [`Self::LEVEL_RELEASE_SIGMAS`] (a cone off the level). One frame's residual is a few
    /// standard deviations at most (its ranges come from its own disparities); a cone off the
    /// level stands out the same way frame after frame, so the residuals are summed per marker
    /// (fading over ~100 frames).
    fn weigh_level_evidence(&mut self, evidence: &[Row], ids: &[u64]) {
        let scores: Vec<(usize, f64)> = (0..ids.len())
            .filter_map(|k| left_out(evidence, k).map(|z| (k, z)))
            .collect();
        let mut worst: Option<(usize, f64)> = None;
        for (k, z) in scores {
            let e = self.level_evidence.entry(ids[k]).or_default();
            e.sum = LEVEL_EVIDENCE_FADE * e.sum + z;
            e.weight = LEVEL_EVIDENCE_FADE * e.weight + 1.0;
            e.frames += 1;
            let stat = e.sigmas();
            if e.frames >= self.settings.min_frames
                && stat > Self::LEVEL_RELEASE_SIGMAS
                && worst.is_none_or(|w| stat > w.1)
            {
                worst = Some((k, stat));
            }
        }
        if let Some((k, _)) = worst {
            let id = ids[k];
            match self.slot_of(id) {
                Some(slot) if self.slots[slot].1.level => self.release(slot),
                _ => {
                    self.off_level.insert(id);
                }
            }
        }
    }

    /// Leaves out of `rows` (and `ids`) the level markers without evidence enough to have been
    /// found out, and records the others as tried (`tried_level`).
    ///
    /// Only markers with evidence enough to have been found out take part, in the fit and in
    /// the filter: settled ([`FilterSettings::settle_frames`]). One frame's residual of a cone
    /// on a 30 mm bump 10 m ahead is about 1.5σ, so it takes a dozen frames to reach
    /// [`Self::LEVEL_RELEASE_SIGMAS`]; admitted earlier, it tilts the correction before it is
    /// found out. The filter waits as the fit does
    /// (docs/results/2026-12-22-constants.md#level-markers-admission). None under suspicion (its
    /// evidence beyond [`Self::LEVEL_SUSPECT_SIGMAS`]) takes part.
    fn keep_tried_level(&mut self, rows: &mut Vec<Row>, ids: &mut Vec<u64>) {
        let mut k = rows.len();
        while k > 0 {
            k -= 1;
            let (tried, suspect) = self
                .level_evidence
                .get(&ids[k])
                .map_or((false, false), |e| {
                    (
                        e.frames >= self.settings.settle_frames,
                        e.sigmas() > Self::LEVEL_SUSPECT_SIGMAS,
                    )
                });
            if suspect || !tried || self.off_level.contains(&ids[k]) {
                rows.swap_remove(k);
                ids.swap_remove(k);
            } else {
                self.tried_level.insert(ids[k]);
            }
        }
    }
}
