//! CRC-framed records for append-only files: `kind u8 | len u32 | payload |
//! crc32 u32` (little-endian, the CRC over kind, len and payload).
//!
//! A reader that meets a frame that is short or fails its CRC does not stop
//! there: it resynchronises on the next offset where a whole frame of a
//! known kind passes its CRC (the CRC makes a false match a 1-in-4-billion
//! event per candidate offset) and reports the bytes it skipped as a damaged
//! range. Only damage that runs to the end of the file, with no intact frame
//! after it, is a torn tail — what a power cut or crash leaves.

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

/// Bytes `[start, end)` of a file that hold no intact frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Damage {
    pub start: u64,
    pub end: u64,
}

impl Damage {
    pub fn len(&self) -> u64 {
        self.end - self.start
    }
    pub fn is_empty(&self) -> bool {
        self.end == self.start
    }
}

/// Every intact frame of a file, the damaged ranges between them, and
/// where the intact data ends (after the last intact frame).
#[derive(Debug, Default)]
pub struct Scan<'a> {
    pub frames: Vec<Frame<'a>>,
    /// Damage followed by an intact frame: kept, never cut.
    pub damaged: Vec<Damage>,
    /// Offset just past the last intact frame; bytes after it are a torn tail.
    pub valid_end: usize,
}

/// Reads every intact frame from `start`, resynchronising after damage on
/// the next whole frame whose kind `known` accepts and whose CRC holds (in
/// sequence, a frame of any kind with a good CRC is taken: later builds may
/// add kinds).
pub fn scan(buf: &[u8], start: usize, known: impl Fn(u8) -> bool) -> Scan<'_> {
    let mut out = Scan { valid_end: start, ..Scan::default() };
    let mut at = start;
    while at < buf.len() {
        if let Some(f) = decode(buf, at) {
            at = f.end;
            out.valid_end = at;
            out.frames.push(f);
            continue;
        }
        // Damage (or a torn tail) from `at`: look for the next intact frame.
        let next = (at + 1..buf.len()).find(|&p| known(buf[p]) && decode(buf, p).is_some());
        match next {
            Some(p) => {
                out.damaged.push(Damage { start: at as u64, end: p as u64 });
                at = p;
            }
            None => break,
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode_all(buf: &[u8], start: usize) -> (Vec<Frame<'_>>, usize) {
        let s = scan(buf, start, |_| true);
        (s.frames, s.valid_end)
    }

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
    }

    #[test]
    fn a_flipped_bit_loses_only_its_frame() {
        let mut buf = Vec::new();
        for k in 0..20u8 {
            encode(2, &[k; 100], &mut buf);
        }
        let frame_len = 5 + 100 + 4;
        for bit in (0..buf.len() * 8).step_by(37) {
            let mut bad = buf.clone();
            bad[bit / 8] ^= 1 << (bit % 8);
            let s = scan(&bad, 0, |k| k == 2);
            let hit = bit / 8 / frame_len;
            let kept: Vec<u8> = s.frames.iter().map(|f| f.payload[0]).collect();
            let want: Vec<u8> = (0..20u8).filter(|&k| usize::from(k) != hit).collect();
            assert_eq!(kept, want, "bit {bit}");
            if hit == 19 {
                // The last frame damaged: indistinguishable from a torn tail.
                assert!(s.damaged.is_empty());
                assert_eq!(s.valid_end, 19 * frame_len);
            } else {
                assert_eq!(
                    s.damaged,
                    vec![Damage {
                        start: (hit * frame_len) as u64,
                        end: ((hit + 1) * frame_len) as u64
                    }],
                    "bit {bit}"
                );
                assert_eq!(s.valid_end, buf.len());
            }
        }
    }

    #[test]
    fn garbage_between_frames_is_skipped_and_reported() {
        let mut buf = Vec::new();
        encode(1, b"first", &mut buf);
        let junk_at = buf.len();
        buf.extend_from_slice(&[0xAB; 333]);
        buf.extend_from_slice(&[2, 0xFF, 0xFF, 0, 0]); // a plausible header, then nothing
        let next = buf.len();
        encode(3, b"after", &mut buf);
        let s = scan(&buf, 0, |k| (1..=3).contains(&k));
        assert_eq!(s.frames.len(), 2);
        assert_eq!(s.frames[1].payload, b"after");
        assert_eq!(s.damaged, vec![Damage { start: junk_at as u64, end: next as u64 }]);
    }
}
