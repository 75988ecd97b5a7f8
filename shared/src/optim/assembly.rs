//! The conic subproblem in Clarabel's form (min 1/2 z'Pz + q'z, A z + s = b,
//! s in K). Rows are added as affine expressions "e(z) in cone"; the sparsity
//! is captured on the first build and later builds only refill values, so the
//! solver's symbolic factorization is reused across SCP iterations.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// Which cone a group of rows belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Group {
    Zero,
    NonNeg,
    Soc(usize),
}

/// Rows of one cone kind, stored flat: row r has terms
/// `terms[starts[r]..starts[r + 1]]` and constant `consts[r]`.
#[derive(Debug, Clone)]
struct RowBlock {
    starts: Vec<usize>,
    terms: Vec<(usize, f64)>,
    consts: Vec<f64>,
}

impl Default for RowBlock {
    fn default() -> Self {
        Self {
            starts: vec![0],
            terms: Vec::new(),
            consts: Vec::new(),
        }
    }
}

impl RowBlock {
    fn push(&mut self, terms: impl IntoIterator<Item = (usize, f64)>, c: f64) -> usize {
        self.terms.extend(terms);
        self.starts.push(self.terms.len());
        self.consts.push(c);
        self.consts.len() - 1
    }
    fn len(&self) -> usize {
        self.consts.len()
    }
    fn shift(&mut self, origin: &[f64]) {
        for r in 0..self.len() {
            for &(col, a) in &self.terms[self.starts[r]..self.starts[r + 1]] {
                if let Some(o) = origin.get(col) {
                    self.consts[r] += a * o;
                }
            }
        }
    }
    fn clear(&mut self) {
        self.starts.truncate(1);
        self.terms.clear();
        self.consts.clear();
    }
    fn rows(&self) -> impl Iterator<Item = (&[(usize, f64)], f64)> {
        (0..self.len()).map(|r| {
            (
                &self.terms[self.starts[r]..self.starts[r + 1]],
                self.consts[r],
            )
        })
    }
}

/// Rows of one subproblem, in the order they were added. Each row is an
/// affine expression a.z + c; rows are grouped by cone (zero, nonnegative,
/// second-order) and the final row order is zero rows, then nonnegative rows,
/// then the cones in order. Row indices returned by [`ConeRows::zero`] are
/// global (zero rows come first), those of [`ConeRows::nonneg`] are offset by
/// the number of zero rows.
#[derive(Debug, Default, Clone)]
pub struct ConeRows {
    zero: RowBlock,
    nonneg: RowBlock,
    soc: RowBlock,
    soc_sizes: Vec<usize>,
}

impl ConeRows {
    /// Empties the rows, keeping the allocations.
    pub fn clear(&mut self) {
        self.zero.clear();
        self.nonneg.clear();
        self.soc.clear();
        self.soc_sizes.clear();
    }
    /// a.z + c = 0; returns the row's index (zero rows come first).
    pub fn zero(&mut self, terms: impl IntoIterator<Item = (usize, f64)>, c: f64) -> usize {
        self.zero.push(terms, c)
    }
    /// a.z + c >= 0; returns the row's index among the nonnegative rows.
    pub fn nonneg(&mut self, terms: impl IntoIterator<Item = (usize, f64)>, c: f64) -> usize {
        self.nonneg.push(terms, c)
    }
    /// || (e_1..e_n) || <= e_0, each e_i = a_i.z + c_i
    pub fn soc(&mut self, rows: Vec<(Vec<(usize, f64)>, f64)>) {
        self.soc_sizes.push(rows.len());
        for (t, c) in rows {
            self.soc.push(t, c);
        }
    }
    /// Rewrites every row in the step `d = z - origin` over the first
    /// `origin.len()` variables (the others are unchanged): a.z + c becomes
    /// a.d + (c + a.origin).
    pub fn shift_origin(&mut self, origin: &[f64]) {
        self.zero.shift(origin);
        self.nonneg.shift(origin);
        self.soc.shift(origin);
    }
    pub fn n_zero(&self) -> usize {
        self.zero.len()
    }
    pub fn n_rows(&self) -> usize {
        self.zero.len() + self.nonneg.len() + self.soc.len()
    }
    /// Number of nonzero terms.
    pub fn n_terms(&self) -> usize {
        self.zero.terms.len() + self.nonneg.terms.len() + self.soc.terms.len()
    }

    fn groups(&self) -> Vec<Group> {
        let mut g = vec![Group::Zero, Group::NonNeg];
        g.extend(self.soc_sizes.iter().map(|&s| Group::Soc(s)));
        g
    }

    fn same_groups(&self, groups: &[Group]) -> bool {
        groups.len() == 2 + self.soc_sizes.len()
            && groups[2..]
                .iter()
                .zip(&self.soc_sizes)
                .all(|(g, &s)| *g == Group::Soc(s))
    }

    fn cones(&self) -> Vec<SupportedConeT<f64>> {
        let mut c = Vec::new();
        if self.zero.len() > 0 {
            c.push(SupportedConeT::ZeroConeT(self.zero.len()));
        }
        if self.nonneg.len() > 0 {
            c.push(SupportedConeT::NonnegativeConeT(self.nonneg.len()));
        }
        for &s in &self.soc_sizes {
            c.push(SupportedConeT::SecondOrderConeT(s));
        }
        c
    }

    /// Rows in final order.
    fn ordered(&self) -> impl Iterator<Item = (&[(usize, f64)], f64)> {
        self.zero
            .rows()
            .chain(self.nonneg.rows())
            .chain(self.soc.rows())
    }
}

/// The CSC pattern of A and the map from each (row, term) to its slot.
#[derive(Debug, Clone)]
struct Pattern {
    groups: Vec<Group>,
    n_rows: usize,
    /// For every term, in row order, its index in A's nzval.
    slots: Vec<usize>,
    /// (row, col) of every term, to check that a refill has the same sparsity.
    keys: Vec<(u32, u32)>,
    a: CscMatrix<f64>,
}

fn build_pattern(rows: &ConeRows, n: usize) -> Pattern {
    let mut keys = Vec::new();
    for (r, (terms, _)) in rows.ordered().enumerate() {
        for (c, _) in terms {
            keys.push((r as u32, *c as u32));
        }
    }
    // Sort term indices by (col, row) to lay out CSC; duplicates share a slot.
    let mut order: Vec<usize> = (0..keys.len()).collect();
    order.sort_by_key(|&i| (keys[i].1, keys[i].0));
    let mut slots = vec![0usize; keys.len()];
    let mut colptr = vec![0usize; n + 1];
    let mut rowval = Vec::new();
    let mut last: Option<(u32, u32)> = None;
    for &i in &order {
        let k = keys[i];
        if last != Some(k) {
            rowval.push(k.0 as usize);
            colptr[k.1 as usize + 1] += 1;
            last = Some(k);
        }
        slots[i] = rowval.len() - 1;
    }
    for c in 0..n {
        colptr[c + 1] += colptr[c];
    }
    let nnz = rowval.len();
    let a = CscMatrix::new(rows.n_rows(), n, colptr, rowval, vec![0.0; nnz]);
    Pattern {
        groups: rows.groups(),
        n_rows: rows.n_rows(),
        slots,
        keys,
        a,
    }
}

/// Why a subproblem could not be solved.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum SubproblemError {
    #[error("subproblem structure changed between iterations ({0})")]
    StructureChanged(&'static str),
    #[error("Clarabel rejected the problem: {0}")]
    Setup(String),
    #[error("Clarabel ended with status {0}")]
    Status(String),
}

/// The solution of one convex subproblem.
#[derive(Debug, Clone)]
pub struct SubSolution {
    pub z: Vec<f64>,
    pub objective: f64,
    /// Dual of every row, in row order (zero rows first).
    pub y: Vec<f64>,
    pub status: String,
    pub iterations: u32,
}

/// A subproblem whose structure is fixed after the first solve.
pub struct ConvexProblem {
    n: usize,
    pattern: Option<Pattern>,
    solver: Option<DefaultSolver<f64>>,
    settings: DefaultSettings<f64>,
    p: CscMatrix<f64>,
    last_iterations: u32,
}

impl ConvexProblem {
    /// A problem over `n` variables with diagonal quadratic cost.
    pub fn new(n: usize) -> Self {
        // Iterative refinement of the KKT solves took 40% of the solve time
        // (57 ms against 35 ms per booster subproblem, same interior-point
        // iteration counts and SCP histories): the quasi-definite systems
        // here are well conditioned after equilibration.
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .iterative_refinement_enable(false)
            .max_iter(200)
            .build()
            .expect("valid Clarabel settings");
        // Diagonal P with a structural entry on every column.
        let p = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), vec![0.0; n]);
        Self {
            n,
            pattern: None,
            solver: None,
            settings,
            p,
            last_iterations: 0,
        }
    }

    /// Clarabel's gap (absolute and relative) and feasibility tolerances
    /// (its default 1e-8).
    pub fn with_tolerance(mut self, tol: f64) -> Self {
        self.settings.tol_gap_abs = tol;
        self.settings.tol_gap_rel = tol;
        self.settings.tol_feas = tol;
        self
    }

    /// Caps the interior-point iterations (default 200).
    pub fn with_max_iterations(mut self, max_iter: u32) -> Self {
        self.settings.max_iter = max_iter;
        self
    }

    /// Interior-point iterations of the last `solve`, successful or not.
    pub fn last_iterations(&self) -> u32 {
        self.last_iterations
    }

    /// The dense matrix A (rows in cone order), the vector b and the cones:
    /// the reference the tests compare the sparse build against.
    pub fn dense_reference(rows: &ConeRows, n: usize) -> (Vec<Vec<f64>>, Vec<f64>) {
        let mut a = vec![vec![0.0; n]; rows.n_rows()];
        let mut b = vec![0.0; rows.n_rows()];
        for (r, (terms, c)) in rows.ordered().enumerate() {
            for (col, v) in terms {
                a[r][*col] -= v;
            }
            b[r] = c;
        }
        (a, b)
    }

    /// The sparse A and b of the last `solve` (for tests).
    pub fn sparse_a(&self) -> Option<&CscMatrix<f64>> {
        self.pattern.as_ref().map(|p| &p.a)
    }

    /// Solves min 1/2 sum(p_diag z^2) + q.z over `rows`.
    pub fn solve(
        &mut self,
        p_diag: &[f64],
        q: &[f64],
        rows: &ConeRows,
    ) -> Result<SubSolution, SubproblemError> {
        assert_eq!(p_diag.len(), self.n);
        assert_eq!(q.len(), self.n);
        let fresh = self.pattern.is_none();
        if fresh {
            self.pattern = Some(build_pattern(rows, self.n));
        }
        let pat = self.pattern.as_mut().expect("pattern built above");
        if !rows.same_groups(&pat.groups) || pat.n_rows != rows.n_rows() {
            return Err(SubproblemError::StructureChanged("cone layout"));
        }
        // Refill A's values and b.
        let mut b = Vec::with_capacity(pat.n_rows);
        pat.a.nzval.iter_mut().for_each(|v| *v = 0.0);
        let mut t = 0usize;
        for (r, (terms, c)) in rows.ordered().enumerate() {
            for (col, v) in terms {
                if pat.keys.get(t) != Some(&(r as u32, *col as u32)) {
                    return Err(SubproblemError::StructureChanged("row terms"));
                }
                pat.a.nzval[pat.slots[t]] -= v;
                t += 1;
            }
            b.push(c);
        }
        if t != pat.keys.len() {
            return Err(SubproblemError::StructureChanged("term count"));
        }
        self.p.nzval.copy_from_slice(p_diag);
        let solver = match (&mut self.solver, fresh) {
            (Some(s), false) => {
                s.update_P(&self.p.nzval)
                    .and_then(|_| s.update_q(&q.to_vec()))
                    .and_then(|_| s.update_A(&pat.a.nzval))
                    .and_then(|_| s.update_b(&b))
                    .map_err(|e| SubproblemError::Setup(e.to_string()))?;
                s
            }
            _ => {
                let s = DefaultSolver::new(
                    &self.p,
                    q,
                    &pat.a,
                    &b,
                    &rows.cones(),
                    self.settings.clone(),
                )
                .map_err(|e| SubproblemError::Setup(format!("{e:?}")))?;
                self.solver = Some(s);
                self.solver.as_mut().expect("just set")
            }
        };
        solver.solve();
        self.last_iterations = solver.solution.iterations;
        let status = solver.solution.status;
        let ok = matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved);
        if !ok {
            return Err(SubproblemError::Status(format!("{status:?}")));
        }
        let z = solver.solution.x.clone();
        let y = solver.solution.z.clone();
        if z.iter().any(|v| !v.is_finite()) {
            return Err(SubproblemError::Status("non-finite solution".into()));
        }
        Ok(SubSolution {
            objective: solver.solution.obj_val,
            z,
            y,
            status: format!("{status:?}"),
            iterations: solver.solution.iterations,
        })
    }
}
