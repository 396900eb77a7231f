//! The PyShoe / University of Toronto CSV layout: `t_s, ax_mps2, ay_mps2, az_mps2, gx_radps,
//! gy_radps, gz_radps` in SI units, usually followed by ground-truth columns (`gt_x_m, gt_y_m`)
//! that are ignored here. Columns are found by name.

use super::text::{Split, TextLayout};
use super::{AccelUnit, Format, GyroUnit};

/// The seven columns PyShoe names, in the order t, accel, gyro.
pub const PYSHOE_COLUMNS: [&str; 7] = [
    "t_s", "ax_mps2", "ay_mps2", "az_mps2", "gx_radps", "gy_radps", "gz_radps",
];

pub(crate) fn recognise(names: &[&str]) -> Option<TextLayout> {
    let indices = super::text::find_columns(names, &PYSHOE_COLUMNS)?;
    Some(TextLayout::from_indices(
        Format::Pyshoe,
        Split::Comma,
        names,
        indices,
        (AccelUnit::Mps2, GyroUnit::Rad),
    ))
}

#[cfg(test)]
mod tests {
    use super::super::{Format, IngestOptions, SampleReader};
    use nav::ImuSample;

    const HEADER: &str = "t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps,gt_x_m,gt_y_m\n";

    #[test]
    fn reads_si_and_ignores_ground_truth_columns() {
        let input = format!("{HEADER}0.005,-2.78,0.30,-9.35,0.004,0.012,-0.008,-0.0006,-0.0005\n");
        let mut r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        assert_eq!(r.format(), Format::Pyshoe);
        let s = r.next().unwrap().unwrap();
        assert_eq!(
            s,
            ImuSample::new(0.005, [-2.78, 0.30, -9.35], [0.004, 0.012, -0.008])
        );
    }

    #[test]
    fn a_short_row_names_what_is_missing() {
        let input = format!("{HEADER}0.005,-2.78,0.30,-9.35,0.004,0.012,-0.008\n");
        let r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        let e = r.filter_map(Result::err).next().unwrap();
        assert_eq!(e.to_string(), "line 2: row has 7 fields, expected 9");
        let input = format!("{HEADER}0.005,-2.78,0.30\n");
        let r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        let e = r.filter_map(Result::err).next().unwrap();
        assert_eq!(
            e.to_string(),
            "line 2: missing column az_mps2 (row has 3 of 9 fields)"
        );
    }

    #[test]
    fn time_going_backwards_names_both_times() {
        let input = format!("{HEADER}1.240,0,0,-9.8,0,0,0,0,0\n1.234,0,0,-9.8,0,0,0,0,0\n");
        let r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        let e = r.filter_map(Result::err).next().unwrap();
        assert_eq!(
            e.to_string(),
            "line 3: time goes backwards (1.234 s after 1.240 s)"
        );
    }
}
