use bumpstop_models::Scenario;
use bumpstop_sensors::Simulation;
fn main() {
    for name in ["bump-5kmh", "bump-10kmh", "bump-20kmh", "road-b-20kmh"] {
        let s = Scenario::builtin(name).unwrap();
        let t0 = std::time::Instant::now();
        let mut sim = match Simulation::new(&s) {
            Ok(s) => s,
            Err(e) => {
                println!("{e}");
                return;
            }
        };
        let load = t0.elapsed();
        let t0 = std::time::Instant::now();
        let rec = sim.run().unwrap();
        let el = t0.elapsed();
        let start = rec.truth[0];
        let peak = rec
            .truth
            .iter()
            .map(|t| t.camera_dz_m(&start))
            .fold(f64::MIN, f64::max);
        let pitch = rec
            .truth
            .iter()
            .map(|t| t.pitch_rad.abs())
            .fold(0.0, f64::max);
        let drift = rec.truth[..500]
            .iter()
            .map(|t| t.body_z_m.abs())
            .fold(0.0, f64::max);
        let last = rec.truth.last().unwrap();
        println!(
            "{name}: load {load:?} run {el:?} RTF {:.0} peak {:.2} mm pitch {:.3} deg drift {drift:.2e} travel {:.2} v {:.3} imu {} first imu {:?}",
            s.duration_s / el.as_secs_f64(),
            peak * 1e3,
            pitch.to_degrees(),
            last.travel_m,
            s.speed_mps,
            rec.imu.len(),
            rec.imu[1]
        );
    }
}
