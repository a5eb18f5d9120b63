fn main() {
    for integ in ["rk4", "implicitfast", "euler"] {
        for dt in [0.001, 0.0005] {
            let text = format!(
                "speed_kmh = 10.0\nduration_s = 1.0\n[sim]\nintegrator = \"{integ}\"\ntimestep_s = {dt}\n"
            );
            let s = bumpstop_models::Scenario::from_toml(&text, "x").unwrap();
            let lin = bumpstop_sensors::Linearisation::at_rest(&s).unwrap();
            let poles = lin.oscillatory_poles();
            let modes = s.reference().modes();
            if integ == "rk4" && dt == 0.001 {
                for p in &poles {
                    println!(
                        "pole {:.4} Hz z {:.4}",
                        p.norm() / 6.283185307,
                        -p.re / p.norm()
                    );
                }
            }
            let mut worst = (0.0f64, 0.0f64);
            for m in &modes {
                let p = poles
                    .iter()
                    .min_by(|a, b| {
                        (*a - m.eigenvalue)
                            .norm()
                            .total_cmp(&(*b - m.eigenvalue).norm())
                    })
                    .unwrap();
                let f = p.norm() / (2.0 * std::f64::consts::PI);
                let z = -p.re / p.norm();
                let ef = (f / m.frequency_hz - 1.0) * 100.0;
                let ez = (z / m.damping_ratio - 1.0) * 100.0;
                if integ == "rk4" && dt == 0.001 {
                    println!(
                        "  {:14} ref {:.4} Hz {:.4} | mj {:.4} Hz {:.4}",
                        m.label.name(),
                        m.frequency_hz,
                        m.damping_ratio,
                        f,
                        z
                    );
                }
                if ef.abs() > worst.0.abs() {
                    worst.0 = ef;
                }
                if ez.abs() > worst.1.abs() {
                    worst.1 = ez;
                }
            }
            println!(
                "{integ} dt {dt}: {} poles, worst freq err {:.3}% damping err {:.3}%",
                poles.len(),
                worst.0,
                worst.1
            );
        }
    }
}
