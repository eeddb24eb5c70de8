//! NumPy's `.npy` format (version 1.0) for a two-dimensional array of little-endian
//! doubles in C order: the magic `\x93NUMPY`, the version, a header length, a Python
//! dict literal (`descr`, `fortran_order`, `shape`) padded with spaces to a multiple of
//! 64 bytes and ended by a newline, then the values. `numpy.load` reads it as written.

use std::path::Path;

use super::IoError;

const MAGIC: &[u8] = b"\x93NUMPY\x01\x00";
/// The header (magic, version, length and dict) is padded to a multiple of this.
const ALIGN: usize = 64;

/// The bytes of a `rows` x `cols` array of `values` (row-major).
pub fn encode(rows: usize, cols: usize, values: &[f64]) -> Vec<u8> {
    debug_assert_eq!(rows * cols, values.len());
    let mut dict =
        format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    let unpadded = MAGIC.len() + 2 + dict.len() + 1;
    dict.push_str(&" ".repeat(unpadded.next_multiple_of(ALIGN) - unpadded));
    dict.push('\n');
    let mut out = Vec::with_capacity(MAGIC.len() + 2 + dict.len() + 8 * values.len());
    out.extend_from_slice(MAGIC);
    // The dict is short (a few dozen bytes): its length fits the format's u16.
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Writes the array to `path` atomically.
pub fn write(path: &Path, rows: usize, cols: usize, values: &[f64]) -> Result<(), IoError> {
    super::write_bytes_atomic(path, &encode(rows, cols, values))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_header_is_aligned_and_the_values_follow() {
        let bytes = encode(2, 3, &[0.0, 1.0, 2.0, 3.0, 4.0, 5.5]);
        let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        let start = 10 + len;
        assert_eq!(start % ALIGN, 0);
        let dict = std::str::from_utf8(&bytes[10..start]).unwrap();
        assert!(
            dict.contains("'shape': (2, 3)") && dict.ends_with('\n'),
            "{dict}"
        );
        assert_eq!(bytes.len(), start + 48);
        assert_eq!(&bytes[start + 40..], &5.5f64.to_le_bytes());
    }
}
