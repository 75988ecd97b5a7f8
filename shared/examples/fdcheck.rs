use ignition_shared::booster::Booster;
use ignition_shared::integrate::segment::{linearize, propagate, Segment};
use ignition_shared::model::Phase;
fn main() {
    let mut b = Booster::kerbin_reference();
    if std::env::var("NOAERO").is_ok() {
        b.vehicle.aerodynamics = false;
    }
    if std::env::var("NOROT").is_ok() {
        b.planet.rotating = false;
    }
    let x = [
        19000.0, 480.0, -1000.0, 3800.0, -2.5, -76.0, -474.0, -0.02, 0.05, 0.04, -0.01,
    ];
    let u0 = [0.05, 0.07, 0.6, 0.07, -0.05];
    let u1 = [0.03, 0.08, 0.7, 0.02, 0.1];
    let mk = |x: &[f64], u0: &[f64], u1: &[f64], d: f64| {
        let s = Segment {
            x,
            u0,
            u1,
            dilation: d,
            phase: Phase::Powered,
            dtau: 0.025,
            steps: 8,
        };
        propagate(&b, &s)
    };
    let seg = Segment {
        x: &x,
        u0: &u0,
        u1: &u1,
        dilation: 30.0,
        phase: Phase::Powered,
        dtau: 0.025,
        steps: 8,
    };
    let m = linearize::<_, 22>(&b, &seg);
    let mut p: Vec<f64> = x
        .iter()
        .chain(u0.iter())
        .chain(u1.iter())
        .copied()
        .collect();
    p.push(30.0);
    let mut worst = 0.0f64;
    for c in 0..22 {
        let h = 1e-6 * p[c].abs().max(1e-2);
        let mut pp = p.clone();
        pp[c] += h;
        let mut pm = p.clone();
        pm[c] -= h;
        let ep = mk(&pp[..11], &pp[11..16], &pp[16..21], pp[21]);
        let em = mk(&pm[..11], &pm[11..16], &pm[16..21], pm[21]);
        for r in 0..17 {
            let fd = (ep[r] - em[r]) / (2.0 * h);
            let an = m.jac[r * 22 + c];
            let err = (fd - an).abs() / (1e-6 + fd.abs().max(an.abs()));
            if err > 1e-4 {
                println!("r{r} c{c}: fd {fd:e} an {an:e}");
            }
            worst = worst.max(err);
        }
    }
    println!("worst rel {worst:e}");
    println!(
        "dv/du_z: {:?}",
        (4..7).map(|r| m.jac[r * 22 + 13]).collect::<Vec<_>>()
    );
}
