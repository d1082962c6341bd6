//! HEBI X-series modules (the Daisy) through HEBI's C library (`libhebi.so.2`, 2.x), loaded
//! at run time. A group made from the robot file's family and module names; each tick one
//! group command of positions (a limp joint's position left unset, so its module stops
//! driving) with a command lifetime, so the modules stop on their own if the stack dies; then
//! the next group feedback, mapped to the joints by the group's order.
//!
//! libhebi 2.x exposes commands and feedback as field tables (`hebiCommandGetReference`,
//! `hebiFeedbackGetReference`) whose layout its metadata gives; the setters of HEBI's C++ API
//! are written over those here in the same way.

use crate::loader::{LibraryError, Loaded};
use crate::robot::backends::HebiConfig;
use crate::servo::{
    JointReading, JointState, ProbedServo, ServoBus, ServoBusError, ServoCommand, ServoErrors,
    StopPolicy, TickReport,
};
use std::ffi::{CString, c_char, c_float, c_int, c_void};

/// `HebiStatusSuccess`.
const SUCCESS: c_int = 0;
/// `HebiCommandHighResAnglePosition`, `HebiFeedbackHighResAnglePosition`.
const POSITION: usize = 0;
/// `HebiFeedbackFloatVoltage`.
const VOLTAGE: usize = 2;
/// `HebiFeedbackFloatVelocity`.
const VELOCITY: usize = 3;
/// `HebiFeedbackFloatEffort`.
const EFFORT: usize = 4;
/// `HebiFeedbackFloatBoardTemperature`.
const TEMPERATURE: usize = 0;

/// `HebiHighResAngleStruct`: whole revolutions and the rest, rad.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HighResAngle {
    /// Whole turns.
    pub revolutions: i64,
    /// rad within the turn.
    pub offset: c_float,
}

impl HighResAngle {
    /// An angle, rad.
    pub fn of(rad: f64) -> Self {
        let turns = (rad / std::f64::consts::TAU).floor();
        HighResAngle {
            revolutions: turns as i64,
            offset: (rad - turns * std::f64::consts::TAU) as c_float,
        }
    }

    /// Back to rad.
    pub fn rad(&self) -> f64 {
        self.revolutions as f64 * std::f64::consts::TAU + f64::from(self.offset)
    }
}

/// `HebiCommandRef` / `HebiFeedbackRef`: pointers into one module's field tables.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct FieldRef {
    /// Has-bits, 32 a word.
    pub message_bitfield: *mut i32,
    /// Float fields.
    pub float_fields: *mut c_float,
    /// High-resolution angles.
    pub high_res_angle_fields: *mut HighResAngle,
    rest: [*mut c_void; 9],
}

impl Default for FieldRef {
    fn default() -> Self {
        FieldRef {
            message_bitfield: std::ptr::null_mut(),
            float_fields: std::ptr::null_mut(),
            high_res_angle_fields: std::ptr::null_mut(),
            rest: [std::ptr::null_mut(); 9],
        }
    }
}

/// `HebiCommandMetadata` / `HebiFeedbackMetadata`: counts, then has-bit offsets per type.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct Metadata {
    /// Fields per type (float, high-res angle, vector3f, quaternion, uint64, enum, bool,
    /// numbered float, io, led, string, flag).
    pub counts: [u32; 12],
    /// The first has-bit of each type, same order.
    pub bit_offsets: [u32; 12],
    pointers: [*const u32; 4],
    /// Has-bits in all.
    pub bit_count: u32,
}

impl Metadata {
    fn has(&self, r: &FieldRef, kind: usize, index: usize) -> bool {
        let bit = self.bit_offsets[kind] as usize + index;
        // SAFETY: `bit` < bit_count: within the table the reference points to.
        unsafe { *r.message_bitfield.add(bit / 32) & (1 << (bit % 32)) != 0 }
    }

    fn set(&self, r: &FieldRef, kind: usize, index: usize, on: bool) {
        let bit = self.bit_offsets[kind] as usize + index;
        // SAFETY: as in `has`; the command's table is ours to write.
        unsafe {
            let w = r.message_bitfield.add(bit / 32);
            if on {
                *w |= 1 << (bit % 32);
            } else {
                *w &= !(1 << (bit % 32));
            }
        }
    }
}

const FLOAT: usize = 0;
const ANGLE: usize = 1;

type Ptr = *mut c_void;

struct Api {
    version: unsafe extern "C" fn(*mut c_int, *mut c_int, *mut c_int) -> c_int,
    lookup_create: unsafe extern "C" fn(*const *const c_char, usize) -> Ptr,
    lookup_release: unsafe extern "C" fn(Ptr),
    group_from_names: unsafe extern "C" fn(
        Ptr,
        *const *const c_char,
        usize,
        *const *const c_char,
        usize,
        i32,
    ) -> Ptr,
    group_size: unsafe extern "C" fn(Ptr) -> usize,
    group_release: unsafe extern "C" fn(Ptr),
    set_lifetime: unsafe extern "C" fn(Ptr, i32) -> c_int,
    set_feedback_hz: unsafe extern "C" fn(Ptr, c_float) -> c_int,
    command_create: unsafe extern "C" fn(usize) -> Ptr,
    command_module: unsafe extern "C" fn(Ptr, usize) -> Ptr,
    command_release: unsafe extern "C" fn(Ptr),
    command_ref: unsafe extern "C" fn(Ptr, *mut FieldRef),
    command_meta: unsafe extern "C" fn(*mut Metadata),
    send_command: unsafe extern "C" fn(Ptr, Ptr) -> c_int,
    feedback_create: unsafe extern "C" fn(usize) -> Ptr,
    feedback_module: unsafe extern "C" fn(Ptr, usize) -> Ptr,
    feedback_release: unsafe extern "C" fn(Ptr),
    feedback_ref: unsafe extern "C" fn(Ptr, *mut FieldRef),
    feedback_meta: unsafe extern "C" fn(*mut Metadata),
    next_feedback: unsafe extern "C" fn(Ptr, Ptr, i32) -> c_int,
}

const EXPECTED: &str = "HEBI's C library 2.x (libhebi.so.2)";

impl Api {
    fn load(lib: &Loaded) -> Result<Self, LibraryError> {
        // SAFETY: each type is the C signature in HEBI's hebi.h (2.x).
        unsafe {
            Ok(Api {
                version: lib.function("hebiGetLibraryVersion")?,
                lookup_create: lib.function("hebiLookupCreate")?,
                lookup_release: lib.function("hebiLookupRelease")?,
                group_from_names: lib.function("hebiGroupCreateFromNames")?,
                group_size: lib.function("hebiGroupGetSize")?,
                group_release: lib.function("hebiGroupRelease")?,
                set_lifetime: lib.function("hebiGroupSetCommandLifetime")?,
                set_feedback_hz: lib.function("hebiGroupSetFeedbackFrequencyHz")?,
                command_create: lib.function("hebiGroupCommandCreate")?,
                command_module: lib.function("hebiGroupCommandGetModuleCommand")?,
                command_release: lib.function("hebiGroupCommandRelease")?,
                command_ref: lib.function("hebiCommandGetReference")?,
                command_meta: lib.function("hebiCommandGetMetadata")?,
                send_command: lib.function("hebiGroupSendCommand")?,
                feedback_create: lib.function("hebiGroupFeedbackCreate")?,
                feedback_module: lib.function("hebiGroupFeedbackGetModuleFeedback")?,
                feedback_release: lib.function("hebiGroupFeedbackRelease")?,
                feedback_ref: lib.function("hebiFeedbackGetReference")?,
                feedback_meta: lib.function("hebiFeedbackGetMetadata")?,
                next_feedback: lib.function("hebiGroupGetNextFeedback")?,
            })
        }
    }
}

/// HEBI's library version (`hebiGetLibraryVersion`), loading only that: no lookup, nothing on
/// the network.
///
/// ```no_run
/// let (major, minor, revision) = hal::hebi::library_version("libhebi.so.2").unwrap();
/// assert_eq!(major, 2);
/// ```
pub fn library_version(library: &str) -> Result<(i32, i32, i32), LibraryError> {
    let lib = Loaded::open("HEBI's C library", library, "servo_bus.library", EXPECTED)?;
    // SAFETY: `void hebiGetLibraryVersion(int32_t*, int32_t*, int32_t*)` (a status code in
    // some releases: the return value is not read).
    let f: unsafe extern "C" fn(*mut c_int, *mut c_int, *mut c_int) =
        unsafe { lib.function("hebiGetLibraryVersion")? };
    let (mut a, mut b, mut c) = (0, 0, 0);
    // SAFETY: three valid out-pointers.
    unsafe { f(&mut a, &mut b, &mut c) };
    Ok((a, b, c))
}

/// A group of HEBI modules as the robot's servo bus.
pub struct HebiBus {
    _lib: Loaded,
    api: Api,
    lookup: Ptr,
    group: Ptr,
    command: Ptr,
    feedback: Ptr,
    commands: Vec<FieldRef>,
    feedbacks: Vec<FieldRef>,
    command_meta: Metadata,
    feedback_meta: Metadata,
    cfg: HebiConfig,
    signs: Vec<(f64, f64)>,
    seen: Vec<(f64, f64)>,
    version: (i32, i32, i32),
}

// SAFETY: the group and its messages are used from one thread at a time (the HAL's loop).
unsafe impl Send for HebiBus {}

impl HebiBus {
    /// Loads the library, looks the modules up (on the machine's network: never in tests,
    /// where the stand-in library answers) and makes the group, with its command lifetime.
    pub fn open(cfg: &HebiConfig, maps: Vec<(f64, f64)>) -> Result<Self, ServoBusError> {
        let lib = Loaded::open(
            "HEBI's C library",
            &cfg.library,
            "servo_bus.library",
            EXPECTED,
        )
        .map_err(|e| backend(&cfg.library, e.to_string()))?;
        let api = Api::load(&lib).map_err(|e| backend(&cfg.library, e.to_string()))?;
        let c_names: Vec<CString> = cfg
            .names
            .iter()
            .map(|n| CString::new(n.as_str()).expect("validated"))
            .collect();
        let family = CString::new(cfg.family.as_str()).expect("validated");
        let families = [family.as_ptr()];
        let names: Vec<*const c_char> = c_names.iter().map(|n| n.as_ptr()).collect();
        let n = names.len();
        let (mut a, mut b, mut c) = (0, 0, 0);
        // SAFETY: calls of HEBI's C API with valid arguments; every object made here is
        // released in Drop.
        unsafe {
            (api.version)(&mut a, &mut b, &mut c);
            let lookup = (api.lookup_create)(std::ptr::null(), 0);
            let group = (api.group_from_names)(
                lookup,
                families.as_ptr(),
                1,
                names.as_ptr(),
                n,
                cfg.lookup_timeout_ms,
            );
            if group.is_null() {
                (api.lookup_release)(lookup);
                return Err(backend(
                    &cfg.family,
                    format!(
                        "no group of the {n} modules {}… of family `{}` within {} ms: are they powered and on this network? (`gaitctl hw probe`)",
                        cfg.names[0], cfg.family, cfg.lookup_timeout_ms
                    ),
                ));
            }
            if (api.set_lifetime)(group, cfg.command_lifetime_ms) != SUCCESS {
                return Err(backend(
                    &cfg.family,
                    "the command lifetime was refused".into(),
                ));
            }
            (api.set_feedback_hz)(group, 200.0);
            let size = (api.group_size)(group);
            if size != n {
                return Err(backend(
                    &cfg.family,
                    format!("a group of {size} modules, expected {n}"),
                ));
            }
            let command = (api.command_create)(n);
            let feedback = (api.feedback_create)(n);
            let mut commands = vec![FieldRef::default(); n];
            let mut feedbacks = vec![FieldRef::default(); n];
            for i in 0..n {
                (api.command_ref)((api.command_module)(command, i), &mut commands[i]);
                (api.feedback_ref)((api.feedback_module)(feedback, i), &mut feedbacks[i]);
            }
            let (mut command_meta, mut feedback_meta) = (Metadata::default(), Metadata::default());
            (api.command_meta)(&mut command_meta);
            (api.feedback_meta)(&mut feedback_meta);
            Ok(HebiBus {
                _lib: lib,
                api,
                lookup,
                group,
                command,
                feedback,
                commands,
                feedbacks,
                command_meta,
                feedback_meta,
                cfg: cfg.clone(),
                seen: vec![(f64::NAN, f64::NAN); n],
                signs: maps,
                version: (a, b, c),
            })
        }
    }

    fn set_position(&self, j: usize, joint: Option<f64>) {
        let r = &self.commands[j];
        match joint {
            Some(q) => {
                let (sign, offset) = self.signs[j];
                // SAFETY: the position is high-res angle field 0 of this module's command.
                unsafe {
                    *r.high_res_angle_fields.add(POSITION) = HighResAngle::of(sign * q + offset)
                };
                self.command_meta.set(r, ANGLE, POSITION, true);
            }
            None => self.command_meta.set(r, ANGLE, POSITION, false),
        }
    }

    fn float(&self, j: usize, field: usize) -> Option<f64> {
        let r = &self.feedbacks[j];
        // SAFETY: a float field of this module's feedback, read when its has-bit is set.
        self.feedback_meta
            .has(r, FLOAT, field)
            .then(|| f64::from(unsafe { *r.float_fields.add(field) }))
    }

    fn position(&self, j: usize) -> Option<f64> {
        let r = &self.feedbacks[j];
        let (sign, offset) = self.signs[j];
        // SAFETY: as `float`.
        self.feedback_meta
            .has(r, ANGLE, POSITION)
            .then(|| (unsafe { *r.high_res_angle_fields.add(POSITION) }.rad() - offset) * sign)
    }
}

fn backend(port: &str, message: String) -> ServoBusError {
    ServoBusError::Backend {
        port: port.into(),
        message,
    }
}

impl ServoBus for HebiBus {
    fn exchange(
        &mut self,
        command: &ServoCommand<'_>,
        readings: &mut [JointReading],
    ) -> Result<TickReport, ServoBusError> {
        for (j, &q) in command.targets.iter().enumerate() {
            let limp = command.torque_off & (1 << j) != 0;
            self.set_position(j, (!limp).then_some(q));
        }
        // SAFETY: the group and its command, made in `open`.
        if unsafe { (self.api.send_command)(self.group, self.command) } != SUCCESS {
            return Err(backend(
                &self.cfg.family,
                "the group command was not sent".into(),
            ));
        }
        for r in readings.iter_mut() {
            r.age_ticks = r.age_ticks.saturating_add(1);
        }
        let mut report = TickReport::default();
        // SAFETY: as above; waits at most the feedback timeout.
        let got = unsafe {
            (self.api.next_feedback)(self.group, self.feedback, self.cfg.feedback_timeout_ms)
        };
        if got != SUCCESS {
            report.timeouts = readings.len() as u32;
            return Ok(report);
        }
        for (j, r) in readings.iter_mut().enumerate() {
            let Some(position) = self.position(j) else {
                report.timeouts += 1;
                continue;
            };
            let sign = self.signs[j].0;
            *r = JointReading {
                state: JointState {
                    position,
                    velocity: self.float(j, VELOCITY).unwrap_or(0.0) * sign,
                    effort: self.float(j, EFFORT).unwrap_or(0.0) * sign,
                },
                age_ticks: 0,
                errors: ServoErrors::default(),
                shut_down: false,
            };
            self.seen[j] = (
                self.float(j, VOLTAGE).unwrap_or(f64::NAN),
                self.float(j, TEMPERATURE).unwrap_or(f64::NAN),
            );
            report.read += 1;
        }
        Ok(report)
    }

    fn read_all(&mut self, readings: &mut [JointReading]) -> Result<(), ServoBusError> {
        // SAFETY: as in `exchange`.
        let got = unsafe { (self.api.next_feedback)(self.group, self.feedback, 100) };
        for (j, r) in readings.iter_mut().enumerate() {
            let position = self.position(j).filter(|_| got == SUCCESS).ok_or_else(|| {
                backend(
                    &self.cfg.family,
                    format!("module {} gives no feedback", self.cfg.names[j]),
                )
            })?;
            r.state = JointState {
                position,
                velocity: 0.0,
                effort: 0.0,
            };
            r.age_ticks = 0;
        }
        Ok(())
    }

    fn enable(&mut self, _joints: u32) -> Result<(), ServoBusError> {
        // A module drives again with the next command that sets its position.
        Ok(())
    }

    fn stop(&mut self, policy: StopPolicy) -> Result<(), ServoBusError> {
        if policy == StopPolicy::TorqueOff {
            for j in 0..self.commands.len() {
                self.set_position(j, None);
            }
            // SAFETY: as in `exchange`.
            unsafe { (self.api.send_command)(self.group, self.command) };
        }
        // Hold: the last command holds for its lifetime, then the modules stop on their own.
        Ok(())
    }

    fn probe(&mut self) -> Result<Vec<ProbedServo>, ServoBusError> {
        // SAFETY: as in `exchange`.
        let got = unsafe { (self.api.next_feedback)(self.group, self.feedback, 100) };
        Ok((0..self.commands.len())
            .map(|j| {
                let answered = got == SUCCESS && self.position(j).is_some();
                ProbedServo {
                    joint: String::new(),
                    id: format!("{}/{}", self.cfg.family, self.cfg.names[j]),
                    model: if answered {
                        "HEBI module".into()
                    } else {
                        "no feedback".into()
                    },
                    firmware: String::new(),
                    voltage: self.float(j, VOLTAGE).unwrap_or(f64::NAN),
                    temperature: self.float(j, TEMPERATURE).unwrap_or(f64::NAN),
                    errors: ServoErrors::default(),
                }
            })
            .collect())
    }

    fn warnings(&mut self) -> Vec<String> {
        let (a, b, c) = self.version;
        (a != 2)
            .then(|| format!("HEBI library {a}.{b}.{c}: written against 2.x"))
            .into_iter()
            .collect()
    }
}

impl Drop for HebiBus {
    fn drop(&mut self) {
        // SAFETY: each object released once, messages before the group, the group before the
        // lookup.
        unsafe {
            (self.api.command_release)(self.command);
            (self.api.feedback_release)(self.feedback);
            (self.api.group_release)(self.group);
            (self.api.lookup_release)(self.lookup);
        }
    }
}
