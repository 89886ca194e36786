"""Run a validation scene (hydrostatic tank or dam break) with the DFSPH solver."""

from riverstudy.sph.cli import configure_scene as configure, run_scene as run  # noqa: F401
