//! `bumpstop imu`: a real IMU on a serial port, published on `<ns>/imu/data` as the simulator
//! publishes its own (see `bumpstop_sensors::real::serial_imu` for stamps and covariances);
//! with the line protocol, its `speed` lines on `<ns>/vehicle/twist`.
//! The run ends on Ctrl-C, after `--duration-s`, or when the device hangs up (unplugged, or the
//! other end of a pseudo-terminal closed); the bus then hears the end of stream.

use std::io::{Read, Write};
use std::time::Duration;

use anyhow::Result;
use bumpstop_models::imu::ImuProfile;
use bumpstop_sensors::pacing::{Pacer, Pacing};
use bumpstop_sensors::real::serial_imu::{self, Protocol, SerialImu, SerialReport, Settings};
use bumpstop_sensors::source::{self, Source};
use bumpstop_transport::bus::wall_ns;
use bumpstop_transport::messages::Encoded;
use bumpstop_transport::messages::{Imu, RosMessage, TwistStamped};
use bumpstop_transport::topics::Topics;

use super::publishing::{Pace, Session, Wait, publish};
use crate::cli::{ImuArgs, ImuProfileArg, SerialProtocolArg};

/// Linux's EIO: what a read of a serial device (or a pseudo-terminal's far end) gives once it
/// is gone.
const EIO: i32 = 5;

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
enum Ended {
    Interrupted,
    Duration,
    HangUp,
    EndOfInput,
}

/// A serial port read through [`SerialImu`]: a batch per read, empty when the read timed out.
struct SerialSource {
    path: String,
    port: serial_imu::Port,
    imu: SerialImu,
    keys: Vec<(String, String)>,
    buffer: [u8; 4096],
    /// The device went away (rather than the input ending).
    hung_up: bool,
}

impl Source for SerialSource {
    type Error = serial_imu::SerialError;

    fn keys(&self) -> Vec<(String, String)> {
        self.keys.clone()
    }

    fn next(&mut self, out: &mut Vec<Encoded>) -> Result<bool, Self::Error> {
        match self.port.read(&mut self.buffer) {
            Ok(0) => Ok(false),
            Ok(n) => {
                out.extend(self.imu.push(&self.buffer[..n], wall_ns()));
                Ok(true)
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                        | std::io::ErrorKind::WouldBlock
                ) =>
            {
                Ok(true)
            }
            // serialport reports a hang-up seen by its poll as a broken pipe.
            Err(e)
                if e.raw_os_error() == Some(EIO) || e.kind() == std::io::ErrorKind::BrokenPipe =>
            {
                self.hung_up = true;
                Ok(false)
            }
            Err(e) => Err(serial_imu::SerialError::Read {
                path: self.path.clone(),
                message: e.to_string(),
            }),
        }
    }

    fn finish(&mut self, out: &mut Vec<Encoded>) {
        out.extend(self.imu.finish());
    }
}

pub fn run(args: &ImuArgs, out: &mut dyn Write) -> Result<()> {
    let settings = settings(args)?;
    let duration = args
        .duration_s
        .map(|d| super::positive("--duration-s", d).map(Duration::from_secs_f64))
        .transpose()?;
    // A device that is not there is said before any bus is opened.
    if !std::path::Path::new(&args.serial).exists() {
        anyhow::bail!("--serial {}: no such device", args.serial);
    }
    let topics = Topics::new(&args.bus.namespace);
    let wait = Wait {
        subscribers: args.wait_for_subscribers,
        sinks: args.wait_for_sinks,
        lossless: false,
    };
    let mut keys = vec![(topics.imu(), Imu::TYPE.to_string())];
    if settings.protocol == Protocol::Csv {
        keys.push((topics.twist(), TwistStamped::TYPE.to_string()));
    }
    // Lossless on the bus: an IMU's few hundred messages a second never hold a sink back,
    // and a dropped one would be a hole in the attitude.
    let mut session = Session::open(&args.bus, &topics, "imu", true, keys.clone(), wait)?;
    let port = serial_imu::open(&args.serial, args.baud)?;
    eprintln!(
        "imu: reading {} ({}, {} baud)",
        args.serial,
        settings_name(args.protocol),
        args.baud
    );
    let rate_hz = settings.rate_hz;
    let mut source = SerialSource {
        path: args.serial.clone(),
        port,
        imu: SerialImu::new(settings, &topics),
        keys,
        buffer: [0; 4096],
        hung_up: false,
    };
    // A live device: every reading goes out as it comes.
    let mut pacer = Pacer::new(Pacing::Fast, Duration::ZERO);
    let mut run = publish(
        &mut source,
        Some(&mut session),
        Pace {
            pacer: &mut pacer,
            duration,
            tap: &mut |_| Ok(()),
            missed: &mut |_| {},
        },
        &mut |_, _| {},
    )?;
    // The sinks hear the end of the stream even when the device failed.
    session.close(run.failure.take())?;
    let ended = match run.ended {
        source::Ended::Interrupted => Ended::Interrupted,
        source::Ended::Duration => Ended::Duration,
        _ if source.hung_up => Ended::HangUp,
        _ => Ended::EndOfInput,
    };
    let report = source.imu.report();
    if args.json {
        let json = serde_json::json!({
            "device": args.serial,
            "protocol": settings_name(args.protocol),
            "ended": ended,
            "seconds": run.wall.as_secs_f64(),
            "report": report,
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&json)?)?;
    } else {
        write_text(out, args, ended, run.wall, &report)?;
    }
    if let Some(measured) = report.measured_rate_hz
        && (measured / rate_hz - 1.0).abs() > 0.2
    {
        eprintln!(
            "imu: the unit sent {measured:.1} readings/s, not the {rate_hz} of --rate-hz; the covariances in the messages assume --rate-hz"
        );
    }
    Ok(())
}

/// The reader's settings from `--baud`, `--rate-hz`, `--latency-ms`, `--protocol` and
/// `--profile`, checked.
fn settings(args: &ImuArgs) -> Result<Settings> {
    if args.baud == 0 {
        anyhow::bail!("--baud: expected a rate in bits per second > 0, got 0");
    }
    let rate_hz = super::positive("--rate-hz", args.rate_hz)?;
    if !(args.latency_ms.is_finite() && args.latency_ms >= 0.0) {
        anyhow::bail!(
            "--latency-ms: expected a number ≥ 0, got {}",
            args.latency_ms
        );
    }
    Ok(Settings {
        protocol: match args.protocol {
            SerialProtocolArg::Wit => Protocol::Wit,
            SerialProtocolArg::Csv => Protocol::Csv,
        },
        baud: args.baud,
        rate_hz,
        latency_ns: (args.latency_ms * 1e6).round() as u64,
        profile: match args.profile {
            ImuProfileArg::Ideal => ImuProfile::Ideal,
            ImuProfileArg::Consumer => ImuProfile::Consumer,
            ImuProfileArg::Tactical => ImuProfile::Tactical,
        },
        frame_id: "imu".into(),
    })
}

fn settings_name(p: SerialProtocolArg) -> &'static str {
    match p {
        SerialProtocolArg::Wit => "wit",
        SerialProtocolArg::Csv => "csv",
    }
}

fn write_text(
    out: &mut dyn Write,
    args: &ImuArgs,
    ended: Ended,
    elapsed: Duration,
    r: &SerialReport,
) -> Result<()> {
    let why = match ended {
        Ended::Interrupted => "interrupted",
        Ended::Duration => "--duration-s reached",
        Ended::HangUp => "the device hung up",
        Ended::EndOfInput => "end of input",
    };
    writeln!(
        out,
        "imu {} ({}, {} baud): {} readings published in {:.1} s; {why}",
        args.serial,
        settings_name(args.protocol),
        args.baud,
        r.published,
        elapsed.as_secs_f64()
    )?;
    if let Some(f) = &r.frames {
        writeln!(
            out,
            "  frames: {} good, {} bad checksums, {} bytes passed over, {} cycles incomplete",
            f.frames, f.bad_checksums, f.skipped_bytes, r.incomplete_cycles
        )?;
    }
    if let Some(l) = &r.lines {
        writeln!(
            out,
            "  lines: {} readings, {} speeds, {} refused",
            l.readings, l.speeds, l.bad_lines
        )?;
        for line in &l.first_bad {
            writeln!(out, "    {line}")?;
        }
    }
    writeln!(
        out,
        "  orientation: {} from the unit, {} from the source's filter",
        r.orientation.unit, r.orientation.filter
    )?;
    if let Some(rate) = r.measured_rate_hz {
        writeln!(out, "  measured rate: {rate:.1} Hz")?;
    }
    Ok(())
}
