"""The assembly layer: the one place a validated configuration becomes the blocks of a test.

* :mod:`marths.assembly.builtins`: marths' own blocks registered in :mod:`marths.registry` exactly like a plug-in (a
  factory plus its declared keys); :func:`~marths.assembly.builtins.ensure_registered` registers them, then the
  plug-ins' entry points, once;
* :mod:`marths.assembly.structures`: the ``[structure]`` section -> reference model, partition, integrator and the
  numerical substructure (one factory per registered substructure);
* :mod:`marths.assembly.build`: :func:`~marths.assembly.build.build` (= ``marths.build``) turns a configuration into
  a :class:`~marths.assembly.build.Blocks` value through the registry.

This package imports the blocks' packages and the registry, never the procedures, the report or the command line
(import-linter's contracts in pyproject.toml).
"""
