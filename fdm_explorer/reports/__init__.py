"""Tables, figures and plots drawn from evaluation results (``plots``, ``figures``).
"""
