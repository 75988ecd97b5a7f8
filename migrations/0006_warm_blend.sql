-- A ray task starts where it leaves the hull: its warm start is the blend
-- of the crossed facet's certificates, stored here as a JSON array of
-- [point id, weight] pairs. Null when the task starts from the one
-- certificate of warm_point.
ALTER TABLE tasks ADD COLUMN warm_blend TEXT;
