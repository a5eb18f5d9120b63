//! Road-model fit: the delayed-input correction done by modelling the input rather than by
//! dropping lags. The car's masses, inertias and geometry are known (the reference model's);
//! the spring, damper and tire of every corner are not. The road is two independent ISO 8608
//! tracks, displacement density ∝ 1/(ω² + a²) with a = 2π·0.011 cycles/m·v (the band's lower
//! edge), and each rear wheel sees its front wheel's track τ later, τ fitted from
//! wheelbase/speed (or held there). The output spectrum is then
//! S(ω) = s·G(ω)·G(ω)ᴴ/((ω² + a²)·(1 + (ω/ω_c)⁴)) + N(ω), G =
//! (channels ← road inputs of the 7-DOF model) × (inputs ← tracks, with e^{−iωτ} on the rear);
//! the low-pass ω_c stands for what shortens the road a tire feels (its rigid-wheel envelope,
//! the profile's sampling), N the channels' noise: white (σ²), red for a displacement
//! ([`FitOptions::red_noise`]), and the rate channels' noise shared with the displacement
//! ([`FitOptions::coupled_noise`]). The twelve corner parameters, the input level s, ω_c, the
//! noise's levels and couplings and τ are fitted to the measured spectra by Whittle's likelihood,
//! Σ_ω ln det S + tr(S⁻¹Ŝ) (Fisher scoring with Levenberg–Marquardt damping), S read as the
//! Welch estimate reads it ([`Spectra::expected`]: the window's mean over neighbouring bins,
//! which the delay turns into power where the model at one frequency would hold only noise). The modes are those of the
//! fitted model; the corner parameters as ratios to nominal are what a fault verdict needs.
//!
//! Parameters are logarithms of ratios to the nominal car, so they stay positive and the first
//! guess is the nominal car (a monitor knows the car it watches; the fault is what it looks for).
//!
//! The delay is fitted because the spectra know it far better than a speedometer: held at
//! wheelbase/speed with the speed 0.1 % off, a corner-acceleration fit moves pitch by 1 %
//! (1 % off: bounce +4.5 %, pitch +18 %, roll +12 %, 20 seeds), while fitted it lands within
//! 0.008 % of the true delay from a speed 5 % off (camera channels: 0.25 %), the modes as with
//! the exact speed.

use bumpstop_models::channels::ChannelRole;
use bumpstop_models::load::MAX_LOAD_KG;
use bumpstop_models::{FullCar, Mode, ModeLabel};
use nalgebra::{Complex, DMatrix, SMatrix};
use serde::Serialize;

use super::ModalError;
use super::identify::{LEVELS, normal_quantile, student_t};
use super::road::RoadKinematics;
use super::spectra::Spectra;

type C = Complex<f64>;

/// Largest change of a corner parameter the fit may reach, as a factor either way (chosen: far
/// beyond any fault of interest, short of where the model stops meaning anything).
pub const MAX_RATIO: f64 = 5.0;
/// Largest change of the rear delay the fit may reach from wheelbase/speed, as a factor either
/// way (chosen: a speed known to 10 %, far worse than any speedometer).
pub const MAX_DELAY_RATIO: f64 = 1.1;
/// Steps of the grid over the delay's range the fit starts from (chosen: 1 % apart at ±10 %).
const DELAY_GRID: usize = 20;
/// Iteration limits (chosen; the campaigns' 120 s fits converge in 10–60, their replicates in
/// about 10; a few roads' faulted cars need more: road seed 8 with the RR tire or damper at 80 %
/// stopped unconverged at 80 and converges within 200, to the right part).
pub const MAX_ITERATIONS: usize = 200;
/// Largest change of any parameter's logarithm in one scoring step (chosen: a factor 1.65).
const MAX_STEP: f64 = 0.5;
/// The same for the logarithms of the channels' noise levels (chosen: a factor 20).
const MAX_NOISE_STEP: f64 = 3.0;
/// Iterations of a [`LoadProbe`] fit, started at the car it is asked about (chosen: they
/// converge in 5–20).
const PROBE_ITERATIONS: usize = 60;
/// Largest steps of a fitted load's mass and lever in one scoring step (chosen: a tenth of a
/// heavy load, a fifth of a seat's pitch).
const LOAD_MAX_STEP_KG: f64 = 25.0;
const LOAD_MAX_STEP_M: f64 = 0.2;
/// Masses a fitted load starts from, kg, each at [`LOAD_START_LEVERS`] levers spread over its
/// range; the best start is scored (chosen: a passenger to three).
const LOAD_START_KG: [f64; 3] = [50.0, 100.0, 200.0];
const LOAD_START_LEVERS: usize = 7;
/// Iterations of a jackknife replicate, warm-started from the full fit.
const REPLICATE_ITERATIONS: usize = 20;
/// First guesses (chosen): the input's low-pass corner well above the band, 1 % white noise.
const START_CORNER_HZ: f64 = 30.0;
/// The range of the input's low-pass corner (chosen: from below the body modes to ten times the
/// band's top, where it no longer shapes the band; unbounded, it drifts off to infinity on
/// channels that do not see it, and the fit's steps go to it rather than to the car).
const CORNER_RANGE_HZ: [f64; 2] = [1.0, 200.0];
const START_NOISE: f64 = 0.01;
/// Where the body modes are, Hz, and the least share of some channel's power there that must be
/// the car's for the fit to mean anything (chosen: the monitor's consumer-IMU z keeps about 0.75
/// there, the rate channels more).
const BODY_BAND_HZ: (f64, f64) = (1.0, 2.0);
const MIN_SIGNAL_SHARE: f64 = 0.5;
/// Lowest white noise level, relative to the channel's mean density (chosen: far below any
/// sensor's; a noiseless channel — the ideal IMU's gyro — otherwise walks its logarithm down
/// by a step each iteration, gaining nothing, until the iterations run out).
const WHITE_NOISE_FLOOR: f64 = 1e-10;

/// What the fit fits beyond the car.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FitOptions {
    /// The rear delay (from wheelbase/speed, within [`MAX_DELAY_RATIO`]), else held there.
    pub fit_delay: bool,
    /// The road spectrum's shape on top of ISO 8608's n⁻² ([`RoadShape`]: a slope and,
    /// where some channel is a rate or an acceleration, a break of the slope at a fitted
    /// frequency, else a curvature), else ISO 8608's n⁻² as it is.
    pub road_shape: bool,
    /// The camera displacement's noise has red parts too, ∝ ω⁻² and ω⁻⁴ (levels fitted): what
    /// a monitor's displacement carries — steps at marker hand-overs (a random walk), and below
    /// its markers' fusion crossover the gyro's attitude error × range, which the
    /// accelerometer's integration hands over to the markers there — else every channel's
    /// noise is white. (Angles from an IMU's filter are not given one:
    /// with the road's shape free it made their noise split ambiguous; their rates are white.)
    pub red_noise: bool,
    /// The camera displacement's error shares the gyro's noise (with [`Self::red_noise`], where
    /// the rates are channels too): the monitor's markers carry the gyro's attitude error ×
    /// range below their crossover with the accelerometer, so the displacement's error is
    /// the rate channel's noise through T(ω) = Σ c_n·(ω₀/iω)ⁿ, n = 1, 2 ([`COUPLED_SLOPES`];
    /// c_n fitted) — a cross-spectrum between the two channels that is noise, not car. Left
    /// out, the fit reads it as the car's (a consumer IMU on a smooth road: the modes 0.7 %
    /// low, the rear tires 4 % stiff).
    pub coupled_noise: bool,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            fit_delay: true,
            road_shape: true,
            red_noise: true,
            coupled_noise: true,
        }
    }
}

/// Range of the fitted change of the road's waviness from ISO 8608's 2 (chosen: waviness 0.5–4,
/// measured roads span 1.5–3.5).
pub const ROAD_SLOPE_RANGE: (f64, f64) = (-1.5, 2.0);
/// Range of the fitted curvature of the road's log-spectrum against ln(ω/ω_ref) (chosen: two
/// slopes a waviness of ±2 apart meeting in the band, smoothed, fall within it).
pub const ROAD_CURVATURE_RANGE: (f64, f64) = (-1.5, 1.5);
/// Where the red noise's levels are taken, Hz (the band's lower edge); they start at a tenth of
/// the white noise's start (chosen).
const RED_NOISE_PIVOT_HZ: f64 = 0.5;
/// The red noise's parts, ∝ ω⁻ⁿ: a random walk (the displacement's steps at marker hand-overs,
/// ω⁻²) and what the fusion crossover lets through of the gyro's attitude error (ω⁻⁴).
const RED_SLOPES: [i32; 2] = [2, 4];
const START_RED_NOISE: f64 = 1e-3;
/// The powers of ω₀/iω (ω₀ at [`RED_NOISE_PIVOT_HZ`]) through which the rate channels' noise
/// reaches the displacement's error ([`FitOptions::coupled_noise`]): the markers' height of the
/// gyro's attitude error (the noise integrated, × range: n = 1), and the same through the
/// fusion filter's first-order marker tail above its crossover (n = 2).
const COUPLED_SLOPES: [i32; 2] = [1, 2];
/// Range of each coupling coefficient c_n, in the scaled channels (chosen: far beyond any
/// measured; a rate channel without noise leaves it unseen, and the range keeps it finite).
const COUPLED_LIMIT: f64 = 1e3;
/// Lowest red noise level (its logarithm's bound), relative to the channel's mean density:
/// below it the term is nothing beside the displacement's own power at the band's lower edge,
/// and nearer zero the fit crawls towards it for its iterations (chosen).
const RED_NOISE_FLOOR: f64 = 1e-5;

/// Where the shape's slope and curvature pivot, Hz (chosen: the body modes, so that the level
/// and the shape are fitted nearly independently there).
pub const ROAD_SHAPE_PIVOT_HZ: f64 = 1.5;
/// Range of the fitted change of waviness below the break (chosen: ISO 8608's two-slope roads
/// and the measured ones differ by up to 2).
pub const ROAD_BREAK_CHANGE_RANGE: (f64, f64) = (-2.5, 2.5);
/// Range of the break's frequency, Hz (chosen: from the band's lower edge to well above the
/// body modes; beyond it a break is a single slope to the band).
pub const ROAD_BREAK_RANGE_HZ: (f64, f64) = (0.5, 8.0);
/// How sharply the slope breaks: the width of the bend in ln-frequency (chosen: measured on the
/// chain's two-slope roads, a bend 0.4 wide leaves the dampers 6–7 % stiff, 0.15 wide 2.5–4 %).
const ROAD_BREAK_WIDTH: f64 = 0.15;
/// A change of waviness at the break below which its frequency is held (chosen: a hundredth
/// of a waviness bends the spectrum by 0.3 % across the band).
const IDLE_BREAK_CHANGE: f64 = 0.01;
/// The grid the break is started from (a break the size of nothing has no gradient in its
/// frequency): changes of waviness and break frequencies tried, the best taken.
const BREAK_GRID: (usize, usize) = (5, 8);
/// The least gain of log-likelihood an iteration must expect for the fit to go on (chosen: it
/// moves a parameter by about 0.05 of its standard error).
const LIKELIHOOD_GAIN_FLOOR: f64 = 1e-3;

/// The form of the road spectrum's fitted shape, a factor on ISO 8608's n⁻²: with x =
/// ln(√(ω² + a²)/ω_ref), e^(−e·x + …).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RoadShape {
    /// A slope e and a curvature c·x²: smooth, for channel sets of displacements and angles
    /// only, whose spectra fall as ω⁻⁴ above the body modes so that their noise hides the road's
    /// shape there (a slope break, free to sit at the body modes, trades with the dampers:
    /// reference camera channels on a two-slope road, dampers +7…+9 % with it).
    Curved,
    /// A slope e and a break: below the frequency f_b the waviness changes by d (ISO 8608's
    /// two-slope roads), bent over [`ROAD_BREAK_WIDTH`]. For channel sets with a rate or an
    /// acceleration, which see the road's shape above the body modes (the chain's two-slope
    /// roads: dampers +9…+10 % curved, +2.5…+4 % with the break).
    TwoSlope,
}

/// The fitted road shape, as a road description reads it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FittedRoad {
    pub shape: RoadShape,
    /// ISO 8608's waviness w (displacement density ∝ n^−w) above the break, or at the pivot
    /// for the curved shape.
    pub waviness: f64,
    /// [`RoadShape::TwoSlope`]: the waviness below the break and where it is, Hz and (with the
    /// speed) cycles per metre.
    pub waviness_low: Option<f64>,
    pub break_hz: Option<f64>,
    pub break_cycles_per_m: Option<f64>,
    /// [`RoadShape::Curved`]: the curvature of the log-spectrum against ln-frequency.
    pub curvature: Option<f64>,
    /// Shape parameters that ended on the edge of their range, e.g. "break frequency".
    pub at_limit: Vec<String>,
}

/// Fitted corner parameters as ratios to the nominal car, FL, FR, RL, RR.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CornerRatios {
    pub spring: [f64; 4],
    pub damper: [f64; 4],
    pub tire: [f64; 4],
    /// The parameters that ended on the edge of their range ([`MAX_RATIO`] either way), e.g.
    /// "damper FR": the fit was stopped there rather than put there by the spectra, so the
    /// model does not explain them (a speed held wrong, the wrong preset or channels).
    pub at_limit: Vec<String>,
    /// 95 % intervals of each ratio, `[low, high]`, in the order of the ratios: the larger of
    /// the jackknife's (Student's t over the replicates) and the information's (normal
    /// quantile), taken on the logarithm as fitted, as for the modes
    /// ([`modes_with_spread`]).
    pub spring_ci95: [[f64; 2]; 4],
    pub damper_ci95: [[f64; 2]; 4],
    pub tire_ci95: [[f64; 2]; 4],
    /// The same at 99.9 %: t's and the normal's quantiles at that level, so not a multiple of
    /// the 95 % interval where the jackknife's few replicates set it (with four, t's tail is
    /// 4.1 times wider at 99.9 % than at 95 %, the normal's 1.7).
    pub spring_ci999: [[f64; 2]; 4],
    pub damper_ci999: [[f64; 2]; 4],
    pub tire_ci999: [[f64; 2]; 4],
    /// Covariance of the twelve log-ratios (springs, dampers, tires, FL … RR): the variances
    /// those intervals imply ((half-width / 1.96)²; infinite where nothing is known), the
    /// correlations the information gives (none where it is missing). What a diagnosis weighs a
    /// departure from its baseline with.
    pub log_covariance: [[f64; 12]; 12],
    /// What the fit, which holds the masses at the preset's, makes of a change of the body's
    /// mass matrix, to first order: the departure of the twelve log-ratios (rows, in their order)
    /// per unit change of each entry of that matrix about the nominal centre of gravity
    /// (columns [`MASS_ENTRIES`]: kg, kg·m, kg·m²) — the pseudo-true shift F⁻¹·I₍p,m₎ of a
    /// misspecified likelihood ([`load_response`] for a load). None where the fit has no
    /// information.
    pub mass_response: Option<[[f64; 6]; 12]>,
}

/// The body mass matrix's entries [`CornerRatios::mass_response`] is given for, (row, column)
/// of (z, pitch, roll); an off-diagonal entry changes with its mirror.
pub const MASS_ENTRIES: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];

/// The departure of the twelve log-ratios a load of 1 kg `x_m` forward of the nominal centre of
/// gravity and `y_m` off the centreline gives, from a fit's [`CornerRatios::mass_response`].
/// The load is put on the body as [`bumpstop_models::load::loaded`] puts it: its mass on the
/// centreline with its pitch lever (mass matrix + l·lᵀ, l = (1, −x) in z and pitch), its lateral
/// place in the roll inertia alone (+ y²), so which side it sits on is not seen.
pub fn load_response(mass_response: &[[f64; 6]; 12], x_m: f64, y_m: f64) -> [f64; 12] {
    let weights = MASS_ENTRIES.map(|entry| match entry {
        (0, 0) => 1.0,
        (0, 1) => -x_m,
        (1, 1) => x_m * x_m,
        (2, 2) => y_m * y_m,
        _ => 0.0,
    });
    std::array::from_fn(|i| {
        mass_response[i]
            .iter()
            .zip(&weights)
            .map(|(g, w)| g * w)
            .sum()
    })
}

impl CornerRatios {
    /// The twelve log-ratios in the fit's order: springs, dampers, tires, FL … RR.
    pub fn log_ratios(&self) -> [f64; 12] {
        std::array::from_fn(|i| match i / 4 {
            0 => self.spring[i % 4].ln(),
            1 => self.damper[i % 4].ln(),
            _ => self.tire[i % 4].ln(),
        })
    }
}

/// Per corner parameter (springs, dampers, tires, FL … RR) the half-width of its log-ratio's
/// interval at `level`: the larger of the jackknife's over `replicates` (Student's t; their
/// variance scaled by `variance_factor`) and the information's (the normal quantile × √ of
/// `covariance`'s diagonal).
fn log_ratio_half_widths(
    nominal: &FullCar,
    p: &[f64],
    replicates: &[FullCar],
    variance_factor: f64,
    covariance: Option<&DMatrix<f64>>,
    level: f64,
) -> [f64; 12] {
    let log_ratios = |car: &FullCar| -> [f64; 12] {
        std::array::from_fn(|i| {
            let (c, n) = (&car.corners[i % 4], &nominal.corners[i % 4]);
            match i / 4 {
                0 => (c.spring_n_per_m / n.spring_n_per_m).ln(),
                1 => (c.damper_n_s_per_m / n.damper_n_s_per_m).ln(),
                _ => (c.tire_n_per_m / n.tire_n_per_m).ln(),
            }
        })
    };
    let reps: Vec<[f64; 12]> = replicates.iter().map(log_ratios).collect();
    let g = reps.len() as f64;
    std::array::from_fn(|i| {
        let jackknife = if reps.len() < 3 {
            0.0
        } else {
            let mean = reps.iter().map(|r| r[i]).sum::<f64>() / g;
            let d = reps.iter().map(|r| (r[i] - mean).powi(2)).sum::<f64>();
            student_t(reps.len(), level) * ((g - 1.0) / g * d * variance_factor).sqrt()
        };
        let information =
            covariance.map_or(0.0, |c| normal_quantile(level) * c[(i, i)].max(0.0).sqrt());
        // Where the information is missing and the jackknife too, nothing is known.
        let w = jackknife.max(information);
        if w > 0.0 || p[i].is_nan() {
            w
        } else {
            f64::INFINITY
        }
    })
}

/// [`CornerRatios::log_covariance`] from the 95 % half-widths and the information's covariance
/// (whose correlations it keeps).
fn log_ratio_covariance(half: &[f64; 12], information: Option<&DMatrix<f64>>) -> [[f64; 12]; 12] {
    let sd: [f64; 12] = std::array::from_fn(|i| half[i] / 1.96);
    let correlation = |i: usize, j: usize| {
        if i == j {
            return 1.0;
        }
        information.map_or(0.0, |c| {
            let scale = (c[(i, i)] * c[(j, j)]).sqrt();
            if scale > 0.0 && scale.is_finite() {
                (c[(i, j)] / scale).clamp(-1.0, 1.0)
            } else {
                0.0
            }
        })
    };
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let r = correlation(i, j);
            if r == 0.0 { 0.0 } else { r * sd[i] * sd[j] }
        })
    })
}

#[derive(Debug, Clone)]
pub struct RoadModelFit {
    pub car: FullCar,
    pub ratios: CornerRatios,
    pub iterations: usize,
    /// Whether the fit stopped because nothing more was to be gained, rather than at
    /// [`MAX_ITERATIONS`] (then its result is where it stopped, not an optimum).
    pub converged: bool,
    /// Jackknife replicates of the car (one per left-out group of windows).
    pub replicates: Vec<FullCar>,
    /// [`Spectra::jackknife_variance_factor`] of the windows fitted.
    pub variance_factor: f64,
    /// Per mode of the fitted car: standard errors of frequency and damping ratio from the
    /// information the spectra hold (the inverse Fisher information of the Welch estimate).
    pub model_spread: Vec<(ModeLabel, f64, f64)>,
    /// How well the fitted model explains the spectra: the variance over the bins of the
    /// standardised residual tr(S⁻¹Ŝ)/l, over the variance Gaussian spectra of the model would
    /// give it (1 / (l·K), K the windows less their overlap). About 1 when the model explains the
    /// estimate (0.92–1.17 on the reference model's records); above when it cannot — a wrong
    /// car, a speed held 10–30 % off (corner accelerations: 6–14 measured; the camera channels
    /// 2.6–3.1, with parameters on the edge of their range) or beyond the fitted delay's reach, a road
    /// not of two independent tracks, or measurement errors that are not white noise (the monitor's `vision` displacement: 17, with the modes
    /// still within 1 %). A figure to read, not a verdict.
    pub residual_dispersion: f64,
    /// The rear wheels' delay, when fitted rather than taken from the speed.
    pub delay: Option<FittedDelay>,
    /// The road spectrum's fitted shape, when fitted ([`FitOptions::road_shape`]).
    pub road: Option<FittedRoad>,
    /// The load fitted with the parts, where the fit carried one ([`LoadProbe::fit_carrying`]).
    pub load: Option<PointLoad>,
    /// The fit kept, to ask what it would make of another car ([`LoadProbe`]).
    pub probe: LoadProbe,
}

/// A fit kept with its spectra, so a diagnosis can ask exactly what the fit makes of a car
/// with a load (the mass response is its first-order answer, good to 10 kg; at 80 kg the
/// fitted road shape takes up part of a load and the dampers move half as far as it says), or
/// fit a load on a known car where the twelve parts alone explain nothing ([`Self::fit_load`]).
#[derive(Debug, Clone)]
pub struct LoadProbe {
    spectra: Spectra,
    roles: Vec<ChannelRole>,
    nominal: FullCar,
    camera_x_m: f64,
    road: RoadKinematics,
    options: FitOptions,
    /// The load the fit carried (zero for the car alone).
    carried: SMatrix<f64, 3, 3>,
    /// Where the fit ended (or, for a fit that failed, where it started).
    fitted: Vec<f64>,
}

/// A point load on the body's centreline as a fit found it, with its standard errors from the
/// information.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointLoad {
    pub mass_kg: f64,
    pub mass_std_kg: f64,
    /// Forward of the nominal centre of gravity (the fit's frame).
    pub lever_m: f64,
    pub lever_std_m: f64,
}

/// A point load fitted on a known car ([`LoadProbe::fit_load`]).
#[derive(Debug, Clone, PartialEq)]
pub struct FittedLoad {
    pub load: PointLoad,
    /// The likelihood-ratio statistic against the same car carrying nothing (its road and
    /// noise refitted): about χ² with two degrees of freedom when it carries nothing.
    pub statistic: f64,
    pub converged: bool,
    pub residual_dispersion: f64,
    lever_range_m: (f64, f64),
    /// Where the fit ended: a start for the parts' fit that carries it
    /// ([`LoadProbe::fit_carrying`]).
    parameters: Vec<f64>,
}

impl LoadProbe {
    /// A probe for spectra whose own fit failed, started where that fit started.
    pub fn unfitted(
        spectra: &Spectra,
        roles: &[ChannelRole],
        nominal: &FullCar,
        camera_x_m: f64,
        road: RoadKinematics,
        options: FitOptions,
    ) -> Option<Self> {
        let (_, _, start) = prepare(spectra, roles, nominal, camera_x_m, road, options).ok()?;
        Some(Self {
            spectra: spectra.clone(),
            roles: roles.to_vec(),
            nominal: nominal.clone(),
            camera_x_m,
            road,
            options,
            carried: SMatrix::zeros(),
            fitted: start,
        })
    }

    /// This probe's problem and its measured spectra.
    fn problem(&self) -> Option<(Problem<'_>, Vec<C>)> {
        let (mut problem, measured) = setup(
            &self.spectra,
            &self.roles,
            &self.nominal,
            self.camera_x_m,
            self.road,
            self.options,
        )
        .ok()?;
        problem.carried = self.carried;
        Some((problem, measured))
    }

    /// The twelve log-ratios the fit finds on the model's own spectra (no estimation error) of
    /// the car with corner log-ratios `corners`, this fit's road and noise, and `extra` added
    /// to the body's mass matrix (z, pitch, roll about the nominal centre of gravity). None
    /// where that model has no valid spectra.
    pub fn fitted_log_ratios(
        &self,
        corners: &[f64; 12],
        extra: &SMatrix<f64, 3, 3>,
    ) -> Option<[f64; 12]> {
        let (problem, _) = self.problem()?;
        let mut start = self.fitted.clone();
        start[..12].copy_from_slice(corners);
        let spectra = problem
            .estimate
            .expected(&problem.density_with(&start, extra));
        inverses(&spectra, problem.channels())?;
        let p = scoring(&problem, &spectra, &start, PROBE_ITERATIONS).parameters;
        p[..12]
            .iter()
            .all(|v| v.is_finite())
            .then(|| std::array::from_fn(|i| p[i]))
    }

    /// A point load on the centreline fitted to the measured spectra on the car with corner
    /// log-ratios `corners` (held): its mass (0–[`MAX_LOAD_KG`]) and its lever forward of the
    /// nominal centre of gravity (within `lever_range_m`), with the road and the noise. Started
    /// from the best of a grid of masses and levers. None where no start is a valid model.
    pub fn fit_load(&self, corners: &[f64; 12], lever_range_m: (f64, f64)) -> Option<FittedLoad> {
        let (mut problem, measured) = self.problem()?;
        problem.hold_corners = true;
        let mut base = self.fitted.clone();
        base[..12].copy_from_slice(corners);
        // The same car carrying nothing, its road and noise refitted: what the load is weighed
        // against.
        let alone = scoring(&problem, &measured, &base, MAX_ITERATIONS);
        let alone_value = alone.evaluation.as_ref()?.value;
        problem.load_lever_range_m = Some(lever_range_m);
        let (low, high) = lever_range_m;
        let value = |q: &[f64]| evaluate(&problem, &measured, q).map_or(f64::INFINITY, |e| e.value);
        let start = LOAD_START_KG
            .iter()
            .flat_map(|&m| {
                (0..LOAD_START_LEVERS).map(move |k| {
                    let lever = low + (high - low) * k as f64 / (LOAD_START_LEVERS - 1) as f64;
                    (m, lever)
                })
            })
            .map(|(m, lever)| {
                let mut q = alone.parameters.clone();
                q.extend([m, lever]);
                (value(&q), q)
            })
            .filter(|(v, _)| v.is_finite())
            .min_by(|a, b| a.0.total_cmp(&b.0))?
            .1;
        let scored = scoring(&problem, &measured, &start, MAX_ITERATIONS);
        let evaluation = scored.evaluation.as_ref()?;
        let p = &scored.parameters;
        let covariance = scored
            .information
            .clone()
            .and_then(|fisher| covariance_of(fisher, &self.spectra));
        let information = self.spectra.information_per_bin();
        Some(FittedLoad {
            load: problem.fitted_load(p, covariance.as_ref())?,
            statistic: (2.0 * information * (alone_value - evaluation.value)).max(0.0),
            converged: scored.converged,
            residual_dispersion: dispersion(evaluation, problem.channels(), &self.spectra),
            lever_range_m,
            parameters: p.clone(),
        })
    }

    /// The twelve parts fitted with the load on board, started from `corners` and where the
    /// load's own fit ended; the load is fitted again with them (on corner accelerations a
    /// faulted part moves the load fitted on the healthy car by 10–16 kg), and the parts'
    /// covariance counts its uncertainty ([`RoadModelFit::load`]).
    pub fn fit_carrying(
        &self,
        load: &FittedLoad,
        corners: &[f64; 12],
    ) -> Result<RoadModelFit, ModalError> {
        let (mut problem, measured) = self
            .problem()
            .ok_or_else(|| ModalError::Numerical("no model of these spectra".into()))?;
        problem.load_lever_range_m = Some(load.lever_range_m);
        let mut start = load.parameters.clone();
        start[..12].copy_from_slice(corners);
        fit_from(
            &problem,
            &measured,
            &start,
            &self.roles,
            self.camera_x_m,
            self.road,
        )
    }
}

/// The rear wheels' delay behind the front ones, fitted to the spectra, and the speed it
/// implies with the preset's wheelbase (standard errors from the spectra's information).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FittedDelay {
    /// Wheelbase / the speed given, where the fit started.
    pub given_s: f64,
    pub delay_s: f64,
    pub std_s: f64,
    pub speed_mps: f64,
    pub speed_std_mps: f64,
    /// Whether the delay ended on the edge of its range ([`MAX_DELAY_RATIO`] either way): the
    /// speed given is that far off, or the model does not fit.
    pub at_limit: bool,
}

/// What each channel measures: body-point motion (z, pitch, roll weights), differentiated
/// `derivative` times (a rate × iω, an acceleration × −ω²).
#[derive(Debug, Clone, Copy)]
struct Row {
    lever: [f64; 3],
    derivative: u32,
    /// Whether its noise may be red ([`FitOptions::red_noise`]): the camera's displacement.
    red: bool,
}

fn rows(roles: &[ChannelRole], car: &FullCar, camera_x_m: f64) -> Result<Vec<Row>, ModalError> {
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
fn coupled_pairs(rows: &[Row], options: FitOptions) -> Vec<(usize, usize)> {
    if !(options.coupled_noise && options.red_noise) {
        return Vec::new();
    }
    let of = |keep: fn(&Row) -> bool| (0..rows.len()).filter(move |&a| keep(&rows[a]));
    of(|r| r.red)
        .flat_map(|z| of(|r| r.derivative == 1).map(move |q| (z, q)))
        .collect()
}

/// A point mass `mass_kg` on the body, `lever_m` forward of the nominal centre of gravity and
/// `side_m` off the centreline, as it adds to the body's mass matrix (z, pitch, roll): its
/// height moves as z − lever·pitch (its roll term is the body's symmetric share, m·side²).
pub fn point_load(mass_kg: f64, lever_m: f64, side_m: f64) -> SMatrix<f64, 3, 3> {
    let m = mass_kg;
    SMatrix::<f64, 3, 3>::new(
        m,
        -m * lever_m,
        0.0,
        -m * lever_m,
        m * lever_m * lever_m,
        0.0,
        0.0,
        0.0,
        m * side_m * side_m,
    )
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

/// Which edge of `range` the parameter `v` is on: −1 the low one, +1 the high one, 0 neither
/// (within 1e-9 of a bound counts as on it).
fn edge((low, high): (f64, f64), v: f64) -> f64 {
    if v <= low + 1e-9 {
        -1.0
    } else if v >= high - 1e-9 {
        1.0
    } else {
        0.0
    }
}

/// Everything a model evaluation needs besides the parameters.
struct Problem<'a> {
    nominal: &'a FullCar,
    rows: Vec<Row>,
    /// Per channel, 1 / the RMS of its measured density over the band (conditioning).
    scale: Vec<f64>,
    /// The estimate the model is compared with; the model is evaluated at its
    /// [`Spectra::model_frequencies_hz`] and read through [`Spectra::expected`].
    estimate: &'a Spectra,
    model_frequencies_hz: Vec<f64>,
    /// The rear wheels' delay the speed gives, wheelbase/speed.
    tau_s: f64,
    /// Whether the delay and the road's shape are fitted too.
    options: FitOptions,
    /// The (displacement, rate) channel pairs whose noise is shared ([`coupled_pairs`]).
    coupled: Vec<(usize, usize)>,
    road_corner: f64,
    /// A load the car carries, added to the body's mass matrix (z, pitch, roll about the
    /// nominal centre of gravity; zero for the car alone).
    carried: SMatrix<f64, 3, 3>,
    /// Whether the twelve corner parameters are held where they start (a load fitted on a
    /// known car, [`LoadProbe::fit_load`]).
    hold_corners: bool,
    /// A point load on the centreline fitted too, its mass (kg) and lever (m forward of the
    /// nominal centre of gravity) the last two parameters, the lever within this range.
    load_lever_range_m: Option<(f64, f64)>,
}

impl Problem<'_> {
    fn channels(&self) -> usize {
        self.rows.len()
    }

    fn parameters(&self) -> usize {
        self.load_index()
            + if self.load_lever_range_m.is_some() {
                2
            } else {
                0
            }
    }

    /// Index of the fitted load's mass (its lever follows), where one is fitted.
    fn load_index(&self) -> usize {
        self.coupled_index() + COUPLED_SLOPES.len() * self.coupled_pairs().len()
    }

    /// Index of the first coupling coefficient ([`COUPLED_SLOPES`] per
    /// [`Self::coupled_pairs`]).
    fn coupled_index(&self) -> usize {
        self.red_index() + RED_SLOPES.len() * self.red_channels().len()
    }

    /// The (displacement, rate) channel pairs whose noise is shared, in order.
    fn coupled_pairs(&self) -> &[(usize, usize)] {
        &self.coupled
    }

    /// The coupling T(ω) of pair `k` ([`Self::coupled_pairs`]) at `f` Hz: the displacement's
    /// error per unit of the rate channel's noise.
    fn coupling(&self, p: &[f64], k: usize, f: f64) -> C {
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
    fn shared_noise(&self, p: &[f64], a: usize, b: usize, f: f64) -> C {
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
    fn held(&self, i: usize) -> bool {
        self.hold_corners && i < 12
    }

    /// The load fitted at `p` with its standard errors from `covariance`, where one is fitted.
    fn fitted_load(&self, p: &[f64], covariance: Option<&DMatrix<f64>>) -> Option<PointLoad> {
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
    fn load_mass(&self, p: &[f64]) -> SMatrix<f64, 3, 3> {
        match self.load_lever_range_m {
            Some(_) => {
                let i = self.load_index();
                self.carried + point_load(p[i], p[i + 1], 0.0)
            }
            None => self.carried,
        }
    }

    /// The channels with a red noise term (the camera's displacement), in order.
    fn red_channels(&self) -> Vec<usize> {
        if !self.options.red_noise {
            return Vec::new();
        }
        (0..self.channels()).filter(|&a| self.rows[a].red).collect()
    }

    /// Index of the first red noise level ([`RED_SLOPES`] per [`Self::red_channels`]).
    fn red_index(&self) -> usize {
        14 + self.channels() + usize::from(self.options.fit_delay) + self.shape_parameters()
    }

    /// The form of the road's shape these channels can see ([`RoadShape`]).
    fn shape_form(&self) -> RoadShape {
        if self.rows.iter().any(|r| r.derivative > 0) {
            RoadShape::TwoSlope
        } else {
            RoadShape::Curved
        }
    }

    /// How many parameters the road's shape has: none where it is held at n⁻².
    fn shape_parameters(&self) -> usize {
        match (self.options.road_shape, self.shape_form()) {
            (false, _) => 0,
            (true, RoadShape::Curved) => 2,
            (true, RoadShape::TwoSlope) => 3,
        }
    }

    /// Index of the fitted delay's logarithm, if it is fitted.
    fn delay_index(&self) -> Option<usize> {
        self.options.fit_delay.then(|| 14 + self.channels())
    }

    /// Index of the road shape's slope (the curvature, or the break's change of waviness and
    /// its ln-frequency, follow it), if it is fitted.
    fn shape_index(&self) -> Option<usize> {
        self.options
            .road_shape
            .then(|| 14 + self.channels() + usize::from(self.options.fit_delay))
    }

    /// The road shape's factor at ω ([`RoadShape`]), x = ln(√(ω² + a²)/ω_ref): exp(−e·x +
    /// c·x²), or exp(−e·x + d·s·softplus((x_b − x)/s)) with x_b the break's and s
    /// [`ROAD_BREAK_WIDTH`] — slope −e above the break, −(e + d) below it.
    fn road_shape(&self, p: &[f64], w: f64) -> f64 {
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

    /// Whether parameter `i` is the break's frequency while the break changes the slope by
    /// nothing that matters (below [`IDLE_BREAK_CHANGE`]): its likelihood is flat there, and
    /// steps in it gain nothing but keep the fit from converging. Held until the change grows.
    fn break_is_idle(&self, p: &[f64], i: usize) -> bool {
        self.shape_form() == RoadShape::TwoSlope
            && self
                .shape_index()
                .is_some_and(|s| i == s + 2 && p[s + 1].abs() < IDLE_BREAK_CHANGE)
    }

    /// The range of the break's ln-frequency against the shape's pivot.
    fn break_range(&self) -> (f64, f64) {
        let x = |f: f64| (f / ROAD_SHAPE_PIVOT_HZ).ln();
        (x(ROAD_BREAK_RANGE_HZ.0), x(ROAD_BREAK_RANGE_HZ.1))
    }

    /// The road the shape parameters in `p` describe (`None` where the shape is held).
    fn fitted_road(&self, p: &[f64], speed_mps: f64) -> Option<FittedRoad> {
        let i = self.shape_index()?;
        let ranges = self.ranges();
        let on_edge =
            |k: usize, name: &str| (edge(ranges[i + k], p[i + k]) != 0.0).then(|| name.to_string());
        let waviness = 2.0 + p[i];
        Some(match self.shape_form() {
            RoadShape::Curved => FittedRoad {
                shape: RoadShape::Curved,
                waviness,
                waviness_low: None,
                break_hz: None,
                break_cycles_per_m: None,
                curvature: Some(p[i + 1]),
                at_limit: [on_edge(0, "slope"), on_edge(1, "curvature")]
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
                    at_limit: [
                        on_edge(0, "slope"),
                        on_edge(1, "change of slope"),
                        on_edge(2, "break frequency"),
                    ]
                    .into_iter()
                    .flatten()
                    .collect(),
                }
            }
        })
    }

    fn delay_s(&self, p: &[f64]) -> f64 {
        self.delay_index().map_or(self.tau_s, |i| p[i].exp())
    }

    /// Largest change of parameter `i` in one scoring step: [`MAX_STEP`], or
    /// [`MAX_NOISE_STEP`] for the noise levels.
    fn max_step(&self, i: usize) -> f64 {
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
    fn delay_range(&self) -> (f64, f64) {
        let (given, bound) = (self.tau_s.ln(), MAX_DELAY_RATIO.ln());
        (given - bound, given + bound)
    }

    /// Each parameter's range: the corner parameters within [`MAX_RATIO`] either way, the
    /// low-pass corner within [`CORNER_RANGE_HZ`], the delay within [`Self::delay_range`].
    fn ranges(&self) -> Vec<(f64, f64)> {
        let bound = MAX_RATIO.ln();
        let corner = CORNER_RANGE_HZ.map(|f| (2.0 * std::f64::consts::PI * f).ln());
        (0..self.parameters())
            .map(|i| match i {
                0..=11 => (-bound, bound),
                13 => (corner[0], corner[1]),
                _ if Some(i) == self.delay_index() => self.delay_range(),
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

    fn car(&self, p: &[f64]) -> FullCar {
        scaled_car(self.nominal, p)
    }

    /// What the estimate of the model's spectra reads at every bin, `[(bin·l + a)·l + b]`, in
    /// the scaled channels.
    fn spectra(&self, p: &[f64]) -> Vec<C> {
        self.estimate.expected(&self.density(p))
    }

    /// Channel `a`'s noise density at `f` Hz: white, plus the red parts where it has them, plus
    /// the rates' noise through their couplings ([`Self::coupled_pairs`]) where it is a
    /// displacement.
    fn noise(&self, p: &[f64], a: usize, f: f64) -> f64 {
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
    fn signal_shares(&self, p: &[f64], band_hz: (f64, f64)) -> Vec<f64> {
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
    fn density(&self, p: &[f64]) -> Vec<C> {
        self.density_with(p, &SMatrix::zeros())
    }

    /// [`Self::density`] with `extra` added to the body's mass matrix (z, pitch, roll, about the
    /// nominal centre of gravity): what a load on the body does ([`mass_response`]).
    fn density_with(&self, p: &[f64], extra: &SMatrix<f64, 3, 3>) -> Vec<C> {
        let car = self.car(p);
        let mut m = car.mass_matrix();
        let extra = extra + self.load_mass(p);
        for r in 0..3 {
            for q in 0..3 {
                m[(r, q)] += extra[(r, q)];
            }
        }
        let (k, c, kr) = (
            car.stiffness_matrix(),
            car.damping_matrix(),
            car.road_input_matrix(),
        );
        let l = self.channels();
        let level = p[12].exp();
        let tau_s = self.delay_s(p);
        let mut out = Vec::with_capacity(self.model_frequencies_hz.len() * l * l);
        for &f in &self.model_frequencies_hz {
            let w = 2.0 * std::f64::consts::PI * f;
            let dynamic = SMatrix::<C, 7, 7>::from_fn(|r, q| {
                C::new(k[(r, q)] - w * w * m[(r, q)], w * c[(r, q)])
            });
            let delay = C::from_polar(1.0, -w * tau_s);
            // Road inputs FL, FR, RL, RR from the left and right tracks.
            let tracks = SMatrix::<C, 4, 2>::from_fn(|i, t| {
                let side = if i % 2 == 0 { 0 } else { 1 };
                match (i < 2, side == t) {
                    (_, false) => C::new(0.0, 0.0),
                    (true, true) => C::new(1.0, 0.0),
                    (false, true) => delay,
                }
            });
            let rhs = kr.map(|v| C::new(v, 0.0)) * tracks;
            let q = dynamic
                .lu()
                .solve(&rhs)
                .unwrap_or_else(SMatrix::<C, 7, 2>::zeros);
            let corner = p[13].exp();
            let input = level * self.road_shape(p, w)
                / ((w * w + self.road_corner * self.road_corner) * (1.0 + (w / corner).powi(4)));
            let g: Vec<[C; 2]> = self
                .rows
                .iter()
                .zip(&self.scale)
                .map(|(row, s)| {
                    let factor = C::new(0.0, w).powu(row.derivative) * s;
                    std::array::from_fn(|t| {
                        (0..3).map(|d| q[(d, t)] * row.lever[d]).sum::<C>() * factor
                    })
                })
                .collect();
            for a in 0..l {
                for b in 0..l {
                    let mut v = (g[a][0] * g[b][0].conj() + g[a][1] * g[b][1].conj()) * input;
                    if a == b {
                        v += self.noise(p, a, f);
                    } else if !self.coupled.is_empty() {
                        v += self.shared_noise(p, a, b, f);
                    }
                    out.push(v);
                }
            }
        }
        out
    }
}

/// Per bin: S⁻¹ (l×l) and ln det S; `None` if some S is not positive definite.
fn inverses(s: &[C], l: usize) -> Option<(Vec<DMatrix<C>>, f64)> {
    let mut out = Vec::with_capacity(s.len() / (l * l));
    let mut logdet = 0.0;
    for chunk in s.chunks(l * l) {
        let m = DMatrix::from_row_slice(l, l, chunk);
        let chol = m.cholesky()?;
        logdet += 2.0 * (0..l).map(|i| chol.l_dirty()[(i, i)].re.ln()).sum::<f64>();
        out.push(chol.inverse());
    }
    Some((out, logdet))
}

/// The model at `p`: its spectra, their inverses, per bin tr(S⁻¹Ŝ) and Whittle's negative
/// log-likelihood Σ ln det S + tr(S⁻¹Ŝ) (up to constants); `None` where some S is not positive
/// definite.
struct Evaluation {
    spectra: Vec<C>,
    inverses: Vec<DMatrix<C>>,
    traces: Vec<f64>,
    value: f64,
}

fn evaluate(problem: &Problem, measured: &[C], p: &[f64]) -> Option<Evaluation> {
    let l = problem.channels();
    let spectra = problem.spectra(p);
    let (inverses, logdet) = inverses(&spectra, l)?;
    let traces: Vec<f64> = inverses
        .iter()
        .zip(measured.chunks(l * l))
        .map(|(i, m)| {
            (0..l)
                .map(|a| (0..l).map(|b| (i[(a, b)] * m[b * l + a]).re).sum::<f64>())
                .sum::<f64>()
        })
        .collect();
    let value = logdet + traces.iter().sum::<f64>();
    Some(Evaluation {
        spectra,
        inverses,
        traces,
        value,
    })
}

/// Whittle's Fisher information per unit weight, Σ_bins tr(S⁻¹∂_iS·S⁻¹∂_jS), and the gradient of
/// the objective at `p` (whose evaluation is `current`); derivatives by forward differences.
fn fisher_and_gradient(
    problem: &Problem,
    measured: &[C],
    p: &[f64],
    current: &Evaluation,
) -> (DMatrix<f64>, Vec<f64>) {
    let (l, n) = (problem.channels(), problem.parameters());
    let derivatives = parameter_derivatives(problem, p, current);
    let inv = &current.inverses;
    let mut grad = vec![0.0; n];
    let mut fisher = DMatrix::<f64>::zeros(n, n);
    for (k, m) in measured.chunks(l * l).enumerate() {
        let measured_k = DMatrix::from_row_slice(l, l, m);
        let w = &inv[k] * measured_k; // S⁻¹Ŝ
        for i in 0..n {
            let a = &derivatives[i][k];
            grad[i] += a.trace().re - (a * &w).trace().re;
            for j in i..n {
                let v = (a * &derivatives[j][k]).trace().re;
                fisher[(i, j)] += v;
                if j != i {
                    fisher[(j, i)] += v;
                }
            }
        }
    }
    (fisher, grad)
}

/// A_i = S⁻¹·∂S/∂p_i per bin for every parameter i, at `p` (model `current`), by forward
/// differences.
fn parameter_derivatives(
    problem: &Problem,
    p: &[f64],
    current: &Evaluation,
) -> Vec<Vec<DMatrix<C>>> {
    let (l, h) = (problem.channels(), 1e-6);
    (0..problem.parameters())
        .map(|i| {
            if problem.held(i) {
                // Held by the problem: it never moves, so its derivative is never used.
                return vec![DMatrix::zeros(l, l); current.inverses.len()];
            }
            let mut q = p.to_vec();
            q[i] += h;
            relative_change(&problem.spectra(&q), current, l, h)
        })
        .collect()
}

/// Per bin, S⁻¹·(S' − S)/h: the relative change of the model's spectra from `current`'s to
/// `changed` over a step h.
fn relative_change(changed: &[C], current: &Evaluation, l: usize, h: f64) -> Vec<DMatrix<C>> {
    changed
        .chunks(l * l)
        .zip(current.spectra.chunks(l * l))
        .zip(&current.inverses)
        .map(|((a, b), inv)| {
            let d = DMatrix::from_fn(l, l, |r, c| (a[r * l + c] - b[r * l + c]) / h);
            inv * d
        })
        .collect()
}

/// Where Fisher scoring ended.
struct Scored {
    parameters: Vec<f64>,
    iterations: usize,
    /// The Fisher information of the last point scored (the fitted point, or the one a step
    /// before where the iterations ran out).
    information: Option<DMatrix<f64>>,
    /// The model at `parameters`.
    evaluation: Option<Evaluation>,
    /// Whether scoring stopped because no step gained anything more, rather than at its
    /// iteration limit.
    converged: bool,
}

/// Fisher scoring from `start` for at most `iterations` (information and evaluation `None` if
/// the start is not a valid model).
fn scoring(problem: &Problem, measured: &[C], start: &[f64], iterations: usize) -> Scored {
    let n = problem.parameters();
    let mut p = start.to_vec();
    let Some(mut current) = evaluate(problem, measured, &p) else {
        return Scored {
            parameters: p,
            iterations: 0,
            information: None,
            evaluation: None,
            converged: false,
        };
    };
    let mut mu = 1e-3;
    let ranges = problem.ranges();
    let mut used = 0;
    let mut information = None;
    let mut converged = false;
    for it in 0..iterations {
        used = it + 1;
        let (fisher, grad) = fisher_and_gradient(problem, measured, &p, &current);
        // A parameter on the edge of its range that the step would push beyond it is held for
        // the step (else the clamp undoes most of the step and the rest crawls).
        let at_edge = |i: usize, direction: f64| edge(ranges[i], p[i]) * direction > 0.0;
        let mut improved = false;
        for _ in 0..12 {
            let mut held: Vec<bool> = (0..n)
                .map(|i| problem.held(i) || at_edge(i, -grad[i]) || problem.break_is_idle(&p, i))
                .collect();
            let step = loop {
                let mut damped = fisher.clone();
                let mut rhs = nalgebra::DVector::from_iterator(n, grad.iter().map(|g| -g));
                for i in 0..n {
                    damped[(i, i)] += mu * fisher[(i, i)].max(1e-12);
                    if held[i] {
                        damped.row_mut(i).fill(0.0);
                        damped.column_mut(i).fill(0.0);
                        damped[(i, i)] = 1.0;
                        rhs[i] = 0.0;
                    }
                }
                let Some(step) = damped.lu().solve(&rhs) else {
                    break None;
                };
                let pushed: Vec<usize> = (0..n)
                    .filter(|&i| !held[i] && at_edge(i, step[i]))
                    .collect();
                if pushed.is_empty() {
                    break Some(step);
                }
                pushed.into_iter().for_each(|i| held[i] = true);
            };
            let Some(step) = step else {
                mu *= 10.0;
                continue;
            };
            // What the quadratic model expects the whole step to gain.
            let expected_gain = -grad
                .iter()
                .zip(step.iter())
                .map(|(g, d)| g * d)
                .sum::<f64>();
            // A direction the spectra hardly see (the low-pass corner far above the band) has
            // almost no information, so its step can be thousands: cap it.
            // Noise levels may move further: a level far below the channel's power changes
            // nothing (its step gains nothing until it is on its floor), and capped like the
            // car's parameters it walked down for dozens of iterations with everything else's
            // steps scaled down with it.
            let shrink = (0..n)
                .map(|i| problem.max_step(i) / step[i].abs().max(1e-300))
                .fold(1.0, f64::min);
            let step = step.scale(shrink);
            let trial: Vec<f64> = p
                .iter()
                .zip(step.iter())
                .zip(&ranges)
                .map(|((v, d), (low, high))| (v + d).clamp(*low, *high))
                .collect();
            let Some(trial_eval) =
                evaluate(problem, measured, &trial).filter(|e| e.value < current.value)
            else {
                mu *= 4.0;
                continue;
            };
            let change = trial
                .iter()
                .zip(&p)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            p = trial;
            current = trial_eval;
            mu = (mu / 3.0).max(1e-9);
            // Converged when nothing moves or nothing more is to be gained: a direction the
            // likelihood hardly bends in (a tire the channels barely see) otherwise zig-zags
            // for the rest of the iterations at a gain of 1e-10 of the value.
            // Nor is a gain worth going on for that changes the log-likelihood (the value ×
            // the bins' information) by less than [`LIKELIHOOD_GAIN_FLOOR`]: along a flat
            // valley (a slope's break against the slope itself) the fit otherwise crawls at a
            // hundred-thousandth per step to its iteration limit, moving nothing by a standard
            // error.
            let floor = (1e-9 * current.value.abs().max(1.0))
                .max(LIKELIHOOD_GAIN_FLOOR / problem.estimate.information_per_bin());
            improved = change > 1e-7 && expected_gain > floor;
            break;
        }
        information = Some(fisher);
        if !improved {
            converged = true;
            break;
        }
    }
    Scored {
        parameters: p,
        iterations: used,
        information,
        evaluation: Some(current),
        converged,
    }
}

/// Spectra `[(bin·l + a)·l + b]` in the channels scaled by `scale`.
fn scaled(raw: &[C], scale: &[f64]) -> Vec<C> {
    let l = scale.len();
    raw.iter()
        .enumerate()
        .map(|(i, v)| v * scale[(i / l) % l] * scale[i % l])
        .collect()
}

/// The problem the fit solves on `spectra` and the measured spectra in its scaled channels.
fn setup<'a>(
    spectra: &'a Spectra,
    roles: &[ChannelRole],
    nominal: &'a FullCar,
    camera_x_m: f64,
    road: RoadKinematics,
    options: FitOptions,
) -> Result<(Problem<'a>, Vec<C>), ModalError> {
    let l = roles.len();
    if spectra.windows == 0 || spectra.channels != l {
        return Err(ModalError::Record(
            "no whole spectral window for the road-model fit".into(),
        ));
    }
    let measured_raw = spectra.estimate(None);
    let bins = spectra.frequencies_hz.len();
    let scale: Vec<f64> = (0..l)
        .map(|a| {
            let mean = (0..bins)
                .map(|k| measured_raw[(k * l + a) * l + a].re)
                .sum::<f64>()
                / bins as f64;
            1.0 / mean.max(1e-300).sqrt()
        })
        .collect();
    let measured = scaled(&measured_raw, &scale);
    let rows = rows(roles, nominal, camera_x_m)?;
    let problem = Problem {
        nominal,
        coupled: coupled_pairs(&rows, options),
        rows,
        scale: scale.clone(),
        estimate: spectra,
        model_frequencies_hz: spectra.model_frequencies_hz(),
        tau_s: road.delay_s(),
        options,
        road_corner: 2.0
            * std::f64::consts::PI
            * bumpstop_models::road::BAND_CYCLES_PER_M.0
            * road.speed_mps,
        carried: SMatrix::zeros(),
        hold_corners: false,
        load_lever_range_m: None,
    };
    Ok((problem, measured))
}

/// The fit's problem for `spectra`, the measured spectra scaled as the model is ([`setup`]),
/// and the first guess.
fn prepare<'a>(
    spectra: &'a Spectra,
    roles: &[ChannelRole],
    nominal: &'a FullCar,
    camera_x_m: f64,
    road: RoadKinematics,
    options: FitOptions,
) -> Result<(Problem<'a>, Vec<C>, Vec<f64>), ModalError> {
    let (problem, measured) = setup(spectra, roles, nominal, camera_x_m, road, options)?;
    let (l, bins) = (roles.len(), spectra.frequencies_hz.len());
    // First guess: the nominal car, the input level matching the measured power.
    let mut start = vec![0.0; problem.parameters()];
    start[13] = (2.0 * std::f64::consts::PI * START_CORNER_HZ).ln();
    start[14..14 + l]
        .iter_mut()
        .for_each(|v| *v = START_NOISE.ln());
    let red = problem.red_index();
    start[red..red + RED_SLOPES.len() * problem.red_channels().len()]
        .iter_mut()
        .for_each(|v| *v = START_RED_NOISE.ln());
    if let Some(i) = problem.delay_index() {
        start[i] = problem.tau_s.ln();
    }
    let model = problem.spectra(&start);
    let trace = |s: &[C]| {
        (0..bins)
            .map(|k| (0..l).map(|a| s[(k * l + a) * l + a].re).sum::<f64>())
            .sum::<f64>()
    };
    start[12] = (trace(&measured) / trace(&model).max(1e-300)).ln();
    if let Some(i) = problem
        .shape_index()
        .filter(|_| problem.shape_form() == RoadShape::TwoSlope)
    {
        // A break of no size has no gradient in its frequency: start from the best of a grid
        // of changes (within 0.6 of their range) and frequencies, the level matched to each.
        let (changes, breaks) = BREAK_GRID;
        let (d, b) = (ROAD_BREAK_CHANGE_RANGE, problem.break_range());
        let candidates = (0..changes).flat_map(|j| {
            (0..breaks).map(move |k| {
                (
                    0.6 * (d.0 + (d.1 - d.0) * j as f64 / (changes - 1) as f64),
                    b.0 + (b.1 - b.0) * (k as f64 + 0.5) / breaks as f64,
                )
            })
        });
        let mut best = (f64::INFINITY, start.clone());
        for (change, at) in candidates {
            let mut q = start.clone();
            q[i + 1] = change;
            q[i + 2] = at;
            q[12] += (trace(&measured) / trace(&problem.spectra(&q)).max(1e-300)).ln();
            let v = evaluate(&problem, &measured, &q).map_or(f64::INFINITY, |e| e.value);
            if v < best.0 {
                best = (v, q);
            }
        }
        start = best.1;
    }
    if let Some(i) = problem.delay_index() {
        // The likelihood is not convex in the delay (started 5 % off, a corner-acceleration
        // fit locked onto a car 14 % soft): start from the best of a grid over the range.
        let (low, high) = problem.delay_range();
        let value = |v: f64| {
            let mut q = start.clone();
            q[i] = v;
            evaluate(&problem, &measured, &q).map_or(f64::INFINITY, |e| e.value)
        };
        start[i] = (0..=DELAY_GRID)
            .map(|k| low + (high - low) * k as f64 / DELAY_GRID as f64)
            .map(|v| (v, value(v)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(start[i], |(v, _)| v);
    }
    Ok((problem, measured, start))
}

/// Fits the model to `spectra`; jackknife replicates leave out one group of windows each.
pub fn fit(
    spectra: &Spectra,
    roles: &[ChannelRole],
    nominal: &FullCar,
    camera_x_m: f64,
    road: RoadKinematics,
    options: FitOptions,
) -> Result<RoadModelFit, ModalError> {
    let (problem, measured, start) = prepare(spectra, roles, nominal, camera_x_m, road, options)?;
    fit_from(&problem, &measured, &start, roles, camera_x_m, road)
}

/// Scoring of `problem` from `start`, and the fit it ends at.
fn fit_from(
    problem: &Problem,
    measured: &[C],
    start: &[f64],
    roles: &[ChannelRole],
    camera_x_m: f64,
    road: RoadKinematics,
) -> Result<RoadModelFit, ModalError> {
    let spectra = problem.estimate;
    let Scored {
        parameters: p,
        iterations,
        information,
        evaluation,
        converged,
    } = scoring(problem, measured, start, MAX_ITERATIONS);
    if !p.iter().all(|v| v.is_finite()) {
        return Err(ModalError::Numerical("the road-model fit diverged".into()));
    }
    // A record whose every channel is mostly noise at the body modes carries no car the fit
    // could find: its corner parameters would be whatever the start was (channels of white
    // noise: dispersion 1.05, one damper on the edge, the rest anything).
    let shares = problem.signal_shares(&p, BODY_BAND_HZ);
    let best = shares.iter().copied().fold(0.0, f64::max);
    if best < MIN_SIGNAL_SHARE {
        return Err(ModalError::Numerical(format!(
            "the fitted noise explains these spectra: at the body modes ({}–{} Hz) at most {:.0} % \
             of any channel's power is the car's (expected at least {:.0} %) — no car in this \
             record; check --speed-kmh, --preset and the channels",
            BODY_BAND_HZ.0,
            BODY_BAND_HZ.1,
            best * 100.0,
            MIN_SIGNAL_SHARE * 100.0
        )));
    }
    let car = problem.car(&p);
    let Some(modes) = car.try_modes() else {
        let ratios = |offset: usize| {
            (0..4)
                .map(|i| format!("{:.2}", p[offset + i].exp()))
                .collect::<Vec<_>>()
                .join(" ")
        };
        return Err(ModalError::Numerical(format!(
            "the road-model fit reached a car with an over-damped mode (spring {}, damper {}, \
             tire {} of nominal, FL FR RL RR): the model does not explain these spectra — check \
             --speed-kmh, --preset and the channels",
            ratios(0),
            ratios(4),
            ratios(8)
        )));
    };
    // The parameters' covariance the Welch estimate's information allows: the pseudo-inverse of
    // its Fisher information (see `model_spread`).
    let covariance = information.and_then(|fisher| covariance_of(fisher, spectra));
    let model_spread = covariance
        .as_ref()
        .map(|c| model_spread(problem, &p, &modes, c))
        .unwrap_or_default();
    let mass_response = evaluation
        .as_ref()
        .zip(covariance.as_ref())
        .map(|(e, c)| mass_response(problem, &p, e, c, spectra.information_per_bin()));
    let residual_dispersion =
        evaluation.map_or(f64::NAN, |e| dispersion(&e, problem.channels(), spectra));
    let delay = problem.delay_index().map(|i| {
        let delay_s = p[i].exp();
        // The information's standard error, as for the modes; the delay is fitted as its
        // logarithm.
        let std_s = covariance
            .as_ref()
            .map_or(f64::NAN, |c| delay_s * c[(i, i)].max(0.0).sqrt());
        FittedDelay {
            given_s: problem.tau_s,
            delay_s,
            std_s,
            speed_mps: road.wheelbase_m / delay_s,
            speed_std_mps: road.wheelbase_m / delay_s * std_s / delay_s,
            at_limit: edge(problem.delay_range(), p[i]) != 0.0,
        }
    });
    let groups = spectra.filled_groups();
    let replicates = if groups >= 3 {
        (0..groups)
            .map(|g| {
                let m = scaled(&spectra.estimate(Some(g)), &problem.scale);
                problem.car(&scoring(problem, &m, &p, REPLICATE_ITERATIONS).parameters)
            })
            .collect()
    } else {
        Vec::new()
    };
    let ratio = |offset: usize| std::array::from_fn(|i| p[offset + i].exp());
    let [half, half_999] = LEVELS.map(|level| {
        log_ratio_half_widths(
            problem.nominal,
            &p,
            &replicates,
            spectra.jackknife_variance_factor(),
            covariance.as_ref(),
            level,
        )
    });
    let interval = |offset: usize, half: &[f64; 12]| {
        std::array::from_fn(|i| {
            let (v, h) = (p[offset + i], half[offset + i]);
            [(v - h).exp(), (v + h).exp()]
        })
    };
    let ranges = problem.ranges();
    let at_limit = ["spring", "damper", "tire"]
        .iter()
        .enumerate()
        .flat_map(|(k, kind)| {
            let (p, ranges) = (&p, &ranges);
            ["FL", "FR", "RL", "RR"]
                .iter()
                .enumerate()
                .filter(move |(i, _)| edge(ranges[4 * k + i], p[4 * k + i]) != 0.0)
                .map(move |(_, corner)| format!("{kind} {corner}"))
        })
        .collect();
    Ok(RoadModelFit {
        car,
        ratios: CornerRatios {
            spring: ratio(0),
            damper: ratio(4),
            tire: ratio(8),
            at_limit,
            spring_ci95: interval(0, &half),
            damper_ci95: interval(4, &half),
            tire_ci95: interval(8, &half),
            spring_ci999: interval(0, &half_999),
            damper_ci999: interval(4, &half_999),
            tire_ci999: interval(8, &half_999),
            log_covariance: log_ratio_covariance(&half, covariance.as_ref()),
            mass_response,
        },
        iterations,
        converged,
        replicates,
        variance_factor: spectra.jackknife_variance_factor(),
        model_spread,
        residual_dispersion,
        road: problem.fitted_road(&p, delay.map_or(road.speed_mps, |d| d.speed_mps)),
        delay,
        load: problem.fitted_load(&p, covariance.as_ref()),
        probe: LoadProbe {
            spectra: spectra.clone(),
            roles: roles.to_vec(),
            nominal: problem.nominal.clone(),
            camera_x_m,
            road,
            options: problem.options,
            // The probe's problem carries the fitted load as a fixed one.
            carried: problem.load_mass(&p),
            fitted: p[..problem.load_index()].to_vec(),
        },
    })
}

/// The parameters' covariance from the unit Fisher information `fisher` on `spectra`: the
/// pseudo-inverse of the information the Welch estimate holds.
fn covariance_of(fisher: DMatrix<f64>, spectra: &Spectra) -> Option<DMatrix<f64>> {
    let fisher = fisher * spectra.information_per_bin();
    let scale = fisher.diagonal().amax().max(1e-300);
    fisher.pseudo_inverse(1e-12 * scale).ok()
}

/// [`CornerRatios::mass_response`] at the fitted `p` (model `current`), with the parameters'
/// `covariance` (the inverse of the information, `information_per_bin` times the unit one).
fn mass_response(
    problem: &Problem,
    p: &[f64],
    current: &Evaluation,
    covariance: &DMatrix<f64>,
    information_per_bin: f64,
) -> [[f64; 6]; 12] {
    let (l, n) = (problem.channels(), problem.parameters());
    let parameters = parameter_derivatives(problem, p, current);
    let body = problem.nominal.mass_matrix();
    let entries: Vec<Vec<DMatrix<C>>> = MASS_ENTRIES
        .iter()
        .map(|&(a, b)| {
            // A step of a millionth of the entry's scale.
            let step = 1e-6 * (body[(a, a)] * body[(b, b)]).sqrt();
            let mut extra = SMatrix::<f64, 3, 3>::zeros();
            extra[(a, b)] = step;
            extra[(b, a)] = step;
            let changed = problem.estimate.expected(&problem.density_with(p, &extra));
            relative_change(&changed, current, l, step)
        })
        .collect();
    // I₍p,m₎ = Σ_bins tr(S⁻¹∂_pS·S⁻¹∂_mS), scaled as the covariance is.
    let cross = DMatrix::from_fn(n, MASS_ENTRIES.len(), |i, e| {
        information_per_bin
            * parameters[i]
                .iter()
                .zip(&entries[e])
                .map(|(a, b)| (a * b).trace().re)
                .sum::<f64>()
    });
    let shift = covariance * cross;
    std::array::from_fn(|i| std::array::from_fn(|e| shift[(i, e)]))
}

/// [`RoadModelFit::residual_dispersion`] of the model evaluated in `e`.
fn dispersion(e: &Evaluation, l: usize, spectra: &Spectra) -> f64 {
    let residuals = e.traces.iter().map(|t| t / l as f64);
    let n = e.traces.len() as f64;
    let mean = residuals.clone().sum::<f64>() / n;
    let variance = residuals.map(|r| (r - mean).powi(2)).sum::<f64>() / n;
    let windows = spectra.windows as f64 / spectra.jackknife_variance_factor();
    variance * l as f64 * windows
}

/// Standard errors of the fitted car's modal frequencies and damping ratios from the
/// parameters' covariance I⁺ (the pseudo-inverse of their information): gᵀ·I⁺·g with g the
/// modes' derivatives in the corner parameters. The pseudo-inverse gives directions the spectra do not see (a low-pass corner far above the
/// band, a noise level far below the signal) no variance; they do not move the modes either.
fn model_spread(
    problem: &Problem,
    p: &[f64],
    base: &[Mode],
    covariance: &DMatrix<f64>,
) -> Vec<(ModeLabel, f64, f64)> {
    let h = 1e-5;
    let shifted: Vec<Option<Vec<Mode>>> = (0..12)
        .map(|i| {
            let mut q = p.to_vec();
            q[i] += h;
            problem.car(&q).try_modes()
        })
        .collect();
    base.iter()
        .filter_map(|m| {
            let mut gf = nalgebra::DVector::zeros(12);
            let mut gz = nalgebra::DVector::zeros(12);
            for (i, modes) in shifted.iter().enumerate() {
                let r = modes.as_ref()?.iter().find(|r| r.label == m.label)?;
                gf[i] = (r.frequency_hz - m.frequency_hz) / h;
                gz[i] = (r.damping_ratio - m.damping_ratio) / h;
            }
            let c = covariance.view((0, 0), (12, 12));
            let var = |g: &nalgebra::DVector<f64>| (g.transpose() * c * g)[(0, 0)].max(0.0);
            Some((m.label, var(&gf).sqrt(), var(&gz).sqrt()))
        })
        .collect()
}

/// A fitted mode with its spread ([`modes_with_spread`]).
#[derive(Debug, Clone)]
pub struct ModeSpread {
    pub mode: Mode,
    pub frequency_std_hz: f64,
    pub damping_std: f64,
    /// Jackknife replicates that have the mode.
    pub replicates: usize,
    /// Half-widths of the frequency's intervals at [`LEVELS`] (95 %, 99.9 %).
    pub frequency_half_widths_hz: [f64; 2],
}

/// The fitted car's modes with standard errors of frequency and damping, the number of
/// jackknife replicates and the half-widths of the frequency's intervals (matched by label).
/// Each error is the larger of the jackknife's (NaN where fewer than three replicates have the
/// mode; its intervals use Student's t) and the information's ([`RoadModelFit::model_spread`],
/// the normal's quantiles): the jackknife over a few windows scatters (its interval ranged
/// 0.38–1.23 % for bounce over 20 camera-channel seeds), and no estimate from these spectra can
/// do better than their information allows.
pub fn modes_with_spread(fit: &RoadModelFit) -> Vec<ModeSpread> {
    // Replicates that wandered to an over-damped car hold no mode.
    let replicate_modes: Vec<Vec<Mode>> = fit
        .replicates
        .iter()
        .map(|c| c.try_modes().unwrap_or_default())
        .collect();
    fit.car
        .modes()
        .into_iter()
        .map(|m| {
            let reps: Vec<(f64, f64)> = replicate_modes
                .iter()
                .filter_map(|ms| ms.iter().find(|r| r.label == m.label))
                .map(|r| (r.frequency_hz, r.damping_ratio))
                .collect();
            let g = reps.len() as f64;
            let (jf, jz) = if reps.len() < 3 {
                (f64::NAN, f64::NAN)
            } else {
                let mean_f = reps.iter().map(|r| r.0).sum::<f64>() / g;
                let mean_z = reps.iter().map(|r| r.1).sum::<f64>() / g;
                let spread = |d: f64| ((g - 1.0) / g * d * fit.variance_factor).sqrt();
                (
                    spread(reps.iter().map(|r| (r.0 - mean_f).powi(2)).sum::<f64>()),
                    spread(reps.iter().map(|r| (r.1 - mean_z).powi(2)).sum::<f64>()),
                )
            };
            let (mf, mz) = fit
                .model_spread
                .iter()
                .find(|s| s.0 == m.label)
                .map_or((f64::NAN, f64::NAN), |s| (s.1, s.2));
            let frequency_half_widths_hz = LEVELS
                .map(|level| (student_t(reps.len(), level) * jf).max(normal_quantile(level) * mf));
            ModeSpread {
                mode: m,
                frequency_std_hz: jf.max(mf),
                damping_std: jz.max(mz),
                replicates: reps.len(),
                frequency_half_widths_hz,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use bumpstop_models::Scenario;
    use bumpstop_models::channels::CAMERA_RIGID_BODY;
    use bumpstop_models::linear_run::{Noise, linear_road_record};

    use rand::SeedableRng;

    use super::*;
    use crate::identify::{IdentifyConfig, correlations_of};

    /// A 120 s class-B road at 20 km/h (`road_extra` added to its `[road]`, road seed `seed`)
    /// and the reference model's 100 Hz record of `channels` on it, with white noise of
    /// `fraction` (seeded 10 000 + seed).
    fn reference_case(
        seed: u64,
        road_extra: &str,
        fraction: f64,
        channels: &[&str],
    ) -> (Scenario, bumpstop_models::channels::ChannelRecord) {
        let s = Scenario::from_toml(
            &format!(
                "speed_kmh = 20.0\nduration_s = 120.0\n[road]\nclass = \"B\"\nseed = {seed}\n{road_extra}"
            ),
            "test",
        )
        .unwrap();
        let record = linear_road_record(
            &s,
            100.0,
            Some(Noise {
                fraction,
                seed: 10_000 + seed,
            }),
        )
        .unwrap()
        .select(channels)
        .unwrap();
        (s, record)
    }

    /// Scenario `s`'s road and the Welch spectra of `record` on it.
    fn road_spectra(
        s: &Scenario,
        record: &bumpstop_models::channels::ChannelRecord,
    ) -> (RoadKinematics, Spectra) {
        let road = RoadKinematics {
            speed_mps: s.speed_mps,
            wheelbase_m: s.vehicle.wheelbase_m,
        };
        let cfg = IdentifyConfig {
            road: Some(road),
            ..IdentifyConfig::default()
        };
        let input = correlations_of(record, &cfg).unwrap();
        (road, input.spectra.unwrap())
    }

    /// A start the spectra hardly see (the low-pass corner at the top of its range, springs 3 %
    /// stiff) and the usual one lead to the same car: the fit ends where the likelihood is
    /// stationary, not where its steps stopped being accepted. On this record the fit used to
    /// stop after two steps, the corner's step there being thousands.
    #[test]
    fn the_fit_lands_on_the_same_car_from_a_start_it_hardly_sees() {
        let (s, record) = reference_case(7, "", 0.05, &CAMERA_RIGID_BODY);
        let (road, spectra) = road_spectra(&s, &record);
        let spectra = &spectra;
        let nominal = s.reference();
        let camera_x_m = s.camera.mount(&s.vehicle).x_m;
        let (problem, measured, start) = prepare(
            spectra,
            &record.roles(),
            &nominal,
            camera_x_m,
            road,
            FitOptions::default(),
        )
        .unwrap();
        let mut other = start.clone();
        other[..4].iter_mut().for_each(|v| *v = 1.03f64.ln());
        other[13] = problem.ranges()[13].1;
        let a = scoring(&problem, &measured, &start, MAX_ITERATIONS);
        let b = scoring(&problem, &measured, &other, MAX_ITERATIONS);
        for fit in [&a, &b] {
            assert!(
                fit.iterations < MAX_ITERATIONS,
                "{} iterations",
                fit.iterations
            );
        }
        // The same car to a tenth of each parameter's standard error (the fit stops where an
        // iteration would gain less than LIKELIHOOD_GAIN_FLOOR, so a direction the spectra
        // hardly see — this record's tires — is left where it lies to within that).
        let covariance = covariance_of(a.information.clone().unwrap(), spectra).unwrap();
        for i in 0..12 {
            let tolerance = (0.1 * covariance[(i, i)].sqrt()).max(1e-3);
            assert!(
                (a.parameters[i] - b.parameters[i]).abs() < tolerance,
                "parameter {i}: {} from the usual start, {} from the other (tolerance {tolerance})",
                a.parameters[i].exp(),
                b.parameters[i].exp()
            );
        }
        assert!(a.converged && b.converged);
        // And away from the start: this record's springs are not the nominal ones.
        assert!(a.parameters[..4].iter().any(|v| v.abs() > 0.01));
        // Stopped by its limit, a fit says it did not converge.
        assert!(!scoring(&problem, &measured, &start, 2).converged);
    }

    /// The fit of `record` (channels as named) on scenario `s`'s road, with `options`.
    fn fit_of(
        s: &Scenario,
        record: &bumpstop_models::channels::ChannelRecord,
        options: FitOptions,
    ) -> RoadModelFit {
        let (road, spectra) = road_spectra(s, record);
        fit(
            &spectra,
            &record.roles(),
            &s.reference(),
            s.camera.mount(&s.vehicle).x_m,
            road,
            options,
        )
        .unwrap()
    }

    /// A load is what the fit's mass response says it is: fitted to the spectra the model itself
    /// gives with 10 kg more on the body at the front seat or in the boot (no estimation
    /// error), the car moves from where it was by the first-order response.
    #[test]
    fn the_mass_response_predicts_what_a_load_does_to_the_fit() {
        let (s, record) = reference_case(3, "", 0.05, &["acc_FL", "acc_FR", "acc_RL", "acc_RR"]);
        let (road, spectra) = road_spectra(&s, &record);
        let spectra = &spectra;
        let nominal = s.reference();
        let (problem, measured, start) = prepare(
            spectra,
            &record.roles(),
            &nominal,
            0.0,
            road,
            FitOptions::default(),
        )
        .unwrap();
        let at = scoring(&problem, &measured, &start, MAX_ITERATIONS);
        let p = at.parameters;
        let covariance = covariance_of(at.information.unwrap(), spectra).unwrap();
        let evaluation = evaluate(&problem, &measured, &p).unwrap();
        let response = mass_response(
            &problem,
            &p,
            &evaluation,
            &covariance,
            spectra.information_per_bin(),
        );
        // Small loads (the response is first-order: at 80 kg the fit's road shape takes up part
        // of a load, the damper ratios move half as much as the response says).
        for (x_m, y_m) in [(1.2, 0.37), (3.06, 0.0)] {
            let (mass, x, y) = (10.0, s.vehicle.cg_to_front_axle_m - x_m, y_m);
            let extra = point_load(mass, x, y);
            let loaded = problem.estimate.expected(&problem.density_with(&p, &extra));
            let moved = scoring(&problem, &loaded, &p, MAX_ITERATIONS).parameters;
            let predicted = load_response(&response, x, y).map(|v| mass * v);
            for i in 0..12 {
                let change = moved[i] - p[i];
                assert!(
                    (change - predicted[i]).abs() < 0.15 * predicted[i].abs() + 0.001,
                    "{mass} kg at {x_m} m, log-ratio {i}: the load moved it by {change:.4}, \
                     predicted {:.4}",
                    predicted[i]
                );
            }
            assert!(predicted.iter().any(|v| v.abs() > 0.003), "{predicted:?}");
        }
    }

    /// A boot load (100 kg, 3.06 m behind the front axle: the pitch inertia 25 % up) on a car
    /// with its right-rear spring at 80 %: fitted on the nominal car, the load comes out
    /// 10–16 kg off, since the fault moves it; fitted again beside the twelve parts, both are
    /// found. Ground truth: the reference model's response to the loaded, faulted car.
    #[test]
    fn a_load_is_fitted_on_a_known_car_and_again_beside_its_parts() {
        let extra = "[[loads]]\nmass_kg = 100.0\nx_m = 3.06\n\
                     [[faults]]\ncomponent = \"spring\"\ncorner = \"RR\"\nratio = 0.8\n";
        let (s, record) = reference_case(1, extra, 0.05, &["acc_FL", "acc_FR", "acc_RL", "acc_RR"]);
        let (road, spectra) = road_spectra(&s, &record);
        let vehicle = bumpstop_models::VehicleParams::preset("default").unwrap();
        let nominal = FullCar::new(&vehicle, &[]);
        let probe = LoadProbe::unfitted(
            &spectra,
            &record.roles(),
            &nominal,
            0.0,
            road,
            FitOptions::default(),
        )
        .unwrap();
        let cg = vehicle.cg_to_front_axle_m;
        let lever = cg - 3.06;
        let on_car = probe.fit_load(&[0.0; 12], (cg - 4.0, cg + 1.0)).unwrap();
        assert!(on_car.converged, "{on_car:?}");
        assert!(on_car.statistic > 100.0, "{on_car:?}");
        assert!((on_car.load.lever_m - lever).abs() < 0.3, "{on_car:?}");
        let fit = probe.fit_carrying(&on_car, &[0.0; 12]).unwrap();
        assert!(fit.converged && fit.ratios.at_limit.is_empty(), "{fit:?}");
        let load = fit.load.unwrap();
        let within = |v: f64, truth: f64, sd: f64| (v - truth).abs() < 3.0 * sd;
        assert!(within(load.mass_kg, 100.0, load.mass_std_kg), "{load:?}");
        assert!(within(load.lever_m, lever, load.lever_std_m), "{load:?}");
        assert!(load.mass_std_kg < 5.0, "{load:?}");
        // The spring found at its ratio, every other part at the nominal car's.
        let r = &fit.ratios;
        for (i, (&v, ci)) in r.spring.iter().zip(&r.spring_ci95).enumerate() {
            let truth = if i == 3 { 0.8 } else { 1.0 };
            assert!(ci[0] < truth && truth < ci[1], "spring {i}: {v} ({ci:?})");
        }
        assert!(worst_ratio(r) < 0.25, "{r:?}");
        for (v, ci) in r.damper.iter().zip(&r.damper_ci95) {
            assert!(ci[0] < 1.0 && 1.0 < ci[1], "damper {v} ({ci:?})");
        }
        // The car alone (no load fitted) is not that car.
        assert!(
            fit.residual_dispersion < on_car.residual_dispersion,
            "{fit:?}"
        );
    }

    /// The largest |ratio − 1| of the corner parameters.
    fn worst_ratio(r: &CornerRatios) -> f64 {
        r.spring
            .iter()
            .chain(&r.damper)
            .chain(&r.tire)
            .map(|v| (v - 1.0).abs())
            .fold(0.0, f64::max)
    }

    /// On a road of waviness 3 (measured roads: 1.5–3.5) the fit held to ISO 8608's n⁻² bends
    /// the healthy car to explain the road (tires 20–30 % stiff on corner accelerations, 20
    /// seeds), while the fit of the road's slope and curvature finds the car, its 12 ratios
    /// within their intervals. Ground truth: the reference model's response to that road.
    #[test]
    fn the_road_spectrum_shape_is_fitted_not_forced_on_the_car() {
        let (s, record) = reference_case(
            4,
            "waviness = 3.0\n",
            0.05,
            &bumpstop_models::channels::CORNER_ACCELERATIONS,
        );
        let iso = fit_of(
            &s,
            &record,
            FitOptions {
                road_shape: false,
                ..FitOptions::default()
            },
        );
        let shaped = fit_of(&s, &record, FitOptions::default());
        assert!(
            worst_ratio(&iso.ratios) > 0.1,
            "held to n⁻²: {:?}",
            iso.ratios
        );
        assert!(worst_ratio(&shaped.ratios) < 0.05, "{:?}", shaped.ratios);
        let covered = |v: &[f64; 4], ci: &[[f64; 2]; 4]| {
            v.iter()
                .zip(ci)
                .all(|(v, [lo, hi])| lo <= v && *lo <= 1.0 && 1.0 <= *hi)
        };
        let r = &shaped.ratios;
        assert!(
            covered(&r.spring, &r.spring_ci95) && covered(&r.damper, &r.damper_ci95),
            "{r:?}"
        );
    }

    /// On ISO 8608's two-slope road (waviness 3.5 below 0.25 cycles/m, 2 above: the break at
    /// 1.4 Hz, among the body modes) corner accelerations see the road's shape on either side
    /// of the modes: the fit places the break and finds the car, its 12 ratios within 3 % and
    /// within their intervals. Ground truth: the scenario's road and the reference model.
    #[test]
    fn a_two_slope_road_is_fitted_with_its_break() {
        let (s, record) = reference_case(
            3,
            "waviness_low = 3.5\nbreak_cycles_per_m = 0.25\n",
            0.05,
            &bumpstop_models::channels::CORNER_ACCELERATIONS,
        );
        let fit = fit_of(&s, &record, FitOptions::default());
        let road = fit.road.clone().unwrap();
        assert_eq!(road.shape, RoadShape::TwoSlope);
        let (low, n) = (road.waviness_low.unwrap(), road.break_cycles_per_m.unwrap());
        assert!((road.waviness - 2.0).abs() < 0.3, "{road:?}");
        assert!((low - 3.5).abs() < 0.5, "{road:?}");
        assert!((0.18..0.35).contains(&n), "{road:?}");
        assert!(worst_ratio(&fit.ratios) < 0.03, "{:?}", fit.ratios);
        // Within its own 99.9 % interval (3.29 standard errors, the 95 % one's 1.96 wide).
        let r = &fit.ratios;
        for (v, ci) in [
            (&r.spring, &r.spring_ci95),
            (&r.damper, &r.damper_ci95),
            (&r.tire, &r.tire_ci95),
        ] {
            for (v, [lo, hi]) in v.iter().zip(ci) {
                let half = (hi / lo).ln() / 2.0 * 3.29 / 1.96;
                assert!(v.ln().abs() <= half, "{v} in [{lo}, {hi}]");
            }
        }
    }

    /// A displacement whose error is red (white noise through two poles at 0.3 Hz: ∝ ω⁻⁴ across
    /// the band, as a monitor's is where the gyro's attitude error × range reaches it), 0.6 of
    /// z's own RMS: with the red term the body modes stay within their 99.9 % intervals,
    /// without it the fit is confidently wrong.
    #[test]
    fn a_red_displacement_error_is_modelled_as_noise() {
        let (s, mut record) = reference_case(9, "", 0.02, &CAMERA_RIGID_BODY);
        // Two real poles at 0.3 Hz over white noise (seeded), scaled to z's own size.
        let a = (-2.0 * std::f64::consts::PI * 0.3 / record.rate_hz).exp();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut y1, mut y2) = (0.0, 0.0);
        let red: Vec<f64> = (0..record.len())
            .map(|_| {
                let w: f64 = rand::RngExt::random::<f64>(&mut rng) - 0.5;
                y1 = a * y1 + w;
                y2 = a * y2 + y1;
                y2
            })
            .collect();
        let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        let scale = 0.6 * rms(&record.data[0]) / rms(&red);
        record.data[0]
            .iter_mut()
            .zip(&red)
            .for_each(|(z, r)| *z += scale * r);
        let exact = s.reference().modes();
        // The body modes' largest error in their own standard errors, and in per cent.
        let worst_mode = |fit: &RoadModelFit| {
            modes_with_spread(fit)
                .iter()
                .take(3)
                .zip(&exact)
                .map(|(m, e)| {
                    let error = m.mode.frequency_hz - e.frequency_hz;
                    (
                        (error / m.frequency_std_hz).abs(),
                        (error / e.frequency_hz).abs(),
                    )
                })
                .fold((0.0, 0.0), |a: (f64, f64), b| (a.0.max(b.0), a.1.max(b.1)))
        };
        let white = fit_of(
            &s,
            &record,
            FitOptions {
                red_noise: false,
                ..FitOptions::default()
            },
        );
        let red = fit_of(&s, &record, FitOptions::default());
        let (red_z, red_error) = worst_mode(&red);
        let (white_z, white_error) = worst_mode(&white);
        // With the red term: within its 99.9 % interval (1.2 % here); without: a confident
        // wrong car (7.8 %, many of its standard errors).
        assert!(red_z < 3.29, "with the red term: {red_error} ({red_z} sd)");
        assert!(
            white_z > 3.29 && white_error > 3.0 * red_error,
            "white only: {white_error} ({white_z} sd) vs {red_error}"
        );
    }

    /// The displacement's error is the rate channels' noise through T(ω) (a monitor's markers
    /// carry the gyro's attitude error): on the model's own spectra of such a record (no
    /// estimation error) the fit that knows the noise is shared finds the car; the one that
    /// takes each channel's noise as its own bends the car to explain the cross-spectrum (here
    /// by up to 0.9 %; the real chain's record is less clean: a consumer IMU on class A, 20
    /// seeds, read the modes 0.7 % low and the rear tires 4 % stiff).
    #[test]
    fn a_displacement_error_shared_with_the_gyro_is_noise_not_car() {
        let (s, linear) = reference_case(5, "", 0.02, &CAMERA_RIGID_BODY);
        // Rates from the angles (central differences): the record only gives the fit its
        // windows and frequencies; what it fits is the model's own spectra below.
        let rate = |v: &[f64]| -> Vec<f64> {
            (0..v.len())
                .map(|i| {
                    let (a, b) = (i.saturating_sub(1), (i + 1).min(v.len() - 1));
                    (v[b] - v[a]) * linear.rate_hz / (b - a) as f64
                })
                .collect()
        };
        let record = bumpstop_models::channels::ChannelRecord {
            rate_hz: linear.rate_hz,
            start_s: linear.start_s,
            names: ["z", "pitch_rate", "roll_rate"].map(String::from).to_vec(),
            data: vec![
                linear.data[0].clone(),
                rate(&linear.data[1]),
                rate(&linear.data[2]),
            ],
        };
        let (road, spectra) = road_spectra(&s, &record);
        let nominal = s.reference();
        let camera_x_m = s.camera.mount(&s.vehicle).x_m;
        let roles = record.roles();
        let problem_for = |coupled_noise| {
            let options = FitOptions {
                coupled_noise,
                ..FitOptions::default()
            };
            prepare(&spectra, &roles, &nominal, camera_x_m, road, options).unwrap()
        };
        let (shared_problem, _, shared_start) = problem_for(true);
        assert_eq!(
            shared_problem.coupled_pairs(),
            [(0, 1), (0, 2)],
            "z with pitch_rate and with roll_rate"
        );
        // The truth: the nominal car, the rates' noise a tenth of their density, the
        // displacement's error their noise through T = 4·(ω₀/iω)².
        let mut truth = shared_start.clone();
        truth[14 + 1] = 0.1f64.ln();
        truth[14 + 2] = 0.1f64.ln();
        for k in 0..2 {
            truth[shared_problem.coupled_index() + COUPLED_SLOPES.len() * k + 1] = 4.0;
        }
        let model = shared_problem.spectra(&truth);
        let shared = scoring(&shared_problem, &model, &shared_start, MAX_ITERATIONS).parameters;
        let worst = |p: &[f64]| p[..12].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(
            worst(&shared) < 2e-3,
            "shared noise fitted: {:?}",
            &shared[..12]
        );
        let (own_problem, _, own_start) = problem_for(false);
        let own = scoring(&own_problem, &model, &own_start, MAX_ITERATIONS).parameters;
        assert!(worst(&own) > 5e-3, "own noise: {:?}", &own[..12]);
    }
}
