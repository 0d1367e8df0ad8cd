//! Every floating-point field of `DetectConfig`: NaN, infinite or negative is a
//! `DetectError::Config` naming the field.

use structmdc_detect::{DetectConfig, DetectError};

#[test]
fn bad_values_are_config_errors_naming_the_field() {
    type Set = fn(&mut DetectConfig, f64);
    let fields: [(&str, Set); 13] = [
        ("quality_level", |c, v| c.corners.quality_level = v),
        ("min_distance_px", |c, v| c.corners.min_distance_px = v),
        ("scales", |c, v| c.lines.scales = vec![v]),
        ("min_length_px", |c, v| c.lines.min_length_px = v),
        ("max_angle_deg", |c, v| c.lines.merge.as_mut().unwrap().max_angle_deg = v),
        ("max_offset_px", |c, v| c.lines.merge.as_mut().unwrap().max_offset_px = v),
        ("max_gap_px", |c, v| c.lines.merge.as_mut().unwrap().max_gap_px = v),
        ("min_depth_m", |c, v| c.sampling.min_depth_m = v),
        ("max_depth_m", |c, v| c.sampling.max_depth_m = Some(v)),
        ("max_invalid_fraction", |c, v| c.sampling.max_invalid_fraction = v),
        ("median_rel_residual", |c, v| c.sampling.median_rel_residual = v),
        ("max_rel_residual", |c, v| c.sampling.max_rel_residual = v),
        ("line_share", |c, v| c.budget.line_share = v),
    ];
    DetectConfig::default().validate().unwrap();
    for (name, set) in fields {
        for v in [f64::NAN, f64::INFINITY, -1.0] {
            let mut c = DetectConfig::default();
            set(&mut c, v);
            match c.validate() {
                Err(DetectError::Config(m)) => assert!(m.contains(name), "{name} = {v}: {m}"),
                other => panic!("{name} = {v} accepted: {other:?}"),
            }
        }
    }
    let mut c = DetectConfig::default();
    c.budget.point_line_min_distance_px = f64::NAN;
    assert!(matches!(c.validate(), Err(DetectError::Config(m)) if m.contains("point_line_min_distance_px")));
}
