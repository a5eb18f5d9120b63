//! MCAP recording → EuRoC (ASL) dataset layout: `mav0/cam0/data/<ns>.png` + `data.csv` +
//! `sensor.yaml` (left eye), `cam1` (right eye), `imu0/data.csv` + `sensor.yaml`,
//! `state_groundtruth_estimate0/data.csv` (the camera rig's true pose). The body frame is the
//! IMU's (x forward, y left, z up); camera extrinsics T_BS map the optical frame (x right, y
//! down, z forward) into it. Written into `<dir>.partial` and renamed when complete.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result, bail};
use bumpstop_transport::messages::{CameraInfo, Image, Imu, PoseStamped, decode};
use bumpstop_transport::topics::Topics;

/// What to export: a recording, the folder to create, the namespace of its topics.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportRequest {
    /// MCAP recording (from `bumpstop sim --record`).
    pub input: std::path::PathBuf,
    /// Output folder; must not exist yet.
    pub output: std::path::PathBuf,
    /// Namespace of the topics in the recording.
    pub namespace: String,
}

fn nanoseconds(stamp: &bumpstop_transport::messages::Time) -> u64 {
    stamp.sec as u64 * 1_000_000_000 + stamp.nanosec as u64
}

fn camera_yaml(info: &CameraInfo, baseline_y_m: f64, rate_hz: f64) -> String {
    // Optical axes in body coordinates, as columns: x_S = −y_B, y_S = −z_B, z_S = +x_B.
    format!(
        "sensor_type: camera\ncomment: bumpstop stereo eye (rectified, no distortion)\nT_BS:\n  cols: 4\n  rows: 4\n  data: [0.0, 0.0, 1.0, 0.0,\n         -1.0, 0.0, 0.0, {baseline_y_m},\n         0.0, -1.0, 0.0, 0.0,\n         0.0, 0.0, 0.0, 1.0]\nrate_hz: {rate_hz}\nresolution: [{}, {}]\ncamera_model: pinhole\nintrinsics: [{}, {}, {}, {}]\ndistortion_model: radial-tangential\ndistortion_coefficients: [0.0, 0.0, 0.0, 0.0]\n",
        info.width, info.height, info.k[0], info.k[4], info.k[2], info.k[5]
    )
}

/// Writes the EuRoC layout of `args.input` into `args.output`, reporting progress on `out`.
pub fn export(args: &ExportRequest, out: &mut dyn Write) -> Result<()> {
    if args.output.exists() {
        bail!(
            "{}: already exists; give a new folder",
            args.output.display()
        );
    }
    let partial = std::path::PathBuf::from(format!("{}.partial", args.output.display()));
    if partial.exists() {
        std::fs::remove_dir_all(&partial)
            .with_context(|| format!("{}: cannot clear", partial.display()))?;
    }
    match write_dataset(args, &partial) {
        Ok((frames, imu)) => {
            std::fs::rename(&partial, &args.output)
                .with_context(|| format!("{}: cannot create", args.output.display()))?;
            writeln!(
                out,
                "wrote {} ({} + {} frames, {imu} IMU samples)",
                Path::new(&args.output).display(),
                frames[0],
                frames[1]
            )?;
            Ok(())
        }
        Err(e) => {
            // Nothing half-written stays behind.
            let _ = std::fs::remove_dir_all(&partial);
            Err(e)
        }
    }
}

/// Writes the dataset into `partial`; returns the frame counts per eye and the IMU count.
fn write_dataset(args: &ExportRequest, partial: &Path) -> Result<([usize; 2], usize)> {
    let input = args.input.display().to_string();
    // Streamed: memory stays bounded whatever the recording's length.
    let file = std::fs::File::open(&args.input).with_context(|| format!("{input}: cannot read"))?;
    let target = Target {
        input: &input,
        topics: Topics::new(&args.namespace),
        mav: partial.join("mav0"),
        partial,
    };
    target.create_folders()?;
    let mut tables = Tables::new();
    let stream = bumpstop_transport::recording::message_reader(std::io::BufReader::with_capacity(
        1 << 20,
        file,
    ));
    for message in stream {
        let m = message.map_err(|e| anyhow::anyhow!("{input}: corrupt or truncated MCAP: {e}"))?;
        tables.take(&target, m.channel.topic.as_str(), &m.data)?;
    }
    tables.write(&target)?;
    Ok((
        [tables.stamps[0].len(), tables.stamps[1].len()],
        tables.imu_stamps.len(),
    ))
}

/// The eyes and the EuRoC camera each is exported as.
const EYES: [(bumpstop_models::Eye, &str); 2] = [
    (bumpstop_models::Eye::Left, "cam0"),
    (bumpstop_models::Eye::Right, "cam1"),
];

/// Where an export reads from and writes to.
struct Target<'a> {
    /// The recording, as errors name it.
    input: &'a str,
    /// The recording's topics.
    topics: Topics,
    /// The dataset's `mav0` folder inside `partial`.
    mav: std::path::PathBuf,
    /// The folder being written.
    partial: &'a Path,
}

impl Target<'_> {
    /// Creates the layout's folders under `mav0`.
    fn create_folders(&self) -> Result<()> {
        for sub in [
            "cam0/data",
            "cam1/data",
            "imu0",
            "state_groundtruth_estimate0",
        ] {
            std::fs::create_dir_all(self.mav.join(sub))
                .with_context(|| format!("{}: cannot create", self.mav.join(sub).display()))?;
        }
        Ok(())
    }

    /// Checks that an image on `topic` is the RGB its header says and saves it as
    /// `<cam>/data/<ns>.png`; its stamp in ns and the file's name.
    fn save_frame(&self, topic: &str, image: &Image, cam: &str) -> Result<(u64, String)> {
        let input = self.input;
        if image.encoding != "rgb8"
            || image.data.len() != (image.step * image.height) as usize
            || image.step != 3 * image.width
        {
            bail!(
                "{input}: topic {topic}: image of {} bytes does not match its header ({}x{}, step {}, {})",
                image.data.len(),
                image.width,
                image.height,
                image.step,
                image.encoding
            );
        }
        let ns = nanoseconds(&image.header.stamp);
        let name = format!("{ns}.png");
        image::save_buffer(
            self.mav.join(cam).join("data").join(&name),
            &image.data,
            image.width,
            image.height,
            image::ColorType::Rgb8,
        )
        .with_context(|| format!("{}: cannot write {name}", self.partial.display()))?;
        Ok((ns, name))
    }
}

/// The dataset's tables, filled as the recording streams by (the frames themselves are saved
/// as they come).
struct Tables {
    /// Each camera's `data.csv`.
    cam_csv: [String; 2],
    /// Each eye's first `CameraInfo`.
    infos: [Option<CameraInfo>; 2],
    /// Each eye's frame stamps, ns.
    stamps: [Vec<u64>; 2],
    /// The IMU's `data.csv`.
    imu_csv: String,
    /// The IMU's stamps, ns.
    imu_stamps: Vec<u64>,
    /// The ground truth's `data.csv`.
    truth_csv: String,
}

impl Tables {
    /// The tables with their header rows only.
    fn new() -> Self {
        Self {
            cam_csv: [
                String::from("#timestamp [ns],filename\n"),
                String::from("#timestamp [ns],filename\n"),
            ],
            infos: [None, None],
            stamps: [Vec::new(), Vec::new()],
            imu_csv: String::from(
                "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n",
            ),
            imu_stamps: Vec::new(),
            truth_csv: String::from(
                "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []\n",
            ),
        }
    }

    /// Takes one recorded message: a frame (saved), an eye's calibration, an IMU sample or a
    /// true pose; messages on other topics are passed over.
    fn take(&mut self, target: &Target, topic: &str, data: &[u8]) -> Result<()> {
        let (input, topics) = (target.input, &target.topics);
        let bad = |e: bumpstop_transport::messages::DecodeError| {
            anyhow::anyhow!("{input}: topic {topic}: {e}")
        };
        for (k, (eye, cam)) in EYES.iter().enumerate() {
            if topic == topics.image(*eye) {
                let image: Image = decode(data).map_err(bad)?;
                let (ns, name) = target.save_frame(topic, &image, cam)?;
                let _ = writeln!(self.cam_csv[k], "{ns},{name}");
                self.stamps[k].push(ns);
            } else if topic == topics.camera_info(*eye) && self.infos[k].is_none() {
                self.infos[k] = Some(decode(data).map_err(bad)?);
            }
        }
        if topic == topics.imu() {
            let imu: Imu = decode(data).map_err(bad)?;
            let (w, a) = (imu.angular_velocity, imu.linear_acceleration);
            let ns = nanoseconds(&imu.header.stamp);
            let _ = writeln!(
                self.imu_csv,
                "{ns},{},{},{},{},{},{}",
                w.x, w.y, w.z, a.x, a.y, a.z
            );
            self.imu_stamps.push(ns);
        } else if topic == topics.truth("camera_pose") {
            let p: PoseStamped = decode(data).map_err(bad)?;
            let (x, q) = (p.pose.position, p.pose.orientation);
            let _ = writeln!(
                self.truth_csv,
                "{},{},{},{},{},{},{},{}",
                nanoseconds(&p.header.stamp),
                x.x,
                x.y,
                x.z,
                q.w,
                q.x,
                q.y,
                q.z
            );
        }
        Ok(())
    }

    /// Writes the tables and the sensors' `sensor.yaml` files; an eye without a `CameraInfo`
    /// is an error.
    fn write(&self, target: &Target) -> Result<()> {
        let (input, topics, mav) = (target.input, &target.topics, &target.mav);
        let infos = &self.infos;
        for (k, (_, cam)) in EYES.iter().enumerate() {
            let info = infos[k].as_ref().with_context(|| {
                format!(
                    "{input}: no CameraInfo for {cam} (topic {})",
                    topics.camera_info(EYES[k].0)
                )
            })?;
            // The right eye's P holds −fx·B; the left eye sits at +B/2 on the body's y axis.
            let baseline = -infos[1].as_ref().map_or(0.0, |r| r.p[3] / r.p[0]);
            let y = if k == 0 {
                baseline / 2.0
            } else {
                -baseline / 2.0
            };
            std::fs::write(mav.join(cam).join("data.csv"), &self.cam_csv[k])?;
            std::fs::write(
                mav.join(cam).join("sensor.yaml"),
                camera_yaml(info, y, rate_hz(&self.stamps[k])),
            )?;
        }
        std::fs::write(mav.join("imu0/data.csv"), &self.imu_csv)?;
        std::fs::write(
            mav.join("imu0/sensor.yaml"),
            format!(
                "sensor_type: imu\ncomment: bumpstop IMU at the camera's pitch axis (body frame)\nT_BS:\n  cols: 4\n  rows: 4\n  data: [1.0, 0.0, 0.0, 0.0,\n         0.0, 1.0, 0.0, 0.0,\n         0.0, 0.0, 1.0, 0.0,\n         0.0, 0.0, 0.0, 1.0]\nrate_hz: {}\n",
                rate_hz(&self.imu_stamps)
            ),
        )?;
        std::fs::write(
            mav.join("state_groundtruth_estimate0/data.csv"),
            &self.truth_csv,
        )?;
        Ok(())
    }
}

/// The mean rate of a series of stamps in ns, Hz (0 with fewer than two).
fn rate_hz(s: &[u64]) -> f64 {
    if s.len() > 1 {
        (s.len() - 1) as f64 * 1e9 / (s[s.len() - 1] - s[0]) as f64
    } else {
        0.0
    }
}
