"""Scheduling compute: a request's cost estimated and limited at the door, inline or in the bounded compute pool,
large IK batches shared with worker processes, and the worker-process pool."""
