#![allow(clippy::needless_range_loop)] // index loops mirror the math in numeric checks
//! Convex hull checks against exact formulas and an independent brute-force hull.

use ignition_shared::reach::hull::{Hull, HullError, HullSummary, Point};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn shuffle<T>(items: &mut [T], rng: &mut ChaCha8Rng) {
    for k in (1..items.len()).rev() {
        let j = rng.random_range(0..=k);
        items.swap(k, j);
    }
}

fn sub(a: Point, b: Point) -> Point {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: Point, b: Point) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn norm(a: Point) -> f64 {
    dot(a, a).sqrt()
}
fn cross(a: Point, b: Point) -> Point {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn det(a: Point, b: Point, c: Point) -> f64 {
    dot(a, cross(b, c))
}

/// Rotation by Euler angles, to keep test bodies off the coordinate axes.
fn rotate(p: Point, (a, b, c): (f64, f64, f64)) -> Point {
    let rz = |p: Point, t: f64| {
        [
            t.cos() * p[0] - t.sin() * p[1],
            t.sin() * p[0] + t.cos() * p[1],
            p[2],
        ]
    };
    let rx = |p: Point, t: f64| {
        [
            p[0],
            t.cos() * p[1] - t.sin() * p[2],
            t.sin() * p[1] + t.cos() * p[2],
        ]
    };
    rz(rx(rz(p, a), b), c)
}

fn uniform_in_cube(rng: &mut ChaCha8Rng, half: f64) -> Point {
    [0, 1, 2].map(|_| (rng.random::<f64>() * 2.0 - 1.0) * half)
}

fn on_sphere(rng: &mut ChaCha8Rng, center: Point, radius: f64) -> Point {
    loop {
        let v = uniform_in_cube(rng, 1.0);
        let n = dot(v, v).sqrt();
        if n > 1e-3 && n <= 1.0 {
            return [0, 1, 2].map(|k| center[k] + radius * v[k] / n);
        }
    }
}

fn sorted_points(mut v: Vec<Point>) -> Vec<Point> {
    v.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
    v
}

/// Topology and convexity certificate of a full-dimensional hull: Euler's
/// formula, unit outward normals with every inserted point inside every facet
/// plane.
fn assert_valid_solid(hull: &Hull) {
    assert_eq!(hull.dimension(), 3);
    let facets = hull.facets();
    let v = hull.surface_point_ids().len() as i64;
    let f = facets.len() as i64;
    assert_eq!((3 * f) % 2, 0, "odd edge count");
    let e = 3 * f / 2;
    assert_eq!(v - e + f, 2, "Euler: V={v} E={e} F={f}");
    let scale = hull
        .points()
        .iter()
        .flat_map(|p| p.iter())
        .fold(0.0f64, |m, c| m.max(c.abs()));
    let tol = 1e-9 * scale;
    let vertices = hull.vertices();
    let n = vertices.len() as f64;
    let centroid = vertices
        .iter()
        .fold([0.0; 3], |m, v| [0, 1, 2].map(|k| m[k] + v[k] / n));
    for facet in &facets {
        assert!(
            (dot(facet.normal, facet.normal) - 1.0).abs() < 1e-12,
            "normal not unit"
        );
        // Outward: the centroid of the vertices is strictly inside. (A float
        // cross product of the corners cannot tell the winding of the
        // needle-thin faces exact predicates keep.)
        assert!(
            dot(facet.normal, centroid) < facet.offset,
            "facet normal points inward"
        );
        let [a, b, c] = facet.vertices.map(|i| hull.points()[i]);
        let winding = cross(sub(b, a), sub(c, a));
        assert!((0.5 * dot(winding, winding).sqrt() - facet.area).abs() <= 1e-12 * scale * scale);
        for (i, p) in hull.points().iter().enumerate() {
            let excess = dot(facet.normal, *p) - facet.offset;
            assert!(
                excess <= tol,
                "point {i} is {excess} beyond facet {:?}",
                facet.vertices
            );
        }
    }
}

/// Independent hull for points in general position: every triple whose plane
/// has all points on one side is a facet; volume from tetrahedra to the mean.
fn brute_force_hull(points: &[Point]) -> (f64, Vec<usize>) {
    let n = points.len();
    let mean = points
        .iter()
        .fold([0.0; 3], |m, p| [0, 1, 2].map(|k| m[k] + p[k] / n as f64));
    let mut volume = 0.0;
    let mut is_vertex = vec![false; n];
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                let normal = cross(sub(points[j], points[i]), sub(points[k], points[i]));
                let (mut above, mut below) = (false, false);
                for (m, p) in points.iter().enumerate() {
                    if m == i || m == j || m == k {
                        continue;
                    }
                    let s = dot(normal, sub(*p, points[i]));
                    above |= s > 0.0;
                    below |= s < 0.0;
                    if above && below {
                        break;
                    }
                }
                if !(above && below) {
                    volume += det(
                        sub(points[i], mean),
                        sub(points[j], mean),
                        sub(points[k], mean),
                    )
                    .abs()
                        / 6.0;
                    is_vertex[i] = true;
                    is_vertex[j] = true;
                    is_vertex[k] = true;
                }
            }
        }
    }
    (volume, (0..n).filter(|&i| is_vertex[i]).collect())
}

#[test]
fn unit_cube_volume_is_one_with_interior_points_and_duplicates() {
    for seed in 0..10 {
        let mut r = rng(seed);
        let corners: Vec<Point> = (0..8)
            .map(|m| [m & 1, (m >> 1) & 1, (m >> 2) & 1].map(|b| b as f64))
            .collect();
        let mut points = corners.clone();
        points.extend((0..200).map(|_| uniform_in_cube(&mut r, 0.5).map(|c| c + 0.5)));
        points.extend(corners.iter().copied());
        points.extend(points[8..20].to_vec());
        shuffle(&mut points, &mut r);
        let hull = Hull::from_points(&points).unwrap();
        assert!(
            (hull.volume() - 1.0).abs() < 1e-12,
            "seed {seed}: volume {}",
            hull.volume()
        );
        assert_eq!(
            sorted_points(hull.vertices()),
            sorted_points(corners.clone()),
            "seed {seed}"
        );
        assert_eq!(hull.facets().len(), 12);
        assert_valid_solid(&hull);
    }
}

#[test]
fn cube_lattice_with_coplanar_and_collinear_points_keeps_eight_corners() {
    // A 6x6x6 lattice: most points lie on facets, edges or repeat a plane.
    let side = 2.5;
    let lattice: Vec<Point> = (0..216)
        .map(|m| [m % 6, (m / 6) % 6, m / 36].map(|k| k as f64 * side / 5.0 - 1.0))
        .map(|p| rotate(p, (0.3, 1.1, -0.7)))
        .collect();
    for seed in 0..10 {
        let mut points = lattice.clone();
        shuffle(&mut points, &mut rng(seed));
        let hull = Hull::from_points(&points).unwrap();
        let expected = side * side * side;
        assert!(
            (hull.volume() - expected).abs() < 1e-12 * expected,
            "seed {seed}: {}",
            hull.volume()
        );
        assert_eq!(hull.vertex_ids().len(), 8, "seed {seed}");
        assert_valid_solid(&hull);
    }
}

#[test]
fn tetrahedron_volume_is_determinant_over_six_in_every_order() {
    let mut r = rng(7);
    let corners: Vec<Point> = (0..4).map(|_| uniform_in_cube(&mut r, 3.0)).collect();
    let expected = det(
        sub(corners[1], corners[0]),
        sub(corners[2], corners[0]),
        sub(corners[3], corners[0]),
    )
    .abs()
        / 6.0;
    let mut order = [0, 1, 2, 3];
    for _ in 0..24 {
        shuffle(&mut order, &mut r);
        let hull = Hull::from_points(&order.map(|i| corners[i])).unwrap();
        assert!((hull.volume() - expected).abs() < 1e-13 * expected.max(1.0));
        assert_eq!(hull.facets().len(), 4);
        assert_valid_solid(&hull);
    }
}

#[test]
fn regular_octahedron_volume_is_four_thirds_a_cubed() {
    let a = 1.7;
    let center = [10.0, -4.0, 2.5];
    let mut r = rng(3);
    let mut points: Vec<Point> = (0..6)
        .map(|m| {
            let mut e = [0.0; 3];
            e[m / 2] = if m % 2 == 0 { a } else { -a };
            let e = rotate(e, (0.4, 0.9, 2.0));
            [0, 1, 2].map(|k| center[k] + e[k])
        })
        .collect();
    // Interior points: |x|+|y|+|z| < a in the octahedron's own frame.
    while points.len() < 106 {
        let q = uniform_in_cube(&mut r, a);
        if q.iter().map(|c| c.abs()).sum::<f64>() < a {
            let q = rotate(q, (0.4, 0.9, 2.0));
            points.push([0, 1, 2].map(|k| center[k] + q[k]));
        }
    }
    shuffle(&mut points, &mut r);
    let hull = Hull::from_points(&points).unwrap();
    let expected = 4.0 / 3.0 * a * a * a;
    assert!(
        (hull.volume() - expected).abs() < 1e-12 * expected,
        "{}",
        hull.volume()
    );
    assert_eq!(hull.vertex_ids().len(), 6);
    assert_valid_solid(&hull);
}

#[test]
fn random_clouds_match_brute_force_hull() {
    for (seed, n) in [(1, 50), (2, 80), (3, 120), (4, 150)] {
        let mut r = rng(seed);
        // Two shapes of cloud: uniform in a box and clustered (cubed coordinates).
        let box_cloud: Vec<Point> = (0..n).map(|_| uniform_in_cube(&mut r, 5.0)).collect();
        let clustered: Vec<Point> = (0..n)
            .map(|_| uniform_in_cube(&mut r, 1.0).map(|c| 1e3 + 40.0 * c * c * c))
            .collect();
        for points in [box_cloud, clustered] {
            let hull = Hull::from_points(&points).unwrap();
            let (volume, vertices) = brute_force_hull(&points);
            assert!(
                (hull.volume() - volume).abs() <= 1e-10 * volume,
                "seed {seed} n {n}: {} vs brute force {volume}",
                hull.volume()
            );
            assert_eq!(hull.vertex_ids(), vertices, "seed {seed} n {n}");
            assert_valid_solid(&hull);
        }
    }
}

#[test]
fn large_random_cloud_is_a_certified_hull_independent_of_order() {
    let mut r = rng(11);
    let points: Vec<Point> = (0..500).map(|_| uniform_in_cube(&mut r, 100.0)).collect();
    let forward = Hull::from_points(&points).unwrap();
    assert_valid_solid(&forward);
    let mut order: Vec<usize> = (0..points.len()).collect();
    shuffle(&mut order, &mut r);
    let shuffled =
        Hull::from_points(&order.iter().map(|&i| points[i]).collect::<Vec<_>>()).unwrap();
    assert!((forward.volume() - shuffled.volume()).abs() <= 1e-12 * forward.volume());
    assert_eq!(
        sorted_points(forward.vertices()),
        sorted_points(shuffled.vertices())
    );
}

#[test]
fn incremental_insertion_equals_from_scratch_hull() {
    let mut r = rng(5);
    let points: Vec<Point> = (0..300)
        .map(|_| on_sphere(&mut r, [1.0, 2.0, 3.0], 4.0))
        .collect();
    let mut incremental = Hull::new();
    let mut changed = 0;
    for (k, &p) in points.iter().enumerate() {
        if incremental.insert(p).unwrap() {
            changed += 1;
        }
        if k % 50 == 49 {
            let scratch = Hull::from_points(&points[..=k]).unwrap();
            assert_eq!(incremental.vertex_ids(), scratch.vertex_ids());
            assert_eq!(incremental.volume(), scratch.volume());
        }
    }
    // Every point of a sphere is extreme, so every insertion changed the hull.
    assert_eq!(changed, points.len());
    assert_eq!(incremental.vertex_ids().len(), points.len());
    let mut reversed = points.clone();
    reversed.reverse();
    let scratch = Hull::from_points(&reversed).unwrap();
    assert!((incremental.volume() - scratch.volume()).abs() <= 1e-12 * scratch.volume());
    assert_valid_solid(&incremental);
}

#[test]
fn sphere_points_volume_approaches_ball_from_below() {
    let radius: f64 = 2.0;
    let ball = 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
    let mut r = rng(21);
    let mut hull = Hull::new();
    let mut deficits = Vec::new();
    for n in [100, 1000, 4000] {
        while hull.points().len() < n {
            hull.insert(on_sphere(&mut r, [-3.0, 0.5, 7.0], radius))
                .unwrap();
        }
        assert!(hull.volume() < ball);
        deficits.push(1.0 - hull.volume() / ball);
    }
    assert!(deficits.windows(2).all(|w| w[1] < w[0]), "{deficits:?}");
    // Measured with this seed: 10.7%, 1.16% and 0.30% below the ball; the
    // bound leaves a factor 2 for the seed.
    assert!(deficits[2] < 0.006, "{deficits:?}");
    assert_valid_solid(&hull);
}

#[test]
fn empty_and_single_point_hulls_have_no_volume() {
    let hull = Hull::new();
    assert_eq!(hull.volume(), 0.0);
    assert_eq!(hull.dimension(), 0);
    assert!(hull.vertex_ids().is_empty());
    assert!(hull.facets().is_empty());
    assert_eq!(hull.support([1.0, 0.0, 0.0]), f64::NEG_INFINITY);
    assert!(!hull.contains([0.0; 3], 1.0));

    let mut hull = Hull::new();
    assert!(hull.insert([1.0, 2.0, 3.0]).unwrap());
    for _ in 0..20 {
        assert!(
            !hull.insert([1.0, 2.0, 3.0]).unwrap(),
            "a duplicate changed the hull"
        );
    }
    assert_eq!(hull.points().len(), 21);
    assert_eq!(hull.vertex_ids(), vec![0]);
    assert_eq!(hull.dimension(), 0);
    assert_eq!(hull.volume(), 0.0);
    assert_eq!(hull.support([0.0, 0.0, -1.0]), -3.0);
    assert!(hull.contains([1.0, 2.0, 3.0], 0.0));
}

#[test]
fn collinear_points_form_a_segment_then_triangle_then_tetrahedron() {
    let mut r = rng(9);
    let (a, u) = ([1.0, -2.0, 0.5], [0.3, 0.5, -0.2]);
    let mut hull = Hull::new();
    let ts: Vec<f64> = (0..50).map(|_| r.random::<f64>() * 10.0 - 5.0).collect();
    for &t in &ts {
        hull.insert([0, 1, 2].map(|k| a[k] + t * u[k])).unwrap();
    }
    assert_eq!(hull.dimension(), 1);
    assert_eq!(hull.volume(), 0.0);
    assert!(hull.facets().is_empty());
    let lo = (0..50).min_by(|&i, &j| ts[i].total_cmp(&ts[j])).unwrap();
    let hi = (0..50).max_by(|&i, &j| ts[i].total_cmp(&ts[j])).unwrap();
    let mut ends = vec![lo, hi];
    ends.sort_unstable();
    assert_eq!(hull.vertex_ids(), ends);
    assert_eq!(hull.span_normals().len(), 2);
    for n in hull.span_normals() {
        assert!(dot(n, u).abs() < 1e-12);
    }

    let c = [4.0, 1.0, 1.0];
    assert!(hull.insert(c).unwrap());
    assert_eq!(hull.dimension(), 2);
    assert_eq!(hull.volume(), 0.0);
    let d = [0.0, 0.0, 9.0];
    assert!(hull.insert(d).unwrap());
    assert_eq!(hull.dimension(), 3);
    let [p, q] = [lo, hi].map(|i| hull.points()[i]);
    let expected = det(sub(q, p), sub(c, p), sub(d, p)).abs() / 6.0;
    assert!((hull.volume() - expected).abs() < 1e-12 * expected);
    assert_valid_solid(&hull);
}

#[test]
fn coplanar_points_have_no_volume_until_an_apex_makes_a_pyramid() {
    let mut r = rng(13);
    let angles = (0.7, -0.4, 1.9);
    let origin = [5.0, 6.0, -7.0];
    let place = |x: f64, y: f64, z: f64| {
        let q = rotate([x, y, z], angles);
        [0, 1, 2].map(|k| origin[k] + q[k])
    };
    // A 3 x 2 rectangle with points inside and on its edges, in the plane z = 0
    // of the rotated frame.
    let mut points: Vec<Point> = vec![
        place(0.0, 0.0, 0.0),
        place(3.0, 0.0, 0.0),
        place(3.0, 2.0, 0.0),
        place(0.0, 2.0, 0.0),
    ];
    for k in 0..96 {
        let (x, y) = (3.0 * r.random::<f64>(), 2.0 * r.random::<f64>());
        points.push(match k % 4 {
            0 => place(x, 0.0, 0.0),
            1 => place(3.0, y, 0.0),
            _ => place(x, y, 0.0),
        });
    }
    shuffle(&mut points, &mut r);
    let mut hull = Hull::new();
    for (k, &p) in points.iter().enumerate() {
        hull.insert(p).unwrap();
        assert!(hull.dimension() <= 2);
        if k == 2 {
            assert_eq!(
                hull.dimension(),
                2,
                "three random points of the rectangle span it"
            );
        }
    }
    assert_eq!(hull.volume(), 0.0);
    assert!(hull.facets().is_empty());
    assert_eq!(hull.vertex_ids().len(), 4, "rectangle corners only");
    let normal = hull.span_normals()[0];
    assert!((dot(normal, rotate([0.0, 0.0, 1.0], angles)).abs() - 1.0).abs() < 1e-12);
    assert!(hull.contains(place(1.5, 1.0, 0.0), 1e-9));
    assert!(!hull.contains(place(1.5, 1.0, 0.1), 1e-9));
    assert!(!hull.contains(place(3.2, 1.0, 0.0), 1e-9));

    let height = 1.25;
    assert!(hull.insert(place(0.4, 1.7, height)).unwrap());
    let expected = 3.0 * 2.0 * height / 3.0;
    assert!(
        (hull.volume() - expected).abs() < 1e-12 * expected,
        "{}",
        hull.volume()
    );
    assert_eq!(hull.vertex_ids().len(), 5);
    assert_valid_solid(&hull);
}

#[test]
fn support_and_containment_match_a_box() {
    let (lo, hi) = ([-1.0, 2.0, 0.0], [3.0, 2.5, 10.0]);
    let corners: Vec<Point> = (0..8)
        .map(|m: usize| [0, 1, 2].map(|k| if (m >> k) & 1 == 1 { hi[k] } else { lo[k] }))
        .collect();
    let hull = Hull::from_points(&corners).unwrap();
    let mut r = rng(17);
    for _ in 0..100 {
        let d = uniform_in_cube(&mut r, 1.0);
        let expected: f64 = (0..3).map(|k| (d[k] * lo[k]).max(d[k] * hi[k])).sum();
        assert!((hull.support(d) - expected).abs() < 1e-12);
        let (id, value) = hull.support_vertex(d).unwrap();
        assert_eq!(value, dot(d, corners[id]));
        let p = [0, 1, 2].map(|k| lo[k] - 0.5 + (hi[k] - lo[k] + 1.0) * r.random::<f64>());
        let inside = (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]);
        assert_eq!(hull.contains(p, 0.0), inside, "{p:?}");
    }
    let diagonal = dot(sub(hi, lo), sub(hi, lo)).sqrt();
    assert!((hull.diameter() - diagonal).abs() < 1e-12);
    assert!((hull.surface_area() - 2.0 * (4.0 * 0.5 + 4.0 * 10.0 + 0.5 * 10.0)).abs() < 1e-12);
}

#[test]
fn obj_and_summary_describe_the_same_polyhedron() {
    let mut r = rng(19);
    let points: Vec<Point> = (0..60).map(|_| on_sphere(&mut r, [0.0; 3], 1.0)).collect();
    let hull = Hull::from_points(&points).unwrap();
    let obj = hull.to_obj();
    let v_lines = obj.lines().filter(|l| l.starts_with("v ")).count();
    let f_lines: Vec<Vec<usize>> = obj
        .lines()
        .filter(|l| l.starts_with("f "))
        .map(|l| l[2..].split(' ').map(|t| t.parse().unwrap()).collect())
        .collect();
    assert_eq!(v_lines, 60);
    assert_eq!(f_lines.len(), 2 * 60 - 4);
    assert!(f_lines.iter().flatten().all(|&i| (1..=60).contains(&i)));

    let json = serde_json::to_string(&hull.summary()).unwrap();
    let summary: HullSummary = serde_json::from_str(&json).unwrap();
    assert_eq!(summary.volume, hull.volume());
    assert_eq!(summary.vertices, hull.vertices());
    assert_eq!(summary.point_ids, hull.vertex_ids());
    // The summary's own triangles give the volume again.
    let six: f64 = summary
        .faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| summary.vertices[i]);
            det(a, b, c)
        })
        .sum();
    assert!((six / 6.0 - hull.volume()).abs() < 1e-12);
    let faces_from_obj: Vec<[usize; 3]> = f_lines
        .iter()
        .map(|f| [f[0] - 1, f[1] - 1, f[2] - 1])
        .collect();
    assert_eq!(faces_from_obj, summary.faces);
}

#[test]
fn serialized_hull_round_trips_and_keeps_growing_identically() {
    let mut r = rng(23);
    let points: Vec<Point> = (0..200).map(|_| uniform_in_cube(&mut r, 2.0)).collect();
    let mut hull = Hull::from_points(&points[..150]).unwrap();
    let json = serde_json::to_string(&hull).unwrap();
    let mut restored: Hull = serde_json::from_str(&json).unwrap();
    assert_eq!(restored.volume(), hull.volume());
    assert_eq!(restored.facets(), hull.facets());
    for &p in &points[150..] {
        assert_eq!(restored.insert(p).unwrap(), hull.insert(p).unwrap());
    }
    assert_eq!(restored.vertex_ids(), hull.vertex_ids());
    assert!((restored.volume() - hull.volume()).abs() <= 1e-14 * hull.volume());

    // A degenerate hull round-trips through its points alone.
    let flat = Hull::from_points(&[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]).unwrap();
    let restored: Hull = serde_json::from_str(&serde_json::to_string(&flat).unwrap()).unwrap();
    assert_eq!(restored.dimension(), 2);
    assert_eq!(restored.vertex_ids(), vec![0, 1, 2]);
}

#[test]
fn corrupted_records_and_non_finite_points_are_typed_errors() {
    let tetra =
        r#"{"points":[[0,0,0],[1,0,0],[0,1,0],[0,0,1]],"faces":[[0,2,1],[0,1,3],[1,2,3],[2,0,3]]}"#;
    let hull: Hull = serde_json::from_str(tetra).unwrap();
    assert!((hull.volume() - 1.0 / 6.0).abs() < 1e-15);

    let out_of_range = tetra.replace("[2,0,3]", "[2,0,7]");
    let err = serde_json::from_str::<Hull>(&out_of_range)
        .unwrap_err()
        .to_string();
    assert!(err.contains("face 3 names point 7"), "{err}");
    let missing_face = tetra.replace(",[2,0,3]", "");
    let err = serde_json::from_str::<Hull>(&missing_face)
        .unwrap_err()
        .to_string();
    assert!(err.contains("triangulated sphere"), "{err}");
    let inverted =
        r#"{"points":[[0,0,0],[1,0,0],[0,1,0],[0,0,1]],"faces":[[0,1,2],[0,3,1],[1,3,2],[2,3,0]]}"#;
    let err = serde_json::from_str::<Hull>(inverted)
        .unwrap_err()
        .to_string();
    assert!(err.contains("outward"), "{err}");

    let mut hull = Hull::from_points(&[[0.0; 3], [1.0, 0.0, 0.0]]).unwrap();
    let err = hull.insert([0.0, f64::NAN, 1.0]).unwrap_err();
    assert!(
        matches!(err, HullError::NonFinitePoint { index: 2, axis: 1, value } if value.is_nan()),
        "{err}"
    );
    assert_eq!(hull.points().len(), 2, "a rejected point is not kept");
}

#[test]
fn near_degenerate_inputs_keep_a_valid_surface() {
    for seed in 0..20 {
        near_degenerate_clouds(seed);
    }
}

fn near_degenerate_clouds(seed: u64) {
    let mut r = rng(seed);
    let mut clouds: Vec<(&str, Vec<Point>)> = Vec::new();
    // Cocircular rings on a cylinder: many coplanar and cocyclic points.
    clouds.push((
        "cylinder",
        (0..400)
            .map(|k| {
                let t = (k % 20) as f64 * std::f64::consts::TAU / 20.0;
                [t.cos(), t.sin(), (k / 20) as f64 * 0.1]
            })
            .collect(),
    ));
    // Points on the surface of a box: coplanar in large groups.
    clouds.push((
        "box surface",
        (0..600)
            .map(|_| {
                let mut p = uniform_in_cube(&mut r, 1.0);
                let axis = r.random_range(0..3);
                p[axis] = if r.random::<f64>() < 0.5 { -1.0 } else { 1.0 };
                p
            })
            .collect(),
    ));
    // A sphere with near-duplicates 1e-13 apart (below the tolerance) and
    // 1e-7 apart (above it).
    clouds.push((
        "near duplicates",
        (0..300)
            .flat_map(|_| {
                let p = on_sphere(&mut r, [0.0; 3], 1.0);
                let jitter = |s: f64, r: &mut ChaCha8Rng| {
                    [0, 1, 2].map(|k| p[k] + s * (r.random::<f64>() - 0.5))
                };
                [p, jitter(1e-13, &mut r), jitter(1e-7, &mut r)]
            })
            .collect(),
    ));
    // Near-duplicates around the tolerance: needle faces that plain
    // floating-point orientation tests fold over.
    clouds.push((
        "tolerance duplicates",
        (0..200)
            .flat_map(|_| {
                let p = on_sphere(&mut r, [0.0; 3], 1.0);
                let jitter = |s: f64, r: &mut ChaCha8Rng| {
                    [0, 1, 2].map(|k| p[k] + s * (r.random::<f64>() - 0.5))
                };
                let [a, b, c, d] = [1e-10, 3e-10, 1e-9, 1e-8].map(|s| jitter(s, &mut r));
                [p, a, b, c, d]
            })
            .collect(),
    ));
    // Points on the edges of a rotated cube, off them by 1e-11 to 1e-9: caps
    // (nearly collinear faces) everywhere.
    clouds.push((
        "cube edges",
        (0..400)
            .map(|_| {
                let mut p = [0, 1, 2].map(|_| if r.random::<f64>() < 0.5 { -1.0 } else { 1.0 });
                p[r.random_range(0..3)] = 2.0 * r.random::<f64>() - 1.0;
                let noise = 1e-11 * 1e2f64.powi(r.random_range(0..3));
                let p = [0, 1, 2].map(|k| p[k] + noise * (r.random::<f64>() - 0.5));
                rotate(p, (0.2, 0.3, 0.4))
            })
            .collect(),
    ));
    // Small integer lattice subset: exact coplanarity everywhere.
    clouds.push((
        "integer lattice",
        (0..500)
            .map(|_| [0, 1, 2].map(|_| r.random_range(0..4) as f64))
            .collect(),
    ));
    // A very flat slab: 1e-6 thick, 1 wide.
    clouds.push((
        "flat slab",
        (0..300)
            .map(|_| {
                let p = uniform_in_cube(&mut r, 1.0);
                [p[0], p[1], 1e-6 * p[2]]
            })
            .collect(),
    ));
    for (name, mut points) in clouds {
        shuffle(&mut points, &mut r);
        let hull = Hull::from_points(&points).unwrap_or_else(|e| panic!("{name} seed {seed}: {e}"));
        assert_valid_solid(&hull);
        // Both orders decide each point within the tolerance, so the hulls
        // differ by at most a tolerance-thick skin.
        points.reverse();
        let other = Hull::from_points(&points).unwrap();
        assert!(
            (hull.volume() - other.volume()).abs() <= hull.surface_area() * hull.tolerance(),
            "{name}: {} vs {}",
            hull.volume(),
            other.volume()
        );
        // Points within tolerance of the hull may be kept by one order and
        // not the other; each hull's vertices must lie in the other hull, and
        // exactly representable inputs must give identical vertices.
        let tol = 10.0 * hull.tolerance();
        assert!(
            hull.vertices().iter().all(|&v| other.contains(v, tol)),
            "{name} seed {seed}"
        );
        assert!(
            other.vertices().iter().all(|&v| hull.contains(v, tol)),
            "{name} seed {seed}"
        );
        if name == "cylinder" || name == "integer lattice" {
            assert_eq!(
                sorted_points(hull.vertices()),
                sorted_points(other.vertices()),
                "{name} seed {seed}"
            );
        }
    }
}

/// Where a ray leaves the hull, against an exact value and against the
/// hull's own membership test: from the centre of a rotated cube along an
/// axis the exit is at the half-width; from random vertices and interior
/// points of a random cloud the crossing point lies in the hull, a step
/// further does not (or the ray leaves at once), and its facet weights
/// rebuild it.
#[test]
fn a_ray_leaves_the_hull_where_its_crossing_says() {
    let angles = (0.3, 0.7, -0.4);
    let mut cube = Vec::new();
    for i in 0..8 {
        let c = |b: usize| if i & b == 0 { -2.0 } else { 2.0 };
        cube.push(rotate([c(1), c(2), c(4)], angles));
    }
    let hull = Hull::from_points(&cube).unwrap();
    let axis = rotate([0.0, 0.0, 1.0], angles);
    let exit = hull.exit([0.0; 3], axis).unwrap();
    assert!((exit.t - 2.0).abs() < 1e-12, "t {}", exit.t);
    assert!(Hull::new().exit([0.0; 3], axis).is_none());

    let mut r = rng(41);
    let mut cloud: Vec<Point> = (0..300)
        .map(|_| on_sphere(&mut r, [1.0, -2.0, 0.5], 3.0))
        .collect();
    cloud.extend((0..100).map(|_| uniform_in_cube(&mut r, 2.0)));
    let hull = Hull::from_points(&cloud).unwrap();
    let vertices = hull.vertex_ids();
    for trial in 0..400 {
        let origin = if trial % 2 == 0 {
            let k = r.random_range(0..vertices.len());
            hull.points()[vertices[k]]
        } else {
            let o = uniform_in_cube(&mut r, 0.5);
            [1.0 + o[0], -2.0 + o[1], 0.5 + o[2]]
        };
        let d = on_sphere(&mut r, [0.0; 3], 1.0);
        let c = hull.exit(origin, d).unwrap();
        let p: Point = std::array::from_fn(|a| origin[a] + c.t * d[a]);
        let rebuilt: Point = std::array::from_fn(|a| {
            (0..3)
                .map(|j| c.weights[j] * hull.points()[c.facet[j]][a])
                .sum()
        });
        assert!(
            norm(sub(rebuilt, p)) < 1e-9,
            "trial {trial}: {rebuilt:?} against {p:?}"
        );
        assert!(c.weights.iter().all(|w| *w >= 0.0));
        assert!((c.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(hull.contains(p, 1e-9), "trial {trial}: crossing outside");
        let beyond: Point = std::array::from_fn(|a| p[a] + 1e-6 * d[a]);
        assert!(
            !hull.contains(beyond, 1e-9),
            "trial {trial}: the ray goes on inside"
        );
        if trial % 2 == 1 {
            assert!(
                c.t > 0.0,
                "trial {trial}: an interior origin leaves at once"
            );
        }
    }
}
