//! The camera node's schedule: which frame to publish next and when, for
//! frames read from files (one every `1 / fps` seconds) or rendered from a
//! scenario (at its own frame times), once through or over and over. The
//! node asks for the next slot, reads or renders that frame, waits until
//! its time and publishes it stamped at the start plus that time; a frame
//! that cannot be read is skipped and the schedule goes on. No clock is
//! read here: times are seconds from the node's start. [`Frames`] are
//! what it publishes: files, a scenario rendered live, or a V4L2 camera.

use std::path::{Path, PathBuf};

use crate::node_settings::CameraSettings;

/// One frame to publish: its index among the frames, and its time from
/// the node's start, seconds (later passes go on from the last).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slot {
    /// The frame's index.
    pub index: usize,
    /// When it is due, and its stamp less the start's, seconds.
    pub at_s: f64,
}

/// The frames' times within one pass, and what comes after the last.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    offsets_s: Vec<f64>,
    pass_s: f64,
    repeat: bool,
    pass_start_s: f64,
    next: usize,
}

impl Schedule {
    /// `count` files, one every `1 / fps` seconds; a pass lasts
    /// `count / fps`. `fps` must be positive (the node's settings check it).
    pub fn files(count: usize, fps: f64, repeat: bool) -> Self {
        Self {
            offsets_s: (0..count).map(|i| i as f64 / fps).collect(),
            pass_s: count as f64 / fps,
            repeat,
            pass_start_s: 0.0,
            next: 0,
        }
    }

    /// Frames at their own times (a scenario's, seconds, in order), from
    /// the first; a pass lasts from the first to the last plus one frame's
    /// step (`1 / fps` for a single frame).
    pub fn timed(times_s: &[f64], fps: f64, repeat: bool) -> Self {
        let (first, last) = (
            times_s.first().copied().unwrap_or(0.0),
            times_s.last().copied().unwrap_or(0.0),
        );
        let step = if times_s.len() > 1 {
            (last - first) / (times_s.len() - 1) as f64
        } else {
            1.0 / fps
        };
        Self {
            offsets_s: times_s.iter().map(|t| t - first).collect(),
            pass_s: last - first + step,
            repeat,
            pass_start_s: 0.0,
            next: 0,
        }
    }

    /// Frames in one pass.
    pub fn len(&self) -> usize {
        self.offsets_s.len()
    }

    /// No frames at all.
    pub fn is_empty(&self) -> bool {
        self.offsets_s.is_empty()
    }

    /// The next frame to publish, or `None` when the frames are done (never,
    /// with `repeat` and at least one frame).
    pub fn next_slot(&mut self) -> Option<Slot> {
        if self.next == self.offsets_s.len() {
            if !self.repeat || self.offsets_s.is_empty() {
                return None;
            }
            self.next = 0;
            self.pass_start_s += self.pass_s;
        }
        let index = self.next;
        self.next += 1;
        Some(Slot {
            index,
            at_s: self.pass_start_s + self.offsets_s[index],
        })
    }
}

/// Why the camera node's frames cannot be had.
#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    /// A scenario that is neither built in nor a file.
    #[error("scenario {name}: neither a built-in scenario (`vlp simulate --list`) nor a file")]
    NoScenario {
        /// The name given.
        name: String,
    },
    /// A scenario or camera file that is not what its format says.
    #[error(transparent)]
    Format(#[from] vlp_core::FormatError),
    /// The scenario's renderer refused a frame or its settings.
    #[error(transparent)]
    Render(#[from] vlp_sim::SimError),
    /// An image file that cannot be read.
    #[error(transparent)]
    Image(#[from] vlp_io::ImageError),
    /// The camera.
    #[error(transparent)]
    Device(#[from] crate::device::DeviceError),
    /// The frames' files.
    #[error(transparent)]
    Files(#[from] crate::AppError),
    /// A frame past the last (a schedule of other frames).
    #[error("no frame {index}")]
    NoSuchFrame {
        /// The index asked for.
        index: usize,
    },
    /// A live camera's frames come as it gives them, not by index.
    #[error("a live camera's frames are read as they come, not by index")]
    NotIndexed,
}

/// Where the camera node's frames come from.
pub enum Frames {
    /// Image files, in order.
    Files(Vec<PathBuf>),
    /// A V4L2 camera: endless, paced and stamped by the camera.
    Live(crate::device::Camera),
    /// A scenario rendered frame by frame.
    Simulated {
        /// The scenario's renderer (its buffers reused frame after frame).
        renderer: Box<vlp_sim::Renderer>,
        /// The frames to render.
        frames: Vec<vlp_sim::FrameSpec>,
        /// An 8-bit sensor: frames saturate to 8 bits.
        eight_bit: bool,
        /// Rendered into frame after frame.
        image: vlp_core::Gray16,
    },
}

impl Frames {
    /// The frames of the node's settings, and the camera published on
    /// camera_info: the settings' camera file, else a scenario's own camera.
    pub fn open(settings: &CameraSettings) -> Result<(Self, Option<vlp_core::CameraInfo>), FramesError> {
        let mut camera = match &settings.camera {
            Some(path) => Some(vlp_core::CameraInfo::load(path)?),
            None => None,
        };
        let frames = match (&settings.scenario, &settings.device) {
            (Some(name), _) => {
                let spec = match vlp_sim::builtin(name) {
                    Some(spec) => spec,
                    None if Path::new(name).exists() => vlp_sim::ScenarioSpec::load(name)?,
                    None => return Err(FramesError::NoScenario { name: name.clone() }),
                };
                let scenario = spec.resolve()?;
                if camera.is_none() {
                    camera = Some(scenario.camera.clone());
                }
                Self::Simulated {
                    renderer: Box::new(vlp_sim::Renderer::new(scenario.renderer.clone())?),
                    eight_bit: scenario.spec.sensor.bit_depth == 8,
                    frames: scenario.frames,
                    image: vlp_core::Gray16::new(0, 0),
                }
            }
            (None, Some(device)) => Self::Live(crate::device::Camera::open(device)?),
            (None, None) => Self::Files(crate::source::all_image_files(&settings.frames)?),
        };
        Ok((frames, camera))
    }

    /// Frame `i` of files or a scenario (its time is the schedule's).
    pub fn get(&mut self, i: usize) -> Result<vlp_core::Frame, FramesError> {
        let missing = FramesError::NoSuchFrame { index: i };
        match self {
            Self::Live(_) => Err(FramesError::NotIndexed),
            Self::Files(files) => Ok(vlp_io::read_frame(files.get(i).ok_or(missing)?)?),
            Self::Simulated {
                renderer,
                frames,
                eight_bit,
                image,
            } => {
                renderer.render_into(frames.get(i).ok_or(missing)?, image)?;
                Ok(if *eight_bit {
                    vlp_core::Frame::Gray8(image.to_gray8_saturating())
                } else {
                    vlp_core::Frame::Gray16(image.clone())
                })
            }
        }
    }

    /// When each frame is due.
    pub fn schedule(&self, fps: f64, repeat: bool) -> Schedule {
        match self {
            Self::Live(_) => Schedule::files(0, fps, repeat),
            Self::Files(f) => Schedule::files(f.len(), fps, repeat),
            Self::Simulated { frames, .. } => {
                let times: Vec<f64> = frames.iter().map(|f| f.t).collect();
                Schedule::timed(&times, fps, repeat)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn take(s: &mut Schedule, n: usize) -> Vec<(usize, f64)> {
        std::iter::from_fn(|| s.next_slot())
            .take(n)
            .map(|s| (s.index, s.at_s))
            .collect()
    }

    #[test]
    fn files_are_paced_by_the_rate_and_end_without_repeat() {
        let mut s = Schedule::files(3, 10.0, false);
        assert_eq!(take(&mut s, 10), vec![(0, 0.0), (1, 0.1), (2, 0.2)]);
        assert_eq!(s.next_slot(), None);
    }

    #[test]
    fn a_repeated_pass_goes_on_from_the_last_stamp() {
        let mut s = Schedule::files(2, 4.0, true);
        assert_eq!(
            take(&mut s, 5),
            vec![(0, 0.0), (1, 0.25), (0, 0.5), (1, 0.75), (0, 1.0)]
        );
        // A scenario's own times, from its first frame.
        let mut s = Schedule::timed(&[3.0, 3.1, 3.2], 15.0, true);
        let got = take(&mut s, 4);
        assert_eq!(got.iter().map(|g| g.0).collect::<Vec<_>>(), vec![0, 1, 2, 0]);
        assert!(
            (got[3].1 - 0.3).abs() < 1e-12 && (got[2].1 - 0.2).abs() < 1e-12,
            "{got:?}"
        );
        // One frame: a pass of one step at the node's rate.
        let mut s = Schedule::timed(&[7.0], 5.0, true);
        assert_eq!(take(&mut s, 3), vec![(0, 0.0), (0, 0.2), (0, 0.4)]);
    }

    #[test]
    fn no_frames_is_done_at_once_even_repeated() {
        assert_eq!(Schedule::files(0, 10.0, true).next_slot(), None);
        assert_eq!(Schedule::timed(&[], 10.0, true).next_slot(), None);
        assert!(Schedule::files(0, 10.0, false).is_empty());
    }

    #[test]
    fn frames_of_a_scenario_by_its_own_times_and_their_errors() {
        let settings = |scenario: Option<&str>, frames: Vec<PathBuf>| CameraSettings {
            frames,
            scenario: scenario.map(str::to_owned),
            device: None,
            fps: 15.0,
            frame_id: "camera_optical".into(),
            repeat: false,
            wait: 0.0,
            camera: None,
            image_topic: "camera/image_raw".into(),
        };
        let (mut frames, camera) = Frames::open(&settings(Some("paper-grid"), vec![])).unwrap();
        assert!(camera.is_some(), "a scenario publishes its own camera");
        let schedule = frames.schedule(15.0, false);
        assert!(schedule.len() > 1);
        let frame = frames.get(0).unwrap();
        assert!(frame.width() > 0 && frame.height() > 0);
        let past = frames.get(schedule.len()).unwrap_err().to_string();
        assert_eq!(past, format!("no frame {}", schedule.len()));
        let err = Frames::open(&settings(Some("no-such-scenario"), vec![]))
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("scenario no-such-scenario: neither a built-in"), "{err}");
        let dir = tempfile::tempdir().unwrap();
        let err = Frames::open(&settings(None, vec![dir.path().to_path_buf()]))
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("no image files"), "{err}");
    }
}
