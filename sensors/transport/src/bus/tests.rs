use super::*;

#[test]
fn defaults_stay_on_loopback_and_endpoints_override_them() {
    let c = BusConfig::default();
    assert_eq!(
        c.endpoints(Role::Source),
        (vec![DEFAULT_ENDPOINT.to_string()], vec![])
    );
    assert_eq!(
        c.endpoints(Role::Sink),
        (
            vec![SINK_LISTEN.to_string()],
            vec![DEFAULT_ENDPOINT.to_string()]
        )
    );
    let z = c.zenoh_config(Role::Sink).unwrap();
    assert_eq!(z.get_json("scouting/multicast/enabled").unwrap(), "false");
    assert_eq!(
        z.get_json("listen/endpoints").unwrap(),
        format!("[\"{SINK_LISTEN}\"]")
    );
    let c = BusConfig {
        listen: vec!["tcp/127.0.0.1:0".into()],
        ..Default::default()
    };
    assert_eq!(
        c.endpoints(Role::Sink),
        (vec!["tcp/127.0.0.1:0".to_string()], vec![])
    );
    let c = BusConfig {
        connect: vec!["tcp/127.0.0.1:9000".into()],
        ..Default::default()
    };
    assert_eq!(
        c.endpoints(Role::Sink).0,
        vec![SINK_LISTEN.to_string()],
        "a sink told only where to connect still listens on loopback"
    );
    let bad = BusConfig {
        connect: vec!["carrier-pigeon".into()],
        ..Default::default()
    };
    let e = bad.zenoh_config(Role::Sink).unwrap_err().to_string();
    assert!(e.starts_with("connect/endpoints"), "{e}");
}

#[test]
fn a_sink_that_publishes_never_fills_its_own_inlet() {
    // The monitor's shape: one session subscribes to the namespace and publishes under it
    // from the thread that empties the inlet. Its own messages must not come back to it
    // (with a 4-sample queue, the fifth would block this thread for good).
    let bus = Bus::open(
        &BusConfig {
            listen: vec![free_loopback_endpoint().unwrap()],
            connect: vec![],
            config_file: None,
            shared_memory: false,
        },
        Role::Sink,
    )
    .unwrap();
    let topics = Topics::new("selftest");
    let inlet = bus.inlet(&topics, 4).unwrap();
    let mut outlet = bus.outlet(&topics, "monitor", true).unwrap();
    let msg = crate::messages::StringMessage { data: "x".into() };
    for k in 0..100 {
        outlet
            .publish(crate::messages::Encoded::new(
                topics.quality(),
                crate::messages::Time::from_nanoseconds(k),
                &msg,
            ))
            .unwrap();
    }
    assert!(
        inlet
            .recv_timeout(Duration::from_millis(200))
            .unwrap()
            .is_none()
    );
    assert_eq!(outlet.published()[&topics.quality()], 100);
}

#[test]
fn a_missing_config_file_is_named() {
    let c = BusConfig {
        config_file: Some("/nonexistent/zenoh.json5".into()),
        ..Default::default()
    };
    let e = c.zenoh_config(Role::Source).unwrap_err().to_string();
    assert!(e.starts_with("/nonexistent/zenoh.json5: "), "{e}");
}

#[test]
fn tally_counts_gaps_reordering_duplicates_and_restarts() {
    let mut t = Tally::default();
    for s in [0, 1, 2, 5, 4, 6, 6, 0, 1] {
        t.receive("k", Some(s));
    }
    let k = &t.keys["k"];
    assert_eq!(
        (k.received, k.gaps, k.missing, k.reordered, k.duplicated),
        (9, 1, 1, 1, 1)
    );
    let end = EndOfStream {
        source: "x".into(),
        stream: "1".into(),
        published: [("k".to_string(), 10), ("j".to_string(), 1)].into(),
    };
    assert_eq!(
        t.lost(&end),
        [("k".to_string(), 2), ("j".to_string(), 1)].into()
    );
}
