//! The simulator's configuration as a file gives it: JSON with defaults, and errors that name
//! the setting at fault.

use nav::sim::{ImuErrorModel, SimConfig, Simulator};
use nav::{Error, Rotation};

mod sim {
    use super::*;

    #[test]
    fn config_and_meta_round_trip_through_json() {
        let cfg = SimConfig {
            seed: 99,
            rotation: Rotation::scheme(2, 6f64.to_radians()).unwrap(),
            errors: ImuErrorModel {
                gyro_bias: Some([0.0, 0.0, 0.15f64.to_radians()]),
                ..ImuErrorModel::default()
            },
            ..SimConfig::default()
        };
        let json = serde_json::to_string(&cfg).unwrap();
        let back: SimConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back, cfg);
        let meta = Simulator::new(cfg).unwrap().meta().clone();
        let json = serde_json::to_string_pretty(&meta).unwrap();
        assert_eq!(
            serde_json::from_str::<nav::sim::SimMeta>(&json).unwrap(),
            meta
        );
    }

    #[test]
    fn a_partial_file_takes_the_defaults_for_the_rest() {
        let json = r#"{
            "seed": 7,
            "rounds": 2,
            "rotation": {"mode": "continuous", "rate_rad_s": 0.1},
            "errors": {"gyro_bias": [0.0, 0.0, 0.002]}
        }"#;
        let cfg: SimConfig = serde_json::from_str(json).unwrap();
        let want = SimConfig {
            seed: 7,
            rounds: 2,
            rotation: Rotation::Continuous { rate_rad_s: 0.1 },
            errors: ImuErrorModel {
                gyro_bias: Some([0.0, 0.0, 0.002]),
                ..ImuErrorModel::default()
            },
            ..SimConfig::default()
        };
        assert_eq!(cfg, want);
    }

    #[test]
    fn a_misspelt_setting_is_refused() {
        let err = serde_json::from_str::<SimConfig>(r#"{"round": 3}"#).unwrap_err();
        assert!(err.to_string().contains("round"), "{err}");
        let err = serde_json::from_str::<SimConfig>(r#"{"errors": {"gyro_bias_z": 1}}"#);
        assert!(err.is_err());
    }

    #[test]
    fn a_bad_setting_is_named() {
        let cases = [
            (
                "rate_hz",
                SimConfig {
                    rate_hz: -200.0,
                    ..SimConfig::default()
                },
            ),
            (
                "rotation",
                SimConfig {
                    rotation: Rotation::Auto,
                    ..SimConfig::default()
                },
            ),
            (
                "office_length_m",
                SimConfig {
                    office_length_m: 1.0,
                    ..SimConfig::default()
                },
            ),
            (
                "errors.accel_bias",
                SimConfig {
                    errors: ImuErrorModel {
                        accel_bias: Some([0.0, f64::INFINITY, 0.0]),
                        ..ImuErrorModel::default()
                    },
                    ..SimConfig::default()
                },
            ),
            (
                "initial_standstill_s",
                SimConfig {
                    rounds: 0,
                    initial_standstill_s: 0.0,
                    final_standstill_s: 0.0,
                    ..SimConfig::default()
                },
            ),
        ];
        for (want, cfg) in cases {
            match Simulator::new(cfg) {
                Err(Error::Config { name, reason }) => {
                    assert_eq!(name, want, "{reason}");
                    assert!(!reason.is_empty());
                }
                other => panic!("{want}: {:?}", other.map(|s| s.meta().clone())),
            }
        }
    }
}
