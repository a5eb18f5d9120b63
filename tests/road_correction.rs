//! The road correction of modal identification, checked on exact correlations (no estimation
//! noise) of the reference car whose rear wheels repeat the front input: plain covariance SSI is
//! biased there, SSI on lags at or beyond the delay recovers the exact modes, and SSI on lags
//! below the delay finds every mode together with its mirror image (negative damping), as the
//! derivation in `bench/src/modal/road.rs` says.

use bumpstop_modal::correlation::Correlations;
use bumpstop_modal::labels::Projection;
use bumpstop_modal::ssi::{Pole, SsiParams, identify_poles, mac};
use bumpstop_models::Corner;
use bumpstop_models::channels::ChannelRole;
use bumpstop_models::{FullCar, Mode, VehicleParams};
use bumpstop_tests::exact_correlation::delayed_road_correlations;

const RATE_HZ: f64 = 100.0;
/// 2.46 m at 20 km/h is 0.443 s: 44 samples at 100 Hz.
const DELAY: usize = 44;

fn car() -> FullCar {
    FullCar::new(&VehicleParams::preset("default").unwrap(), &[])
}

fn poles(offset: usize, block_rows: usize, order: usize) -> Vec<Pole> {
    let lags = delayed_road_correlations(&car(), 1.0 / RATE_HZ, DELAY, offset + 2 * block_rows);
    let mut corr = Correlations::zero(4, offset + 2 * block_rows);
    corr.set_exact(&lags);
    let p = SsiParams {
        block_rows,
        min_order: order,
        max_order: order,
        order_step: 2,
        lag_offset: offset,
    };
    identify_poles(&corr, RATE_HZ, &p)
        .unwrap()
        .orders
        .remove(0)
        .1
}

fn nearest<'a>(poles: &'a [Pole], m: &Mode, sign: f64) -> &'a Pole {
    poles
        .iter()
        .filter(|p| p.damping_ratio.signum() == sign)
        .min_by(|a, b| {
            (a.frequency_hz - m.frequency_hz)
                .abs()
                .total_cmp(&(b.frequency_hz - m.frequency_hz).abs())
        })
        .expect("a pole")
}

#[test]
fn plain_ssi_is_biased_by_the_delayed_rear_input() {
    let found = poles(0, 40, 14);
    let modes = car().modes();
    let worst = modes[..3]
        .iter()
        .map(|m| (nearest(&found, m, 1.0).frequency_hz / m.frequency_hz - 1.0).abs())
        .fold(0.0, f64::max);
    println!(
        "plain SSI, exact correlations: worst body-mode frequency error {:.1} %",
        worst * 100.0
    );
    assert!(
        worst > 0.05,
        "the bias this test documents has gone: {worst}"
    );
}

#[test]
fn lags_from_the_delay_on_give_the_exact_modes_and_shapes() {
    let found = poles(DELAY, 40, 14);
    let c = car();
    let projection = Projection {
        car: c.clone(),
        camera_x_m: 0.0,
    };
    let roles: Vec<ChannelRole> = Corner::ALL
        .iter()
        .map(|&k| ChannelRole::CornerAcceleration(k))
        .collect();
    for m in c.modes() {
        let p = nearest(&found, &m, 1.0);
        // Corner displacements and corner accelerations share shapes (a factor λ² apart).
        let reference = projection.on_channels(&m, &roles).unwrap();
        assert!(
            mac(&p.shape, &reference) > 0.9999,
            "{}: MAC {}",
            m.label.name(),
            mac(&p.shape, &reference)
        );
        assert!(
            (p.frequency_hz / m.frequency_hz - 1.0).abs() < 1e-6,
            "{}: {p:?}",
            m.label.name()
        );
        assert!(
            (p.damping_ratio / m.damping_ratio - 1.0).abs() < 1e-5,
            "{}: {p:?}",
            m.label.name()
        );
    }
}

#[test]
fn lags_below_the_delay_give_each_mode_and_its_mirror() {
    // Lags 1 … 41 < 44: the mirrored term is a decay running backwards from the delay, i.e. the
    // poles −λ*: order 2 × 14 holds both.
    let found = poles(0, 21, 28);
    for m in car().modes() {
        for sign in [1.0, -1.0] {
            let p = nearest(&found, &m, sign);
            assert!(
                (p.frequency_hz / m.frequency_hz - 1.0).abs() < 1e-5,
                "{} ({sign}): {p:?}",
                m.label.name()
            );
            assert!(
                (p.damping_ratio.abs() / m.damping_ratio - 1.0).abs() < 1e-4,
                "{} ({sign}): {p:?}",
                m.label.name()
            );
        }
    }
}
