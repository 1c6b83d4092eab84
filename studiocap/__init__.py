"""studiocap: the application (command line, pipeline over a take, simulated studio, demo, report)."""
__version__ = "0.1.0"
