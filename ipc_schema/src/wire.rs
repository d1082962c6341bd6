//! Frames as bytes, for a recording: every frame is `#[repr(C)]`, `Copy`, made of integers and
//! floats with no implicit padding (each file asserts its sizes), so its bytes are its value and
//! any bytes of the right length are some value of it.

use iceoryx2::prelude::ZeroCopySend;

/// A frame that can be stamped, recorded and read back.
///
/// ```
/// use ipc_schema::{frames::Tick, wire::Frame};
/// let mut t = Tick { k: 7, ..Tick::default() };
/// t.set_publish_ns(42);
/// let back = Tick::from_bytes(t.as_bytes()).unwrap();
/// assert_eq!((back.k, back.publish_ns()), (7, 42));
/// assert_eq!(Tick::frame_type(), "aicgait_Tick_v5");
/// assert!(Tick::from_bytes(&[0; 3]).is_none());
/// ```
pub trait Frame: ZeroCopySend + Copy + 'static {
    /// When it was sent (ns since the Unix epoch).
    fn publish_ns(&self) -> u64;
    /// Stamps it as sent at `ns`.
    fn set_publish_ns(&mut self, ns: u64);

    /// Its type name, `aicgait_<Type>_v<SCHEMA_VERSION>` (what iceoryx2 compares).
    fn frame_type() -> &'static str {
        // SAFETY: reading the name has no precondition; the trait marks it unsafe because a
        // wrong name would let iceoryx2 connect incompatible types.
        #[allow(unsafe_code)]
        unsafe {
            <Self as ZeroCopySend>::type_name()
        }
    }

    /// Its bytes, as shared memory carries them.
    fn as_bytes(&self) -> &[u8] {
        // SAFETY: a frame is plain data without padding (its size is asserted), so every byte
        // of it is initialised.
        #[allow(unsafe_code)]
        unsafe {
            std::slice::from_raw_parts((self as *const Self).cast::<u8>(), size_of::<Self>())
        }
    }

    /// The frame `bytes` hold (they need not be aligned), if they are exactly one.
    fn from_bytes(bytes: &[u8]) -> Option<Self> {
        (bytes.len() == size_of::<Self>()).then(|| {
            // SAFETY: the length is checked, and any bit pattern of integers and floats is a
            // valid frame.
            #[allow(unsafe_code)]
            unsafe {
                std::ptr::read_unaligned(bytes.as_ptr().cast::<Self>())
            }
        })
    }

    /// Copies `bytes` into `out` if they are exactly one frame (for frames too large to move
    /// through the stack); whether they were.
    fn from_bytes_into(bytes: &[u8], out: &mut Self) -> bool {
        if bytes.len() != size_of::<Self>() {
            return false;
        }
        // SAFETY: the length is checked, `out` is a frame of that size, and any bit pattern is
        // a valid frame.
        #[allow(unsafe_code)]
        unsafe {
            std::ptr::copy_nonoverlapping(
                bytes.as_ptr(),
                (out as *mut Self).cast::<u8>(),
                bytes.len(),
            );
        }
        true
    }
}

macro_rules! frames {
    ($($t:ty),* $(,)?) => {
        $(impl Frame for $t {
            fn publish_ns(&self) -> u64 {
                self.publish_ns
            }
            fn set_publish_ns(&mut self, ns: u64) {
                self.publish_ns = ns;
            }
        })*
    };
}

use crate::faults::{FaultRequest, FaultTable};
use crate::frames::{
    ModelFrame, MotorCommand, Odometry, PeriodSample, ServoFeedback, Tick, TickDone,
};
use crate::sim_frames::{CameraSample, JointTargets, SimJoints};
use crate::supervision::{AicStatus, Control, Heartbeat, LearnerStatus};

frames!(
    Tick,
    TickDone,
    ServoFeedback,
    Odometry,
    MotorCommand,
    PeriodSample,
    ModelFrame,
    JointTargets,
    SimJoints,
    CameraSample,
    Heartbeat,
    Control,
    AicStatus,
    LearnerStatus,
    FaultTable,
    FaultRequest,
);
