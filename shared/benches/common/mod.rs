//! Median, min, max (and p90) of repeated measurements.

pub struct Summary {
    pub median: f64,
    pub min: f64,
    pub max: f64,
    pub p90: f64,
    pub n: usize,
}

pub fn summarize(xs: &[f64]) -> Summary {
    let mut v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n == 0 {
        return Summary {
            median: f64::NAN,
            min: f64::NAN,
            max: f64::NAN,
            p90: f64::NAN,
            n,
        };
    }
    let q = |p: f64| v[((p * (n - 1) as f64).round() as usize).min(n - 1)];
    Summary {
        median: q(0.5),
        min: v[0],
        max: v[n - 1],
        p90: q(0.9),
        n,
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "median {:.4} (min {:.4}, max {:.4}, p90 {:.4}, n = {})",
            self.median, self.min, self.max, self.p90, self.n
        )
    }
}
