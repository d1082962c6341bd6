//! The bus's promises that need no running stack: a frame of another schema version is refused
//! with both versions named, and domains do not see each other.

use iceoryx2::prelude::*;
use ipc_schema::frames::Tick;
use services::stack::bus::{Bus, BusError};
use services::stack::domain::Domain;

/// A tick frame as a future build would define it.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("aicgait_Tick_v6")]
struct TickV6 {
    k: u64,
    t_ns: u64,
    p: u32,
    skipped: u32,
    publish_ns: u64,
    due: u64,
}

fn domain(name: &str) -> Domain {
    Domain::new(&format!("{name}-{}", std::process::id())).unwrap()
}

#[test]
fn a_process_of_another_schema_version_is_refused_with_both_versions_named() {
    let d = domain("schema");
    let cfg = d.iceoryx2_config();
    let node = NodeBuilder::new()
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let _newer = node
        .service_builder(&ServiceName::new(ipc_schema::service::TICK).unwrap())
        .publish_subscribe::<TickV6>()
        .history_size(1)
        .subscriber_max_buffer_size(4)
        .max_publishers(2)
        .max_subscribers(4)
        .max_nodes(32)
        .create()
        .unwrap();
    let bus = Bus::open(&d, ipc_schema::Process::Aic).unwrap();
    let err = bus.inbox::<Tick>().err().expect("refused");
    assert!(matches!(err, BusError::SchemaMismatch { .. }), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("schema version 6"), "{msg}");
    assert!(msg.contains("this build speaks version 5"), "{msg}");
    assert!(msg.contains("aicgait/tick"), "{msg}");
    drop((bus, _newer, node));
    d.remove_all().unwrap();
}

#[test]
fn domains_do_not_see_each_other() {
    let (a, b) = (domain("iso-a"), domain("iso-b"));
    let bus_a = Bus::open(&a, ipc_schema::Process::Clock).unwrap();
    let bus_b = Bus::open(&b, ipc_schema::Process::Aic).unwrap();
    let out = bus_a.outbox::<Tick>(&[]).unwrap();
    let inbox_b = bus_b.inbox::<Tick>().unwrap();
    let inbox_a = bus_a.inbox::<Tick>().unwrap();
    out.send(&Tick {
        k: 7,
        ..Tick::default()
    })
    .unwrap();
    assert_eq!(inbox_a.try_recv().unwrap().map(|t| t.k), Some(7));
    assert_eq!(inbox_b.try_recv().unwrap(), None);
    drop((out, inbox_a, inbox_b, bus_a, bus_b));
    for d in [a, b] {
        d.remove_all().unwrap();
        assert!(d.leftovers().is_empty());
    }
}

#[test]
fn domain_names_are_checked() {
    assert!(Domain::new("lab-1_a").is_ok());
    assert!(Domain::new(&"x".repeat(22)).is_ok());
    for bad in ["", "Upper", "with space", "a/b", &"x".repeat(23)] {
        let e = Domain::new(bad).unwrap_err();
        assert!(e.to_string().contains("expected 1 to 22"), "{e}");
    }
}
