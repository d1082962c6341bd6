//! librealsense's pipeline API with one T265 (serial `STANDIN`) whose pose stream moves
//! forward at 0.1 m/s (the camera's −z) and reports tracking confidence 0 on every 10th pose.
//! Its poses are stamped in global time (the host's clock), [`LATENCY_MS`] before they are
//! handed out; under serial `STANDIN-HWCLOCK` they carry the camera's own clock instead.

use std::ffi::{CStr, CString, c_char, c_int, c_void};

const API_VERSION: c_int = 25301;

/// How long before it is handed out a pose was measured, ms.
pub const LATENCY_MS: f64 = 20.0;
/// `RS2_TIMESTAMP_DOMAIN_HARDWARE_CLOCK` and `…_GLOBAL_TIME`.
const HARDWARE_CLOCK: c_int = 0;
const GLOBAL_TIME: c_int = 2;

#[repr(C)]
#[derive(Clone, Copy, Default)]
pub struct Vector {
    x: f32,
    y: f32,
    z: f32,
}

#[repr(C)]
#[derive(Clone, Copy, Default)]
pub struct Quaternion {
    x: f32,
    y: f32,
    z: f32,
    w: f32,
}

#[repr(C)]
#[derive(Clone, Copy, Default)]
pub struct Pose {
    translation: Vector,
    velocity: Vector,
    acceleration: Vector,
    rotation: Quaternion,
    angular_velocity: Vector,
    angular_acceleration: Vector,
    tracker_confidence: u32,
    mapper_confidence: u32,
}

pub struct Config {
    pose: bool,
    serial: Option<String>,
}

pub struct Pipeline {
    started: bool,
    /// The timestamp domain of its frames.
    domain: c_int,
    poses: u64,
    /// A pose is ready at every other poll: the reader drains the queue each tick.
    drained: bool,
}

/// A frameset holding one pose frame, or the pose frame itself.
pub struct Frame {
    pose: Option<Pose>,
    /// ms, in `domain`.
    stamp_ms: f64,
    domain: c_int,
    inner: Option<Box<Frame>>,
}

type Err = *mut *mut c_void;

fn fail(e: Err, message: &str) {
    if !e.is_null() {
        let m = CString::new(message).expect("no NUL");
        unsafe { *e = Box::into_raw(Box::new(m)).cast() };
    }
}

#[unsafe(no_mangle)]
pub extern "C" fn rs2_get_api_version(_e: Err) -> c_int {
    API_VERSION
}

#[unsafe(no_mangle)]
pub extern "C" fn rs2_create_context(version: c_int, e: Err) -> *mut c_void {
    if version / 100 != API_VERSION / 100 {
        fail(e, "API version mismatch");
        return std::ptr::null_mut();
    }
    Box::into_raw(Box::new(0u8)).cast()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_delete_context(c: *mut c_void) {
    if !c.is_null() {
        drop(unsafe { Box::from_raw(c.cast::<u8>()) });
    }
}

#[unsafe(no_mangle)]
pub extern "C" fn rs2_create_pipeline(_c: *mut c_void, _e: Err) -> *mut c_void {
    Box::into_raw(Box::new(Pipeline {
        started: false,
        domain: GLOBAL_TIME,
        poses: 0,
        drained: false,
    }))
    .cast()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_delete_pipeline(p: *mut c_void) {
    drop(unsafe { Box::from_raw(p.cast::<Pipeline>()) });
}

#[unsafe(no_mangle)]
pub extern "C" fn rs2_create_config(_e: Err) -> *mut c_void {
    Box::into_raw(Box::new(Config {
        pose: false,
        serial: None,
    }))
    .cast()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_delete_config(c: *mut c_void) {
    drop(unsafe { Box::from_raw(c.cast::<Config>()) });
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_config_enable_stream(
    c: *mut c_void,
    stream: c_int,
    _index: c_int,
    _w: c_int,
    _h: c_int,
    format: c_int,
    _fps: c_int,
    e: Err,
) {
    if stream == 8 && format == 18 {
        unsafe { &mut *c.cast::<Config>() }.pose = true;
    } else {
        fail(e, "the stand-in T265 has a pose stream (6DOF) only");
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_config_enable_device(c: *mut c_void, serial: *const c_char, _e: Err) {
    let s = unsafe { CStr::from_ptr(serial) }
        .to_string_lossy()
        .into_owned();
    unsafe { &mut *c.cast::<Config>() }.serial = Some(s);
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_pipeline_start_with_config(
    p: *mut c_void,
    c: *mut c_void,
    e: Err,
) -> *mut c_void {
    let c = unsafe { &*c.cast::<Config>() };
    let domain = match c.serial.as_deref() {
        None | Some("STANDIN") => GLOBAL_TIME,
        Some("STANDIN-HWCLOCK") => HARDWARE_CLOCK,
        Some(_) => 0,
    };
    if !c.pose
        || c.serial
            .as_deref()
            .is_some_and(|s| !s.starts_with("STANDIN"))
    {
        fail(e, "No device connected");
        return std::ptr::null_mut();
    }
    let p = unsafe { &mut *p.cast::<Pipeline>() };
    (p.started, p.domain) = (true, domain);
    Box::into_raw(Box::new(0u8)).cast()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_delete_pipeline_profile(p: *mut c_void) {
    if !p.is_null() {
        drop(unsafe { Box::from_raw(p.cast::<u8>()) });
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_pipeline_stop(p: *mut c_void, _e: Err) {
    unsafe { &mut *p.cast::<Pipeline>() }.started = false;
}

/// A new pose, then nothing until the next poll (the reader polls until nothing is left).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_pipeline_poll_for_frames(
    p: *mut c_void,
    out: *mut *mut c_void,
    e: Err,
) -> c_int {
    let p = unsafe { &mut *p.cast::<Pipeline>() };
    if !p.started {
        fail(e, "pipeline not started");
        return 0;
    }
    p.drained = !p.drained;
    if !p.drained {
        return 0;
    }
    p.poses += 1;
    let t = p.poses as f32 * 0.005;
    let pose = Pose {
        translation: Vector {
            x: 0.0,
            y: 0.0,
            z: -0.1 * t,
        },
        velocity: Vector {
            x: 0.0,
            y: 0.0,
            z: -0.1,
        },
        rotation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        },
        tracker_confidence: if p.poses % 10 == 0 { 0 } else { 3 },
        mapper_confidence: 3,
        ..Pose::default()
    };
    let stamp_ms = match p.domain {
        GLOBAL_TIME => {
            let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH);
            now.expect("after 1970").as_secs_f64() * 1e3 - LATENCY_MS
        }
        _ => p.poses as f64 * 5.0,
    };
    let inner = Frame {
        pose: Some(pose),
        stamp_ms,
        domain: p.domain,
        inner: None,
    };
    let set = Frame {
        pose: None,
        stamp_ms,
        domain: inner.domain,
        inner: Some(Box::new(inner)),
    };
    unsafe { *out = Box::into_raw(Box::new(set)).cast() };
    1
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_embedded_frames_count(f: *mut c_void, e: Err) -> c_int {
    let f = unsafe { &*f.cast::<Frame>() };
    if f.inner.is_none() {
        fail(e, "not a composite frame");
        return 0;
    }
    1
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_extract_frame(f: *mut c_void, _i: c_int, _e: Err) -> *mut c_void {
    let f = unsafe { &*f.cast::<Frame>() };
    let inner = f.inner.as_ref().expect("a frameset");
    Box::into_raw(Box::new(Frame {
        inner: None,
        ..**inner
    }))
    .cast()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_get_frame_timestamp(f: *const c_void, _e: Err) -> f64 {
    unsafe { &*f.cast::<Frame>() }.stamp_ms
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_get_frame_timestamp_domain(f: *const c_void, _e: Err) -> c_int {
    unsafe { &*f.cast::<Frame>() }.domain
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_pose_frame_get_pose_data(f: *const c_void, out: *mut Pose, e: Err) {
    match unsafe { &*f.cast::<Frame>() }.pose {
        Some(p) => unsafe { *out = p },
        None => fail(e, "not a pose frame"),
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_release_frame(f: *mut c_void) {
    drop(unsafe { Box::from_raw(f.cast::<Frame>()) });
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_get_error_message(e: *const c_void) -> *const c_char {
    unsafe { &*e.cast::<CString>() }.as_ptr()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn rs2_free_error(e: *mut c_void) {
    drop(unsafe { Box::from_raw(e.cast::<CString>()) });
}
