-- The order of a job's events, so that a restarted server replays its
-- reachability state exactly: how many results the job had finished when a
-- task was planned, and each result's place in the job's order of results.
-- NULL in rows written before this migration (replayed the old way).
ALTER TABLE tasks ADD COLUMN planned_after INTEGER;
ALTER TABLE tasks ADD COLUMN finish_seq INTEGER;
