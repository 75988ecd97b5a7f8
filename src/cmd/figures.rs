//! Turning runs into the data the plots take.

use crate::plots::{PathLimits, ReachPlotData, TrajectorySeries};
use ignition_shared::booster::aero;
use ignition_shared::integrate::simulate::Sample;
use ignition_shared::mission::{Mission, Vehicle};
use ignition_shared::reach::report::ReachReport;

/// Path limits of a mission for the trajectory panel.
pub fn path_limits(mission: &Mission) -> PathLimits {
    match &mission.vehicle {
        Vehicle::Booster(b) => PathLimits {
            alpha_max_deg: b.limits.alpha_max_deg,
            q_max_pa: b.limits.q_max_pa,
            q_alpha_max_pa_deg: b.limits.q_alpha_max_pa_deg,
            throttle_min: b.limits.throttle_min,
            throttle_max: b.limits.throttle_max,
            omega_max_deg_s: b.vehicle.omega_max_deg_s,
            glideslope_deg: b.limits.glideslope_deg,
        },
        Vehicle::Lander(l) => {
            let p = l.params();
            PathLimits {
                alpha_max_deg: f64::NAN,
                q_max_pa: f64::NAN,
                q_alpha_max_pa_deg: f64::NAN,
                throttle_min: p.thrust_min_n / p.thrust_max_n,
                throttle_max: 1.0,
                omega_max_deg_s: f64::NAN,
                glideslope_deg: p.glideslope_deg,
            }
        }
    }
}

/// A plotted series from re-integrated samples.
pub fn series(mission: &Mission, name: &str, samples: &[Sample]) -> TrajectorySeries {
    let mut s = TrajectorySeries {
        name: name.to_string(),
        ..Default::default()
    };
    let ign = samples
        .iter()
        .enumerate()
        .min_by(|a, b| (a.1.tau - 0.5).abs().total_cmp(&(b.1.tau - 0.5).abs()))
        .map(|(i, _)| i);
    s.ignition_index = ign;
    for smp in samples {
        s.t_s.push(smp.t);
        s.position_m.push([smp.x[1], smp.x[2], smp.x[3]]);
        s.speed_m_s
            .push((smp.x[4].powi(2) + smp.x[5].powi(2) + smp.x[6].powi(2)).sqrt());
        match &mission.vehicle {
            Vehicle::Booster(b) => {
                let fc = b.flight_condition(&smp.x);
                s.alpha_deg.push(fc.alpha_deg);
                s.q_pa.push(fc.q_pa);
                s.q_alpha_pa_deg.push(fc.q_pa * fc.alpha_deg);
                let thr = (smp.u[0].powi(2) + smp.u[1].powi(2) + smp.u[2].powi(2)).sqrt();
                s.throttle.push(if smp.tau >= 0.5 { thr } else { f64::NAN });
                s.fins.push([smp.u[3], smp.u[4]]);
                let bx = aero::fin_box(&b.data, fc.mach, fc.alpha1_deg, fc.alpha2_deg);
                s.fin_limits.push([[bx[0].0, bx[0].1], [bx[1].0, bx[1].1]]);
                s.omega_deg_s
                    .push((smp.x[9].powi(2) + smp.x[10].powi(2)).sqrt().to_degrees());
            }
            Vehicle::Lander(l) => {
                let p = l.params();
                let thr = (smp.u[3].powi(2) + smp.u[4].powi(2) + smp.u[5].powi(2)).sqrt()
                    / p.thrust_max_n;
                s.throttle.push(if smp.tau >= 0.5 { thr } else { f64::NAN });
            }
        }
    }
    s
}

/// Reachability figure data from a report: hull, accepted points, the
/// certificates through the axis-extreme vertices and their expansion
/// routes (both by the report's one rule).
pub fn reach_data(report: &ReachReport) -> ReachPlotData {
    let point = |pid: usize| report.points[pid].point;
    let extremal = report.extremal();
    let index: std::collections::HashMap<usize, usize> = report
        .hull
        .vertices
        .iter()
        .enumerate()
        .map(|(k, &pid)| (pid, k))
        .collect();
    ReachPlotData {
        hull_vertices: report.hull.vertices.iter().map(|&pid| point(pid)).collect(),
        hull_faces: report
            .hull
            .facets
            .iter()
            .filter_map(|f| Some([*index.get(&f[0])?, *index.get(&f[1])?, *index.get(&f[2])?]))
            .collect(),
        accepted_points: report.points.iter().map(|p| p.point).collect(),
        extremal_paths: extremal
            .iter()
            .filter_map(|e| {
                let t = report.certificates.get(&e.pid)?;
                Some((
                    e.name.to_string(),
                    t.states.iter().map(|x| [x[1], x[2], x[3]]).collect(),
                ))
            })
            .collect(),
        routes: extremal
            .iter()
            .map(|e| report.route(e.pid).into_iter().map(point).collect())
            .collect(),
        volume_history: report
            .volume_history
            .iter()
            .map(|v| (v.tasks_finished, v.wall_s, v.volume_m3))
            .collect(),
        subproblem_times_s: report.tasks.iter().skip(1).map(|t| t.wall_s).collect(),
    }
}

const REFERENCE_MIN_FUEL: &str = include_str!("../../shared/data/reference/rch_min_fuel.csv");
const REFERENCE_MIN_TIME: &str = include_str!("../../shared/data/reference/rch_min_time.csv");

/// The paper's reference-implementation cost histories (iteration, cost).
pub fn reference_histories() -> Vec<(String, Vec<f64>)> {
    let parse = |text: &str| -> Vec<f64> {
        text.lines()
            .skip(1)
            .filter_map(|l| l.split(',').nth(1).and_then(|v| v.trim().parse().ok()))
            .collect()
    };
    vec![
        (
            "reference min-fuel (paper)".into(),
            parse(REFERENCE_MIN_FUEL),
        ),
        (
            "reference min-time (paper)".into(),
            parse(REFERENCE_MIN_TIME),
        ),
    ]
}
