#![allow(clippy::needless_range_loop)] // index loops mirror the math in numeric checks
//! Scenario files: every validation rule, parse errors with positions, table
//! errors, round trips and the bundled files' values against the spec.

use ignition_shared::aero_data::kerbin_csv;
use ignition_shared::booster::{Booster, CtcsScales, Limits, Scales, Vehicle};
use ignition_shared::env::{AtmosphereModel, Planet};
use ignition_shared::model::Model;
use ignition_shared::scenario::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

fn booster_text() -> &'static str {
    Scenario::bundled_text("kerbin-rtls").unwrap()
}

fn lander_text() -> &'static str {
    Scenario::bundled_text("lander-3dof").unwrap()
}

/// Replaces the value of `key` in `[section]` (empty section: top level).
fn set(text: &str, section: &str, key: &str, value: &str) -> String {
    let mut current = String::new();
    let mut done = false;
    let mut out = Vec::new();
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with('[') {
            current = t.trim_matches(|c| c == '[' || c == ']').to_string();
        }
        let is_key = t
            .split_once('=')
            .is_some_and(|(k, _)| k.trim() == key && !t.starts_with('#'));
        if !done && current == section && is_key {
            out.push(format!("{key} = {value}"));
            done = true;
        } else {
            out.push(line.to_string());
        }
    }
    assert!(done, "test setup: no key `{key}` in [{section}]");
    out.join("\n") + "\n"
}

/// Removes the line of `key` in `[section]`.
fn remove(text: &str, section: &str, key: &str) -> String {
    let mut current = String::new();
    let mut out = Vec::new();
    let mut done = false;
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with('[') {
            current = t.trim_matches(|c| c == '[' || c == ']').to_string();
        }
        let is_key = t.split_once('=').is_some_and(|(k, _)| k.trim() == key);
        if !done && current == section && is_key && !t.starts_with('#') {
            done = true;
            continue;
        }
        out.push(line.to_string());
    }
    assert!(done, "test setup: no key `{key}` in [{section}]");
    out.join("\n") + "\n"
}

fn field_errors(text: &str) -> Vec<FieldError> {
    match Scenario::from_toml_str(text, None) {
        Err(ScenarioError::Invalid(v)) => v,
        other => panic!("expected a validation error, got {other:?}"),
    }
}

/// Exactly one field error, on `field`, showing `value`.
fn expect_one(text: &str, field: &str, value: &str) {
    let errs = field_errors(text);
    assert_eq!(
        errs.len(),
        1,
        "{field}: expected exactly one error, got {errs:#?}"
    );
    let e = &errs[0];
    assert_eq!(e.field, field, "{e:?}");
    assert!(
        e.value.contains(value),
        "{field}: value `{}` lacks `{value}`",
        e.value
    );
    assert!(!e.reason.trim().is_empty(), "{field}: empty reason");
}

// (section, key, bad value, reported field, shown value)
const BOOSTER_FAULTS: &[(&str, &str, &str, &str, &str)] = &[
    ("", "name", "\"  \"", "name", "\"  \""),
    (
        "planet",
        "mu_m3_s2",
        "-3.5316e12",
        "planet.mu_m3_s2",
        "-3531600000000",
    ),
    ("planet", "radius_m", "0.0", "planet.radius_m", "0.0"),
    (
        "planet",
        "rotation_period_s",
        "0.0",
        "planet.rotation_period_s",
        "0.0",
    ),
    (
        "planet",
        "pad_latitude_deg",
        "95.0",
        "planet.pad_latitude_deg",
        "95.0",
    ),
    ("tables", "fin_plane", "3", "tables.fin_plane", "3"),
    ("vehicle", "m_dry_kg", "-1.0", "vehicle.m_dry_kg", "-1.0"),
    (
        "vehicle",
        "m_wet_kg",
        "9000.0",
        "vehicle.m_wet_kg",
        "9000.0",
    ),
    (
        "vehicle",
        "m_wet_kg",
        "10088.0",
        "vehicle.m_wet_kg",
        "10088.0",
    ),
    (
        "vehicle",
        "j_dry_kgm2",
        "[440000.0, 0.0, 4000.0]",
        "vehicle.j_dry_kgm2",
        "0.0",
    ),
    (
        "vehicle",
        "j_wet_kgm2",
        "[560000.0, 560000.0, -1.0]",
        "vehicle.j_wet_kgm2",
        "-1.0",
    ),
    ("vehicle", "isp_s", "0.0", "vehicle.isp_s", "0.0"),
    (
        "vehicle",
        "thrust_max_n",
        "-936000.0",
        "vehicle.thrust_max_n",
        "-936000.0",
    ),
    (
        "vehicle",
        "r_engine_m",
        "[0.0, nan, -4.1]",
        "vehicle.r_engine_m",
        "NaN",
    ),
    (
        "vehicle",
        "r_fin_m",
        "[0.0, 0.0, inf]",
        "vehicle.r_fin_m",
        "inf",
    ),
    (
        "vehicle",
        "gimbal_max_deg",
        "0.0",
        "vehicle.gimbal_max_deg",
        "0.0",
    ),
    (
        "vehicle",
        "gimbal_max_deg",
        "90.0",
        "vehicle.gimbal_max_deg",
        "90.0",
    ),
    (
        "vehicle",
        "omega_max_deg_s",
        "0.0",
        "vehicle.omega_max_deg_s",
        "0.0",
    ),
    (
        "vehicle",
        "c_damp_per_s",
        "-10.0",
        "vehicle.c_damp_per_s",
        "-10.0",
    ),
    (
        "limits",
        "glideslope_deg",
        "90.0",
        "limits.glideslope_deg",
        "90.0",
    ),
    (
        "limits",
        "glideslope_deg",
        "0.0",
        "limits.glideslope_deg",
        "0.0",
    ),
    (
        "limits",
        "alpha_max_deg",
        "0.0",
        "limits.alpha_max_deg",
        "0.0",
    ),
    (
        "limits",
        "v_small_m_s",
        "-100.0",
        "limits.v_small_m_s",
        "-100.0",
    ),
    ("limits", "q_max_pa", "0.0", "limits.q_max_pa", "0.0"),
    (
        "limits",
        "q_alpha_max_pa_deg",
        "-1.0",
        "limits.q_alpha_max_pa_deg",
        "-1.0",
    ),
    (
        "limits",
        "throttle_min",
        "1.2",
        "limits.throttle_min",
        "1.2",
    ),
    (
        "limits",
        "throttle_min",
        "-0.1",
        "limits.throttle_min",
        "-0.1",
    ),
    (
        "limits",
        "throttle_max",
        "1.5",
        "limits.throttle_max",
        "1.5",
    ),
    (
        "limits",
        "throttle_max",
        "0.0",
        "limits.throttle_max",
        "0.0",
    ),
    // A valid ceiling below the floor: the floor is the one out of its range.
    (
        "limits",
        "throttle_max",
        "0.4",
        "limits.throttle_min",
        "0.5",
    ),
    (
        "limits",
        "fin_travel_max",
        "0.0",
        "limits.fin_travel_max",
        "0.0",
    ),
    (
        "limits",
        "fin_box_min_speed_m_s",
        "-1.0",
        "limits.fin_box_min_speed_m_s",
        "-1.0",
    ),
    (
        "ctcs",
        "throttle_min",
        "-20.0",
        "ctcs.throttle_min",
        "-20.0",
    ),
    ("ctcs", "alpha", "-1.0", "ctcs.alpha", "-1.0"),
    ("ctcs", "omega", "nan", "ctcs.omega", "NaN"),
    ("ctcs", "q", "-0.0005", "ctcs.q", "-0.0005"),
    ("ctcs", "q_alpha", "-inf", "ctcs.q_alpha", "-inf"),
    ("ctcs", "fin_box", "-10.0", "ctcs.fin_box", "-10.0"),
    ("scaling", "position_m", "0.0", "scaling.position_m", "0.0"),
    (
        "scaling",
        "velocity_m_s",
        "-1.0",
        "scaling.velocity_m_s",
        "-1.0",
    ),
    ("scaling", "mass_kg", "0.0", "scaling.mass_kg", "0.0"),
    ("scaling", "angle_rad", "0.0", "scaling.angle_rad", "0.0"),
    ("scaling", "rate_rad_s", "0.0", "scaling.rate_rad_s", "0.0"),
    ("scaling", "dilation_s", "0.0", "scaling.dilation_s", "0.0"),
    (
        "initial",
        "mass_kg",
        "19517.0",
        "initial.mass_kg",
        "19517.0",
    ),
    (
        "initial",
        "mass_kg",
        "10000.0",
        "initial.mass_kg",
        "10000.0",
    ),
    (
        "initial",
        "position_m",
        "[500.0, 2500.0, -10.0]",
        "initial.position_m",
        "-10.0",
    ),
    (
        "initial",
        "position_m",
        "[500.0, nan, 15000.0]",
        "initial.position_m",
        "NaN",
    ),
    (
        "initial",
        "velocity_m_s",
        "[0.0, -inf, -350.0]",
        "initial.velocity_m_s",
        "-inf",
    ),
    (
        "initial",
        "attitude_rad",
        "[nan, 0.0]",
        "initial.attitude_rad",
        "NaN",
    ),
    (
        "initial",
        "rate_rad_s",
        "[0.0, inf]",
        "initial.rate_rad_s",
        "inf",
    ),
    (
        "target",
        "position_m",
        "[0.0, 0.0, nan]",
        "target.position_m",
        "NaN",
    ),
    (
        "target",
        "velocity_m_s",
        "[inf, 0.0, 0.0]",
        "target.velocity_m_s",
        "inf",
    ),
    (
        "target",
        "attitude_rad",
        "[0.0, nan]",
        "target.attitude_rad",
        "NaN",
    ),
    (
        "target",
        "rate_rad_s",
        "[nan, 0.0]",
        "target.rate_rad_s",
        "NaN",
    ),
    ("phases", "tau_min_s", "0.0", "phases.tau_min_s", "0.0"),
    ("phases", "tau_max_s", "1.0", "phases.tau_max_s", "1.0"),
    (
        "phases",
        "tau_a_guess_s",
        "1.0",
        "phases.tau_a_guess_s",
        "1.0",
    ),
    // A guess on a bound is valid; beyond it is not.
    (
        "phases",
        "tau_p_guess_s",
        "400.5",
        "phases.tau_p_guess_s",
        "400.5",
    ),
    (
        "phases",
        "tau_a_guess_s",
        "nan",
        "phases.tau_a_guess_s",
        "NaN",
    ),
    ("optimizer", "nodes", "40", "optimizer.nodes", "40"),
    ("optimizer", "nodes", "3", "optimizer.nodes", "3"),
    (
        "optimizer",
        "steps_per_segment",
        "0",
        "optimizer.steps_per_segment",
        "0",
    ),
    (
        "optimizer",
        "trust_weight_init",
        "0.0",
        "optimizer.trust_weight_init",
        "0.0",
    ),
    (
        "optimizer",
        "trust_weight_init",
        "1e9",
        "optimizer.trust_weight_init",
        "1000000000",
    ),
    (
        "optimizer",
        "trust_weight_init",
        "1e-4",
        "optimizer.trust_weight_init",
        "0.0001",
    ),
    (
        "optimizer",
        "trust_weight_init_p1",
        "-1.0",
        "optimizer.trust_weight_init_p1",
        "-1",
    ),
    (
        "optimizer",
        "trust_weight_init_p1",
        "1e9",
        "optimizer.trust_weight_init_p1",
        "1000000000",
    ),
    (
        "optimizer",
        "trust_grow",
        "1.0",
        "optimizer.trust_grow",
        "1.0",
    ),
    (
        "optimizer",
        "trust_shrink",
        "0.5",
        "optimizer.trust_shrink",
        "0.5",
    ),
    ("optimizer", "rho0", "0.3", "optimizer.rho0", "0.3"),
    ("optimizer", "rho1", "0.8", "optimizer.rho1", "0.8"),
    ("optimizer", "rho2", "1.0", "optimizer.rho2", "1.0"),
    ("optimizer", "rho2", "inf", "optimizer.rho2", "inf"),
    ("optimizer", "w_defect", "0.0", "optimizer.w_defect", "0.0"),
    (
        "optimizer",
        "w_terminal",
        "-50.0",
        "optimizer.w_terminal",
        "-50.0",
    ),
    ("optimizer", "w_ctcs", "0.0", "optimizer.w_ctcs", "0.0"),
    ("optimizer", "w_point", "nan", "optimizer.w_point", "NaN"),
    ("optimizer", "tol", "0.0", "optimizer.tol", "0.0"),
    (
        "optimizer",
        "tol_reach",
        "-1e-3",
        "optimizer.tol_reach",
        "-0.001",
    ),
    (
        "optimizer",
        "max_iterations",
        "0",
        "optimizer.max_iterations",
        "0",
    ),
    (
        "optimizer",
        "reach_max_iterations",
        "0",
        "optimizer.reach_max_iterations",
        "0",
    ),
    (
        "optimizer",
        "trust_weight_min",
        "0.0",
        "optimizer.trust_weight_min",
        "0.0",
    ),
    (
        "optimizer",
        "trust_weight_max",
        "inf",
        "optimizer.trust_weight_max",
        "inf",
    ),
    (
        "acceptance",
        "max_defect_scaled",
        "0.0",
        "acceptance.max_defect_scaled",
        "0.0",
    ),
    (
        "acceptance",
        "landing_tolerance_m",
        "-20.0",
        "acceptance.landing_tolerance_m",
        "-20.0",
    ),
    (
        "acceptance",
        "verify_rtol",
        "0.0",
        "acceptance.verify_rtol",
        "0.0",
    ),
];

#[test]
fn each_booster_rule_names_its_field_value_and_reason() {
    for &(section, key, bad, field, shown) in BOOSTER_FAULTS {
        expect_one(&set(booster_text(), section, key, bad), field, shown);
    }
}

// (key, bad value, reported field, shown value); `initial.*` and `phases.*`
// keys are written "section.key".
const LANDER_FAULTS: &[(&str, &str, &str, &str)] = &[
    ("gravity_m_s2", "[0.0, 0.0, nan]", "gravity_m_s2", "NaN"),
    ("m_dry_kg", "0.0", "m_dry_kg", "0.0"),
    ("m_wet_kg", "1400.0", "m_wet_kg", "1400.0"),
    ("isp_s", "-225.0", "isp_s", "-225.0"),
    ("thrust_min_n", "-1.0", "thrust_min_n", "-1.0"),
    ("thrust_min_n", "36000.0", "thrust_min_n", "36000.0"),
    ("thrust_max_n", "-1.0", "thrust_max_n", "-1.0"),
    (
        "divert_accel_max_m_s2",
        "0.0",
        "divert_accel_max_m_s2",
        "0.0",
    ),
    ("glideslope_deg", "90.0", "glideslope_deg", "90.0"),
    ("glideslope_deg", "inf", "glideslope_deg", "inf"),
    ("initial.mass_kg", "2100.0", "initial.mass_kg", "2100.0"),
    ("initial.mass_kg", "1400.0", "initial.mass_kg", "1400.0"),
    (
        "initial.position_m",
        "[400.0, -300.0, -1.0]",
        "initial.position_m",
        "-1.0",
    ),
    (
        "initial.position_m",
        "[400.0, -300.0, 0.0]",
        "initial.position_m",
        "0.0",
    ),
    (
        "initial.velocity_m_s",
        "[nan, 20.0, -60.0]",
        "initial.velocity_m_s",
        "NaN",
    ),
    (
        "target.position_m",
        "[inf, 0.0, 0.0]",
        "target.position_m",
        "inf",
    ),
    (
        "target.velocity_m_s",
        "[0.0, nan, 0.0]",
        "target.velocity_m_s",
        "NaN",
    ),
    ("phases.tau_min_s", "-1.0", "phases.tau_min_s", "-1.0"),
    (
        "phases.tau_a_guess_s",
        "120.5",
        "phases.tau_a_guess_s",
        "120.5",
    ),
    ("optimizer.nodes", "6", "optimizer.nodes", "6"),
    (
        "acceptance.verify_rtol",
        "1.0",
        "acceptance.verify_rtol",
        "1.0",
    ),
    ("scaling.position_m", "0.0", "scaling.position_m", "0.0"),
    ("scaling.dilation_s", "-10.0", "scaling.dilation_s", "-10.0"),
];

#[test]
fn each_lander_rule_names_its_field_value_and_reason() {
    for &(key, bad, field, shown) in LANDER_FAULTS {
        let (section, k) = key.split_once('.').unwrap_or(("", key));
        expect_one(&set(lander_text(), section, k, bad), field, shown);
    }
    let pointing = |v: &str| {
        lander_text().replace(
            "# pointing_max_deg = 45.0",
            &format!("pointing_max_deg = {v}"),
        )
    };
    // The pointing cone is convex, and a second-order cone, below 90 deg only.
    assert!(Scenario::from_toml_str(&pointing("89.0"), None).is_ok());
    expect_one(&pointing("90.0"), "pointing_max_deg", "90.0");
    assert_eq!(
        Scenario::from_toml_str(&pointing("45.0"), None)
            .map(|s| match s {
                Scenario::Lander(l) => l.pointing_max_deg,
                _ => None,
            })
            .unwrap(),
        Some(45.0)
    );
    expect_one(&pointing("0.0"), "pointing_max_deg", "0.0");
    expect_one(&pointing("180.5"), "pointing_max_deg", "180.5");
    // Checked by the model's parameters, which the scenario embeds.
    let ctcs = lander_text().replace("# pointing_max_deg = 45.0", "thrust_min_ctcs_scale = -1.0");
    expect_one(&ctcs, "thrust_min_ctcs_scale", "-1.0");
    // A dilation guess on its bound is a valid start; a zero thrust floor
    // is an engine that may shut down.
    let on_bound = set(lander_text(), "phases", "tau_a_guess_s", "120.0");
    assert!(Scenario::from_toml_str(&on_bound, None).is_ok());
    let no_floor = set(lander_text(), "", "thrust_min_n", "0.0");
    assert!(Scenario::from_toml_str(&no_floor, None).is_ok());
}

#[test]
fn three_faults_are_all_listed() {
    let t = set(booster_text(), "vehicle", "isp_s", "-1.0");
    let t = set(&t, "optimizer", "nodes", "40");
    let t = set(&t, "initial", "position_m", "[500.0, 2500.0, -100.0]");
    let errs = field_errors(&t);
    let mut fields: Vec<&str> = errs.iter().map(|e| e.field.as_str()).collect();
    fields.sort();
    assert_eq!(
        fields,
        ["initial.position_m", "optimizer.nodes", "vehicle.isp_s"]
    );

    let t = set(lander_text(), "", "isp_s", "nan");
    let t = set(&t, "", "thrust_min_n", "40000.0");
    let t = set(&t, "phases", "tau_p_guess_s", "5.0");
    let errs = field_errors(&t);
    let mut fields: Vec<&str> = errs.iter().map(|e| e.field.as_str()).collect();
    fields.sort();
    assert_eq!(fields, ["isp_s", "phases.tau_p_guess_s", "thrust_min_n"]);
    // The message shows every one of them.
    let msg = Scenario::from_toml_str(&t, None).unwrap_err().to_string();
    for f in fields {
        assert!(msg.contains(f), "{msg}");
    }
}

#[test]
fn initial_attitude_given_exactly_once() {
    let no_att = remove(booster_text(), "initial", "attitude_rad");
    expect_one(&no_att, "initial.attitude_rad", "missing");
    let twice = booster_text().replace(
        "rate_rad_s = [0.0, 0.0]\n\n[target]",
        "attitude_deg = [-23.2, 0.0]\nrate_rad_s = [0.0, 0.0]\n\n[target]",
    );
    assert_ne!(twice, booster_text());
    expect_one(&twice, "initial.attitude_rad", "more than once");

    // attitude = "velocity" reproduces the reference attitude (alpha = 0).
    let by_rule = no_att.replace(
        "rate_rad_s = [0.0, 0.0]\n\n[target]",
        "attitude = \"velocity\"\nrate_rad_s = [0.0, 0.0]\n\n[target]",
    );
    let Scenario::Booster(b) = Scenario::from_toml_str(&by_rule, None).unwrap() else {
        panic!("booster expected")
    };
    let th = b.initial.attitude_rad().unwrap();
    assert!(
        (th[0] - (-(150.0f64 / 350.0).atan())).abs() < 1e-15,
        "{th:?}"
    );
    assert!(th[1].abs() < 1e-15);
    // For a velocity off both axes, the model itself sees alpha = 0.
    let oblique = set(
        &by_rule,
        "initial",
        "velocity_m_s",
        "[40.0, -150.0, -350.0]",
    );
    let Scenario::Booster(b) = Scenario::from_toml_str(&oblique, None).unwrap() else {
        panic!("booster expected")
    };
    let model = b.build().unwrap();
    let fc = model.flight_condition(&model.initial_state());
    assert!(fc.alpha_deg.abs() < 1e-6, "alpha = {}", fc.alpha_deg);
    let at_rest = set(&by_rule, "initial", "velocity_m_s", "[0.0, 0.0, 0.0]");
    expect_one(&at_rest, "initial.attitude", "Velocity");

    // Degrees are converted.
    let deg = no_att.replace(
        "rate_rad_s = [0.0, 0.0]\n\n[target]",
        "attitude_deg = [-30.0, 12.0]\nrate_rad_s = [0.0, 0.0]\n\n[target]",
    );
    let Scenario::Booster(b) = Scenario::from_toml_str(&deg, None).unwrap() else {
        panic!("booster expected")
    };
    let x0 = b.x0().unwrap();
    assert!((x0[7] - (-30.0f64).to_radians()).abs() < 1e-15);
    assert!((x0[8] - 12.0f64.to_radians()).abs() < 1e-15);
}

fn parse_error(text: &str) -> (Option<usize>, Option<usize>, Option<String>, String) {
    match Scenario::from_toml_str(text, None) {
        Err(ScenarioError::Parse {
            line,
            column,
            key,
            message,
        }) => (line, column, key, message),
        other => panic!("expected a parse error, got {other:?}"),
    }
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn unknown_keys_and_wrong_types_are_parse_errors_with_position_and_key() {
    let t = booster_text().replace("isp_s = 300.0", "isp_s = 300.0\nisp_vac_s = 320.0");
    let (line, col, key, msg) = parse_error(&t);
    assert_eq!(line, Some(line_of(&t, "isp_vac_s")));
    assert_eq!(col, Some(1));
    assert_eq!(key.as_deref(), Some("vehicle.isp_vac_s"));
    assert!(msg.contains("isp_vac_s"), "{msg}");

    let t = booster_text().replace("[acceptance]", "[acceptance]\nmiss_m = 3.0");
    let (line, _, key, _) = parse_error(&t);
    assert_eq!(line, Some(line_of(&t, "miss_m")));
    assert_eq!(key.as_deref(), Some("acceptance.miss_m"));

    let t = format!("{}\n[wind]\nspeed_m_s = 3.0\n", booster_text());
    let (_, _, key, msg) = parse_error(&t);
    assert_eq!(key.as_deref(), Some("wind"), "{msg}");
    assert!(msg.contains("wind"), "{msg}");

    let t = booster_text().replace(
        "name = \"kerbin-rtls\"",
        "name = \"kerbin-rtls\"\nversion = 2",
    );
    let (_, _, key, _) = parse_error(&t);
    assert_eq!(key.as_deref(), Some("version"));

    let t = set(booster_text(), "vehicle", "isp_s", "\"300\"");
    let (line, _, key, msg) = parse_error(&t);
    assert_eq!(line, Some(line_of(&t, "isp_s")));
    assert_eq!(key.as_deref(), Some("vehicle.isp_s"));
    assert!(msg.contains("string"), "{msg}");

    let t = set(booster_text(), "initial", "position_m", "[500.0, 2500.0]");
    let (_, _, key, _) = parse_error(&t);
    assert_eq!(key.as_deref(), Some("initial.position_m"));

    let t = set(booster_text(), "optimizer", "nodes", "-41");
    let (_, _, key, _) = parse_error(&t);
    assert_eq!(key.as_deref(), Some("optimizer.nodes"));

    let t = set(booster_text(), "atmosphere", "model", "\"us76\"");
    let (_, _, key, _) = parse_error(&t);
    assert_eq!(key.as_deref(), Some("atmosphere.model"));

    let t = remove(booster_text(), "vehicle", "isp_s");
    let (_, _, key, msg) = parse_error(&t);
    assert_eq!(key.as_deref(), Some("vehicle"));
    assert!(msg.contains("isp_s"), "{msg}");

    let t = remove(booster_text(), "", "model");
    let (_, _, key, _) = parse_error(&t);
    assert_eq!(key.as_deref(), Some("model"));
    let t = set(booster_text(), "", "model", "\"glider\"");
    let (line, _, key, msg) = parse_error(&t);
    assert_eq!(key.as_deref(), Some("model"));
    assert_eq!(line, Some(line_of(&t, "glider")));
    assert!(msg.contains("glider"), "{msg}");

    // Syntax.
    let t = set(booster_text(), "vehicle", "isp_s", "300.0.0");
    let (line, _, _, _) = parse_error(&t);
    assert_eq!(line, Some(line_of(&t, "300.0.0")));

    // Lander keys do not belong to the booster, and the reverse.
    let t = booster_text().replace("[planet]", "divert_accel_max_m_s2 = 3.0\n\n[planet]");
    let (_, _, key, _) = parse_error(&t);
    assert_eq!(key.as_deref(), Some("divert_accel_max_m_s2"));
    let t = lander_text().replace("[initial]", "[vehicle]\nisp_s = 1.0\n\n[initial]");
    let (_, _, key, _) = parse_error(&t);
    assert_eq!(key.as_deref(), Some("vehicle"));
}

#[test]
fn non_finite_values_are_rejected() {
    for v in ["nan", "+nan", "-nan", "inf", "+inf", "-inf"] {
        let errs = field_errors(&set(booster_text(), "vehicle", "thrust_max_n", v));
        assert_eq!(errs.len(), 1);
        assert_eq!(errs[0].field, "vehicle.thrust_max_n");
        assert!(errs[0].reason.contains("finite"), "{:?}", errs[0]);
        let errs = field_errors(&set(lander_text(), "", "thrust_max_n", v));
        assert!(errs
            .iter()
            .any(|e| e.field == "thrust_max_n" && e.reason.contains("finite")));
    }
}

#[test]
fn garbage_never_panics() {
    let mut rng = ChaCha8Rng::seed_from_u64(2533);
    let alphabet: Vec<char> = "[]={}\"'#.,-+0123456789eE naif\n\tabc_xyz\u{e9}\u{1F680}"
        .chars()
        .collect();
    for _ in 0..300 {
        let n = rng.random_range(0..200);
        let s: String = (0..n)
            .map(|_| alphabet[rng.random_range(0..alphabet.len())])
            .collect();
        assert!(Scenario::from_toml_str(&s, None).is_err());
        if let Ok(v) = serde_json::from_str::<serde_json::Value>(&s) {
            let _ = Scenario::from_json_value(&v);
        }
    }
    // Random edits of valid files: errors or valid scenarios, never a panic.
    for base in [booster_text(), lander_text()] {
        let chars: Vec<char> = base.chars().collect();
        for _ in 0..300 {
            let mut c = chars.clone();
            for _ in 0..rng.random_range(1..4) {
                let at = rng.random_range(0..c.len());
                match rng.random_range(0..3) {
                    0 => {
                        c.remove(at);
                    }
                    1 => c.insert(at, alphabet[rng.random_range(0..alphabet.len())]),
                    _ => c[at] = alphabet[rng.random_range(0..alphabet.len())],
                }
            }
            let s: String = c.into_iter().collect();
            if let Ok(sc) = Scenario::from_toml_str(&s, None) {
                assert!(sc.validate().is_ok());
            }
        }
    }
    for v in [
        serde_json::json!(null),
        serde_json::json!([1, 2]),
        serde_json::json!({"model": 3}),
        serde_json::json!({"model": "booster"}),
        serde_json::json!({"model": "lander3dof", "name": "x"}),
    ] {
        assert!(matches!(
            Scenario::from_json_value(&v),
            Err(ScenarioError::Parse { .. })
        ));
    }
    assert!(matches!(
        Scenario::load("no/such/scenario.toml"),
        Err(ScenarioError::Io { .. })
    ));
    assert!(Scenario::bundled("no-such-scenario").is_none());
}

#[test]
fn toml_and_json_round_trips_and_content_hash() {
    for name in BUNDLED {
        let s = Scenario::bundled(name).unwrap();
        assert_eq!(s.name(), name);
        let toml_text = s.to_toml_string();
        assert_eq!(Scenario::from_toml_str(&toml_text, None).unwrap(), s);
        let json = s.to_json_value();
        assert_eq!(json["model"], s.model());
        assert_eq!(Scenario::from_json_value(&json).unwrap(), s);
        let via_serde: Scenario = serde_json::from_value(json.clone()).unwrap();
        assert_eq!(via_serde, s);

        let h = s.content_hash();
        assert_eq!(h.len(), 32);
        assert!(h.chars().all(|c| c.is_ascii_hexdigit()));
        // Layout does not matter; content does.
        assert_eq!(
            Scenario::from_toml_str(&toml_text, None)
                .unwrap()
                .content_hash(),
            h
        );
        let mut reordered = json.as_object().unwrap().clone();
        let keys: Vec<String> = reordered.keys().cloned().collect();
        let mut rebuilt = serde_json::Map::new();
        for k in keys.iter().rev() {
            rebuilt.insert(k.clone(), reordered.remove(k).unwrap());
        }
        let r = Scenario::from_json_value(&serde_json::Value::Object(rebuilt)).unwrap();
        assert_eq!(r.content_hash(), h);
        let mut changed = json.clone();
        changed["optimizer"]["nodes"] = serde_json::json!(43);
        assert_ne!(
            Scenario::from_json_value(&changed).unwrap().content_hash(),
            h
        );
    }
    assert_ne!(
        Scenario::bundled("kerbin-rtls").unwrap().content_hash(),
        Scenario::bundled("lander-3dof").unwrap().content_hash()
    );
    // The JSON path validates too, and reports every bad field.
    let mut bad = Scenario::bundled("kerbin-rtls").unwrap().to_json_value();
    bad["vehicle"]["isp_s"] = serde_json::json!(-1.0);
    bad["phases"]["tau_min_s"] = serde_json::json!(0.0);
    let errs = Scenario::from_json_value(&bad).unwrap_err();
    assert_eq!(errs.field_errors().len(), 2, "{errs}");
    bad["vehicle"]["isp"] = serde_json::json!(1.0);
    assert!(matches!(
        Scenario::from_json_value(&bad),
        Err(ScenarioError::Parse { message, .. }) if message.contains("isp")
    ));
}

#[test]
fn omitted_sections_take_the_spec_defaults() {
    let mut t = booster_text().to_string();
    for section in [
        "atmosphere",
        "tables",
        "limits",
        "ctcs",
        "scaling",
        "target",
        "phases",
        "optimizer",
        "acceptance",
    ] {
        let start = t.find(&format!("[{section}]")).unwrap();
        let end = t[start + 1..]
            .find("\n[")
            .map_or(t.len(), |i| start + 2 + i);
        t.replace_range(start..end, "");
    }
    let minimal = Scenario::from_toml_str(&t, None).unwrap();
    assert_eq!(minimal, Scenario::bundled("kerbin-rtls").unwrap());
    // Partial sections of the settings structs keep the rest at defaults.
    let t = booster_text().replace("nodes = 41 ", "nodes = 21 ");
    let t = remove(&t, "optimizer", "tol");
    let Scenario::Booster(b) = Scenario::from_toml_str(&t, None).unwrap() else {
        panic!()
    };
    assert_eq!(b.optimizer.nodes, 21);
    assert_eq!(b.optimizer.tol, 1e-5);
}

#[test]
fn reference_file_holds_the_spec_values() {
    let b = BoosterScenario::reference();
    assert_eq!(b.name, "kerbin-rtls");
    // Spec section 2.
    assert_eq!(b.planet.mu_m3_s2, 3.5316e12);
    assert_eq!(b.planet.radius_m, 600_000.0);
    assert_eq!(b.planet.rotation_period_s, 21_549.425);
    assert!((b.planet.pad_latitude_deg - -(6.0 + 9.0 / 60.0) / 60.0).abs() < 1e-12);
    assert!(b.planet.rotating);
    assert_eq!(b.atmosphere.model, AtmosphereModel::Table);
    assert_eq!(b.tables.dir, None);
    assert_eq!(b.tables.fin_plane, 1);
    // Section 3 vehicle table.
    let v = &b.vehicle;
    assert_eq!((v.m_dry_kg, v.m_wet_kg), (10_088.0, 19_516.0));
    assert_eq!(v.j_dry_kgm2, [4.4e5, 4.4e5, 0.040e5]);
    assert_eq!(v.j_wet_kgm2, [5.6e5, 5.6e5, 0.053e5]);
    assert_eq!(v.isp_s, 300.0);
    assert_eq!(v.thrust_max_n, 936e3);
    assert_eq!(v.r_engine_m, [0.0, 0.0, -4.1]);
    assert_eq!(v.r_fin_m, [0.0, 0.0, 9.2]);
    assert_eq!(v.gimbal_max_deg, 10.5);
    assert_eq!(v.omega_max_deg_s, 15.0);
    assert_eq!(v.c_damp_per_s, 10.0);
    assert!(v.aerodynamics);
    // Section 4 constraint table.
    let l = &b.limits;
    assert_eq!(l.glideslope_deg, 60.0);
    assert_eq!(l.alpha_max_deg, 25.0);
    assert_eq!(l.v_small_m_s, 100.0);
    assert_eq!(l.q_max_pa, 80e3);
    assert_eq!(l.q_alpha_max_pa_deg, 1e6);
    assert_eq!((l.throttle_min, l.throttle_max), (0.5, 1.0));
    assert_eq!(l.fin_travel_max, 1.0);
    assert_eq!(l.fin_box_min_speed_m_s, 1.0);
    let c = &b.ctcs;
    assert_eq!(
        [c.throttle_min, c.alpha, c.omega, c.q, c.q_alpha, c.fin_box],
        [20.0, 1.0, 0.1, 5e-4, 1e-6, 10.0]
    );
    let s = &b.scaling;
    assert_eq!(
        (s.position_m, s.velocity_m_s, s.dilation_s),
        (1e4, 100.0, 10.0)
    );
    // Reference initial and terminal state.
    let x0 = b.x0().unwrap();
    let expect = [
        19_516.0,
        500.0,
        2500.0,
        15_000.0,
        0.0,
        -150.0,
        -350.0,
        -(150.0f64 / 350.0).atan(),
        0.0,
        0.0,
        0.0,
    ];
    assert_eq!(x0, expect);
    assert_eq!(b.target_state(), [0.0; 10]);
    // Section 4 and 4.1 settings.
    assert_eq!(
        (b.phases.tau_a_guess_s, b.phases.tau_p_guess_s),
        (40.0, 40.0)
    );
    assert!(!b.phases.fixed);
    let o = &b.optimizer;
    assert_eq!(o.nodes, 41);
    assert_eq!((o.trust_grow, o.trust_shrink), (2.0, 2.0));
    assert_eq!((o.rho0, o.rho1, o.rho2), (0.0, 0.25, 0.7));
    assert_eq!(o.trust_weight_init, 8.0);
    assert_eq!((o.w_defect, o.w_terminal, o.w_ctcs), (1000.0, 50.0, 100.0));
    assert_eq!((o.tol, o.tol_reach), (1e-5, 1e-3));
    assert_eq!(o, &OptimizerSettings::default());
    let a = &b.acceptance;
    assert_eq!((a.max_defect_scaled, a.landing_tolerance_m), (1e-3, 20.0));
    // The same values as the code's own defaults.
    assert_eq!(b.planet, Planet::kerbin());
    assert_eq!(b.vehicle, Vehicle::kerbin_booster());
    assert_eq!(b.limits, Limits::default());
    assert_eq!(b.ctcs, CtcsScales::default());
    assert_eq!(b.scaling, Scales::default());

    let built = b.build().unwrap();
    let reference = Booster::kerbin_reference();
    assert_eq!(built.x0, reference.x0);
    assert_eq!(built.target, reference.target);
    assert_eq!(built.dilation_bounds_s, reference.dilation_bounds_s);
    assert_eq!(built.planet, reference.planet);
    // Same dynamics at the initial state.
    let u = [0.1, -0.05, 0.7, 0.3, -0.2];
    let mut d1 = [0.0; 11];
    let mut d2 = [0.0; 11];
    let mut c1 = [0.0; 6];
    let mut c2 = [0.0; 6];
    use ignition_shared::model::Phase;
    built.rates(&built.x0, &u, Phase::Powered, &mut d1, &mut c1);
    reference.rates(&reference.x0, &u, Phase::Powered, &mut d2, &mut c2);
    assert_eq!(d1, d2);
    assert_eq!(c1, c2);
}

#[test]
fn fixed_phases_pin_the_dilation_bounds() {
    let t = set(booster_text(), "phases", "fixed", "true");
    let Scenario::Booster(b) = Scenario::from_toml_str(&t, None).unwrap() else {
        panic!()
    };
    assert_eq!(
        b.build().unwrap().dilation_bounds(),
        [(40.0, 40.0), (40.0, 40.0)]
    );
    let t = set(booster_text(), "atmosphere", "model", "\"isa\"");
    let Scenario::Booster(b) = Scenario::from_toml_str(&t, None).unwrap() else {
        panic!()
    };
    assert_eq!(b.build().unwrap().atmosphere.model, AtmosphereModel::Isa);
}

/// The lander file's values, and a closed-form trajectory proving the
/// problem feasible with the fixed 20 s + 20 s phases: a constant divert
/// acceleration puts the ignition state on the line to the pad with
/// v_i = -2 r_i / T2; a constant thrust acceleration then brings it to rest
/// at the pad along that line (r(s) = r_i (1 - s/T2)^2).
#[test]
fn lander_file_values_and_feasibility_certificate() {
    let l = LanderScenario::example();
    assert_eq!(l.gravity_m_s2, [0.0, 0.0, -9.81]);
    assert_eq!((l.m_wet_kg, l.m_dry_kg, l.isp_s), (2000.0, 1500.0, 225.0));
    assert_eq!(l.initial.position_m, [400.0, -300.0, 1500.0]);
    assert_eq!(l.initial.velocity_m_s, [-10.0, 20.0, -60.0]);
    assert!(l.phases.fixed);
    assert_eq!(
        (l.phases.tau_a_guess_s, l.phases.tau_p_guess_s),
        (40.0, 40.0)
    );
    let g = l.gravity_m_s2;
    let w = l.m_wet_kg * 9.81;
    assert!(l.thrust_max_n / w > 1.5 && l.thrust_max_n / w < 2.5);
    assert!(l.thrust_min_n / w > 0.2 && l.thrust_min_n / w < 0.6);

    let t1 = l.phases.tau_a_guess_s / 2.0;
    let t2 = l.phases.tau_p_guess_s / 2.0;
    let (r0, v0) = (l.initial.position_m, l.initial.velocity_m_s);
    // Net glide acceleration b with r_i + v_i t2 / 2 = 0.
    let b: [f64; 3] = std::array::from_fn(|i| {
        -(r0[i] + v0[i] * (t1 + t2 / 2.0)) / (t1 * t1 / 2.0 + t1 * t2 / 2.0)
    });
    let divert: [f64; 3] = std::array::from_fn(|i| b[i] - g[i]);
    let norm = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    assert!(
        norm(divert) <= l.divert_accel_max_m_s2,
        "divert {}",
        norm(divert)
    );
    // Glide stays above the ground (z is a parabola; check densely).
    for k in 0..=1000 {
        let t = t1 * k as f64 / 1000.0;
        assert!(r0[2] + v0[2] * t + 0.5 * b[2] * t * t > 0.0);
    }
    let ri: [f64; 3] = std::array::from_fn(|i| r0[i] + v0[i] * t1 + 0.5 * b[i] * t1 * t1);
    let vi: [f64; 3] = std::array::from_fn(|i| v0[i] + b[i] * t1);
    // Powered: constant acceleration a2 = -v_i / t2 lands at rest.
    let a2: [f64; 3] = std::array::from_fn(|i| -vi[i] / t2);
    let land: [f64; 3] = std::array::from_fn(|i| ri[i] + vi[i] * t2 + 0.5 * a2[i] * t2 * t2);
    assert!(norm(land) < 1e-9, "{land:?}");
    let u: [f64; 3] = std::array::from_fn(|i| a2[i] - g[i]);
    let un = norm(u);
    // Mass under constant thrust acceleration: m(s) = m0 exp(-|u| s / (g0 Isp)).
    let ve = 9.80665 * l.isp_s;
    let m_end = l.initial.mass_kg * (-un * t2 / ve).exp();
    assert!(m_end > l.m_dry_kg, "final mass {m_end}");
    let (thr_hi, thr_lo) = (l.initial.mass_kg * un, m_end * un);
    assert!(
        thr_hi <= l.thrust_max_n && thr_lo >= l.thrust_min_n,
        "{thr_lo}..{thr_hi} N"
    );
    // Straight line to the pad: the glideslope angle is that of r_i.
    let slope = ri[0].hypot(ri[1]).atan2(ri[2]).to_degrees();
    assert!(slope < l.glideslope_deg && ri[2] > 0.0, "slope {slope} deg");
    // Comfortable margins, so that the optimizer's tests have room.
    assert!(thr_lo - l.thrust_min_n > 0.2 * l.thrust_max_n);
    assert!(l.thrust_max_n - thr_hi > 0.2 * l.thrust_max_n);
}

// ---- table directories ----

struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let p = std::env::temp_dir().join(format!(
            "ignition-scenario-{tag}-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        Self(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Writes the Kerbin tables to `dir/veh`, with `edit` applied to file `file`.
fn write_tables(dir: &Path, file: &str, edit: impl Fn(&str) -> String) -> PathBuf {
    let veh = dir.join("veh");
    std::fs::create_dir_all(&veh).unwrap();
    for (name, text) in kerbin_csv() {
        let text = if name == file {
            edit(text)
        } else {
            text.to_string()
        };
        std::fs::write(veh.join(name), text).unwrap();
    }
    veh
}

fn with_dir(dir: &str) -> String {
    booster_text().replace(
        "# dir = \"vehicles/other\"",
        &format!("dir = {}", toml_string(dir)),
    )
}

fn toml_string(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

fn table_error(text: &str, base: Option<&Path>) -> String {
    match Scenario::from_toml_str(text, base) {
        Err(e @ ScenarioError::Table(_)) => e.to_string(),
        other => panic!("expected a table error, got {other:?}"),
    }
}

#[test]
fn external_tables_load_relative_to_the_scenario_file() {
    let tmp = TempDir::new("ok");
    write_tables(&tmp.0, "", |t| t.to_string());
    let file = tmp.0.join("s.toml");
    std::fs::write(&file, with_dir("veh")).unwrap();
    let Scenario::Booster(b) = Scenario::load(&file).unwrap() else {
        panic!()
    };
    assert_eq!(
        b.tables.dir.as_deref().map(Path::new),
        Some(tmp.0.join("veh").as_path())
    );
    let model = b.build().unwrap();
    let embedded = Booster::kerbin_reference();
    assert_eq!(model.data.body.values, embedded.data.body.values);
    // Without the base directory the relative path does not resolve.
    let msg = table_error(&with_dir("veh"), None);
    assert!(msg.contains("cannot read"), "{msg}");
}

#[test]
fn broken_table_directories_give_clear_errors() {
    let tmp = TempDir::new("bad");
    let check = |file: &str, edit: &dyn Fn(&str) -> String, expect: &[&str]| {
        let veh = write_tables(&tmp.0, file, edit);
        let msg = table_error(&with_dir("veh"), Some(&tmp.0));
        for e in expect {
            assert!(msg.contains(e), "{file}: `{msg}` lacks `{e}`");
        }
        assert!(msg.contains(&veh.join(file).display().to_string()), "{msg}");
    };
    // (a) one grid point missing.
    check(
        "body_fit.csv",
        &|t| {
            let mut lines: Vec<&str> = t.lines().collect();
            lines.remove(5);
            lines.join("\n")
        },
        &["not rectangular"],
    );
    // (b) a missing column.
    check(
        "body_fit.csv",
        &|t| t.replacen(",drag,", ",drag_coeff,", 1),
        &["missing column `drag`"],
    );
    // (c) NaN in `lift` (only the *_raw columns may hold NaN).
    check(
        "body_fit.csv",
        &|t| {
            let mut lines: Vec<String> = t.lines().map(str::to_string).collect();
            let mut cells: Vec<&str> = lines[3].split(',').collect();
            cells[2] = "NaN";
            lines[3] = cells.join(",");
            lines.join("\n")
        },
        &["NaN", "lift", "row 4"],
    );
    // (d) a grid value repeated: the Mach axis is not strictly increasing.
    check(
        "control_eff.csv",
        &|t| t.replacen("\n0.7,", "\n0.5,", 1),
        &["appears twice"],
    );
    // (e) a missing file.
    let veh = write_tables(&tmp.0, "", |t| t.to_string());
    std::fs::remove_file(veh.join("control_lims.csv")).unwrap();
    let msg = table_error(&with_dir("veh"), Some(&tmp.0));
    assert!(
        msg.contains("control_lims.csv") && msg.contains("cannot read"),
        "{msg}"
    );
    // Not a number at all.
    check(
        "aero_ref.csv",
        &|t| t.replacen("313.49696244819415", "hot", 1),
        &["not a number", "temperature"],
    );
}
