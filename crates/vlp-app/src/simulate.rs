//! A scenario written as a folder: `map.toml` and `camera.yaml` (the
//! nominal files a user would have), `images/` (the frames, PNG),
//! `truth.jsonl` (one line per frame), `scenario.toml` (everything
//! needed to write the folder again) and, for a robot with wheel odometry,
//! `odometry.jsonl`, and with an IMU `imu.jsonl` (contract §7).

use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use vlp_core::{FrameTruth, Gray16};
use vlp_sim::{Renderer, Scenario};

use crate::Progress;

/// Why a scenario folder could not be written.
#[derive(Debug, thiserror::Error)]
pub enum FolderError {
    /// A folder that is in the way.
    #[error("{} exists and is not a folder", dir.display())]
    NotAFolder {
        /// The path.
        dir: PathBuf,
    },
    /// A folder with other things in it: nothing is written into it.
    #[error(
        "{} is not empty and is not a vlp scenario folder (no scenario.toml): refusing to write into it",
        dir.display()
    )]
    NotOurs {
        /// The folder.
        dir: PathBuf,
    },
    /// A file or folder that cannot be read, made or written.
    #[error("cannot {what} {}", path.display())]
    Io {
        /// What was being done.
        what: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The map or camera file.
    #[error(transparent)]
    Format(#[from] vlp_core::FormatError),
    /// The renderer.
    #[error(transparent)]
    Render(#[from] vlp_sim::SimError),
    /// A frame's image.
    #[error(transparent)]
    Image(#[from] vlp_io::ImageError),
    /// A render worker panicked.
    #[error("a render worker panicked")]
    Panicked,
}

fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> FolderError {
    let path = path.to_path_buf();
    move |source| FolderError::Io { what, path, source }
}

/// Makes `out` ready to be written: absent, empty, or a scenario folder
/// already (its frames `images/f*.png` are removed, so that a shorter
/// scenario leaves none of a longer one's behind). Anything else is
/// refused untouched.
pub fn prepare(out: &Path) -> Result<(), FolderError> {
    if !out.exists() {
        return Ok(());
    }
    if !out.is_dir() {
        return Err(FolderError::NotAFolder { dir: out.to_path_buf() });
    }
    let mut entries = fs::read_dir(out).map_err(io("read", out))?;
    if entries.next().is_none() {
        return Ok(());
    }
    if !out.join("scenario.toml").is_file() {
        return Err(FolderError::NotOurs { dir: out.to_path_buf() });
    }
    let images = out.join("images");
    if images.is_dir() {
        for e in fs::read_dir(&images).map_err(io("read", &images))? {
            let p = e.map_err(io("read", &images))?.path();
            let ours = p.extension().is_some_and(|x| x == "png")
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with('f'));
            if ours {
                fs::remove_file(&p).map_err(io("remove", &p))?;
            }
        }
    }
    Ok(())
}

/// Writes `scenario` into `out` (see [`prepare`]) on `jobs` threads; the
/// frames are the same whatever the number of threads.
pub fn write(scenario: &Scenario, out: &Path, jobs: usize, progress: &dyn Progress) -> Result<(), FolderError> {
    prepare(out)?;
    let images = out.join("images");
    fs::create_dir_all(&images).map_err(io("create", &images))?;
    scenario.spec.map.save(out.join("map.toml"))?;
    scenario.true_map()?.save(out.join("map-true.toml"))?;
    scenario.camera.save(out.join("camera.yaml"))?;
    let scenario_file = out.join("scenario.toml");
    fs::write(&scenario_file, scenario.spec.to_toml_string()).map_err(io("write", &scenario_file))?;

    let renderer = Renderer::new(scenario.renderer.clone())?;
    let n = scenario.frames.len();
    let digits = n.saturating_sub(1).to_string().len().max(4);
    progress.begin(&format!("simulating {}", scenario.spec.name), n);
    let jobs = jobs.clamp(1, n.max(1));
    let next = AtomicUsize::new(0);
    let truths: Mutex<Vec<FrameTruth>> = Mutex::new(Vec::with_capacity(n));
    let eight_bit = scenario.spec.sensor.bit_depth == 8;
    // Each worker owns a renderer (its buffers are reused frame to frame)
    // and takes the next frame; every frame has its own random streams, so
    // the output does not depend on the order or the number of workers.
    std::thread::scope(|s| -> Result<(), FolderError> {
        let workers: Vec<_> = (0..jobs)
            .map(|_| {
                let mut renderer = renderer.clone_for_worker();
                let (next, truths, frames, images) = (&next, &truths, &scenario.frames, &images);
                s.spawn(move || -> Result<(), FolderError> {
                    let mut img = Gray16::new(0, 0);
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(frame) = frames.get(i) else { return Ok(()) };
                        let leds = renderer.render_into(frame, &mut img)?;
                        let name = format!("f{i:0digits$}.png");
                        let path = images.join(&name);
                        let bytes = if eight_bit {
                            vlp_io::encode_png8(&img.to_gray8_saturating(), &path)?
                        } else {
                            vlp_io::encode_png16(&img, &path)?
                        };
                        vlp_io::write_file(&path, &bytes)?;
                        let truth = frame.truth(format!("images/{name}"), leds);
                        truths.lock().map_err(|_| FolderError::Panicked)?.push(truth);
                        progress.frame();
                    }
                })
            })
            .collect();
        for w in workers {
            w.join().map_err(|_| FolderError::Panicked)??;
        }
        Ok(())
    })?;
    progress.end();
    let mut truths = truths.into_inner().map_err(|_| FolderError::Panicked)?;
    truths.sort_by_key(|t| t.frame);
    let truth_path = out.join("truth.jsonl");
    let file = fs::File::create(&truth_path).map_err(io("create", &truth_path))?;
    let mut f = std::io::BufWriter::new(file);
    for t in &truths {
        writeln!(f, "{}", t.to_json_line()).map_err(io("write", &truth_path))?;
    }
    f.flush().map_err(io("write", &truth_path))?;
    write_sensor_file(&out.join("odometry.jsonl"), &scenario.odometry)?;
    write_sensor_file(&out.join("imu.jsonl"), &scenario.imu)?;
    Ok(())
}

/// A sensor's samples as a JSON-lines file; none, no file.
fn write_sensor_file<R: vlp_core::sensors::SensorRecord>(path: &Path, records: &[R]) -> Result<(), FolderError> {
    if records.is_empty() {
        return Ok(());
    }
    let text: String = records.iter().map(|r| r.to_json_line() + "\n").collect();
    fs::write(path, text).map_err(io("write", path))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_folder_that_is_not_a_scenario_s_is_left_alone() {
        let dir = tempfile::tempdir().unwrap();
        let theirs = dir.path().join("notes.txt");
        fs::write(&theirs, "keep").unwrap();
        let err = prepare(dir.path()).unwrap_err().to_string();
        assert!(err.contains("not a vlp scenario folder"), "{err}");
        assert_eq!(fs::read_to_string(&theirs).unwrap(), "keep");
        assert!(matches!(prepare(&theirs), Err(FolderError::NotAFolder { .. })));
        // A scenario folder loses its old frames only.
        fs::write(dir.path().join("scenario.toml"), "").unwrap();
        fs::create_dir(dir.path().join("images")).unwrap();
        fs::write(dir.path().join("images/f0009.png"), "").unwrap();
        fs::write(dir.path().join("images/mine.png"), "").unwrap();
        prepare(dir.path()).unwrap();
        assert!(!dir.path().join("images/f0009.png").exists());
        assert!(dir.path().join("images/mine.png").exists());
    }
}
