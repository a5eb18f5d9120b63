use super::*;

fn scenario() -> Scenario {
    Scenario::builtin("bump-10kmh").expect("built in")
}

#[test]
fn an_address_that_is_not_host_and_port_is_named() {
    for bad in [
        "localhost",
        "127.0.0.1",
        "8765",
        "example.org:80",
        "127.0.0.1:99999",
    ] {
        let e = LiveViewSettings::parse(Some(bad)).expect_err(bad);
        assert!(e.to_string().contains(bad), "{e}");
        assert!(e.to_string().contains("HOST:PORT"), "{e}");
    }
    let default = LiveViewSettings::parse(None).expect("the default");
    assert_eq!(default.address.to_string(), DEFAULT_ADDRESS);
    assert!(default.address.ip().is_loopback());
}

#[test]
fn a_port_in_use_is_refused_naming_it() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("a free port");
    let address = taken.local_addr().expect("bound");
    let settings = LiveViewSettings {
        address,
        pairs_per_s: DEFAULT_PAIRS_PER_S,
    };
    let e = LiveView::start(&settings, Topics::new("t"), &scenario(), false)
        .expect_err("the port is taken");
    let text = e.to_string();
    assert!(text.contains(&address.to_string()), "{text}");
    assert!(text.contains("cannot listen"), "{text}");
}

#[test]
fn an_address_not_on_this_machine_is_refused() {
    let settings = LiveViewSettings::parse(Some("192.0.2.1:8765")).expect("an address");
    let e = LiveView::start(&settings, Topics::new("t"), &scenario(), false)
        .expect_err("TEST-NET-1 is no local address");
    assert!(e.to_string().contains("192.0.2.1:8765"), "{e}");
}

#[test]
fn port_zero_picks_a_free_port_and_two_views_run_side_by_side() {
    let settings = LiveViewSettings::parse(Some("127.0.0.1:0")).expect("an address");
    let a = LiveView::start(&settings, Topics::new("a"), &scenario(), false).expect("first");
    let b = LiveView::start(&settings, Topics::new("b"), &scenario(), false).expect("second");
    assert_ne!(a.port(), 0);
    assert_ne!(a.port(), b.port());
    assert_eq!(a.stop(), LiveViewCounts::default());
    b.stop();
}

#[test]
fn the_layout_file_names_only_channels_the_view_advertises() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/live-view-layout.json"
    );
    let text = std::fs::read_to_string(path).expect("docs/live-view-layout.json");
    let layout: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    let named = channels::layout_topics(&layout);
    assert!(
        named.len() >= 6,
        "the layout names the eyes, plots, scene, verdict: {named:?}"
    );
    let advertised: Vec<&str> = channels::ALL.iter().map(|c| c.topic).collect();
    for topic in &named {
        assert!(
            advertised.contains(&topic.as_str()),
            "the layout names {topic}, which the view does not advertise ({advertised:?})"
        );
    }
    for needed in [
        "/left/image",
        "/right/image",
        "/left/annotations",
        "/scene",
        "/monitor/verdict",
    ] {
        assert!(
            named.iter().any(|t| t == needed),
            "the layout shows {needed}"
        );
    }
}
