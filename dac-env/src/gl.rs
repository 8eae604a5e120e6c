//! Headless OpenGL contexts for MuJoCo's renderer: Mesa's EGL on its
//! surfaceless platform (first choice) or OSMesa (fallback), both loaded
//! with `dlopen` at run time.
//!
//! Nothing here is linked at build time, so a machine without the GL
//! libraries builds and runs everything but rendering; a missing library is
//! an error naming the Debian package to install.
//!
//! MuJoCo 2.2.2 loads its GL entry points itself in the first
//! `mjr_makeContext` (glad): it looks for `eglGetProcAddress`,
//! `OSMesaGetProcAddress` or `glXGetProcAddressARB` among the global symbols
//! (so the library is loaded with `RTLD_GLOBAL`), then walks the loaded
//! libraries (`dl_iterate_phdr`) for the first `libEGL.so*`, `libOSMesa.so*`
//! or `libGL.so*` and asks that one. It does so once per process, so one
//! process uses one backend: the first one that works is kept ([`backend`]).
//!
//! Environment variables:
//! - `DAC_GL`: `egl` or `osmesa` picks the backend; unset tries EGL, then
//!   OSMesa.
//! - `DAC_EGL_LIB` (default `libEGL.so.1`), `DAC_OSMESA_LIB` (default
//!   `libOSMesa.so.8`): the library file to load.
//! - Mesa's own: `LIBGL_ALWAYS_SOFTWARE=1` makes EGL use the llvmpipe
//!   software rasteriser even where a GPU is present (without `/dev/dri` it
//!   is used anyway); `LP_NUM_THREADS` caps llvmpipe's threads.

use std::ffi::{CStr, c_char, c_int, c_uint, c_void};
use std::sync::OnceLock;

use libloading::Library;

/// The environment variable selecting the backend.
pub const GL_ENV: &str = "DAC_GL";
/// The environment variable naming the EGL library.
pub const EGL_LIB_ENV: &str = "DAC_EGL_LIB";
/// The environment variable naming the OSMesa library.
pub const OSMESA_LIB_ENV: &str = "DAC_OSMESA_LIB";
/// The EGL library loaded by default.
pub const EGL_LIB: &str = "libEGL.so.1";
/// The OSMesa library loaded by default.
pub const OSMESA_LIB: &str = "libOSMesa.so.8";
/// The Debian packages EGL rendering needs.
pub const EGL_PACKAGES: &str = "libegl1 libegl-mesa0 libgl1-mesa-dri";
/// The Debian package OSMesa rendering needs.
pub const OSMESA_PACKAGES: &str = "libosmesa6";

/// A headless OpenGL implementation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GlKind {
    /// EGL, surfaceless platform (`EGL_MESA_platform_surfaceless`).
    Egl,
    /// Mesa's off-screen rendering library.
    OsMesa,
}

impl GlKind {
    /// The name `DAC_GL` uses.
    pub fn label(self) -> &'static str {
        match self {
            GlKind::Egl => "egl",
            GlKind::OsMesa => "osmesa",
        }
    }

    fn packages(self) -> &'static str {
        match self {
            GlKind::Egl => EGL_PACKAGES,
            GlKind::OsMesa => OSMESA_PACKAGES,
        }
    }

    fn library_env(self) -> (&'static str, &'static str) {
        match self {
            GlKind::Egl => (EGL_LIB_ENV, EGL_LIB),
            GlKind::OsMesa => (OSMESA_LIB_ENV, OSMESA_LIB),
        }
    }

    /// The library file to load: the override variable's value or the default.
    pub fn library(self) -> String {
        let (var, default) = self.library_env();
        std::env::var(var).unwrap_or_else(|_| default.to_string())
    }
}

type EglDisplay = *mut c_void;
type EglContext = *mut c_void;

const EGL_NO_DISPLAY: EglDisplay = std::ptr::null_mut();
const EGL_EXTENSIONS: c_int = 0x3055;
const EGL_OPENGL_API: c_uint = 0x30A2;
const EGL_PLATFORM_SURFACELESS_MESA: c_uint = 0x31DD;
const OSMESA_RGBA: c_uint = 0x1908;
const GL_UNSIGNED_BYTE: c_uint = 0x1401;

struct Egl {
    display: EglDisplay,
    create_context:
        unsafe extern "C" fn(EglDisplay, *mut c_void, EglContext, *const c_int) -> EglContext,
    make_current: unsafe extern "C" fn(EglDisplay, *mut c_void, *mut c_void, EglContext) -> c_uint,
    bind_api: unsafe extern "C" fn(c_uint) -> c_uint,
    destroy_context: unsafe extern "C" fn(EglDisplay, EglContext) -> c_uint,
    get_error: unsafe extern "C" fn() -> c_int,
}

struct OsMesa {
    create_context: unsafe extern "C" fn(c_uint, c_int, c_int, c_int, *mut c_void) -> *mut c_void,
    make_current: unsafe extern "C" fn(*mut c_void, *mut c_void, c_uint, c_int, c_int) -> u8,
    destroy_context: unsafe extern "C" fn(*mut c_void),
}

enum Api {
    Egl(Egl),
    OsMesa(OsMesa),
}

/// A loaded GL library, ready to make contexts. Kept for the life of the
/// process once chosen (MuJoCo holds function pointers into it).
pub struct Backend {
    kind: GlKind,
    api: Api,
    _lib: Library,
}

// SAFETY: the function pointers and the EGL display handle are
// process-global and thread-safe to call (EGL and OSMesa are thread-safe
// per context; each context is used from one thread at a time).
unsafe impl Send for Backend {}
// SAFETY: as above; the struct is read-only after construction.
unsafe impl Sync for Backend {}

impl std::fmt::Debug for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Backend({})", self.kind.label())
    }
}

fn symbol<T: Copy>(lib: &Library, file: &str, name: &str) -> Result<T, String> {
    // SAFETY: the caller names a function whose C signature matches T.
    unsafe { lib.get::<T>(name.as_bytes()) }
        .map(|s| *s)
        .map_err(|e| format!("{file} has no {name} ({e})"))
}

impl Backend {
    /// Loads `library` as a `kind` implementation and checks that it can
    /// make a headless context (EGL: the surfaceless platform initialises).
    /// The error names the library and the Debian packages to install.
    pub fn open(kind: GlKind, library: &str) -> Result<Backend, String> {
        let hint = |why: String| {
            format!(
                "cannot use {} for rendering ({why}); install it with \
                 `apt-get install -y {}` (see scripts/setup.sh), point {} at the library, \
                 or pick the other backend with {}={}",
                library,
                kind.packages(),
                kind.library_env().0,
                GL_ENV,
                match kind {
                    GlKind::Egl => "osmesa",
                    GlKind::OsMesa => "egl",
                }
            )
        };
        // Loaded with RTLD_GLOBAL: MuJoCo looks for `eglGetProcAddress`, then
        // `OSMesaGetProcAddress`, among the global symbols first, so it
        // binds to this library even if another GL library (say, an EGL that
        // failed the checks below) is still mapped.
        // SAFETY: loading a system GL library runs its initialisers, which
        // have no preconditions.
        let lib: Library = unsafe {
            libloading::os::unix::Library::open(
                Some(library),
                libloading::os::unix::RTLD_NOW | libloading::os::unix::RTLD_GLOBAL,
            )
        }
        .map_err(|e| hint(e.to_string()))?
        .into();
        let api = match kind {
            GlKind::Egl => Api::Egl(open_egl(&lib, library).map_err(hint)?),
            GlKind::OsMesa => Api::OsMesa(OsMesa {
                create_context: symbol(&lib, library, "OSMesaCreateContextExt").map_err(hint)?,
                make_current: symbol(&lib, library, "OSMesaMakeCurrent").map_err(hint)?,
                destroy_context: symbol(&lib, library, "OSMesaDestroyContext").map_err(hint)?,
            }),
        };
        Ok(Backend {
            kind,
            api,
            _lib: lib,
        })
    }

    /// Which implementation this is.
    pub fn kind(&self) -> GlKind {
        self.kind
    }
}

fn open_egl(lib: &Library, file: &str) -> Result<Egl, String> {
    type QueryString = unsafe extern "C" fn(EglDisplay, c_int) -> *const c_char;
    type GetPlatformDisplay = unsafe extern "C" fn(c_uint, *mut c_void, *const isize) -> EglDisplay;
    type Initialize = unsafe extern "C" fn(EglDisplay, *mut c_int, *mut c_int) -> c_uint;
    let query: QueryString = symbol(lib, file, "eglQueryString")?;
    let get_display: GetPlatformDisplay = symbol(lib, file, "eglGetPlatformDisplay")?;
    let initialize: Initialize = symbol(lib, file, "eglInitialize")?;
    let bind_api: unsafe extern "C" fn(c_uint) -> c_uint = symbol(lib, file, "eglBindAPI")?;
    let get_error: unsafe extern "C" fn() -> c_int = symbol(lib, file, "eglGetError")?;
    let extensions = |display: EglDisplay| {
        // SAFETY: eglQueryString returns a static NUL-terminated string or null.
        let p = unsafe { query(display, EGL_EXTENSIONS) };
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: non-null, NUL-terminated, owned by EGL.
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let has = |list: &str, ext: &str| list.split_whitespace().any(|e| e == ext);
    let client = extensions(EGL_NO_DISPLAY);
    if !has(&client, "EGL_MESA_platform_surfaceless") {
        return Err(format!(
            "{file} lacks EGL_MESA_platform_surfaceless (Mesa's EGL, package libegl-mesa0, \
             provides it); client extensions: {client}"
        ));
    }
    // SAFETY: a valid platform enum, the default native display, no attributes.
    let display = unsafe {
        get_display(
            EGL_PLATFORM_SURFACELESS_MESA,
            std::ptr::null_mut(),
            std::ptr::null(),
        )
    };
    let (mut major, mut minor) = (0, 0);
    // SAFETY: display handle from EGL (possibly EGL_NO_DISPLAY, which fails).
    if display.is_null() || unsafe { initialize(display, &mut major, &mut minor) } == 0 {
        // SAFETY: no preconditions.
        let code = unsafe { get_error() };
        return Err(format!(
            "eglInitialize on the surfaceless platform failed (EGL error {code:#x}); \
             Mesa's drivers (libgl1-mesa-dri) provide the software rasteriser"
        ));
    }
    let ext = extensions(display);
    for needed in ["EGL_KHR_no_config_context", "EGL_KHR_surfaceless_context"] {
        if !has(&ext, needed) {
            return Err(format!("the EGL display lacks {needed}"));
        }
    }
    // SAFETY: a valid API enum (checked here once; bound again per thread
    // before each context is made, as eglBindAPI is per-thread state).
    if unsafe { bind_api(EGL_OPENGL_API) } == 0 {
        return Err("eglBindAPI(EGL_OPENGL_API) failed: no desktop OpenGL in this EGL".into());
    }
    Ok(Egl {
        display,
        create_context: symbol(lib, file, "eglCreateContext")?,
        make_current: symbol(lib, file, "eglMakeCurrent")?,
        bind_api,
        destroy_context: symbol(lib, file, "eglDestroyContext")?,
        get_error,
    })
}

static BACKEND: OnceLock<Result<Backend, String>> = OnceLock::new();

/// The process's GL backend, chosen on first use from `DAC_GL` (see the
/// module docs) and kept: MuJoCo binds its GL entry points once.
pub fn backend() -> Result<&'static Backend, String> {
    BACKEND
        .get_or_init(|| match std::env::var(GL_ENV).ok().as_deref() {
            Some("egl") => Backend::open(GlKind::Egl, &GlKind::Egl.library()),
            Some("osmesa") => Backend::open(GlKind::OsMesa, &GlKind::OsMesa.library()),
            None | Some("") => Backend::open(GlKind::Egl, &GlKind::Egl.library()).or_else(|egl| {
                Backend::open(GlKind::OsMesa, &GlKind::OsMesa.library())
                    .map_err(|osmesa| format!("no headless OpenGL: {egl}; and {osmesa}"))
            }),
            Some(other) => Err(format!(
                "{GL_ENV}={other:?} is not a GL backend; allowed: egl, osmesa (or unset: \
                 egl, then osmesa)"
            )),
        })
        .as_ref()
        .map_err(Clone::clone)
}

/// One OpenGL context (compatibility profile), current only while in use.
pub struct Context {
    backend: &'static Backend,
    handle: *mut c_void,
    /// OSMesa's colour buffer (MuJoCo draws into its own framebuffer object;
    /// this one only has to exist).
    _buffer: Vec<u8>,
}

impl Context {
    /// Creates a context and makes it current on this thread.
    pub fn new(backend: &'static Backend) -> Result<Context, String> {
        let mut ctx = match &backend.api {
            Api::Egl(egl) => {
                // SAFETY: a valid API enum.
                if unsafe { (egl.bind_api)(EGL_OPENGL_API) } == 0 {
                    return Err("eglBindAPI(EGL_OPENGL_API) failed".into());
                }
                // SAFETY: initialised display, EGL_NO_CONFIG_KHR (null; the
                // display has EGL_KHR_no_config_context), no share context,
                // default attributes.
                let h = unsafe {
                    (egl.create_context)(
                        egl.display,
                        std::ptr::null_mut(),
                        std::ptr::null_mut(),
                        std::ptr::null(),
                    )
                };
                if h.is_null() {
                    // SAFETY: no preconditions.
                    let code = unsafe { (egl.get_error)() };
                    return Err(format!("eglCreateContext failed (EGL error {code:#x})"));
                }
                Context {
                    backend,
                    handle: h,
                    _buffer: Vec::new(),
                }
            }
            Api::OsMesa(os) => {
                // SAFETY: RGBA, 24-bit depth, 8-bit stencil, no accumulation,
                // no share context.
                let h = unsafe { (os.create_context)(OSMESA_RGBA, 24, 8, 0, std::ptr::null_mut()) };
                if h.is_null() {
                    return Err("OSMesaCreateContextExt failed".into());
                }
                Context {
                    backend,
                    handle: h,
                    _buffer: vec![0; 4 * 4 * 4],
                }
            }
        };
        ctx.make_current()?;
        Ok(ctx)
    }

    /// Makes this context current on the calling thread.
    pub fn make_current(&mut self) -> Result<(), String> {
        let ok = match &self.backend.api {
            // SAFETY: our live context, no surfaces (EGL_KHR_surfaceless_context).
            Api::Egl(egl) => unsafe {
                (egl.make_current)(
                    egl.display,
                    std::ptr::null_mut(),
                    std::ptr::null_mut(),
                    self.handle,
                ) != 0
            },
            // SAFETY: our live context and a 4x4 RGBA buffer we own.
            Api::OsMesa(os) => unsafe {
                (os.make_current)(
                    self.handle,
                    self._buffer.as_mut_ptr().cast(),
                    GL_UNSIGNED_BYTE,
                    4,
                    4,
                ) != 0
            },
        };
        if ok {
            Ok(())
        } else {
            Err(format!(
                "could not make the {} context current",
                self.backend.kind.label()
            ))
        }
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        match &self.backend.api {
            // SAFETY: our context, destroyed once; release it from this thread first.
            Api::Egl(egl) => unsafe {
                (egl.make_current)(
                    egl.display,
                    std::ptr::null_mut(),
                    std::ptr::null_mut(),
                    std::ptr::null_mut(),
                );
                (egl.destroy_context)(egl.display, self.handle);
            },
            // SAFETY: our context, destroyed once.
            Api::OsMesa(os) => unsafe { (os.destroy_context)(self.handle) },
        }
    }
}
