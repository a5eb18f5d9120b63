//! `bumpstop sim`: run a scenario and record what its sensors would publish. The bus is not
//! built yet, so `--record` is required: the MCAP file holds exactly the messages the bus will
//! carry (same keys, same CDR payloads, sensor-time stamps).

use std::io::Write;

use anyhow::Result;

use crate::cli::SimArgs;

#[cfg(not(feature = "render"))]
pub fn run(_: &SimArgs, _: &mut dyn Write) -> Result<()> {
    anyhow::bail!("sim: this bumpstop was built without the `render` feature (MuJoCo and EGL)")
}

#[cfg(feature = "render")]
pub fn run(args: &SimArgs, out: &mut dyn Write) -> Result<()> {
    use std::time::Instant;

    use bumpstop_models::{Eye, Scenario};
    use bumpstop_sensors::Simulation;
    use bumpstop_sensors::messages::{
        CameraInfo, Header, Image, Imu, Point, Pose, PoseStamped, Quaternion, Time, Vector3,
    };
    use bumpstop_sensors::recording::Recorder;
    use bumpstop_sensors::render::StereoRenderer;
    use bumpstop_sensors::topics::Topics;

    let Some(path) = &args.record else {
        anyhow::bail!(
            "sim: the Zenoh bus is not built yet; give --record FILE.mcap to record the run"
        );
    };
    let mut scenario = Scenario::load(&args.scenario)?;
    if let Some(d) = args.duration_s {
        if !(d.is_finite() && d > 0.0) {
            anyhow::bail!("--duration-s: expected a duration > 0, got {d}");
        }
        scenario.duration_s = d;
    }
    if !(args.camera_rate_hz.is_finite() && args.camera_rate_hz > 0.0) {
        anyhow::bail!(
            "--camera-rate-hz: expected a rate > 0, got {}",
            args.camera_rate_hz
        );
    }
    let topics = Topics::new(&args.namespace);
    let mut sim = Simulation::new(&scenario)?;
    let mut renderer = if args.no_images {
        None
    } else {
        Some(StereoRenderer::new(&sim)?)
    };
    let mut recorder = Recorder::create(path)?;
    let header = |t: f64, frame: &str| Header {
        stamp: Time::from_seconds(t),
        frame_id: frame.to_string(),
    };
    let start = Instant::now();
    let (mut imu_count, mut frames) = (0u64, 0u64);
    let mut imu = Vec::new();
    for _ in 0..scenario.steps() {
        let truth = sim.step(&mut imu)?;
        for s in imu.drain(..) {
            let [w, x, y, z] = s.orientation;
            let msg = Imu {
                header: header(s.time_s, "imu"),
                orientation: Quaternion { x, y, z, w },
                orientation_covariance: [0.0; 9],
                angular_velocity: Vector3 {
                    x: s.gyro_rad_per_s[0],
                    y: s.gyro_rad_per_s[1],
                    z: s.gyro_rad_per_s[2],
                },
                angular_velocity_covariance: [0.0; 9],
                linear_acceleration: Vector3 {
                    x: s.accel_m_per_s2[0],
                    y: s.accel_m_per_s2[1],
                    z: s.accel_m_per_s2[2],
                },
                linear_acceleration_covariance: [0.0; 9],
            };
            recorder.write(&topics.imu(), msg.header.stamp, &msg)?;
            imu_count += 1;
        }
        let [w, x, y, z] = truth.camera_quat;
        let [px, py, pz] = truth.camera_pos_m;
        let pose = PoseStamped {
            header: header(truth.time_s, "world"),
            pose: Pose {
                position: Point {
                    x: px,
                    y: py,
                    z: pz,
                },
                orientation: Quaternion { x, y, z, w },
            },
        };
        recorder.write(&topics.truth("camera_pose"), pose.header.stamp, &pose)?;
        if let Some(r) = renderer.as_mut() {
            // The state after the step is at sim.time_s(): a frame is due once its stamp is reached.
            let t = sim.time_s();
            if frames as f64 / args.camera_rate_hz <= t + 1e-9 {
                let frame = r.render(&mut sim)?;
                for (eye, data) in [(Eye::Left, frame.left), (Eye::Right, frame.right)] {
                    let frame_id = match eye {
                        Eye::Left => "camera_left",
                        Eye::Right => "camera_right",
                    };
                    let image = Image {
                        header: header(t, frame_id),
                        height: frame.height as u32,
                        width: frame.width as u32,
                        encoding: "rgb8".into(),
                        is_bigendian: 0,
                        step: 3 * frame.width as u32,
                        data,
                    };
                    recorder.write(&topics.image(eye), image.header.stamp, &image)?;
                    let info = CameraInfo::from_calibration(
                        &scenario.camera.camera_info(eye),
                        header(t, frame_id),
                    );
                    recorder.write(&topics.camera_info(eye), info.header.stamp, &info)?;
                }
                frames += 1;
            }
        }
    }
    let messages = recorder.finish()?;
    let wall = start.elapsed().as_secs_f64();
    writeln!(
        out,
        "wrote {}: {messages} messages ({frames} stereo pairs, {imu_count} IMU samples, truth per step) for {:.2} s simulated in {:.2} s ({:.2}x real time)",
        path.display(),
        scenario.duration_s,
        wall,
        scenario.duration_s / wall
    )?;
    Ok(())
}
