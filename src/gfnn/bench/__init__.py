"""Benchmarks: reproductions of the thesis's evaluations.

* :mod:`gfnn.bench.synthetic` - the synthetic 2-D regression problems of thesis §3.3
  (Rosenbrock, Ackley, Ackley small region, revised Ackley; Tables 3-1, 3-2, 3-3) and the
  public ``run_problem`` API for any 2-D function.
* :mod:`gfnn.bench.timing` - interleaved timing of callables against each other (the
  benchmarks' and Table 4-1's).
* :mod:`gfnn.bench.cli` - ``gfnn bench ...`` commands.
"""
