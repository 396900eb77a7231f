//! The canonical CSV layout: header `t,ax,ay,az,gx,gy,gz`, exactly seven columns, seconds,
//! m/s² and rad/s unless the options say otherwise. The simulator writes it with
//! [`write_canonical_csv_header`] and [`write_canonical_csv_row`].

use std::io::{self, Write};

use nav::ImuSample;

use super::text::{Split, TextLayout};
use super::{AccelUnit, Format, GyroUnit};

/// The canonical header's column names, in order.
pub const CANONICAL_COLUMNS: [&str; 7] = ["t", "ax", "ay", "az", "gx", "gy", "gz"];

/// The canonical layout, if the header is exactly its seven names (whitespace and letter case
/// aside). Extra columns are not canonical.
pub(crate) fn recognise(names: &[&str]) -> Option<TextLayout> {
    let exact = names.len() == CANONICAL_COLUMNS.len()
        && names
            .iter()
            .zip(CANONICAL_COLUMNS)
            .all(|(got, want)| got.eq_ignore_ascii_case(want));
    exact.then(|| {
        TextLayout::from_indices(
            Format::Csv,
            Split::Comma,
            &CANONICAL_COLUMNS,
            [0, 1, 2, 3, 4, 5, 6],
            (AccelUnit::Mps2, GyroUnit::Rad),
        )
    })
}

/// Write the canonical header line.
pub fn write_canonical_csv_header<W: Write>(mut w: W) -> io::Result<()> {
    writeln!(w, "{}", CANONICAL_COLUMNS.join(","))
}

/// Write one sample as a canonical row. `{}` prints the shortest decimal that reads back as the
/// same `f64`, so a written file reads back bit for bit (non-finite values are written as
/// `NaN`/`inf`, which the reader refuses).
pub fn write_canonical_csv_row<W: Write>(mut w: W, s: &ImuSample) -> io::Result<()> {
    let (a, g) = (&s.accel, &s.gyro);
    writeln!(
        w,
        "{},{},{},{},{},{},{}",
        s.t, a[0], a[1], a[2], g[0], g[1], g[2]
    )
}

#[cfg(test)]
mod tests {
    use super::super::{IngestErrorKind, IngestOptions, SampleReader};
    use super::*;

    fn read(input: &str, opts: &IngestOptions) -> Result<Vec<ImuSample>, String> {
        let reader = SampleReader::new(input.as_bytes(), opts).map_err(|e| e.to_string())?;
        reader.collect::<Result<_, _>>().map_err(|e| e.to_string())
    }

    /// Twelve samples at 100 Hz, at rest, z up (enough for the rate and units checks to run).
    fn still_rows(accel_z: f64) -> String {
        (0..12)
            .map(|i| format!("{},0,0,{accel_z},0.001,0,0\n", f64::from(i) * 0.01))
            .collect()
    }

    #[test]
    fn reads_si_rows_with_whitespace_crlf_and_trailing_blank_lines() {
        let input = " t , ax,ay,az,gx,gy,GZ \r\n0, 0.1, 0.2 ,9.8,0.01,0.02,0.03\r\n0.01,0.1,0.2,9.8,0.01,0.02,0.04\r\n\r\n\n";
        let got = read(input, &IngestOptions::default()).unwrap();
        assert_eq!(
            got,
            vec![
                ImuSample::new(0.0, [0.1, 0.2, 9.8], [0.01, 0.02, 0.03]),
                ImuSample::new(0.01, [0.1, 0.2, 9.8], [0.01, 0.02, 0.04]),
            ]
        );
    }

    #[test]
    fn unit_overrides_convert_to_si() {
        let opts = IngestOptions {
            accel_unit: Some(AccelUnit::G),
            gyro_unit: Some(super::super::GyroUnit::Deg),
            ..Default::default()
        };
        let got = read("t,ax,ay,az,gx,gy,gz\n0,0,0,1,180,0,0\n", &opts).unwrap();
        assert_eq!(got[0].accel.z, super::super::G);
        assert!((got[0].gyro.x - std::f64::consts::PI).abs() < 1e-15);
    }

    #[test]
    fn extra_or_missing_columns_name_the_line() {
        let e = read(
            "t,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0,0,0,7\n",
            &Default::default(),
        );
        assert_eq!(e.unwrap_err(), "line 2: row has 8 fields, expected 7");
        let e = read("t,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0\n", &Default::default());
        assert_eq!(
            e.unwrap_err(),
            "line 2: missing column gy (row has 5 of 7 fields)"
        );
    }

    #[test]
    fn bad_numbers_name_line_column_and_text() {
        let e = read(
            "t,ax,ay,az,gx,gy,gz\n0,0,0,9.8,abc,0,0\n",
            &Default::default(),
        );
        assert_eq!(e.unwrap_err(), r#"line 2: gx: "abc" is not a number"#);
        let e = read(
            "t,ax,ay,az,gx,gy,gz\n0,0,0,NaN,0,0,0\n",
            &Default::default(),
        );
        assert_eq!(e.unwrap_err(), "line 2: az: NaN is not a finite number");
        let e = read("t,ax,ay,az,gx,gy,gz\n0,0,,9.8,0,0,0\n", &Default::default());
        assert_eq!(e.unwrap_err(), "line 2: ay: empty field");
    }

    #[test]
    fn a_file_in_g_read_as_si_gets_a_units_hint() {
        let input = format!("t,ax,ay,az,gx,gy,gz\n{}", still_rows(1.0));
        let e = read(&input, &Default::default()).unwrap_err();
        assert_eq!(
            e,
            "line 2: accelerometer magnitude 1.00 at rest looks like g; pass --accel-unit g"
        );
        let opts = IngestOptions {
            accel_unit: Some(AccelUnit::G),
            ..Default::default()
        };
        assert_eq!(read(&input, &opts).unwrap().len(), 12);
        let input = format!("t,ax,ay,az,gx,gy,gz\n{}", still_rows(9.81));
        let e = read(&input, &opts).unwrap_err();
        assert_eq!(
            e,
            "line 2: accelerometer magnitude 9.81 g at rest looks like m/s²; pass --accel-unit mps2"
        );
    }

    #[test]
    fn explicit_format_must_match_the_header() {
        let opts = IngestOptions {
            format: Format::Csv,
            ..Default::default()
        };
        let e = SampleReader::new(
            &b"t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps\n"[..],
            &opts,
        )
        .err()
        .map(|e| e.kind);
        assert!(matches!(
            e,
            Some(IngestErrorKind::WrongFormat {
                found: Format::Pyshoe,
                ..
            })
        ));
    }

    #[test]
    fn writer_output_reads_back_exactly() {
        let samples = [
            ImuSample::new(0.1, [1e-300, -0.0, 9.80665], [1.0 / 3.0, 2e-7, -5.5]),
            ImuSample::new(0.2, [0.3, 0.2, 9.7], [0.0, 1e-9, 123.456e-3]),
        ];
        let mut out = Vec::new();
        write_canonical_csv_header(&mut out).unwrap();
        for s in &samples {
            write_canonical_csv_row(&mut out, s).unwrap();
        }
        let text = String::from_utf8(out).unwrap();
        assert!(text.starts_with("t,ax,ay,az,gx,gy,gz\n0.1,"));
        let got = read(&text, &Default::default()).unwrap();
        assert_eq!(got, samples);
    }
}
