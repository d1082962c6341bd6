//! HEBI's group API over plain memory: modules whose position follows its command (a slew
//! of 0.05 rad per feedback), velocity and effort from that motion; feedback on request.

use std::ffi::{CStr, c_char, c_float, c_int, c_void};
use std::sync::atomic::{AtomicI32, Ordering};

static LIFETIME_MS: AtomicI32 = AtomicI32::new(-1);
static LOOKUPS: AtomicI32 = AtomicI32::new(0);

/// Has-bits and the float and high-res angle tables of one module's message.
#[repr(C)]
pub struct Message {
    bits: [i32; 4],
    floats: [c_float; 48],
    angles: [Angle; 4],
    other: [u64; 16],
}

#[repr(C)]
#[derive(Clone, Copy, Default)]
struct Angle {
    revolutions: i64,
    offset: c_float,
}

impl Angle {
    fn rad(&self) -> f64 {
        self.revolutions as f64 * std::f64::consts::TAU + f64::from(self.offset)
    }
    fn of(rad: f64) -> Self {
        let t = (rad / std::f64::consts::TAU).floor();
        Angle {
            revolutions: t as i64,
            offset: (rad - t * std::f64::consts::TAU) as c_float,
        }
    }
}

impl Default for Message {
    fn default() -> Self {
        Message {
            bits: [0; 4],
            floats: [0.0; 48],
            angles: [Angle::default(); 4],
            other: [0; 16],
        }
    }
}

#[repr(C)]
pub struct FieldRef {
    bits: *mut i32,
    floats: *mut c_float,
    angles: *mut Angle,
    rest: [*mut c_void; 9],
}

#[repr(C)]
pub struct Metadata {
    counts: [u32; 12],
    offsets: [u32; 12],
    pointers: [*const u32; 4],
    bit_count: u32,
}

const FLOATS: u32 = 48;
const ANGLE_BIT: usize = FLOATS as usize;

fn has_angle(m: &Message) -> bool {
    m.bits[ANGLE_BIT / 32] & (1 << (ANGLE_BIT % 32)) != 0
}

pub struct Group {
    positions: Vec<f64>,
    targets: Vec<Option<f64>>,
    velocities: Vec<f64>,
}

pub struct GroupMessage {
    modules: Vec<Message>,
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiGetLibraryVersion(
    a: *mut c_int,
    b: *mut c_int,
    c: *mut c_int,
) -> c_int {
    unsafe { (*a, *b, *c) = (2, 0, 0) };
    0
}

#[unsafe(no_mangle)]
pub extern "C" fn hebiLookupCreate(_ifaces: *const *const c_char, _n: usize) -> *mut c_void {
    LOOKUPS.fetch_add(1, Ordering::Relaxed);
    Box::into_raw(Box::new(0u8)).cast()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiLookupRelease(l: *mut c_void) {
    drop(unsafe { Box::from_raw(l.cast::<u8>()) });
}

/// The family `hexapod` with modules named base*, shoulder*, elbow*: found; anything else not.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiGroupCreateFromNames(
    _lookup: *mut c_void,
    families: *const *const c_char,
    num_families: usize,
    names: *const *const c_char,
    num_names: usize,
    _timeout_ms: i32,
) -> *mut c_void {
    let s = |p: *const c_char| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned();
    let fams: Vec<String> = (0..num_families)
        .map(|i| s(unsafe { *families.add(i) }))
        .collect();
    let ok = fams == ["hexapod"]
        && (0..num_names).all(|i| {
            let n = s(unsafe { *names.add(i) });
            ["base", "shoulder", "elbow"]
                .iter()
                .any(|p| n.starts_with(p))
        });
    if !ok {
        return std::ptr::null_mut();
    }
    Box::into_raw(Box::new(Group {
        positions: vec![0.0; num_names],
        targets: vec![None; num_names],
        velocities: vec![0.0; num_names],
    }))
    .cast()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiGroupGetSize(g: *mut c_void) -> usize {
    unsafe { &*g.cast::<Group>() }.positions.len()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiGroupRelease(g: *mut c_void) {
    drop(unsafe { Box::from_raw(g.cast::<Group>()) });
}

#[unsafe(no_mangle)]
pub extern "C" fn hebiGroupSetCommandLifetime(_g: *mut c_void, ms: i32) -> c_int {
    if ms < 0 {
        return 1;
    }
    LIFETIME_MS.store(ms, Ordering::Relaxed);
    0
}

#[unsafe(no_mangle)]
pub extern "C" fn hebiGroupSetFeedbackFrequencyHz(_g: *mut c_void, _hz: c_float) -> c_int {
    0
}

fn message(n: usize) -> *mut c_void {
    Box::into_raw(Box::new(GroupMessage {
        modules: (0..n).map(|_| Message::default()).collect(),
    }))
    .cast()
}

#[unsafe(no_mangle)]
pub extern "C" fn hebiGroupCommandCreate(n: usize) -> *mut c_void {
    message(n)
}

#[unsafe(no_mangle)]
pub extern "C" fn hebiGroupFeedbackCreate(n: usize) -> *mut c_void {
    message(n)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiGroupCommandGetModuleCommand(m: *mut c_void, i: usize) -> *mut c_void {
    (&mut unsafe { &mut *m.cast::<GroupMessage>() }.modules[i] as *mut Message).cast()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiGroupFeedbackGetModuleFeedback(
    m: *mut c_void,
    i: usize,
) -> *mut c_void {
    unsafe { hebiGroupCommandGetModuleCommand(m, i) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiGroupCommandRelease(m: *mut c_void) {
    drop(unsafe { Box::from_raw(m.cast::<GroupMessage>()) });
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiGroupFeedbackRelease(m: *mut c_void) {
    unsafe { hebiGroupCommandRelease(m) }
}

unsafe fn reference(m: *mut c_void, out: *mut FieldRef) {
    let m = unsafe { &mut *m.cast::<Message>() };
    unsafe {
        *out = FieldRef {
            bits: m.bits.as_mut_ptr(),
            floats: m.floats.as_mut_ptr(),
            angles: m.angles.as_mut_ptr(),
            rest: [m.other.as_mut_ptr().cast(); 9],
        }
    };
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiCommandGetReference(m: *mut c_void, out: *mut FieldRef) {
    unsafe { reference(m, out) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiFeedbackGetReference(m: *mut c_void, out: *mut FieldRef) {
    unsafe { reference(m, out) }
}

unsafe fn metadata(out: *mut Metadata) {
    let mut counts = [0u32; 12];
    let mut offsets = [0u32; 12];
    (counts[0], counts[1]) = (FLOATS, 4);
    offsets[1] = FLOATS;
    unsafe {
        *out = Metadata {
            counts,
            offsets,
            pointers: [std::ptr::null(); 4],
            bit_count: 128,
        }
    };
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiCommandGetMetadata(out: *mut Metadata) {
    unsafe { metadata(out) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiFeedbackGetMetadata(out: *mut Metadata) {
    unsafe { metadata(out) }
}

/// Modules take their new targets; one whose position is unset stops driving.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiGroupSendCommand(g: *mut c_void, c: *mut c_void) -> c_int {
    let (g, c) = unsafe { (&mut *g.cast::<Group>(), &*c.cast::<GroupMessage>()) };
    for (t, m) in g.targets.iter_mut().zip(&c.modules) {
        *t = has_angle(m).then(|| m.angles[0].rad());
    }
    0
}

/// One feedback period (5 ms): each module moves toward its target; position, velocity,
/// effort, voltage and temperature are set.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn hebiGroupGetNextFeedback(
    g: *mut c_void,
    f: *mut c_void,
    _timeout_ms: i32,
) -> c_int {
    let (g, f) = unsafe { (&mut *g.cast::<Group>(), &mut *f.cast::<GroupMessage>()) };
    for i in 0..g.positions.len() {
        let before = g.positions[i];
        if let Some(t) = g.targets[i] {
            g.positions[i] += (t - before).clamp(-0.05, 0.05);
        }
        g.velocities[i] = (g.positions[i] - before) / 0.005;
        let m = &mut f.modules[i];
        m.angles[0] = Angle::of(g.positions[i]);
        m.floats[0] = 30.0; // board temperature, °C
        m.floats[2] = 24.0; // voltage, V
        m.floats[3] = g.velocities[i] as c_float;
        m.floats[4] = g.targets[i].map_or(0.0, |t| 2.0 * (t - g.positions[i])) as c_float;
        m.bits = [0; 4];
        for bit in [0usize, 2, 3, 4, ANGLE_BIT] {
            m.bits[bit / 32] |= 1 << (bit % 32);
        }
    }
    0
}

/// The command lifetime the backend set last (−1: never).
#[unsafe(no_mangle)]
pub extern "C" fn standin_hebi_command_lifetime_ms() -> i32 {
    LIFETIME_MS.load(Ordering::Relaxed)
}

/// Lookups made (each one would query the network on a real library).
#[unsafe(no_mangle)]
pub extern "C" fn standin_hebi_lookups() -> i32 {
    LOOKUPS.load(Ordering::Relaxed)
}
