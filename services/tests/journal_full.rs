//! The journal on a full disk (one test in this binary: it limits the size of files this
//! process may write, RLIMIT_FSIZE). The append fails with a no-space error, what was journaled
//! is intact, and appending resumes once there is room.

use services::journal::{Journal, Record};

fn record(i: u32) -> Record {
    Record {
        increment: 1,
        index: i,
        last: false,
        tick: u64::from(i),
        base_gait: vec![0.25; 72],
        ubar: vec![0.5; 72],
        y: vec![0.75; 92],
    }
}

fn set_file_size_limit(bytes: u64) {
    let lim = libc::rlimit {
        rlim_cur: bytes,
        rlim_max: libc::RLIM_INFINITY,
    };
    // SAFETY: plain syscalls on this process; SIGXFSZ ignored so that the write fails with
    // EFBIG instead of killing the process.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
        assert_eq!(libc::setrlimit(libc::RLIMIT_FSIZE, &lim), 0);
    }
}

#[test]
fn a_full_disk_fails_the_append_cleanly_and_journaling_resumes_when_space_returns() {
    let dir = services::testing::TempDir::new("aicgait-journal-full");
    let path = dir.join("j.jsonl");
    let (mut j, _) = Journal::open(&path).unwrap();
    j.append(&record(0)).unwrap();
    let one = j.len_bytes();
    set_file_size_limit(one * 3 + one / 2);
    j.append(&record(1)).unwrap();
    j.append(&record(2)).unwrap();
    let full = j.append(&record(3)).unwrap_err();
    assert!(full.is_no_space(), "{full}");
    assert!(full.to_string().contains("j.jsonl"), "{full}");
    // Nothing half written stays behind.
    assert_eq!(std::fs::metadata(&path).unwrap().len(), 3 * one);
    set_file_size_limit(libc::RLIM_INFINITY);
    j.append(&record(3)).unwrap();
    drop(j);
    let (_, r) = Journal::open(&path).unwrap();
    assert_eq!(r.records, (0..4).map(record).collect::<Vec<_>>());
    assert_eq!(r.dropped_bytes, 0);
}
