//! CRC-framed records for append-only files: `kind u8 | len u32 | payload |
//! crc32 u32` (little-endian, the CRC over kind, len and payload). A reader
//! stops at the first frame that is short or fails its CRC: that is where a
//! power cut or crash tore the file, and everything before it is intact.

/// Largest payload accepted when reading (guards against garbage lengths).
pub const MAX_PAYLOAD: usize = 64 << 20;

/// Appends one frame to `out`.
pub fn encode(kind: u8, payload: &[u8], out: &mut Vec<u8>) {
    let len = payload.len() as u32;
    let start = out.len();
    out.push(kind);
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(payload);
    let crc = crc32fast::hash(&out[start..]);
    out.extend_from_slice(&crc.to_le_bytes());
}

/// One frame read back.
#[derive(Debug, PartialEq)]
pub struct Frame<'a> {
    pub kind: u8,
    pub payload: &'a [u8],
    /// Offset just past this frame.
    pub end: usize,
}

/// Reads the frame at `at`; `None` when the bytes there are not a whole, intact frame.
pub fn decode(buf: &[u8], at: usize) -> Option<Frame<'_>> {
    let head = buf.get(at..at + 5)?;
    let kind = head[0];
    let len = u32::from_le_bytes([head[1], head[2], head[3], head[4]]) as usize;
    if len > MAX_PAYLOAD {
        return None;
    }
    let body_end = at + 5 + len;
    let crc_bytes = buf.get(body_end..body_end + 4)?;
    let want = u32::from_le_bytes([crc_bytes[0], crc_bytes[1], crc_bytes[2], crc_bytes[3]]);
    if crc32fast::hash(&buf[at..body_end]) != want {
        return None;
    }
    Some(Frame { kind, payload: &buf[at + 5..body_end], end: body_end + 4 })
}

/// All intact frames from `start`, and the offset where intact data ends.
pub fn decode_all(buf: &[u8], start: usize) -> (Vec<Frame<'_>>, usize) {
    let mut frames = Vec::new();
    let mut at = start;
    while let Some(f) = decode(buf, at) {
        at = f.end;
        frames.push(f);
    }
    (frames, at)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_torn_tails() {
        let mut buf = Vec::new();
        encode(1, b"hello", &mut buf);
        encode(2, &[], &mut buf);
        encode(3, &[7; 300], &mut buf);
        let (frames, end) = decode_all(&buf, 0);
        assert_eq!(frames.len(), 3);
        assert_eq!(end, buf.len());
        assert_eq!(frames[0].payload, b"hello");
        assert_eq!(frames[2].payload.len(), 300);
        // Every truncation keeps exactly the whole frames before the cut.
        let ends: Vec<usize> = frames.iter().map(|f| f.end).collect();
        for cut in 0..buf.len() {
            let (f, e) = decode_all(&buf[..cut], 0);
            let whole = ends.iter().filter(|&&x| x <= cut).count();
            assert_eq!(f.len(), whole, "cut at {cut}");
            assert_eq!(e, if whole == 0 { 0 } else { ends[whole - 1] });
        }
        // A flipped bit stops reading at that frame.
        let mut bad = buf.clone();
        bad[ends[0] + 2] ^= 0x40;
        assert_eq!(decode_all(&bad, 0).0.len(), 1);
    }
}
