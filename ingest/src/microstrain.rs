//! MicroStrain 3DM-GX3-25 binary streams in continuous mode: a sequence of 0xC2 or 0xCB
//! records, found again after corruption by sliding one byte at a time to the next record whose
//! checksum holds.
//!
//! # Record layout
//!
//! All multi-byte values are big-endian; floats are IEEE-754 single precision.
//!
//! | record | bytes | layout (byte offsets)                                                     |
//! |--------|-------|---------------------------------------------------------------------------|
//! | 0xC2   | 31    | 0 cmd, 1–12 accel x y z [g], 13–24 rate x y z [rad/s], 25–28 timer, 29–30 checksum |
//! | 0xCB   | 43    | as 0xC2, then 25–36 mag x y z [gauss], 37–40 timer, 41–42 checksum        |
//!
//! The checksum is the 16-bit wrapping sum of every byte before it, command byte included. The
//! timer is a `u32` at 62,500 ticks per second (16 µs) that wraps after 2³² ticks (19.1 h).
//!
//! Sources checked (the searchable corpora hold no copy of MicroStrain's own "3DM-GX3-25 Single
//! Byte Data Communications Protocol" PDF, so these are public drivers written from it):
//! - `ros-drivers/microstrain_3dmgx2_imu`, `src/3dmgx2.cc` and
//!   `include/microstrain_3dmgx2_imu/3dmgx2.h`: `CMD_ACCEL_ANGRATE = 0xC2` read into
//!   `uint8_t rep[31]`, `CMD_ACCEL_ANGRATE_MAG = 0xCB` into `rep[43]`; accel from offset 1
//!   (`extract_float(rep + k) * G`, byte-swapped from big-endian), rates from 13, mag from 25,
//!   time from 25 (0xC2) or 37 (0xCB); "Checksum is always final 2 bytes of transaction",
//!   `checksum += rep[i]` for `i < rep_len - 2` compared with the byte-swapped `u16`; and, in the
//!   later `3dmgx2.hpp`, `TICKS_PER_SEC_GX3 = 62500` (the 3DM-GX2's is 19,660,800).
//! - `paparazzi/paparazzi`, `sw/airborne/subsystems/ahrs/ahrs_gx3.c`: the same 16-bit sum
//!   checksum (`chk_calc += *buff_add++` over `GX3_MSG_LEN-2` bytes, high byte first), big-endian
//!   floats (`bef`), accel `* 9.80665` "Convert g into m/s2", timer deltas `/ 62500.0`.
//! - perls `ms_3dm_gx3.h`: `LEN_ACCEL_ANG_RATE 31`, and `ms_parseInstVector` for 0xCB reads
//!   `Header; instAccel[3]; instAngRate[3]; instMagField[3]; TimerTicks; Checksum` (43 bytes).

use std::io::{BufRead, ErrorKind};

use super::error::{IngestError, IngestErrorKind, Location};
use super::{Raw, Report};

/// Timer ticks per second of the 3DM-GX3-25.
pub const TICKS_PER_SECOND: f64 = 62_500.0;

const ACCEL_RATE: u8 = 0xC2;
const ACCEL_RATE_MAG: u8 = 0xCB;
const LEN_ACCEL_RATE: usize = 31;
const LEN_ACCEL_RATE_MAG: usize = 43;
pub(crate) const LONGEST: usize = LEN_ACCEL_RATE_MAG;

/// How much to read from the source at a time.
const CHUNK: usize = 4096;

/// The record length for a command byte, if it is one this reader decodes.
fn record_len(cmd: u8) -> Option<usize> {
    match cmd {
        ACCEL_RATE => Some(LEN_ACCEL_RATE),
        ACCEL_RATE_MAG => Some(LEN_ACCEL_RATE_MAG),
        _ => None,
    }
}

/// The 16-bit wrapping sum of the bytes.
pub(crate) fn checksum(bytes: &[u8]) -> u16 {
    bytes
        .iter()
        .fold(0u16, |sum, &b| sum.wrapping_add(u16::from(b)))
}

/// True when `bytes` starts with a complete record whose checksum holds.
pub(crate) fn starts_with_record(bytes: &[u8]) -> bool {
    let Some(&cmd) = bytes.first() else {
        return false;
    };
    match record_len(cmd) {
        Some(len) if bytes.len() >= len => {
            let (body, sum) = (&bytes[..len - 2], &bytes[len - 2..len]);
            checksum(body) == u16::from_be_bytes([sum[0], sum[1]])
        }
        _ => false,
    }
}

fn be_f32(b: &[u8], at: usize) -> f64 {
    f64::from(f32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]))
}

/// Records of a binary stream, in g and rad/s, with the timer unwrapped.
pub(crate) struct BinaryDecoder<R> {
    inner: R,
    /// Bytes read but not yet decoded: `buf[start..]`, never more than `LONGEST + CHUNK`.
    buf: Vec<u8>,
    start: usize,
    /// Stream offset of `buf[start]`.
    offset: u64,
    eof: bool,
    /// A run of skipped bytes not yet reported: (offset of its first byte, length).
    skipped: Option<(u64, u64)>,
    /// The last raw timer value and its unwrapped tick count.
    timer: Option<(u32, i64)>,
    records: u64,
}

impl<R: BufRead> BinaryDecoder<R> {
    pub fn new(inner: R) -> Self {
        Self {
            inner,
            buf: Vec::with_capacity(LONGEST + CHUNK),
            start: 0,
            offset: 0,
            eof: false,
            skipped: None,
            timer: None,
            records: 0,
        }
    }

    /// Make at least `n` bytes available unless the input ends first; returns what is there.
    fn fill(&mut self, n: usize) -> Result<usize, IngestError> {
        while self.buf.len() - self.start < n && !self.eof {
            self.buf.drain(..self.start); // fewer than `n` bytes move
            self.start = 0;
            let available = match self.inner.fill_buf() {
                Ok(bytes) => bytes,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(e) => {
                    let at = Location::Byte(self.offset);
                    return Err(IngestError::new(at, IngestErrorKind::Io(e)));
                }
            };
            if available.is_empty() {
                self.eof = true;
                break;
            }
            let take = available.len().min(CHUNK);
            self.buf.extend_from_slice(&available[..take]);
            self.inner.consume(take);
        }
        Ok(self.buf.len() - self.start)
    }

    fn report_skipped(&mut self, report: &mut Report, at_end: bool) {
        if let Some((from, count)) = self.skipped.take() {
            let message = if at_end {
                format!(
                    "{count} bytes at the end do not form a complete record (truncated final record?)"
                )
            } else {
                format!(
                    "skipped {count} bytes (bad checksum or unknown record type) to resynchronise at byte {}",
                    from + count
                )
            };
            report.warn(Location::Byte(from), message);
        }
    }

    /// The next record, or `None` at the end of the stream.
    pub fn next_raw(&mut self, report: &mut Report) -> Option<Result<Raw, IngestError>> {
        loop {
            let available = match self.fill(LONGEST) {
                Ok(n) => n,
                Err(e) => return Some(Err(e)),
            };
            if available == 0 {
                self.report_skipped(report, true);
                if self.records == 0 {
                    let kind = IngestErrorKind::NoRecord { bytes: self.offset };
                    return Some(Err(IngestError::new(Location::Start, kind)));
                }
                return None;
            }
            let window = &self.buf[self.start..];
            if starts_with_record(window) {
                let len = record_len(window[0]).unwrap_or(LONGEST);
                let raw = self.decode(len);
                self.report_skipped(report, false);
                self.start += len;
                self.offset += len as u64;
                self.records += 1;
                return Some(Ok(raw));
            }
            // Not a record here: slide one byte and look again.
            let run = self.skipped.get_or_insert((self.offset, 0));
            run.1 += 1;
            report.stats.bytes_skipped += 1;
            self.start += 1;
            self.offset += 1;
        }
    }

    fn decode(&mut self, len: usize) -> Raw {
        let r = &self.buf[self.start..self.start + len];
        let accel = [be_f32(r, 1), be_f32(r, 5), be_f32(r, 9)];
        let gyro = [be_f32(r, 13), be_f32(r, 17), be_f32(r, 21)];
        let at = len - 6;
        let raw_timer = u32::from_be_bytes([r[at], r[at + 1], r[at + 2], r[at + 3]]);
        // Unwrap the counter: the step from the last value, read modulo 2³² as a signed
        // number, is right across a wrap and keeps a real step backwards negative (so
        // validation can refuse it) for any gap under 2³¹ ticks (9.5 h).
        let ticks = match self.timer {
            None => i64::from(raw_timer),
            Some((last_raw, last_ticks)) => {
                last_ticks + i64::from(raw_timer.wrapping_sub(last_raw) as i32)
            }
        };
        self.timer = Some((raw_timer, ticks));
        Raw {
            location: Location::Byte(self.offset),
            t: ticks as f64 / TICKS_PER_SECOND,
            accel,
            gyro,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::{Format, G, IngestOptions, SampleReader};
    use super::*;

    /// A test-only encoder: one record with the given command byte (0xC2 or 0xCB).
    pub(crate) fn encode(cmd: u8, accel_g: [f32; 3], gyro: [f32; 3], timer: u32) -> Vec<u8> {
        let mut r = vec![cmd];
        for v in accel_g.iter().chain(&gyro) {
            r.extend(v.to_be_bytes());
        }
        if cmd == ACCEL_RATE_MAG {
            for v in [0.2f32, -0.1, 0.45] {
                r.extend(v.to_be_bytes());
            }
        }
        r.extend(timer.to_be_bytes());
        let sum = checksum(&r);
        r.extend(sum.to_be_bytes());
        r
    }

    const TICKS_100HZ: u32 = 625;

    fn stream(n: u32, start: u32) -> Vec<u8> {
        (0..n)
            .flat_map(|i| {
                let cmd = if i % 2 == 0 { 0xC2 } else { 0xCB };
                let timer = start.wrapping_add(i * TICKS_100HZ);
                encode(cmd, [0.0, 0.0, 1.0], [0.01 * i as f32, 0.0, 0.0], timer)
            })
            .collect()
    }

    fn read_all(bytes: &[u8], format: Format) -> (Vec<nav::ImuSample>, SampleReader<&[u8]>) {
        let opts = IngestOptions {
            format,
            ..Default::default()
        };
        let mut r = SampleReader::new(bytes, &opts).unwrap();
        let samples = r.by_ref().collect::<Result<Vec<_>, _>>().unwrap();
        (samples, r)
    }

    #[test]
    fn record_lengths_match_the_protocol() {
        assert_eq!(encode(0xC2, [0.0; 3], [0.0; 3], 0).len(), 31);
        assert_eq!(encode(0xCB, [0.0; 3], [0.0; 3], 0).len(), 43);
    }

    #[test]
    fn decodes_c2_and_cb_records_in_si() {
        let bytes = stream(4, 1000);
        let (samples, r) = read_all(&bytes, Format::Auto);
        assert_eq!(r.format(), Format::MicroStrain);
        assert_eq!(samples.len(), 4);
        assert_eq!(samples[0].t, 1000.0 / 62_500.0);
        assert_eq!(samples[3].t, (1000.0 + 3.0 * 625.0) / 62_500.0);
        assert_eq!(samples[1].accel.z, G);
        assert_eq!(samples[3].gyro.x, f64::from(0.03f32));
        assert_eq!(r.stats().bytes_skipped, 0);
    }

    #[test]
    fn resynchronises_after_a_corrupted_byte_and_counts_what_it_skipped() {
        let mut bytes = stream(6, 0);
        // Corrupt one byte inside the third record (a 0xC2 starting at 31 + 43 = 74).
        bytes[74 + 10] ^= 0x55;
        let (samples, mut r) = read_all(&bytes, Format::Auto);
        assert_eq!(samples.len(), 5);
        assert_eq!(r.stats().bytes_skipped, 31);
        let w = r.take_warnings();
        assert_eq!(w.len(), 1);
        assert_eq!(
            w[0].to_string(),
            "byte 74: skipped 31 bytes (bad checksum or unknown record type) to resynchronise at byte 105"
        );
        // Time goes on from the record after the damaged one.
        assert_eq!(samples[2].t, 3.0 * 625.0 / 62_500.0);
    }

    #[test]
    fn leading_garbage_is_skipped_when_the_format_is_given() {
        let mut bytes = b"garbage".to_vec();
        bytes.extend(stream(3, 0));
        let opts = IngestOptions::default();
        assert!(matches!(
            SampleReader::new(&bytes[..], &opts).err().map(|e| e.kind),
            Some(IngestErrorKind::UnknownBinary { .. })
        ));
        let (samples, r) = read_all(&bytes, Format::MicroStrain);
        assert_eq!(samples.len(), 3);
        assert_eq!(r.stats().bytes_skipped, 7);
    }

    #[test]
    fn timer_wrap_around_keeps_time_increasing() {
        let start = u32::MAX - 2 * TICKS_100HZ + 100;
        let bytes = stream(5, start);
        let (samples, _) = read_all(&bytes, Format::MicroStrain);
        assert_eq!(samples.len(), 5);
        for pair in samples.windows(2) {
            assert!((pair[1].t - pair[0].t - 0.01).abs() < 1e-9, "{pair:?}");
        }
        assert!(samples[4].t > f64::from(u32::MAX) / 62_500.0);
    }

    #[test]
    fn a_truncated_final_record_is_a_warning() {
        let mut bytes = stream(3, 0);
        bytes.extend(&encode(0xCB, [0.0, 0.0, 1.0], [0.0; 3], 3 * 625)[..20]);
        let (samples, mut r) = read_all(&bytes, Format::MicroStrain);
        assert_eq!(samples.len(), 3);
        assert_eq!(r.stats().bytes_skipped, 20);
        let w = r.take_warnings();
        assert_eq!(
            w[0].to_string(),
            "byte 105: 20 bytes at the end do not form a complete record (truncated final record?)"
        );
    }

    #[test]
    fn a_step_back_of_the_timer_is_time_going_backwards() {
        let mut bytes = stream(2, 10_000);
        bytes.extend(encode(0xC2, [0.0, 0.0, 1.0], [0.0; 3], 9_000));
        let opts = IngestOptions::default();
        let r = SampleReader::new(&bytes[..], &opts).unwrap();
        let e = r.filter_map(Result::err).next().unwrap();
        assert_eq!(
            e.to_string(),
            "byte 74: time goes backwards (0.144 s after 0.170 s)"
        );
    }

    #[test]
    fn no_valid_record_at_all_is_an_error() {
        let opts = IngestOptions {
            format: Format::MicroStrain,
            ..Default::default()
        };
        let r = SampleReader::new(&[0xC2u8, 1, 2, 3][..], &opts).unwrap();
        let e: Vec<_> = r.collect();
        assert_eq!(e.len(), 1);
        assert_eq!(
            e[0].as_ref().unwrap_err().to_string(),
            "no valid MicroStrain 0xC2/0xCB record in 4 bytes"
        );
    }
}
