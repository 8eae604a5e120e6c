//! Headless rendering of a [`Sim`] with MuJoCo's own renderer (`mjv_*` to
//! build the scene, `mjr_*` to draw it with OpenGL into an offscreen buffer).
//!
//! ```no_run
//! use dac_env::render::{Camera, Renderer};
//! let mut env = dac_env::make_dmc("cheetah-run", 0).unwrap();
//! let mut renderer = Renderer::new(env.sim(), 160, 120).unwrap();
//! let mut rgb = vec![0u8; 160 * 120 * 3];
//! renderer.render(env.sim_mut(), Camera::Fixed(0), &mut rgb).unwrap();
//! ```
//!
//! The OpenGL context comes from [`crate::gl`] (EGL, else OSMesa, loaded at
//! run time; `DAC_GL` picks one). A [`Renderer`] owns its context and its
//! MuJoCo scene; it is tied to the thread that made it (GL contexts are).
//!
//! Cameras: DMC's model files name their cameras; camera 0, the first in
//! the file, is each domain's default (e.g. cheetah's and walker's `side`,
//! tracking the body's centre of mass; cartpole's `fixed`); see
//! `docs/environments.md` for the list. [`Camera::Free`] is MuJoCo's free
//! camera (`visual/global`), as dm_control's `camera_id=-1`.

use std::ffi::CString;
use std::marker::PhantomData;
use std::sync::Mutex;

use thiserror::Error;

use crate::ffi::{self, bindings as mj, render as mr};
use crate::gl;
use crate::sim::Sim;

/// Largest width or height accepted.
pub const MAX_SIZE: usize = 4096;

/// Most geoms one scene holds (dm_control's default).
const MAX_GEOM: i32 = 10_000;

/// Serialises `mjr_makeContext`: its first call binds MuJoCo's process-wide
/// GL function pointers.
static MAKE_CONTEXT: Mutex<()> = Mutex::new(());

/// Errors from rendering.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RenderError {
    /// No OpenGL (library missing, context creation failed); the message
    /// names the package to install.
    #[error("{0}")]
    Gl(String),
    /// A bad argument (size, camera, buffer); the message names it.
    #[error("{0}")]
    Invalid(String),
    /// MuJoCo raised an error while rendering.
    #[error("MuJoCo error while rendering: {0}")]
    Mujoco(String),
}

/// Which camera to render from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Camera {
    /// MuJoCo's free camera, placed by the model's `visual/global` settings.
    Free,
    /// A camera of the model, by id (0 = the first in the file).
    Fixed(usize),
}

impl Camera {
    /// Parses `free`, `-1`, a camera id or a camera name of `sim`'s model.
    /// The error lists the model's cameras.
    pub fn parse(sim: &Sim, text: &str) -> Result<Camera, RenderError> {
        let names = sim.camera_names();
        let camera = if text == "free" || text == "-1" {
            Some(Camera::Free)
        } else if let Ok(id) = text.parse::<usize>() {
            (id < names.len()).then_some(Camera::Fixed(id))
        } else {
            names.iter().position(|n| n == text).map(Camera::Fixed)
        };
        camera.ok_or_else(|| {
            let list: Vec<String> = names
                .iter()
                .enumerate()
                .map(|(i, n)| format!("{i} ({n})"))
                .collect();
            RenderError::Invalid(format!(
                "camera {text:?} is not in {}; allowed: free (or -1), {}",
                sim.name(),
                list.join(", ")
            ))
        })
    }
}

/// Renders frames of one model (sized `width` x `height`) headlessly.
pub struct Renderer {
    // Field order is drop order: the MuJoCo resources go before the context.
    resources: Resources,
    context: gl::Context,
    width: usize,
    height: usize,
    ncam: usize,
    /// `(nq, nbody, ngeom, ncam)` of the model the resources were made for.
    shape: [usize; 4],
    /// `mjr_readPixels`' output, bottom row first.
    raw: Vec<u8>,
    _not_send: PhantomData<*const ()>,
}

/// The MuJoCo side: scene, options and GL-resource context.
struct Resources {
    scene: Box<mr::MjvScene>,
    option: Box<mr::MjvOption>,
    context: Box<mr::MjrContext>,
}

impl Drop for Resources {
    fn drop(&mut self) {
        // SAFETY: both were made by mjv_makeScene / mjr_makeContext (or are
        // in their default state, which the free functions accept); the GL
        // context is still alive (dropped after this) and current on this
        // thread (the renderer is not Send and makes it current per call).
        unsafe {
            mr::mjr_freeContext(&mut *self.context);
            mr::mjv_freeScene(&mut *self.scene);
        }
    }
}

impl Drop for Renderer {
    fn drop(&mut self) {
        // MuJoCo frees GL objects of the current context: make it ours
        // (another renderer on this thread may have been current since).
        let _ = self.context.make_current();
    }
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Renderer({}x{})", self.width, self.height)
    }
}

fn check_size(field: &str, v: usize) -> Result<(), RenderError> {
    if (1..=MAX_SIZE).contains(&v) {
        Ok(())
    } else {
        Err(RenderError::Invalid(format!(
            "{field} = {v} is out of range; allowed: 1 to {MAX_SIZE} pixels"
        )))
    }
}

/// The sizes that tell one model from another (a renderer's scene and GL
/// resources fit one model).
fn shape(sim: &Sim) -> [usize; 4] {
    [sim.nq(), sim.nbody(), sim.ngeom(), sim.ncam()]
}

impl Renderer {
    /// Makes an OpenGL context and MuJoCo's rendering resources for `sim`'s
    /// model, with an offscreen buffer of `width` x `height` pixels.
    pub fn new(sim: &Sim, width: usize, height: usize) -> Result<Renderer, RenderError> {
        check_size("width", width)?;
        check_size("height", height)?;
        ffi::install_hooks().map_err(RenderError::Mujoco)?;
        let backend = gl::backend().map_err(RenderError::Gl)?;
        let context = gl::Context::new(backend).map_err(RenderError::Gl)?;
        let mut resources = Resources {
            scene: Box::new(mr::MjvScene([0; mr::MJV_SCENE_SIZE])),
            option: Box::new(mr::MjvOption([0; mr::MJV_OPTION_SIZE])),
            context: Box::new(mr::MjrContext([0; mr::MJR_CONTEXT_SIZE])),
        };
        let errors = ffi::thread_error_count();
        let fontscale = if height < 200 {
            mr::MJ_FONTSCALE_50
        } else {
            mr::MJ_FONTSCALE_100
        };
        {
            let _guard = MAKE_CONTEXT.lock().unwrap_or_else(|p| p.into_inner());
            // SAFETY: the storage is sized and aligned for the C structs
            // (asserted in ffi::render) and initialised by MuJoCo's default
            // functions before use. The offscreen buffer size is read from
            // the model, so a copy with this renderer's size is made and
            // freed once the GL resources exist (they do not refer to it).
            unsafe {
                mr::mjv_defaultScene(&mut *resources.scene);
                mr::mjv_defaultOption(&mut *resources.option);
                mr::mjr_defaultContext(&mut *resources.context);
                let copy = mr::mj_copyModel(std::ptr::null_mut(), sim.raw_model());
                if copy.is_null() {
                    return Err(RenderError::Mujoco("mj_copyModel failed".into()));
                }
                (*copy).vis.global.offwidth = width as i32;
                (*copy).vis.global.offheight = height as i32;
                mr::mjr_makeContext(copy, &mut *resources.context, fontscale);
                mj::mj_deleteModel(copy);
                mr::mjv_makeScene(sim.raw_model(), &mut *resources.scene, MAX_GEOM);
                mr::mjr_setBuffer(mr::MJ_FB_OFFSCREEN, &mut *resources.context);
            }
        }
        if ffi::thread_error_count() != errors {
            return Err(RenderError::Mujoco(ffi::last_error()));
        }
        let (w, h) = resources.context.offscreen_size();
        if (w as usize) < width || (h as usize) < height {
            return Err(RenderError::Gl(format!(
                "the offscreen buffer is {w}x{h}, smaller than the {width}x{height} asked for"
            )));
        }
        Ok(Renderer {
            resources,
            context,
            width,
            height,
            ncam: sim.ncam(),
            shape: shape(sim),
            raw: vec![0; width * height * 3],
            _not_send: PhantomData,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Draws `sim`'s current state (its kinematics as of the last
    /// `mj_forward`/step) from `camera` into `rgb`: `width * height * 3`
    /// bytes, RGB, top row first. `sim` must be the model this renderer was
    /// made for.
    pub fn render(
        &mut self,
        sim: &mut Sim,
        camera: Camera,
        rgb: &mut [u8],
    ) -> Result<(), RenderError> {
        self.draw(sim, camera, None, rgb)
    }

    /// As [`Self::render`], with `text` (lines separated by `\n`) drawn in
    /// the top-left corner by MuJoCo's overlay font.
    pub fn render_with_text(
        &mut self,
        sim: &mut Sim,
        camera: Camera,
        text: &str,
        rgb: &mut [u8],
    ) -> Result<(), RenderError> {
        let text = CString::new(text.replace('\0', " ")).expect("NUL bytes replaced");
        self.draw(sim, camera, Some(&text), rgb)
    }

    /// Refuses an `rgb` buffer of the wrong size, another model than this
    /// renderer's, and a simulation that failed.
    fn check(&self, sim: &Sim, rgb: &[u8]) -> Result<(), RenderError> {
        let n = self.width * self.height * 3;
        if rgb.len() != n {
            return Err(RenderError::Invalid(format!(
                "rgb buffer has {} bytes; a {}x{} RGB frame needs {n}",
                rgb.len(),
                self.width,
                self.height
            )));
        }
        if shape(sim) != self.shape {
            return Err(RenderError::Invalid(format!(
                "{} is not the model this renderer was made for",
                sim.name()
            )));
        }
        if let Some(e) = sim.failure() {
            return Err(RenderError::Mujoco(format!(
                "the simulation failed earlier: {e}"
            )));
        }
        Ok(())
    }

    /// MuJoCo's camera for `camera` (a fixed camera's id checked).
    fn camera(&self, sim: &Sim, camera: Camera) -> Result<mr::MjvCamera, RenderError> {
        let mut cam = mr::MjvCamera::default();
        match camera {
            // SAFETY: valid model, camera storage of the right layout.
            Camera::Free => unsafe { mr::mjv_defaultFreeCamera(sim.raw_model(), &mut cam) },
            Camera::Fixed(id) if id < self.ncam => {
                // SAFETY: camera storage of the right layout.
                unsafe { mr::mjv_defaultCamera(&mut cam) };
                cam.type_ = mr::MJ_CAMERA_FIXED;
                cam.fixedcamid = id as i32;
            }
            Camera::Fixed(id) => {
                return Err(RenderError::Invalid(format!(
                    "camera {id} is out of range: {} has {} cameras (ids 0 to {})",
                    sim.name(),
                    self.ncam,
                    self.ncam.saturating_sub(1)
                )));
            }
        }
        Ok(cam)
    }

    fn draw(
        &mut self,
        sim: &mut Sim,
        camera: Camera,
        text: Option<&CString>,
        rgb: &mut [u8],
    ) -> Result<(), RenderError> {
        self.check(sim, rgb)?;
        let mut cam = self.camera(sim, camera)?;
        self.context.make_current().map_err(RenderError::Gl)?;
        let viewport = mr::MjrRect {
            left: 0,
            bottom: 0,
            width: self.width as i32,
            height: self.height as i32,
        };
        let errors = ffi::thread_error_count();
        let r = &mut self.resources;
        // SAFETY: the model and data are valid and exclusively borrowed; the
        // scene, options and context were initialised in `new` for this
        // model, and their GL context is current; `raw` holds w*h*3 bytes.
        unsafe {
            mr::mjv_updateScene(
                sim.raw_model(),
                sim.raw_data(),
                &*r.option,
                std::ptr::null(),
                &mut cam,
                mr::MJ_CAT_ALL,
                &mut *r.scene,
            );
            mr::mjr_setBuffer(mr::MJ_FB_OFFSCREEN, &mut *r.context);
            mr::mjr_render(viewport, &mut *r.scene, &*r.context);
            if let Some(text) = text {
                mr::mjr_overlay(
                    mr::MJ_FONT_NORMAL,
                    mr::MJ_GRID_TOPLEFT,
                    viewport,
                    text.as_ptr(),
                    std::ptr::null(),
                    &*r.context,
                );
            }
            mr::mjr_readPixels(
                self.raw.as_mut_ptr(),
                std::ptr::null_mut(),
                viewport,
                &*r.context,
            );
        }
        if ffi::thread_error_count() != errors {
            return Err(RenderError::Mujoco(ffi::last_error()));
        }
        // SAFETY: no preconditions; the context is current.
        let gl_error = unsafe { mr::mjr_getError() };
        if gl_error != 0 {
            return Err(RenderError::Gl(format!(
                "OpenGL error {gl_error:#x} while rendering"
            )));
        }
        // OpenGL's rows run bottom to top; images run top to bottom.
        let row = self.width * 3;
        for (y, out) in rgb.chunks_exact_mut(row).enumerate() {
            let src = (self.height - 1 - y) * row;
            out.copy_from_slice(&self.raw[src..src + row]);
        }
        Ok(())
    }
}
