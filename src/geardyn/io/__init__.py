"""Input and output: TOML configs (:mod:`~geardyn.io.config`), result files and the output
folder guard (:mod:`~geardyn.io.store`), solution records (:mod:`~geardyn.io.results`).

Nothing is imported here, so ``import geardyn.io.store`` does not pull in pydantic.
"""
