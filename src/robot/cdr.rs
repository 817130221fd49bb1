//! CDR as ROS 2 puts it on the wire and in bags (XCDR1, little-endian,
//! plain: no member headers): a 4-byte encapsulation header `00 01 00 00`
//! (CDR_LE, no options), then each primitive aligned to its own size
//! (8 for float64) counted from the END of that header; a string is its
//! uint32 length including the terminating NUL, the bytes and the NUL; a
//! sequence is its uint32 count and the elements; a fixed array only its
//! elements.

/// The encapsulation header of little-endian plain CDR.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

pub struct CdrWriter {
    bytes: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    pub fn new() -> Self {
        let mut bytes = Vec::with_capacity(512);
        bytes.extend_from_slice(&CDR_LE_HEADER);
        Self { bytes }
    }

    /// Pads with zeros until the body (after the header) is a multiple of `n`.
    fn align(&mut self, n: usize) {
        while !(self.bytes.len() - CDR_LE_HEADER.len()).is_multiple_of(n) {
            self.bytes.push(0);
        }
    }

    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.f64(*x);
        }
    }

    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.bytes.extend_from_slice(s.as_bytes());
        self.bytes.push(0);
    }

    /// The count of a sequence that follows.
    pub fn sequence_length(&mut self, n: usize) {
        self.u32(n as u32);
    }

    pub fn finish(self) -> Vec<u8> {
        self.bytes
    }
}
