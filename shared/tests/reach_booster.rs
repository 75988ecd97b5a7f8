//! Reachability on the reference booster: a short run grows a hull of
//! positive volume, and every vertex's stored certificate, read back through
//! the trajectory file format and re-integrated from the initial state with
//! the adaptive integrator, lands within 20 m of the pad and ignites at the
//! vertex.

use ignition_shared::integrate::dopri::Tolerance;
use ignition_shared::integrate::simulate::{simulate, ControlHistory};
use ignition_shared::mission::{Mission, Vehicle};
use ignition_shared::model::Model;
use ignition_shared::optim::solution::trajectory_to_iterate;
use ignition_shared::reach::engine::{run_reach, ReachConfig};
use ignition_shared::reach::sampler::SamplerKind;
use ignition_shared::scenario::Scenario;
use ignition_shared::trajectory::Trajectory;
use ignition_shared::wire::{Objective, Outcome};

const SUBPROBLEMS: usize = 30;

#[test]
fn booster_short_run_grows_a_certified_hull() {
    let scenario = Scenario::bundled("kerbin-rtls").expect("bundled reference scenario");
    let mission = Mission::new(&scenario).expect("valid scenario");
    let Vehicle::Booster(booster) = &mission.vehicle else {
        panic!("booster scenario")
    };
    let config = ReachConfig {
        iterations: SUBPROBLEMS,
        sampler: SamplerKind::Facet,
        seed: 1,
        threads: 2,
        objective: Objective::MinFuel,
        lookahead: None,
        target_gap: None,
    };
    let run = run_reach(&mission, &config, &mut |_, _| {}).expect("reach run");
    let counts = run.outcome_counts();
    let volume = run.hull().volume();
    println!("booster hull after {SUBPROBLEMS} subproblems: volume {volume:.4e} m^3, {} vertices; outcomes {counts:?}", run.hull().vertex_ids().len());
    assert_eq!(run.records.len(), SUBPROBLEMS + 1);
    assert_eq!(run.records[0].outcome, Outcome::Accepted, "initial solve");
    assert!(volume > 0.0, "hull volume {volume}");
    assert_eq!(run.hull().points().len(), run.certificates.len());

    let mut worst_miss: f64 = 0.0;
    for id in run.hull().vertex_ids() {
        let vertex = run.hull().points()[id];
        // Through the file format, as a user re-checking a vertex would.
        let text = serde_json::to_string(run.hull_certificate(id).expect("certificate"))
            .expect("serialize");
        let file: Trajectory = serde_json::from_str(&text).expect("parse");
        assert_eq!(
            file.ignition_point, vertex,
            "vertex {id}: certificate's ignition point"
        );
        let it = trajectory_to_iterate(&file);
        let controls = ControlHistory {
            u: it.u.clone(),
            tau_a: it.dilation[0],
            tau_p: it.dilation[1],
        };
        let tol = Tolerance {
            rtol: 1e-10,
            atol: 1e-10,
            max_steps: 1_000_000,
        };
        let samples = simulate(
            booster.as_ref(),
            &booster.initial_state(),
            &controls,
            10,
            tol,
        )
        .expect("re-integration");
        let last = &samples.last().expect("samples").x;
        let miss = (last[1].powi(2) + last[2].powi(2) + last[3].powi(2)).sqrt();
        worst_miss = worst_miss.max(miss);
        assert!(
            miss <= 20.0,
            "vertex {id}: re-integrated landing {miss} m from the pad"
        );
        // The re-integrated state at ignition (tau = 1/2) is the vertex.
        let ignition = samples
            .iter()
            .find(|s| (s.tau - 0.5).abs() < 1e-12)
            .expect("a sample at tau = 1/2");
        let off = (0..3)
            .map(|a| (ignition.x[1 + a] - vertex[a]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(
            off <= 20.0,
            "vertex {id}: re-integrated ignition {off} m from the vertex"
        );
    }
    println!("worst re-integrated landing miss over the vertices: {worst_miss:.3} m");
}
