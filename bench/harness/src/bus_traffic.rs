//! The bus under the bench's traffic: two Zenoh sessions on loopback (a source listening, a sink
//! connecting, as two processes would), 90 Hz stereo `Image` pairs with their `CameraInfo` and
//! 400 Hz `Imu` paced in real time and published lossless; then a burst of stereo pairs as fast
//! as the bus takes them. The sink tallies every key (gaps, reordering, what the source's
//! end-of-stream says it sent) and the latency from `put` to receipt.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use bumpstop_models::Eye;
use bumpstop_sensors::pacing::{Pacer, Pacing};
use bumpstop_transport::bus::{Bus, BusConfig, EndOfStream, Received, Role, Tally};
use bumpstop_transport::messages::{CameraInfo, Encoded, Header, Image, Imu, RosMessage, Time};
use bumpstop_transport::topics::Topics;
use serde::Serialize;

use crate::latency::LatencyMs;
use crate::sink::{Listening, Sink, Taken, listen};

/// What to send.
#[derive(Debug, Clone, Copy)]
pub struct Traffic {
    /// Length of the paced phase, s.
    pub seconds: f64,
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Stereo pairs sent in the burst phase.
    pub burst_pairs: usize,
    /// Whether both bus sessions open with shared memory.
    pub shared_memory: bool,
}

/// What arrived.
#[derive(Debug, Clone, Serialize)]
pub struct BusFigures {
    /// Whether the bus sessions used shared memory.
    pub shared_memory: bool,
    /// Length of the paced phase, s.
    pub seconds: f64,
    /// Messages the source published in the paced phase.
    pub published: u64,
    /// Messages the sink received in the paced phase.
    pub received: u64,
    /// Messages of the paced phase that the source's end of stream counts but that never arrived.
    pub lost: u64,
    /// Sequence gaps in the paced phase, all keys.
    pub gaps: u64,
    /// Messages of the paced phase older than one already received.
    pub reordered: u64,
    /// Messages the generator sent more than 2 ms after their stamp's wall time, and the worst.
    pub missed_deadlines: u64,
    /// The latest a message was sent after its stamp's wall time, ms.
    pub worst_late_ms: f64,
    /// `Image` latency from `put` to receipt in the paced phase, ms; none without any measured.
    pub image_latency_ms: Option<LatencyMs>,
    /// `Imu` latency from `put` to receipt in the paced phase, ms; none without any measured.
    pub imu_latency_ms: Option<LatencyMs>,
    /// Burst phase: stereo pairs per second and payload MB/s from first to last receipt.
    pub burst_pairs_per_s: Option<f64>,
    /// Payload rate of the burst phase, MB/s (10⁶ bytes).
    pub burst_mb_per_s: Option<f64>,
}

const CAMERA_HZ: f64 = 90.0;
const IMU_HZ: f64 = 400.0;

#[derive(Debug, Default)]
struct Phase {
    tally: Tally,
    lost: u64,
    image_ms: Vec<f64>,
    imu_ms: Vec<f64>,
    first: Option<Instant>,
    last: Option<Instant>,
    bytes: u64,
}

/// Each phase's deliveries, handed on at its end of stream.
struct PhaseSink {
    phase: Phase,
    done: mpsc::Sender<Phase>,
}

impl Sink for PhaseSink {
    fn message(&mut self, r: Received) -> Result<Taken> {
        let phase = &mut self.phase;
        let now = Instant::now();
        phase.first.get_or_insert(now);
        phase.last = Some(now);
        phase.bytes += r.bytes.len() as u64;
        phase.tally.receive(&r.topic, r.sequence);
        let ms = r.latency().map(|l| l.as_secs_f64() * 1e3);
        match r.type_name.as_deref() {
            Some(Image::TYPE) => phase.image_ms.extend(ms),
            Some(Imu::TYPE) => phase.imu_ms.extend(ms),
            _ => {}
        }
        Ok(Taken::Kept)
    }

    fn end(&mut self, end: &EndOfStream) -> Result<()> {
        self.phase.lost = self.phase.tally.lost(end).values().sum();
        self.done
            .send(std::mem::take(&mut self.phase))
            .context("bench bus: the source went away")
    }
}

fn image(t: f64, eye: Eye, width: u32, height: u32, frame: u64) -> Image {
    // A moving pattern, so that no two frames carry the same bytes.
    let data = (0..(3 * width * height) as usize)
        .map(|i| (i as u64).wrapping_mul(31).wrapping_add(frame * 7) as u8)
        .collect();
    Image {
        header: Header {
            stamp: Time::from_seconds(t),
            frame_id: match eye {
                Eye::Left => "camera_left".into(),
                Eye::Right => "camera_right".into(),
            },
        },
        height,
        width,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: 3 * width,
        data,
    }
}

fn imu(t: f64) -> Imu {
    Imu::level(Header {
        stamp: Time::from_seconds(t),
        frame_id: "imu".into(),
    })
}

fn info(t: f64, width: u32, height: u32) -> CameraInfo {
    let rig = bumpstop_models::CameraRig {
        resolution: [width, height],
        ..bumpstop_models::Scenario::builtin("bump-10kmh")
            .expect("built-in scenario")
            .camera
    };
    CameraInfo::from_calibration(
        &rig.camera_info(Eye::Left),
        Header {
            stamp: Time::from_seconds(t),
            frame_id: "camera_left".into(),
        },
    )
}

/// Sets the stamp of an encoded message with a header: the header's `Time` opens the CDR
/// payload (bytes 4–11 after the encapsulation).
fn restamp(m: &mut Encoded, t: f64) {
    let stamp = Time::from_seconds(t);
    m.stamp = stamp;
    m.bytes[4..8].copy_from_slice(&stamp.sec.to_le_bytes());
    m.bytes[8..12].copy_from_slice(&stamp.nanosec.to_le_bytes());
}

/// Sends the traffic and reports what arrived.
pub fn measure(traffic: Traffic) -> Result<BusFigures> {
    let endpoint = bumpstop_transport::bus::free_loopback_endpoint()?;
    let topics = Topics::new("bench");
    let source = Bus::open(
        &bus_config(&endpoint, true, traffic.shared_memory),
        Role::Source,
    )?;
    let sink = Bus::open(
        &bus_config(&endpoint, false, traffic.shared_memory),
        Role::Sink,
    )?;
    let inlet = sink.inlet(&topics, 256)?;
    let (done, phases) = mpsc::channel::<Phase>();
    let receiver = std::thread::spawn(move || receive_phases(inlet, done));

    let (published, pacer) = send_paced(&source, &topics, traffic)?;
    let paced = phases
        .recv_timeout(Duration::from_secs(60))
        .context("bench bus: the sink did not finish the paced phase")?;
    send_burst(&source, &topics, traffic)?;
    let burst = phases
        .recv_timeout(Duration::from_secs(120))
        .context("bench bus: the sink did not finish the burst")?;
    receiver
        .join()
        .map_err(|_| anyhow::anyhow!("bench bus: the receiver panicked"))??;
    sink.close()?;
    source.close()?;

    let burst_s = match (burst.first, burst.last) {
        (Some(a), Some(b)) if traffic.burst_pairs > 1 => Some((b - a).as_secs_f64()),
        _ => None,
    };
    let per_pair = burst_s.map(|s| s / (traffic.burst_pairs - 1) as f64);
    Ok(BusFigures {
        shared_memory: traffic.shared_memory,
        seconds: traffic.seconds,
        published,
        received: paced.tally.total_received(),
        lost: paced.lost,
        gaps: paced.tally.total_gaps(),
        reordered: paced.tally.total_reordered(),
        missed_deadlines: pacer.missed,
        worst_late_ms: pacer.worst.as_secs_f64() * 1e3,
        image_latency_ms: LatencyMs::of(paced.image_ms),
        imu_latency_ms: LatencyMs::of(paced.imu_ms),
        burst_pairs_per_s: per_pair.map(|p| 1.0 / p),
        burst_mb_per_s: burst_s.map(|s| burst.bytes as f64 / s / 1e6),
    })
}

/// The bus configuration of one side on the loopback `endpoint`: the source listens, the sink
/// connects, as two processes would.
fn bus_config(endpoint: &str, listen: bool, shared_memory: bool) -> BusConfig {
    BusConfig {
        listen: if listen {
            vec![endpoint.to_string()]
        } else {
            vec![]
        },
        connect: if listen {
            vec![]
        } else {
            vec![endpoint.to_string()]
        },
        config_file: None,
        shared_memory,
    }
}

/// The sink's side (run on its own thread): listens until both phases' sources have ended,
/// handing each phase's deliveries on through `done`.
fn receive_phases(inlet: bumpstop_transport::bus::Inlet, done: mpsc::Sender<Phase>) -> Result<()> {
    let mut sink = PhaseSink {
        phase: Phase::default(),
        done,
    };
    listen(
        &inlet,
        &mut sink,
        Listening {
            interrupted: &|| false,
            stop_after: None,
            sources: 2,
            silence: Some(Duration::from_secs(30)),
        },
    )?;
    Ok(())
}

/// Phase 1: real-time paced 90 Hz stereo + 400 Hz IMU, lossless. What the source's end of
/// stream says it published, and the pacer with the deadlines it missed.
fn send_paced(source: &Bus, topics: &Topics, traffic: Traffic) -> Result<(u64, Pacer)> {
    let mut outlet = source.outlet(topics, "bench", true)?;
    for eye in [Eye::Left, Eye::Right] {
        outlet.declare(&topics.image(eye), Image::TYPE)?;
        outlet.declare(&topics.camera_info(eye), CameraInfo::TYPE)?;
    }
    outlet.declare(&topics.imu(), Imu::TYPE)?;
    outlet.wait_for_subscribers(Duration::from_secs(10))?;
    let mut pacer = Pacer::new(Pacing::Realtime { rate: 1.0 }, Duration::from_millis(2));
    let (w, h) = (traffic.width, traffic.height);
    let frames = (traffic.seconds * CAMERA_HZ).round() as u64;
    let imus = (traffic.seconds * IMU_HZ).round() as u64;
    // Images are encoded ahead (8 per eye) and restamped, so that the generator keeps pace.
    let pool: Vec<[Encoded; 2]> = (0..8u64)
        .map(|k| {
            [Eye::Left, Eye::Right].map(|eye| {
                Encoded::new(
                    topics.image(eye),
                    Time::default(),
                    &image(0.0, eye, w, h, k),
                )
            })
        })
        .collect();
    let infos = [Eye::Left, Eye::Right]
        .map(|eye| Encoded::new(topics.camera_info(eye), Time::default(), &info(0.0, w, h)));
    let imu_message = Encoded::new(topics.imu(), Time::default(), &imu(0.0));
    let (mut f, mut i) = (0u64, 0u64);
    while f < frames || i < imus {
        let tf = f as f64 / CAMERA_HZ;
        let ti = i as f64 / IMU_HZ;
        if f < frames && (i >= imus || tf <= ti) {
            pacer.wait(tf);
            for k in 0..2 {
                let mut m = pool[(f % 8) as usize][k].clone();
                restamp(&mut m, tf);
                outlet.publish(m)?;
                let mut m = infos[k].clone();
                restamp(&mut m, tf);
                outlet.publish(m)?;
            }
            f += 1;
        } else {
            pacer.wait(ti);
            let mut m = imu_message.clone();
            restamp(&mut m, ti);
            outlet.publish(m)?;
            i += 1;
        }
    }
    let published: u64 = outlet.finish()?.end.published.values().sum();
    Ok((published, pacer))
}

/// Phase 2: a burst of stereo pairs, as fast as the bus takes them (up to 8 distinct pairs,
/// sent round).
fn send_burst(source: &Bus, topics: &Topics, traffic: Traffic) -> Result<()> {
    let (w, h) = (traffic.width, traffic.height);
    let mut outlet = source.outlet(topics, "bench-burst", true)?;
    let pairs: Vec<[Encoded; 2]> = (0..traffic.burst_pairs.min(8))
        .map(|k| {
            let t = k as f64 / CAMERA_HZ;
            [Eye::Left, Eye::Right].map(|eye| {
                Encoded::new(
                    topics.image(eye),
                    Time::from_seconds(t),
                    &image(t, eye, w, h, k as u64),
                )
            })
        })
        .collect();
    for k in 0..traffic.burst_pairs {
        for m in &pairs[k % pairs.len().max(1)] {
            outlet.publish(m.clone())?;
        }
    }
    outlet.finish()?;
    Ok(())
}
