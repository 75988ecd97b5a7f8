//! Human-readable summaries of a flight.

use ignition_shared::verify::Verification;

/// Prints landing figures and the worst value of each path constraint.
pub fn print_verification(v: &Verification, fuel_kg: f64, altitude_m: f64) {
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
    println!("  path constraints (worst over the flight):");
    println!(
        "    {:<16} {:>14} {:>14} {:>10} {:>9}",
        "name", "worst", "limit", "violation", "t (s)"
    );
    for w in &v.worst {
        let status = if w.relative_violation > 0.0 {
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
        "  nodal convex constraints between nodes (largest violation, physical units; <= 0 holds):"
    );
    for w in &v.nodal_worst {
        let status = if w.value > 1e-9 { "  VIOLATED" } else { "" };
        println!(
            "    {:<16} {:>14.6} at t = {:.2} s{}",
            w.name, w.value, w.t_s, status
        );
    }
}
