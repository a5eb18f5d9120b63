//! An OSMesa OpenGL context for MuJoCo's renderer: Mesa's off-screen software rasteriser,
//! loaded at run time from `libOSMesa.so.8` (Debian's `libosmesa6`), for machines where EGL is
//! unavailable or unwanted. MuJoCo finds the GL functions through `OSMesaGetProcAddress` once
//! `MUJOCO_GL=osmesa` is set (the `bumpstop` binary sets it for `--gl osmesa` before any thread
//! starts).
//!
//! The context renders into a buffer of its own; MuJoCo draws to its offscreen framebuffer
//! object inside it, as it does with EGL.

use std::ffi::c_void;

/// `OSMESA_RGBA` (= `GL_RGBA`) and `GL_UNSIGNED_BYTE`.
const OSMESA_RGBA: u32 = 0x1908;
const GL_UNSIGNED_BYTE: u32 = 0x1401;

type CreateContextExt = unsafe extern "C" fn(u32, i32, i32, i32, *mut c_void) -> *mut c_void;
type MakeCurrent = unsafe extern "C" fn(*mut c_void, *mut c_void, u32, i32, i32) -> u8;
type DestroyContext = unsafe extern "C" fn(*mut c_void);

/// Library names tried in order.
const LIBRARIES: [&str; 3] = ["libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"];

/// A current OSMesa context of a fixed size; destroyed on drop.
pub struct OsmesaContext {
    library: libloading::Library,
    context: *mut c_void,
    buffer: Vec<u8>,
    width: i32,
    height: i32,
}

impl std::fmt::Debug for OsmesaContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OsmesaContext")
            .field("width", &self.width)
            .field("height", &self.height)
            .finish()
    }
}

impl OsmesaContext {
    /// Loads OSMesa, creates an RGBA context with a 24-bit depth and 8-bit stencil buffer and
    /// makes it current on this thread.
    pub fn new(width: u32, height: u32) -> Result<Self, String> {
        // Global, so that MuJoCo's GL loader finds OSMesaGetProcAddress before any other GL
        // library the process has loaded (OpenCV brings libGLX); never unloaded, as MuJoCo keeps
        // the GL functions it loaded from it for the next context.
        const RTLD_NODELETE: i32 = 0x1000;
        let library = LIBRARIES
            .iter()
            .find_map(|name| {
                use libloading::os::unix::{Library, RTLD_GLOBAL, RTLD_NOW};
                // SAFETY: loading Mesa's OSMesa runs only its library initialisers.
                unsafe { Library::open(Some(name), RTLD_NOW | RTLD_GLOBAL | RTLD_NODELETE) }
                    .ok()
                    .map(libloading::Library::from)
            })
            .ok_or_else(|| {
                format!(
                    "cannot load OSMesa ({}); install libosmesa6",
                    LIBRARIES.join(", ")
                )
            })?;
        // SAFETY: the symbol types are those of GL/osmesa.h.
        let create: libloading::Symbol<CreateContextExt> =
            unsafe { library.get(b"OSMesaCreateContextExt\0") }.map_err(|e| e.to_string())?;
        let context = unsafe { create(OSMESA_RGBA, 24, 8, 0, std::ptr::null_mut()) };
        if context.is_null() {
            return Err("OSMesaCreateContextExt failed".into());
        }
        let mut me = Self {
            library,
            context,
            buffer: vec![0; width as usize * height as usize * 4],
            width: width as i32,
            height: height as i32,
        };
        me.make_current()?;
        Ok(me)
    }

    /// The GL renderer the context runs on (`glGetString(GL_RENDERER)`), read with the context
    /// current.
    pub fn renderer(&self) -> Option<String> {
        type GetProcAddress = unsafe extern "C" fn(*const std::ffi::c_char) -> *const c_void;
        // SAFETY: the symbol's type is that of GL/osmesa.h; the returned address is
        // glGetString's.
        unsafe {
            let lookup: libloading::Symbol<GetProcAddress> =
                self.library.get(b"OSMesaGetProcAddress\0").ok()?;
            let f = lookup(c"glGetString".as_ptr());
            crate::sim::egl::gl_string(f, crate::sim::egl::GL_RENDERER)
        }
    }

    /// Makes the context current on this thread.
    pub fn make_current(&mut self) -> Result<(), String> {
        // SAFETY: symbol type from GL/osmesa.h; the buffer lives as long as the context and has
        // width × height RGBA bytes.
        let ok = unsafe {
            let make: libloading::Symbol<MakeCurrent> = self
                .library
                .get(b"OSMesaMakeCurrent\0")
                .map_err(|e| e.to_string())?;
            make(
                self.context,
                self.buffer.as_mut_ptr().cast(),
                GL_UNSIGNED_BYTE,
                self.width,
                self.height,
            )
        };
        if ok == 0 {
            return Err("OSMesaMakeCurrent failed".into());
        }
        Ok(())
    }
}

impl Drop for OsmesaContext {
    fn drop(&mut self) {
        // SAFETY: the context was created by this library and is destroyed once.
        unsafe {
            if let Ok(destroy) = self
                .library
                .get::<DestroyContext>(b"OSMesaDestroyContext\0")
            {
                destroy(self.context);
            }
        }
    }
}
