"""``tune``: the CUDA host pipeline's ``SLOTS``, ``MIN_PIECES`` and ``MAX_PIECE``
(:mod:`warp_terrain.transfer`) swept on :meth:`Evaluator.evaluate` from host arrays (#21).

For every (slots, min_pieces, max_piece) combination and fleet size, the module's constants
are set, the evaluator's pipeline is dropped (so the next call allocates the slots anew: that
first call is the warm-up) and the median of ``repeats`` synchronised calls is recorded in
vehicles/s, with the pieces the call was cut into. The module's values are restored after.
Also the main one-kernel launch on device arrays at several block sizes is in ``breakdown``.
"""

from __future__ import annotations


def defaults(device, quick: bool) -> dict:
    return {
        "scene": "proving_ground",
        "vehicles": [1_000_000] if quick else [1_000_000, 16_000_000],
        "slots": [2, 3, 4],
        "min_pieces": [2, 4, 8],
        "max_piece": [1 << 20, 1 << 22],
        "backend": ["auto"],
        "repeats": 3 if quick else 5,
    }


def run(ctx) -> None:
    import warp_terrain as wt
    from warp_terrain import bench, transfer

    from .suite import Skip

    if not ctx.device.is_cuda:
        raise Skip("the host pipeline runs on CUDA only (the CPU evaluates in shards)")
    p = ctx.params
    scene = wt.Scene.load(p["scene"])
    saved = transfer.SLOTS, transfer.MIN_PIECES, transfer.MAX_PIECE
    try:
        for backend, sc in ctx.scenes(scene):
            ev = wt.Evaluator(sc, device=ctx.device.alias)
            for n in p["vehicles"]:
                fleet = bench.random_fleet(sc, int(n))
                for slots in p["slots"]:
                    for pieces in p["min_pieces"]:
                        for max_piece in p["max_piece"]:
                            transfer.SLOTS, transfer.MIN_PIECES = int(slots), int(pieces)
                            transfer.MAX_PIECE = int(max_piece)
                            ev._pipeline = None  # slots made anew at the warm-up call

                            def call(ev=ev, fleet=fleet):
                                ev.evaluate(fleet, workers=None)

                            seconds = bench.timed(call, ctx.device, p["repeats"])
                            made = (ev.last_transfer or {}).get("pieces", 0)
                            ctx.record("evaluate(), host arrays, pipeline", n / seconds,
                                       "vehicles/s", vehicles=int(n), slots=int(slots),
                                       min_pieces=int(pieces), max_piece=int(max_piece),
                                       pieces=made, backend=backend)  # fmt: skip
            ev._pipeline = None
    finally:
        transfer.SLOTS, transfer.MIN_PIECES, transfer.MAX_PIECE = saved
