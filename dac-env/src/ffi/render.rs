//! Hand-written bindings for the part of MuJoCo 2.2.2's visualisation
//! (`mjv_*`) and OpenGL rendering (`mjr_*`) API that [`crate::render`] uses.
//!
//! `bindings.rs` (bindgen) covers the physics API only. The rendering structs
//! are large (`mjvScene` is 8656 bytes, `mjrContext` 2304) and Rust reads
//! almost none of their fields, so they are declared as opaque, correctly
//! sized and aligned storage that MuJoCo's own `mjv_default*` /
//! `mjr_defaultContext` functions initialise. Only the two small structs whose
//! fields Rust sets, [`MjvCamera`] and [`MjrRect`], are spelled out. The sizes
//! and offsets below were read from 2.2.2's headers (a C program printing
//! `sizeof`/`offsetof`); `tests/render.rs` compiles that program again
//! against the installed headers and compares, and the `const` asserts here
//! pin the Rust side.

use std::ffi::{c_char, c_int, c_uchar};

use super::bindings::{mjData, mjModel, mjtNum};

/// `sizeof(mjvScene)` in MuJoCo 2.2.2.
pub const MJV_SCENE_SIZE: usize = 8656;
/// `sizeof(mjvOption)` in MuJoCo 2.2.2.
pub const MJV_OPTION_SIZE: usize = 68;
/// `sizeof(mjvCamera)` in MuJoCo 2.2.2.
pub const MJV_CAMERA_SIZE: usize = 64;
/// `sizeof(mjrContext)` in MuJoCo 2.2.2.
pub const MJR_CONTEXT_SIZE: usize = 2304;
/// `sizeof(mjrRect)` in MuJoCo 2.2.2.
pub const MJR_RECT_SIZE: usize = 16;
/// `offsetof(mjrContext, offWidth)`; `offHeight` follows it.
pub const MJR_CONTEXT_OFFWIDTH: usize = 40;

/// `mjvScene`: opaque storage, initialised by `mjv_defaultScene`.
#[repr(C, align(8))]
pub struct MjvScene(pub [u8; MJV_SCENE_SIZE]);

/// `mjvOption`: opaque storage, initialised by `mjv_defaultOption`.
#[repr(C, align(4))]
pub struct MjvOption(pub [u8; MJV_OPTION_SIZE]);

/// `mjrContext`: opaque storage, initialised by `mjr_defaultContext`.
#[repr(C, align(8))]
pub struct MjrContext(pub [u8; MJR_CONTEXT_SIZE]);

impl MjrContext {
    /// `(offWidth, offHeight)`: the offscreen buffer `mjr_makeContext` made.
    pub fn offscreen_size(&self) -> (i32, i32) {
        let at = |o: usize| {
            let b = &self.0[o..o + 4];
            i32::from_ne_bytes([b[0], b[1], b[2], b[3]])
        };
        (at(MJR_CONTEXT_OFFWIDTH), at(MJR_CONTEXT_OFFWIDTH + 4))
    }
}

/// `mjvCamera` (abstract camera).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct MjvCamera {
    /// `mjtCamera`: free, tracking, fixed or user.
    pub type_: c_int,
    /// Fixed camera id (for `mjCAMERA_FIXED`).
    pub fixedcamid: c_int,
    /// Tracked body id (for `mjCAMERA_TRACKING`).
    pub trackbodyid: c_int,
    /// Look-at point.
    pub lookat: [mjtNum; 3],
    /// Distance to the look-at point.
    pub distance: mjtNum,
    /// Azimuth (degrees).
    pub azimuth: mjtNum,
    /// Elevation (degrees).
    pub elevation: mjtNum,
}

/// `mjrRect` (an OpenGL viewport).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct MjrRect {
    /// Left edge.
    pub left: c_int,
    /// Bottom edge.
    pub bottom: c_int,
    /// Width.
    pub width: c_int,
    /// Height.
    pub height: c_int,
}

const _: () = {
    assert!(std::mem::size_of::<MjvScene>() == MJV_SCENE_SIZE);
    assert!(std::mem::size_of::<MjvOption>() == MJV_OPTION_SIZE);
    assert!(std::mem::size_of::<MjrContext>() == MJR_CONTEXT_SIZE);
    assert!(std::mem::size_of::<MjvCamera>() == MJV_CAMERA_SIZE);
    assert!(std::mem::offset_of!(MjvCamera, lookat) == 16);
    assert!(std::mem::offset_of!(MjvCamera, distance) == 40);
    assert!(std::mem::offset_of!(MjvCamera, elevation) == 56);
    assert!(std::mem::size_of::<MjrRect>() == MJR_RECT_SIZE);
};

/// `mjCAMERA_FREE`.
pub const MJ_CAMERA_FREE: c_int = 0;
/// `mjCAMERA_FIXED`.
pub const MJ_CAMERA_FIXED: c_int = 2;
/// `mjCAT_ALL`: static, dynamic and decorative geoms.
pub const MJ_CAT_ALL: c_int = 7;
/// `mjFB_OFFSCREEN`.
pub const MJ_FB_OFFSCREEN: c_int = 1;
/// `mjFONT_NORMAL`.
pub const MJ_FONT_NORMAL: c_int = 0;
/// `mjGRID_TOPLEFT`.
pub const MJ_GRID_TOPLEFT: c_int = 0;
/// `mjFONTSCALE_50`.
pub const MJ_FONTSCALE_50: c_int = 50;
/// `mjFONTSCALE_100`.
pub const MJ_FONTSCALE_100: c_int = 100;

unsafe extern "C" {
    /// Copies `src` into `dest`, or into a new model when `dest` is null.
    pub fn mj_copyModel(dest: *mut mjModel, src: *const mjModel) -> *mut mjModel;
    /// Sets an abstract camera to MuJoCo's defaults.
    pub fn mjv_defaultCamera(cam: *mut MjvCamera);
    /// Sets an abstract camera to the model's free camera (`visual/global`).
    pub fn mjv_defaultFreeCamera(m: *const mjModel, cam: *mut MjvCamera);
    /// Sets visualisation options to their defaults.
    pub fn mjv_defaultOption(opt: *mut MjvOption);
    /// Sets a scene to empty.
    pub fn mjv_defaultScene(scn: *mut MjvScene);
    /// Allocates a scene's buffers for up to `maxgeom` geoms.
    pub fn mjv_makeScene(m: *const mjModel, scn: *mut MjvScene, maxgeom: c_int);
    /// Frees a scene's buffers.
    pub fn mjv_freeScene(scn: *mut MjvScene);
    /// Fills the scene from the model and data as seen by `cam`.
    pub fn mjv_updateScene(
        m: *const mjModel,
        d: *mut mjData,
        opt: *const MjvOption,
        pert: *const std::ffi::c_void,
        cam: *mut MjvCamera,
        catmask: c_int,
        scn: *mut MjvScene,
    );
    /// Sets a rendering context to empty.
    pub fn mjr_defaultContext(con: *mut MjrContext);
    /// Creates the GL resources (offscreen buffer, textures, fonts) in the
    /// current OpenGL context.
    pub fn mjr_makeContext(m: *const mjModel, con: *mut MjrContext, fontscale: c_int);
    /// Frees a context's GL resources.
    pub fn mjr_freeContext(con: *mut MjrContext);
    /// Selects the window or offscreen framebuffer.
    pub fn mjr_setBuffer(framebuffer: c_int, con: *mut MjrContext);
    /// Renders the scene into the viewport.
    pub fn mjr_render(viewport: MjrRect, scn: *mut MjvScene, con: *const MjrContext);
    /// Draws text in one corner of the viewport.
    pub fn mjr_overlay(
        font: c_int,
        gridpos: c_int,
        viewport: MjrRect,
        overlay: *const c_char,
        overlay2: *const c_char,
        con: *const MjrContext,
    );
    /// Reads RGB (bottom row first) and/or depth from the current buffer.
    pub fn mjr_readPixels(
        rgb: *mut c_uchar,
        depth: *mut f32,
        viewport: MjrRect,
        con: *const MjrContext,
    );
    /// The last OpenGL error code (0 when none).
    pub fn mjr_getError() -> c_int;
}
