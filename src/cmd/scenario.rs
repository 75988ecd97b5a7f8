//! `ignition scenario check PATH`: validates a scenario file and its tables
//! as the server and the solver would, and prints figures derived from
//! them, so that a new vehicle's numbers can be sanity-checked before a
//! job is spent on them.

use super::load_scenario;
use anyhow::Result;
use ignition_shared::aero_data::{col, AeroData};
use ignition_shared::scenario::Scenario;
use ignition_shared::tables::GridTable;

#[derive(clap::Subcommand)]
pub enum Command {
    /// Validate a scenario file (or bundled name) and its tables; print derived figures.
    Check {
        /// A scenario file (TOML) or bundled name.
        path: String,
    },
}

pub fn run(command: Command) -> Result<()> {
    match command {
        Command::Check { path } => check(&path),
    }
}

fn check(path: &str) -> Result<()> {
    let scenario = load_scenario(path)?;
    println!(
        "{} ({}): valid{}",
        scenario.name(),
        scenario.model(),
        scenario
            .description()
            .map(|d| format!(" - {d}"))
            .unwrap_or_default()
    );
    let o = scenario.optimizer();
    let ph = scenario.phases();
    let a = scenario.acceptance();
    println!(
        "  nodes {}, glide {:.1} s and powered descent {:.1} s at the guess (dilations {} and {} s{})",
        o.nodes,
        ph.tau_a_guess_s / 2.0,
        ph.tau_p_guess_s / 2.0,
        ph.tau_a_guess_s,
        ph.tau_p_guess_s,
        if ph.fixed { ", fixed" } else { "" }
    );
    println!(
        "  acceptance: defect <= {:e} scaled, landing within {} m, path constraints within {}%",
        a.max_defect_scaled,
        a.landing_tolerance_m,
        100.0 * a.max_path_violation
    );
    match &scenario {
        Scenario::Booster(b) => {
            let data = b.load_tables()?;
            let v = &b.vehicle;
            let g0 = b.planet.mu_m3_s2 / b.planet.radius_m.powi(2);
            // The engine is off until ignition: the mass there is the initial mass.
            let m = b.initial.mass_kg;
            println!(
                "  thrust to weight at ignition: {:.2} (max thrust {:.0} N, mass {:.0} kg, surface gravity {:.3} m/s^2); {:.2} when dry",
                v.thrust_max_n / (m * g0),
                v.thrust_max_n,
                m,
                g0,
                v.thrust_max_n / (v.m_dry_kg * g0)
            );
            println!(
                "  propellant {:.0} kg of {:.0} kg wet; ideal delta-v {:.0} m/s",
                m - v.m_dry_kg,
                v.m_wet_kg,
                v.isp_s * 9.80665 * (m / v.m_dry_kg).ln()
            );
            ballistic(&data, m);
            table("aero_ref.csv (atmosphere)", &data.atmosphere);
            table("body_fit.csv (body aerodynamics)", &data.body);
            table("control_eff.csv (fin polar)", &data.fins);
            table("control_lims.csv (fin no-stall bounds)", &data.fin_limits);
        }
        Scenario::Lander(l) => {
            let g = l.gravity_m_s2.iter().map(|c| c * c).sum::<f64>().sqrt();
            println!(
                "  thrust to weight at ignition: {:.2} to {:.2} (thrust {:.0} to {:.0} N, mass {:.0} kg)",
                l.thrust_min_n / (l.initial.mass_kg * g),
                l.thrust_max_n / (l.initial.mass_kg * g),
                l.thrust_min_n,
                l.thrust_max_n,
                l.initial.mass_kg
            );
        }
    }
    Ok(())
}

/// The ballistic coefficient m / (C_D S) at zero angle of attack over the
/// body table's Mach range. The table's drag column is dimensional: the
/// body drags (rho / rho_ref) 1000 C_D v^2 N, so C_D S = 2000 C_D / rho_ref.
fn ballistic(data: &AeroData, mass_kg: f64) {
    let machs = &data.body.axes[0];
    let beta = |mach: f64| {
        let [cd] = data.body.interp([mach, 0.0], [col::DRAG]);
        mass_kg * data.rho_ref() / (2000.0 * cd)
    };
    let values: Vec<(f64, f64)> = machs.iter().map(|&m| (m, beta(m))).collect();
    let (lo, hi) = values.iter().fold(
        ((f64::NAN, f64::INFINITY), (f64::NAN, f64::NEG_INFINITY)),
        |(lo, hi), &(m, b)| {
            (
                if b < lo.1 { (m, b) } else { lo },
                if b > hi.1 { (m, b) } else { hi },
            )
        },
    );
    println!(
        "  ballistic coefficient at zero angle of attack: {:.0} kg/m^2 (Mach {}) to {:.0} kg/m^2 (Mach {})",
        lo.1, lo.0, hi.1, hi.0
    );
}

fn table<const D: usize>(what: &str, t: &GridTable<D>) {
    let axes: Vec<String> = t
        .axis_names
        .iter()
        .zip(&t.axes)
        .map(|(n, a)| {
            format!(
                "{n} {} to {} ({} points)",
                a.first().copied().unwrap_or(f64::NAN),
                a.last().copied().unwrap_or(f64::NAN),
                a.len()
            )
        })
        .collect();
    let columns: Vec<String> = t
        .column_names
        .iter()
        .zip(&t.values)
        .map(|(n, v)| {
            let finite = v.iter().copied().filter(|x| x.is_finite());
            let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            });
            format!("{n} {lo:.4} to {hi:.4}")
        })
        .collect();
    println!("  {what}: {}; {}", axes.join(", "), columns.join(", "));
}
