//! Fuzz target: the DataFlash (`.BIN`) reader of `sailmpc identify` (src/identify/dataflash.rs,
//! src/identify/bin_log.rs) on any bytes. Checked: it never panics; every byte is accounted
//! for (in a record, skipped, or in the cut last record); every record lies within the bytes
//! and every column of every record decodes; and the whole `.BIN` path (`parse_bin`) returns
//! a log or a refusal.
//!
//! Seeds (fuzz/corpus/dataflash/): real logs of ArduPilot Rover's SITL sailboat cut down with
//! tools/cut_dataflash.py --lean (the manoeuvre's 0.5 s from 100 s with every message identify
//! reads; the AUTO mission's 4 s thinned), and the first with 40 bytes overwritten in the
//! middle and its last 9 bytes cut.
#![no_main]

use libfuzzer_sys::fuzz_target;

use sailmpc::identify::{parse_bin, DataFlash};

fuzz_target!(|data: &[u8]| {
    let df = DataFlash::read(data);
    let i = &df.integrity;
    let mut in_records = 0;
    let mut count = 0;
    for r in df.records() {
        assert!(r.offset + r.format.len <= data.len());
        in_records += r.format.len;
        count += 1;
        for c in &r.format.columns {
            let _ = r.get(c);
        }
        let _ = r.time_us();
    }
    assert_eq!(count, i.records);
    let cut = i.truncated.as_ref().map_or(0, |t| t.have);
    assert_eq!(in_records + i.skipped_bytes + cut, data.len());
    match parse_bin(data) {
        Ok(bin) => {
            let _ = bin.summary();
        }
        Err(e) => {
            let _ = e.to_string();
        }
    }
});
