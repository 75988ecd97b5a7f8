//! Process counters and the task latency histogram, written out in the
//! Prometheus text format together with gauges read from the database.

use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering};

#[derive(Default)]
pub struct Counter(AtomicU64);

impl Counter {
    pub fn inc(&self) {
        self.add(1);
    }
    pub fn add(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// Upper bounds (s) of the latency buckets: from loopback round trips to
/// long solves.
pub const LATENCY_BUCKETS: [f64; 14] = [
    0.005, 0.01, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0,
];

/// Claim-to-result time of applied results.
pub struct Histogram {
    buckets: [AtomicU64; LATENCY_BUCKETS.len()],
    count: AtomicU64,
    /// Sum in microseconds, so it stays an integer atomic.
    sum_us: AtomicU64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram {
            buckets: std::array::from_fn(|_| AtomicU64::new(0)),
            count: AtomicU64::new(0),
            sum_us: AtomicU64::new(0),
        }
    }
}

impl Histogram {
    pub fn observe(&self, seconds: f64) {
        for (bound, bucket) in LATENCY_BUCKETS.iter().zip(&self.buckets) {
            if seconds <= *bound {
                bucket.fetch_add(1, Ordering::Relaxed);
            }
        }
        self.count.fetch_add(1, Ordering::Relaxed);
        self.sum_us
            .fetch_add((seconds * 1e6).max(0.0) as u64, Ordering::Relaxed);
    }

    fn write(&self, out: &mut String, name: &str, help: &str) {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} histogram");
        for (bound, bucket) in LATENCY_BUCKETS.iter().zip(&self.buckets) {
            let _ = writeln!(
                out,
                "{name}_bucket{{le=\"{bound}\"}} {}",
                bucket.load(Ordering::Relaxed)
            );
        }
        let count = self.count.load(Ordering::Relaxed);
        let _ = writeln!(out, "{name}_bucket{{le=\"+Inf\"}} {count}");
        let _ = writeln!(
            out,
            "{name}_sum {}",
            self.sum_us.load(Ordering::Relaxed) as f64 / 1e6
        );
        let _ = writeln!(out, "{name}_count {count}");
    }
}

#[derive(Default)]
pub struct Metrics {
    pub claimed_tasks: Counter,
    pub results_applied: Counter,
    pub rescued_leases: Counter,
    pub dead_tasks: Counter,
    pub task_latency: Histogram,
}

/// Values read from the database at scrape time.
pub struct Gauges {
    pub queued: i64,
    pub leased: i64,
    pub jobs_by_status: Vec<(String, i64)>,
    pub outcomes: Vec<(String, i64)>,
    pub connected_workers: usize,
    pub connected_threads: u64,
}

impl Metrics {
    pub fn render(&self, g: &Gauges) -> String {
        let mut out = String::new();
        let gauge = |out: &mut String, name: &str, help: &str, v: String| {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} gauge\n{name} {v}");
        };
        let counter = |out: &mut String, name: &str, help: &str, v: u64| {
            let _ = writeln!(
                out,
                "# HELP {name} {help}\n# TYPE {name} counter\n{name} {v}"
            );
        };
        gauge(
            &mut out,
            "ignition_queue_depth",
            "Tasks waiting to be claimed.",
            g.queued.to_string(),
        );
        gauge(
            &mut out,
            "ignition_leases_out",
            "Tasks leased to workers now.",
            g.leased.to_string(),
        );
        gauge(
            &mut out,
            "ignition_connected_workers",
            "Workers heard from within the worker timeout.",
            g.connected_workers.to_string(),
        );
        gauge(
            &mut out,
            "ignition_connected_threads",
            "Threads of the connected workers.",
            g.connected_threads.to_string(),
        );
        let _ = writeln!(
            out,
            "# HELP ignition_jobs Jobs by status.\n# TYPE ignition_jobs gauge"
        );
        for (status, n) in &g.jobs_by_status {
            let _ = writeln!(out, "ignition_jobs{{status=\"{status}\"}} {n}");
        }
        let _ = writeln!(
            out,
            "# HELP ignition_task_results Finished tasks by outcome (accepted, each rejection cause, dead), all jobs in the database.\n# TYPE ignition_task_results gauge"
        );
        for (outcome, n) in &g.outcomes {
            let _ = writeln!(out, "ignition_task_results{{outcome=\"{outcome}\"}} {n}");
        }
        counter(
            &mut out,
            "ignition_tasks_claimed_total",
            "Leases handed out by this process.",
            self.claimed_tasks.get(),
        );
        counter(
            &mut out,
            "ignition_results_applied_total",
            "Results applied by this process.",
            self.results_applied.get(),
        );
        counter(
            &mut out,
            "ignition_rescued_leases_total",
            "Expired leases taken back by this process.",
            self.rescued_leases.get(),
        );
        counter(
            &mut out,
            "ignition_dead_tasks_total",
            "Tasks declared dead by this process.",
            self.dead_tasks.get(),
        );
        self.task_latency.write(
            &mut out,
            "ignition_task_latency_seconds",
            "Time from claim to applied result.",
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_buckets_are_cumulative() {
        let h = Histogram::default();
        for s in [0.001, 0.02, 0.02, 3.0, 1000.0] {
            h.observe(s);
        }
        let mut out = String::new();
        h.write(&mut out, "x", "test");
        assert!(out.contains("x_bucket{le=\"0.005\"} 1\n"), "{out}");
        assert!(out.contains("x_bucket{le=\"0.05\"} 3\n"), "{out}");
        assert!(out.contains("x_bucket{le=\"5\"} 4\n"), "{out}");
        assert!(out.contains("x_bucket{le=\"300\"} 4\n"), "{out}");
        assert!(out.contains("x_bucket{le=\"+Inf\"} 5\n"), "{out}");
        assert!(out.contains("x_count 5\n"), "{out}");
        assert!(out.contains("x_sum 1003.041\n"), "{out}");
    }
}
