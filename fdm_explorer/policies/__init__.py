"""What flies the UCAV: the guidance baselines (``baselines``) and trained SAC agents
loaded from their zips (``agents``).
"""
