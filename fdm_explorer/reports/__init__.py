"""Tables, figures and plots drawn from evaluation results (``tables``, ``plots``, ``figures``)."""
