//! Reads an ArduPilot DataFlash log (`.BIN`, what the flight controller writes to its SD card:
//! AP_Logger's file backend) into its records, as pymavlink's DFReader does.
//!
//! The format describes itself. Each record is `0xA3 0x95 TYPE` and a payload whose length
//! the type's FMT record gives (the length counts the three header bytes). FMT (type 128) has a
//! fixed layout (`BBnNZ`: type, length, name, format characters, comma-separated column
//! names, 89 bytes in all), and the log opens with the FMT of FMT itself. FMTU gives each
//! column a unit (an id into the UNIT records' labels); a FMT can come in the middle of a log
//! (AP_Logger writes a message's format when it first writes the message).
//!
//! Our own reader, not a crate: ardupilot-binlog 0.2.0 reads a clean log as DFReader does, but
//! says nothing of the bytes it skips or of a last record cut short, and panics (capacity
//! overflow) on a FMT that declares a length under 3; dflog 0.2.0 needs rustc 1.98 and does not
//! count the bytes it skips between records (docs/dataflash_reader.md).
//!
//! Corruption: DataFlash has no checksum, so a record is taken wherever a header with a known
//! type stands and its payload fits; elsewhere the reader moves one byte on (as DFReader does)
//! and counts the byte as skipped. A FMT whose length does not match its format characters, or
//! that has a character ArduPilot does not define, is not taken (counted in `bad_formats`). A
//! record that would run past the end of the bytes is the truncated end (`truncated`).
//! Nothing here panics on any input (fuzz target `dataflash`).

use std::collections::HashMap;

/// The two bytes every record starts with.
pub const HEADER: [u8; 2] = [0xA3, 0x95];
/// FMT's record type.
const FMT_TYPE: u8 = 0x80;
/// FMT's record length (header included).
const FMT_LEN: usize = 89;
/// FMT's own format characters.
const FMT_CHARS: &[u8] = b"BBnNZ";

/// Size of one field of format character `c`, bytes (None: not a DataFlash format character).
pub fn field_size(c: u8) -> Option<usize> {
    Some(match c {
        b'b' | b'B' | b'M' => 1,
        b'h' | b'H' | b'c' | b'C' | b'g' => 2,
        b'i' | b'I' | b'e' | b'E' | b'L' | b'f' | b'n' => 4,
        b'q' | b'Q' | b'd' => 8,
        b'N' => 16,
        b'Z' | b'a' => 64,
        _ => return None,
    })
}

/// One message type, as its FMT record declares it.
#[derive(Debug, Clone, PartialEq)]
pub struct Format {
    /// Record type byte.
    pub kind: u8,
    /// Record length, header included, bytes.
    pub len: usize,
    /// Message name (up to 4 characters).
    pub name: String,
    /// Format characters, one per column.
    pub chars: Vec<u8>,
    /// Column names.
    pub columns: Vec<String>,
    /// Unit label of each column, from FMTU and UNIT (empty where the log gives none).
    pub units: Vec<String>,
    /// Payload offset of each column.
    offsets: Vec<usize>,
}

impl Format {
    /// The FMT of FMT.
    fn fmt() -> Format {
        Format::new(
            FMT_TYPE,
            FMT_LEN,
            "FMT",
            FMT_CHARS,
            "Type,Length,Name,Format,Columns",
        )
        .unwrap_or_else(|| unreachable!("FMT's own layout is consistent"))
    }

    /// A format, if `chars` are DataFlash characters whose sizes add up to `len` - 3.
    fn new(kind: u8, len: usize, name: &str, chars: &[u8], columns: &str) -> Option<Format> {
        let mut offsets = Vec::with_capacity(chars.len());
        let mut at = 0;
        for &c in chars {
            offsets.push(at);
            at += field_size(c)?;
        }
        if len < 3 || at != len - 3 {
            return None;
        }
        let columns: Vec<String> = columns.split(',').map(|s| s.trim().to_string()).collect();
        Some(Format {
            kind,
            len,
            name: name.to_string(),
            chars: chars.to_vec(),
            units: vec![String::new(); chars.len()],
            columns,
            offsets,
        })
    }

    /// Index of column `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns
            .iter()
            .take(self.chars.len())
            .position(|c| c == name)
    }
}

/// A decoded field.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// b B h H i I M q.
    Int(i64),
    /// Q.
    UInt(u64),
    /// f d g, and the scaled integers: c C e E (x 0.01), L (x 1e-7, degrees).
    Float(f64),
    /// n N Z, up to the first NUL.
    Text(String),
    /// a: 32 int16.
    Array(Vec<i16>),
}

impl Value {
    /// The value as a number (None for text and arrays).
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Int(v) => Some(v as f64),
            Value::UInt(v) => Some(v as f64),
            Value::Float(v) => Some(v),
            Value::Text(_) | Value::Array(_) => None,
        }
    }
}

fn le<const N: usize>(b: &[u8]) -> Option<[u8; N]> {
    b.get(..N)?.try_into().ok()
}

/// A binary16 float's value.
fn half(bits: u16) -> f64 {
    let sign = if bits & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = i32::from((bits >> 10) & 0x1F);
    let frac = f64::from(bits & 0x3FF);
    sign * match exp {
        0 => frac * 2f64.powi(-24),
        31 if frac == 0.0 => f64::INFINITY,
        31 => f64::NAN,
        e => (1.0 + frac / 1024.0) * 2f64.powi(e - 15),
    }
}

fn text(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

/// Decodes one field of character `c` from the start of `b` (None if `b` is too short).
fn decode(c: u8, b: &[u8]) -> Option<Value> {
    Some(match c {
        b'b' => Value::Int(i64::from(i8::from_le_bytes(le(b)?))),
        b'B' | b'M' => Value::Int(i64::from(*b.first()?)),
        b'h' => Value::Int(i64::from(i16::from_le_bytes(le(b)?))),
        b'H' => Value::Int(i64::from(u16::from_le_bytes(le(b)?))),
        b'i' => Value::Int(i64::from(i32::from_le_bytes(le(b)?))),
        b'I' => Value::Int(i64::from(u32::from_le_bytes(le(b)?))),
        b'q' => Value::Int(i64::from_le_bytes(le(b)?)),
        b'Q' => Value::UInt(u64::from_le_bytes(le(b)?)),
        b'f' => Value::Float(f64::from(f32::from_le_bytes(le(b)?))),
        b'd' => Value::Float(f64::from_le_bytes(le(b)?)),
        b'g' => Value::Float(half(u16::from_le_bytes(le(b)?))),
        b'c' => Value::Float(f64::from(i16::from_le_bytes(le(b)?)) * 0.01),
        b'C' => Value::Float(f64::from(u16::from_le_bytes(le(b)?)) * 0.01),
        b'e' => Value::Float(f64::from(i32::from_le_bytes(le(b)?)) * 0.01),
        b'E' => Value::Float(f64::from(u32::from_le_bytes(le(b)?)) * 0.01),
        b'L' => Value::Float(f64::from(i32::from_le_bytes(le(b)?)) * 1e-7),
        b'n' => Value::Text(text(b.get(..4)?)),
        b'N' => Value::Text(text(b.get(..16)?)),
        b'Z' => Value::Text(text(b.get(..64)?)),
        b'a' => Value::Array(
            b.get(..64)?
                .chunks_exact(2)
                .map(|p| i16::from_le_bytes([p[0], p[1]]))
                .collect(),
        ),
        _ => return None,
    })
}

/// One record: its format and payload.
#[derive(Debug, Clone, Copy)]
pub struct Record<'a> {
    /// The record's format.
    pub format: &'a Format,
    /// Byte offset of the record's header in the log.
    pub offset: usize,
    payload: &'a [u8],
}

impl Record<'_> {
    /// Column `name`'s value.
    pub fn get(&self, name: &str) -> Option<Value> {
        let i = self.format.column(name)?;
        decode(
            self.format.chars[i],
            self.payload.get(self.format.offsets[i]..)?,
        )
    }

    /// Column `name` as a number.
    pub fn f64(&self, name: &str) -> Option<f64> {
        self.get(name)?.as_f64()
    }

    /// Column `name` as text.
    pub fn text(&self, name: &str) -> Option<String> {
        match self.get(name)? {
            Value::Text(s) => Some(s),
            _ => None,
        }
    }

    /// TimeUS, us since boot.
    pub fn time_us(&self) -> Option<u64> {
        match self.get("TimeUS")? {
            Value::UInt(t) => Some(t),
            Value::Int(t) => u64::try_from(t).ok(),
            _ => None,
        }
    }

    /// Column `name`'s unit label (empty when the log gives none).
    pub fn unit(&self, name: &str) -> &str {
        self.format
            .column(name)
            .and_then(|i| self.format.units.get(i))
            .map_or("", String::as_str)
    }
}

/// The record cut short by the end of the bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Truncated {
    /// Offset of its header.
    pub offset: usize,
    /// Its message name.
    pub name: String,
    /// Bytes present.
    pub have: usize,
    /// Bytes its format needs.
    pub need: usize,
}

/// What the reader met besides whole records.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Integrity {
    /// Records read.
    pub records: usize,
    /// Bytes that were not part of any record (corruption, resynchronised on the next header).
    pub skipped_bytes: usize,
    /// Stretches of skipped bytes.
    pub skipped_runs: usize,
    /// Offset of the first skipped byte.
    pub first_skip: Option<usize>,
    /// FMT records not taken (length and characters disagree, or an unknown character).
    pub bad_formats: usize,
    /// The last record, cut short by the end of the file.
    pub truncated: Option<Truncated>,
    /// Bytes in the log.
    pub bytes: usize,
}

/// A log's records in file order.
#[derive(Debug, Clone)]
pub struct DataFlash<'a> {
    bytes: &'a [u8],
    formats: Vec<Format>,
    /// (index into `formats`, offset of the header).
    records: Vec<(usize, usize)>,
    /// What was skipped or cut.
    pub integrity: Integrity,
}

/// Whether `bytes` start as a DataFlash log does (a record header).
pub fn looks_like_dataflash(bytes: &[u8]) -> bool {
    bytes.starts_with(&HEADER)
}

impl<'a> DataFlash<'a> {
    /// Reads the records of `bytes` (never fails: what is not a record is counted).
    pub fn read(bytes: &'a [u8]) -> DataFlash<'a> {
        let mut formats = vec![Format::fmt()];
        // Format in force for each type byte (index into `formats`).
        let mut by_type: [Option<usize>; 256] = [None; 256];
        by_type[usize::from(FMT_TYPE)] = Some(0);
        let mut records = Vec::new();
        let mut integ = Integrity {
            bytes: bytes.len(),
            ..Integrity::default()
        };
        let mut in_skip = false;
        let mut at = 0usize;
        while at < bytes.len() {
            let rest = &bytes[at..];
            let known = match rest {
                [0xA3, 0x95, kind, ..] => by_type[usize::from(*kind)],
                _ => None,
            };
            let Some(fi) = known else {
                // A header cut by the end, or not a header.
                if rest.len() < 3 && HEADER.starts_with(rest) {
                    integ.truncated = Some(Truncated {
                        offset: at,
                        name: String::new(),
                        have: rest.len(),
                        need: 3,
                    });
                    break;
                }
                if !in_skip {
                    integ.skipped_runs += 1;
                    integ.first_skip.get_or_insert(at);
                }
                in_skip = true;
                integ.skipped_bytes += 1;
                at += 1;
                continue;
            };
            let len = formats[fi].len;
            let Some(record) = rest.get(..len) else {
                integ.truncated = Some(Truncated {
                    offset: at,
                    name: formats[fi].name.clone(),
                    have: rest.len(),
                    need: len,
                });
                break;
            };
            in_skip = false;
            if fi == 0 {
                match parse_fmt(&record[3..]) {
                    Some(f) if f.kind == FMT_TYPE => {
                        // The log's own FMT of FMT must be the fixed one.
                        if f.len != FMT_LEN || f.chars != FMT_CHARS {
                            integ.bad_formats += 1;
                        }
                    }
                    Some(f) => {
                        by_type[usize::from(f.kind)] = Some(formats.len());
                        formats.push(f);
                    }
                    None => integ.bad_formats += 1,
                }
            }
            records.push((fi, at));
            integ.records += 1;
            at += len;
        }
        let mut log = DataFlash {
            bytes,
            formats,
            records,
            integrity: integ,
        };
        log.apply_units();
        log
    }

    /// Fills each format's column units from the FMTU and UNIT records.
    fn apply_units(&mut self) {
        let mut labels: HashMap<u8, String> = HashMap::new();
        let mut fmtu: Vec<(u8, String)> = Vec::new();
        for r in self.records() {
            match r.format.name.as_str() {
                "UNIT" => {
                    if let (Some(id), Some(label)) = (r.f64("Id"), r.text("Label")) {
                        // The id is a character stored as an int8.
                        labels.insert(id as i64 as u8, label);
                    }
                }
                "FMTU" => {
                    if let (Some(kind), Some(ids)) = (r.f64("FmtType"), r.text("UnitIds")) {
                        fmtu.push((kind as u8, ids));
                    }
                }
                _ => {}
            }
        }
        for (kind, ids) in fmtu {
            for f in self.formats.iter_mut().filter(|f| f.kind == kind) {
                for (i, id) in ids.bytes().enumerate().take(f.units.len()) {
                    if let Some(label) = labels.get(&id) {
                        f.units[i] = label.clone();
                    }
                }
            }
        }
    }

    /// Every record, in file order.
    pub fn records(&self) -> impl Iterator<Item = Record<'_>> + '_ {
        self.records.iter().map(move |&(fi, at)| {
            let format = &self.formats[fi];
            Record {
                format,
                offset: at,
                payload: &self.bytes[at + 3..at + format.len],
            }
        })
    }

    /// The records of message `name`, in file order.
    pub fn messages<'s>(&'s self, name: &'s str) -> impl Iterator<Item = Record<'s>> + 's {
        self.records().filter(move |r| r.format.name == name)
    }

    /// The format of message `name` (the last one declared).
    pub fn format(&self, name: &str) -> Option<&Format> {
        self.formats.iter().rev().find(|f| f.name == name)
    }
}

/// A FMT payload's format, if it is a usable one.
fn parse_fmt(p: &[u8]) -> Option<Format> {
    let kind = *p.first()?;
    let len = usize::from(*p.get(1)?);
    let name = text(p.get(2..6)?);
    let chars_field = p.get(6..22)?;
    let end = chars_field
        .iter()
        .position(|&c| c == 0)
        .unwrap_or(chars_field.len());
    let columns = text(p.get(22..86)?);
    if name.is_empty() {
        return None;
    }
    Format::new(kind, len, &name, &chars_field[..end], &columns)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A FMT record declaring `kind` as `name` with `chars` and `columns`.
    pub(crate) fn fmt_record(kind: u8, name: &str, chars: &str, columns: &str) -> Vec<u8> {
        let len: usize = 3 + chars
            .bytes()
            .map(|c| field_size(c).unwrap_or(0))
            .sum::<usize>();
        let mut r = vec![0xA3, 0x95, FMT_TYPE, kind, len as u8];
        let mut put = |s: &str, n: usize| {
            let mut b = s.as_bytes().to_vec();
            b.resize(n, 0);
            r.extend_from_slice(&b);
        };
        put(name, 4);
        put(chars, 16);
        put(columns, 64);
        r
    }

    fn fmt_of_fmt() -> Vec<u8> {
        fmt_record(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
    }

    fn record(kind: u8, payload: &[u8]) -> Vec<u8> {
        let mut r = vec![0xA3, 0x95, kind];
        r.extend_from_slice(payload);
        r
    }

    #[test]
    fn every_format_character_decodes_with_its_scaling() {
        // A FMT holds at most 16 format characters: two messages for the 21.
        let mut log = fmt_of_fmt();
        log.extend(fmt_record(
            0x90,
            "ALL",
            "bBhHiIfdnNZcCeEL",
            "b,B,h,H,i,I,f,d,n,N,Z,c,C,e,E,L",
        ));
        log.extend(fmt_record(0x91, "ALL2", "MqQag", "M,q,Q,a,g"));
        let mut p = Vec::new();
        p.extend((-5i8).to_le_bytes());
        p.push(250);
        p.extend((-300i16).to_le_bytes());
        p.extend(60000u16.to_le_bytes());
        p.extend((-70000i32).to_le_bytes());
        p.extend(4_000_000_000u32.to_le_bytes());
        p.extend(1.5f32.to_le_bytes());
        p.extend((-2.25f64).to_le_bytes());
        p.extend(b"ATT\0");
        let mut n16 = b"SERVO1_FUNCTION".to_vec();
        n16.resize(16, 0);
        p.extend(n16);
        let mut z = b"ArduRover V4.7.0-dev".to_vec();
        z.resize(64, 0);
        p.extend(z);
        p.extend((-4550i16).to_le_bytes());
        p.extend(35999u16.to_le_bytes());
        p.extend((-123456i32).to_le_bytes());
        p.extend(123456u32.to_le_bytes());
        p.extend(360_664_000i32.to_le_bytes());
        log.extend(record(0x90, &p));
        let mut p = Vec::new();
        p.push(10);
        p.extend((-9_000_000_000i64).to_le_bytes());
        p.extend(u64::MAX.to_le_bytes());
        for k in 0..32i16 {
            p.extend((k * -3).to_le_bytes());
        }
        p.extend(0x3E00u16.to_le_bytes()); // 1.5 as binary16
        log.extend(record(0x91, &p));
        let df = DataFlash::read(&log);
        assert_eq!(df.integrity.skipped_bytes, 0);
        assert_eq!(df.integrity.truncated, None);
        let r = df.messages("ALL").next().expect("the record");
        let r2 = df.messages("ALL2").next().expect("the second record");
        let f = |c: &str| r.f64(c).or_else(|| r2.f64(c)).expect(c);
        assert_eq!(f("b"), -5.0);
        assert_eq!(f("B"), 250.0);
        assert_eq!(f("h"), -300.0);
        assert_eq!(f("H"), 60000.0);
        assert_eq!(f("i"), -70000.0);
        assert_eq!(f("I"), 4e9);
        assert_eq!(f("f"), 1.5);
        assert_eq!(f("d"), -2.25);
        assert_eq!(r.text("n").as_deref(), Some("ATT"));
        assert_eq!(r.text("N").as_deref(), Some("SERVO1_FUNCTION"));
        assert_eq!(r.text("Z").as_deref(), Some("ArduRover V4.7.0-dev"));
        assert!((f("c") + 45.5).abs() < 1e-12);
        assert!((f("C") - 359.99).abs() < 1e-9);
        assert!((f("e") + 1234.56).abs() < 1e-9);
        assert!((f("E") - 1234.56).abs() < 1e-9);
        assert!((f("L") - 36.0664).abs() < 1e-12);
        assert_eq!(f("M"), 10.0);
        assert_eq!(f("q"), -9e9);
        assert_eq!(r2.get("Q"), Some(Value::UInt(u64::MAX)));
        match r2.get("a") {
            Some(Value::Array(a)) => assert_eq!((a.len(), a[31]), (32, -93)),
            other => panic!("{other:?}"),
        }
        assert_eq!(f("g"), 1.5);
    }

    #[test]
    fn garbage_is_skipped_counted_and_the_next_header_resyncs() {
        let mut log = fmt_of_fmt();
        log.extend(fmt_record(0x90, "TST", "QB", "TimeUS,V"));
        log.extend(record(0x90, &[1, 0, 0, 0, 0, 0, 0, 0, 7]));
        log.extend([0x55; 10]);
        // A header of an undeclared type is not a record either.
        log.extend([0xA3, 0x95, 0x91]);
        log.extend(record(0x90, &[2, 0, 0, 0, 0, 0, 0, 0, 8]));
        let df = DataFlash::read(&log);
        let v: Vec<f64> = df.messages("TST").filter_map(|r| r.f64("V")).collect();
        assert_eq!(v, [7.0, 8.0]);
        assert_eq!(df.integrity.skipped_bytes, 13);
        assert_eq!(df.integrity.skipped_runs, 1);
        assert_eq!(df.integrity.first_skip, Some(89 * 2 + 12));
        assert_eq!(df.integrity.truncated, None);
    }

    #[test]
    fn a_record_cut_by_the_end_is_the_truncation() {
        let mut log = fmt_of_fmt();
        log.extend(fmt_record(0x90, "TST", "QB", "TimeUS,V"));
        log.extend(record(0x90, &[1, 0, 0, 0, 0, 0, 0, 0, 7]));
        log.extend(&record(0x90, &[2, 0, 0, 0])[..]);
        let df = DataFlash::read(&log);
        assert_eq!(df.messages("TST").count(), 1);
        let t = df.integrity.truncated.expect("truncated");
        assert_eq!((t.name.as_str(), t.have, t.need), ("TST", 7, 12));
        // A lone first header byte at the very end is a cut record too.
        let mut log2 = fmt_of_fmt();
        log2.push(0xA3);
        assert!(DataFlash::read(&log2).integrity.truncated.is_some());
    }

    #[test]
    fn inconsistent_formats_are_not_taken() {
        let mut log = fmt_of_fmt();
        let mut bad = fmt_record(0x90, "BAD", "QB", "TimeUS,V");
        bad[4] = 2; // length 2: shorter than a header
        log.extend(bad);
        let mut odd = fmt_record(0x91, "ODD", "Qx", "TimeUS,V");
        odd[4] = 12;
        log.extend(odd);
        log.extend(record(0x90, &[0; 9]));
        let df = DataFlash::read(&log);
        assert_eq!(df.integrity.bad_formats, 2);
        assert!(df.format("BAD").is_none() && df.format("ODD").is_none());
        assert_eq!(df.integrity.skipped_bytes, 12);
    }
}
