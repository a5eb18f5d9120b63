//! The fit's problem: what each channel measures, the parameter layout and the model spectrum
//! S(ω) of a parameter vector.

use super::*;

/// What each channel measures: body-point motion (z, pitch, roll weights), differentiated
/// `derivative` times (a rate × iω, an acceleration × −ω²).
#[derive(Debug, Clone, Copy)]
pub(super) struct Row {
    pub(super) lever: [f64; 3],
    pub(super) derivative: u32,
    /// Whether its noise may be red ([`FitOptions::red_noise`]): the camera's displacement.
    pub(super) red: bool,
}

pub(super) fn rows(
    roles: &[ChannelRole],
    car: &FullCar,
    camera_x_m: f64,
) -> Result<Vec<Row>, ModalError> {
    roles
        .iter()
        .map(|r| {
            let lever = match r {
                ChannelRole::CornerAcceleration(c) => car.corners[c.index()].body_lever(),
                ChannelRole::CameraZ => [1.0, -camera_x_m, 0.0],
                ChannelRole::Pitch | ChannelRole::PitchRate => [0.0, 1.0, 0.0],
                ChannelRole::Roll | ChannelRole::RollRate => [0.0, 0.0, 1.0],
                ChannelRole::Other => {
                    return Err(ModalError::Params(
                        "the road-model fit needs channels of known meaning (acc_FL…acc_RR, z, \
                         pitch, roll, pitch_rate, roll_rate)"
                            .into(),
                    ));
                }
            };
            Ok(Row {
                lever,
                derivative: r.derivative(),
                red: *r == ChannelRole::CameraZ,
            })
        })
        .collect()
}

/// The (displacement, rate) channel pairs of `rows` whose noise is shared
/// ([`FitOptions::coupled_noise`]; the displacements those with red noise), in order.
pub(super) fn coupled_pairs(rows: &[Row], options: FitOptions) -> Vec<(usize, usize)> {
    if !(options.coupled_noise && options.red_noise) {
        return Vec::new();
    }
    let of = |keep: fn(&Row) -> bool| (0..rows.len()).filter(move |&a| keep(&rows[a]));
    of(|r| r.red)
        .flat_map(|z| of(|r| r.derivative == 1).map(move |q| (z, q)))
        .collect()
}

/// `nominal` with its corner parameters scaled by e^p: p[0..4] the springs, p[4..8] the dampers,
/// p[8..12] the tires, FL FR RL RR (the fit's first twelve parameters).
pub fn scaled_car(nominal: &FullCar, p: &[f64]) -> FullCar {
    let mut car = nominal.clone();
    for (i, c) in car.corners.iter_mut().enumerate() {
        c.spring_n_per_m *= p[i].exp();
        c.damper_n_s_per_m *= p[4 + i].exp();
        c.tire_n_per_m *= p[8 + i].exp();
    }
    car
}

/// The name of corner parameter `k` (springs, dampers, tires, FL … RR), e.g. "damper FR".
pub fn corner_parameter_name(k: usize) -> String {
    let kind = ["spring", "damper", "tire"][k / 4];
    let corner = ["FL", "FR", "RL", "RR"][k % 4];
    format!("{kind} {corner}")
}

/// Which of the twelve corner parameters `names` lists (as [`corner_parameter_name`] writes
/// them).
pub fn named_parameters(names: &[String]) -> [bool; 12] {
    std::array::from_fn(|k| names.contains(&corner_parameter_name(k)))
}

/// Which edge of `range` the parameter `v` is on: −1 the low one, +1 the high one, 0 neither
/// (within 1e-9 of a bound counts as on it).
pub(super) fn edge((low, high): (f64, f64), v: f64) -> f64 {
    if v <= low + 1e-9 {
        -1.0
    } else if v >= high - 1e-9 {
        1.0
    } else {
        0.0
    }
}

/// Everything a model evaluation needs besides the parameters.
pub(super) struct Problem<'a> {
    pub(super) nominal: &'a FullCar,
    pub(super) rows: Vec<Row>,
    /// Per channel, 1 / the RMS of its measured density over the band (conditioning).
    pub(super) scale: Vec<f64>,
    /// The estimate the model is compared with; the model is evaluated at its
    /// [`Spectra::model_frequencies_hz`] and read through [`Spectra::expected`].
    pub(super) estimate: &'a Spectra,
    pub(super) model_frequencies_hz: Vec<f64>,
    /// The rear wheels' delay the speed gives, wheelbase/speed.
    pub(super) tau_s: f64,
    /// Whether the delay and the road's shape are fitted too.
    pub(super) options: FitOptions,
    /// The (displacement, rate) channel pairs whose noise is shared ([`coupled_pairs`]).
    pub(super) coupled: Vec<(usize, usize)>,
    pub(super) road_corner: f64,
    /// A load the car carries, added to the body's mass matrix (z, pitch, roll about the
    /// nominal centre of gravity; zero for the car alone).
    pub(super) carried: SMatrix<f64, 3, 3>,
    /// Per corner parameter, whether it is held where it starts: all twelve for a load fitted
    /// on a known car ([`LoadProbe::fit_load`]), those the record does not determine at
    /// nominal ([`fit`]).
    pub(super) held_corners: [bool; 12],
    /// A point load on the centreline fitted too, its mass (kg) and lever (m forward of the
    /// nominal centre of gravity) the last two parameters, the lever within this range.
    pub(super) load_lever_range_m: Option<(f64, f64)>,
}

impl Problem<'_> {
    pub(super) fn channels(&self) -> usize {
        self.rows.len()
    }

    pub(super) fn parameters(&self) -> usize {
        self.load_index()
            + if self.load_lever_range_m.is_some() {
                2
            } else {
                0
            }
    }

    /// Index of the fitted load's mass (its lever follows), where one is fitted.
    pub(super) fn load_index(&self) -> usize {
        self.coupled_index() + COUPLED_SLOPES.len() * self.coupled_pairs().len()
    }

    /// Index of the first coupling coefficient ([`COUPLED_SLOPES`] per
    /// [`Self::coupled_pairs`]).
    pub(super) fn coupled_index(&self) -> usize {
        self.red_index() + RED_SLOPES.len() * self.red_channels().len()
    }

    /// The (displacement, rate) channel pairs whose noise is shared, in order.
    pub(super) fn coupled_pairs(&self) -> &[(usize, usize)] {
        &self.coupled
    }

    /// The coupling T(ω) of pair `k` ([`Self::coupled_pairs`]) at `f` Hz: the displacement's
    /// error per unit of the rate channel's noise.
    pub(super) fn coupling(&self, p: &[f64], k: usize, f: f64) -> C {
        let at = self.coupled_index() + COUPLED_SLOPES.len() * k;
        let x = C::new(0.0, -RED_NOISE_PIVOT_HZ / f);
        COUPLED_SLOPES
            .iter()
            .enumerate()
            .map(|(j, &n)| x.powi(n) * p[at + j])
            .sum()
    }

    /// The shared part of the noise between channels `a` and `b` at `f` Hz (`a ≠ b`;
    /// [`Self::noise`] holds the displacement's own share): T·σ²_q for (z, q), its conjugate
    /// for (q, z).
    pub(super) fn shared_noise(&self, p: &[f64], a: usize, b: usize, f: f64) -> C {
        self.coupled
            .iter()
            .enumerate()
            .map(|(k, &(z, q))| {
                let white = p[14 + q].exp();
                if (a, b) == (z, q) {
                    self.coupling(p, k, f) * white
                } else if (a, b) == (q, z) {
                    self.coupling(p, k, f).conj() * white
                } else {
                    C::new(0.0, 0.0)
                }
            })
            .sum()
    }

    /// Whether parameter `i` is held where it starts by the problem itself.
    pub(super) fn held(&self, i: usize) -> bool {
        i < 12 && self.held_corners[i]
    }

    /// The load fitted at `p` with its standard errors from `covariance`, where one is fitted.
    pub(super) fn fitted_load(
        &self,
        p: &[f64],
        covariance: Option<&DMatrix<f64>>,
    ) -> Option<PointLoad> {
        self.load_lever_range_m?;
        let i = self.load_index();
        let sd = |k: usize| covariance.map_or(f64::NAN, |c| c[(k, k)].max(0.0).sqrt());
        Some(PointLoad {
            mass_kg: p[i],
            mass_std_kg: sd(i),
            lever_m: p[i + 1],
            lever_std_m: sd(i + 1),
        })
    }

    /// What the body carries at `p`: [`Self::carried`] and the fitted load, if any.
    pub(super) fn load_mass(&self, p: &[f64]) -> SMatrix<f64, 3, 3> {
        match self.load_lever_range_m {
            Some(_) => {
                let i = self.load_index();
                self.carried + point_load(p[i], p[i + 1], 0.0)
            }
            None => self.carried,
        }
    }

    /// The channels with a red noise term (the camera's displacement), in order.
    pub(super) fn red_channels(&self) -> Vec<usize> {
        if !self.options.red_noise {
            return Vec::new();
        }
        (0..self.channels()).filter(|&a| self.rows[a].red).collect()
    }

    /// Index of the first red noise level ([`RED_SLOPES`] per [`Self::red_channels`]).
    pub(super) fn red_index(&self) -> usize {
        14 + self.channels()
            + usize::from(self.options.fit_delay)
            + self.shape_parameters()
            + usize::from(self.options.coherent_tracks)
    }

    /// Index of the tracks' coherence parameter θ (γ = tanh θ), where it is fitted.
    pub(super) fn coherence_index(&self) -> Option<usize> {
        self.options.coherent_tracks.then(|| {
            14 + self.channels() + usize::from(self.options.fit_delay) + self.shape_parameters()
        })
    }

    /// The tracks' coherence γ at `p` (0 where they are independent).
    pub(super) fn coherence(&self, p: &[f64]) -> f64 {
        self.coherence_index().map_or(0.0, |i| p[i].tanh())
    }

    /// The form of the road's shape these channels can see ([`RoadShape`]).
    pub(super) fn shape_form(&self) -> RoadShape {
        if self.rows.iter().any(|r| r.derivative > 0) {
            RoadShape::TwoSlope
        } else {
            RoadShape::Curved
        }
    }

    /// How many parameters the road's shape has: none where it is held at n⁻².
    pub(super) fn shape_parameters(&self) -> usize {
        match (self.options.road_shape, self.shape_form()) {
            (false, _) => 0,
            (true, RoadShape::Curved) => 2,
            (true, RoadShape::TwoSlope) => 3,
        }
    }

    /// Index of the fitted delay's logarithm, if it is fitted.
    pub(super) fn delay_index(&self) -> Option<usize> {
        self.options.fit_delay.then(|| 14 + self.channels())
    }

    /// Index of the road shape's slope (the curvature, or the break's change of waviness and
    /// its ln-frequency, follow it), if it is fitted.
    pub(super) fn shape_index(&self) -> Option<usize> {
        self.options
            .road_shape
            .then(|| 14 + self.channels() + usize::from(self.options.fit_delay))
    }

    /// The road shape's factor at ω ([`RoadShape`]), x = ln(√(ω² + a²)/ω_ref): exp(−e·x +
    /// c·x²), or exp(−e·x + d·s·softplus((x_b − x)/s)) with x_b the break's and s
    /// [`ROAD_BREAK_WIDTH`] — slope −e above the break, −(e + d) below it.
    pub(super) fn road_shape(&self, p: &[f64], w: f64) -> f64 {
        self.shape_index().map_or(1.0, |i| {
            let pivot = 2.0 * std::f64::consts::PI * ROAD_SHAPE_PIVOT_HZ;
            let x = ((w * w + self.road_corner * self.road_corner).sqrt() / pivot).ln();
            match self.shape_form() {
                RoadShape::Curved => (-p[i] * x + p[i + 1] * x * x).exp(),
                RoadShape::TwoSlope => {
                    let u = (p[i + 2] - x) / ROAD_BREAK_WIDTH;
                    let softplus = u.max(0.0) + (-u.abs()).exp().ln_1p();
                    (-p[i] * x + p[i + 1] * ROAD_BREAK_WIDTH * softplus).exp()
                }
            }
        })
    }

    /// The road shape's logarithm's derivatives in its parameters at ω ([`Self::road_shape`];
    /// the unused third is 0 for the curved shape).
    pub(super) fn road_shape_gradient(&self, p: &[f64], w: f64) -> [f64; 3] {
        let Some(i) = self.shape_index() else {
            return [0.0; 3];
        };
        let pivot = 2.0 * std::f64::consts::PI * ROAD_SHAPE_PIVOT_HZ;
        let x = ((w * w + self.road_corner * self.road_corner).sqrt() / pivot).ln();
        match self.shape_form() {
            RoadShape::Curved => [-x, x * x, 0.0],
            RoadShape::TwoSlope => {
                let u = (p[i + 2] - x) / ROAD_BREAK_WIDTH;
                let softplus = u.max(0.0) + (-u.abs()).exp().ln_1p();
                let sigmoid = 1.0 / (1.0 + (-u).exp());
                [-x, ROAD_BREAK_WIDTH * softplus, p[i + 1] * sigmoid]
            }
        }
    }

    /// Whether parameter `i` is the break's frequency while the break changes the slope by
    /// nothing that matters (below [`IDLE_BREAK_CHANGE`]): its likelihood is flat there, and
    /// steps in it gain nothing but keep the fit from converging. Held until the change grows.
    pub(super) fn break_is_idle(&self, p: &[f64], i: usize) -> bool {
        self.shape_form() == RoadShape::TwoSlope
            && self
                .shape_index()
                .is_some_and(|s| i == s + 2 && p[s + 1].abs() < IDLE_BREAK_CHANGE)
    }

    /// The range of the break's ln-frequency against the shape's pivot.
    pub(super) fn break_range(&self) -> (f64, f64) {
        let x = |f: f64| (f / ROAD_SHAPE_PIVOT_HZ).ln();
        (x(ROAD_BREAK_RANGE_HZ.0), x(ROAD_BREAK_RANGE_HZ.1))
    }

    /// The road the shape parameters in `p` describe (`None` where the shape is held).
    pub(super) fn fitted_road(&self, p: &[f64], speed_mps: f64) -> Option<FittedRoad> {
        let i = self.shape_index()?;
        let ranges = self.ranges();
        let on_edge =
            |k: usize, name: &str| (edge(ranges[i + k], p[i + k]) != 0.0).then(|| name.to_string());
        let waviness = 2.0 + p[i];
        let coherence_edge = self
            .coherence_index()
            .filter(|&c| edge(ranges[c], p[c]) != 0.0)
            .map(|_| "coherence".to_string());
        Some(match self.shape_form() {
            RoadShape::Curved => FittedRoad {
                shape: RoadShape::Curved,
                waviness,
                waviness_low: None,
                break_hz: None,
                break_cycles_per_m: None,
                curvature: Some(p[i + 1]),
                coherence: self.coherence(p),
                at_limit: [on_edge(0, "slope"), on_edge(1, "curvature"), coherence_edge]
                    .into_iter()
                    .flatten()
                    .collect(),
            },
            RoadShape::TwoSlope => {
                let break_hz = ROAD_SHAPE_PIVOT_HZ * p[i + 2].exp();
                FittedRoad {
                    shape: RoadShape::TwoSlope,
                    waviness,
                    waviness_low: Some(waviness + p[i + 1]),
                    break_hz: Some(break_hz),
                    break_cycles_per_m: Some(break_hz / speed_mps),
                    curvature: None,
                    coherence: self.coherence(p),
                    at_limit: [
                        on_edge(0, "slope"),
                        on_edge(1, "change of slope"),
                        on_edge(2, "break frequency"),
                        coherence_edge,
                    ]
                    .into_iter()
                    .flatten()
                    .collect(),
                }
            }
        })
    }

    pub(super) fn delay_s(&self, p: &[f64]) -> f64 {
        self.delay_index().map_or(self.tau_s, |i| p[i].exp())
    }

    /// Largest change of parameter `i` in one scoring step: [`MAX_STEP`], or
    /// [`MAX_NOISE_STEP`] for the noise levels.
    pub(super) fn max_step(&self, i: usize) -> f64 {
        if self.load_lever_range_m.is_some() && i >= self.load_index() {
            if i == self.load_index() {
                LOAD_MAX_STEP_KG
            } else {
                LOAD_MAX_STEP_M
            }
        } else if (14..14 + self.channels()).contains(&i) || i >= self.red_index() {
            // (The coupling coefficients, linear, with them.)
            MAX_NOISE_STEP
        } else {
            MAX_STEP
        }
    }

    /// The range of the delay's logarithm: wheelbase/speed within [`MAX_DELAY_RATIO`] either way.
    pub(super) fn delay_range(&self) -> (f64, f64) {
        let (given, bound) = (self.tau_s.ln(), MAX_DELAY_RATIO.ln());
        (given - bound, given + bound)
    }

    /// Each parameter's range: the corner parameters within [`MAX_RATIO`] either way, the
    /// low-pass corner within [`CORNER_RANGE_HZ`], the delay within [`Self::delay_range`].
    pub(super) fn ranges(&self) -> Vec<(f64, f64)> {
        let bound = MAX_RATIO.ln();
        let corner = CORNER_RANGE_HZ.map(|f| (2.0 * std::f64::consts::PI * f).ln());
        (0..self.parameters())
            .map(|i| match i {
                0..=11 => (-bound, bound),
                13 => (corner[0], corner[1]),
                _ if Some(i) == self.delay_index() => self.delay_range(),
                _ if Some(i) == self.coherence_index() => COHERENCE_RANGE,
                _ if i == self.load_index() => (0.0, MAX_LOAD_KG),
                _ if i == self.load_index() + 1 => self.load_lever_range_m.expect("a load fitted"),
                _ if Some(i) == self.shape_index() => ROAD_SLOPE_RANGE,
                _ if self.shape_index().map(|s| s + 1) == Some(i) => match self.shape_form() {
                    RoadShape::Curved => ROAD_CURVATURE_RANGE,
                    RoadShape::TwoSlope => ROAD_BREAK_CHANGE_RANGE,
                },
                _ if self.shape_index().map(|s| s + 2) == Some(i) => self.break_range(),
                _ if i >= self.coupled_index() => (-COUPLED_LIMIT, COUPLED_LIMIT),
                _ if i >= self.red_index() => (RED_NOISE_FLOOR.ln(), f64::INFINITY),
                _ if (14..14 + self.channels()).contains(&i) => {
                    (WHITE_NOISE_FLOOR.ln(), f64::INFINITY)
                }
                _ => (f64::NEG_INFINITY, f64::INFINITY),
            })
            .collect()
    }

    pub(super) fn car(&self, p: &[f64]) -> FullCar {
        scaled_car(self.nominal, p)
    }

    /// What the estimate of the model's spectra reads at every bin, `[(bin·l + a)·l + b]`, in
    /// the scaled channels.
    pub(super) fn spectra(&self, p: &[f64]) -> Vec<C> {
        self.estimate.expected(&self.density(p))
    }

    /// Channel `a`'s noise density at `f` Hz: white, plus the red parts where it has them, plus
    /// the rates' noise through their couplings ([`Self::coupled_pairs`]) where it is a
    /// displacement.
    pub(super) fn noise(&self, p: &[f64], a: usize, f: f64) -> f64 {
        // Channel a's place among the red channels, without the list (this runs per bin).
        let slot = (self.options.red_noise && self.rows[a].red)
            .then(|| self.rows[..a].iter().filter(|r| r.red).count());
        let red = slot.map_or(0.0, |k| {
            RED_SLOPES
                .iter()
                .enumerate()
                .map(|(j, n)| {
                    p[self.red_index() + RED_SLOPES.len() * k + j].exp()
                        * (RED_NOISE_PIVOT_HZ / f).powi(*n)
                })
                .sum()
        });
        let shared: f64 = self
            .coupled
            .iter()
            .enumerate()
            .filter(|(_, (z, _))| *z == a)
            .map(|(k, &(_, q))| self.coupling(p, k, f).norm_sqr() * p[14 + q].exp())
            .sum();
        p[14 + a].exp() + red + shared
    }

    /// Per channel, the share of the model's power in `band_hz` that is the car's (not noise).
    pub(super) fn signal_shares(&self, p: &[f64], band_hz: (f64, f64)) -> Vec<f64> {
        let l = self.channels();
        let density = self.density(p);
        (0..l)
            .map(|a| {
                let (mut total, mut noise) = (0.0, 0.0);
                for (k, &f) in self.model_frequencies_hz.iter().enumerate() {
                    if (band_hz.0..=band_hz.1).contains(&f) {
                        total += density[(k * l + a) * l + a].re;
                        noise += self.noise(p, a, f);
                    }
                }
                if total > 0.0 {
                    1.0 - noise / total
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// The model's spectral density at [`Self::model_frequencies_hz`].
    pub(super) fn density(&self, p: &[f64]) -> Vec<C> {
        self.density_with(p, &SMatrix::zeros())
    }

    /// [`Self::density`] with `extra` added to the body's mass matrix (z, pitch, roll, about the
    /// nominal centre of gravity): what a load on the body does ([`mass_response`]).
    pub(super) fn density_with(&self, p: &[f64], extra: &SMatrix<f64, 3, 3>) -> Vec<C> {
        let dynamics = self.dynamics(p, extra);
        let l = self.channels();
        let mut out = Vec::with_capacity(self.model_frequencies_hz.len() * l * l);
        for &f in &self.model_frequencies_hz {
            let r = dynamics.respond(self, p, f);
            for a in 0..l {
                for b in 0..l {
                    out.push(r.signal(a, b) + self.noise_between(p, a, b, f));
                }
            }
        }
        out
    }

    /// The noise's part of the density between channels `a` and `b` at `f` Hz: a channel's own
    /// noise on the diagonal, the shared noise off it.
    pub(super) fn noise_between(&self, p: &[f64], a: usize, b: usize, f: f64) -> C {
        if a == b {
            C::new(self.noise(p, a, f), 0.0)
        } else if !self.coupled.is_empty() {
            self.shared_noise(p, a, b, f)
        } else {
            C::new(0.0, 0.0)
        }
    }

    /// The car at `p` with `extra` on the body's mass matrix, ready to respond at any
    /// frequency.
    pub(super) fn dynamics(&self, p: &[f64], extra: &SMatrix<f64, 3, 3>) -> Dynamics {
        let car = self.car(p);
        let mut m = car.mass_matrix();
        let extra = extra + self.load_mass(p);
        for r in 0..3 {
            for q in 0..3 {
                m[(r, q)] += extra[(r, q)];
            }
        }
        Dynamics {
            m,
            k: car.stiffness_matrix(),
            c: car.damping_matrix(),
            kr: car.road_input_matrix(),
            level: p[12].exp(),
            corner: p[13].exp(),
            tau_s: self.delay_s(p),
            coherence: self.coherence(p),
        }
    }
}

/// The model's car at one parameter vector: mass, stiffness, damping and road-input matrices,
/// the input's level and low-pass corner, the rear delay.
pub(super) struct Dynamics {
    pub(super) m: SMatrix<f64, 7, 7>,
    pub(super) k: SMatrix<f64, 7, 7>,
    pub(super) c: SMatrix<f64, 7, 7>,
    pub(super) kr: SMatrix<f64, 7, 4>,
    pub(super) level: f64,
    pub(super) corner: f64,
    pub(super) tau_s: f64,
    /// The tracks' coherence γ.
    pub(super) coherence: f64,
}

/// The car's response at one frequency ω to the two road tracks.
pub(super) struct Response {
    pub(super) w: f64,
    /// The factorised dynamic stiffness Z = K − ω²M + iωC.
    pub(super) lu: nalgebra::LU<C, nalgebra::Const<7>, nalgebra::Const<7>>,
    /// Road inputs FL, FR, RL, RR from two independent unit inputs (e^{−iωτ} on the rear):
    /// the left track is the first, the right one γ·first + √(1 − γ²)·second, so that the
    /// tracks have coherence γ.
    pub(super) tracks: SMatrix<C, 4, 2>,
    /// The degrees of freedom per unit of each track, Z⁻¹·K_r·tracks.
    pub(super) q: SMatrix<C, 7, 2>,
    /// The road's density factor at ω: level × shape / ((ω² + a²)·(1 + (ω/ω_c)⁴)).
    pub(super) input: f64,
    /// Per channel, its response to each track (scaled, differentiated as the channel is).
    pub(super) g: Vec<[C; 2]>,
    /// Per channel, what it multiplies the body's motion by: (iω)^derivative × its scale.
    pub(super) factor: Vec<C>,
}

impl Response {
    /// The car's part of the density between channels `a` and `b`.
    pub(super) fn signal(&self, a: usize, b: usize) -> C {
        (self.g[a][0] * self.g[b][0].conj() + self.g[a][1] * self.g[b][1].conj()) * self.input
    }
}

impl Dynamics {
    /// The response at `f` Hz on `problem`'s channels (parameters `p` for the road's shape).
    pub(super) fn respond(&self, problem: &Problem, p: &[f64], f: f64) -> Response {
        let w = 2.0 * std::f64::consts::PI * f;
        let (k, m, c) = (&self.k, &self.m, &self.c);
        let dynamic = SMatrix::<C, 7, 7>::from_fn(|r, q| {
            C::new(k[(r, q)] - w * w * m[(r, q)], w * c[(r, q)])
        });
        let delay = C::from_polar(1.0, -w * self.tau_s);
        let (g, rest) = (
            self.coherence,
            (1.0 - self.coherence.powi(2)).max(0.0).sqrt(),
        );
        let tracks = SMatrix::<C, 4, 2>::from_fn(|i, t| {
            let at = if i < 2 { C::new(1.0, 0.0) } else { delay };
            // FL and RL ride the left track, FR and RR the right one.
            let weight = match (i % 2, t) {
                (0, 0) => 1.0,
                (0, _) => 0.0,
                (_, 0) => g,
                _ => rest,
            };
            at * weight
        });
        let rhs = self.kr.map(|v| C::new(v, 0.0)) * tracks;
        let lu = dynamic.lu();
        let q = lu.solve(&rhs).unwrap_or_else(SMatrix::<C, 7, 2>::zeros);
        let a = problem.road_corner;
        let input = self.level * problem.road_shape(p, w)
            / ((w * w + a * a) * (1.0 + (w / self.corner).powi(4)));
        let factor: Vec<C> = problem
            .rows
            .iter()
            .zip(&problem.scale)
            .map(|(row, s)| C::new(0.0, w).powu(row.derivative) * s)
            .collect();
        let g = problem
            .rows
            .iter()
            .zip(&factor)
            .map(|(row, factor)| {
                std::array::from_fn(|t| {
                    (0..3).map(|d| q[(d, t)] * row.lever[d]).sum::<C>() * factor
                })
            })
            .collect();
        Response {
            w,
            lu,
            tracks,
            q,
            input,
            g,
            factor,
        }
    }
}
