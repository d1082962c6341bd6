//! The RealSense T265 through librealsense 2.53.1's C API (the last release that supports
//! the T265), loaded at run time: a pipeline with the pose stream (6DOF) only, polled once per
//! tick without blocking; the newest pose of the frames that arrived is the reading.

use super::{Pose, PoseCounters, PoseReading, PoseSource, PoseSourceError};
use crate::loader::{LibraryError, Loaded};
use crate::robot::backends::T265Config;
use crate::t265::PoseSample;
use std::ffi::{CStr, CString, c_char, c_int, c_void};

/// librealsense's API version this backend is written against (2.53.1).
pub const API_VERSION: c_int = 2 * 10000 + 53 * 100 + 1;
/// `RS2_STREAM_POSE`.
pub const STREAM_POSE: c_int = 8;
/// `RS2_FORMAT_6DOF`.
pub const FORMAT_6DOF: c_int = 18;

/// `RS2_TIMESTAMP_DOMAIN_SYSTEM_TIME`: a frame stamped by the host's clock on arrival.
pub const TIMESTAMP_SYSTEM_TIME: c_int = 1;
/// `RS2_TIMESTAMP_DOMAIN_GLOBAL_TIME`: the camera's clock mapped onto the host's (the T265's
/// default); the other domain, the camera's own clock, says nothing of a frame's age.
pub const TIMESTAMP_GLOBAL_TIME: c_int = 2;

/// `rs2_vector`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Rs2Vector {
    /// x.
    pub x: f32,
    /// y.
    pub y: f32,
    /// z.
    pub z: f32,
}

/// `rs2_quaternion`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Rs2Quaternion {
    /// x.
    pub x: f32,
    /// y.
    pub y: f32,
    /// z.
    pub z: f32,
    /// w.
    pub w: f32,
}

/// `rs2_pose`: the T265's pose in its own frame (docs: hal::t265).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Rs2Pose {
    /// m.
    pub translation: Rs2Vector,
    /// m/s.
    pub velocity: Rs2Vector,
    /// m/s².
    pub acceleration: Rs2Vector,
    /// Camera to world.
    pub rotation: Rs2Quaternion,
    /// rad/s.
    pub angular_velocity: Rs2Vector,
    /// rad/s².
    pub angular_acceleration: Rs2Vector,
    /// 0 failed … 3 high.
    pub tracker_confidence: u32,
    /// 0 failed … 3 high.
    pub mapper_confidence: u32,
}

type Err = *mut *mut c_void;

/// The functions the backend uses.
struct Api {
    create_context: unsafe extern "C" fn(c_int, Err) -> *mut c_void,
    delete_context: unsafe extern "C" fn(*mut c_void),
    create_pipeline: unsafe extern "C" fn(*mut c_void, Err) -> *mut c_void,
    delete_pipeline: unsafe extern "C" fn(*mut c_void),
    create_config: unsafe extern "C" fn(Err) -> *mut c_void,
    delete_config: unsafe extern "C" fn(*mut c_void),
    config_enable_stream:
        unsafe extern "C" fn(*mut c_void, c_int, c_int, c_int, c_int, c_int, c_int, Err),
    config_enable_device: unsafe extern "C" fn(*mut c_void, *const c_char, Err),
    pipeline_start_with_config: unsafe extern "C" fn(*mut c_void, *mut c_void, Err) -> *mut c_void,
    delete_pipeline_profile: unsafe extern "C" fn(*mut c_void),
    pipeline_stop: unsafe extern "C" fn(*mut c_void, Err),
    poll_for_frames: unsafe extern "C" fn(*mut c_void, *mut *mut c_void, Err) -> c_int,
    embedded_frames_count: unsafe extern "C" fn(*mut c_void, Err) -> c_int,
    extract_frame: unsafe extern "C" fn(*mut c_void, c_int, Err) -> *mut c_void,
    pose_data: unsafe extern "C" fn(*const c_void, *mut Rs2Pose, Err),
    release_frame: unsafe extern "C" fn(*mut c_void),
    timestamp: unsafe extern "C" fn(*const c_void, Err) -> f64,
    timestamp_domain: unsafe extern "C" fn(*const c_void, Err) -> c_int,
    error_message: unsafe extern "C" fn(*const c_void) -> *const c_char,
    free_error: unsafe extern "C" fn(*mut c_void),
    api_version: unsafe extern "C" fn(Err) -> c_int,
}

const EXPECTED: &str = "librealsense 2.53.1 (the last release with the T265)";

impl Api {
    fn load(lib: &Loaded) -> Result<Self, LibraryError> {
        // SAFETY: each type is the C signature in librealsense2/h/*.h of 2.53.1.
        unsafe {
            Ok(Api {
                create_context: lib.function("rs2_create_context")?,
                delete_context: lib.function("rs2_delete_context")?,
                create_pipeline: lib.function("rs2_create_pipeline")?,
                delete_pipeline: lib.function("rs2_delete_pipeline")?,
                create_config: lib.function("rs2_create_config")?,
                delete_config: lib.function("rs2_delete_config")?,
                config_enable_stream: lib.function("rs2_config_enable_stream")?,
                config_enable_device: lib.function("rs2_config_enable_device")?,
                pipeline_start_with_config: lib.function("rs2_pipeline_start_with_config")?,
                delete_pipeline_profile: lib.function("rs2_delete_pipeline_profile")?,
                pipeline_stop: lib.function("rs2_pipeline_stop")?,
                poll_for_frames: lib.function("rs2_pipeline_poll_for_frames")?,
                embedded_frames_count: lib.function("rs2_embedded_frames_count")?,
                extract_frame: lib.function("rs2_extract_frame")?,
                pose_data: lib.function("rs2_pose_frame_get_pose_data")?,
                release_frame: lib.function("rs2_release_frame")?,
                timestamp: lib.function("rs2_get_frame_timestamp")?,
                timestamp_domain: lib.function("rs2_get_frame_timestamp_domain")?,
                error_message: lib.function("rs2_get_error_message")?,
                free_error: lib.function("rs2_free_error")?,
                api_version: lib.function("rs2_get_api_version")?,
            })
        }
    }

    /// The error a call left, as text (and freed).
    fn take_error(&self, e: *mut c_void) -> Option<String> {
        if e.is_null() {
            return None;
        }
        // SAFETY: `e` is an rs2_error the library made; its message lives until it is freed.
        let msg = unsafe { CStr::from_ptr((self.error_message)(e)) }
            .to_string_lossy()
            .into_owned();
        // SAFETY: freed once, here.
        unsafe { (self.free_error)(e) };
        Some(msg)
    }
}

/// A T265's pose stream.
pub struct T265Source {
    _lib: Loaded,
    api: Api,
    context: *mut c_void,
    pipeline: *mut c_void,
    profile: *mut c_void,
    counters: PoseCounters,
    version: c_int,
    name: String,
}

// SAFETY: the pipeline is used from one thread at a time (the pose process's loop);
// librealsense's objects may move between threads.
unsafe impl Send for T265Source {}

impl T265Source {
    /// Loads librealsense, finds the camera and starts its pose stream.
    pub fn open(cfg: &T265Config) -> Result<Self, PoseSourceError> {
        let lib = Loaded::open(
            "librealsense",
            &cfg.library,
            "pose_source.library",
            EXPECTED,
        )?;
        let api = Api::load(&lib)?;
        let device = |message: String| PoseSourceError::Device {
            what: format!("T265 ({})", cfg.library),
            message,
        };
        let mut e: *mut c_void = std::ptr::null_mut();
        // SAFETY: plain calls of the C API; every error is taken and freed.
        unsafe {
            let version = (api.api_version)(&mut e);
            let context = (api.create_context)(API_VERSION, &mut e);
            if let Some(m) = api.take_error(e) {
                return Err(device(format!("librealsense {version}: {m}")));
            }
            let pipeline = (api.create_pipeline)(context, &mut e);
            let config = (api.create_config)(&mut e);
            (api.config_enable_stream)(config, STREAM_POSE, 0, 0, 0, FORMAT_6DOF, 0, &mut e);
            if !cfg.serial.is_empty() {
                let serial = CString::new(cfg.serial.as_str())
                    .map_err(|_| device("a serial with a NUL byte".into()))?;
                (api.config_enable_device)(config, serial.as_ptr(), &mut e);
            }
            if let Some(m) = api.take_error(e) {
                (api.delete_config)(config);
                return Err(device(m));
            }
            let profile = (api.pipeline_start_with_config)(pipeline, config, &mut e);
            (api.delete_config)(config);
            if let Some(m) = api.take_error(e) {
                (api.delete_pipeline)(pipeline);
                (api.delete_context)(context);
                return Err(device(format!(
                    "no T265 pose stream{}: {m} (is the camera plugged in? `rs-enumerate-devices` lists it)",
                    if cfg.serial.is_empty() {
                        String::new()
                    } else {
                        format!(" for serial {}", cfg.serial)
                    }
                )));
            }
            Ok(T265Source {
                _lib: lib,
                api,
                context,
                pipeline,
                profile,
                counters: PoseCounters::default(),
                version,
                name: cfg.library.clone(),
            })
        }
    }

    /// The pose of one frame, if it is a pose frame, and when it was measured.
    fn pose_of(&self, frame: *mut c_void) -> Option<(Rs2Pose, Option<u64>)> {
        let mut pose = Rs2Pose::default();
        let mut e: *mut c_void = std::ptr::null_mut();
        // SAFETY: `frame` is a live frame of this pipeline.
        unsafe { (self.api.pose_data)(frame, &mut pose, &mut e) };
        self.api
            .take_error(e)
            .is_none()
            .then(|| (pose, self.measured_ns(frame)))
    }

    /// When `frame` was measured, ns since the Unix epoch, if its clock is the host's.
    fn measured_ns(&self, frame: *mut c_void) -> Option<u64> {
        let mut e: *mut c_void = std::ptr::null_mut();
        // SAFETY: `frame` is a live frame of this pipeline.
        let domain = unsafe { (self.api.timestamp_domain)(frame, &mut e) };
        if self.api.take_error(e).is_some()
            || !matches!(domain, TIMESTAMP_SYSTEM_TIME | TIMESTAMP_GLOBAL_TIME)
        {
            return None;
        }
        // SAFETY: as above; the timestamp is in ms.
        let ms = unsafe { (self.api.timestamp)(frame, &mut e) };
        (self.api.take_error(e).is_none() && ms.is_finite() && ms > 0.0)
            .then_some((ms * 1e6) as u64)
    }

    /// The newest pose of a frameset (or of a single frame), and when it was measured.
    fn newest_pose(&self, frames: *mut c_void) -> Option<(Rs2Pose, Option<u64>)> {
        let mut e: *mut c_void = std::ptr::null_mut();
        // SAFETY: `frames` is a live frame; extracted frames are released here.
        unsafe {
            let n = (self.api.embedded_frames_count)(frames, &mut e);
            if self.api.take_error(e).is_some() {
                return self.pose_of(frames);
            }
            let mut newest = None;
            for i in 0..n {
                let f = (self.api.extract_frame)(frames, i, &mut e);
                if self.api.take_error(e).is_none() && !f.is_null() {
                    newest = self.pose_of(f).or(newest);
                    (self.api.release_frame)(f);
                }
            }
            newest
        }
    }
}

/// A T265 pose as the pose reader takes it.
pub fn sample_of(p: &Rs2Pose) -> PoseSample {
    let v = |v: Rs2Vector| [f64::from(v.x), f64::from(v.y), f64::from(v.z)];
    let q = p.rotation;
    PoseSample {
        translation: v(p.translation),
        rotation: [q.x, q.y, q.z, q.w].map(f64::from),
        velocity: v(p.velocity),
        angular_velocity: v(p.angular_velocity),
        tracker_confidence: p.tracker_confidence.min(3) as u8,
    }
}

impl PoseSource for T265Source {
    fn poll(&mut self, now_ns: u64) -> Result<Option<PoseReading>, PoseSourceError> {
        let mut newest = None;
        loop {
            let mut frames: *mut c_void = std::ptr::null_mut();
            let mut e: *mut c_void = std::ptr::null_mut();
            // SAFETY: non-blocking poll of a started pipeline; the frameset is released.
            let got = unsafe { (self.api.poll_for_frames)(self.pipeline, &mut frames, &mut e) };
            if let Some(message) = self.api.take_error(e) {
                return Err(PoseSourceError::Device {
                    what: format!("T265 ({})", self.name),
                    message,
                });
            }
            if got == 0 || frames.is_null() {
                return Ok(newest);
            }
            if let Some((p, measured)) = self.newest_pose(frames) {
                self.counters.accepted += 1;
                newest = Some(PoseReading {
                    pose: Pose::Camera(sample_of(&p)),
                    age_ns: measured.map(|t| now_ns.saturating_sub(t)),
                });
            } else {
                self.counters.malformed += 1;
            }
            // SAFETY: released once.
            unsafe { (self.api.release_frame)(frames) };
        }
    }

    fn counters(&self) -> PoseCounters {
        self.counters
    }

    fn describe(&self) -> String {
        format!(
            "T265 through {} (librealsense API {}): {} poses read",
            self.name, self.version, self.counters.accepted
        )
    }
}

impl Drop for T265Source {
    fn drop(&mut self) {
        let mut e: *mut c_void = std::ptr::null_mut();
        // SAFETY: stopped and deleted once, in the order the API asks.
        unsafe {
            (self.api.pipeline_stop)(self.pipeline, &mut e);
            self.api.take_error(e);
            (self.api.delete_pipeline_profile)(self.profile);
            (self.api.delete_pipeline)(self.pipeline);
            (self.api.delete_context)(self.context);
        }
    }
}
