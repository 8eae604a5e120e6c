//! `dac render`: plays a run's evaluation policy (deterministic, as `dac
//! eval`) on its DMC task and writes the episodes as an animated GIF, or an
//! MP4 through `ffmpeg`, with the step and the running return drawn in the
//! top-left corner.
//!
//! One frame per agent step (after the action repeat), plus the first
//! observation of each episode; a frame lasts the task's control timestep
//! times the run's action repeat (cheetah-run: 0.01 s x 2). GIF delays are
//! whole centiseconds, so that time is rounded (at least 1 cs). Rendering
//! is MuJoCo's own, headless ([`dac_env::render`]).

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

use anyhow::{Context, Result, anyhow, bail};
use dac_core::{ActionRepeat, Env, EnvError};
use dac_env::render::{Camera, Renderer};
use dac_env::{DmcEnv, RewardVariant};

use crate::config::RunConfig;

use dac_core::Agent;

/// The environment played: the run's task with its reward variant and
/// action repeat, the simulation reachable for the renderer.
type RenderEnv = ActionRepeat<RewardVariant<DmcEnv>>;

/// What `dac render` draws and where it writes it.
#[derive(Clone, Debug)]
pub(crate) struct RenderOptions {
    /// Agent file to play (default: the run's agent, else its checkpoint).
    pub checkpoint: Option<PathBuf>,
    /// Episodes to play, one after the other in the video.
    pub episodes: usize,
    /// Camera: a name or id of the model's cameras, or `free` / `-1`
    /// (default: camera 0, the first in the model file).
    pub camera: Option<String>,
    /// Frame width in pixels.
    pub width: usize,
    /// Frame height in pixels.
    pub height: usize,
    /// Output file, `.gif` or `.mp4` (default: `RUN_DIR/episode.gif`).
    pub out: Option<PathBuf>,
    /// Seed of the first episode's initial state (episode `i` uses `seed + i`).
    pub seed: u64,
    /// Stop each episode after this many agent steps (default: its end).
    pub max_steps: Option<usize>,
}

/// What was written.
#[derive(Clone, Debug)]
pub(crate) struct Rendered {
    /// The video file.
    pub path: PathBuf,
    /// Frames written.
    pub frames: usize,
    /// Each episode's return (up to `max_steps`).
    pub returns: Vec<f64>,
    /// Seconds of simulated time per frame.
    pub frame_seconds: f64,
}

/// The video formats `--out` accepts, by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Format {
    Gif,
    Mp4,
}

fn format_of(path: &Path) -> Result<Format> {
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("gif") => Ok(Format::Gif),
        Some(e) if e.eq_ignore_ascii_case("mp4") => Ok(Format::Mp4),
        other => bail!(
            "--out {}: unknown video format {:?}; allowed: a .gif or .mp4 file",
            path.display(),
            other.unwrap_or("")
        ),
    }
}

/// `ffmpeg` on the `PATH`, if any.
fn find_ffmpeg() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join("ffmpeg"))
        .find(|p| p.is_file())
}

/// A video being written: frames go to a temporary file renamed over the
/// target once complete, so a failed render leaves no truncated video.
enum Sink {
    Gif(Box<GifSink>),
    Mp4 { child: Child, stdin: ChildStdin },
}

impl Sink {
    fn open(format: Format, tmp: &Path, w: usize, h: usize, frame_seconds: f64) -> Result<Sink> {
        match format {
            Format::Gif => {
                let file = BufWriter::new(
                    File::create(tmp).with_context(|| format!("creating {}", tmp.display()))?,
                );
                let delay = (frame_seconds * 100.0).round().clamp(1.0, u16::MAX as f64) as u16;
                Ok(Sink::Gif(Box::new(GifSink {
                    file: Some(file),
                    encoder: None,
                    quantizer: None,
                    delay,
                    size: (w as u16, h as u16),
                    previous: Vec::new(),
                    rgba: Vec::with_capacity(w * h * 4),
                })))
            }
            Format::Mp4 => {
                let ffmpeg = find_ffmpeg().ok_or_else(|| {
                    anyhow!(
                        "writing an MP4 needs ffmpeg on the PATH (apt-get install -y ffmpeg); \
                         or write a GIF (--out FILE.gif), which needs nothing else"
                    )
                })?;
                let mut child = Command::new(&ffmpeg)
                    .args(["-hide_banner", "-loglevel", "error", "-y"])
                    .args(["-f", "rawvideo", "-pix_fmt", "rgb24"])
                    .args(["-s", &format!("{w}x{h}")])
                    .args(["-framerate", &format!("{}", 1.0 / frame_seconds)])
                    .args(["-i", "-"])
                    // H.264 in yuv420p wants even sizes.
                    .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"])
                    .args(["-pix_fmt", "yuv420p", "-f", "mp4"])
                    .arg(tmp)
                    .stdin(Stdio::piped())
                    .stdout(Stdio::null())
                    .spawn()
                    .with_context(|| format!("starting {}", ffmpeg.display()))?;
                let stdin = child.stdin.take().expect("stdin is piped");
                Ok(Sink::Mp4 { child, stdin })
            }
        }
    }

    fn push(&mut self, rgb: &[u8], w: usize, h: usize) -> Result<()> {
        match self {
            Sink::Gif(g) => {
                debug_assert_eq!(rgb.len(), w * h * 3);
                g.push(rgb)
            }
            Sink::Mp4 { stdin, .. } => stdin
                .write_all(rgb)
                .context("piping a frame to ffmpeg (did it stop? see its message above)"),
        }
    }

    fn finish(self) -> Result<()> {
        match self {
            Sink::Gif(g) => {
                let encoder = g.encoder.ok_or_else(|| anyhow!("no frame was rendered"))?;
                let mut file = encoder
                    .into_inner()
                    .map_err(|e| anyhow!("finishing the GIF: {e}"))?;
                file.flush().context("writing the GIF")
            }
            Sink::Mp4 { mut child, stdin } => {
                drop(stdin);
                let status = child.wait().context("waiting for ffmpeg")?;
                if !status.success() {
                    bail!("ffmpeg failed ({status}); its message is above");
                }
                Ok(())
            }
        }
    }
}

/// The simulation inside the played environment.
fn sim(env: &mut RenderEnv) -> &mut dac_env::Sim {
    env.inner_mut().inner_mut().sim_mut()
}

/// The palette index GIF frames use for "unchanged since the last frame".
const KEEP: u8 = 255;

/// An animated GIF with one global palette (NeuQuant, fitted to the first
/// frame: the scene's colours hardly change within an episode) in which a
/// pixel whose palette index is unchanged is written as transparent, so the
/// previous frame shows through. The sky and most of the floor then cost
/// almost nothing: 40 cheetah-run steps at 160x120 took 86 kB, against
/// 440 kB with a NeuQuant palette per frame.
struct GifSink {
    file: Option<BufWriter<File>>,
    encoder: Option<gif::Encoder<BufWriter<File>>>,
    quantizer: Option<color_quant::NeuQuant>,
    delay: u16,
    size: (u16, u16),
    previous: Vec<u8>,
    rgba: Vec<u8>,
}

impl GifSink {
    fn push(&mut self, rgb: &[u8]) -> Result<()> {
        self.rgba.clear();
        for p in rgb.chunks_exact(3) {
            self.rgba.extend_from_slice(&[p[0], p[1], p[2], 255]);
        }
        if self.quantizer.is_none() {
            // Sample every 10th pixel (gif's default speed); 255 colours,
            // index 255 is the transparent "keep".
            let nq = color_quant::NeuQuant::new(10, KEEP as usize, &self.rgba);
            let mut palette = nq.color_map_rgb();
            palette.extend_from_slice(&[0, 0, 0]);
            let file = self.file.take().expect("the file is taken once");
            let mut encoder = gif::Encoder::new(file, self.size.0, self.size.1, &palette)
                .map_err(|e| anyhow!("starting the GIF: {e}"))?;
            encoder
                .set_repeat(gif::Repeat::Infinite)
                .map_err(|e| anyhow!("writing the GIF: {e}"))?;
            self.encoder = Some(encoder);
            self.quantizer = Some(nq);
        }
        let nq = self.quantizer.as_ref().expect("made above");
        let indices: Vec<u8> = self
            .rgba
            .chunks_exact(4)
            .map(|p| nq.index_of(p) as u8)
            .collect();
        let first = self.previous.is_empty();
        let pixels: Vec<u8> = if first {
            indices.clone()
        } else {
            indices
                .iter()
                .zip(&self.previous)
                .map(|(&i, &was)| if i == was { KEEP } else { i })
                .collect()
        };
        let mut frame = gif::Frame::from_indexed_pixels(
            self.size.0,
            self.size.1,
            pixels,
            (!first).then_some(KEEP),
        );
        frame.delay = self.delay;
        frame.dispose = gif::DisposalMethod::Keep;
        self.encoder
            .as_mut()
            .expect("made above")
            .write_frame(&frame)
            .map_err(|e| anyhow!("writing a GIF frame: {e}"))?;
        self.previous = indices;
        Ok(())
    }
}

/// Plays the saved agent of run directory `dir` and writes the video.
pub(crate) fn render_run(dir: &Path, o: &RenderOptions) -> Result<Rendered> {
    let (config, state, file) = crate::run::evaluate::saved_agent(dir, o.checkpoint.as_deref())?;
    let out = o.out.clone().unwrap_or_else(|| dir.join("episode.gif"));
    let mut agent = None;
    render_with(&config, o, &out, |obs_dim, action_dim| {
        let mut a = crate::build::make_agent(&config, obs_dim, action_dim)?;
        crate::run::evaluate::import_agent(&mut a, &state, &file, &config.task)?;
        Ok(&mut **agent.insert(a))
    })
}

/// Plays `agent` (a run's agent, for example the one a training run is
/// training: acting uses its own tape and no random numbers, so the
/// training is untouched) on `config`'s task and writes the video to `out`.
pub(crate) fn render_agent(
    config: &RunConfig,
    agent: &mut dyn Agent,
    o: &RenderOptions,
    out: &Path,
) -> Result<Rendered> {
    render_with(config, o, out, |_, _| Ok(agent))
}

/// Checks, before a run starts, that `config`'s task can be rendered (a
/// MuJoCo task, and the GL libraries load), so that `--video-every` fails
/// at once and not after hours of training.
pub(crate) fn check_renderable(config: &RunConfig) -> Result<()> {
    let mut env = render_env(config, 0)?.0;
    Renderer::new(sim(&mut env), 8, 8)?;
    Ok(())
}

/// The run's task with its reward variant and action repeat, and the
/// seconds of simulated time per agent step.
fn render_env(config: &RunConfig, seed: u64) -> Result<(RenderEnv, f64)> {
    if config.task == "pendulum" {
        bail!(
            "dac render draws MuJoCo tasks; this run's task is the pure-Rust pendulum, \
             which has no renderer (DMC's pendulum-swingup has one)"
        );
    }
    if !crate::registry::current().is_dmc(&config.task) {
        bail!(
            "dac render draws MuJoCo tasks; this run's task {:?} is an environment of the \
             program's own registry, which has no renderer",
            config.task
        );
    }
    let spec = dac_env::parse_task(&config.task).map_err(|e| anyhow!("{e}"))?;
    let dmc =
        dac_env::make_dmc(spec.base, seed).map_err(|e| {
            match crate::registry::missing_common() {
                Some(why) => anyhow!("{why}"),
                None => anyhow!("{e}"),
            }
        })?;
    let control_dt = dmc.sim().timestep() * dmc.info().n_sub_steps as f64;
    let env = ActionRepeat::new(
        RewardVariant::new(dmc, spec.variant, seed),
        config.action_repeat,
    )
    .map_err(|e| anyhow!("{e}"))?;
    Ok((env, control_dt * config.action_repeat as f64))
}

/// Where the episodes are written before they are complete: `out` with
/// `.partial` appended, in `out`'s folder (created if missing).
fn partial_file(out: &Path) -> Result<PathBuf> {
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    let mut tmp = out.to_path_buf().into_os_string();
    tmp.push(".partial");
    Ok(PathBuf::from(tmp))
}

impl RenderOptions {
    /// Refuses zero episodes or zero steps.
    fn check_counts(&self) -> Result<()> {
        if self.episodes == 0 {
            bail!("--episodes 0: at least one episode is needed");
        }
        if self.max_steps == Some(0) {
            bail!("--max-steps 0: at least one step is needed");
        }
        Ok(())
    }
}

/// The episodes of [`RenderOptions`] with the agent `agent_for(obs_dim,
/// action_dim)` gives, written to `out`.
fn render_with<'a>(
    config: &RunConfig,
    o: &RenderOptions,
    out: &Path,
    agent_for: impl FnOnce(usize, usize) -> Result<&'a mut dyn Agent>,
) -> Result<Rendered> {
    o.check_counts()?;
    let out = out.to_path_buf();
    let format = format_of(&out)?;
    let (mut env, frame_seconds) = render_env(config, o.seed)?;
    let (obs_dim, action_spec) = (env.observation_spec().dim, env.action_spec());
    let agent = agent_for(obs_dim, action_spec.dim())?;

    let mut renderer = Renderer::new(sim(&mut env), o.width, o.height)?;
    let camera = match &o.camera {
        Some(c) => Camera::parse(sim(&mut env), c).map_err(|e| anyhow!("--camera: {e}"))?,
        None => Camera::Fixed(0),
    };
    let tmp = partial_file(&out)?;
    let mut sink = Sink::open(format, &tmp, o.width, o.height, frame_seconds)?;

    let mut rgb = vec![0u8; o.width * o.height * 3];
    let (mut obs, mut unit, mut action) = (
        vec![0.0f32; obs_dim],
        vec![0.0f32; action_spec.dim()],
        vec![0.0f32; action_spec.dim()],
    );
    let (mut frames, mut returns) = (0, Vec::with_capacity(o.episodes));
    let mut draw =
        |env: &mut RenderEnv, sink: &mut Sink, episode: usize, step: usize, total: f64| {
            let mut label = format!("step {step}\nreturn {total:.1}");
            if o.episodes > 1 {
                label = format!("episode {}/{}\n{label}", episode + 1, o.episodes);
            }
            renderer.render_with_text(sim(env), camera.clone(), &label, &mut rgb)?;
            frames += 1;
            sink.push(&rgb, o.width, o.height)
        };
    let result = (|| -> Result<()> {
        for episode in 0..o.episodes {
            env.reset(Some(o.seed.wrapping_add(episode as u64)), &mut obs)
                .map_err(|e| anyhow!("{e}"))?;
            let (mut step, mut total) = (0usize, 0.0f64);
            draw(&mut env, &mut sink, episode, step, total)?;
            while o.max_steps.is_none_or(|m| step < m) {
                agent.act(&obs, &mut unit);
                action_spec.rescale_from_unit(&unit, &mut action);
                let outcome = match env.step(&action, &mut obs) {
                    Ok(x) => x,
                    Err(EnvError::Diverged { reason }) => {
                        bail!("episode {episode} diverged at step {step}: {reason}")
                    }
                    Err(e) => return Err(anyhow!("{e}")),
                };
                total += outcome.reward;
                step += 1;
                draw(&mut env, &mut sink, episode, step, total)?;
                if outcome.done() {
                    break;
                }
            }
            returns.push(total);
        }
        Ok(())
    })();
    let finished = result.and_then(|()| sink.finish());
    if let Err(e) = finished {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    fs::rename(&tmp, &out)
        .with_context(|| format!("renaming {} to {}", tmp.display(), out.display()))?;
    Ok(Rendered {
        path: out,
        frames,
        returns,
        frame_seconds,
    })
}
