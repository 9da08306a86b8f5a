//! `puma-mpc animate` and `plot::animate`: the frame count, the GIF's size,
//! frames and pixels as decoded, the joint markers at the projected joint
//! origins (PUMA 560 and UR5), the projection's orientation, `simulate
//! --animate`, and the one-line errors that write nothing.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nalgebra::Vector3;
use puma_mpc::plot::animate::{read_run, AnimateOptions, Animation, Frame, RunData, JOINT_MARKER};
use puma_mpc::robot::Arm;

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn puma_mpc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .args(args)
        .output()
        .expect("runs")
}

/// A run directory with a moving trajectory of `seconds` at h = 10 ms: the
/// reference a slow sine per joint, the arm lagging it.
fn write_run(dir: &Path, config: &str, seconds: f64) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("config.toml"), config).unwrap();
    let mut csv = String::from("t");
    for p in ["qref", "q", "e"] {
        for j in 1..=6 {
            csv.push_str(&format!(",{p}{j}"));
        }
    }
    csv.push_str(",qp_us,qp_status\n");
    let rows = (seconds / 0.01).round() as usize + 1;
    for k in 0..rows {
        let t = k as f64 * 0.01;
        let r: Vec<f64> = (0..6)
            .map(|j| 0.5 * (t * (1.0 + 0.3 * j as f64)).sin())
            .collect();
        let q: Vec<f64> = (0..6)
            .map(|j| 0.5 * ((t - 0.05) * (1.0 + 0.3 * j as f64)).sin())
            .collect();
        csv.push_str(&format!("{t}"));
        for v in r.iter().chain(&q) {
            csv.push_str(&format!(",{v}"));
        }
        for j in 0..6 {
            csv.push_str(&format!(",{}", r[j] - q[j]));
        }
        csv.push_str(&format!(",{},optimal\n", 5.0 + (k % 7) as f64));
    }
    std::fs::write(dir.join("trajectory.csv"), csv).unwrap();
}

fn ur5_config() -> String {
    format!(
        "[robot]\nurdf = \"{}\"\ntip = \"wrist_3_link\"\n",
        repo("data/robots/ur5.urdf").display()
    )
}

fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn frame_count_is_duration_times_fps_over_speed_within_one_frame() {
    let arm = Arm::puma560();
    let run = RunData::still(&[0.0; 6], &[0.0; 6], 10.0);
    for (from, to, fps, speed) in [
        (None, None, 25.0, 1.0),
        (None, None, 30.0, 2.5),
        (Some(1.3), Some(4.6), 12.0, 0.5),
        (Some(-5.0), Some(50.0), 7.0, 3.0), // clamped to the run: 0..10 s
        (Some(9.9), None, 50.0, 1.0),
    ] {
        let opts = AnimateOptions {
            fps,
            speed,
            from,
            to,
            size: [200, 160],
            ..AnimateOptions::default()
        };
        let anim = Animation::new(&arm, run.clone(), &opts).unwrap();
        let (t0, t1) = (from.unwrap_or(0.0).max(0.0), to.unwrap_or(10.0).min(10.0));
        let expected = (t1 - t0) * fps / speed;
        let frames = anim.frame_count();
        assert!(
            (frames as f64 - expected).abs() < 1.0,
            "{from:?}..{to:?} at {fps} fps, ×{speed}: {frames} frames, expected {expected}"
        );
        assert!((anim.frame_time(0) - t0).abs() < 1e-12);
        let last = anim.frame_time(frames - 1);
        assert!(
            last <= t1 + 1e-9 && last + speed / fps > t1 - 1e-9,
            "{last}"
        );
    }
}

/// Every frame of a GIF composited (disposal "keep", transparency as
/// "unchanged"): (width, height, RGB frames, delays in cs).
fn decode(path: &Path) -> (u32, u32, Vec<Vec<u8>>, Vec<u16>) {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options
        .read_info(std::fs::File::open(path).unwrap())
        .unwrap();
    let (w, h) = (decoder.width() as usize, decoder.height() as usize);
    let mut canvas = vec![0u8; 3 * w * h];
    let (mut frames, mut delays) = (Vec::new(), Vec::new());
    while let Some(f) = decoder.read_next_frame().unwrap() {
        for y in 0..f.height as usize {
            for x in 0..f.width as usize {
                let s = 4 * (y * f.width as usize + x);
                if f.buffer[s + 3] == 0 {
                    continue;
                }
                let d = 3 * ((y + f.top as usize) * w + x + f.left as usize);
                canvas[d..d + 3].copy_from_slice(&f.buffer[s..s + 3]);
            }
        }
        frames.push(canvas.clone());
        delays.push(f.delay);
    }
    (w as u32, h as u32, frames, delays)
}

#[test]
fn the_gif_decodes_to_the_requested_size_frame_count_and_the_rendered_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    write_run(&dir, "", 4.0);
    let out = tmp.path().join("a.gif");
    let result = puma_mpc(&[
        "animate",
        dir.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--size",
        "320x240",
        "--fps",
        "10",
        "--speed",
        "2",
        "--from",
        "0.5",
        "--to",
        "3.5",
        "--view",
        "30,40",
    ]);
    assert!(result.status.success(), "{result:?}");
    let (w, h, frames, delays) = decode(&out);
    assert_eq!((w, h), (320, 240));
    // 3 s of run at 10 fps and twice real time: 15 frames, within one.
    assert!(
        (frames.len() as f64 - 15.0).abs() <= 1.0,
        "{}",
        frames.len()
    );
    assert!(delays.iter().all(|&d| d == 10), "{delays:?}");
    let stdout = String::from_utf8_lossy(&result.stdout);
    assert!(
        stdout.starts_with(&format!("{} frames", frames.len())),
        "{stdout}"
    );

    // Each decoded frame is the rendered one, up to the fixed palette: the
    // drawing colours exactly, text edges to a near grey.
    let (arm, run) = read_run(&dir).unwrap();
    let opts = AnimateOptions {
        fps: 10.0,
        speed: 2.0,
        view: [30.0, 40.0],
        size: [320, 240],
        from: Some(0.5),
        to: Some(3.5),
    };
    let anim = Animation::new(&arm, run, &opts).unwrap();
    assert_eq!(anim.frame_count(), frames.len());
    let mut frame = Frame::new(320, 240);
    for (k, decoded) in frames.iter().enumerate() {
        anim.render(k, &mut frame).unwrap();
        let mut exact = 0;
        for (a, b) in decoded.chunks_exact(3).zip(frame.rgb.chunks_exact(3)) {
            let far = a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max().unwrap();
            assert!(far <= 40, "frame {k}: decoded {a:?} for rendered {b:?}");
            exact += usize::from(far == 0);
        }
        assert!(
            exact as f64 >= 0.95 * (320.0 * 240.0),
            "frame {k}: {exact} exact pixels"
        );
    }
    // The arm moves: the frames differ.
    assert_ne!(frames[0], frames[frames.len() - 1]);
    // The error curves and the joints' names are in the joint colours of
    // every other figure (`plot::style::PALETTE`), exactly.
    let last = &frames[frames.len() - 1];
    for (j, c) in puma_mpc::plot::style::PALETTE[..6].iter().enumerate() {
        let found = last.chunks_exact(3).any(|p| p == [c.0, c.1, c.2]);
        assert!(
            found,
            "joint {} colour {c:?} not in the decoded frame",
            j + 1
        );
    }
}

/// Checks that the joint markers drawn at `q` lie at the projected joint
/// origins (and tip) within 2 pixels: every origin is covered by a
/// marker-coloured disc, and every marker-coloured pixel is within the
/// marker's radius + 2 pixels of an origin.
fn check_markers(arm: &Arm, q: &[f64], view: [f64; 2]) {
    let opts = AnimateOptions {
        view,
        ..AnimateOptions::default()
    };
    // The reference elsewhere, so that the ghost is drawn too.
    let q_ref: Vec<f64> = q.iter().map(|v| v + 0.2).collect();
    let anim = Animation::new(arm, RunData::still(q, &q_ref, 1.0), &opts).unwrap();
    let mut frame = Frame::new(800, 600);
    anim.render(0, &mut frame).unwrap();
    let origins = anim.joint_origins(q);
    assert_eq!(origins.len(), arm.dof() + 1);
    // The last point is the tip of fkine.
    let tip = arm.fkine_slice(q);
    let tip = Vector3::new(tip[(0, 3)], tip[(1, 3)], tip[(2, 3)]);
    assert!((origins[arm.dof()] - tip).norm() < 1e-9);
    let px: Vec<[f64; 2]> = origins.iter().map(|p| anim.project(p)).collect();
    let marker: Vec<[f64; 2]> = (0..600)
        .flat_map(|y| (0..800).map(move |x| (x, y)))
        .filter(|&(x, y)| frame.pixel(x, y) == JOINT_MARKER)
        .map(|(x, y)| [x as f64 + 0.5, y as f64 + 0.5])
        .collect();
    assert!(!marker.is_empty(), "{} {q:?}: no marker drawn", arm.name());
    let dist = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    // The marker radius as drawn, from the pixels around the first origin.
    let r = 600.0 / 110.0;
    for (i, p) in px.iter().enumerate() {
        assert!(
            (0.0..800.0).contains(&p[0]) && (0.0..600.0).contains(&p[1]),
            "point {i} off the frame: {p:?}"
        );
        let near = marker.iter().filter(|m| dist(**m, *p) <= r - 2.0).count();
        let area = std::f64::consts::PI * (r - 2.0) * (r - 2.0);
        assert!(
            near as f64 >= 0.8 * area,
            "{} {q:?}: point {i} at {p:?} has {near} marker pixels around it",
            arm.name()
        );
    }
    for m in &marker {
        let nearest = px.iter().map(|p| dist(*m, *p)).fold(f64::MAX, f64::min);
        assert!(
            nearest <= r + 2.0,
            "{} {q:?}: a marker pixel at {m:?} is {nearest:.1} px from every joint",
            arm.name()
        );
    }
}

#[test]
fn joint_markers_lie_at_the_projected_joint_origins() {
    let varied = [0.3, -0.7, 0.9, -1.2, 0.5, 1.4];
    let puma = Arm::puma560();
    for view in [[-60.0, 25.0], [30.0, 60.0], [120.0, -10.0]] {
        check_markers(&puma, &[0.0; 6], view);
        check_markers(&puma, &varied, view);
    }
    // A URDF arm: the same code, no PUMA in it.
    let tmp = tempfile::tempdir().unwrap();
    write_run(tmp.path(), &ur5_config(), 0.1);
    let (ur5, _) = read_run(tmp.path()).unwrap();
    assert_ne!(ur5.name(), "puma560");
    check_markers(&ur5, &[0.0; 6], [-60.0, 25.0]);
    check_markers(&ur5, &varied, [45.0, 20.0]);
}

#[test]
fn the_projection_keeps_z_up_and_the_view_direction() {
    let run = RunData::still(&[0.0; 6], &[0.0; 6], 1.0);
    let at = |view: [f64; 2], p: [f64; 3]| {
        let opts = AnimateOptions {
            view,
            ..AnimateOptions::default()
        };
        let anim = Animation::new(&Arm::puma560(), run.clone(), &opts).unwrap();
        let o = anim.project(&Vector3::zeros());
        let q = anim.project(&Vector3::new(p[0], p[1], p[2]));
        [q[0] - o[0], q[1] - o[1]]
    };
    // Seen from +x (azimuth 0, level): +y to the right, +z up (smaller
    // pixel row), x along the line of sight.
    let d = at([0.0, 0.0], [0.0, 0.1, 0.0]);
    assert!(d[0] > 1.0 && d[1].abs() < 1e-9, "{d:?}");
    let d = at([0.0, 0.0], [0.0, 0.0, 0.1]);
    assert!(d[1] < -1.0 && d[0].abs() < 1e-9, "{d:?}");
    let d = at([0.0, 0.0], [0.1, 0.0, 0.0]);
    assert!(d[0].abs() < 1e-9 && d[1].abs() < 1e-9, "{d:?}");
    // From +y (azimuth 90): +x to the left. From above (elevation 90): z
    // along the line of sight.
    let d = at([90.0, 0.0], [0.1, 0.0, 0.0]);
    assert!(d[0] < -1.0, "{d:?}");
    let d = at([0.0, 90.0], [0.0, 0.0, 0.1]);
    assert!(d[0].abs() < 1e-9 && d[1].abs() < 1e-9, "{d:?}");
}

#[test]
fn simulate_animate_writes_animation_gif_into_the_run_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let result = puma_mpc(&[
        "simulate",
        "--ref",
        repo("data/steps.csv").to_str().unwrap(),
        "--duration",
        "1",
        "--out",
        out.to_str().unwrap(),
        "--animate",
    ]);
    assert!(result.status.success(), "{result:?}");
    let (w, h, frames, _) = decode(&out.join("animation.gif"));
    assert_eq!((w, h), (800, 600));
    // 1 s (101 samples at h = 10 ms) at 25 fps.
    assert!(
        (frames.len() as f64 - 25.0).abs() <= 1.0,
        "{}",
        frames.len()
    );
}

#[test]
fn run_hw_animate_writes_animation_gif_for_a_completed_run() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("hw");
    let result = puma_mpc(&[
        "run-hw",
        "--robot",
        "sim://",
        "--ref",
        repo("data/steps.csv").to_str().unwrap(),
        "--duration",
        "0.6",
        "--out",
        out.to_str().unwrap(),
        "--animate",
    ]);
    assert!(result.status.success(), "{result:?}");
    let (w, h, frames, _) = decode(&out.join("animation.gif"));
    assert_eq!((w, h), (800, 600));
    assert!((frames.len() as f64 - 15.0).abs() < 1.0, "{}", frames.len());
}

fn assert_refused(dir: &Path, extra: &[&str], expect: &str) {
    let out = dir.parent().unwrap().join("out.gif");
    let before = listing(dir.parent().unwrap());
    let run_before = dir.is_dir().then(|| listing(dir));
    let mut args = vec![
        "animate",
        dir.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let result = puma_mpc(&args);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(2), "{extra:?}: {stderr}");
    assert_eq!(stderr.lines().count(), 1, "{extra:?}: {stderr}");
    assert!(stderr.contains(expect), "{extra:?}: {stderr}");
    assert!(!out.exists(), "{extra:?}: wrote {}", out.display());
    assert_eq!(listing(dir.parent().unwrap()), before, "{extra:?}");
    if let Some(run_before) = run_before {
        assert_eq!(listing(dir), run_before, "{extra:?}");
    }
}

#[test]
fn bad_run_directories_and_options_are_one_line_errors_with_exit_2_that_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    assert_refused(&tmp.path().join("nope"), &[], "no such directory");

    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    assert_refused(&empty, &[], "not a run directory (no config.toml)");

    let no_traj = tmp.path().join("no_traj");
    std::fs::create_dir(&no_traj).unwrap();
    std::fs::write(no_traj.join("config.toml"), "").unwrap();
    assert_refused(&no_traj, &[], "no trajectory.csv");

    let bad_csv = tmp.path().join("bad_csv");
    write_run(&bad_csv, "", 1.0);
    let text = std::fs::read_to_string(bad_csv.join("trajectory.csv")).unwrap();
    std::fs::write(
        bad_csv.join("trajectory.csv"),
        text.replacen(",q3,", ",qx,", 1),
    )
    .unwrap();
    assert_refused(&bad_csv, &[], "column `q3`: missing column");

    let nan = tmp.path().join("nan");
    write_run(&nan, "", 1.0);
    let text = std::fs::read_to_string(nan.join("trajectory.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut fields: Vec<&str> = lines[5].split(',').collect();
    fields[1] = "NaN";
    lines[5] = fields.join(",");
    std::fs::write(nan.join("trajectory.csv"), lines.join("\n")).unwrap();
    assert_refused(
        &nan,
        &[],
        "trajectory.csv:6: column `qref1`: not a finite number",
    );

    let backwards = tmp.path().join("backwards");
    write_run(&backwards, "", 1.0);
    let text = std::fs::read_to_string(backwards.join("trajectory.csv")).unwrap();
    std::fs::write(
        backwards.join("trajectory.csv"),
        text.replacen("\n0.03,", "\n0.01,", 1),
    )
    .unwrap();
    assert_refused(&backwards, &[], "trajectory.csv:5: column `t`: not after");

    let bad_config = tmp.path().join("bad_config");
    write_run(&bad_config, "[run]\nh = 0.01\nbogus = 3\n", 1.0);
    assert_refused(&bad_config, &[], "config.toml:3:");

    let missing_urdf = tmp.path().join("missing_urdf");
    write_run(
        &missing_urdf,
        "[robot]\nurdf = \"/nonexistent/arm.urdf\"\n",
        1.0,
    );
    assert_refused(&missing_urdf, &[], "arm.urdf");

    let good = tmp.path().join("good");
    write_run(&good, "", 2.0);
    for (flags, expect) in [
        (
            &["--from", "1.5", "--to", "1.0"][..],
            "--from 1.5 must be before --to 1",
        ),
        (
            &["--from", "1", "--to", "1"],
            "--from 1 must be before --to 1",
        ),
        (&["--from", "2.5"], "must be before --to 2"),
        (&["--from", "x"], "--from: `x` is not a finite number"),
        (
            &["--size", "10x10"],
            "--size 10x10: each side must be within",
        ),
        (&["--size", "800"], "--size: `800`: expected WIDTHxHEIGHT"),
        (
            &["--size", "-8x600"],
            "--size: `-8x600`: expected WIDTHxHEIGHT",
        ),
        (&["--view", "0,100"], "the elevation within [-90, 90]"),
        (&["--view", "north"], "--view: `north`: expected AZ,EL"),
        (&["--view", "0,inf"], "--view: `0,inf`: expected AZ,EL"),
        (&["--fps", "0"], "--fps 0: must be above 0 and at most 50"),
        (&["--fps", "60"], "--fps 60: must be above 0 and at most 50"),
        (&["--fps", "fast"], "--fps: `fast` is not a finite number"),
        (&["--speed", "-1"], "--speed -1: must be above 0"),
        (&["--speed", "0.0001"], "frames is more than 20000"),
    ] {
        assert_refused(&good, flags, expect);
    }
}

#[test]
fn the_default_output_is_animation_gif_in_the_run_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    write_run(&dir, &ur5_config(), 1.0);
    let result = puma_mpc(&["animate", dir.to_str().unwrap(), "--size", "240x200"]);
    assert!(result.status.success(), "{result:?}");
    let (w, h, frames, _) = decode(&dir.join("animation.gif"));
    assert_eq!((w, h, frames.len()), (240, 200, 25));
    // No temporary file left beside it.
    assert_eq!(
        listing(&dir),
        ["animation.gif", "config.toml", "trajectory.csv"]
    );
}
