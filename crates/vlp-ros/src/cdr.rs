//! The CDR encoding of ROS 2 messages (OMG XCDR1, little-endian, as the
//! default ROS 2 middlewares write it): a four-byte encapsulation header
//! (`00 01 00 00`), then each field in order, every primitive aligned to
//! its own size counted from the end of that header; strings as a `u32`
//! length that includes a trailing NUL, then the bytes and the NUL;
//! sequences as a `u32` count, then the elements; fixed arrays as their
//! elements alone.

/// Why a message could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// The bytes end before the message does.
    #[error("the message ends early: {field} needs {needed} byte(s) at offset {offset}, {available} left")]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Its offset in the payload (after the encapsulation header).
        offset: usize,
        /// Bytes it needs.
        needed: usize,
        /// Bytes left.
        available: usize,
    },
    /// Not little- or big-endian plain CDR.
    #[error("encapsulation {0:02x?} is not plain CDR (00 00 or 00 01)")]
    Encapsulation([u8; 2]),
    /// A string that is not NUL-terminated UTF-8.
    #[error("{0}: not a NUL-terminated UTF-8 string")]
    BadString(&'static str),
    /// A sequence longer than the bytes left could hold.
    #[error("{field}: a count of {count} cannot fit in the {available} byte(s) left")]
    BadCount {
        /// The field.
        field: &'static str,
        /// The count read.
        count: u32,
        /// Bytes left.
        available: usize,
    },
    /// A value outside what the field allows.
    #[error("{field}: {why}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// What is wrong.
        why: String,
    },
}

/// Writes a CDR payload (little-endian).
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// A payload holding only the encapsulation header.
    pub fn new() -> Self {
        Self::with_capacity(64)
    }

    /// As [`new`](Self::new), with room for `bytes` of fields.
    pub fn with_capacity(bytes: usize) -> Self {
        let mut buf = Vec::with_capacity(bytes + 4);
        buf.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
        Self { buf }
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// A `uint8`, `int8`, `char`, `byte` or `bool` field.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `bool` field.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// A `uint32` field.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int32` field.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float32` field.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64` field.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `string` field.
    pub fn string(&mut self, s: &str) {
        self.u32(len_u32(s.len() + 1));
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A `uint8[]` field.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u32(len_u32(b.len()));
        self.buf.extend_from_slice(b);
    }

    /// The count of a sequence whose elements follow.
    pub fn count(&mut self, n: usize) {
        self.u32(len_u32(n));
    }

    /// The payload.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Lengths beyond `u32` cannot be encoded; a message that large (4 GiB) is
/// not something this crate makes.
fn len_u32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

/// Reads a CDR payload (either byte order).
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    data: &'a [u8],
    pos: usize,
    little: bool,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header.
    pub fn new(payload: &'a [u8]) -> Result<Self, CdrError> {
        let Some(head) = payload.get(..4) else {
            return Err(CdrError::Truncated {
                field: "encapsulation header",
                offset: 0,
                needed: 4,
                available: payload.len(),
            });
        };
        let little = match [head[0], head[1]] {
            [0x00, 0x01] => true,
            [0x00, 0x00] => false,
            other => return Err(CdrError::Encapsulation(other)),
        };
        Ok(Self {
            data: &payload[4..],
            pos: 0,
            little,
        })
    }

    fn take(&mut self, field: &'static str, align: usize, n: usize) -> Result<&'a [u8], CdrError> {
        let start = self.pos.div_ceil(align) * align;
        match self.data.get(start..start + n) {
            Some(b) => {
                self.pos = start + n;
                Ok(b)
            }
            None => Err(CdrError::Truncated {
                field,
                offset: start,
                needed: n,
                available: self.data.len().saturating_sub(start),
            }),
        }
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], CdrError> {
        let b = self.take(field, N, N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(b);
        if !self.little {
            a.reverse();
        }
        Ok(a)
    }

    /// A one-byte field.
    pub fn u8(&mut self, field: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(field, 1, 1)?[0])
    }

    /// A `bool` field (any non-zero byte is true).
    pub fn bool(&mut self, field: &'static str) -> Result<bool, CdrError> {
        Ok(self.u8(field)? != 0)
    }

    /// A `uint32` field.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.array(field)?))
    }

    /// An `int32` field.
    pub fn i32(&mut self, field: &'static str) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.array(field)?))
    }

    /// A `float32` field.
    pub fn f32(&mut self, field: &'static str) -> Result<f32, CdrError> {
        Ok(f32::from_le_bytes(self.array(field)?))
    }

    /// A `float64` field.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.array(field)?))
    }

    /// A fixed-size `float64[N]` field.
    pub fn f64s<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(field)?;
        }
        Ok(out)
    }

    /// A `string` field.
    pub fn string(&mut self, field: &'static str) -> Result<String, CdrError> {
        let n = self.u32(field)? as usize;
        if n == 0 {
            // Some writers encode the empty string with no NUL at all.
            return Ok(String::new());
        }
        let b = self.take(field, 1, n)?;
        match b.split_last() {
            Some((0, text)) => std::str::from_utf8(text)
                .map(str::to_owned)
                .map_err(|_| CdrError::BadString(field)),
            _ => Err(CdrError::BadString(field)),
        }
    }

    /// A `uint8[]` field, borrowed.
    pub fn bytes(&mut self, field: &'static str) -> Result<&'a [u8], CdrError> {
        let n = self.u32(field)? as usize;
        self.take(field, 1, n)
    }

    /// The count of a sequence whose elements are at least `min_size`
    /// bytes each (so that a damaged count cannot allocate gigabytes).
    pub fn count(&mut self, field: &'static str, min_size: usize) -> Result<usize, CdrError> {
        let count = self.u32(field)?;
        let available = self.data.len().saturating_sub(self.pos);
        if (count as usize).saturating_mul(min_size.max(1)) > available {
            return Err(CdrError::BadCount {
                field,
                count,
                available,
            });
        }
        Ok(count as usize)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn fields_are_aligned_from_the_end_of_the_header() {
        let mut w = CdrWriter::new();
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.u32(9);
        let b = w.finish();
        // header, u8, 7 bytes of padding, f64, string length 3, "ab\0", 1 pad, u32
        assert_eq!(b.len(), 4 + 1 + 7 + 8 + 4 + 3 + 1 + 4);
        assert_eq!(&b[..5], &[0, 1, 0, 0, 7]);
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.f64("b").unwrap(), 1.5);
        assert_eq!(r.string("c").unwrap(), "ab");
        assert_eq!(r.u32("d").unwrap(), 9);
        let Err(CdrError::Truncated { field: "e", .. }) = r.u32("e") else {
            panic!("read past the end")
        };
    }

    #[test]
    fn big_endian_payloads_are_read() {
        let b = [0, 0, 0, 0, 0, 0, 0, 5, 0, 0, 0, 0, 0x3f, 0xf8, 0, 0, 0, 0, 0, 0];
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.u32("n").unwrap(), 5);
        assert_eq!(r.f64("x").unwrap(), 1.5);
    }

    #[test]
    fn damage_is_named() {
        assert!(matches!(CdrReader::new(&[0, 7, 0, 0]), Err(CdrError::Encapsulation(_))));
        let mut w = CdrWriter::new();
        w.u32(1_000_000);
        let b = w.finish();
        let mut r = CdrReader::new(&b).unwrap();
        assert!(matches!(
            r.count("poses", 8),
            Err(CdrError::BadCount { field: "poses", .. })
        ));
        let mut r = CdrReader::new(&b).unwrap();
        assert!(matches!(
            r.bytes("data"),
            Err(CdrError::Truncated { field: "data", .. })
        ));
    }
}
