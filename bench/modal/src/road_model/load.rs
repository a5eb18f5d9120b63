//! Loads on the body as the fit sees them: a point mass's share of the body's mass matrix, the
//! first-order response of the corner ratios to it, and the [`LoadProbe`] that keeps a fit with
//! its spectra to ask what it makes of a loaded car.

use super::*;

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

/// A fit kept with its spectra, so a diagnosis can ask exactly what the fit makes of a car
/// with a load (the mass response is its first-order answer, good to 10 kg; at 80 kg the
/// fitted road shape takes up part of a load and the dampers move half as far as it says), or
/// fit a load on a known car where the twelve parts alone explain nothing ([`Self::fit_load`]).
#[derive(Debug, Clone)]
pub struct LoadProbe {
    pub(super) spectra: Spectra,
    pub(super) roles: Vec<ChannelRole>,
    pub(super) nominal: FullCar,
    pub(super) camera_x_m: f64,
    pub(super) road: RoadKinematics,
    pub(super) options: FitOptions,
    /// The load the fit carried (zero for the car alone).
    pub(super) carried: SMatrix<f64, 3, 3>,
    /// Where the fit ended (or, for a fit that failed, where it started).
    pub(super) fitted: Vec<f64>,
    /// The corner parameters the fit held at nominal ([`CornerRatios::undetermined`]): held
    /// there by the probe's fits too.
    pub(super) held: [bool; 12],
}

/// A point load on the body's centreline as a fit found it, with its standard errors from the
/// information.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointLoad {
    /// The load's mass, kg.
    pub mass_kg: f64,
    /// Its standard error, kg.
    pub mass_std_kg: f64,
    /// Forward of the nominal centre of gravity (the fit's frame).
    pub lever_m: f64,
    /// The lever's standard error, m.
    pub lever_std_m: f64,
}

/// A point load fitted on a known car ([`LoadProbe::fit_load`]).
#[derive(Debug, Clone, PartialEq)]
pub struct FittedLoad {
    /// The load found.
    pub load: PointLoad,
    /// The likelihood-ratio statistic against the same car carrying nothing (its road and
    /// noise refitted): about χ² with two degrees of freedom when it carries nothing.
    pub statistic: f64,
    /// Whether the load's fit converged rather than ran out of iterations.
    pub converged: bool,
    /// The fit's residual dispersion ([`RoadModelFit::residual_dispersion`]).
    pub residual_dispersion: f64,
    pub(super) lever_range_m: (f64, f64),
    /// Where the fit ended: a start for the parts' fit that carries it
    /// ([`LoadProbe::fit_carrying`]).
    pub(super) parameters: Vec<f64>,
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
            held: [false; 12],
        })
    }

    /// `p` with the parameters the fit held set back to nominal, where the fit held them.
    fn release_held(&self, p: &mut [f64]) {
        for (v, held) in p.iter_mut().zip(self.held) {
            if held {
                *v = 0.0;
            }
        }
    }

    /// This probe's problem and its measured spectra.
    pub(super) fn problem(&self) -> Option<(Problem<'_>, Vec<C>)> {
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
        problem.held_corners = self.held;
        Some((problem, measured))
    }

    /// The twelve log-ratios the fit finds on the model's own spectra (no estimation error) of
    /// the car with corner log-ratios `corners`, this fit's road and noise, and `extra` added
    /// to the body's mass matrix (z, pitch, roll about the nominal centre of gravity); the
    /// parameters the fit held, held at nominal as it held them. None where that model has no
    /// valid spectra.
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
        self.release_held(&mut start);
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
        problem.held_corners = [true; 12];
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
        self.release_held(&mut start);
        let (fit, _) = fit_from(
            &problem,
            &measured,
            &start,
            &self.roles,
            self.camera_x_m,
            self.road,
        )?;
        underdamped(fit)
    }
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
