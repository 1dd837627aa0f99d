//! Embree 3 as a peer (`--features embree`): a small hand-written FFI over the C API of
//! `embree3/rtcore.h` (Debian's `libembree-dev`, linked as `-lembree3`) and the measurements on it.
//!
//! Only the dozen functions the benchmark calls are declared, with the struct layouts of Embree 3.13
//! built with `RTC_MAX_INSTANCE_LEVEL_COUNT == 1` and `RTC_MIN_WIDTH == 0` (Debian's configuration).

use std::ffi::{CString, c_char, c_void};
use std::ptr::NonNull;
use std::sync::atomic::{AtomicIsize, Ordering};

use anyhow::{Result, bail};
use glam::Vec3;

use kdsample::Accelerator;
use kdsample::geometry::{Hit, Ray};
use kdsample::kdtree::traverse::Counters;

/// The C declarations, transcribed from `rtcore_device.h`, `rtcore_scene.h`, `rtcore_geometry.h`,
/// `rtcore_buffer.h`, `rtcore_common.h` and `rtcore_ray.h` of Embree 3.13.5.
#[allow(non_camel_case_types)]
mod ffi {
    use std::ffi::{c_char, c_uint, c_void};

    pub type RTCDevice = *mut c_void;
    pub type RTCScene = *mut c_void;
    pub type RTCGeometry = *mut c_void;
    pub type ssize_t = isize;

    pub const RTC_ERROR_NONE: u32 = 0;
    pub const RTC_GEOMETRY_TYPE_TRIANGLE: u32 = 0;
    pub const RTC_BUFFER_TYPE_INDEX: u32 = 0;
    pub const RTC_BUFFER_TYPE_VERTEX: u32 = 1;
    pub const RTC_FORMAT_UINT3: u32 = 0x5003;
    pub const RTC_FORMAT_FLOAT3: u32 = 0x9003;
    pub const RTC_BUILD_QUALITY_MEDIUM: u32 = 1;
    pub const RTC_BUILD_QUALITY_HIGH: u32 = 2;
    pub const RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT: u32 = 0;
    pub const RTC_INTERSECT_CONTEXT_FLAG_COHERENT: u32 = 1;
    pub const RTC_INVALID_GEOMETRY_ID: u32 = u32::MAX;

    /// `struct RTC_ALIGN(16) RTCRay`.
    #[repr(C, align(16))]
    #[derive(Clone, Copy)]
    pub struct RTCRay {
        pub org_x: f32,
        pub org_y: f32,
        pub org_z: f32,
        pub tnear: f32,
        pub dir_x: f32,
        pub dir_y: f32,
        pub dir_z: f32,
        pub time: f32,
        pub tfar: f32,
        pub mask: c_uint,
        pub id: c_uint,
        pub flags: c_uint,
    }

    /// `struct RTC_ALIGN(16) RTCHit` with `instID[RTC_MAX_INSTANCE_LEVEL_COUNT == 1]`.
    #[repr(C, align(16))]
    #[derive(Clone, Copy)]
    pub struct RTCHit {
        pub ng_x: f32,
        pub ng_y: f32,
        pub ng_z: f32,
        pub u: f32,
        pub v: f32,
        pub prim_id: c_uint,
        pub geom_id: c_uint,
        pub inst_id: [c_uint; 1],
    }

    /// `struct RTCRayHit`.
    #[repr(C)]
    #[derive(Clone, Copy)]
    pub struct RTCRayHit {
        pub ray: RTCRay,
        pub hit: RTCHit,
    }

    /// `struct RTCIntersectContext` (no `instStackSize` at one instance level, no `minWidthDistanceFactor`).
    #[repr(C)]
    pub struct RTCIntersectContext {
        pub flags: u32,
        pub filter: Option<unsafe extern "C" fn(*const c_void)>,
        pub inst_id: [c_uint; 1],
    }

    /// `struct RTC_ALIGN(32) RTCRay8`.
    #[repr(C, align(32))]
    #[derive(Clone, Copy)]
    pub struct RTCRay8 {
        pub org_x: [f32; 8],
        pub org_y: [f32; 8],
        pub org_z: [f32; 8],
        pub tnear: [f32; 8],
        pub dir_x: [f32; 8],
        pub dir_y: [f32; 8],
        pub dir_z: [f32; 8],
        pub time: [f32; 8],
        pub tfar: [f32; 8],
        pub mask: [c_uint; 8],
        pub id: [c_uint; 8],
        pub flags: [c_uint; 8],
    }

    /// `struct RTC_ALIGN(32) RTCHit8` with `instID[RTC_MAX_INSTANCE_LEVEL_COUNT == 1][8]`.
    #[repr(C, align(32))]
    #[derive(Clone, Copy)]
    pub struct RTCHit8 {
        pub ng_x: [f32; 8],
        pub ng_y: [f32; 8],
        pub ng_z: [f32; 8],
        pub u: [f32; 8],
        pub v: [f32; 8],
        pub prim_id: [c_uint; 8],
        pub geom_id: [c_uint; 8],
        pub inst_id: [[c_uint; 8]; 1],
    }

    /// `struct RTCRayHit8`.
    #[repr(C)]
    #[derive(Clone, Copy)]
    pub struct RTCRayHit8 {
        pub ray: RTCRay8,
        pub hit: RTCHit8,
    }

    /// The `valid` mask of the packet calls: -1 for an active lane, 0 for an inactive one, 32-byte aligned.
    #[repr(C, align(32))]
    pub struct Valid8(pub [i32; 8]);

    const _: () = assert!(std::mem::size_of::<RTCRay8>() == 384 && std::mem::size_of::<RTCHit8>() == 256);

    pub type RTCMemoryMonitorFunction = Option<unsafe extern "C" fn(*mut c_void, ssize_t, bool) -> bool>;

    const _: () = assert!(std::mem::size_of::<RTCRay>() == 48 && std::mem::size_of::<RTCHit>() == 32);
    const _: () = assert!(std::mem::size_of::<RTCRayHit>() == 80 && std::mem::size_of::<RTCIntersectContext>() == 24);

    #[link(name = "embree3")]
    unsafe extern "C" {
        pub fn rtcNewDevice(config: *const c_char) -> RTCDevice;
        pub fn rtcReleaseDevice(device: RTCDevice);
        pub fn rtcGetDeviceError(device: RTCDevice) -> u32;
        pub fn rtcSetDeviceMemoryMonitorFunction(device: RTCDevice, f: RTCMemoryMonitorFunction, user: *mut c_void);
        pub fn rtcNewScene(device: RTCDevice) -> RTCScene;
        pub fn rtcReleaseScene(scene: RTCScene);
        pub fn rtcSetSceneBuildQuality(scene: RTCScene, quality: u32);
        pub fn rtcAttachGeometry(scene: RTCScene, geometry: RTCGeometry) -> c_uint;
        pub fn rtcCommitScene(scene: RTCScene);
        pub fn rtcNewGeometry(device: RTCDevice, ty: u32) -> RTCGeometry;
        pub fn rtcReleaseGeometry(geometry: RTCGeometry);
        pub fn rtcCommitGeometry(geometry: RTCGeometry);
        pub fn rtcSetGeometryBuildQuality(geometry: RTCGeometry, quality: u32);
        pub fn rtcSetSharedGeometryBuffer(
            geometry: RTCGeometry,
            ty: u32,
            slot: c_uint,
            format: u32,
            ptr: *const c_void,
            byte_offset: usize,
            byte_stride: usize,
            item_count: usize,
        );
        pub fn rtcIntersect1(scene: RTCScene, context: *mut RTCIntersectContext, rayhit: *mut RTCRayHit);
        pub fn rtcOccluded1(scene: RTCScene, context: *mut RTCIntersectContext, ray: *mut RTCRay);
        pub fn rtcIntersect8(
            valid: *const i32,
            scene: RTCScene,
            context: *mut RTCIntersectContext,
            rayhit: *mut RTCRayHit8,
        );
        pub fn rtcOccluded8(valid: *const i32, scene: RTCScene, context: *mut RTCIntersectContext, ray: *mut RTCRay8);
    }
}

/// Embree's BVH build quality.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    Medium,
    High,
}

impl Quality {
    fn raw(self) -> u32 {
        match self {
            Quality::Medium => ffi::RTC_BUILD_QUALITY_MEDIUM,
            Quality::High => ffi::RTC_BUILD_QUALITY_HIGH,
        }
    }
}

/// Adds every (de)allocation Embree reports to the counter at `user`.
unsafe extern "C" fn count_bytes(user: *mut c_void, bytes: ffi::ssize_t, _post: bool) -> bool {
    // SAFETY: `user` is the pointer `Device::new` registered: the address of the `AtomicIsize` boxed in
    // that `Device`, which unregisters the callback (in `Drop`, by releasing the device) before the box
    // is freed; an atomic may be updated from Embree's build threads through a shared reference.
    let counter = unsafe { &*(user as *const AtomicIsize) };
    counter.fetch_add(bytes, Ordering::Relaxed);
    true
}

/// An Embree device (`rtcNewDevice`) with a byte counter fed by its memory monitor.
pub struct Device {
    raw: NonNull<c_void>,
    /// Bytes Embree holds now, as its memory monitor reports them.
    bytes: Box<AtomicIsize>,
}

impl Device {
    /// A device with Embree's configuration string, e.g. `"threads=1"` or `""` (all threads).
    pub fn new(config: &str) -> Result<Device> {
        let c = CString::new(config)?;
        // SAFETY: `c` is a NUL-terminated string that lives across the call; Embree copies what it needs.
        let raw = unsafe { ffi::rtcNewDevice(c.as_ptr() as *const c_char) };
        let Some(raw) = NonNull::new(raw) else { bail!("Embree: rtcNewDevice({config:?}) failed") };
        let bytes = Box::new(AtomicIsize::new(0));
        // SAFETY: `raw` is a live device; the user pointer is the boxed counter, which stays at one
        // address until `self` is dropped, after the device (and so the callback) is released.
        unsafe {
            ffi::rtcSetDeviceMemoryMonitorFunction(raw.as_ptr(), Some(count_bytes), &*bytes as *const _ as *mut c_void)
        };
        let d = Device { raw, bytes };
        d.check("rtcSetDeviceMemoryMonitorFunction")?;
        Ok(d)
    }

    /// Bytes Embree holds now (all of this device's scenes and geometries, as its monitor reports).
    pub fn bytes(&self) -> isize {
        self.bytes.load(Ordering::Relaxed)
    }

    /// Turns the first pending device error into an `Err` naming `what`.
    fn check(&self, what: &str) -> Result<()> {
        // SAFETY: `self.raw` is a live device handle.
        let e = unsafe { ffi::rtcGetDeviceError(self.raw.as_ptr()) };
        if e != ffi::RTC_ERROR_NONE {
            bail!("Embree: {what} failed with error code {e}");
        }
        Ok(())
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // SAFETY: `self.raw` came from `rtcNewDevice` and is released exactly once; every `Scene`
        // borrows its `Device`, so none outlives this (Embree also keeps the device alive until its
        // scenes are released, through its own reference counts).
        unsafe { ffi::rtcReleaseDevice(self.raw.as_ptr()) }
    }
}

/// A triangle mesh in the layouts Embree reads from shared buffers.
pub struct Mesh {
    /// Vertices at a 16-byte stride, so Embree's 16-byte loads of the last vertex stay in bounds.
    vertices: Vec<[f32; 4]>,
    /// Vertex indices, one spare element at the end for the same reason.
    indices: Vec<[u32; 3]>,
}

impl Mesh {
    /// The mesh of `positions` and `triangles` (indices must be in range, as a loaded `Scene` ensures).
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]]) -> Result<Mesh> {
        if triangles.iter().flatten().any(|&i| i as usize >= positions.len()) {
            bail!("Embree mesh: vertex index out of range");
        }
        let vertices = positions.iter().map(|p| [p.x, p.y, p.z, 0.0]).collect();
        let mut indices = Vec::with_capacity(triangles.len() + 1);
        indices.extend_from_slice(triangles);
        indices.push([0; 3]);
        Ok(Mesh { vertices, indices })
    }

    fn triangles(&self) -> usize {
        self.indices.len() - 1
    }

    /// Bytes of the shared vertex and index buffers.
    pub fn bytes(&self) -> usize {
        self.vertices.len() * 16 + self.indices.len() * 12
    }
}

/// A scene with one triangle geometry over a [`Mesh`]'s shared buffers; built by [`Scene::commit`].
pub struct Scene<'a> {
    raw: NonNull<c_void>,
    device: &'a Device,
    _mesh: &'a Mesh,
}

// SAFETY: Embree documents ray queries (rtcIntersect1 / rtcOccluded1) on a committed scene as
// thread-safe, callable from any number of threads at once; `Scene` exposes no mutation through `&self`
// (`commit` takes `&mut self`), and each query gets its own intersection context.
unsafe impl Sync for Scene<'_> {}

impl<'a> Scene<'a> {
    /// `rtcNewScene` with one triangle geometry reading `mesh` in place, at build quality `q`.
    pub fn new(device: &'a Device, mesh: &'a Mesh, q: Quality) -> Result<Scene<'a>> {
        let d = device.raw.as_ptr();
        // SAFETY: `d` is a live device. The shared buffers point into `mesh`, whose vectors are not
        // resized while borrowed and which outlives the scene (`'a`); the strides and counts match the
        // vectors (16-byte vertices, 12-byte index triples, one spare element each so the last element
        // is readable with a 16-byte load, as Embree requires of shared buffers). The geometry handle is
        // released after the scene takes its own reference by `rtcAttachGeometry`.
        let raw = unsafe {
            let s = ffi::rtcNewScene(d);
            if s.is_null() {
                device.check("rtcNewScene")?;
                bail!("Embree: rtcNewScene failed");
            }
            ffi::rtcSetSceneBuildQuality(s, q.raw());
            let g = ffi::rtcNewGeometry(d, ffi::RTC_GEOMETRY_TYPE_TRIANGLE);
            if g.is_null() {
                ffi::rtcReleaseScene(s);
                device.check("rtcNewGeometry")?;
                bail!("Embree: rtcNewGeometry failed");
            }
            ffi::rtcSetGeometryBuildQuality(g, q.raw());
            let (v, i) = (mesh.vertices.as_ptr().cast(), mesh.indices.as_ptr().cast());
            let (vertex, index) = (ffi::RTC_BUFFER_TYPE_VERTEX, ffi::RTC_BUFFER_TYPE_INDEX);
            ffi::rtcSetSharedGeometryBuffer(g, vertex, 0, ffi::RTC_FORMAT_FLOAT3, v, 0, 16, mesh.vertices.len());
            ffi::rtcSetSharedGeometryBuffer(g, index, 0, ffi::RTC_FORMAT_UINT3, i, 0, 12, mesh.triangles());
            ffi::rtcCommitGeometry(g);
            ffi::rtcAttachGeometry(s, g);
            ffi::rtcReleaseGeometry(g);
            s
        };
        // Non-null: checked above.
        let scene = Scene { raw: NonNull::new(raw).expect("checked non-null"), device, _mesh: mesh };
        device.check("creating the triangle geometry")?;
        Ok(scene)
    }

    /// `rtcCommitScene`: builds the BVH (the call the build times measure).
    pub fn commit(&mut self) -> Result<()> {
        // SAFETY: `self.raw` is a live scene whose geometry's buffers are alive (see `new`); `&mut self`
        // ensures no query runs during the commit.
        unsafe { ffi::rtcCommitScene(self.raw.as_ptr()) };
        self.device.check("rtcCommitScene")
    }

    /// Closest hit of `r` by `rtcIntersect1`: `(t, primitive, geometric normal)`, or `None`.
    #[inline]
    pub fn intersect(&self, ctx: &mut Context, r: &Ray) -> Option<(f32, u32, Vec3)> {
        self.intersect_uv(ctx, r).map(|(h, n)| (h.t, h.prim, n))
    }

    /// As [`Self::intersect`], with Embree's barycentrics (`u`, `v`: weights of vertices 1 and 2, as ours).
    #[inline]
    pub fn intersect_uv(&self, ctx: &mut Context, r: &Ray) -> Option<(Hit, Vec3)> {
        let mut rh = ffi::RTCRayHit {
            ray: ray(r),
            hit: ffi::RTCHit {
                ng_x: 0.0,
                ng_y: 0.0,
                ng_z: 0.0,
                u: 0.0,
                v: 0.0,
                prim_id: ffi::RTC_INVALID_GEOMETRY_ID,
                geom_id: ffi::RTC_INVALID_GEOMETRY_ID,
                inst_id: [ffi::RTC_INVALID_GEOMETRY_ID],
            },
        };
        // SAFETY: the scene is committed (queries are only issued after `commit`; before it Embree
        // reports an error and returns no hit), `ctx.0` is an initialised context used by this thread
        // alone (`&mut`), and `rh` is a properly aligned, initialised RTCRayHit on our stack.
        unsafe { ffi::rtcIntersect1(self.raw.as_ptr(), &mut ctx.0, &mut rh) };
        (rh.hit.geom_id != ffi::RTC_INVALID_GEOMETRY_ID).then(|| {
            let hit = Hit { t: rh.ray.tfar, prim: rh.hit.prim_id, u: rh.hit.u, v: rh.hit.v };
            (hit, Vec3::new(rh.hit.ng_x, rh.hit.ng_y, rh.hit.ng_z))
        })
    }

    /// Whether anything blocks `r`, by `rtcOccluded1`.
    #[inline]
    pub fn occluded(&self, ctx: &mut Context, r: &Ray) -> bool {
        let mut ray = ray(r);
        // SAFETY: as in `intersect`; `ray` is a properly aligned, initialised RTCRay on our stack.
        unsafe { ffi::rtcOccluded1(self.raw.as_ptr(), &mut ctx.0, &mut ray) };
        ray.tfar < 0.0
    }
}

impl Scene<'_> {
    /// Closest hits of up to 8 rays by one `rtcIntersect8` call (a coherent context, as Embree advises
    /// for packets of neighbouring rays): per lane `(t, primitive)`, or `None`.
    pub fn intersect8(&self, rays: &[Ray]) -> [Option<(f32, u32)>; 8] {
        let (valid, mut rh) = (valid8(rays.len()), ffi::RTCRayHit8 { ray: ray8(rays), hit: hit8() });
        let mut ctx = Context::coherent();
        // SAFETY: as in `intersect_uv`; `valid` and `rh` are 32-byte aligned (their types' `align(32)`),
        // initialised and live on our stack for the call, and lanes past `rays.len()` are marked invalid.
        unsafe { ffi::rtcIntersect8(valid.0.as_ptr(), self.raw.as_ptr(), &mut ctx.0, &mut rh) };
        std::array::from_fn(|i| {
            (i < rays.len() && rh.hit.geom_id[i] != ffi::RTC_INVALID_GEOMETRY_ID)
                .then(|| (rh.ray.tfar[i], rh.hit.prim_id[i]))
        })
    }

    /// Whether each of up to 8 rays is blocked, by one `rtcOccluded8` call: bit i for ray i.
    pub fn occluded8(&self, rays: &[Ray]) -> u32 {
        let (valid, mut r) = (valid8(rays.len()), ray8(rays));
        let mut ctx = Context::coherent();
        // SAFETY: as in `intersect8`.
        unsafe { ffi::rtcOccluded8(valid.0.as_ptr(), self.raw.as_ptr(), &mut ctx.0, &mut r) };
        (0..rays.len()).fold(0, |m, i| m | ((r.tfar[i] < 0.0) as u32) << i)
    }
}

/// The valid mask of the first `n` lanes.
fn valid8(n: usize) -> ffi::Valid8 {
    ffi::Valid8(std::array::from_fn(|i| if i < n { -1 } else { 0 }))
}

/// Up to 8 of our rays as Embree's packet (unused lanes repeat the last ray and are marked invalid).
fn ray8(rays: &[Ray]) -> ffi::RTCRay8 {
    assert!(!rays.is_empty() && rays.len() <= 8, "1 to 8 rays per packet");
    let r = |i: usize| &rays[i.min(rays.len() - 1)];
    let f = |g: fn(&Ray) -> f32| std::array::from_fn(|i| g(r(i)));
    ffi::RTCRay8 {
        org_x: f(|r| r.origin.x),
        org_y: f(|r| r.origin.y),
        org_z: f(|r| r.origin.z),
        tnear: f(|r| r.t_min),
        dir_x: f(|r| r.dir.x),
        dir_y: f(|r| r.dir.y),
        dir_z: f(|r| r.dir.z),
        time: [0.0; 8],
        tfar: f(|r| r.t_max),
        mask: [u32::MAX; 8],
        id: [0; 8],
        flags: [0; 8],
    }
}

/// An empty packet hit record.
fn hit8() -> ffi::RTCHit8 {
    let inv = [ffi::RTC_INVALID_GEOMETRY_ID; 8];
    ffi::RTCHit8 {
        ng_x: [0.0; 8],
        ng_y: [0.0; 8],
        ng_z: [0.0; 8],
        u: [0.0; 8],
        v: [0.0; 8],
        prim_id: inv,
        geom_id: inv,
        inst_id: [inv],
    }
}

impl Drop for Scene<'_> {
    fn drop(&mut self) {
        // SAFETY: `self.raw` came from `rtcNewScene` and is released exactly once, while the device
        // and the mesh it reads (both borrowed for `'a`) are still alive.
        unsafe { ffi::rtcReleaseScene(self.raw.as_ptr()) }
    }
}

/// An intersection context (what `rtcInitIntersectContext` sets up), one per tracing thread.
pub struct Context(ffi::RTCIntersectContext);

/// Embree as one more accelerator: bench, verify, render and the experiment's tracer take it like our
/// trees. A context is made per query (three fields; Embree keeps no state in it between queries).
/// Embree's primitive ids are the scene's triangle indices, as ours; it counts nothing.
impl Accelerator for Scene<'_> {
    #[inline]
    fn closest_hit<C: Counters>(&self, ray: &Ray, _: &mut C) -> Option<Hit> {
        self.intersect_uv(&mut Context::new(), ray).map(|(h, _)| h)
    }
    #[inline]
    fn any_hit<C: Counters>(&self, ray: &Ray, _: &mut C) -> bool {
        self.occluded(&mut Context::new(), ray)
    }
}

impl Context {
    #[allow(clippy::new_without_default)]
    pub fn new() -> Context {
        // The body of the header's inline rtcInitIntersectContext at one instance level.
        Context(ffi::RTCIntersectContext {
            flags: ffi::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT,
            filter: None,
            inst_id: [ffi::RTC_INVALID_GEOMETRY_ID],
        })
    }

    /// A context for packets of neighbouring rays (`RTC_INTERSECT_CONTEXT_FLAG_COHERENT`).
    pub fn coherent() -> Context {
        let mut c = Context::new();
        c.0.flags = ffi::RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        c
    }
}

/// Our ray as Embree's: the same origin, direction and `[t_min, t_max]`.
#[inline(always)]
fn ray(r: &Ray) -> ffi::RTCRay {
    ffi::RTCRay {
        org_x: r.origin.x,
        org_y: r.origin.y,
        org_z: r.origin.z,
        tnear: r.t_min,
        dir_x: r.dir.x,
        dir_y: r.dir.y,
        dir_z: r.dir.z,
        time: 0.0,
        tfar: r.t_max,
        mask: u32::MAX,
        id: 0,
        flags: 0,
    }
}
