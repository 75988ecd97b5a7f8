//! Human-readable summaries of a flight.

use ignition_shared::verify::{Verification, ViolationTolerance};

/// Prints landing figures and the worst value of each path constraint,
/// marking VIOLATED only what lies beyond the stated tolerance.
pub fn print_verification(v: &Verification, fuel_kg: f64, altitude_m: f64) {
    let tol = ViolationTolerance::default();
    println!("re-integration ({} samples):", v.samples);
    println!("  final altitude       {:>12.3} m", altitude_m);
    println!("  distance to pad      {:>12.3} m", v.landing_miss_m);
    println!("  final speed          {:>12.3} m/s", v.final_speed_m_s);
    println!(
        "  final attitude/rate  {:>12.3e} (largest |error|, rad or rad/s)",
        v.final_other_max
    );
    println!("  fuel used            {:>12.3} kg", fuel_kg);
    println!(
        "  ignition point       ({:.1}, {:.1}, {:.1}) m",
        v.ignition_point[0], v.ignition_point[1], v.ignition_point[2]
    );
    println!(
        "  path constraints (worst over the flight; VIOLATED beyond {}% of the limit):",
        100.0 * tol.path_relative
    );
    println!(
        "    {:<16} {:>14} {:>14} {:>10} {:>9}",
        "name", "worst", "limit", "violation", "t (s)"
    );
    for w in &v.worst {
        let status = if w.relative_violation > tol.path_relative {
            "  VIOLATED"
        } else {
            ""
        };
        println!(
            "    {:<16} {:>14.5} {:>14.5} {:>9.2}% {:>9.2} {}{}",
            w.name,
            w.value,
            w.limit,
            100.0 * w.relative_violation,
            w.t_s,
            w.unit,
            status
        );
    }
    println!(
        "  nodal convex constraints between nodes (largest violation, physical units; <= 0 holds; VIOLATED beyond {}% of the constraint's terms):",
        100.0 * tol.nodal_relative
    );
    for w in &v.nodal_worst {
        let status = if w.relative_violation > tol.nodal_relative {
            "  VIOLATED"
        } else {
            ""
        };
        println!(
            "    {:<16} {:>14.6e} ({:>9.2e} relative) at t = {:.2} s{}",
            w.name, w.value, w.relative_violation, w.t_s, status
        );
    }
    let broken = v.violations(&tol).len();
    if broken == 0 {
        println!("  every constraint holds within the tolerance");
    } else {
        println!("  {broken} constraint(s) VIOLATED beyond the tolerance");
    }
}
