"""Tooling of coop_stewart: set-up, environment, launcher, recorder, analysis, benchmarks.

Everything here runs in the project's virtual environment except :mod:`coop_tools.workspace`,
which uses the standard library only so that it can create that environment.
"""
