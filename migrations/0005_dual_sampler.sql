-- A ray result's supporting normal (unit vector, from the multipliers of
-- its point constraint), which the dual sampler records as a plane through
-- the result's point. Null for other tasks and for results without one.
ALTER TABLE tasks ADD COLUMN normal_x REAL;
ALTER TABLE tasks ADD COLUMN normal_y REAL;
ALTER TABLE tasks ADD COLUMN normal_z REAL;

-- A job's early stop: done once the sampler's gap is at or below this.
ALTER TABLE jobs ADD COLUMN target_gap REAL;
