//! Stand-ins for HEBI's C library (a group of modules answering feedback) and librealsense
//! (a T265 pose stream with confidence), exporting the functions `hal::hebi` and
//! `hal::pose::realsense` load, so their code paths run in tests. Nothing here touches the
//! network or a device. `standin_*` functions let a test see what the backend asked.

#![allow(clippy::missing_safety_doc)]

mod hebi;
mod realsense;
