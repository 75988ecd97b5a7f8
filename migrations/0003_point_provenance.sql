-- Provenance of each accepted point: who solved it, with which build, on
-- which attempt, how the solve went and what the re-integration of its
-- certificate measured. NULL in rows written before this migration.
ALTER TABLE points ADD COLUMN worker_id TEXT;
ALTER TABLE points ADD COLUMN build TEXT;
ALTER TABLE points ADD COLUMN attempt INTEGER;
ALTER TABLE points ADD COLUMN scp_iterations INTEGER;
ALTER TABLE points ADD COLUMN solve_s REAL;
ALTER TABLE points ADD COLUMN landing_miss_m REAL;
ALTER TABLE points ADD COLUMN worst_path TEXT;
ALTER TABLE points ADD COLUMN worst_path_relative REAL;
