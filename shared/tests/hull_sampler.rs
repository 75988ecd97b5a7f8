#![allow(clippy::needless_range_loop)] // index loops mirror the math in numeric checks
//! Expansion samplers on convex bodies whose subproblems have exact answers:
//! a ball (support point c + r d, ray/sphere intersection) and a box.

use ignition_shared::reach::hull::{Hull, Point};
use ignition_shared::reach::sampler::{Expansion, Sampler, SamplerError, SamplerKind};

const CENTER: Point = [0.2, -0.1, 0.3];
const RADIUS: f64 = 1.0;

fn dot(a: Point, b: Point) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn ball_volume() -> f64 {
    4.0 / 3.0 * std::f64::consts::PI * RADIUS.powi(3)
}

/// The exact solver on the ball: the furthest point along the ray inside the
/// ball, or the support point.
fn solve_on_ball(e: &Expansion) -> (Point, Option<f64>) {
    match e {
        Expansion::Ray {
            origin, direction, ..
        } => {
            let w = [0, 1, 2].map(|k| origin[k] - CENTER[k]);
            let b = dot(*direction, w);
            let disc = (b * b - (dot(w, w) - RADIUS * RADIUS)).max(0.0);
            let mu = (-b + disc.sqrt()).max(0.0);
            ([0, 1, 2].map(|k| origin[k] + mu * direction[k]), None)
        }
        Expansion::Support { direction, .. } => (
            [0, 1, 2].map(|k| CENTER[k] + RADIUS * direction[k]),
            Some(dot(*direction, CENTER) + RADIUS),
        ),
    }
}

/// The ball's support beyond the hull's furthest facet plane, over the
/// hull's diameter: the gap an exact outer estimate would report.
fn true_gap(hull: &Hull) -> f64 {
    hull.facets()
        .iter()
        .map(|f| dot(f.normal, CENTER) + RADIUS - f.offset)
        .fold(0.0f64, f64::max)
        / hull.diameter()
}

/// The P1 point the set starts from: inside the ball, off its center.
fn first_point() -> Point {
    [CENTER[0] + 0.3, CENTER[1] + 0.2, CENTER[2] - 0.1]
}

struct Run {
    hull: Hull,
    sampler: Sampler,
    expansions: Vec<Expansion>,
}

fn step(run: &mut Run) {
    let e = run.sampler.next(&run.hull).unwrap();
    let (x, support) = solve_on_ball(&e);
    run.hull.insert(x).unwrap();
    if let Some(value) = support {
        run.sampler.record_support(e.direction(), value).unwrap();
    } else if run.sampler.kind().records_ray_planes() {
        // The ray ends on the sphere: its supporting plane there has the
        // normal (x - c) / r, what the SCP's multipliers give on a convex
        // set.
        let normal = [0, 1, 2].map(|k| (x[k] - CENTER[k]) / RADIUS);
        run.sampler.record_support(normal, dot(normal, x)).unwrap();
    }
    run.expansions.push(e);
}

fn start(kind: SamplerKind, seed: u64) -> Run {
    Run {
        hull: Hull::from_points(&[first_point()]).unwrap(),
        sampler: Sampler::new(kind, seed),
        expansions: Vec::new(),
    }
}

/// Queries until the hull holds `fraction` of the ball's volume.
fn queries_to_reach(kind: SamplerKind, seed: u64, fraction: f64, limit: usize) -> usize {
    let mut run = start(kind, seed);
    while run.hull.volume() < fraction * ball_volume() {
        assert!(
            run.expansions.len() < limit,
            "{kind} seed {seed}: not at {fraction} after {limit} queries"
        );
        step(&mut run);
        assert!(run.hull.volume() <= ball_volume());
    }
    run.expansions.len()
}

#[test]
fn facet_sampler_reaches_95_percent_of_a_ball_in_fewer_queries_than_random() {
    let mut total = [0usize; 2];
    for seed in 1..=5 {
        let facet = queries_to_reach(SamplerKind::Facet, seed, 0.95, 5_000);
        let random = queries_to_reach(SamplerKind::Random, seed, 0.95, 20_000);
        eprintln!("seed {seed}: facet {facet} queries, random {random} queries");
        assert!(
            facet < random,
            "seed {seed}: facet {facet} vs random {random}"
        );
        total[0] += facet;
        total[1] += random;
    }
    let ratio = total[1] as f64 / total[0] as f64;
    eprintln!("random / facet queries to 95%: {ratio:.2}");
    // Measured: 4.1 (facet ~121 queries, random 460-529); require a factor 2.
    assert!(ratio > 2.0, "ratio {ratio}");
}

/// The dual sampler on the same ball: every ray's plane bounds the outer
/// estimate, so it reaches 95% in about as few queries as the facet
/// sampler, and in fewer than the random one; its gap bounds the true gap.
#[test]
fn dual_sampler_reaches_95_percent_of_a_ball_in_fewer_queries_than_random() {
    let (mut dual_total, mut random_total) = (0usize, 0usize);
    for seed in 1..=5 {
        let dual = queries_to_reach(SamplerKind::Dual, seed, 0.95, 5_000);
        let random = queries_to_reach(SamplerKind::Random, seed, 0.95, 20_000);
        eprintln!("seed {seed}: dual {dual} queries, random {random} queries");
        assert!(dual < random, "seed {seed}: dual {dual} vs random {random}");
        dual_total += dual;
        random_total += random;
    }
    let ratio = random_total as f64 / dual_total as f64;
    eprintln!("random / dual queries to 95%: {ratio:.2}");
    assert!(ratio > 2.0, "ratio {ratio}");
    let mut run = start(SamplerKind::Dual, 3);
    while run.expansions.len() < 200 {
        step(&mut run);
    }
    let gap = run.sampler.gap(&run.hull).unwrap();
    let true_gap = true_gap(&run.hull);
    assert!(
        gap.is_finite() && gap >= true_gap - 1e-12,
        "gap {gap}, true {true_gap}"
    );
    // Every ray added a plane: the records outnumber the support solves.
    let supports = run
        .expansions
        .iter()
        .filter(|e| matches!(e, Expansion::Support { .. }))
        .count();
    assert!(run.sampler.records().len() > supports + 150);
}

#[test]
fn facet_gap_bounds_the_true_gap_and_shrinks() {
    let mut run = start(SamplerKind::Facet, 3);
    let mut gaps = Vec::new();
    for checkpoint in [25, 50, 100, 200, 400] {
        while run.expansions.len() < checkpoint {
            step(&mut run);
        }
        let gap = run.sampler.gap(&run.hull).unwrap();
        // The records are exact supports, so the outer estimate contains the
        // ball and its gap is at least the true one: the ball's support beyond
        // each facet plane.
        let true_gap = true_gap(&run.hull);
        assert!(
            gap >= true_gap - 1e-12,
            "at {checkpoint}: gap {gap} below the true gap {true_gap}"
        );
        // The incrementally cached gap equals one computed from scratch (about
        // another center: the centroid of today's hull).
        let mut fresh = Sampler::new(SamplerKind::Facet, 0);
        for r in run.sampler.records() {
            fresh.record_support(r.direction, r.value).unwrap();
        }
        let reference = fresh.gap(&run.hull).unwrap();
        assert!(
            (gap - reference).abs() <= 1e-12 * reference,
            "{gap} vs {reference}"
        );
        gaps.push(gap);
    }
    eprintln!("facet gaps at 25..400 queries: {gaps:?}");
    assert!(gaps.windows(2).all(|w| w[1] < w[0]), "{gaps:?}");
    assert!(gaps[4] < 0.02, "{gaps:?}");
}

#[test]
fn records_below_certified_points_are_raised() {
    // A solver that stops at 90% of the radius on every third support query
    // (a local maximum); later points beyond those records prove them wrong.
    let mut run = start(SamplerKind::Facet, 5);
    for k in 0..150 {
        let e = run.sampler.next(&run.hull).unwrap();
        let d = e.direction();
        let reach = if k % 3 == 2 { 0.9 * RADIUS } else { RADIUS };
        run.hull
            .insert([0, 1, 2].map(|j| CENTER[j] + reach * d[j]))
            .unwrap();
        run.sampler
            .record_support(d, dot(d, CENTER) + reach)
            .unwrap();
        run.expansions.push(e);
    }
    let gap = run.sampler.gap(&run.hull).unwrap();
    assert!(gap.is_finite() && gap > 0.0);
    // From scratch, every record is raised to the hull's support at once.
    let mut fresh = Sampler::new(SamplerKind::Facet, 0);
    for r in run.sampler.records() {
        let raised = r.value.max(run.hull.support(r.direction));
        fresh.record_support(r.direction, raised).unwrap();
    }
    let reference = fresh.gap(&run.hull).unwrap();
    assert!(
        (gap - reference).abs() <= 1e-9 * reference,
        "{gap} vs {reference}"
    );
    assert!(run.hull.volume() > 0.85 * ball_volume());
}

#[test]
fn facet_sampler_closes_a_box_exactly() {
    let (lo, hi) = ([-1.0, 0.0, 3.0], [2.0, 0.5, 4.0]);
    let mut hull = Hull::from_points(&[[0.5, 0.25, 3.5]]).unwrap();
    let mut sampler = Sampler::new(SamplerKind::Facet, 1);
    let mut queries = 0;
    while sampler.gap(&hull).unwrap() > 1e-12 {
        assert!(queries < 60, "box not closed after 60 queries");
        let e = sampler.next(&hull).unwrap();
        let d = e.direction();
        let corner = [0, 1, 2].map(|k| if d[k] >= 0.0 { hi[k] } else { lo[k] });
        hull.insert(corner).unwrap();
        sampler.record_support(d, dot(d, corner)).unwrap();
        queries += 1;
    }
    eprintln!("box closed after {queries} queries");
    assert!((hull.volume() - 3.0 * 0.5 * 1.0).abs() < 1e-12);
    assert_eq!(hull.vertex_ids().len(), 8);
    // Every facet is closed, so the sampler has no facet left to refine and
    // explores with a ray from a hull vertex.
    match sampler.next(&hull).unwrap() {
        Expansion::Ray { origin_point, .. } => {
            assert!(hull.vertex_ids().contains(&origin_point))
        }
        other => panic!("expected a ray once every facet is closed, got {other:?}"),
    }
}

#[test]
fn samplers_are_reproducible_per_seed_and_differ_between_seeds() {
    for kind in SamplerKind::ALL {
        let run = |seed| {
            let mut r = start(kind, seed);
            for _ in 0..60 {
                step(&mut r);
            }
            r.expansions
        };
        assert_eq!(run(7), run(7), "{kind}");
        assert_ne!(run(7), run(8), "{kind}");
    }
}

#[test]
fn facet_sampler_completes_a_degenerate_hull() {
    let mut sampler = Sampler::new(SamplerKind::Facet, 2);
    // A segment: both first directions are perpendicular to it, opposite.
    let mut hull = Hull::from_points(&[[0.0, 0.0, 0.0], [1.0, 2.0, 2.0]]).unwrap();
    let first = sampler.next(&hull).unwrap().direction();
    let second = sampler.next(&hull).unwrap().direction();
    assert!(dot(first, [1.0, 2.0, 2.0]).abs() < 1e-12);
    assert!((dot(first, second) + 1.0).abs() < 1e-12);
    // A triangle: the plane normal, then its opposite.
    hull.insert([0.0, 1.0, 0.0]).unwrap();
    let normal = hull.span_normals()[0];
    let e = sampler.next(&hull).unwrap();
    assert!(matches!(e, Expansion::Support { facet: None, .. }));
    assert!((dot(e.direction(), normal) - 1.0).abs() < 1e-12);
    assert!((dot(sampler.next(&hull).unwrap().direction(), normal) + 1.0).abs() < 1e-12);
    // Warm start: the vertex furthest along the direction.
    let e = sampler.next(&hull).unwrap();
    let best = hull
        .vertex_ids()
        .into_iter()
        .map(|i| dot(e.direction(), hull.points()[i]))
        .fold(f64::MIN, f64::max);
    assert_eq!(dot(e.direction(), hull.points()[e.warm_point()]), best);
}

#[test]
fn random_sampler_draws_uniform_vertices_and_directions() {
    let corners: Vec<Point> = (0..8)
        .map(|m| [m & 1, (m >> 1) & 1, (m >> 2) & 1].map(|b| b as f64))
        .collect();
    let hull = Hull::from_points(&corners).unwrap();
    let mut sampler = Sampler::new(SamplerKind::Random, 4);
    let n = 40_000;
    let mut counts = [0usize; 8];
    let (mut mean, mut zz) = ([0.0; 3], 0.0);
    for _ in 0..n {
        let Expansion::Ray {
            origin_point,
            origin,
            direction,
        } = sampler.next(&hull).unwrap()
        else {
            panic!("the random sampler asks for rays");
        };
        assert_eq!(origin, corners[origin_point]);
        assert!((dot(direction, direction) - 1.0).abs() < 1e-12);
        counts[origin_point] += 1;
        mean = [0, 1, 2].map(|k| mean[k] + direction[k] / n as f64);
        zz += direction[2] * direction[2] / n as f64;
    }
    // Binomial(n, 1/8): standard deviation ~66; 5 sigma.
    assert!(
        counts
            .iter()
            .all(|&c| (c as f64 - n as f64 / 8.0).abs() < 330.0),
        "{counts:?}"
    );
    // Uniform on the sphere: mean 0 (sd 1/sqrt(3n) = 0.003) and E[z^2] = 1/3
    // (sd sqrt(4/45 / n) = 0.0015); 5 sigma.
    assert!(dot(mean, mean).sqrt() < 0.015, "{mean:?}");
    assert!((zz - 1.0 / 3.0).abs() < 0.0075, "{zz}");
}

#[test]
fn kinds_parse_and_serialize_by_lowercase_name() {
    assert_eq!(
        "random".parse::<SamplerKind>().unwrap(),
        SamplerKind::Random
    );
    assert_eq!("facet".parse::<SamplerKind>().unwrap(), SamplerKind::Facet);
    assert_eq!("dual".parse::<SamplerKind>().unwrap(), SamplerKind::Dual);
    let err = "kamenev".parse::<SamplerKind>().unwrap_err();
    assert_eq!(
        err,
        SamplerError::UnknownKind {
            value: "kamenev".into()
        }
    );
    assert!(err.to_string().contains("\"kamenev\"") && err.to_string().contains("\"facet\""));
    assert_eq!(
        serde_json::to_string(&SamplerKind::Facet).unwrap(),
        "\"facet\""
    );
    assert_eq!(
        serde_json::from_str::<SamplerKind>("\"random\"").unwrap(),
        SamplerKind::Random
    );
    let e = Expansion::Support {
        warm_point: 3,
        direction: [0.0, 0.0, 1.0],
        facet: Some([1, 2, 3]),
    };
    let back: Expansion = serde_json::from_str(&serde_json::to_string(&e).unwrap()).unwrap();
    assert_eq!(back, e);
}

#[test]
fn bad_sampler_inputs_are_typed_errors() {
    for kind in SamplerKind::ALL {
        assert_eq!(
            Sampler::new(kind, 0).next(&Hull::new()).unwrap_err(),
            SamplerError::EmptyHull
        );
    }
    let mut sampler = Sampler::new(SamplerKind::Facet, 0);
    assert!(matches!(
        sampler.record_support([0.0; 3], 1.0),
        Err(SamplerError::BadDirection { .. })
    ));
    assert!(matches!(
        sampler.record_support([f64::NAN, 0.0, 1.0], 1.0),
        Err(SamplerError::BadDirection { .. })
    ));
    assert!(matches!(
        sampler.record_support([0.0, 0.0, 1.0], f64::INFINITY),
        Err(SamplerError::BadValue { .. })
    ));
    sampler.record_support([0.0, 0.0, 2.0], 3.0).unwrap();
    assert_eq!(sampler.records()[0].direction, [0.0, 0.0, 1.0]);
    assert_eq!(sampler.records()[0].value, 1.5);
}

/// A ray task starts where its ray leaves the hull: the blend's parts are
/// the corners of one facet with weights on the simplex, their weighted
/// points lie on the ray, inside the hull, and a step further along the
/// ray is outside it (or the ray leaves at its origin). Tasks that are not
/// rays, or planned on a flat hull, start from one certificate. Checked on
/// the hull's own membership test over 300 tasks of each sampler, the
/// accepted points taken on a ball.
#[test]
fn a_ray_task_starts_where_its_ray_leaves_the_hull() {
    use ignition_shared::reach::state::{Reachability, ResultFacts};
    use ignition_shared::wire::{Outcome, TaskSpec};
    for kind in SamplerKind::ALL {
        let mut reach = Reachability::new(kind, 5);
        let first = TaskSpec::Initial {
            objective: ignition_shared::wire::Objective::MinFuel,
        };
        reach.apply(ResultFacts {
            spec: &first,
            outcome: Outcome::Accepted,
            point: Some([CENTER[0] + RADIUS, CENTER[1], CENTER[2]]),
            support_value: None,
            support_normal: None,
        });
        let mut blended = 0;
        for n in 0..300 {
            let task = reach.next_task().unwrap();
            let weights: f64 = task.warm_blend.iter().map(|(_, w)| w).sum();
            assert!(
                (weights - 1.0).abs() < 1e-12,
                "{kind} task {n}: {:?}",
                task.warm_blend
            );
            let heaviest =
                task.warm_blend
                    .iter()
                    .fold(task.warm_blend[0], |b, &p| if p.1 > b.1 { p } else { b });
            assert_eq!(task.warm_pid, heaviest.0);
            let full = reach.hull().dimension() == 3;
            match (&task.spec, full) {
                (TaskSpec::Ray { origin, direction }, true) => {
                    assert!(task.warm_blend.len() <= 3);
                    let start: Point = std::array::from_fn(|a| {
                        task.warm_blend
                            .iter()
                            .map(|&(pid, w)| w * reach.points()[pid][a])
                            .sum()
                    });
                    let off: Point = std::array::from_fn(|a| start[a] - origin[a]);
                    let t = dot(off, *direction);
                    let on_ray: f64 = (0..3)
                        .map(|a| (off[a] - t * direction[a]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    assert!(
                        on_ray < 1e-9 && t >= -1e-12,
                        "{kind} task {n}: off the ray by {on_ray}"
                    );
                    assert!(reach.hull().contains(start, 1e-9), "{kind} task {n}");
                    let beyond: Point = std::array::from_fn(|a| start[a] + 1e-6 * direction[a]);
                    assert!(
                        !reach.hull().contains(beyond, 1e-9),
                        "{kind} task {n}: inside beyond"
                    );
                    blended += (task.warm_blend.len() > 1) as usize;
                }
                _ => assert_eq!(task.warm_blend.len(), 1, "{kind} task {n}"),
            }
            let (p, value) = solve_on_ball(&task.expansion);
            reach.apply(ResultFacts {
                spec: &task.spec,
                outcome: Outcome::Accepted,
                point: Some(p),
                support_value: value,
                support_normal: matches!(task.spec, TaskSpec::Ray { .. })
                    .then(|| std::array::from_fn(|a| (p[a] - CENTER[a]) / RADIUS)),
            });
        }
        if kind != SamplerKind::Facet {
            assert!(blended > 100, "{kind}: {blended} blended starts");
        }
    }
}
