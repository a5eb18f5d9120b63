fn main() {
    for f in std::env::args().skip(1) {
        let s = bumpstop_models::Scenario::load(std::path::Path::new(&f)).unwrap();
        let mut sim = bumpstop_sensors::Simulation::new(&s).unwrap();
        let t0 = std::time::Instant::now();
        let _ = sim.run().unwrap();
        println!(
            "{f}: {:.1} us/step ngeom {}",
            t0.elapsed().as_secs_f64() * 1e6 / s.steps() as f64,
            sim.model().ffi().ngeom
        );
    }
}
