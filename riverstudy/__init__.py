"""riverstudy: can stored high-resolution river simulations be deformed to fit a new terrain?"""

__version__ = "0.1.0"
