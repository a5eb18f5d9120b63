//! Road-model fit: the delayed-input correction done by modelling the input rather than by
//! dropping lags. The car's masses, inertias and geometry are known (the reference model's);
//! the spring, damper and tire of every corner are not. The road is two ISO 8608 tracks of
//! fitted coherence ([`FitOptions::coherent_tracks`]), displacement density ∝ 1/(ω² + a²)
//! with a = 2π·0.011 cycles/m·v (the band's lower edge), and each rear wheel sees its front
//! wheel's track τ later, τ fitted from wheelbase/speed (or held there). The output spectrum is then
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
//! wheelbase/speed, a speed off by a fraction of a per cent moves the body modes by several
//! times that, while fitted from a speed 5 % off it lands near the true delay and the modes come
//! out as with the exact speed (docs/results/2026-12-22-constants.md#the-rear-wheels-delay).

use bumpstop_models::channels::ChannelRole;
use bumpstop_models::load::MAX_LOAD_KG;
use bumpstop_models::{FullCar, Mode, ModeLabel};
use nalgebra::{Complex, DMatrix, SMatrix};
use serde::Serialize;

use super::ModalError;
use super::road::RoadKinematics;
use super::spectra::Spectra;
use super::stats::{LEVELS, normal_quantile, student_t};

mod derivatives;
mod fit;
mod load;
mod problem;
mod uncertainty;
mod whittle;

use derivatives::*;
pub use fit::*;
pub use load::*;
pub use problem::*;
pub use uncertainty::*;
use whittle::*;

type C = Complex<f64>;

/// Largest change of a corner parameter the fit may reach, as a factor either way (chosen: far
/// beyond any fault of interest, short of where the model stops meaning anything).
pub const MAX_RATIO: f64 = 5.0;
/// Largest change of the rear delay the fit may reach from wheelbase/speed, as a factor either
/// way (chosen: a speed known to 10 %, far worse than any speedometer).
pub const MAX_DELAY_RATIO: f64 = 1.1;
/// Steps of the grid over the delay's range the fit starts from (chosen: 1 % apart at ±10 %).
const DELAY_GRID: usize = 20;
/// Iteration limits (chosen with room above what the campaigns' fits need, faulted cars
/// included: docs/results/2026-12-22-constants.md#road-model-iteration-limits).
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
/// A corner parameter whose 95 % interval is wider than a factor of 2 (the log-ratio's
/// half-width above ln √2) is not determined by the record: the fit holds it at nominal and
/// refits the rest ([`CornerRatios::undetermined`]; chosen: left free, the tires that camera z
/// with pitch and roll angles hardly see on steep roads span factors of 2–800 and pull the
/// dampers with them, while the parameters these and other channel sets determine span less
/// than 1.5: docs/results/2026-12-24-channel-sets.md).
pub const UNDETERMINED_HALF_WIDTH: f64 = 0.5 * std::f64::consts::LN_2;
/// Rounds of holding and refitting at most (each round's refit has its own jackknife, which
/// may find a parameter wide that the one before did not).
const HOLD_ROUNDS: usize = 4;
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
    /// out, the fit reads it as the car's
    /// (docs/results/2026-12-22-constants.md#the-shared-gyro-noise).
    pub coupled_noise: bool,
    /// The two tracks are coherent, γ = tanh(θ) fitted (one coherence at every frequency):
    /// measured roads' left and right tracks share much of their unevenness (a surface that
    /// rises and falls across its width), which independent tracks would read as a car with
    /// less roll; else the tracks are independent.
    pub coherent_tracks: bool,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            fit_delay: true,
            road_shape: true,
            red_noise: true,
            coupled_noise: true,
            coherent_tracks: true,
        }
    }
}

/// Range of the tracks' coherence parameter θ, γ = tanh(θ) (chosen: |γ| up to 0.987, short of
/// one common track, where the model's roll would have no input at all).
const COHERENCE_RANGE: (f64, f64) = (-2.5, 2.5);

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
/// How sharply the slope breaks: the width of the bend in ln-frequency (chosen on the chain's
/// two-slope roads for the dampers' least bias:
/// docs/results/2026-12-22-constants.md#the-roads-shape).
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
    /// docs/results/2026-12-22-constants.md#the-roads-shape).
    Curved,
    /// A slope e and a break: below the frequency f_b the waviness changes by d (ISO 8608's
    /// two-slope roads), bent over [`ROAD_BREAK_WIDTH`]. For channel sets with a rate or an
    /// acceleration, which see the road's shape above the body modes (on two-slope roads the
    /// curved shape leaves the dampers biased, the break far less:
    /// docs/results/2026-12-22-constants.md#the-roads-shape).
    TwoSlope,
}

/// The fitted road shape, as a road description reads it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FittedRoad {
    /// The shape fitted.
    pub shape: RoadShape,
    /// ISO 8608's waviness w (displacement density ∝ n^−w) above the break, or at the pivot
    /// for the curved shape.
    pub waviness: f64,
    /// [`RoadShape::TwoSlope`]: the waviness below the break and where it is, Hz and (with the
    /// speed) cycles per metre.
    pub waviness_low: Option<f64>,
    /// [`RoadShape::TwoSlope`]: the break's frequency, Hz.
    pub break_hz: Option<f64>,
    /// [`RoadShape::TwoSlope`]: the break in cycles per metre (its frequency over the speed).
    pub break_cycles_per_m: Option<f64>,
    /// [`RoadShape::Curved`]: the curvature of the log-spectrum against ln-frequency.
    pub curvature: Option<f64>,
    /// The left and right tracks' fitted coherence γ ([`FitOptions::coherent_tracks`]; 0
    /// where they are taken as independent).
    pub coherence: f64,
    /// Shape parameters that ended on the edge of their range, e.g. "break frequency".
    pub at_limit: Vec<String>,
}

/// Fitted corner parameters as ratios to the nominal car, FL, FR, RL, RR.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CornerRatios {
    /// Spring stiffnesses as ratios to the nominal car's.
    pub spring: [f64; 4],
    /// Damper coefficients as ratios to the nominal car's.
    pub damper: [f64; 4],
    /// Tire stiffnesses as ratios to the nominal car's.
    pub tire: [f64; 4],
    /// The parameters that ended on the edge of their range ([`MAX_RATIO`] either way), e.g.
    /// "damper FR": the fit was stopped there rather than put there by the spectra, so the
    /// model does not explain them (a speed held wrong, the wrong preset or channels).
    pub at_limit: Vec<String>,
    /// The parameters the record does not determine (a 95 % interval wider than a factor of 2,
    /// [`UNDETERMINED_HALF_WIDTH`], once the less determined ones are held), e.g.
    /// "tire FL": held at nominal while the others were fitted, so their ratio is 1 and their
    /// interval unbounded (0 to infinity), and a diagnosis does not test them.
    pub undetermined: Vec<String>,
    /// 95 % intervals of each ratio, `[low, high]`, in the order of the ratios: the larger of
    /// the jackknife's (Student's t over the replicates) and the information's (normal
    /// quantile), taken on the logarithm as fitted, as for the modes
    /// ([`modes_with_spread`]).
    pub spring_ci95: [[f64; 2]; 4],
    /// The dampers' 95 % intervals, as `spring_ci95`.
    pub damper_ci95: [[f64; 2]; 4],
    /// The tires' 95 % intervals, as `spring_ci95`.
    pub tire_ci95: [[f64; 2]; 4],
    /// The same at 99.9 %: t's and the normal's quantiles at that level, so not a multiple of
    /// the 95 % interval where the jackknife's few replicates set it (with four, t's tail is
    /// 4.1 times wider at 99.9 % than at 95 %, the normal's 1.7).
    pub spring_ci999: [[f64; 2]; 4],
    /// The dampers' 99.9 % intervals, as `spring_ci999`.
    pub damper_ci999: [[f64; 2]; 4],
    /// The tires' 99.9 % intervals, as `spring_ci999`.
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

impl CornerRatios {
    /// Which of the twelve parameters (the fit's order) the fit held, [`Self::undetermined`].
    pub fn held(&self) -> [bool; 12] {
        named_parameters(&self.undetermined)
    }

    /// The twelve log-ratios in the fit's order: springs, dampers, tires, FL … RR.
    pub fn log_ratios(&self) -> [f64; 12] {
        std::array::from_fn(|i| match i / 4 {
            0 => self.spring[i % 4].ln(),
            1 => self.damper[i % 4].ln(),
            _ => self.tire[i % 4].ln(),
        })
    }
}

/// What the road-model fit ([`fit`]) ends at: the car, its corner ratios, and what they rest on.
#[derive(Debug, Clone)]
pub struct RoadModelFit {
    /// The fitted car: the nominal one with the fitted springs, dampers and tires.
    pub car: FullCar,
    /// The fitted corner parameters as ratios to the nominal car.
    pub ratios: CornerRatios,
    /// Scoring iterations run.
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
    /// estimate; above when it cannot — a wrong car, a speed held 10–30 % off or beyond the
    /// fitted delay's reach, a road not of two tracks of one spectrum, or measurement errors that
    /// are not white noise (measured figures of each:
    /// docs/results/2026-12-22-constants.md#residual-dispersion). A figure to read, not a
    /// verdict.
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

/// The rear wheels' delay behind the front ones, fitted to the spectra, and the speed it
/// implies with the preset's wheelbase (standard errors from the spectra's information).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FittedDelay {
    /// Wheelbase / the speed given, where the fit started.
    pub given_s: f64,
    /// The fitted delay, s.
    pub delay_s: f64,
    /// Its standard error, s.
    pub std_s: f64,
    /// The speed it implies, wheelbase / delay, m/s.
    pub speed_mps: f64,
    /// Its standard error, m/s.
    pub speed_std_mps: f64,
    /// Whether the delay ended on the edge of its range ([`MAX_DELAY_RATIO`] either way): the
    /// speed given is that far off, or the model does not fit.
    pub at_limit: bool,
    /// Whether the speed the delay implies is more than [`SPEED_DISAGREEMENT`] off the speed
    /// given: the speed given is wrong, or the record's speed changed.
    pub speed_disagrees: bool,
}

/// How far the speed the fitted delay implies may be from the speed given before it is
/// reported as a disagreement.
pub const SPEED_DISAGREEMENT: f64 = 0.03;

#[cfg(test)]
mod tests;
