"""Analyses of robots and runs that combine several layers below.

- :mod:`.gap` -- one step of ``sigma`` beside ``exact``: why the paper's law is conservative;
- :mod:`.model_check` -- everything ``qpguide check-model`` prints about a model file.
"""
