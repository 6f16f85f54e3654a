"""The commands of ``train.py`` (and the ``ctrlgym`` console script), one module
each; :mod:`ctrlgym.baselines.cli` parses the command line and dispatches."""
