//! `dac render` end to end: a tiny cheetah-run run trained through the CLI
//! is played and written as a GIF that the `gif` decoder reads back with
//! the right size, frame count and frame time; bad arguments and a missing
//! GL library or ffmpeg are clear errors (exit code 1, not a crash).

mod common;

use std::fs::{self, File};
use std::path::{Path, PathBuf};

use common::*;

/// Trains a tiny cheetah-run run (300 steps, 16x16 networks) into `dir`.
fn tiny_cheetah(dir: &Path) {
    ok(dac()
        .args(["train", "--task", "cheetah-run", "--steps", "300"])
        .args(TINY[2..].iter())
        .args(["--initial-steps", "100", "--eval-every", "300", "--plain"])
        .arg("--run-dir")
        .arg(dir)
        .output()
        .unwrap());
}

struct Decoded {
    size: (u16, u16),
    delays: Vec<u16>,
    /// Each frame composited over the previous ones, RGBA.
    frames: Vec<Vec<u8>>,
}

fn decode(path: &Path) -> Decoded {
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut d = options.read_info(File::open(path).unwrap()).unwrap();
    let (w, h) = (d.width(), d.height());
    let mut canvas = vec![0u8; w as usize * h as usize * 4];
    let (mut delays, mut frames) = (Vec::new(), Vec::new());
    while let Some(f) = d.read_next_frame().unwrap() {
        assert_eq!((f.left, f.top, f.width, f.height), (0, 0, w, h));
        for (px, c) in f.buffer.chunks_exact(4).zip(canvas.chunks_exact_mut(4)) {
            if px[3] != 0 {
                c.copy_from_slice(px);
            }
        }
        delays.push(f.delay);
        frames.push(canvas.clone());
    }
    Decoded {
        size: (w, h),
        delays,
        frames,
    }
}

// One scenario: one trained run rendered four ways (EGL, whole episodes, OSMesa, fallback).
#[test]
fn a_gif_of_a_trained_run_round_trips_through_the_decoder() {
    let tmp = scratch("render-gif");
    let run = tmp.join("run");
    tiny_cheetah(&run);
    let gif_path = tmp.join("out/a.gif");
    let text = ok(dac()
        .arg("render")
        .arg(&run)
        .args([
            "--max-steps",
            "6",
            "--width",
            "64",
            "--height",
            "48",
            "--out",
        ])
        .arg(&gif_path)
        .output()
        .unwrap());
    assert!(text.contains("7 frames of 64x48, 0.020 s each"), "{text}");
    let g = decode(&gif_path);
    assert_eq!(g.size, (64, 48));
    // The first observation, then one frame per agent step.
    assert_eq!(g.frames.len(), 7);
    // cheetah-run: 0.01 s control step x action repeat 2 = 2 centiseconds.
    assert!(g.delays.iter().all(|&d| d == 2), "{:?}", g.delays);
    for f in &g.frames {
        let colours: std::collections::HashSet<&[u8]> = f.chunks_exact(4).collect();
        assert!(colours.len() > 50, "a frame has {} colours", colours.len());
    }
    // The cheetah moves (and the step counter changes): frames differ.
    assert!(g.frames.windows(2).all(|w| w[0] != w[1]));
    // Deterministic: the same command writes the same bytes.
    let again = tmp.join("again.gif");
    ok(dac()
        .arg("render")
        .arg(&run)
        .args([
            "--max-steps",
            "6",
            "--width",
            "64",
            "--height",
            "48",
            "--out",
        ])
        .arg(&again)
        .output()
        .unwrap());
    assert!(fs::read(&gif_path).unwrap() == fs::read(&again).unwrap());
    assert!(!tmp.join("out/a.gif.partial").exists());

    // Whole episodes: 1000 control steps / repeat 2 = 500 agent steps + the
    // first frame, per episode; the default output is RUN_DIR/episode.gif.
    let text = ok(dac()
        .arg("render")
        .arg(&run)
        .args(["--episodes", "2", "--width", "16", "--height", "12"])
        .args(["--camera", "back"])
        .output()
        .unwrap());
    assert!(text.contains("1002 frames"), "{text}");
    let g = decode(&run.join("episode.gif"));
    assert_eq!((g.size, g.frames.len()), ((16, 12), 1002));

    // OSMesa renders too (the fallback backend).
    let osmesa = tmp.join("osmesa.gif");
    ok(dac()
        .env("DAC_GL", "osmesa")
        .arg("render")
        .arg(&run)
        .args([
            "--max-steps",
            "2",
            "--width",
            "32",
            "--height",
            "24",
            "--out",
        ])
        .arg(&osmesa)
        .output()
        .unwrap());
    assert_eq!(decode(&osmesa).frames.len(), 3);
    // And it is the fallback when EGL cannot be loaded.
    let fallback = tmp.join("fallback.gif");
    ok(dac()
        .env("DAC_EGL_LIB", "libEGL-not-installed.so.1")
        .arg("render")
        .arg(&run)
        .args([
            "--max-steps",
            "2",
            "--width",
            "32",
            "--height",
            "24",
            "--out",
        ])
        .arg(&fallback)
        .output()
        .unwrap());
    assert_eq!(decode(&fallback).frames.len(), 3);
    fs::remove_dir_all(&tmp).unwrap();
}

fn render_fails(run: &Path, args: &[&str], env: &[(&str, &str)]) -> String {
    let mut cmd = dac();
    cmd.arg("render").arg(run).args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    fails(cmd.output().unwrap())
}

#[test]
fn bad_arguments_missing_libraries_and_ffmpeg_are_clear_errors() {
    let tmp = scratch("render-errors");
    let run = tmp.join("run");
    tiny_cheetah(&run);
    fn with<'a>(extra: &[&'a str]) -> Vec<&'a str> {
        let small = ["--max-steps", "1", "--width", "16", "--height", "12"];
        small.iter().copied().chain(extra.iter().copied()).collect()
    }
    let e = render_fails(&run, &with(&["--out", "x.avi"]), &[]);
    assert!(e.contains("allowed: a .gif or .mp4 file"), "{e}");
    let e = render_fails(&run, &with(&["--camera", "top"]), &[]);
    assert!(e.contains("0 (side)") && e.contains("1 (back)"), "{e}");
    let e = render_fails(&run, &["--width", "0"], &[]);
    assert!(e.contains("width = 0 is out of range"), "{e}");
    let e = render_fails(&run, &with(&[]), &[("DAC_GL", "vulkan")]);
    assert!(e.contains("allowed: egl, osmesa"), "{e}");
    let e = render_fails(
        &run,
        &with(&[]),
        &[
            ("DAC_GL", "egl"),
            ("DAC_EGL_LIB", "/nonexistent/libEGL.so.1"),
        ],
    );
    assert!(
        e.contains("/nonexistent/libEGL.so.1")
            && e.contains("apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri"),
        "{e}"
    );
    let e = render_fails(
        &run,
        &with(&[]),
        &[
            ("DAC_EGL_LIB", "nope.so"),
            ("DAC_OSMESA_LIB", "nope-either.so"),
        ],
    );
    assert!(e.contains("libegl1") && e.contains("libosmesa6"), "{e}");
    // MP4 without ffmpeg on the PATH.
    let empty = tmp.join("empty-path");
    fs::create_dir_all(&empty).unwrap();
    let mp4 = tmp.join("a.mp4");
    let e = render_fails(
        &run,
        &with(&["--out", mp4.to_str().unwrap()]),
        &[("PATH", empty.to_str().unwrap())],
    );
    assert!(e.contains("needs ffmpeg on the PATH"), "{e}");
    assert!(!mp4.exists() && !tmp.join("a.mp4.partial").exists());
    // A pendulum run has no MuJoCo model to draw.
    let pend = tmp.join("pend");
    ok(dac()
        .arg("train")
        .args(TINY)
        .args(["--steps", "300", "--plain", "--run-dir"])
        .arg(&pend)
        .output()
        .unwrap());
    let e = render_fails(&pend, &with(&[]), &[]);
    assert!(e.contains("pure-Rust pendulum"), "{e}");
    fs::remove_dir_all(&tmp).unwrap();
}

/// With ffmpeg installed, an MP4 is written (an ISO media file: `ftyp`)
/// that decodes to the episode's frames at its frame rate.
#[test]
fn an_mp4_is_written_when_ffmpeg_is_on_the_path() {
    let found: Option<PathBuf> = std::env::var_os("PATH").and_then(|p| {
        std::env::split_paths(&p)
            .map(|d| d.join("ffmpeg"))
            .find(|f| f.is_file())
    });
    if found.is_none() {
        eprintln!("ffmpeg is not installed: the MP4 path is checked only for its error");
        return;
    }
    let tmp = scratch("render-mp4");
    let run = tmp.join("run");
    tiny_cheetah(&run);
    let mp4 = tmp.join("a.mp4");
    ok(dac()
        .arg("render")
        .arg(&run)
        .args([
            "--max-steps",
            "4",
            "--width",
            "33",
            "--height",
            "25",
            "--out",
        ])
        .arg(&mp4)
        .output()
        .unwrap());
    let bytes = fs::read(&mp4).unwrap();
    assert_eq!(&bytes[4..8], b"ftyp");
    // Decoded back (ffprobe ships with ffmpeg): the first observation and
    // 4 steps, the odd size padded to even for yuv420p, one frame per
    // control step x action repeat (0.01 s x 2 on cheetah: 50 per second).
    let probe = std::process::Command::new(found.unwrap().with_file_name("ffprobe"))
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args([
            "-show_entries",
            "stream=nb_read_frames,width,height,r_frame_rate",
        ])
        .args(["-of", "default=nw=1"])
        .arg(&mp4)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&probe.stdout);
    for line in [
        "nb_read_frames=5",
        "width=34",
        "height=26",
        "r_frame_rate=50/1",
    ] {
        assert!(
            text.lines().any(|l| l == line),
            "no {line} in ffprobe's\n{text}"
        );
    }
    fs::remove_dir_all(&tmp).unwrap();
}

/// `dac train --video-every N` writes an evaluation episode every N agent
/// steps into `videos/`, each the video `dac render` makes of the agent at
/// that step (the last one byte for byte that of the saved agent), and the
/// training is the same run as without videos.
#[test]
fn video_every_records_the_agent_without_changing_the_run() {
    let tmp = scratch("render-video-every");
    let train = |name: &str, extra: &[&str]| {
        let dir = tmp.join(name);
        ok(dac()
            .args(["train", "--task", "cheetah-run", "--steps", "300"])
            .args(TINY[2..].iter())
            .args(["--initial-steps", "100", "--eval-every", "300", "--plain"])
            .args(["--threads", "1"])
            .args(extra)
            .arg("--run-dir")
            .arg(&dir)
            .output()
            .unwrap());
        dir
    };
    let with = train("with", &["--video-every", "150"]);
    let without = train("without", &[]);
    let mut videos: Vec<String> = fs::read_dir(with.join("videos"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    videos.sort();
    assert_eq!(videos, ["step00000150.gif", "step00000300.gif"]);
    assert!(!without.join("videos").exists());
    for f in ["eval.csv", "episodes.csv", "metrics.jsonl"] {
        assert!(
            fs::read(with.join(f)).unwrap() == fs::read(without.join(f)).unwrap(),
            "{f} differs with videos"
        );
    }
    assert!(
        agent_tensors(&with) == agent_tensors(&without),
        "the agents differ"
    );
    // A whole episode (500 agent steps at action repeat 2, plus the first
    // observation) at 160x120.
    let first = decode(&with.join("videos/step00000150.gif"));
    assert_eq!((first.size, first.frames.len()), ((160, 120), 501));
    // The step-300 video is `dac render` of the saved agent on the
    // evaluation seed (the run's seed + 1).
    let rendered = tmp.join("rendered.gif");
    ok(dac()
        .arg("render")
        .arg(&with)
        .args(["--width", "160", "--height", "120", "--seed", "1", "--out"])
        .arg(&rendered)
        .output()
        .unwrap());
    assert!(
        fs::read(&rendered).unwrap() == fs::read(with.join("videos/step00000300.gif")).unwrap(),
        "the last video is not the saved agent's episode"
    );
    // The pure-Rust pendulum has no renderer: refused before training.
    let e = fails(
        dac()
            .args([
                "train",
                "--task",
                "pendulum",
                "--video-every",
                "10",
                "--steps",
                "20",
            ])
            .args(["--initial-steps", "10", "--plain"])
            .arg("--run-dir")
            .arg(tmp.join("pendulum"))
            .output()
            .unwrap(),
    );
    assert!(e.contains("video_every"), "{e}");
    assert!(!tmp.join("pendulum").exists());
    fs::remove_dir_all(&tmp).unwrap();
}
