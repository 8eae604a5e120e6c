//! MuJoCo's renderer on real DMC models through a headless GL context
//! (`dac_env::render`): frames have the asked size, show the scene (not a
//! blank or constant image), follow the state, repeat exactly, and a missing
//! GL library is an error naming the package, never a crash.

use std::collections::HashSet;
use std::process::Command;

use dac_env::gl::{Backend, GlKind};
use dac_env::render::{Camera, RenderError, Renderer};
use dac_env::{DmcEnv, make_dmc};

const W: usize = 64;
const H: usize = 48;

fn frame(env: &mut DmcEnv, renderer: &mut Renderer, camera: Camera) -> Vec<u8> {
    let mut rgb = vec![0u8; W * H * 3];
    renderer.render(env.sim_mut(), camera, &mut rgb).unwrap();
    rgb
}

fn colours(rgb: &[u8]) -> usize {
    rgb.chunks_exact(3)
        .map(|p| (p[0], p[1], p[2]))
        .collect::<HashSet<_>>()
        .len()
}

/// A fixed state: the model's reference pose (`qpos0`), kinematics computed.
fn fixed_state(task: &str) -> DmcEnv {
    let mut env = make_dmc(task, 0).unwrap();
    env.sim_mut().reset_data().unwrap();
    env.sim_mut().forward().unwrap();
    env
}

fn check_task(task: &str, joint: usize) {
    let mut env = fixed_state(task);
    let mut r = Renderer::new(env.sim(), W, H).unwrap();
    assert_eq!((r.width(), r.height()), (W, H));
    let a = frame(&mut env, &mut r, Camera::Fixed(0));
    assert_eq!(a.len(), W * H * 3);
    // Not blank: the floor's checker texture, the sky and the body give
    // many colours, and the top row (sky) differs from the bottom (floor).
    let n = colours(&a);
    assert!(n > 100, "{task}: only {n} distinct colours");
    assert_ne!(
        &a[..W * 3],
        &a[(H - 1) * W * 3..],
        "{task}: top row = bottom row"
    );
    // The body is drawn: DMC's "self" material is orange, while the sky
    // and the floor are blue-grey.
    let body = a
        .chunks_exact(3)
        .filter(|p| p[0] as i32 > p[2] as i32 + 40)
        .count();
    assert!(body > 20, "{task}: only {body} body-coloured pixels");
    // Rendering the same state twice gives the same bytes.
    let b = frame(&mut env, &mut r, Camera::Fixed(0));
    assert!(a == b, "{task}: two renders of one state differ");
    // A different state gives a different image, from the tracking camera
    // and from the free camera (which stays put: the body itself moved).
    let free_before = frame(&mut env, &mut r, Camera::Free);
    env.sim_mut().qpos_mut()[joint] += 0.8;
    env.sim_mut().forward().unwrap();
    let c = frame(&mut env, &mut r, Camera::Fixed(0));
    let changed = a.iter().zip(&c).filter(|(x, y)| x != y).count();
    assert!(
        changed > 50,
        "{task}: only {changed} bytes changed with qpos"
    );
    let free_after = frame(&mut env, &mut r, Camera::Free);
    let changed = free_before
        .iter()
        .zip(&free_after)
        .filter(|(x, y)| x != y)
        .count();
    assert!(
        changed > 50,
        "{task}: free camera: only {changed} bytes changed with qpos"
    );
    // Each camera of the model sees its own picture.
    let d = frame(&mut env, &mut r, Camera::Fixed(1));
    assert!(d != c, "{task}: camera 1 shows what camera 0 shows");
    assert!(
        free_after != c,
        "{task}: the free camera shows what camera 0 shows"
    );
}

#[test]
fn cheetah_frames_show_the_state_and_repeat_exactly() {
    // qpos[2] is the torso's pitch (rooty).
    check_task("cheetah-run", 2);
}

#[test]
fn walker_frames_show_the_state_and_repeat_exactly() {
    // qpos[2] is the torso's pitch (rooty).
    check_task("walker-walk", 2);
}

#[test]
fn text_is_drawn_over_the_frame() {
    let mut env = fixed_state("cheetah-run");
    let mut r = Renderer::new(env.sim(), W, H).unwrap();
    let plain = frame(&mut env, &mut r, Camera::Fixed(0));
    let mut labelled = vec![0u8; W * H * 3];
    r.render_with_text(env.sim_mut(), Camera::Fixed(0), "step 7", &mut labelled)
        .unwrap();
    let changed = plain.iter().zip(&labelled).filter(|(a, b)| a != b).count();
    assert!(changed > 30, "overlay changed {changed} bytes");
}

#[test]
fn the_image_runs_top_row_first() {
    // MuJoCo draws the overlay in the top-left corner of the GL viewport,
    // whose rows run bottom to top: in the returned image (top row first)
    // every changed pixel must lie in the top-left part (the label's box
    // takes about half the height of so small a frame).
    let mut env = fixed_state("cheetah-run");
    let mut r = Renderer::new(env.sim(), W, H).unwrap();
    let plain = frame(&mut env, &mut r, Camera::Fixed(0));
    let mut labelled = vec![0u8; W * H * 3];
    r.render_with_text(env.sim_mut(), Camera::Fixed(0), "7", &mut labelled)
        .unwrap();
    let mut rows = HashSet::new();
    for (i, (a, b)) in plain.iter().zip(&labelled).enumerate() {
        if a != b {
            let (y, x) = (i / (W * 3), (i % (W * 3)) / 3);
            assert!(y < H * 3 / 4 && x < W * 3 / 4, "pixel ({x}, {y}) changed");
            rows.insert(y);
        }
    }
    let top = rows.iter().min().copied();
    assert!(
        top.is_some_and(|y| y < H / 4),
        "text not at the top: {rows:?}"
    );
}

#[test]
fn bad_arguments_are_errors_naming_them() {
    let mut env = fixed_state("cheetah-run");
    let e = Renderer::new(env.sim(), 0, H).unwrap_err();
    assert!(e.to_string().contains("width = 0"), "{e}");
    let e = Renderer::new(env.sim(), W, 100_000).unwrap_err();
    assert!(e.to_string().contains("height = 100000"), "{e}");
    let mut r = Renderer::new(env.sim(), W, H).unwrap();
    let mut small = vec![0u8; 10];
    let e = r
        .render(env.sim_mut(), Camera::Fixed(0), &mut small)
        .unwrap_err();
    assert!(e.to_string().contains("rgb buffer has 10 bytes"), "{e}");
    let mut rgb = vec![0u8; W * H * 3];
    let e = r
        .render(env.sim_mut(), Camera::Fixed(9), &mut rgb)
        .unwrap_err();
    assert!(matches!(e, RenderError::Invalid(_)) && e.to_string().contains("camera 9"));
    // A renderer draws the model it was made for only.
    let mut walker = fixed_state("walker-walk");
    let e = r
        .render(walker.sim_mut(), Camera::Fixed(0), &mut rgb)
        .unwrap_err();
    assert!(e.to_string().contains("not the model this renderer"), "{e}");
    // Cameras by name, id or "free"; an unknown name lists the cameras.
    assert_eq!(Camera::parse(env.sim(), "side"), Ok(Camera::Fixed(0)));
    assert_eq!(Camera::parse(env.sim(), "back"), Ok(Camera::Fixed(1)));
    assert_eq!(Camera::parse(env.sim(), "1"), Ok(Camera::Fixed(1)));
    assert_eq!(Camera::parse(env.sim(), "-1"), Ok(Camera::Free));
    let e = Camera::parse(env.sim(), "top").unwrap_err().to_string();
    assert!(e.contains("0 (side)") && e.contains("1 (back)"), "{e}");
}

#[test]
fn a_missing_gl_library_names_the_package() {
    let e = Backend::open(GlKind::Egl, "libEGL-not-installed.so.1").unwrap_err();
    assert!(e.contains("libEGL-not-installed.so.1"), "{e}");
    assert!(e.contains("apt-get install -y libegl1 libegl-mesa0"), "{e}");
    let e = Backend::open(GlKind::OsMesa, "libOSMesa-not-installed.so").unwrap_err();
    assert!(e.contains("apt-get install -y libosmesa6"), "{e}");
    // A library that loads but is no EGL.
    let e = Backend::open(GlKind::Egl, "libm.so.6").unwrap_err();
    assert!(e.contains("libm.so.6 has no eglQueryString"), "{e}");
}

/// The mjv/mjr struct sizes and offsets `dac_env::ffi::render` hard-codes,
/// against the installed MuJoCo headers (compiled with the system C
/// compiler, which the Rust toolchain needs for linking anyway).
#[test]
fn struct_layouts_match_the_mujoco_headers() {
    use dac_env::ffi::render as mr;
    let dir = std::env::temp_dir().join(format!("dac-render-layout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join("layout.c");
    std::fs::write(
        &src,
        "#include <stdio.h>\n#include <stddef.h>\n#include <mujoco/mujoco.h>\n\
         int main(void) { printf(\"%zu %zu %zu %zu %zu %zu %zu %zu\\n\", \
         sizeof(mjvScene), sizeof(mjvOption), sizeof(mjvCamera), sizeof(mjrContext), \
         sizeof(mjrRect), offsetof(mjrContext, offWidth), offsetof(mjvCamera, lookat), \
         offsetof(mjvCamera, elevation)); return 0; }\n",
    )
    .unwrap();
    let exe = dir.join("layout");
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let out = Command::new(&cc)
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| panic!("cannot run the C compiler {cc}: {e}"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = Command::new(&exe).output().unwrap();
    let got: Vec<usize> = String::from_utf8(run.stdout)
        .unwrap()
        .split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect();
    let want = vec![
        mr::MJV_SCENE_SIZE,
        mr::MJV_OPTION_SIZE,
        mr::MJV_CAMERA_SIZE,
        mr::MJR_CONTEXT_SIZE,
        mr::MJR_RECT_SIZE,
        mr::MJR_CONTEXT_OFFWIDTH,
        std::mem::offset_of!(mr::MjvCamera, lookat),
        std::mem::offset_of!(mr::MjvCamera, elevation),
    ];
    assert_eq!(
        got, want,
        "scene, option, camera, context, rect, offWidth, lookat, elevation"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
