//! `vlp locate` as the contract (§4) fixes it: one JSON line per image in
//! input order, `ok:false` lines for frames that cannot be located while
//! the run goes on, a non-zero exit only for unusable options and files.
use std::path::Path;
use std::process::Output;

use serde_json::Value;
use vlp_core::FrameTruth;

use crate::common::vlp;

fn lines(out: &Output) -> Vec<Value> {
    String::from_utf8(out.stdout.clone())
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON: {l}: {e}")))
        .collect()
}

fn simulate(dir: &Path) {
    let out = vlp(&["simulate", "paper-rotation", "--ideal", "-o", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn locates_frames_and_reports_bad_ones_in_order() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    simulate(dir);
    let truth = FrameTruth::parse_jsonl(
        &std::fs::read_to_string(dir.join("truth.jsonl")).unwrap(),
        &dir.join("truth.jsonl"),
    )
    .unwrap();
    // Broken inputs between good frames.
    let good = std::fs::read(dir.join("images/f0000.png")).unwrap();
    std::fs::write(dir.join("truncated.png"), &good[..good.len() / 2]).unwrap();
    std::fs::write(dir.join("empty.png"), b"").unwrap();
    std::fs::write(dir.join("notes.png"), b"this is a text file\n").unwrap();
    let black = vlp_core::Gray8::new(2048, 1536);
    std::fs::write(
        dir.join("black.png"),
        vlp_io::encode_png8(&black, &dir.join("black.png")).unwrap(),
    )
    .unwrap();
    let s = |p: &str| dir.join(p).to_str().unwrap().to_owned();
    let images = [
        s("images/f0000.png"),
        s("truncated.png"),
        s("images/f0001.png"),
        s("empty.png"),
        s("missing.png"),
        s("notes.png"),
        s("black.png"),
        s("images/f0002.png"),
    ];
    let mut args = vec!["locate", "--map", &*s("map.toml"), "--camera", &*s("camera.yaml")]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
    args.extend(images.iter().cloned());
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = vlp(&argv);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let got = lines(&out);
    assert_eq!(got.len(), images.len());
    for (line, image) in got.iter().zip(&images) {
        assert_eq!(line["image"].as_str().unwrap(), image, "input order, path as given");
    }
    for (k, frame) in [(0usize, 0usize), (2, 1), (7, 2)] {
        let (line, t) = (&got[k], &truth[frame]);
        assert_eq!(line["ok"], true, "{line}");
        let (x, y, z, yaw) = (
            line["x"].as_f64().unwrap(),
            line["y"].as_f64().unwrap(),
            line["z"].as_f64().unwrap(),
            line["yaw"].as_f64().unwrap(),
        );
        assert!((x - t.x).hypot(y - t.y) < 1e-3, "{line}");
        assert!((z - t.z).abs() < 5e-3, "{line}");
        assert!(vlp_core::normalize_angle(yaw - t.yaw).abs() < 0.1f64.to_radians());
        assert!(yaw > -std::f64::consts::PI && yaw <= std::f64::consts::PI);
        let leds = line["leds"].as_array().unwrap();
        assert!(leds.len() >= 2);
        for led in leds {
            let id = led["id"].as_u64().unwrap() as u16;
            let tl = t.leds.iter().find(|l| l.id == id).unwrap();
            assert!((led["u"].as_f64().unwrap() - tl.u).hypot(led["v"].as_f64().unwrap() - tl.v) < 0.5);
        }
        let cov = line["covariance"].as_array().unwrap();
        assert!(cov[0][0].as_f64().unwrap() > 0.0, "a real covariance");
    }
    for (k, needle) in [
        (1, "truncated.png"),
        (3, "empty"),
        (4, "missing.png"),
        (5, "notes.png"),
        (6, "nothing in the frame"),
    ] {
        let line = &got[k];
        assert_eq!(line["ok"], false, "{line}");
        let err = line["error"].as_str().unwrap();
        assert!(err.contains(needle), "line {k}: {err}");
        assert!(line.get("x").is_none());
    }
    // Diagnostics stay off stdout.
    assert!(String::from_utf8_lossy(&out.stderr).contains("located 3 of 8"));

    // A known height: z is not reported, the pose still is; the pair method.
    let mut with_height = argv[..5].to_vec();
    with_height.extend(["--height", "0.25", "--method", "pair", &images[0]]);
    let out = vlp(&with_height);
    assert!(out.status.success());
    let line = &lines(&out)[0];
    assert_eq!(line["ok"], true);
    assert!(line.get("z").is_none());
    assert!((line["x"].as_f64().unwrap() - truth[0].x).abs() < 1e-3);
}

#[test]
fn unusable_map_or_camera_exits_non_zero_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    simulate(dir);
    let s = |p: &str| dir.join(p).to_str().unwrap().to_owned();
    let map = std::fs::read_to_string(dir.join("map.toml")).unwrap();
    std::fs::write(dir.join("bad-map.toml"), map.replacen("duty = 0.5", "duty = 1.5", 1)).unwrap();
    std::fs::write(dir.join("bad-camera.yaml"), "image_width: 2048\n").unwrap();
    let frame = s("images/f0000.png");
    for (map, camera, needle) in [
        (s("bad-map.toml"), s("camera.yaml"), "bad-map.toml"),
        (s("nowhere.toml"), s("camera.yaml"), "nowhere.toml"),
        (s("map.toml"), s("bad-camera.yaml"), "bad-camera.yaml"),
    ] {
        let out = vlp(&["locate", "--map", &map, "--camera", &camera, &frame]);
        assert!(!out.status.success(), "{needle}");
        assert!(out.stdout.is_empty(), "nothing located");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{err}");
    }
    let out = vlp(&[
        "locate",
        "--map",
        &s("map.toml"),
        "--camera",
        &s("camera.yaml"),
        "--height",
        "nan",
        &frame,
    ]);
    assert!(!out.status.success());
}

#[test]
fn a_recognised_lamp_with_a_hazard_note_is_reported_with_its_distance() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    simulate(dir);
    let map = std::fs::read_to_string(dir.join("map.toml")).unwrap();
    assert!(map.contains("id = 2\n"), "{map}");
    let hazard_map = dir.join("hazard-map.toml");
    std::fs::write(
        &hazard_map,
        map.replace("id = 2\n", "id = 2\nhazard = \"stairs ahead\"\n"),
    )
    .unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_owned();
    let images: Vec<String> = (0..12).map(|i| s(&dir.join(format!("images/f{i:04}.png")))).collect();
    for command in ["locate", "track"] {
        let mut args = vec![
            command.to_string(),
            "--map".into(),
            s(&hazard_map),
            "--camera".into(),
            s(&dir.join("camera.yaml")),
        ];
        if command == "track" {
            args.extend(["--fps".into(), "1".into()]);
        }
        args.extend(images.iter().cloned());
        let out = vlp(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let mut warned = 0;
        for line in lines(&out) {
            assert_eq!(line["ok"], true, "{line}");
            let sees_2 = line["leds"].as_array().unwrap().iter().any(|l| l["id"] == 2);
            let Some(hazards) = line.get("hazards") else {
                assert!(!sees_2, "{command}: lamp 2 recognised, no warning: {line}");
                continue;
            };
            assert!(sees_2, "{command}: a warning without lamp 2: {line}");
            let h = &hazards.as_array().unwrap()[..];
            assert_eq!(h.len(), 1, "{line}");
            assert_eq!(h[0]["id"], 2);
            assert_eq!(h[0]["hazard"], "stairs ahead");
            // Lamp 2 is at (1.59, 1.59); the distance is from the reported position.
            let (x, y) = (line["x"].as_f64().unwrap(), line["y"].as_f64().unwrap());
            let d = (1.59 - x).hypot(1.59 - y);
            assert!((h[0]["distance"].as_f64().unwrap() - d).abs() < 1e-9, "{line}");
            warned += 1;
        }
        assert!(warned > 0, "{command}: lamp 2 never recognised");
        // The map without the note: no warnings.
        args[2] = s(&dir.join("map.toml"));
        let plain = vlp(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert!(lines(&plain).iter().all(|l| l.get("hazards").is_none()));
    }
}

#[test]
fn hostile_inputs_each_get_their_line_and_the_good_frames_are_located() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    simulate(dir);
    let s = |p: &str| dir.join(p).to_str().unwrap().to_owned();
    // Files that claim what they are not: a device that never ends, a pipe
    // no one writes, a folder, headers of two billion and nine hundred
    // million pixels, a JPEG cut to a fifth.
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/image");
    std::fs::copy(corpus.join("claims-2147483647x1.png"), dir.join("huge-header.png")).unwrap();
    std::fs::copy(corpus.join("claims-30000x30000.png"), dir.join("big-square.png")).unwrap();
    let frame = vlp_io::read_frame(&dir.join("images/f0000.png")).unwrap();
    let vlp_core::Frame::Gray8(gray) = frame else {
        panic!("an 8-bit scenario")
    };
    let img = image::GrayImage::from_raw(gray.width(), gray.height(), gray.as_slice().to_vec()).unwrap();
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95)
        .encode_image(&img)
        .unwrap();
    std::fs::write(dir.join("good.jpg"), &jpeg).unwrap();
    std::fs::write(dir.join("cut.jpg"), &jpeg[..jpeg.len() / 5]).unwrap();
    std::fs::create_dir(dir.join("folder.png")).unwrap();
    let fifo = dir.join("pipe.png");
    assert!(
        std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let images = [
        s("images/f0000.png"),
        "/dev/zero".to_owned(),
        s("pipe.png"),
        s("folder.png"),
        s("huge-header.png"),
        s("big-square.png"),
        s("cut.jpg"),
        s("good.jpg"),
        "/dev/urandom".to_owned(),
        s("images/f0001.png"),
    ];
    let mut argv = vec!["locate", "--map", &*s("map.toml"), "--camera", &*s("camera.yaml")]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
    argv.extend(images.iter().cloned());
    let argv: Vec<&str> = argv.iter().map(String::as_str).collect();
    let out = vlp(&argv);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let got = lines(&out);
    assert_eq!(got.len(), images.len());
    for (line, image) in got.iter().zip(&images) {
        assert_eq!(line["image"].as_str().unwrap(), image, "input order");
    }
    for k in [0, 7, 9] {
        assert_eq!(got[k]["ok"], true, "{}", got[k]);
    }
    for (k, needle) in [
        (1, "not a regular file but a device"),
        (2, "not a regular file but a device, pipe or socket"),
        (3, "not a regular file but a folder"),
        (4, "the image is 2147483647x1, the camera's is 2048x1536"),
        (5, "the image is 30000x30000, the camera's is 2048x1536"),
        (6, "the file is truncated"),
        (8, "not a regular file"),
    ] {
        assert_eq!(got[k]["ok"], false, "{}", got[k]);
        let err = got[k]["error"].as_str().unwrap();
        assert!(err.contains(needle), "line {k}: {err}");
    }
    // The size cap is the user's to set.
    let mut capped = argv[..5].to_vec();
    capped.extend(["--max-file-mib", "0", images[0].as_str()]);
    let line = &lines(&vlp(&capped))[0];
    let err = line["error"].as_str().unwrap();
    assert!(err.contains("bytes a frame file may have"), "{err}");
}

#[test]
fn a_map_whose_bands_overlap_is_refused_unless_allowed() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    simulate(dir);
    // Tolerances so wide that the platform's lamps' bands overlap.
    let mut map = std::fs::read_to_string(dir.join("map.toml")).unwrap();
    map.push_str("\n[tolerance]\nfrequency = 0.2\nduty = 0.1\n");
    std::fs::write(dir.join("wide.toml"), map).unwrap();
    let s = |p: &str| dir.join(p).to_str().unwrap().to_owned();
    let (wide, camera, image) = (s("wide.toml"), s("camera.yaml"), s("images/f0000.png"));
    let base = ["locate", "--map", &wide, "--camera", &camera, &image];
    let out = vlp(&base);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("overlapping tolerance bands") && err.contains("lamps 1 and 2"),
        "{err}"
    );
    assert!(out.stdout.is_empty(), "nothing located with such a map");
    let mut allowed = base.to_vec();
    allowed.push("--allow-overlapping-bands");
    let out = vlp(&allowed);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("warning: lamps 1 and 2"));
    assert_eq!(lines(&out)[0]["ok"], true);
}
