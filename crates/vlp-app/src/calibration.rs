//! What calibration takes from the pipeline: each frame's recognised,
//! whole lamps (the calibration crate sees no image), observed over files
//! in parallel; and each method's result as a report.

use std::fmt::Write as _;
use std::path::PathBuf;

use rayon::prelude::*;
use vlp_calib::{DispersionCalibration, FrameLamps, JointCalibration, LampPoint, RotationCalibration};
use vlp_pipeline::{Locator, Observed};

use crate::AppError;

/// The recognised lamps of frame `image` that the frame's edge does not
/// cut, with their measured centres and sigmas.
pub fn frame_lamps(image: String, seen: &Observed) -> FrameLamps {
    FrameLamps {
        image,
        points: seen
            .leds
            .iter()
            .filter(|l| !l.clipped)
            .map(|l| LampPoint {
                id: l.id,
                centre_px: l.centre_px,
                sigma_px: l.centre_sigma_px,
            })
            .collect(),
    }
}

/// The recognised lamps of each image of `paths` (files, or folders of
/// them) read within `limits` (the camera's size and stored rotation),
/// observed on `pool`'s threads, in name order; an image that cannot be
/// read or located is left out, its reason in the second list.
pub fn observe_files(
    locator: &Locator,
    paths: &[PathBuf],
    limits: &vlp_io::ReadLimits,
    pool: &rayon::ThreadPool,
) -> Result<(Vec<FrameLamps>, Vec<String>), AppError> {
    let images = crate::source::all_image_files(paths)?;
    let results: Vec<Result<FrameLamps, String>> = pool.install(|| {
        images
            .par_iter()
            .map_init(
                || locator.clone(),
                |loc, path| {
                    let image = path.to_string_lossy().into_owned();
                    let frame = vlp_io::read_frame_with(path, limits).map_err(|e| format!("{image}: {e}"))?;
                    let seen = loc.observe(&frame).map_err(|e| format!("{image}: {e}"))?;
                    Ok(frame_lamps(image, &seen))
                },
            )
            .collect()
    });
    let (mut frames, mut left_out) = (Vec::new(), Vec::new());
    for r in results {
        match r {
            Ok(f) => frames.push(f),
            Err(e) => left_out.push(e),
        }
    }
    Ok((frames, left_out))
}

/// A corrected camera's principal point, its shift and its sigma, pixels.
fn principal_point(report: &mut String, camera: &vlp_core::CameraInfo, shift: nalgebra::Vector2<f64>, sigma: f64) {
    let _ = writeln!(
        report,
        "principal point: ({:.3}, {:.3}) px, moved by ({:+.3}, {:+.3}) px, +- {sigma:.3} px",
        camera.cx(),
        camera.cy(),
        shift.x,
        shift.y
    );
}

/// The principal point's standard deviation from the rotation method,
/// pixels (the larger axis).
pub fn rotation_sigma_px(cal: &RotationCalibration) -> f64 {
    cal.covariance_px2.symmetric_eigenvalues().max().max(0.0).sqrt()
}

/// The rotation method's result as text: each lamp's circle and the
/// principal point.
pub fn rotation_report(frames: usize, cal: &RotationCalibration) -> String {
    let sigma = rotation_sigma_px(cal);
    let mut report = String::new();
    let _ = writeln!(
        report,
        "vlp calibrate rotation: {} frame(s), {} lamp circle(s)",
        frames,
        cal.circles.len()
    );
    for c in &cal.circles {
        let _ = writeln!(
            report,
            "  lamp {}: {} points, radius {:.2} px, turned {:.0} deg, rms {:.3} px",
            c.id, c.points, c.radius_px, c.turn_deg, c.rms_px
        );
    }
    principal_point(&mut report, &cal.camera, cal.shift_px, sigma);
    let _ = writeln!(
        report,
        "it is the pixel that sees the turning axis (any mount tilt is folded into it; a camera off the axis moves it by f d / h)"
    );
    if !cal.outliers.is_empty() {
        let _ = writeln!(report, "outliers left out: {:?}", cal.outliers);
    }
    report
}

/// The dispersion method's result at the known spot `at` as text.
pub fn dispersion_report(cal: &DispersionCalibration, at: [f64; 2]) -> String {
    let mut report = String::new();
    let _ = writeln!(
        report,
        "vlp calibrate dispersion: {} frame(s) located at the known spot ({}, {})",
        cal.frames_used, at[0], at[1]
    );
    for (image, why) in &cal.frames_refused {
        let _ = writeln!(report, "  not located: {image}: {why}");
    }
    let _ = writeln!(
        report,
        "mean position error: {:.2} mm before, {:.2} mm after; dispersion circle radius after {:.2} mm",
        cal.mean_error_before_m * 1e3,
        cal.mean_error_after_m * 1e3,
        cal.dispersion_radius_m * 1e3
    );
    principal_point(&mut report, &cal.camera, cal.shift_px, cal.sigma_px);
    let _ = writeln!(
        report,
        "it is the pixel that sees the vertical, with whatever else is wrong at this spot folded in"
    );
    report
}

/// The joint method's estimates as a table.
pub fn joint_report(cal: &JointCalibration) -> String {
    let mut r = String::new();
    let _ = writeln!(
        r,
        "vlp calibrate joint: {} frame(s), {} lamp point(s), rms reprojection error {:.3} px",
        cal.frames_used, cal.points_used, cal.rms_px
    );
    for (image, why) in &cal.frames_refused {
        let _ = writeln!(r, "  not used: {image}: {why}");
    }
    for e in &cal.estimates {
        if e.determined {
            let _ = writeln!(r, "  {:<26} {:>14.6} +- {:.6} {}", e.name, e.value, e.sigma, e.unit);
        } else {
            let _ = writeln!(
                r,
                "  {:<26} {:>14.6} (not determined: kept) {}",
                e.name, e.value, e.unit
            );
        }
    }
    for (id, d, sigma) in &cal.lamp_corrections {
        let _ = writeln!(
            r,
            "  lamp {id} survey correction  ({:+.1}, {:+.1}) mm +- {:.1} mm",
            d[0] * 1e3,
            d[1] * 1e3,
            sigma * 1e3
        );
    }
    let _ = writeln!(
        r,
        "the pixel that sees the vertical moved by ({:+.3}, {:+.3}) px",
        cal.vertical_shift_px.x, cal.vertical_shift_px.y
    );
    for n in &cal.notes {
        let _ = writeln!(r, "note: {n}");
    }
    if !cal.outliers.is_empty() {
        let _ = writeln!(r, "outliers left out: {:?}", cal.outliers);
    }
    r
}
