use super::*;
use crate::road::RoadSpectrum;

const MINIMAL: &str = "speed_kmh = 10.0\nduration_s = 2.0\n";

fn err(text: &str) -> String {
    Scenario::from_toml(text, "s.toml").unwrap_err().to_string()
}

#[test]
fn builtins_load() {
    for name in Scenario::builtin_names() {
        let s = Scenario::builtin(name).unwrap();
        assert_eq!(s.name, name);
    }
    let s = Scenario::builtin("bump-10kmh").unwrap();
    assert!((s.speed_mps - 10.0 / 3.6).abs() < 1e-12);
    assert_eq!(s.road.bump.unwrap().height_m, 0.07);
}

#[test]
fn bad_input_names_file_key_and_expectation() {
    let cases = [
        (
            format!("{MINIMAL}colour = 1\n"),
            "s.toml:3: colour: unknown field `colour`",
        ),
        (
            "speed_kmh = \"fast\"\nduration_s = 1.0\n".to_string(),
            "s.toml:1: speed_kmh: invalid type: string \"fast\", expected f64",
        ),
        (
            format!("{MINIMAL}[[faults]]\ncomponent = \"spring\"\ncorner = \"RR\"\nratio = 2.0\n"),
            "s.toml: faults[0].ratio: expected a ratio in (0, 1.5], got 2",
        ),
        (
            format!("{MINIMAL}[[loads]]\nmass_kg = 80.0\nx_m = 12.0\n"),
            "s.toml: loads[0].x_m: expected a position on the body",
        ),
        (
            format!("{MINIMAL}[[loads]]\nmass_kg = 80.0\nseat = 1\n"),
            "s.toml:5: loads[0].seat: unknown field `seat`",
        ),
        (
            format!("{MINIMAL}preset = \"racing\"\n"),
            "s.toml: preset: unknown preset `racing`, expected one of default, paper-verbatim",
        ),
        (
            format!("{MINIMAL}[bump]\nheight_m = 0.07\nlength_m = 1.0\n"),
            "s.toml:3: bump: missing field `position_m`",
        ),
        (
            format!("{MINIMAL}[vehicle]\ntrack_m = -1.0\n"),
            "s.toml: vehicle.track_m: expected a number > 0, got -1",
        ),
        (
            "duration_s = 2.0\n".to_string(),
            "s.toml:1: (document): missing field `speed_kmh`",
        ),
        (
            format!("{MINIMAL}[camera]\nresolution = [640]\n"),
            "s.toml:4: camera.resolution: invalid length 1, expected an array of length 2",
        ),
        (
            format!("{MINIMAL}[imu]\nprofile = \"military\"\n"),
            "s.toml:4: imu.profile: unknown variant `military`",
        ),
        (
            format!("{MINIMAL}[road]\nclass = \"B\"\nseed = 1\nwaviness = 7.0\n"),
            "s.toml: road.waviness: expected a waviness within 0.5–5 (ISO 8608: 2), got 7",
        ),
        (
            format!("{MINIMAL}[road]\nclass = \"B\"\nseed = 1\ncut_cycles_per_m = 20.0\n"),
            "s.toml: road.cut_cycles_per_m: expected at most the profile's Nyquist frequency",
        ),
        (
            format!("{MINIMAL}[imu.gyro]\nnoise_density = -1.0\n"),
            "s.toml: imu.gyro.noise_density: expected a number >= 0, got -1",
        ),
    ];
    for (text, expected) in cases {
        let e = err(&text);
        assert!(e.starts_with(expected), "\n got: {e}\nwant: {expected}");
        assert!(!e.contains('\n'), "one line: {e}");
    }
}

#[test]
fn missing_file_is_a_read_error_naming_it() {
    let e = Scenario::load(Path::new("/nonexistent/run.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("/nonexistent/run.toml: cannot read"), "{e}");
}

#[test]
fn road_spectrum_keys_reach_the_profile() {
    let s = Scenario::from_toml(
        &format!(
            "{MINIMAL}[road]\nclass = \"B\"\nseed = 2\nwaviness = 2.5\nwaviness_low = 3.0\n\
             break_cycles_per_m = 0.15\ncut_cycles_per_m = 2.83\n"
        ),
        "s.toml",
    )
    .unwrap();
    let p = s.road.profile.unwrap();
    assert_eq!(
        p.spectrum,
        RoadSpectrum {
            waviness: 2.5,
            waviness_low: Some(3.0),
            break_cycles_per_m: 0.15,
            cut_cycles_per_m: Some(2.83),
        }
    );
    assert!(p.left_m.iter().any(|h| h.abs() > 1e-4));
}

#[test]
fn rear_wheels_see_the_front_track_a_wheelbase_later() {
    let s = Scenario::builtin("road-b-20kmh").unwrap();
    let l = s.vehicle.wheelbase_m;
    for x in [12.0, 37.5, 80.25] {
        let now = s.wheel_inputs_m(x);
        let later = s.wheel_inputs_m(x + l);
        assert!((now[0] - later[2]).abs() < 1e-12 && (now[1] - later[3]).abs() < 1e-12);
    }
}

#[test]
fn a_load_put_on_board_later_joins_the_car_then_and_not_before() {
    let s = Scenario::from_toml(
        "speed_kmh = 20.0\nduration_s = 30.0\n[[loads]]\nmass_kg = 100.0\nx_m = 3.3\n\
         [[loads]]\nmass_kg = 80.0\nx_m = 1.2\ny_m = 0.37\nstart_s = 10.0\n",
        "s.toml",
    )
    .unwrap();
    let unloaded = VehicleParams::preset("default").unwrap();
    // The boot load is the car's from the start; the passenger joins at 10 s.
    assert_eq!(s.vehicle.body_mass_kg, unloaded.body_mass_kg + 100.0);
    assert!(s.has_onsets());
    assert_eq!(s.reference_at(9.99), s.reference());
    let joined = s.reference_at(10.0);
    let m = joined.mass_matrix();
    assert!((m[(0, 0)] - s.vehicle.body_mass_kg - 80.0).abs() < 1e-9);
    // Ahead of the centre of gravity it couples bounce with pitch; off the centreline it adds
    // roll inertia, the centre of gravity staying central as for a load from the start.
    assert!(m[(0, 1)] < 0.0 && m[(0, 2)] == 0.0, "{m}");
    let before = s.reference_at(0.0).mass_matrix();
    assert!((m[(2, 2)] - before[(2, 2)] - 80.0 * 0.37f64.powi(2)).abs() < 1e-9);
    // The springs carry the passenger's weight too, left and right alike.
    let (before, after) = (
        s.static_spring_forces_n(0.0),
        s.static_spring_forces_n(10.0),
    );
    let added: Vec<f64> = (0..4).map(|i| after[i] - before[i]).collect();
    let weight = 80.0 * crate::vehicle::GRAVITY_M_PER_S2;
    assert!(
        (added.iter().sum::<f64>() - weight).abs() < 1e-6 * weight,
        "{added:?}"
    );
    assert!((added[0] - added[1]).abs() < 1e-6 * weight, "{added:?}");
    assert!(added.iter().all(|f| *f > 0.0), "{added:?}");
}

#[test]
fn a_load_s_start_outside_the_drive_is_refused_naming_it() {
    let load = |start: &str| {
        err(&format!(
            "{MINIMAL}[[loads]]\nmass_kg = 80.0\nx_m = 1.2\nstart_s = {start}\n"
        ))
    };
    let late = load("2.0");
    assert!(
        late.contains("loads[0].start_s") && late.contains("within the drive"),
        "{late}"
    );
    let negative = load("-1.0");
    assert!(
        negative.contains("loads[0].start_s") && negative.contains("≥ 0"),
        "{negative}"
    );
}
