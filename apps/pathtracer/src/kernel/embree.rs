//! The optional kernel: Embree 3 (Debian's `libembree-dev`, 3.13 here) over a block's
//! triangles, behind the `embree` cargo feature and chosen at run time with
//! [`super::select`]. The pure-Rust kernel (obvhs) stays the default; a block built while
//! Embree is selected keeps both, and answers `closest` and `occluded` through Embree.
//!
//! Only the few calls a triangle mesh needs are bound, from `embree3/rtcore*.h` of 3.13
//! (`RTC_MAX_INSTANCE_LEVEL_COUNT` 1, `RTC_MIN_WIDTH` 0, which fix the context's layout).
#![allow(unsafe_code)]

use glam::Vec3;
use std::ffi::c_void;
use std::sync::OnceLock;

type RtcDevice = *mut c_void;
type RtcScene = *mut c_void;
type RtcGeometry = *mut c_void;

const INVALID_ID: u32 = u32::MAX;
const GEOMETRY_TRIANGLE: u32 = 0;
const BUFFER_INDEX: u32 = 0;
const BUFFER_VERTEX: u32 = 1;
const FORMAT_UINT3: u32 = 0x5003;
const FORMAT_FLOAT3: u32 = 0x9003;
const ERROR_NONE: u32 = 0;

#[repr(C, align(16))]
#[derive(Clone, Copy)]
struct RtcRay {
    org: [f32; 3],
    tnear: f32,
    dir: [f32; 3],
    time: f32,
    tfar: f32,
    mask: u32,
    id: u32,
    flags: u32,
}

#[repr(C, align(16))]
#[derive(Clone, Copy)]
struct RtcHit {
    ng: [f32; 3],
    u: f32,
    v: f32,
    prim_id: u32,
    geom_id: u32,
    inst_id: [u32; 1],
}

#[repr(C)]
#[derive(Clone, Copy)]
struct RtcRayHit {
    ray: RtcRay,
    hit: RtcHit,
}

#[repr(C)]
struct RtcIntersectContext {
    /// `RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT` (0).
    flags: u32,
    filter: Option<extern "C" fn(*const c_void)>,
    inst_id: [u32; 1],
}

#[link(name = "embree3")]
unsafe extern "C" {
    fn rtcNewDevice(config: *const std::ffi::c_char) -> RtcDevice;
    fn rtcGetDeviceError(device: RtcDevice) -> u32;
    fn rtcNewScene(device: RtcDevice) -> RtcScene;
    fn rtcReleaseScene(scene: RtcScene);
    fn rtcNewGeometry(device: RtcDevice, kind: u32) -> RtcGeometry;
    fn rtcSetNewGeometryBuffer(geometry: RtcGeometry, kind: u32, slot: u32, format: u32, stride: usize, count: usize) -> *mut c_void;
    fn rtcCommitGeometry(geometry: RtcGeometry);
    fn rtcAttachGeometry(scene: RtcScene, geometry: RtcGeometry) -> u32;
    fn rtcReleaseGeometry(geometry: RtcGeometry);
    fn rtcCommitScene(scene: RtcScene);
    fn rtcIntersect1(scene: RtcScene, context: *mut RtcIntersectContext, rayhit: *mut RtcRayHit);
    fn rtcOccluded1(scene: RtcScene, context: *mut RtcIntersectContext, ray: *mut RtcRay);
}

/// The process's Embree device, made once and kept for the life of the process.
struct Device(RtcDevice);

// SAFETY: Embree devices are thread-safe (Embree 3 API, "rtcNewDevice": "all functions of a
// device may be called from multiple threads").
unsafe impl Send for Device {}
unsafe impl Sync for Device {}

fn device() -> Result<RtcDevice, String> {
    static DEVICE: OnceLock<Result<Device, String>> = OnceLock::new();
    let d = DEVICE.get_or_init(|| {
        // SAFETY: a null configuration string is Embree's default configuration.
        let d = unsafe { rtcNewDevice(c"threads=1".as_ptr()) };
        if d.is_null() {
            // SAFETY: a null device reads the error of the failed `rtcNewDevice`.
            let e = unsafe { rtcGetDeviceError(std::ptr::null_mut()) };
            return Err(format!("Embree could not make a device (RTCError {e}): does this CPU support SSE2?"));
        }
        Ok(Device(d))
    });
    d.as_ref().map(|d| d.0).map_err(Clone::clone)
}

/// A committed Embree scene of one triangle mesh whose primitive `i` is the block's
/// triangle `i` (BVH order), so hits name the same local index as the pure-Rust kernel.
#[derive(Debug)]
pub struct Scene {
    scene: RtcScene,
    triangles: usize,
}

// SAFETY: a committed scene is only read (`rtcIntersect1`, `rtcOccluded1`), which Embree
// allows from any number of threads at once; it is released once, in `Drop`.
unsafe impl Send for Scene {}
unsafe impl Sync for Scene {}

impl Drop for Scene {
    fn drop(&mut self) {
        // SAFETY: the scene was made by `rtcNewScene` and this is its only owner.
        unsafe { rtcReleaseScene(self.scene) }
    }
}

impl Scene {
    /// Whether Embree can run here (makes the device once).
    pub fn available() -> Result<(), String> {
        device().map(|_| ())
    }

    /// A scene of these triangles, with Embree's default (medium) build quality.
    pub fn build(corners: impl ExactSizeIterator<Item = [Vec3; 3]>) -> Result<Scene, String> {
        let dev = device()?;
        let n = corners.len();
        // SAFETY: every pointer comes from Embree on the line before its use and is checked
        // for null; the buffers are `n` items of the strides given, filled in bounds below.
        unsafe {
            let scene = rtcNewScene(dev);
            if scene.is_null() {
                return Err(format!("Embree could not make a scene (RTCError {})", rtcGetDeviceError(dev)));
            }
            if n == 0 {
                rtcCommitScene(scene);
                return Ok(Scene { scene, triangles: 0 });
            }
            let geom = rtcNewGeometry(dev, GEOMETRY_TRIANGLE);
            if geom.is_null() {
                rtcReleaseScene(scene);
                return Err(format!("Embree could not make a mesh (RTCError {})", rtcGetDeviceError(dev)));
            }
            let v = rtcSetNewGeometryBuffer(geom, BUFFER_VERTEX, 0, FORMAT_FLOAT3, 12, 3 * n) as *mut f32;
            let ix = rtcSetNewGeometryBuffer(geom, BUFFER_INDEX, 0, FORMAT_UINT3, 12, n) as *mut u32;
            if v.is_null() || ix.is_null() {
                rtcReleaseGeometry(geom);
                rtcReleaseScene(scene);
                return Err(format!("Embree could not hold {n} triangles (RTCError {})", rtcGetDeviceError(dev)));
            }
            let verts = std::slice::from_raw_parts_mut(v, 9 * n);
            let index = std::slice::from_raw_parts_mut(ix, 3 * n);
            for (i, tri) in corners.enumerate() {
                for (k, c) in tri.iter().enumerate() {
                    verts[9 * i + 3 * k..9 * i + 3 * k + 3].copy_from_slice(&c.to_array());
                    index[3 * i + k] = (3 * i + k) as u32;
                }
            }
            rtcCommitGeometry(geom);
            rtcAttachGeometry(scene, geom);
            rtcReleaseGeometry(geom);
            rtcCommitScene(scene);
            match rtcGetDeviceError(dev) {
                ERROR_NONE => Ok(Scene { scene, triangles: n }),
                e => {
                    rtcReleaseScene(scene);
                    Err(format!("Embree could not build a scene of {n} triangles (RTCError {e})"))
                }
            }
        }
    }

    /// Bytes Embree keeps for it, estimated: the vertex and index buffers and a BVH of about
    /// 64 bytes a triangle (Embree reports no figure per scene).
    pub fn heap_bytes(&self) -> u64 {
        self.triangles as u64 * (36 + 12 + 64)
    }

    fn context() -> RtcIntersectContext {
        RtcIntersectContext { flags: 0, filter: None, inst_id: [INVALID_ID] }
    }

    fn ray(origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> RtcRay {
        RtcRay { org: origin.to_array(), tnear: tmin, dir: dir.to_array(), time: 0.0, tfar: tmax, mask: u32::MAX, id: 0, flags: 0 }
    }

    /// The nearest hit with `tmin ≤ t ≤ tmax`: its distance and the block's triangle.
    pub fn closest(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Option<(f32, u32)> {
        let mut rh = RtcRayHit {
            ray: Self::ray(origin, dir, tmin, tmax),
            hit: RtcHit { ng: [0.0; 3], u: 0.0, v: 0.0, prim_id: INVALID_ID, geom_id: INVALID_ID, inst_id: [INVALID_ID] },
        };
        let mut ctx = Self::context();
        // SAFETY: the scene is committed; the context and ray are initialised as
        // `rtcInitIntersectContext` and the API require.
        unsafe { rtcIntersect1(self.scene, &mut ctx, &mut rh) };
        (rh.hit.geom_id != INVALID_ID).then_some((rh.ray.tfar, rh.hit.prim_id))
    }

    /// Whether anything lies with `tmin ≤ t ≤ tmax`.
    pub fn occluded(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> bool {
        let mut ray = Self::ray(origin, dir, tmin, tmax);
        let mut ctx = Self::context();
        // SAFETY: as in `closest`.
        unsafe { rtcOccluded1(self.scene, &mut ctx, &mut ray) };
        // Embree marks an occluded ray by setting its far end to −∞.
        ray.tfar == f32::NEG_INFINITY
    }
}
