//! Phantom's native dump format (the sphNG/Phantom "tagged" Fortran-unformatted layout),
//! written so that splash and sarracen read the file as a full Phantom dump.
//!
//! # Layout
//! Every record is a Fortran sequential-unformatted record: a little-endian `i32` byte
//! count, the bytes, the same count again. In order:
//! 1. the capture pattern `60769, 60878.0, 60878, 1, 690706` (i32, f64, i32, i32, i32):
//!    readers learn from it the byte order, that the default integer is 4 bytes and the
//!    default real 8 (a double-precision Phantom build) and the format version;
//! 2. the file identifier, 100 ASCII characters (`F` full dump, `T` tagged, and the word
//!    `Phantom`, which is how splash and Phantom tell the dialect);
//! 3. the header: for each of the eight data types (default int, int*1, int*2, int*4,
//!    int*8, default real, real*4, real*8) a record with the count, then, if it is not
//!    zero, a record of 16-character tags and a record of the values;
//! 4. the number of array blocks, then one record per block (its length as `i64` and
//!    the eight per-type array counts as `i32`), then every block's arrays, type by type
//!    in the same order, each as a tag record and a data record.
//!
//! This module knows the format only: which tags a spmhd snapshot becomes is
//! `crate::export`'s business.

use std::io::Write;
use std::path::Path;

use sha2::{Digest, Sha256};

use super::atomic;
use super::snapshot::{IoError, WrittenFile};

/// The capture pattern's integers and real, as Phantom's `dump_utils` writes them.
pub const MAGIC_INT1: i32 = 60769;
pub const MAGIC_INT2: i32 = 60878;
pub const MAGIC_INT3: i32 = 690706;
/// The real of the capture pattern: `MAGIC_INT2` as a default real.
pub const MAGIC_REAL: f64 = MAGIC_INT2 as f64;
/// Phantom's dump format version (`dump_utils::iversion`).
pub const FORMAT_VERSION: i32 = 1;
/// Characters of the file identifier record.
pub const FILE_ID_LEN: usize = 100;
/// Characters of every tag, padded with spaces.
pub const TAG_LEN: usize = 16;
/// The data types of the format, in the order of the header and of each block.
pub const DATA_TYPES: usize = 8;

/// Index of each data type in the header and in a block's counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum DataType {
    Int = 0,
    Int1 = 1,
    Int2 = 2,
    Int4 = 3,
    Int8 = 4,
    Real = 5,
    Real4 = 6,
    Real8 = 7,
}

/// The scalars of the header, one list per data type used. Phantom repeats a tag for
/// the elements of an array (`npartoftype`, `massoftype`): push the tag once per element.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Header {
    /// Default integers (4 bytes).
    pub ints: Vec<(String, i32)>,
    pub int4s: Vec<(String, i32)>,
    pub int8s: Vec<(String, i64)>,
    /// Default reals (8 bytes).
    pub reals: Vec<(String, f64)>,
    pub real8s: Vec<(String, f64)>,
}

/// One per-particle array of a block.
#[derive(Debug, Clone, PartialEq)]
pub enum ArrayData {
    Int1(Vec<i8>),
    Int8(Vec<i64>),
    /// Default reals (8 bytes).
    Real(Vec<f64>),
    Real4(Vec<f32>),
}

impl ArrayData {
    fn data_type(&self) -> DataType {
        match self {
            ArrayData::Int1(_) => DataType::Int1,
            ArrayData::Int8(_) => DataType::Int8,
            ArrayData::Real(_) => DataType::Real,
            ArrayData::Real4(_) => DataType::Real4,
        }
    }

    fn len(&self) -> usize {
        match self {
            ArrayData::Int1(v) => v.len(),
            ArrayData::Int8(v) => v.len(),
            ArrayData::Real(v) => v.len(),
            ArrayData::Real4(v) => v.len(),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    pub tag: String,
    pub data: ArrayData,
}

/// A block of arrays of one length: Phantom's block 1 is the SPH particles, 2 the sink
/// particles, 3 unused and 4 the MHD arrays of the SPH particles.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    pub len: u64,
    pub arrays: Vec<Array>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Dump {
    /// At most [`FILE_ID_LEN`] ASCII characters; padded with spaces.
    pub file_id: String,
    pub header: Header,
    pub blocks: Vec<Block>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FormatError {
    #[error("tag {0:?} is not 1 to 16 ASCII characters")]
    BadTag(String),
    #[error("the file identifier is longer than 100 characters or not ASCII")]
    BadFileId,
    #[error("array {tag}: {len} values in a block of {block_len}")]
    WrongLength {
        tag: String,
        len: usize,
        block_len: u64,
    },
    #[error("a record of {0} bytes is longer than a Fortran record marker can say")]
    RecordTooLong(usize),
    #[error("more than {} entries of one type", i32::MAX)]
    TooMany,
}

/// Writes `dump` to `path` atomically (temporary name, fsync, rename), with its size and
/// SHA-256.
pub fn write_dump(path: &Path, dump: &Dump) -> Result<WrittenFile, IoError> {
    let bytes = encode(dump).map_err(|e| IoError::Layout {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    atomic::write_atomically(path, |file| {
        file.write_all(&bytes).map_err(atomic::fs_error(path))?;
        Ok(())
    })?;
    Ok(WrittenFile {
        bytes: bytes.len() as u64,
        sha256: hex::encode(Sha256::digest(&bytes)),
    })
}

/// The bytes of `dump`. Everything is checked before the first byte is produced, so an
/// error never leaves half a file.
pub fn encode(dump: &Dump) -> Result<Vec<u8>, FormatError> {
    check(dump)?;
    let mut out = Vec::with_capacity(encoded_len_hint(dump));
    // 1. Capture pattern.
    let mut pattern = Vec::with_capacity(24);
    pattern.extend_from_slice(&MAGIC_INT1.to_le_bytes());
    pattern.extend_from_slice(&MAGIC_REAL.to_le_bytes());
    pattern.extend_from_slice(&MAGIC_INT2.to_le_bytes());
    pattern.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    pattern.extend_from_slice(&MAGIC_INT3.to_le_bytes());
    record(&mut out, &pattern)?;
    // 2. File identifier.
    record(
        &mut out,
        format!("{:<FILE_ID_LEN$}", dump.file_id).as_bytes(),
    )?;
    // 3. Header, in the order of `DataType`; int*1, int*2 and real*4 are always empty.
    let h = &dump.header;
    header_section(&mut out, &h.ints, |v| v.to_le_bytes())?;
    header_section::<i8, 1>(&mut out, &[], |v| v.to_le_bytes())?;
    header_section::<i16, 2>(&mut out, &[], |v| v.to_le_bytes())?;
    header_section(&mut out, &h.int4s, |v| v.to_le_bytes())?;
    header_section(&mut out, &h.int8s, |v| v.to_le_bytes())?;
    header_section(&mut out, &h.reals, |v| v.to_le_bytes())?;
    header_section::<f32, 4>(&mut out, &[], |v| v.to_le_bytes())?;
    header_section(&mut out, &h.real8s, |v| v.to_le_bytes())?;
    // 4. Blocks: their count, their headers, then their arrays grouped by type (a
    // stable sort, so that arrays of one type keep the caller's order).
    record(&mut out, &count(dump.blocks.len())?.to_le_bytes())?;
    let sorted: Vec<Vec<&Array>> = dump
        .blocks
        .iter()
        .map(|b| {
            let mut arrays: Vec<&Array> = b.arrays.iter().collect();
            arrays.sort_by_key(|a| a.data.data_type());
            arrays
        })
        .collect();
    for (block, arrays) in dump.blocks.iter().zip(&sorted) {
        let mut nums = [0i32; DATA_TYPES];
        for array in arrays {
            let slot = &mut nums[array.data.data_type() as usize];
            *slot = slot.checked_add(1).ok_or(FormatError::TooMany)?;
        }
        let len = i64::try_from(block.len).map_err(|_| FormatError::TooMany)?;
        let mut bytes = Vec::with_capacity(8 + 4 * DATA_TYPES);
        bytes.extend_from_slice(&len.to_le_bytes());
        for n in nums {
            bytes.extend_from_slice(&n.to_le_bytes());
        }
        record(&mut out, &bytes)?;
    }
    for arrays in &sorted {
        for array in arrays {
            record(&mut out, tag_bytes(&array.tag).as_bytes())?;
            match &array.data {
                ArrayData::Int1(v) => values_record(&mut out, v, |x| x.to_le_bytes())?,
                ArrayData::Int8(v) => values_record(&mut out, v, |x| x.to_le_bytes())?,
                ArrayData::Real(v) => values_record(&mut out, v, |x| x.to_le_bytes())?,
                ArrayData::Real4(v) => values_record(&mut out, v, |x| x.to_le_bytes())?,
            }
        }
    }
    Ok(out)
}

fn check(dump: &Dump) -> Result<(), FormatError> {
    if dump.file_id.len() > FILE_ID_LEN || !dump.file_id.is_ascii() {
        return Err(FormatError::BadFileId);
    }
    let h = &dump.header;
    let header_tags = h
        .ints
        .iter()
        .map(|(t, _)| t)
        .chain(h.int4s.iter().map(|(t, _)| t))
        .chain(h.int8s.iter().map(|(t, _)| t))
        .chain(h.reals.iter().map(|(t, _)| t))
        .chain(h.real8s.iter().map(|(t, _)| t));
    for tag in header_tags {
        check_tag(tag)?;
    }
    for block in &dump.blocks {
        for array in &block.arrays {
            check_tag(&array.tag)?;
            let len = array.data.len();
            if u64::try_from(len).ok() != Some(block.len) {
                return Err(FormatError::WrongLength {
                    tag: array.tag.clone(),
                    len,
                    block_len: block.len,
                });
            }
        }
    }
    Ok(())
}

/// A tag is what Fortran's `character(len=16)` holds: printable ASCII, no longer.
fn check_tag(tag: &str) -> Result<(), FormatError> {
    let ok = (1..=TAG_LEN).contains(&tag.len()) && tag.bytes().all(|b| b.is_ascii_graphic());
    if ok {
        Ok(())
    } else {
        Err(FormatError::BadTag(tag.to_string()))
    }
}

fn tag_bytes(tag: &str) -> String {
    format!("{tag:<TAG_LEN$}")
}

/// A rough size, so that the buffer grows once: every array's values and two records.
fn encoded_len_hint(dump: &Dump) -> usize {
    let arrays: usize = dump
        .blocks
        .iter()
        .flat_map(|b| &b.arrays)
        .map(|a| {
            let width = match a.data {
                ArrayData::Int1(_) => 1,
                ArrayData::Real4(_) => 4,
                ArrayData::Int8(_) | ArrayData::Real(_) => 8,
            };
            a.data.len().saturating_mul(width).saturating_add(40)
        })
        .fold(0usize, usize::saturating_add);
    arrays.saturating_add(4096)
}

fn count(n: usize) -> Result<i32, FormatError> {
    i32::try_from(n).map_err(|_| FormatError::TooMany)
}

/// One Fortran record: its length, the bytes, its length again.
fn record(out: &mut Vec<u8>, bytes: &[u8]) -> Result<(), FormatError> {
    let marker = i32::try_from(bytes.len())
        .map_err(|_| FormatError::RecordTooLong(bytes.len()))?
        .to_le_bytes();
    out.extend_from_slice(&marker);
    out.extend_from_slice(bytes);
    out.extend_from_slice(&marker);
    Ok(())
}

/// A record of values, each as its little-endian bytes.
fn values_record<T: Copy, const W: usize>(
    out: &mut Vec<u8>,
    values: &[T],
    le: impl Fn(T) -> [u8; W],
) -> Result<(), FormatError> {
    let len = values
        .len()
        .checked_mul(W)
        .ok_or(FormatError::RecordTooLong(usize::MAX))?;
    let marker = i32::try_from(len)
        .map_err(|_| FormatError::RecordTooLong(len))?
        .to_le_bytes();
    out.extend_from_slice(&marker);
    for &v in values {
        out.extend_from_slice(&le(v));
    }
    out.extend_from_slice(&marker);
    Ok(())
}

/// One data type's part of the header: the count, then (if any) the tags and values.
fn header_section<T: Copy, const W: usize>(
    out: &mut Vec<u8>,
    entries: &[(String, T)],
    le: impl Fn(T) -> [u8; W],
) -> Result<(), FormatError> {
    record(out, &count(entries.len())?.to_le_bytes())?;
    if entries.is_empty() {
        return Ok(());
    }
    let tags: String = entries.iter().map(|(t, _)| tag_bytes(t)).collect();
    record(out, tags.as_bytes())?;
    let values: Vec<T> = entries.iter().map(|(_, v)| *v).collect();
    values_record(out, &values, le)
}

/// A reader of the format, for tests: it checks every record marker and returns what the
/// file holds. It is deliberately strict (no byte swapping, no 8-byte integers) because
/// it reads only what [`encode`] writes.
#[cfg(test)]
pub mod read {
    use super::*;

    /// Header values of one tag, in file order.
    #[derive(Debug, Clone, PartialEq)]
    pub enum Value {
        Int(i64),
        Real(f64),
    }

    #[derive(Debug, Clone, PartialEq)]
    pub struct Parsed {
        pub pattern: (i32, f64, i32, i32, i32),
        pub file_id: String,
        /// (type, tag, value), in file order.
        pub header: Vec<(DataType, String, Value)>,
        pub blocks: Vec<ParsedBlock>,
    }

    /// A block as read: its length, its per-type counts, and (tag, data) in file order.
    pub type ParsedBlock = (i64, [i32; DATA_TYPES], Vec<(String, ArrayData)>);

    impl Parsed {
        /// Every header value of `tag`, in order.
        pub fn header_values(&self, tag: &str) -> Vec<&Value> {
            self.header
                .iter()
                .filter(|(_, t, _)| t == tag)
                .map(|(_, _, v)| v)
                .collect()
        }
    }

    struct Cursor<'a> {
        bytes: &'a [u8],
        at: usize,
    }

    impl<'a> Cursor<'a> {
        fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
            let end = self.at.checked_add(n).ok_or("overflow")?;
            let s = self.bytes.get(self.at..end).ok_or("truncated file")?;
            self.at = end;
            Ok(s)
        }

        fn i32(&mut self) -> Result<i32, String> {
            let b = self.take(4)?;
            Ok(i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        }

        /// One record, its two markers checked against each other and its length.
        fn record(&mut self) -> Result<&'a [u8], String> {
            let n = self.i32()?;
            let len = usize::try_from(n).map_err(|_| format!("negative marker {n}"))?;
            let body = self.take(len)?;
            let end = self.i32()?;
            if end != n {
                return Err(format!("record markers {n} and {end} differ"));
            }
            Ok(body)
        }

        fn count(&mut self) -> Result<usize, String> {
            let body = self.record()?;
            let b: [u8; 4] = body.try_into().map_err(|_| "count record not 4 bytes")?;
            usize::try_from(i32::from_le_bytes(b)).map_err(|_| "negative count".to_string())
        }
    }

    fn chunks<const W: usize>(body: &[u8], n: usize) -> Result<Vec<[u8; W]>, String> {
        if body.len() != n * W {
            return Err(format!("{} bytes for {n} values of {W}", body.len()));
        }
        Ok(body
            .chunks_exact(W)
            .map(|c| {
                let mut a = [0u8; W];
                a.copy_from_slice(c);
                a
            })
            .collect())
    }

    const TYPES: [DataType; DATA_TYPES] = [
        DataType::Int,
        DataType::Int1,
        DataType::Int2,
        DataType::Int4,
        DataType::Int8,
        DataType::Real,
        DataType::Real4,
        DataType::Real8,
    ];

    fn values(t: DataType, body: &[u8], n: usize) -> Result<Vec<Value>, String> {
        Ok(match t {
            DataType::Int | DataType::Int4 => chunks::<4>(body, n)?
                .into_iter()
                .map(|b| Value::Int(i32::from_le_bytes(b).into()))
                .collect(),
            DataType::Int1 => chunks::<1>(body, n)?
                .into_iter()
                .map(|b| Value::Int(i8::from_le_bytes(b).into()))
                .collect(),
            DataType::Int2 => chunks::<2>(body, n)?
                .into_iter()
                .map(|b| Value::Int(i16::from_le_bytes(b).into()))
                .collect(),
            DataType::Int8 => chunks::<8>(body, n)?
                .into_iter()
                .map(|b| Value::Int(i64::from_le_bytes(b)))
                .collect(),
            DataType::Real | DataType::Real8 => chunks::<8>(body, n)?
                .into_iter()
                .map(|b| Value::Real(f64::from_le_bytes(b)))
                .collect(),
            DataType::Real4 => chunks::<4>(body, n)?
                .into_iter()
                .map(|b| Value::Real(f32::from_le_bytes(b).into()))
                .collect(),
        })
    }

    fn tags(body: &[u8], n: usize) -> Result<Vec<String>, String> {
        Ok(chunks::<TAG_LEN>(body, n)?
            .iter()
            .map(|c| String::from_utf8_lossy(c).trim_end().to_string())
            .collect())
    }

    fn array(t: DataType, body: &[u8], n: usize) -> Result<ArrayData, String> {
        Ok(match t {
            DataType::Int1 => ArrayData::Int1(
                chunks::<1>(body, n)?
                    .into_iter()
                    .map(i8::from_le_bytes)
                    .collect(),
            ),
            DataType::Int8 => ArrayData::Int8(
                chunks::<8>(body, n)?
                    .into_iter()
                    .map(i64::from_le_bytes)
                    .collect(),
            ),
            DataType::Real => ArrayData::Real(
                chunks::<8>(body, n)?
                    .into_iter()
                    .map(f64::from_le_bytes)
                    .collect(),
            ),
            DataType::Real4 => ArrayData::Real4(
                chunks::<4>(body, n)?
                    .into_iter()
                    .map(f32::from_le_bytes)
                    .collect(),
            ),
            other => return Err(format!("no array reader for {other:?}")),
        })
    }

    /// Parses the bytes of a dump, refusing anything left over at the end.
    pub fn parse(bytes: &[u8]) -> Result<Parsed, String> {
        let mut c = Cursor { bytes, at: 0 };
        let p = c.record()?;
        if p.len() != 24 {
            return Err(format!("capture pattern of {} bytes", p.len()));
        }
        let i = |at: usize| i32::from_le_bytes([p[at], p[at + 1], p[at + 2], p[at + 3]]);
        let mut r = [0u8; 8];
        r.copy_from_slice(&p[4..12]);
        let pattern = (i(0), f64::from_le_bytes(r), i(12), i(16), i(20));
        let file_id = String::from_utf8_lossy(c.record()?).to_string();
        let mut header = Vec::new();
        for t in TYPES {
            let n = c.count()?;
            if n > 0 {
                let names = tags(c.record()?, n)?;
                let vals = values(t, c.record()?, n)?;
                header.extend(names.into_iter().zip(vals).map(|(tag, v)| (t, tag, v)));
            }
        }
        let nblocks = c.count()?;
        let mut heads = Vec::new();
        for _ in 0..nblocks {
            let body = c.record()?;
            if body.len() != 8 + 4 * DATA_TYPES {
                return Err(format!("block header of {} bytes", body.len()));
            }
            let mut l = [0u8; 8];
            l.copy_from_slice(&body[..8]);
            let mut nums = [0i32; DATA_TYPES];
            for (k, n) in nums.iter_mut().enumerate() {
                let at = 8 + 4 * k;
                *n = i32::from_le_bytes([body[at], body[at + 1], body[at + 2], body[at + 3]]);
            }
            heads.push((i64::from_le_bytes(l), nums));
        }
        let mut blocks = Vec::new();
        for (len, nums) in heads {
            let n = usize::try_from(len).map_err(|_| "negative block length")?;
            let mut arrays = Vec::new();
            for (k, t) in TYPES.iter().enumerate() {
                for _ in 0..nums[k] {
                    let tag = tags(c.record()?, 1)?.remove(0);
                    arrays.push((tag, array(*t, c.record()?, n)?));
                }
            }
            blocks.push((len, nums, arrays));
        }
        if c.at != bytes.len() {
            return Err(format!(
                "{} bytes after the last record",
                bytes.len() - c.at
            ));
        }
        Ok(Parsed {
            pattern,
            file_id,
            header,
            blocks,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::read::{parse, Value};
    use super::*;

    fn dump() -> Dump {
        Dump {
            file_id: "FT:Phantom:test".into(),
            header: Header {
                ints: vec![("nparttot".into(), 3), ("ntypes".into(), 1)],
                int4s: vec![("ieos".into(), 2)],
                int8s: vec![("nparttot".into(), 3)],
                reals: vec![("time".into(), 0.25), ("hfact".into(), 1.2)],
                real8s: vec![("udist".into(), 1.0)],
            },
            blocks: vec![
                Block {
                    len: 3,
                    arrays: vec![
                        Array {
                            tag: "h".into(),
                            data: ArrayData::Real4(vec![0.5, 0.25, 0.125]),
                        },
                        Array {
                            tag: "x".into(),
                            data: ArrayData::Real(vec![1.0, -2.0, 3.5]),
                        },
                        Array {
                            tag: "itype".into(),
                            data: ArrayData::Int1(vec![1, 3, 1]),
                        },
                    ],
                },
                Block {
                    len: 0,
                    arrays: vec![],
                },
            ],
        }
    }

    #[test]
    fn the_bytes_start_with_the_capture_pattern_and_parse_back() {
        let bytes = encode(&dump()).unwrap();
        // 24 bytes of pattern between two markers of 24.
        assert_eq!(&bytes[..4], &24i32.to_le_bytes());
        assert_eq!(&bytes[4..8], &MAGIC_INT1.to_le_bytes());
        assert_eq!(&bytes[28..32], &24i32.to_le_bytes());
        let p = parse(&bytes).unwrap();
        assert_eq!(p.pattern, (60769, 60878.0, 60878, 1, 690706));
        assert_eq!(p.file_id.len(), FILE_ID_LEN);
        assert!(p.file_id.starts_with("FT:Phantom:test "));
        assert_eq!(p.header_values("ieos"), [&Value::Int(2)]);
        assert_eq!(
            p.header_values("nparttot"),
            [&Value::Int(3), &Value::Int(3)]
        );
        assert_eq!(p.header_values("time"), [&Value::Real(0.25)]);
        let (len, nums, arrays) = &p.blocks[0];
        assert_eq!(*len, 3);
        // One int*1, one default real, one real*4.
        assert_eq!(*nums, [0, 1, 0, 0, 0, 1, 1, 0]);
        // Sorted by type: int*1 before reals, real*4 after default reals.
        let tags: Vec<&str> = arrays.iter().map(|(t, _)| t.as_str()).collect();
        assert_eq!(tags, ["itype", "x", "h"]);
        assert_eq!(arrays[1].1, ArrayData::Real(vec![1.0, -2.0, 3.5]));
        assert_eq!(p.blocks[1].0, 0);
    }

    #[test]
    fn bad_tags_lengths_and_identifiers_are_refused() {
        let mut d = dump();
        d.blocks[0].arrays[0].tag = "a tag with spaces".into();
        assert!(matches!(encode(&d), Err(FormatError::BadTag(_))));
        let mut d = dump();
        d.header.reals.push(("x".repeat(17), 0.0));
        assert!(matches!(encode(&d), Err(FormatError::BadTag(_))));
        let mut d = dump();
        d.blocks[0].len = 4;
        assert!(matches!(encode(&d), Err(FormatError::WrongLength { .. })));
        let mut d = dump();
        d.file_id = "F".repeat(101);
        assert_eq!(encode(&d), Err(FormatError::BadFileId));
    }

    #[test]
    fn a_corrupted_marker_is_caught_by_the_reader() {
        let mut bytes = encode(&dump()).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 1;
        assert!(parse(&bytes).is_err());
        assert!(parse(&bytes[..bytes.len() - 4]).is_err());
    }
}
