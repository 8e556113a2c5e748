"""Flying policies on held-out episodes: the runner (``runner.evaluate``, summaries,
initial states), the same policies through both back ends (``compare``) and several
policies on the same episodes, each summarised (``side_by_side``, what ``demo`` flies).
"""
