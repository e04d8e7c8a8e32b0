# Toy1D, the report's main environment: goals in (0, 25] for training and test, mirrored goals
# for OOD. The library's defaults are this env's measured recipe (docs/findings.md), so the
# preset names the env alone.
env:
  name: toy1d
