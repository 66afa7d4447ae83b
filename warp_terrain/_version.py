"""The package version: defined here, at the bottom of the import graph, so that modules below
the package face (provenance, checkpoints, ``--version``) never import ``warp_terrain`` itself;
``pyproject.toml`` reads it too."""

__version__ = "0.1.0"
