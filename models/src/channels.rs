//! Multichannel records: equally sampled signals with named channels, the input of modal
//! identification. Channel names carry their meaning (see [`ChannelRole`]); units are SI.

use crate::Corner;

/// What a channel measures, from its name: `acc_FL` … `acc_RR` (body-corner vertical
/// acceleration above each suspension mount, m/s²), `z` (camera vertical displacement, m),
/// `pitch` and `roll` (rad), `pitch_rate` and `roll_rate` (rad/s: a gyro's rates about the body's
/// y and x axes, which carry the motion without an attitude filter's errors). Anything else is
/// kept as [`ChannelRole::Other`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelRole {
    /// `acc_<corner>`: body vertical acceleration above that corner's suspension mount, m/s².
    CornerAcceleration(Corner),
    /// `z`: camera vertical displacement, m.
    CameraZ,
    /// `pitch`: pitch angle, rad.
    Pitch,
    /// `roll`: roll angle, rad.
    Roll,
    /// `pitch_rate`: gyro rate about the body's y axis, rad/s.
    PitchRate,
    /// `roll_rate`: gyro rate about the body's x axis, rad/s.
    RollRate,
    /// Any other name.
    Other,
}

impl ChannelRole {
    /// The role of a channel with this name; [`ChannelRole::Other`] if it is not a known one.
    pub fn from_name(name: &str) -> Self {
        match name {
            "z" => ChannelRole::CameraZ,
            "pitch" => ChannelRole::Pitch,
            "roll" => ChannelRole::Roll,
            "pitch_rate" => ChannelRole::PitchRate,
            "roll_rate" => ChannelRole::RollRate,
            _ => name
                .strip_prefix("acc_")
                .and_then(Corner::parse)
                .map_or(ChannelRole::Other, ChannelRole::CornerAcceleration),
        }
    }

    /// How many times the channel is differentiated from a displacement or angle: 0, 1 for a
    /// rate, 2 for an acceleration.
    pub fn derivative(self) -> u32 {
        match self {
            ChannelRole::CornerAcceleration(_) => 2,
            ChannelRole::PitchRate | ChannelRole::RollRate => 1,
            ChannelRole::CameraZ | ChannelRole::Pitch | ChannelRole::Roll | ChannelRole::Other => 0,
        }
    }

    /// The channel name of this role (`acc_FL`, `z`, …); `other` for [`ChannelRole::Other`].
    pub fn name(self) -> String {
        match self {
            ChannelRole::CornerAcceleration(c) => format!("acc_{c}"),
            ChannelRole::CameraZ => "z".into(),
            ChannelRole::Pitch => "pitch".into(),
            ChannelRole::Roll => "roll".into(),
            ChannelRole::PitchRate => "pitch_rate".into(),
            ChannelRole::RollRate => "roll_rate".into(),
            ChannelRole::Other => "other".into(),
        }
    }
}

/// The channel sets bumpstop knows by name.
pub const CORNER_ACCELERATIONS: [&str; 4] = ["acc_FL", "acc_FR", "acc_RL", "acc_RR"];
/// The camera's rigid-body motion: vertical displacement, pitch and roll.
pub const CAMERA_RIGID_BODY: [&str; 3] = ["z", "pitch", "roll"];
/// The camera's displacement with the gyro's rates: what a monitor measures without trusting an
/// attitude filter.
pub const CAMERA_WITH_RATES: [&str; 3] = ["z", "pitch_rate", "roll_rate"];

/// The body's pitch and roll rates, rad/s: what a gyro on the body records.
pub const BODY_RATES: [&str; 2] = ["pitch_rate", "roll_rate"];

/// The full set a vehicle record carries: corner accelerations, then the camera's rigid body.
pub fn vehicle_channel_names() -> Vec<String> {
    CORNER_ACCELERATIONS
        .iter()
        .chain(CAMERA_RIGID_BODY.iter())
        .map(|n| n.to_string())
        .collect()
}

/// Equally sampled channels, `data[c][k]` is channel c at time `start_s + k / rate_hz`.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelRecord {
    /// Sampling rate, Hz.
    pub rate_hz: f64,
    /// Time of the first sample, s.
    pub start_s: f64,
    /// Channel names, one per entry of `data`.
    pub names: Vec<String>,
    /// Samples, `data[c][k]`; every channel has the same length.
    pub data: Vec<Vec<f64>>,
}

impl ChannelRecord {
    /// Number of samples per channel (0 without channels).
    pub fn len(&self) -> usize {
        self.data.first().map_or(0, Vec::len)
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The role of each channel, in order (see [`ChannelRole::from_name`]).
    pub fn roles(&self) -> Vec<ChannelRole> {
        self.names
            .iter()
            .map(|n| ChannelRole::from_name(n))
            .collect()
    }

    /// The named channels, in the order given; `None` names the first one missing.
    pub fn select(&self, names: &[&str]) -> Result<ChannelRecord, String> {
        let mut data = Vec::new();
        for n in names {
            let i = self
                .names
                .iter()
                .position(|m| m == n)
                .ok_or_else(|| n.to_string())?;
            data.push(self.data[i].clone());
        }
        Ok(ChannelRecord {
            rate_hz: self.rate_hz,
            start_s: self.start_s,
            names: names.iter().map(|n| n.to_string()).collect(),
            data,
        })
    }
}
