"""``python -m warp_terrain``: the ``warp-terrain`` command line."""

from warp_terrain.cli import app

if __name__ == "__main__":  # pragma: no cover
    app(prog_name="warp-terrain")
