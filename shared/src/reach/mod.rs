//! Geometry of the reachable set of ignition points (spec section 5): the
//! convex hull of the certified points and the choice of the next expansion
//! subproblem. Solving the subproblems is not done here.

pub mod engine;
pub mod execute;
pub mod hull;
pub mod report;
pub mod sampler;
pub mod state;
pub mod synthetic;
