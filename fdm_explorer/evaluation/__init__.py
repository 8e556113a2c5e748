"""Flying policies on held-out episodes: the runner (``runner.evaluate``, summaries,
initial states) and the same policies through both back ends (``compare``).
"""
