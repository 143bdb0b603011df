//! LED-ROI extraction for vlp: lamp regions in rolling-shutter frames,
//! their sub-pixel centres and their stripe features.
//!
//! Conventions: pixels (u, v) = (column, row) with the centre of pixel
//! (0, 0) at (0, 0); "distorted" pixels are as measured in the frame,
//! "undistorted"/"ideal" pixels those a distortion-free camera with the
//! same intrinsic matrix would see, rays are undistorted normalized
//! coordinates `(Xc/Zc, Yc/Zc)`. Stripe periods and phases are in rows;
//! levels in the frame's sample units (0..255 or 0..65535).
//!
//! The entry point is [`Detector`]: built once per camera, then
//! [`Detector::detect`] per frame. Between detections, [`RoiTrack`]s follow
//! each lamp's window (CamShift with a Kalman filter) and
//! [`Detector::analyze_window`] reads the lamp in it.

pub mod circle;
pub mod detect;
pub mod otsu;
pub mod rectangle;
pub mod roi;
pub mod stripes;
pub mod symmetry;

pub use detect::{
    DetectError, Detections, Detector, DetectorConfig, LampRegion, Outline, RejectReason, Rejected, Sample,
};
pub use roi::{CamShiftResult, RoiConfig, RoiError, RoiTrack};
pub use stripes::{
    Comb, Envelope, RowProfile, StripeConfig, StripeError, StripeFeatures, StripeHint, ToneTest, fit_stripes,
    fit_stripes_near, free_residuals, test_tone,
};
