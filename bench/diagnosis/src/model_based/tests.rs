//! The decision on departures whose answer is known by construction: independent corner
//! log-ratios with a known scatter, so each single-part statistic is (d/σ)² and the whole
//! departure's is their sum.

use super::*;

const SD: f64 = 0.02;

fn verdict_on(d: [f64; 12]) -> Verdict {
    let departure = Departure {
        d: DVector::from_row_slice(&d),
        covariance: DMatrix::from_diagonal_element(12, 12, SD * SD),
    };
    let weighted = Weighted::new(&departure);
    let options = DiagnosisOptions::default();
    decide(
        MODEL_METHOD,
        &options,
        &weighted,
        single_parts(&weighted),
        None,
    )
}

#[test]
fn no_departure_is_healthy() {
    let v = verdict_on([0.0; 12]);
    assert_eq!(v.verdict, VerdictKind::Healthy);
    assert_eq!(v.component, None);
}

#[test]
fn one_weak_damper_is_named_with_its_corner_and_degree() {
    let mut d = [0.0; 12];
    d[4] = 0.6f64.ln(); // dampers are 4..8, FL first
    let v = verdict_on(d);
    assert_eq!(v.verdict, VerdictKind::Fault);
    assert_eq!(v.component, Some(Component::Damper));
    assert_eq!(v.corner.as_deref(), Some(Corner::ALL[0].name()));
    let ratio = v.ratio.unwrap();
    assert!((ratio - 0.6).abs() < 1e-9, "ratio {ratio}");
    let [lo, hi] = v.ratio_interval.unwrap();
    assert!(lo < 0.6 && 0.6 < hi);
    // The interval is ±1.96 σ in the log.
    assert!(((hi / lo).ln() - 2.0 * 1.96 * SD).abs() < 1e-9);
    assert!(v.statistic.unwrap() > v.threshold.unwrap());
}

#[test]
fn a_part_inside_its_threshold_is_not_called() {
    // The threshold is χ²₁ at 5 %/12 (Bonferroni over the twelve parts): about 8.2, so a
    // 2.5 σ change (6.25) is healthy and a 3.5 σ one (12.25) a fault.
    let mut d = [0.0; 12];
    d[9] = 2.5 * SD;
    assert_eq!(verdict_on(d).verdict, VerdictKind::Healthy);
    d[9] = 3.5 * SD;
    let v = verdict_on(d);
    assert_eq!(v.verdict, VerdictKind::Fault);
    assert_eq!(v.component, Some(Component::Tire));
}

#[test]
fn two_changed_parts_are_not_one_fault() {
    let mut d = [0.0; 12];
    d[0] = 0.7f64.ln();
    d[11] = 1.4f64.ln();
    let v = verdict_on(d);
    assert_eq!(v.verdict, VerdictKind::Unknown);
    assert!(
        v.reason.as_deref().unwrap().contains("no single part"),
        "{:?}",
        v.reason
    );
}

#[test]
fn many_small_changes_depart_without_a_part() {
    // Each 1.5 σ (2.25, under the part threshold), together χ² 27 on 12 degrees (more than 21).
    let v = verdict_on([1.5 * SD; 12]);
    assert_eq!(v.verdict, VerdictKind::Unknown);
    assert!(v.departure.unwrap().statistic > v.departure.unwrap().threshold);
    assert!(
        v.reason
            .as_deref()
            .unwrap()
            .contains("departs from the baseline")
    );
}

#[test]
fn a_record_without_known_uncertainty_is_not_weighed() {
    let departure = Departure {
        d: DVector::zeros(12),
        covariance: DMatrix::from_diagonal_element(12, 12, f64::NAN),
    };
    let weighted = Weighted::new(&departure);
    let v = decide(
        MODEL_METHOD,
        &DiagnosisOptions::default(),
        &weighted,
        single_parts(&weighted),
        None,
    );
    assert_eq!(v.verdict, VerdictKind::Unknown);
    assert!(v.reason.as_deref().unwrap().contains("nothing to weigh"));
}
