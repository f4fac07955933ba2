//! Just enough OMG CDR (little-endian, XCDR1, the encoding ROS 2 uses) to write and read the
//! message types of [`super::mcap`]: primitives aligned to their size, sequences as a `u32`
//! length then the elements. Offsets for alignment count from after the 4-byte encapsulation
//! header, as the standard says.

/// CDR_LE encapsulation header.
pub const HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A CDR writer into a byte vector.
pub struct Writer {
    pub buf: Vec<u8>,
}

impl Writer {
    pub fn with_capacity(n: usize) -> Self {
        let mut buf = Vec::with_capacity(n + 4);
        buf.extend_from_slice(&HEADER);
        Writer { buf }
    }

    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }

    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn u64(&mut self, v: u64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn seq_u32(&mut self, v: &[u32]) {
        self.u32(v.len() as u32);
        for x in v {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }

    pub fn seq_i32(&mut self, v: &[i32]) {
        self.u32(v.len() as u32);
        for x in v {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }

    pub fn seq_f32(&mut self, v: impl ExactSizeIterator<Item = f32>) {
        self.u32(v.len() as u32);
        for x in v {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }

    pub fn seq_f64(&mut self, v: impl ExactSizeIterator<Item = f64>) {
        self.u32(v.len() as u32);
        if v.len() > 0 {
            self.align(8);
        }
        for x in v {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }
}

/// Why a message could not be decoded.
#[derive(Debug, thiserror::Error)]
#[error("malformed CDR message: {0}")]
pub struct DecodeError(pub &'static str);

/// A CDR reader over a message.
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub fn new(buf: &'a [u8]) -> Result<Self, DecodeError> {
        if buf.len() < 4 || buf[..4] != HEADER {
            return Err(DecodeError("not little-endian CDR"));
        }
        Ok(Reader { buf, pos: 4 })
    }

    fn align(&mut self, n: usize) {
        let off = self.pos - 4;
        self.pos += (n - off % n) % n;
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let s = self
            .buf
            .get(self.pos..self.pos + n)
            .ok_or(DecodeError("message too short"))?;
        self.pos += n;
        Ok(s)
    }

    /// Bytes left after the read position.
    pub fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    pub fn u32(&mut self) -> Result<u32, DecodeError> {
        self.align(4);
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }

    pub fn u64(&mut self) -> Result<u64, DecodeError> {
        self.align(8);
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }

    fn len(&mut self, elem: usize) -> Result<usize, DecodeError> {
        let n = self.u32()? as usize;
        if n.saturating_mul(elem) > self.buf.len() {
            return Err(DecodeError("sequence longer than the message"));
        }
        Ok(n)
    }

    pub fn seq_u32(&mut self) -> Result<Vec<u32>, DecodeError> {
        self.seq4(u32::from_le_bytes)
    }

    /// A sequence of 4-byte little-endian numbers.
    fn seq4<T>(&mut self, from: fn([u8; 4]) -> T) -> Result<Vec<T>, DecodeError> {
        let n = self.len(4)?;
        Ok(self
            .take(4 * n)?
            .chunks_exact(4)
            .map(|c| from(c.try_into().unwrap()))
            .collect())
    }

    pub fn seq_i32(&mut self) -> Result<Vec<i32>, DecodeError> {
        Ok(self.seq_u32()?.into_iter().map(|x| x as i32).collect())
    }

    pub fn seq_f32(&mut self) -> Result<Vec<f32>, DecodeError> {
        self.seq4(f32::from_le_bytes)
    }

    pub fn seq_f64(&mut self) -> Result<Vec<f64>, DecodeError> {
        let n = self.len(8)?;
        if n > 0 {
            self.align(8);
        }
        Ok(self
            .take(8 * n)?
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_with_alignment() {
        let mut w = Writer::with_capacity(64);
        w.u32(7);
        w.u64(1 << 40);
        w.seq_u32(&[1, 2, 3]);
        w.seq_f64([1.5, -2.25].into_iter());
        w.seq_f32([0.5f32].into_iter());
        // u32 at 0, pad to 8, u64 at 8, len at 16, 3 u32, len at 32, pad to 40, f64s.
        assert_eq!(w.buf.len(), 4 + 40 + 16 + 4 + 4);
        let mut r = Reader::new(&w.buf).unwrap();
        assert_eq!(r.u32().unwrap(), 7);
        assert_eq!(r.u64().unwrap(), 1 << 40);
        assert_eq!(r.seq_u32().unwrap(), vec![1, 2, 3]);
        assert_eq!(r.seq_f64().unwrap(), vec![1.5, -2.25]);
        assert_eq!(r.seq_f32().unwrap(), vec![0.5]);
        assert!(r.u32().is_err());
    }
}
