//! The monitor's vision: orange cone tips found in each eye ([`markers`]), rectified, matched
//! along the rows and placed in 3D by disparity ([`stereo`]). It sees only bus messages (rgb8
//! images and CameraInfo), never the simulator.

pub mod markers;
pub mod stereo;
pub mod tracking;

pub use markers::{Blob, ConeTip, MarkerSettings, VisionError, detect};
pub use stereo::{StereoMarker, StereoRig};
