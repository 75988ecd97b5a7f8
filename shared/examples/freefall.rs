use ignition_shared::booster::Booster;
use ignition_shared::integrate::dopri::Tolerance;
use ignition_shared::integrate::segment::{linearize, propagate, Segment};
use ignition_shared::integrate::simulate::{simulate, ControlHistory};
use ignition_shared::model::{Model, Phase};
fn main() {
    let b = Booster::kerbin_reference();
    let x0 = b.initial_state();
    let ch = ControlHistory {
        u: vec![vec![0.0; 5]; 41],
        tau_a: 40.0,
        tau_p: 40.0,
    };
    let s = simulate(&b, &x0, &ch, 10, Tolerance::default()).unwrap();
    for smp in s.iter().step_by(40) {
        let fc = b.flight_condition(&smp.x);
        println!("t={:6.2} h={:8.1} v={:7.2} M={:.3} alpha={:.3} q={:.0} th=({:.3},{:.3}) om=({:.4},{:.4})", smp.t, fc.altitude, fc.speed, fc.mach, fc.alpha_deg, fc.q_pa, smp.x[7], smp.x[8], smp.x[9], smp.x[10]);
    }
    let u0 = [0.0, 0.0, 0.0, 0.3, -0.2];
    let u1 = [0.0, 0.0, 0.0, 0.1, 0.2];
    for steps in [2, 4, 8, 16, 64] {
        let seg = Segment {
            x: &x0,
            u0: &u0,
            u1: &u1,
            dilation: 40.0,
            phase: Phase::Aero,
            dtau: 1.0 / 40.0,
            steps,
        };
        let e = propagate(&b, &seg);
        println!("steps {steps}: {:?}", &e[..11]);
    }
    let seg = Segment {
        x: &x0,
        u0: &u0,
        u1: &u1,
        dilation: 40.0,
        phase: Phase::Aero,
        dtau: 1.0 / 40.0,
        steps: 8,
    };
    let t = std::time::Instant::now();
    for _ in 0..100 {
        std::hint::black_box(linearize::<_, 22>(&b, &seg));
    }
    println!("linearize: {:?}", t.elapsed() / 100);
    let t = std::time::Instant::now();
    for _ in 0..100 {
        std::hint::black_box(propagate(&b, &seg));
    }
    println!("propagate: {:?}", t.elapsed() / 100);
}
