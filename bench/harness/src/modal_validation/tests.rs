//! The campaign's handling of seeds it cannot use.

use super::*;

#[test]
fn an_unusable_seed_is_noted_and_the_campaign_goes_on_but_a_bad_setup_stops_it() {
    let mut failures = Vec::new();
    let blind = Err(ModalError::Record(
        "seed 18: the monitor gave no displacement".into(),
    ));
    let passes = passes_noting(blind, 18, "record", &mut failures).expect("goes on");
    assert!(passes.is_empty());
    assert_eq!(failures.len(), 1);
    assert_eq!(failures[0].seed, 18);
    assert!(
        failures[0].reason.contains("no displacement"),
        "{failures:?}"
    );

    let unfit = Ok(Passes {
        passes: Vec::new(),
        model_failure: Some(ModalError::Numerical("order 26".into())),
        load_probe: None,
    });
    passes_noting(unfit, 19, "healthy", &mut failures).expect("goes on");
    assert_eq!((failures[1].seed, failures[1].record), (19, "healthy"));

    let wrong = Err(ModalError::Params("no channel pitch_rate".into()));
    assert!(passes_noting(wrong, 20, "record", &mut failures).is_err());
    assert_eq!(failures.len(), 2);
}
