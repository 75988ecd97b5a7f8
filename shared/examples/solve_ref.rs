use ignition_shared::booster::Booster;
use ignition_shared::optim::{guess, solve, Goal, ScpSettings};
use ignition_shared::wire::Objective;
fn main() {
    let mut b = Booster::kerbin_reference();
    if std::env::var("NOAERO").is_ok() {
        b.vehicle.aerodynamics = false;
    }
    if std::env::var("NOGS").is_ok() { b.limits.glideslope_deg = 89.0; } if std::env::var("NOQ").is_ok() {
        b.limits.q_max_pa = 1e9;
        b.limits.q_alpha_max_pa_deg = 1e12;
    }
    if let Ok(v) = std::env::var("RSCALE") {
        b.scales.rate_rad_s = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("DSCALE") {
        b.scales.dilation_s = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("PSCALE") {
        b.scales.position_m = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("VSCALE") {
        b.scales.velocity_m_s = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("ASCALE") {
        b.scales.angle_rad = v.parse().unwrap();
    }
    let mut s = ScpSettings::default();
    if let Ok(v) = std::env::var("WM") {
        s.w_defect = v.parse().unwrap();
    }
    if let Ok(v) = std::env::var("WN") {
        s.w_terminal = v.parse().unwrap();
    }
    s.max_iterations = std::env::var("ITERS")
        .map(|v| v.parse().unwrap())
        .unwrap_or(100);
    if let Some(a) = std::env::args().nth(1) {
        s.steps_per_segment = a.parse().unwrap();
    }
    let init = guess::zero_control(&b, 41, [40.0, 40.0], s.steps_per_segment);
    let obj = if std::env::args().nth(2).as_deref() == Some("time") {
        Objective::MinTime
    } else {
        Objective::MinFuel
    };
    let out = solve(&b, &Goal::Objective(obj), init, &s, &mut |r| {
        println!("it {:3} J={:12.6e} cand={:12.6e} dmax={:9.2e} r={:9.3e} rho={:7.3} {} step={:9.2e} lin={:.1}ms asm={:.1}ms sol={:.1}ms ({})",
            r.iteration, r.cost, r.candidate_cost, r.max_defect, r.trust_weight, r.rho, if r.accepted {"A"} else {"R"}, r.step, r.linearize_s*1e3, r.assemble_s*1e3, r.solve_s*1e3, r.clarabel_iterations);
    }).unwrap();
    let sol = &out.solution;
    for k in [0usize, 10, 19, 20, 21, 30, 39, 40] {
        println!(
            "node {k}: x={:?} u={:?}",
            sol.iterate.x[k]
                .iter()
                .map(|v| format!("{v:.3}"))
                .collect::<Vec<_>>(),
            sol.iterate.u[k]
                .iter()
                .map(|v| format!("{v:.3}"))
                .collect::<Vec<_>>()
        );
    }
    let ends = ignition_shared::optim::linearize::propagate_all(&b, &sol.iterate, s.steps_per_segment);
    let sc = ignition_shared::model::Model::state_scale(&b);
    for (k, e) in ends.iter().enumerate() { let d: Vec<f64> = (0..11).map(|i| (sol.iterate.x[k+1][i]-e[i])/sc[i]).collect(); let m = d.iter().fold(0.0f64, |a, b| a.max(b.abs())); if m > 1e-4 { println!("seg {k} m={m:.1e}: defect {:?} ctcs {:?}", d.iter().map(|v| format!("{v:.1e}")).collect::<Vec<_>>(), &e[11..]); } }
    println!(
        "{:?} fuel={:.1} kg time={:.2} s ign={:?} maxdef={:e} term={:e} ctcs={:e} wall={:.2}s",
        out.status,
        sol.fuel(&b),
        sol.flight_time(),
        sol.ignition_point(&b),
        sol.max_defect,
        sol.terminal_defect,
        sol.max_ctcs,
        sol.wall_s
    );
}
// (diagnostics appended)
