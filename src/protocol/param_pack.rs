//! `@PARAM/param.pck`, the parameter file ArduPilot serves over MAVLink FTP, packed from a
//! [`ParamStore`]: the same bytes ArduPilot's `AP_Filesystem_Param` produces
//! (libraries/AP_Filesystem/AP_Filesystem_Param.cpp), so MAVProxy (pymavlink's
//! `ftp_param_decode`) and QGroundControl download every parameter in one burst.
//!
//! The layout, all little-endian:
//! - header: `u16 magic` (0x671B, or 0x671C when asked `withdefaults=1`), `u16 num_params`,
//!   `u16 total_params`;
//! - per parameter: a byte `type | flags << 4` (type INT8=1, INT16=2, INT32=3, FLOAT=4; flag
//!   bit 0: the default follows the value), a byte `common_len | (name_len - 1) << 4` (bytes of
//!   the name shared with the previous entry's, then the length of the rest), the rest of the
//!   name, the value, and the default when flagged;
//! - zero bytes before an entry are padding: ArduPilot pads so that a value never crosses a
//!   read block (the size of the first read), so a block read again to fill a gap is the same.
//!
//! Pure: a store and a query in, bytes out; no sockets, no FTP (that is [`super::ftp`]).

use crate::params::{ParamKind, ParamStore, NAME_MAX};

/// The header's magic for a file without defaults.
pub const MAGIC: u16 = 0x671B;
/// The header's magic when `withdefaults=1` was asked for.
pub const MAGIC_WITH_DEFAULTS: u16 = 0x671C;
/// Bytes of the header.
pub const HEADER_LEN: usize = 6;
/// The file's name inside the `@PARAM` file system (AP_Filesystem_Param.cpp, PACKED_NAME).
pub const FILE_NAME: &str = "param.pck";

/// AP_Param's type numbers, as the type nibble carries them.
pub mod ptype {
    /// AP_PARAM_INT8.
    pub const INT8: u8 = 1;
    /// AP_PARAM_INT16.
    pub const INT16: u8 = 2;
    /// AP_PARAM_INT32.
    pub const INT32: u8 = 3;
    /// AP_PARAM_FLOAT.
    pub const FLOAT: u8 = 4;
}

/// The URI-style arguments of `param.pck?start=N&count=M&withdefaults=1`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Query {
    /// Index of the first parameter in the file.
    pub start: u16,
    /// Most parameters in the file; 0: all from `start` on.
    pub count: u16,
    /// Whether each parameter not at its default carries the default.
    pub with_defaults: bool,
}

/// Why a name does not open: ArduPilot's errno for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenError {
    /// Not `param.pck` (ENOENT).
    NotFound,
    /// A `start`, `count` or `withdefaults` out of range (EINVAL).
    Invalid,
}

/// Whether `name` (the path inside `@PARAM`) is the packed file: `param.pck`, alone or followed
/// by `?` (AP_Filesystem_Param::check_file_name).
pub fn is_packed_file(name: &str) -> bool {
    name.strip_prefix(FILE_NAME)
        .is_some_and(|rest| rest.is_empty() || rest.starts_with('?'))
}

/// C's `strtoul` in base 10, truncated to the `uint32_t` ArduPilot stores it in: leading
/// white space, an optional sign, the digits (none: 0; too many: ULONG_MAX).
fn strtoul_u32(s: &[u8]) -> u32 {
    let start = s
        .iter()
        .position(|b| !matches!(b, b' ' | b'\t' | b'\n' | b'\r' | 0x0b | 0x0c))
        .unwrap_or(s.len());
    let s = &s[start..];
    let (negative, digits) = match s.first() {
        Some(b'-') => (true, &s[1..]),
        Some(b'+') => (false, &s[1..]),
        _ => (false, s),
    };
    let mut v: u64 = 0;
    for &b in digits.iter().take_while(|b| b.is_ascii_digit()) {
        v = match v
            .checked_mul(10)
            .and_then(|v| v.checked_add(u64::from(b - b'0')))
        {
            Some(v) => v,
            // strtoul's overflow answer; the sign does not apply to it.
            None => return u32::MAX,
        };
    }
    let v = if negative { v.wrapping_neg() } else { v };
    v as u32
}

/// The arguments after the `?` of `name`, parsed as AP_Filesystem_Param::open does: it steps
/// one byte at a time until a key matches, and after a key's value jumps to the next `&`;
/// `start` and `count` must be below 65535 and `withdefaults` 0 or 1. Bytes, not characters:
/// the name is outside input, whatever its encoding.
pub fn parse_query(name: &str) -> Result<Query, OpenError> {
    let name = name.as_bytes();
    let mut q = Query::default();
    let Some(mut i) = name.iter().position(|&b| b == b'?') else {
        return Ok(q);
    };
    while i < name.len() {
        i += 1;
        let rest = &name[i..];
        let key = [&b"start="[..], b"count=", b"withdefaults="]
            .into_iter()
            .find(|k| rest.starts_with(k));
        let Some(key) = key else { continue };
        let value = &rest[key.len()..];
        let v = strtoul_u32(value);
        match key {
            b"start=" if v < u32::from(u16::MAX) => q.start = v as u16,
            b"count=" if v < u32::from(u16::MAX) => q.count = v as u16,
            b"withdefaults=" if v <= 1 => q.with_defaults = v == 1,
            _ => return Err(OpenError::Invalid),
        }
        match value.iter().position(|&b| b == b'&') {
            Some(amp) => i += key.len() + amp,
            None => break,
        }
    }
    Ok(q)
}

/// The size `stat` reports for the file before it is read: an estimate of 12 bytes a
/// parameter, so nothing is packed to answer an open (AP_Filesystem_Param::stat).
pub fn size_estimate(store: &ParamStore) -> u32 {
    (store.len() as u32).saturating_mul(12)
}

/// One parameter as the file carries it: the type and the value's bytes.
fn typed(kind: ParamKind, v: f32) -> (u8, [u8; 4]) {
    match kind {
        ParamKind::Real32 => (ptype::FLOAT, v.to_le_bytes()),
        // An Int goes out as MAV_PARAM_TYPE_INT32 in PARAM_VALUE, so as AP_PARAM_INT32 here;
        // its values are whole and within ±2^24 (ParamDef::check), so the cast is exact.
        ParamKind::Int => (ptype::INT32, (v as i32).to_le_bytes()),
    }
}

/// The whole file for `query`, packed for reads of `read_size` bytes (the padding depends on
/// it); None when `start` is at or past the last parameter (ArduPilot's read gives EINVAL).
pub fn pack(store: &ParamStore, query: Query, read_size: u32) -> Option<Vec<u8>> {
    let total = store.len() as u16;
    if total <= query.start {
        return None;
    }
    let mut num = total - query.start;
    if query.count > 0 && num > query.count {
        num = query.count;
    }
    let magic = if query.with_defaults {
        MAGIC_WITH_DEFAULTS
    } else {
        MAGIC
    };
    let mut out = Vec::with_capacity(HEADER_LEN + usize::from(num) * 12);
    for v in [magic, num, total] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    let mut last_name: &str = "";
    let entries = store.iter().skip(usize::from(query.start));
    for (def, value) in entries.take(usize::from(num)) {
        let name = def.name.as_bytes();
        let mut common = name
            .iter()
            .zip(last_name.as_bytes())
            .take_while(|(a, b)| a == b)
            .count();
        // A name equal to the previous one still sends one byte of its own.
        if common == name.len() {
            common -= 1;
        }
        let suffix = &name[common..];
        // is_equal (AP_Math): floats within FLT_EPSILON are the same.
        let add_default = query.with_defaults && (value - def.default).abs() >= f32::EPSILON;
        let (t, bytes) = typed(def.kind, value);
        let type_len: u32 = 4;
        let mut packed_len = type_len + suffix.len() as u32 + 2;
        if add_default {
            packed_len += type_len;
        }
        // Pad so the entry's end does not leave part of a value in the next block.
        let data_ofs = (out.len() - HEADER_LEN) as u32;
        let ofs_mod = (data_ofs + HEADER_LEN as u32 + packed_len) % read_size.max(1);
        if ofs_mod > 0 && ofs_mod < type_len {
            out.resize(out.len() + (type_len - ofs_mod) as usize, 0);
        }
        out.push(t | u8::from(add_default) << 4);
        out.push(common as u8 | ((suffix.len() - 1) as u8) << 4);
        out.extend_from_slice(suffix);
        out.extend_from_slice(&bytes);
        if add_default {
            out.extend_from_slice(&typed(def.kind, def.default).1);
        }
        last_name = def.name;
    }
    debug_assert!(last_name.len() <= NAME_MAX);
    Some(out)
}

/// One parameter read back from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Unpacked {
    /// Its name.
    pub name: String,
    /// The type nibble ([`ptype`]).
    pub ptype: u8,
    /// The value.
    pub value: f64,
    /// The default, when the file carries it.
    pub default: Option<f64>,
}

/// The header and parameters of a file, read as a client does from the format alone (pad
/// bytes skipped, names rebuilt from the shared prefix); None when it does not parse.
pub fn unpack(file: &[u8]) -> Option<(u16, u16, u16, Vec<Unpacked>)> {
    let word = |i: usize| Some(u16::from_le_bytes([*file.get(i)?, *file.get(i + 1)?]));
    let (magic, num, total) = (word(0)?, word(2)?, word(4)?);
    if magic != MAGIC && magic != MAGIC_WITH_DEFAULTS {
        return None;
    }
    let mut at = HEADER_LEN;
    let mut last = String::new();
    let mut out = Vec::new();
    loop {
        while file.get(at) == Some(&0) {
            at += 1;
        }
        let (Some(&t), Some(&lens)) = (file.get(at), file.get(at + 1)) else {
            break;
        };
        let (ty, flags) = (t & 0x0F, t >> 4);
        let (common, len) = (usize::from(lens & 0x0F), usize::from(lens >> 4) + 1);
        let type_len = match ty {
            ptype::INT8 => 1,
            ptype::INT16 => 2,
            ptype::INT32 | ptype::FLOAT => 4,
            _ => return None,
        };
        let suffix = std::str::from_utf8(file.get(at + 2..at + 2 + len)?).ok()?;
        let name = format!("{}{suffix}", last.get(..common)?);
        at += 2 + len;
        let value = |bytes: &[u8]| -> f64 {
            match ty {
                ptype::INT8 => f64::from(bytes[0] as i8),
                ptype::INT16 => f64::from(i16::from_le_bytes([bytes[0], bytes[1]])),
                ptype::INT32 => {
                    f64::from(i32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]))
                }
                _ => f64::from(f32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]])),
            }
        };
        let v = value(file.get(at..at + type_len)?);
        at += type_len;
        let default = if magic == MAGIC_WITH_DEFAULTS && flags & 1 != 0 {
            let d = value(file.get(at..at + type_len)?);
            at += type_len;
            Some(d)
        } else {
            None
        };
        out.push(Unpacked {
            name: name.clone(),
            ptype: ty,
            value: v,
            default,
        });
        last = name;
    }
    Some((magic, num, total, out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::ParamDef;

    static TABLE: &[ParamDef] = &[
        ParamDef::real("SAIL_TRIM", 1.5, 0.0, 10.0, "", "a real"),
        ParamDef::real(
            "SAIL_TRIM_MAX",
            2.0,
            0.0,
            10.0,
            "",
            "a longer name sharing 9",
        ),
        ParamDef::int("SAIL_MODE", 3.0, 0.0, 10.0, "an integer"),
        ParamDef::real("RUDDER_GAIN_ABCD", 0.25, -5.0, 5.0, "", "16 characters"),
        ParamDef::real("RUDDER_GAIN_ABCE", -1.0, -5.0, 5.0, "", "shares 15"),
        ParamDef::int("X", -7.0, -100.0, 100.0, "shares nothing"),
    ];

    fn store() -> ParamStore {
        ParamStore::new(&[TABLE]).expect("a valid table")
    }

    #[test]
    fn the_header_counts_and_magic_follow_the_query() {
        let s = store();
        let f = pack(&s, Query::default(), 239).expect("packed");
        assert_eq!(&f[..6], &[0x1B, 0x67, 6, 0, 6, 0]);
        let q = Query {
            start: 2,
            count: 3,
            with_defaults: true,
        };
        let f = pack(&s, q, 239).expect("packed");
        assert_eq!(&f[..6], &[0x1C, 0x67, 3, 0, 6, 0]);
        let (_, _, _, params) = unpack(&f).expect("parses");
        let names: Vec<_> = params.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["SAIL_MODE", "RUDDER_GAIN_ABCD", "RUDDER_GAIN_ABCE"]);
        let past = Query {
            start: 6,
            ..Query::default()
        };
        assert_eq!(pack(&s, past, 239), None, "start at the end: EINVAL");
    }

    #[test]
    fn names_sharing_prefixes_are_packed_as_suffixes_and_round_trip() {
        let mut s = store();
        s.set("SAIL_TRIM_MAX", 3.25).expect("in range");
        s.set("X", 42.0).expect("in range");
        let f = pack(&s, Query::default(), 239).expect("packed");
        // The first entry: FLOAT, nothing shared, 9 name bytes, the value.
        assert_eq!(f[6], ptype::FLOAT);
        assert_eq!(f[7], 8 << 4);
        assert_eq!(&f[8..17], b"SAIL_TRIM");
        assert_eq!(&f[17..21], &1.5f32.to_le_bytes());
        // The second shares "SAIL_TRIM" (9) and sends "_MAX" (4).
        assert_eq!((f[21], f[22]), (ptype::FLOAT, 9 | 3 << 4));
        assert_eq!(&f[23..27], b"_MAX");
        let (magic, num, total, params) = unpack(&f).expect("parses");
        assert_eq!((magic, num, total), (MAGIC, 6, 6));
        let got: Vec<_> = params
            .iter()
            .map(|p| (p.name.as_str(), p.ptype, p.value, p.default))
            .collect();
        assert_eq!(
            got,
            [
                ("SAIL_TRIM", ptype::FLOAT, 1.5, None),
                ("SAIL_TRIM_MAX", ptype::FLOAT, 3.25, None),
                ("SAIL_MODE", ptype::INT32, 3.0, None),
                ("RUDDER_GAIN_ABCD", ptype::FLOAT, 0.25, None),
                ("RUDDER_GAIN_ABCE", ptype::FLOAT, -1.0, None),
                ("X", ptype::INT32, 42.0, None),
            ]
        );
        // 15 shared bytes of 16 (the most the nibble holds) and one of its own.
        let at = f
            .windows(16)
            .position(|w| w == b"RUDDER_GAIN_ABCD")
            .expect("the 16-byte name")
            + 16
            + 4;
        assert_eq!((f[at], f[at + 1], f[at + 2]), (ptype::FLOAT, 15, b'E'));
    }

    #[test]
    fn with_defaults_only_changed_parameters_carry_the_default() {
        let mut s = store();
        s.set("SAIL_MODE", 5.0).expect("in range");
        s.set("SAIL_TRIM", 1.5 + f32::EPSILON / 4.0)
            .expect("in range");
        let q = Query {
            with_defaults: true,
            ..Query::default()
        };
        let (_, _, _, params) = unpack(&pack(&s, q, 239).expect("packed")).expect("parses");
        let defaults: Vec<_> = params
            .iter()
            .map(|p| (p.name.as_str(), p.default))
            .collect();
        assert_eq!(
            defaults[0],
            ("SAIL_TRIM", None),
            "within FLT_EPSILON is equal"
        );
        assert_eq!(defaults[2], ("SAIL_MODE", Some(3.0)));
        assert!(defaults.iter().filter(|d| d.1.is_some()).count() == 1);
    }

    #[test]
    fn no_value_crosses_a_read_block() {
        let s = store();
        for read_size in [7u32, 13, 16, 20, 80, 239] {
            let f = pack(&s, Query::default(), read_size).expect("packed");
            let (_, _, _, params) = unpack(&f).expect("parses");
            assert_eq!(params.len(), 6, "read size {read_size}");
            // Walk the file again, checking where each value starts.
            let mut at = HEADER_LEN;
            for p in &params {
                while f[at] == 0 {
                    at += 1;
                }
                let name_len = usize::from(f[at + 1] >> 4) + 1;
                let value_at = at + 2 + name_len;
                let first = value_at as u32 / read_size;
                let last = (value_at as u32 + 3) / read_size;
                assert_eq!(first, last, "{} split at read size {read_size}", p.name);
                at = value_at + 4;
            }
        }
    }

    #[test]
    fn the_query_is_parsed_as_ardupilot_parses_it() {
        let q = |s: &str| parse_query(s);
        assert_eq!(q("param.pck"), Ok(Query::default()));
        assert_eq!(
            q("param.pck?withdefaults=1"),
            Ok(Query {
                with_defaults: true,
                ..Query::default()
            })
        );
        assert_eq!(
            q("param.pck?start=10&count=5"),
            Ok(Query {
                start: 10,
                count: 5,
                with_defaults: false
            })
        );
        assert_eq!(q("param.pck?start=65535"), Err(OpenError::Invalid));
        assert_eq!(q("param.pck?withdefaults=2"), Err(OpenError::Invalid));
        assert_eq!(q("param.pck?count=-1"), Err(OpenError::Invalid));
        assert_eq!(q("param.pck?start=x").map(|q| q.start), Ok(0));
        assert_eq!(q("param.pck?foo&count=3").map(|q| q.count), Ok(3));
        assert_eq!(
            q("param.pck?\u{e9}\u{1F600}&start=4").map(|q| q.start),
            Ok(4)
        );
        assert_eq!(
            q("param.pck?start= +7").map(|q| q.start),
            Ok(7),
            "strtoul's form"
        );
        assert!(is_packed_file("param.pck"));
        assert!(is_packed_file("param.pck?start=1"));
        assert!(!is_packed_file("param.pckx"));
        assert!(!is_packed_file("params.pck"));
        assert_eq!(size_estimate(&store()), 72);
    }
}
