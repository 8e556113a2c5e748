"""The tracking simulation, pure and batched, no files: the task (``task``: observation,
reward, termination), the metrics (``metrics``), the target models (``targets``) and the
engine of ``n`` concurrent episodes (``engine.TrackingSim``: dynamics + target + task).
"""
