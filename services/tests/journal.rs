//! The babbling journal: records come back exactly; a torn or damaged tail is cut off and
//! reported, never misread; appends go on after it.

use services::journal::{Journal, Record};
use services::testing::TempDir;

fn dir(name: &str) -> TempDir {
    TempDir::new(&format!("aicgait-journal-{name}"))
}

fn record(i: u32) -> Record {
    let f = f64::from(i);
    Record {
        increment: 1 + i / 10,
        index: i % 10,
        last: i % 10 == 9,
        tick: 249 + 125 * u64::from(i),
        base_gait: vec![0.1 * f, -0.0, 1e-300],
        ubar: vec![f.sin(), f.cos(), 1.0 / 3.0],
        y: vec![f.exp(), -f, f64::MIN_POSITIVE],
    }
}

fn write(path: &std::path::Path, n: u32) -> Vec<u8> {
    let (mut j, _) = Journal::open(path).unwrap();
    for i in 0..n {
        j.append(&record(i)).unwrap();
    }
    std::fs::read(path).unwrap()
}

#[test]
fn records_come_back_bit_for_bit() {
    let d = dir("roundtrip");
    let path = d.join("j.jsonl");
    write(&path, 25);
    let (_, r) = Journal::open(&path).unwrap();
    assert_eq!(r.records, (0..25).map(record).collect::<Vec<_>>());
    assert_eq!((r.dropped_bytes, r.dropped_reason), (0, None));
}

#[test]
fn a_torn_tail_is_cut_off_and_appending_goes_on() {
    let d = dir("torn");
    let path = d.join("j.jsonl");
    let bytes = write(&path, 5);
    let cut = bytes.len() - 40;
    std::fs::write(&path, &bytes[..cut]).unwrap();
    let (mut j, r) = Journal::open(&path).unwrap();
    assert_eq!(r.records, (0..4).map(record).collect::<Vec<_>>());
    assert!(r.dropped_reason.unwrap().contains("record 5 is incomplete"));
    let whole = bytes.len()
        - (bytes.len()
            - bytes[..bytes.len() - 1]
                .iter()
                .rposition(|&b| b == b'\n')
                .unwrap()
            - 1);
    assert_eq!(r.dropped_bytes as usize, cut - whole);
    j.append(&record(4)).unwrap();
    drop(j);
    assert_eq!(
        std::fs::read(&path).unwrap(),
        bytes,
        "the same file as if never torn"
    );
}

#[test]
fn a_flipped_byte_fails_its_record_and_ends_what_is_trusted() {
    let d = dir("flip");
    let path = d.join("j.jsonl");
    let mut bytes = write(&path, 6);
    let lines: Vec<usize> = bytes
        .iter()
        .enumerate()
        .filter(|(_, b)| **b == b'\n')
        .map(|(i, _)| i)
        .collect();
    // A digit inside record 3's numbers.
    let at = (lines[1] + 60..lines[2])
        .find(|&i| bytes[i].is_ascii_digit())
        .unwrap();
    bytes[at] = if bytes[at] == b'9' {
        b'1'
    } else {
        bytes[at] + 1
    };
    std::fs::write(&path, &bytes).unwrap();
    let (_, r) = Journal::open(&path).unwrap();
    assert_eq!(r.records, (0..2).map(record).collect::<Vec<_>>());
    let why = r.dropped_reason.unwrap();
    assert!(why.contains("record 3"), "{why}");
    assert_eq!(
        std::fs::metadata(&path).unwrap().len() as usize,
        lines[1] + 1
    );
}
