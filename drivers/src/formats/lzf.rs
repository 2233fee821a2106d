//! LZF, the small byte-oriented LZ77 variant that PCL uses for `DATA binary_compressed`.
//!
//! # The stream
//!
//! An LZF stream is a sequence of tokens and nothing else: no header, no length, no checksum
//! (PCL stores the compressed and uncompressed sizes itself, see [`super::pcd`]). Every token
//! starts with one control byte `c`:
//!
//! * `c < 32` (top three bits zero): a **literal run**. The next `c + 1` bytes (1 to 32) are
//!   copied to the output as they are.
//! * `c >= 32`: a **back reference**. The top three bits `l = c >> 5` (1 to 7) give the length;
//!   when `l == 7` one more byte follows and is added to it (so `l` reaches 7 + 255 = 262). The
//!   next byte `o` and the low five bits of `c` form a 13-bit distance
//!   `d = ((c & 31) << 8 | o) + 1` (1 to 8192). The decoder then copies `l + 2` bytes (3 to
//!   264), one at a time, from `d` bytes behind the current end of the output. Because the copy
//!   runs byte by byte, a reference may overlap the bytes it produces (`d < l + 2`), which is how
//!   a run of one repeated byte is coded: one literal, then a reference with `d = 1`.
//!
//! The longest output per input byte is a 3-byte reference producing 264 bytes, so no valid stream
//! expands by more than [`MAX_EXPANSION`] (264 / 3 = 88). Readers use this bound to refuse absurd
//! size claims before allocating.
//!
//! # This compressor
//!
//! A greedy single-pass matcher: a hash of the next three bytes indexes a table holding the last
//! position where that hash was seen, and each entered position links to the one entered
//! before it with the same hash. The newest `CHAIN_DEPTH` (16) of them within the 8192-byte window
//! whose bytes match are extended as far as they go (up to 264 bytes) and the longest is emitted
//! as a back reference; with none, the byte joins the pending literal run (flushed in runs of
//! at most 32). Re-encoding `data/pcl/milk_cartoon_all_small_clorox.pcd` (`drivers/benches/
//! formats.rs`) this gives 2,321,559 bytes, where the newest position alone gave 2,508,872 and
//! PCL's own file has 2,547,006 (own measurement).
//! Of the positions inside an emitted match only the last two are entered in the table: on the
//! PCL captures this was both faster and 0.4 % smaller than entering all of them (older entries
//! survive and keep matching; own measurement). The output is always valid LZF and is never
//! longer than `n + ceil(n / 32)` bytes (all literals).
//!
//! Format facts from the LZF description by Marc Lehmann (liblzf, `lzf_d.c` and its README); the
//! code here is written from that description.

use thiserror::Error;

/// Largest literal run one token can carry (control byte `0..=31` means 1 to 32 bytes).
const MAX_LITERAL: usize = 32;
/// Shortest back reference (a reference of length `l` copies `l + 2` bytes, `l >= 1`).
const MIN_MATCH: usize = 3;
/// Longest back reference: `l = 7 + 255`, plus 2.
const MAX_MATCH: usize = 7 + 255 + 2;
/// Largest distance a back reference can reach (13 bits, plus 1).
const MAX_DISTANCE: usize = 1 << 13;
/// Largest output per input byte of any valid stream: a 3-byte reference giving 264 bytes.
pub const MAX_EXPANSION: usize = MAX_MATCH / 3;
/// log2 of the hash-table size of the compressor: 2^14 entries (128 KiB of `usize`). Own
/// measurement, re-encoding `data/pcl/milk_cartoon_all_small_clorox.pcd`: 2^14 gives 2,508,872
/// bytes (PCL's own file: 2,547,006), 2^16 only 0.4 % less, 2^12 1.6 % more, at the same speed.
const HASH_LOG: u32 = 14;
/// Positions with the same hash the compressor tries at each byte, newest first, keeping the
/// longest match. Default 16: with only the newest (liblzf's single probe), periodic data whose
/// three-byte prefix recurs within a period locks onto a wrong-phase occurrence and stays at
/// 3-byte matches (a 9-byte pattern repeated 112 times packed to 674 of 1008 bytes).
const CHAIN_DEPTH: usize = 16;
/// Positions at the end of each match entered in the compressor's hash table (see the module
/// docs).
const HASHED_AT_MATCH_END: usize = 2;
/// Fixed block the decoder moves for short back references (most are 3 to 16 bytes: on the PCL
/// captures the mean is 7.5; own measurement).
const SHORT_COPY: usize = 16;
/// 2654435761, a prime close to 2^32 divided by the golden ratio: multiplying by it spreads
/// nearby keys over the whole table (Knuth's multiplicative hashing).
const FIBONACCI_MULTIPLIER: u32 = 0x9E37_79B1;
/// Marks an empty hash-table slot.
const NO_POSITION: usize = usize::MAX;

/// What is wrong with an LZF stream. Every offset is a byte index into the compressed stream.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum LzfError {
    /// A literal run announces more bytes than the stream still has.
    #[error("literal run at stream offset {offset} needs {needed} bytes but only {available} remain")]
    TruncatedLiteral {
        /// Offset of the control byte.
        offset: usize,
        /// Bytes the run announces.
        needed: usize,
        /// Bytes left after the control byte.
        available: usize,
    },
    /// A back reference is cut off before its length or distance byte.
    #[error("back reference at stream offset {offset} is cut off by the end of the stream")]
    TruncatedReference {
        /// Offset of the control byte.
        offset: usize,
    },
    /// A back reference points before the start of the output.
    #[error(
        "back reference at stream offset {offset} reaches {distance} bytes back but only {produced} \
         bytes have been decoded"
    )]
    ReferenceBeforeStart {
        /// Offset of the control byte.
        offset: usize,
        /// How far back it points.
        distance: usize,
        /// Output bytes produced so far.
        produced: usize,
    },
    /// The stream decodes to more bytes than announced.
    #[error("token at stream offset {offset} goes past the announced {expected} decoded bytes")]
    OutputOverflow {
        /// Offset of the control byte.
        offset: usize,
        /// Announced decoded size.
        expected: usize,
    },
    /// The stream ends before the announced number of bytes was decoded.
    #[error("stream ends at offset {offset} after {produced} of {expected} decoded bytes")]
    OutputShort {
        /// Length of the stream.
        offset: usize,
        /// Bytes decoded.
        produced: usize,
        /// Announced decoded size.
        expected: usize,
    },
}

impl LzfError {
    /// Byte offset in the compressed stream where the problem was found.
    pub fn offset(&self) -> usize {
        match *self {
            Self::TruncatedLiteral { offset, .. }
            | Self::TruncatedReference { offset }
            | Self::ReferenceBeforeStart { offset, .. }
            | Self::OutputOverflow { offset, .. }
            | Self::OutputShort { offset, .. } => offset,
        }
    }
}

/// The three bytes starting at `i` as one number (`i + 3 <= input.len()`).
fn read3(input: &[u8], i: usize) -> u32 {
    u32::from(input[i]) << 16 | u32::from(input[i + 1]) << 8 | u32::from(input[i + 2])
}

/// Hash of a 3-byte value into `0..2^HASH_LOG` (Fibonacci hashing).
fn hash(v: u32) -> usize {
    (v.wrapping_mul(FIBONACCI_MULTIPLIER) >> (32 - HASH_LOG)) as usize
}

/// Length of the common prefix of `input[a..]` and `input[b..]`, at most `max` (with `a < b` and
/// `b + max <= input.len()`), compared eight bytes at a time.
fn common_prefix(input: &[u8], a: usize, b: usize, max: usize) -> usize {
    let mut len = 0;
    while len + 8 <= max {
        let word = |at: usize| {
            let mut w = [0u8; 8];
            w.copy_from_slice(&input[at..at + 8]);
            u64::from_le_bytes(w)
        };
        let diff = word(a + len) ^ word(b + len);
        if diff != 0 {
            return len + (diff.trailing_zeros() / 8) as usize;
        }
        len += 8;
    }
    while len < max && input[a + len] == input[b + len] {
        len += 1;
    }
    len
}

/// Appends `literals` as literal-run tokens of at most 32 bytes each.
fn push_literals(out: &mut Vec<u8>, literals: &[u8]) {
    for run in literals.chunks(MAX_LITERAL) {
        // `run.len()` is 1..=32, so the control byte is 0..=31.
        out.push((run.len() - 1) as u8);
        out.extend_from_slice(run);
    }
}

/// Appends one back-reference token copying `len` bytes (3..=264) from `distance` bytes back
/// (1..=8192).
fn push_reference(out: &mut Vec<u8>, len: usize, distance: usize) {
    let l = len - 2;
    let d = distance - 1;
    let d_high = (d >> 8) as u8;
    let d_low = (d & 0xff) as u8;
    if l < 7 {
        out.push((l as u8) << 5 | d_high);
    } else {
        out.push(7 << 5 | d_high);
        out.push((l - 7) as u8);
    }
    out.push(d_low);
}

/// Compresses `input` into an LZF stream (see the module docs). Never fails; empty input gives an
/// empty stream.
pub fn compress(input: &[u8]) -> Vec<u8> {
    let n = input.len();
    let mut out = Vec::with_capacity(n / 2 + n / MAX_LITERAL + 1);
    // `head[h]`: the newest position entered with hash `h`; `older[j]`: the one entered before
    // `j` with the same hash (a chain per hash, newest first).
    let mut head = vec![NO_POSITION; 1 << HASH_LOG];
    let mut older = vec![NO_POSITION; n];
    let enter = |head: &mut [usize], older: &mut [usize], j: usize| {
        let h = hash(read3(input, j));
        older[j] = head[h];
        head[h] = j;
    };
    let mut literal_start = 0;
    let mut i = 0;
    while i + MIN_MATCH <= n {
        let v = read3(input, i);
        let max_len = MAX_MATCH.min(n - i);
        // The longest match among the newest `CHAIN_DEPTH` positions with this hash (the
        // nearest on a tie).
        let mut best: Option<(usize, usize)> = None;
        let mut candidate = head[hash(v)];
        for _ in 0..CHAIN_DEPTH {
            if candidate == NO_POSITION || i - candidate > MAX_DISTANCE {
                break;
            }
            if read3(input, candidate) == v {
                let len =
                    MIN_MATCH + common_prefix(input, candidate + MIN_MATCH, i + MIN_MATCH, max_len - MIN_MATCH);
                if best.is_none_or(|(l, _)| len > l) {
                    best = Some((len, candidate));
                }
                if len == max_len {
                    break;
                }
            }
            candidate = older[candidate];
        }
        enter(&mut head, &mut older, i);
        let Some((len, from)) = best else {
            i += 1;
            continue;
        };
        push_literals(&mut out, &input[literal_start..i]);
        push_reference(&mut out, len, i - from);
        let end = i + len;
        for j in (i + 1).max(end.saturating_sub(HASHED_AT_MATCH_END))..end.min(n.saturating_sub(MIN_MATCH - 1)) {
            enter(&mut head, &mut older, j);
        }
        i = end;
        literal_start = end;
    }
    push_literals(&mut out, &input[literal_start..]);
    out
}

/// Decompresses an LZF stream that must decode to exactly `expected_len` bytes.
///
/// The output is allocated once with `expected_len` bytes; callers bound `expected_len` (for
/// example by [`MAX_EXPANSION`] times the stream length) before calling. Never panics: every
/// token is checked against the stream end, the output start and the announced size first.
pub fn decompress(input: &[u8], expected_len: usize) -> Result<Vec<u8>, LzfError> {
    let mut out = vec![0u8; expected_len];
    let mut op = 0;
    let mut ip = 0;
    while let Some(&ctrl) = input.get(ip) {
        let offset = ip;
        ip += 1;
        if usize::from(ctrl) < MAX_LITERAL {
            let needed = usize::from(ctrl) + 1;
            // Fast path away from both ends: copy a whole 32-byte block; the bytes past `needed`
            // are overwritten by the tokens that follow (checked at the end: `op == expected_len`).
            if let (Some(run), Some(target)) =
                (input.get(ip..ip + MAX_LITERAL), out.get_mut(op..op + MAX_LITERAL))
            {
                target.copy_from_slice(run);
                ip += needed;
                op += needed;
                continue;
            }
            let available = input.len() - ip;
            let run = input
                .get(ip..ip + needed)
                .ok_or(LzfError::TruncatedLiteral { offset, needed, available })?;
            let target = out
                .get_mut(op..op + needed)
                .ok_or(LzfError::OutputOverflow { offset, expected: expected_len })?;
            target.copy_from_slice(run);
            ip += needed;
            op += needed;
            continue;
        }
        let mut len = usize::from(ctrl >> 5);
        if len == 7 {
            let extra = input.get(ip).ok_or(LzfError::TruncatedReference { offset })?;
            len += usize::from(*extra);
            ip += 1;
        }
        let low = input.get(ip).ok_or(LzfError::TruncatedReference { offset })?;
        ip += 1;
        let distance = (usize::from(ctrl & 0x1f) << 8 | usize::from(*low)) + 1;
        len += 2;
        if distance > op {
            return Err(LzfError::ReferenceBeforeStart { offset, distance, produced: op });
        }
        if op + len > expected_len {
            return Err(LzfError::OutputOverflow { offset, expected: expected_len });
        }
        // In range: `start + distance == op` and `op + len <= out.len()`.
        let start = op - distance;
        if len <= SHORT_COPY && len <= distance && op + SHORT_COPY <= expected_len {
            // Fast path for the common short reference: move a fixed block (the bytes past `len`
            // are overwritten by the tokens that follow, as for literals).
            out.copy_within(start..start + SHORT_COPY, op);
        } else if distance >= len {
            out.copy_within(start..start + len, op);
        } else {
            // Overlapping reference: the output repeats the `distance` bytes before `op`. Copy
            // whole periods from `start`, doubling each time (the copied prefix stays periodic).
            let mut done = 0;
            while done < len {
                let n = (len - done).min(distance + done);
                out.copy_within(start..start + n, op + done);
                done += n;
            }
        }
        op += len;
    }
    if op != expected_len {
        return Err(LzfError::OutputShort { offset: input.len(), produced: op, expected: expected_len });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periodic_data_whose_prefix_recurs_within_the_period_still_packs() {
        // The case proptest found: the pattern's first three bytes recur three bytes in, so the
        // newest position with that prefix is in the wrong phase.
        let data: Vec<u8> = [2u8, 0, 3, 2, 0, 3, 3, 3, 3].iter().copied().cycle().take(9 * 112).collect();
        let packed = compress(&data);
        assert!(packed.len() * 2 < data.len(), "{} -> {}", data.len(), packed.len());
        assert_eq!(decompress(&packed, data.len()).unwrap(), data);
    }

    #[test]
    fn empty_round_trip() {
        assert!(compress(&[]).is_empty());
        assert_eq!(decompress(&[], 0).unwrap(), Vec::<u8>::new());
    }

    #[test]
    fn hand_made_stream_decodes() {
        // literal "ab", then a reference of 6 bytes at distance 2 -> "abababab"
        let stream = [1, b'a', b'b', (4 << 5), 1];
        assert_eq!(decompress(&stream, 8).unwrap(), b"abababab");
        // long reference: l = 7 + 10 -> 19 bytes of 'z'
        let stream = [0, b'z', 7 << 5, 10, 0];
        assert_eq!(decompress(&stream, 20).unwrap(), vec![b'z'; 20]);
    }

    #[test]
    fn repeated_bytes_compress_well() {
        let data = vec![7u8; 10_000];
        let packed = compress(&data);
        assert!(packed.len() < 200, "{} bytes", packed.len());
        assert_eq!(decompress(&packed, data.len()).unwrap(), data);
    }

    #[test]
    fn errors_name_the_offset() {
        assert_eq!(
            decompress(&[5, 1, 2], 6),
            Err(LzfError::TruncatedLiteral { offset: 0, needed: 6, available: 2 })
        );
        assert_eq!(decompress(&[0, 1, 0xe0], 50), Err(LzfError::TruncatedReference { offset: 2 }));
        assert_eq!(decompress(&[1, 1, 2], 1), Err(LzfError::OutputOverflow { offset: 0, expected: 1 }));
        assert_eq!(
            decompress(&[1, 1, 2], 3),
            Err(LzfError::OutputShort { offset: 3, produced: 2, expected: 3 })
        );
        let e = decompress(&[0, 1, 0x20, 5], 10).unwrap_err();
        assert_eq!(e, LzfError::ReferenceBeforeStart { offset: 2, distance: 6, produced: 1 });
        assert!(e.to_string().contains("offset 2"), "{e}");
    }
}
