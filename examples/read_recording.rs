//! Reading a recording with the library: every message of an MCAP file (or of a run's
//! directory), counted per channel, and the aic's last status decoded from its raw frame.
//!
//! ```sh
//! gaitctl sim tripod --seconds 5 --record tripod.mcap
//! cargo run --release -p services --example read_recording -- tripod.mcap
//! ```

use ipc_schema::supervision::AicStatus;
use ipc_schema::wire::Frame;
use services::record::channels::raw_topic;
use services::record::reader::{self, Item};
use std::collections::BTreeMap;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let run = std::env::args()
        .nth(1)
        .ok_or("usage: read_recording FILE.mcap|RUN_DIR")?;
    let mut per_channel: BTreeMap<String, u64> = BTreeMap::new();
    let mut last_status: Option<AicStatus> = None;
    let mut attachments = Vec::new();
    let status_topic = raw_topic::<AicStatus>();
    for file in reader::files_of(run.as_ref())? {
        let read = reader::read(&file, |item| match item {
            Item::Message { topic, data, .. } => {
                *per_channel.entry(topic.to_string()).or_default() += 1;
                if topic == status_topic {
                    last_status = AicStatus::from_bytes(data).or(last_status);
                }
            }
            Item::Attachment { name, .. } => attachments.push(name.to_string()),
            _ => {}
        })?;
        for s in read {
            match s.problems().as_slice() {
                [] => println!("{}: complete and intact", s.path.display()),
                problems => problems.iter().for_each(|p| println!("{p}")),
            }
        }
    }
    for (topic, n) in &per_channel {
        println!("{n:>8}  {topic}");
    }
    println!("attachments: {}", attachments.join(", "));
    match last_status {
        Some(s) => println!(
            "the aic's last status: tick {}, {} model(s), goal ({:.1}, {:.1}), {:.2} m to go",
            s.tick, s.models, s.goal[0], s.goal[1], s.goal_distance
        ),
        None => println!("no aic in this recording"),
    }
    Ok(())
}
