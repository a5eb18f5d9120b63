//! `--foxglove`: the live view started before the run and reported after it.

use anyhow::Result;
use bumpstop_harness::live_view::{LiveView, LiveViewSettings};
use bumpstop_models::Scenario;
use bumpstop_transport::topics::Topics;

use crate::cli::LiveViewArgs;

/// The live view `args` ask for, serving `topics`' run with `scenario`'s car (and, with
/// `road`, its road and cones); none without `--foxglove`. Fails, before anything else
/// starts, on a bad address or one the server cannot listen on.
pub fn start(
    args: &LiveViewArgs,
    topics: &Topics,
    scenario: &Scenario,
    road: bool,
) -> Result<Option<LiveView>> {
    let Some(address) = args.foxglove.as_deref() else {
        return Ok(None);
    };
    let mut settings = LiveViewSettings::parse(Some(address))?;
    settings.pairs_per_s = super::positive("--foxglove-pairs-per-s", args.foxglove_pairs_per_s)?;
    let view = LiveView::start(&settings, topics.clone(), scenario, road)?;
    eprintln!(
        "foxglove: live view on ws://{}:{} (open it in Foxglove's app; layout docs/live-view-layout.json)",
        settings.address.ip(),
        view.port()
    );
    Ok(Some(view))
}

/// Stops the view and says on stderr what it sent and dropped.
pub fn finish(view: Option<LiveView>) {
    if let Some(v) = view {
        let c = v.stop();
        eprintln!(
            "foxglove: {} frames sent, {} dropped (the encoder behind), {} not shown (encoding)",
            c.frames_sent, c.frames_dropped, c.frames_unshown
        );
    }
}

/// The car the view draws when the run's scenario is not known (a recording, a camera, the
/// monitor): the built-in scenarios' car, without road or cones.
pub fn default_car() -> Scenario {
    Scenario::builtin("bump-10kmh").expect("the built-in scenarios are valid")
}
