"""Benchmarks of roloma's parts (run them with ``roloma bench``).

* :mod:`roloma.benchmarks.blocks`: the building blocks evaluated at every knot of the NLPs --
  the inverse dynamics and its Jacobian -- in CasADi's virtual machine, compiled to C, and
  Pinocchio's equivalents for scale.
"""
