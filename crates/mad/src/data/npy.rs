//! The `.npy` array format (NumPy's `format.py`, versions 1.0–3.0), read and written
//! without NumPy. Readers never panic on malformed bytes: every problem is an error that
//! names what is wrong.

use std::io::{Read, Write};

/// The element types `mad` reads and writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    /// `<f4`
    F32,
    /// `<f8`
    F64,
    /// `<i8`
    I64,
    /// `<i4`
    I32,
    /// `|u1`
    U8,
    /// `|b1`
    Bool,
    /// `<U{n}`: fixed-width UTF-32 strings of `n` characters.
    Unicode(usize),
}

impl Dtype {
    fn parse(descr: &str) -> Result<Dtype, String> {
        Ok(match descr {
            "<f4" => Dtype::F32,
            "<f8" => Dtype::F64,
            "<i8" => Dtype::I64,
            "<i4" => Dtype::I32,
            "|u1" | "<u1" => Dtype::U8,
            "|b1" => Dtype::Bool,
            d if d.starts_with("<U") => Dtype::Unicode(
                d[2..]
                    .parse()
                    .map_err(|_| format!("unsupported dtype {d:?}"))?,
            ),
            d => {
                return Err(format!(
                    "unsupported dtype {d:?} (supported: little-endian float32, float64, int64, int32, uint8, bool, str)"
                ))
            }
        })
    }

    fn descr(self) -> String {
        match self {
            Dtype::F32 => "<f4".into(),
            Dtype::F64 => "<f8".into(),
            Dtype::I64 => "<i8".into(),
            Dtype::I32 => "<i4".into(),
            Dtype::U8 => "|u1".into(),
            Dtype::Bool => "|b1".into(),
            Dtype::Unicode(n) => format!("<U{n}"),
        }
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            Dtype::F32 | Dtype::I32 => 4,
            Dtype::F64 | Dtype::I64 => 8,
            Dtype::U8 | Dtype::Bool => 1,
            Dtype::Unicode(n) => 4 * n,
        }
    }

    /// NumPy's name for the type, for messages.
    pub fn name(self) -> String {
        match self {
            Dtype::F32 => "float32".into(),
            Dtype::F64 => "float64".into(),
            Dtype::I64 => "int64".into(),
            Dtype::I32 => "int32".into(),
            Dtype::U8 => "uint8".into(),
            Dtype::Bool => "bool".into(),
            Dtype::Unicode(n) => format!("str{n}"),
        }
    }
}

/// The values of an array.
#[derive(Debug, Clone, PartialEq)]
pub enum NpyData {
    /// float32 values.
    F32(Vec<f32>),
    /// float64 values.
    F64(Vec<f64>),
    /// int64 values.
    I64(Vec<i64>),
    /// int32 values.
    I32(Vec<i32>),
    /// uint8 values.
    U8(Vec<u8>),
    /// bool values.
    Bool(Vec<bool>),
    /// Strings (a 0-d or 1-d array of fixed-width unicode).
    Unicode(Vec<String>),
}

/// An array: shape and row-major values.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Shape (empty for a 0-d array).
    pub shape: Vec<usize>,
    /// Values, C order.
    pub data: NpyData,
}

/// A borrowed array to write.
#[derive(Debug, Clone, Copy)]
pub enum NpyDataRef<'a> {
    /// float32 values.
    F32(&'a [f32]),
    /// float64 values.
    F64(&'a [f64]),
    /// int64 values.
    I64(&'a [i64]),
    /// int32 values.
    I32(&'a [i32]),
    /// uint8 values.
    U8(&'a [u8]),
    /// bool values.
    Bool(&'a [bool]),
    /// Strings.
    Unicode(&'a [String]),
}

impl NpyDataRef<'_> {
    /// The element type (for strings: the longest string's width).
    pub fn dtype(&self) -> Dtype {
        match self {
            NpyDataRef::F32(_) => Dtype::F32,
            NpyDataRef::F64(_) => Dtype::F64,
            NpyDataRef::I64(_) => Dtype::I64,
            NpyDataRef::I32(_) => Dtype::I32,
            NpyDataRef::U8(_) => Dtype::U8,
            NpyDataRef::Bool(_) => Dtype::Bool,
            NpyDataRef::Unicode(v) => Dtype::Unicode(
                v.iter()
                    .map(|s| s.chars().count())
                    .max()
                    .unwrap_or(1)
                    .max(1),
            ),
        }
    }
}

impl NpyArray {
    /// Borrow for writing.
    pub fn view(&self) -> (&[usize], NpyDataRef<'_>) {
        let data = match &self.data {
            NpyData::F32(v) => NpyDataRef::F32(v),
            NpyData::F64(v) => NpyDataRef::F64(v),
            NpyData::I64(v) => NpyDataRef::I64(v),
            NpyData::I32(v) => NpyDataRef::I32(v),
            NpyData::U8(v) => NpyDataRef::U8(v),
            NpyData::Bool(v) => NpyDataRef::Bool(v),
            NpyData::Unicode(v) => NpyDataRef::Unicode(v),
        };
        (&self.shape, data)
    }

    /// The element type.
    pub fn dtype(&self) -> Dtype {
        self.view().1.dtype()
    }
}

const MAGIC: &[u8; 6] = b"\x93NUMPY";
/// Headers larger than this are refused (NumPy's own limit is 10 000 bytes by default).
const MAX_HEADER: usize = 1 << 16;

/// Parse the header dict `{'descr': ..., 'fortran_order': ..., 'shape': (...), }`.
fn parse_header(h: &str) -> Result<(Dtype, bool, Vec<usize>), String> {
    let h = h.trim();
    let inner = h
        .strip_prefix('{')
        .and_then(|s| s.strip_suffix('}'))
        .ok_or("header is not a dict")?;
    let field = |key: &str| -> Result<&str, String> {
        let pat = format!("'{key}':");
        let at = inner.find(&pat).ok_or(format!("header has no '{key}'"))?;
        Ok(inner[at + pat.len()..].trim_start())
    };
    let descr_rest = field("descr")?;
    let descr = descr_rest
        .strip_prefix('\'')
        .and_then(|s| s.split('\'').next())
        .ok_or("'descr' is not a string (structured dtypes are not supported)")?;
    let dtype = Dtype::parse(descr)?;
    let fortran = field("fortran_order")?;
    let fortran_order = if fortran.starts_with("True") {
        true
    } else if fortran.starts_with("False") {
        false
    } else {
        return Err("'fortran_order' is neither True nor False".into());
    };
    let shape_rest = field("shape")?;
    let tuple = shape_rest
        .strip_prefix('(')
        .and_then(|s| s.split(')').next())
        .ok_or("'shape' is not a tuple")?;
    let shape = tuple
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.trim_end_matches('L')
                .parse::<usize>()
                .map_err(|_| format!("bad dimension {s:?} in 'shape'"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((dtype, fortran_order, shape))
}

/// Read the header of a `.npy` array of `total_len` bytes from `r`, leaving `r` at its
/// first value: the dtype, the shape and the number of values, checked against the bounds
/// and against the bytes the file holds.
pub fn read_header(
    r: &mut impl Read,
    total_len: u64,
) -> Result<(Dtype, Vec<usize>, usize), String> {
    let mut pre = [0u8; 8];
    r.read_exact(&mut pre)
        .map_err(|e| format!("truncated before the header ({e})"))?;
    if &pre[..6] != MAGIC {
        return Err("not a .npy array (bad magic bytes)".into());
    }
    let (major, _minor) = (pre[6], pre[7]);
    let header_len = match major {
        1 => {
            let mut b = [0u8; 2];
            r.read_exact(&mut b)
                .map_err(|e| format!("truncated header length ({e})"))?;
            u16::from_le_bytes(b) as usize
        }
        2 | 3 => {
            let mut b = [0u8; 4];
            r.read_exact(&mut b)
                .map_err(|e| format!("truncated header length ({e})"))?;
            u32::from_le_bytes(b) as usize
        }
        v => return Err(format!("unsupported .npy format version {v}")),
    };
    if header_len > MAX_HEADER {
        return Err(format!("header of {header_len} bytes is implausibly large"));
    }
    let mut hb = vec![0u8; header_len];
    r.read_exact(&mut hb)
        .map_err(|e| format!("truncated header ({e})"))?;
    let header = std::str::from_utf8(&hb).map_err(|_| "header is not text".to_string())?;
    let (dtype, fortran_order, shape) = parse_header(header)?;
    if fortran_order && shape.len() > 1 {
        return Err("array is in Fortran order; save it with numpy.ascontiguousarray first".into());
    }
    let count = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or("shape overflows")?;
    let data_len = count.checked_mul(dtype.size()).ok_or("shape overflows")?;
    // The header decides the allocation: bound it before anything is allocated.
    use crate::limits::{MAX_ARRAY_BYTES, MAX_DATASET_ROWS};
    if shape.first().is_some_and(|&rows| rows > MAX_DATASET_ROWS) {
        return Err(format!(
            "shape {shape:?} has more than the {MAX_DATASET_ROWS} rows an array may have (`mad::limits::MAX_DATASET_ROWS`)"
        ));
    }
    if data_len > MAX_ARRAY_BYTES {
        return Err(format!(
            "shape {shape:?} of {} is {data_len} bytes, more than the {MAX_ARRAY_BYTES} an array may have (`mad::limits::MAX_ARRAY_BYTES`)",
            dtype.name()
        ));
    }
    let prefix = 8 + if major == 1 { 2 } else { 4 } + header_len;
    let available = total_len.saturating_sub(prefix as u64);
    if (data_len as u64) != available {
        return Err(format!(
            "shape {shape:?} of {} needs {data_len} bytes but the array holds {available} (truncated or corrupt)",
            dtype.name()
        ));
    }
    Ok((dtype, shape, count))
}

/// Read one `.npy` array of `total_len` bytes from `r`.
pub fn read_npy(r: &mut impl Read, total_len: u64) -> Result<NpyArray, String> {
    let (dtype, shape, count) = read_header(r, total_len)?;
    let data = read_values(r, dtype, count)?;
    Ok(NpyArray { shape, data })
}

fn read_values(r: &mut impl Read, dtype: Dtype, count: usize) -> Result<NpyData, String> {
    fn fill<T: bytemuck::Pod + Default>(r: &mut impl Read, count: usize) -> Result<Vec<T>, String> {
        let mut v = vec![T::default(); count];
        r.read_exact(bytemuck::cast_slice_mut(&mut v))
            .map_err(|e| format!("truncated data ({e})"))?;
        Ok(v)
    }
    Ok(match dtype {
        Dtype::F32 => NpyData::F32(
            fill::<u32>(r, count)?
                .into_iter()
                .map(|b| f32::from_bits(u32::from_le(b)))
                .collect(),
        ),
        Dtype::F64 => NpyData::F64(
            fill::<u64>(r, count)?
                .into_iter()
                .map(|b| f64::from_bits(u64::from_le(b)))
                .collect(),
        ),
        Dtype::I64 => NpyData::I64(
            fill::<i64>(r, count)?
                .into_iter()
                .map(i64::from_le)
                .collect(),
        ),
        Dtype::I32 => NpyData::I32(
            fill::<i32>(r, count)?
                .into_iter()
                .map(i32::from_le)
                .collect(),
        ),
        Dtype::U8 => NpyData::U8(fill::<u8>(r, count)?),
        Dtype::Bool => {
            let bytes = fill::<u8>(r, count)?;
            if let Some(i) = bytes.iter().position(|&b| b > 1) {
                return Err(format!("bool element {i} holds byte {}", bytes[i]));
            }
            NpyData::Bool(bytes.into_iter().map(|b| b == 1).collect())
        }
        Dtype::Unicode(n) => {
            let units = fill::<u32>(r, count * n)?;
            let strings = units
                .chunks(n.max(1))
                .map(|c| {
                    c.iter()
                        .take_while(|&&u| u != 0)
                        .map(|&u| {
                            char::from_u32(u32::from_le(u))
                                .ok_or("invalid UTF-32 character".to_string())
                        })
                        .collect::<Result<String, _>>()
                })
                .collect::<Result<Vec<_>, _>>()?;
            NpyData::Unicode(strings)
        }
    })
}

/// A float `.npy` array (float32 or float64) read a block of rows at a time, so that a
/// large input is never held whole: [`NpyRows::next_block`] hands out the next rows as
/// float32, in order.
pub struct NpyRows<R> {
    r: R,
    dtype: Dtype,
    shape: Vec<usize>,
    row_len: usize,
    rows_left: usize,
}

impl<R: Read> NpyRows<R> {
    /// Read the header of the array of `total_len` bytes in `r`.
    ///
    /// # Errors
    /// A header that is not a `.npy` float array's, or whose size the bytes do not hold.
    pub fn open(mut r: R, total_len: u64) -> Result<Self, String> {
        let (dtype, shape, _) = read_header(&mut r, total_len)?;
        if !matches!(dtype, Dtype::F32 | Dtype::F64) {
            return Err(format!("expected a float32 array, got {}", dtype.name()));
        }
        let rows = shape.first().copied().unwrap_or(1);
        let row_len = shape.iter().skip(1).product::<usize>();
        Ok(NpyRows {
            r,
            dtype,
            shape,
            row_len,
            rows_left: rows,
        })
    }

    /// The array's shape.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// The next `max_rows` rows at most, as float32 into `out` (cleared first); the number
    /// of rows read, 0 at the end.
    pub fn next_block(&mut self, max_rows: usize, out: &mut Vec<f32>) -> Result<usize, String> {
        let rows = max_rows.min(self.rows_left);
        let count = rows * self.row_len;
        out.clear();
        match read_values(&mut self.r, self.dtype, count)? {
            NpyData::F32(v) => out.extend_from_slice(&v),
            NpyData::F64(v) => out.extend(v.into_iter().map(|x| x as f32)),
            _ => unreachable!("open checked the dtype"),
        }
        self.rows_left -= rows;
        Ok(rows)
    }
}

/// Write the header of a `.npy` array of `shape` and `dtype` (format 1.0, 2.0 if the
/// header needs it), after which exactly the shape's values follow, little-endian, in
/// C order: how a large array is written a block at a time.
pub fn write_header(w: &mut impl Write, shape: &[usize], dtype: Dtype) -> std::io::Result<()> {
    let shape = match shape.len() {
        0 => "()".to_string(),
        1 => format!("({},)", shape[0]),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {shape}, }}",
        dtype.descr()
    );
    // Pad with spaces and a newline so the data starts on a 64-byte boundary.
    let (version, len_bytes) = if header.len() + 11 < 65_535 {
        (1u8, 2)
    } else {
        (2u8, 4)
    };
    let unpadded = 8 + len_bytes + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    w.write_all(MAGIC)?;
    w.write_all(&[version, 0])?;
    if version == 1 {
        w.write_all(&(header.len() as u16).to_le_bytes())?;
    } else {
        w.write_all(&(header.len() as u32).to_le_bytes())?;
    }
    w.write_all(header.as_bytes())
}

/// Write float32 values little-endian (the body of a float32 `.npy` array).
pub fn write_f32s(w: &mut impl Write, values: &[f32]) -> std::io::Result<()> {
    write_le(w, values.iter().map(|x| x.to_le_bytes()))
}

/// Write an array of `shape` in `.npy` format version 1.0 (2.0 if the header needs it).
///
/// # Panics
/// If the data's length differs from the shape's product (a bug in the caller).
pub fn write_npy(w: &mut impl Write, shape: &[usize], data: NpyDataRef<'_>) -> std::io::Result<()> {
    let dtype = data.dtype();
    let len = match data {
        NpyDataRef::F32(v) => v.len(),
        NpyDataRef::F64(v) => v.len(),
        NpyDataRef::I64(v) => v.len(),
        NpyDataRef::I32(v) => v.len(),
        NpyDataRef::U8(v) => v.len(),
        NpyDataRef::Bool(v) => v.len(),
        NpyDataRef::Unicode(v) => v.len(),
    };
    assert_eq!(
        len,
        shape.iter().product::<usize>(),
        "write_npy: data length vs shape"
    );
    write_header(w, shape, dtype)?;
    match data {
        NpyDataRef::F32(v) => write_le(w, v.iter().map(|x| x.to_le_bytes())),
        NpyDataRef::F64(v) => write_le(w, v.iter().map(|x| x.to_le_bytes())),
        NpyDataRef::I64(v) => write_le(w, v.iter().map(|x| x.to_le_bytes())),
        NpyDataRef::I32(v) => write_le(w, v.iter().map(|x| x.to_le_bytes())),
        NpyDataRef::U8(v) => w.write_all(v),
        NpyDataRef::Bool(v) => write_le(w, v.iter().map(|&b| [u8::from(b)])),
        NpyDataRef::Unicode(v) => {
            let Dtype::Unicode(n) = dtype else {
                unreachable!("unicode data has a unicode dtype")
            };
            for s in v {
                let mut units: Vec<u32> = s.chars().map(u32::from).collect();
                units.resize(n, 0);
                write_le(w, units.iter().map(|u| u.to_le_bytes()))?;
            }
            Ok(())
        }
    }
}

/// Write fixed-size little-endian chunks through a buffer.
fn write_le<const N: usize>(
    w: &mut impl Write,
    items: impl Iterator<Item = [u8; N]>,
) -> std::io::Result<()> {
    let mut buf = Vec::with_capacity(1 << 16);
    for item in items {
        buf.extend_from_slice(&item);
        if buf.len() >= (1 << 16) - N {
            w.write_all(&buf)?;
            buf.clear();
        }
    }
    w.write_all(&buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(a: &NpyArray) -> NpyArray {
        let mut bytes = Vec::new();
        let (shape, data) = a.view();
        write_npy(&mut bytes, shape, data).unwrap();
        assert_eq!(
            (bytes.len() - a.dtype().size() * a.shape.iter().product::<usize>()) % 64,
            0,
            "aligned data"
        );
        read_npy(&mut bytes.as_slice(), bytes.len() as u64).unwrap()
    }

    #[test]
    fn every_dtype_round_trips() {
        for a in [
            NpyArray {
                shape: vec![2, 3],
                data: NpyData::F32(vec![1.0, -2.5, 3.0, f32::MAX, 0.0, 1e-30]),
            },
            NpyArray {
                shape: vec![3],
                data: NpyData::F64(vec![1.0, -2.5, 1e300]),
            },
            NpyArray {
                shape: vec![2],
                data: NpyData::I64(vec![-1, i64::MAX]),
            },
            NpyArray {
                shape: vec![2],
                data: NpyData::I32(vec![-1, 7]),
            },
            NpyArray {
                shape: vec![3],
                data: NpyData::Bool(vec![true, false, true]),
            },
            NpyArray {
                shape: vec![0, 4],
                data: NpyData::F32(vec![]),
            },
            NpyArray {
                shape: vec![],
                data: NpyData::Unicode(vec!["{\"env\": \"KeyDoor-v0\", \"π\": 1}".into()]),
            },
        ] {
            assert_eq!(round_trip(&a), a);
        }
    }

    #[test]
    fn numpy_written_bytes_parse() {
        // np.save of np.arange(3, dtype=np.float32), byte for byte (NumPy 2.x, v1.0 header).
        let mut bytes =
            b"\x93NUMPY\x01\x00v\x00{'descr': '<f4', 'fortran_order': False, 'shape': (3,), }"
                .to_vec();
        bytes.resize(128 - 1, b' ');
        bytes.push(b'\n');
        for v in [0.0f32, 1.0, 2.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let a = read_npy(&mut bytes.as_slice(), bytes.len() as u64).unwrap();
        assert_eq!(
            a,
            NpyArray {
                shape: vec![3],
                data: NpyData::F32(vec![0.0, 1.0, 2.0])
            }
        );
    }

    /// Regression: the header's shape decided the allocation unbounded, so an `.npz`
    /// member whose zip entry declares the matching size (10¹² float32s, 4 TB) aborted.
    #[test]
    fn a_header_above_the_bounds_is_refused_before_allocating() {
        for (shape, bound) in [
            ("(1000000000000,)", "MAX_DATASET_ROWS"),
            ("(4, 1000000000000)", "MAX_ARRAY_BYTES"),
        ] {
            let header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
            let mut b = b"\x93NUMPY\x01\x00".to_vec();
            b.extend_from_slice(&(header.len() as u16).to_le_bytes());
            b.extend_from_slice(header.as_bytes());
            let claimed = b.len() as u64
                + if bound == "MAX_DATASET_ROWS" {
                    4_000_000_000_000
                } else {
                    16_000_000_000_000
                };
            let e = read_npy(&mut &b[..], claimed).unwrap_err();
            assert!(e.contains(bound), "{e}");
        }
    }

    #[test]
    fn malformed_headers_are_errors() {
        let good = {
            let mut b = Vec::new();
            write_npy(&mut b, &[2], NpyDataRef::F32(&[1.0, 2.0])).unwrap();
            b
        };
        let err = |b: &[u8]| read_npy(&mut &b[..], b.len() as u64).unwrap_err();
        assert!(err(&good[..good.len() - 1]).contains("truncated or corrupt"));
        assert!(err(b"\x93NUMPX\x01\x00").contains("bad magic"));
        // Patch the header in place (same length), leaving the data bytes alone.
        let patch = |from: &[u8], to: &[u8]| {
            let mut b = good.clone();
            let at = b.windows(from.len()).position(|w| w == from).unwrap();
            b[at..at + to.len()].copy_from_slice(to);
            b
        };
        assert!(err(&patch(b"<f4", b">f4")).contains("unsupported dtype \">f4\""));
        assert!(err(&patch(b"(2,)", b"(x,)")).contains("bad dimension"));
        let fortran = patch(b"False", b"True ");
        assert!(
            read_npy(&mut &fortran[..], fortran.len() as u64).is_ok(),
            "1-d Fortran order is C order"
        );
    }
}
