//! An EGL OpenGL context for MuJoCo's renderer: a pbuffer surface on the first EGL device that
//! opens one (Mesa's llvmpipe on a CPU-only machine, the NVIDIA driver where one exists),
//! compatibility profile, as MuJoCo's fixed-function renderer needs.

use std::num::NonZeroU32;

use glutin::api::egl::context::PossiblyCurrentContext;
use glutin::api::egl::device::Device;
use glutin::api::egl::display::Display;
use glutin::api::egl::surface::Surface;
use glutin::config::{ConfigSurfaceTypes, ConfigTemplateBuilder};
use glutin::context::{ContextApi, ContextAttributesBuilder, GlProfile, Version};
use glutin::display::GetGlDisplay;
use glutin::prelude::{GlDisplay, NotCurrentGlContext, PossiblyCurrentGlContext};
use glutin::surface::{PbufferSurface, SurfaceAttributesBuilder};

/// A current EGL context; released on drop.
pub struct EglContext {
    context: PossiblyCurrentContext,
    surface: Surface<PbufferSurface>,
}

impl std::fmt::Debug for EglContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EglContext").finish_non_exhaustive()
    }
}

impl EglContext {
    /// Opens a context with a `width` × `height` pbuffer on the first device that gives one,
    /// and makes it current on this thread.
    pub fn new(width: u32, height: u32) -> Result<Self, String> {
        let (w, h) = (
            NonZeroU32::new(width).ok_or("width 0")?,
            NonZeroU32::new(height).ok_or("height 0")?,
        );
        let devices = Device::query_devices().map_err(|e| format!("no EGL: {e}"))?;
        let mut errors = Vec::new();
        for device in devices {
            match Self::on(&device, w, h) {
                Ok(me) => return Ok(me),
                Err(e) => errors.push(e.to_string()),
            }
        }
        Err(if errors.is_empty() {
            "no EGL device".into()
        } else {
            format!("no EGL device opened a context: {}", errors.join("; "))
        })
    }

    fn on(device: &Device, w: NonZeroU32, h: NonZeroU32) -> glutin::error::Result<Self> {
        // SAFETY: the device comes from EGL's own device list.
        let display = unsafe { Display::with_device(device, None)? };
        let template = ConfigTemplateBuilder::new()
            .with_surface_type(ConfigSurfaceTypes::PBUFFER)
            .with_alpha_size(0)
            .with_depth_size(24)
            .with_stencil_size(8)
            .build();
        // SAFETY: the display is initialised; the template asks for standard attributes.
        let config = unsafe { display.find_configs(template)? }
            .next()
            .ok_or(glutin::error::ErrorKind::NotSupported("no pbuffer config"))?;
        let attributes = ContextAttributesBuilder::new()
            .with_profile(GlProfile::Compatibility)
            .with_context_api(ContextApi::OpenGl(Some(Version::new(2, 0))))
            .build(None);
        // SAFETY: display and config are valid and belong together.
        let context = unsafe { display.create_context(&config, &attributes)? };
        let surface_attributes = SurfaceAttributesBuilder::<PbufferSurface>::new().build(w, h);
        // SAFETY: as above; the size is non-zero.
        let surface = unsafe { display.create_pbuffer_surface(&config, &surface_attributes)? };
        let context = context.make_current(&surface)?;
        Ok(Self { context, surface })
    }

    /// The GL renderer the context runs on (`glGetString(GL_RENDERER)`: `llvmpipe …` is Mesa's
    /// software renderer), read with the context current.
    pub fn renderer(&self) -> Option<String> {
        let f = self.context.display().get_proc_address(c"glGetString");
        // SAFETY: a non-null address for glGetString has its C signature.
        unsafe { gl_string(f, GL_RENDERER) }
    }

    /// Makes the context current on this thread.
    pub fn make_current(&self) -> Result<(), String> {
        self.context
            .make_current(&self.surface)
            .map_err(|e| e.to_string())
    }
}

/// `GL_RENDERER`.
pub(crate) const GL_RENDERER: u32 = 0x1F01;

/// Calls `glGetString(name)` through its address `f`, if any, and copies the string.
///
/// # Safety
/// `f` is null or the address of `glGetString`, and a GL context is current on this thread.
pub(crate) unsafe fn gl_string(f: *const std::ffi::c_void, name: u32) -> Option<String> {
    if f.is_null() {
        return None;
    }
    // SAFETY: the caller's contract.
    let get: unsafe extern "C" fn(u32) -> *const std::ffi::c_char =
        unsafe { std::mem::transmute(f) };
    let s = unsafe { get(name) };
    (!s.is_null()).then(|| {
        unsafe { std::ffi::CStr::from_ptr(s) }
            .to_string_lossy()
            .into_owned()
    })
}
