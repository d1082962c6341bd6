//! The shell's view of iceoryx2: one node per process, typed streams whose quality of service is
//! fixed in one place ([`Stream`]), and one wake-up event per process.
//!
//! Every frame stream is a publish-subscribe service; sending on it also notifies the event
//! service `aicgait/wake/<process>` of each process that reads it, so a process waits on a
//! single [`Wake`] whatever it is waiting for (shared/notes/iceoryx2.md: pub-sub plus an event
//! service of its own to wake the reader).
//!
//! ```no_run
//! use ipc_schema::{Process, frames::Tick};
//! use services::stack::{bus::Bus, domain::Domain};
//! let domain = Domain::new("demo").unwrap();
//! let bus = Bus::open(&domain, Process::Clock).unwrap();
//! let ticks = bus.outbox::<Tick>(&[Process::Aic]).unwrap();
//! ticks.send(&Tick::default()).unwrap();
//! ```

use super::domain::Domain;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use ipc_schema::faults::{FaultRequest, FaultTable};
use ipc_schema::frames::{
    ModelFrame, MotorCommand, Odometry, PeriodSample, ServoFeedback, Tick, TickDone,
};
use ipc_schema::sim_frames::{CameraSample, JointTargets, SimJoints};
use ipc_schema::supervision::{AicStatus, Control, Heartbeat, LearnerStatus};
use ipc_schema::wire::Frame;
use ipc_schema::{Process, SCHEMA_VERSION, service};
use std::fmt::Debug;
use std::time::Duration;

/// A frame type and the service that carries it, with its quality of service. Every process
/// opens a service with these same settings, so opening never fails on a mismatch of ours.
pub trait Stream: Debug + Frame {
    /// The service's name.
    const SERVICE: &'static str;
    /// Frames a subscriber that connects late receives at once.
    const HISTORY: usize = 1;
    /// Frames a subscriber holds before the oldest is overwritten.
    const BUFFER: usize = 4;
    /// Publishers at most.
    const PUBLISHERS: usize = 2;
    /// Subscribers at most.
    const SUBSCRIBERS: usize = 4;
}

macro_rules! stream {
    ($t:ty, $name:expr $(, $k:ident = $v:expr)*) => {
        impl Stream for $t {
            const SERVICE: &'static str = $name;
            $(const $k: usize = $v;)*
        }
    };
}

// The recorder polls (it is never woken): every stream it records holds what it may fall
// behind by, 1024 frames of the loop's streams (10 s realtime, about 0.5 s lockstep).
// Ticks: the aic, the HAL, the recorder and tools that follow the clock (`fault list`, tests).
stream!(Tick, service::TICK, BUFFER = 1024, SUBSCRIBERS = 8);
// The HAL and the pose reader each tick; the recorder once its streams are open (a recording
// stack's first tick waits for it).
stream!(TickDone, service::TICK_DONE, BUFFER = 1024, PUBLISHERS = 3);
// The loop's streams let a tool's reader (a test, the recorder) fall 1024 ticks behind in
// lockstep without losing a frame; their own readers take every frame as it comes.
stream!(ServoFeedback, service::SERVO_FEEDBACK, BUFFER = 1024);
stream!(Odometry, service::ODOMETRY, BUFFER = 1024);
stream!(MotorCommand, service::MOTOR_COMMAND, BUFFER = 1024);
stream!(AicStatus, service::AIC_STATE, BUFFER = 256, SUBSCRIBERS = 8);
stream!(
    LearnerStatus,
    service::LEARNER_STATE,
    BUFFER = 64,
    SUBSCRIBERS = 8
);
// The increment's samples stay in the service's history, so a restarted learner recovers them.
stream!(
    PeriodSample,
    service::PERIOD_SAMPLE,
    HISTORY = 512,
    BUFFER = 512
);
stream!(ModelFrame, service::WORLD_MODEL, HISTORY = 1, BUFFER = 2);
stream!(JointTargets, service::JOINT_TARGETS, BUFFER = 1024);
stream!(SimJoints, service::SIM_JOINTS, BUFFER = 1024);
stream!(CameraSample, service::CAMERA, BUFFER = 1024);
stream!(
    Heartbeat,
    service::HEARTBEAT,
    HISTORY = 1,
    BUFFER = 64,
    PUBLISHERS = 8,
    SUBSCRIBERS = 8
);
// Operators' commands wake their readers at once; what must survive a restart is kept in the
// state directory by `gaitctl` (see `client`).
stream!(
    Control,
    service::CONTROL,
    HISTORY = 0,
    BUFFER = 16,
    PUBLISHERS = 8,
    SUBSCRIBERS = 8
);

// The clock's fault table: a (re)started HAL, pose reader or simulator finds the current one in
// the history; a process reads only the newest.
stream!(
    FaultTable,
    service::FAULTS,
    HISTORY = 1,
    BUFFER = 64,
    PUBLISHERS = 2,
    SUBSCRIBERS = 8
);
stream!(
    FaultRequest,
    service::FAULT_REQUEST,
    HISTORY = 0,
    BUFFER = 16,
    PUBLISHERS = 8,
    SUBSCRIBERS = 2
);

/// What iceoryx2 said, kept as the error's source.
pub type Source = Box<dyn std::error::Error + Send + Sync>;

/// Why a port, a send or a receive on the bus failed.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The process's node cannot be created.
    #[error("cannot create the iceoryx2 node of `{process}` in domain `{domain}`: {source}")]
    Node {
        /// The process.
        process: &'static str,
        /// Its domain.
        domain: String,
        /// What iceoryx2 said.
        source: Source,
    },
    #[error(
        "service `{service}` speaks schema version {theirs} (type `{their_type}`), this build speaks version {ours}: rebuild and restart every process of the stack together"
    )]
    /// The service exists with another schema version.
    SchemaMismatch {
        /// The service.
        service: &'static str,
        /// This build's version.
        ours: u32,
        /// The version the service was created with.
        theirs: String,
        /// Its payload's type name.
        their_type: String,
    },
    /// The service cannot be opened or created.
    #[error("cannot open service `{service}`: {source}")]
    Open {
        /// The service.
        service: String,
        /// What iceoryx2 said.
        source: Source,
    },
    /// A publisher, subscriber, notifier or listener cannot be created.
    #[error("cannot create a port on `{service}`: {source}")]
    Port {
        /// The service.
        service: String,
        /// What iceoryx2 said.
        source: Source,
    },
    /// A frame cannot be sent.
    #[error("cannot send on `{service}`: {source}")]
    Send {
        /// The service.
        service: &'static str,
        /// What iceoryx2 said.
        source: Source,
    },
    /// A frame cannot be received.
    #[error("cannot receive on `{service}`: {source}")]
    Receive {
        /// The service.
        service: &'static str,
        /// What iceoryx2 said.
        source: Source,
    },
}

/// One process's node in its domain: where its inboxes, outboxes and wake-up come from.
pub struct Bus {
    node: Node<ipc::Service>,
    domain: Domain,
}

fn service_name(name: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(name).map_err(|e| BusError::Open {
        service: name.into(),
        source: Box::new(e),
    })
}

impl Bus {
    /// The node of `process` in `domain`. Creating it removes the records of dead nodes of the
    /// domain, so a restarted process reconnects where its predecessor was SIGKILLed.
    pub fn open(domain: &Domain, process: Process) -> Result<Bus, BusError> {
        Self::open_named(domain, process.name())
    }

    /// A node for a tool (`gaitctl status`, a test) rather than a process of the stack.
    pub fn open_named(domain: &Domain, name: &'static str) -> Result<Bus, BusError> {
        let fail = |source: Source| BusError::Node {
            process: name,
            domain: domain.name().into(),
            source,
        };
        let node_name = NodeName::new(name).map_err(|e| fail(Box::new(e)))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&domain.iceoryx2_config())
            // ctrlc owns SIGINT/SIGTERM (shared/notes/iceoryx2.md, "Signals").
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| fail(Box::new(e)))?;
        Ok(Bus {
            node,
            domain: domain.clone(),
        })
    }

    /// Its domain.
    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    fn service<T: Stream>(
        &self,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
        BusError,
    > {
        let name = service_name(T::SERVICE)?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .history_size(T::HISTORY)
            .subscriber_max_buffer_size(T::BUFFER)
            .max_publishers(T::PUBLISHERS)
            .max_subscribers(T::SUBSCRIBERS)
            .max_nodes(32)
            .open_or_create()
            .map_err(|e| match e {
                PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::IncompatibleTypes,
                ) => self.schema_mismatch::<T>(&name),
                e => BusError::Open {
                    service: T::SERVICE.into(),
                    source: Box::new(e),
                },
            })
    }

    /// Names the version the existing service was created with.
    fn schema_mismatch<T: Stream>(&self, name: &ServiceName) -> BusError {
        let their_type = <ipc::Service as iceoryx2::service::Service>::details(
            name,
            self.node.config(),
            MessagingPattern::PublishSubscribe,
        )
        .ok()
        .flatten()
        .map(|d| {
            d.static_details
                .publish_subscribe()
                .message_type_details()
                .payload
                .type_name()
                .to_string()
        })
        .unwrap_or_else(|| "unknown".into());
        let theirs = their_type
            .rsplit_once("_v")
            .map_or("unknown".to_string(), |(_, v)| v.to_string());
        BusError::SchemaMismatch {
            service: T::SERVICE,
            ours: SCHEMA_VERSION,
            theirs,
            their_type,
        }
    }

    /// The event service `aicgait/wake/<name>`, with its settings fixed here once.
    fn wake_service(
        &self,
        name: &str,
    ) -> Result<
        (
            iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
            String,
        ),
        BusError,
    > {
        let wake = format!("{}{name}", service::WAKE_PREFIX);
        let factory = self
            .node
            .service_builder(&service_name(&wake)?)
            .event()
            .max_notifiers(32)
            .max_listeners(4)
            .max_nodes(32)
            .open_or_create()
            .map_err(|e| BusError::Port {
                service: wake.clone(),
                source: Box::new(e),
            })?;
        Ok((factory, wake))
    }

    fn notifier(&self, to: &str) -> Result<Notifier<ipc::Service>, BusError> {
        let (factory, wake) = self.wake_service(to)?;
        factory
            .notifier_builder()
            .create()
            .map_err(|e| BusError::Port {
                service: wake,
                source: Box::new(e),
            })
    }

    /// A publisher of `T` that also wakes the processes `wakes`.
    pub fn outbox<T: Stream>(&self, wakes: &[Process]) -> Result<Outbox<T>, BusError> {
        self.outbox_waking(&wakes.iter().map(|p| p.name()).collect::<Vec<_>>())
    }

    /// As [`Bus::outbox`], waking listeners by name (a tool's own [`Wake`]).
    pub fn outbox_waking<T: Stream>(&self, wakes: &[&str]) -> Result<Outbox<T>, BusError> {
        let publisher = self
            .service::<T>()?
            .publisher_builder()
            .create()
            .map_err(|e| BusError::Port {
                service: T::SERVICE.into(),
                source: Box::new(e),
            })?;
        let notifiers = wakes
            .iter()
            .map(|w| self.notifier(w))
            .collect::<Result<_, _>>()?;
        Ok(Outbox {
            publisher,
            notifiers,
        })
    }

    /// A subscriber of `T`.
    pub fn inbox<T: Stream>(&self) -> Result<Inbox<T>, BusError> {
        let subscriber = self
            .service::<T>()?
            .subscriber_builder()
            .buffer_size(T::BUFFER)
            .create()
            .map_err(|e| BusError::Port {
                service: T::SERVICE.into(),
                source: Box::new(e),
            })?;
        Ok(Inbox { subscriber })
    }

    /// The wake-up event of `name` (a process name, or a tool's own).
    pub fn wake(&self, name: &str) -> Result<Wake, BusError> {
        let (factory, wake) = self.wake_service(name)?;
        let listener = factory
            .listener_builder()
            .create()
            .map_err(|e| BusError::Port {
                service: wake,
                source: Box::new(e),
            })?;
        Ok(Wake { listener })
    }
}

/// A publisher of `T` and the wake-ups of its readers.
pub struct Outbox<T: Stream> {
    publisher: Publisher<ipc::Service, T, ()>,
    notifiers: Vec<Notifier<ipc::Service>>,
}

impl<T: Stream> Outbox<T> {
    /// Publishes a copy of `frame`, stamped with its publish time, and wakes its readers. A
    /// reader that is not there (dead, restarting) is not an error: the frame waits in the
    /// service for its successor.
    pub fn send(&self, frame: &T) -> Result<(), BusError> {
        let fail = |source: Source| BusError::Send {
            service: T::SERVICE,
            source,
        };
        let mut stamped = *frame;
        stamped.set_publish_ns(unix_ns());
        self.publisher
            .send_copy(stamped)
            .map_err(|e| fail(Box::new(e)))?;
        for n in &self.notifiers {
            let _ = n.notify();
        }
        Ok(())
    }
}

impl<T: Stream> Outbox<T> {
    /// Connects subscribers that appeared since the last send and hands them the history. A
    /// publisher does this only when it sends; one that is idle while peers (re)start must call
    /// it, or a late reader never sees the frame it waits for.
    pub fn refresh(&self) {
        let _ = self.publisher.update_connections();
    }
}

/// Now, ns since the Unix epoch (CLOCK_REALTIME through the vDSO: no system call): frames'
/// publish times and a recording's log times.
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Now, ms since the Unix epoch: the freeze drills' times.
pub fn unix_ms() -> u64 {
    unix_ns() / 1_000_000
}

/// A subscriber of `T`.
pub struct Inbox<T: Stream> {
    subscriber: Subscriber<ipc::Service, T, ()>,
}

impl<T: Stream> Inbox<T> {
    /// The oldest frame not yet received, copied out.
    pub fn try_recv(&self) -> Result<Option<T>, BusError> {
        match self.subscriber.receive() {
            Ok(Some(s)) => Ok(Some(*s)),
            Ok(None) => Ok(None),
            Err(e) => Err(BusError::Receive {
                service: T::SERVICE,
                source: Box::new(e),
            }),
        }
    }

    /// Copies the oldest frame not yet received into `out` (for frames too large to move on the
    /// stack); false if there was none.
    pub fn recv_into(&self, out: &mut T) -> Result<bool, BusError> {
        match self.subscriber.receive() {
            Ok(Some(s)) => {
                *out = *s;
                Ok(true)
            }
            Ok(None) => Ok(false),
            Err(e) => Err(BusError::Receive {
                service: T::SERVICE,
                source: Box::new(e),
            }),
        }
    }

    /// The newest frame, dropping older ones.
    pub fn latest(&self) -> Result<Option<T>, BusError> {
        let mut last = None;
        while let Some(f) = self.try_recv()? {
            last = Some(f);
        }
        Ok(last)
    }
}

/// A process's wake-up event (`aicgait/wake/<process>`).
pub struct Wake {
    listener: Listener<ipc::Service>,
}

impl Wake {
    /// The listener, to attach to a WaitSet.
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    /// Takes every pending wake-up without blocking (after a WaitSet returned), so the next
    /// wait blocks until a new one.
    pub fn drain(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    /// Waits until some sender wakes this process, or `timeout`. Spurious returns are fine:
    /// callers look at their inboxes after every return.
    pub fn wait(&self, timeout: Duration) {
        let _ = self.listener.timed_wait(|_| {}, timeout);
    }
}
