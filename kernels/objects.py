"""Objects in kernels (SPEC §12): the collision test of a vehicle's footprint rectangle.

Host: ``warp_terrain/objects/pack.py`` builds :class:`Objects` once per scene and device.
Every obstacle is cut at build time into convex pieces (counter-clockwise, <= 8 vertices);
every tree is a disc. One uniform grid lists, per cell, the shapes whose box overlaps it,
in ascending object (scene) order, each entry also as a 16-byte :class:`CellItem` (a circle
and the object), so :func:`first_collision` reads a few rows of cells as contiguous runs and
runs a piece's separating axes only past its circle (docs/notes.md "Objects speed"). The rule (SPEC §12, gap filled in docs/notes.md "Spec"): a vehicle collides
with an object when the *interior* of the object's footprint meets the vehicle's rectangle
shrunk by ``tol`` on every side, i.e. some point of the object lies inside the rectangle by
more than ``tol``. That is exact for any simple polygon through its convex pieces (the union
of the pieces' interiors meets a rectangle of positive area iff one of them does).
"""

import warp as wp

from .features import FeatureGrid
from .tables import FRONT_LEFT, FRONT_RIGHT, REAR_LEFT, REAR_RIGHT, Footprint, corner

wp.set_module_options({"enable_backward": False})

NO_OBJECT = wp.constant(-1)


@wp.struct
class CellItem:
    """One entry of the grid's cell lists, all :func:`first_collision` reads before a piece's
    vertices: a circle (``x``, ``z``) [m] of radius ``|r|`` [m] and the shape's object (scene
    index). ``r > 0``: a tree, the circle its stem disc itself (the exact test); ``r < 0``: a
    convex piece, the circle one around its vertices, padded past float32 rounding (a cheap
    reject: a piece whose circle misses the box misses it), its index in ``Objects.item_piece``."""

    x: float
    z: float
    r: float
    object: int


@wp.struct
class Objects:
    """A scene's objects as the kernels read them (host: ``objects.pack.pack``).

    Shapes are the obstacles' convex pieces ``0 .. P-1`` and the trees' discs ``P .. P+D-1``.

    Attributes:
        piece_start: int32 (P + 1,) starts of each piece's vertices in ``piece_xz``.
        piece_xz: vec2 (sum of piece sizes,) counter-clockwise vertices (x, z) [m], local.
        discs: vec3 (D,) tree discs (cx, cz, stem radius) [m], local.
        shape_object: int32 (P + D,) the object (scene index) each shape belongs to.
        object_kind: int32 (N,) ``ObjectKind`` of each object (0 obstacle, 1 tree).
        piece_count: P.
        grid: uniform grid whose ``items`` are shape indices, ascending object order per cell.
        cell_items: :class:`CellItem` (E,) of every ``grid.items`` entry, in the same order
            (a cell's scan reads one contiguous run).
        item_piece: int32 (E,) the piece of each ``grid.items`` entry (-1: a disc).
    """

    piece_start: wp.array(dtype=int)
    piece_xz: wp.array(dtype=wp.vec2)
    discs: wp.array(dtype=wp.vec3)
    shape_object: wp.array(dtype=int)
    object_kind: wp.array(dtype=int)
    piece_count: int
    grid: FeatureGrid
    cell_items: wp.array(dtype=CellItem)
    item_piece: wp.array(dtype=int)


@wp.struct
class Walls:
    """A scene's culverts' tunnel walls (SPEC §13: obstacles, §12, for a vehicle below the
    roof): one device record, which ``ground.Terrain.walls`` points at (host:
    ``device_scene``).

    Attributes:
        objects: device pointer to the walls' one :class:`Objects`.
        roofs: device pointer to each wall's roof height (float32, local [m]).
        first: the ``object`` number of wall 0 (the scene's object count: walls are
            numbered after the scene's objects).
    """

    objects: wp.uint64
    roofs: wp.uint64
    first: int


@wp.struct
class Box:
    """A vehicle's footprint rectangle shrunk by ``tol``: centre ``c`` [m], unit axes ``u``
    (forward) and ``v`` (right), half-extents ``hl`` along u and ``hw`` along v [m], >= 0."""

    c: wp.vec2
    u: wp.vec2
    v: wp.vec2
    hl: float
    hw: float


@wp.func
def shrunk_box(fp: Footprint, tol: float) -> Box:
    """The footprint's corners (SPEC §1 ids: 0 front-left, 1 front-right, 2 rear-left, 3
    rear-right) as a :class:`Box` shrunk by ``tol`` [m] on every side (not below a segment)."""
    p0 = corner(fp, FRONT_LEFT)
    p1 = corner(fp, FRONT_RIGHT)
    p2 = corner(fp, REAR_LEFT)
    p3 = corner(fp, REAR_RIGHT)
    along = p0 - p2  # rear-left -> front-left: forward, one length
    across = p1 - p0  # front-left -> front-right: right, one width
    length = wp.length(along)
    width = wp.length(across)
    b = Box()
    b.c = 0.25 * (p0 + p1 + p2 + p3)
    b.u = wp.vec2(1.0, 0.0)
    b.v = wp.vec2(0.0, 1.0)
    if length > 0.0:
        b.u = along / length
    if width > 0.0:
        b.v = across / width
    b.hl = wp.max(0.5 * length - tol, 0.0)
    b.hw = wp.max(0.5 * width - tol, 0.0)
    return b


@wp.func
def heading_box(c: wp.vec2, fwd: wp.vec2, length: float, width: float, tol: float) -> Box:
    """:func:`shrunk_box` of a vehicle's footprint straight from its centre ``c`` [m], unit
    forward ``fwd`` = (cos ψ, sin ψ) and sizes [m] (``vehicle_corners``' rectangle: right =
    (-sin ψ, cos ψ)), without the corners; equal to it up to float32 rounding."""
    b = Box()
    b.c = c
    b.u = fwd
    b.v = wp.vec2(-fwd[1], fwd[0])
    b.hl = wp.max(0.5 * length - tol, 0.0)
    b.hw = wp.max(0.5 * width - tol, 0.0)
    return b


@wp.func
def piece_meets(objects: Objects, k: int, b: Box) -> bool:
    """Does the interior of convex piece ``k`` meet the closed box ``b``? Separating axes:
    the box's two axes, then each piece edge's outward normal (the piece is counter-clockwise,
    so its own extent along that normal ends at the edge)."""
    start = objects.piece_start[k]
    end = objects.piece_start[k + 1]
    umin = float(1.0e30)
    umax = float(-1.0e30)
    vmin = float(1.0e30)
    vmax = float(-1.0e30)
    for i in range(start, end):
        p = objects.piece_xz[i] - b.c
        du = wp.dot(p, b.u)
        dv = wp.dot(p, b.v)
        umin = wp.min(umin, du)
        umax = wp.max(umax, du)
        vmin = wp.min(vmin, dv)
        vmax = wp.max(vmax, dv)
    if umin >= b.hl or umax <= -b.hl or vmin >= b.hw or vmax <= -b.hw:
        return False
    for i in range(start, end):
        j = i + 1
        if j == end:
            j = start
        a = objects.piece_xz[i]
        e = objects.piece_xz[j] - a
        n = wp.vec2(e[1], -e[0])  # outward for a counter-clockwise piece
        reach = b.hl * wp.abs(wp.dot(n, b.u)) + b.hw * wp.abs(wp.dot(n, b.v))
        if wp.dot(n, b.c - a) - reach >= 0.0 and wp.dot(n, n) > 0.0:
            return False
    return True


@wp.func
def disc_meets(disc: wp.vec3, b: Box) -> bool:
    """Does the open disc (cx, cz, r) meet the closed box ``b``? (centre-to-box distance < r)"""
    p = wp.vec2(disc[0], disc[1]) - b.c
    qu = wp.max(wp.abs(wp.dot(p, b.u)) - b.hl, 0.0)
    qv = wp.max(wp.abs(wp.dot(p, b.v)) - b.hw, 0.0)
    return qu * qu + qv * qv < disc[2] * disc[2]


@wp.func
def box_reach(b: Box, n: wp.vec2) -> float:
    """Half-extent of box ``b`` along the direction ``n`` (not normalised: scaled by |n|)."""
    return b.hl * wp.abs(wp.dot(n, b.u)) + b.hw * wp.abs(wp.dot(n, b.v))


@wp.func
def box_meets_box(a: Box, b: Box) -> bool:
    """Does the closed box ``a`` meet the interior of box ``b``? Separating axes: the four
    box axes; touching along one (distance = sum of the reaches) separates."""
    d = b.c - a.c
    if wp.abs(wp.dot(d, a.u)) >= a.hl + box_reach(b, a.u):
        return False
    if wp.abs(wp.dot(d, a.v)) >= a.hw + box_reach(b, a.v):
        return False
    if wp.abs(wp.dot(d, b.u)) >= b.hl + box_reach(a, b.u):
        return False
    if wp.abs(wp.dot(d, b.v)) >= b.hw + box_reach(a, b.v):
        return False
    return True


@wp.func
def boxes_overlap(a: Box, a_in: Box, b: Box, b_in: Box) -> bool:
    """SPEC §12 between two vehicles (each an object to the other) with footprint boxes
    ``a`` and ``b`` and the same shrunk by ``tol`` (``a_in``, ``b_in``): some point of either
    rectangle lies inside the other by more than ``tol``, i.e. either one shrunk by ``tol``
    meets the other's interior (the objects' rule, made symmetric)."""
    return box_meets_box(a_in, b) or box_meets_box(b_in, a)


#: Larger than any object index: "none found yet" in :func:`first_collision`'s scan.
NO_BEST = wp.constant(2147483647)


@wp.func(inline=False)
def collision_at(objects_ptr: wp.uint64, b: Box, override_diameter: float, first: int) -> int:
    """:func:`first_collision_in_box` of the one :class:`Objects` at device pointer
    ``objects_ptr`` (``Terrain.objects`` or ``Walls.objects``; 0: none, -1). Kept out of line
    (CUDA ``__noinline__``) with a pointer and the box as arguments: the evaluate kernels call
    it for the objects and for the tunnel walls, and each inlined copy, with its ``Objects``
    header loaded into the caller, cost ptxas registers and stack (sm_90; docs/notes.md
    "Registers")."""
    if objects_ptr == wp.uint64(0):
        return NO_OBJECT
    objects = wp.array(ptr=objects_ptr, shape=(1,), dtype=Objects)[0]
    return first_collision_in_box(objects, b, override_diameter, first)


@wp.func
def first_collision(objects: Objects, fp: Footprint, override_diameter: float, tol: float) -> int:
    """SPEC §12: the first object (scene order) the footprint ``fp`` collides with, or -1.

    Collides: the object's footprint interior meets the rectangle shrunk by ``tol`` [m]; trees
    of stem diameter <= ``override_diameter`` [m] never collide. The cells that the shrunk
    rectangle's bounding box covers are visited a row at a time (a row's cells are one
    contiguous run of :class:`CellItem`); an entry of an object not below the best so far is
    skipped, the others go through their circle (a tree's exact test, a piece's reject) and a
    piece that passes through the separating axes. The lowest colliding object wins.
    """
    return first_collision_in_box(objects, shrunk_box(fp, tol), override_diameter, 1)


@wp.func
def first_collision_in_box(objects: Objects, b: Box, override_diameter: float, first: int) -> int:
    """:func:`first_collision` of the footprint already shrunk by ``tol`` into box ``b``;
    ``first`` 0: any colliding object instead of the first, the scan ending at the first hit
    (for a caller that needs only the status: ``TableOptions.first_object``)."""
    g = objects.grid
    if objects.shape_object.shape[0] == 0:
        return NO_OBJECT
    ex = b.hl * wp.abs(b.u[0]) + b.hw * wp.abs(b.v[0])
    ez = b.hl * wp.abs(b.u[1]) + b.hw * wp.abs(b.v[1])
    fx0 = (b.c[0] - ex - g.x0) * g.inv_cell
    fx1 = (b.c[0] + ex - g.x0) * g.inv_cell
    fz0 = (b.c[1] - ez - g.z0) * g.inv_cell
    fz1 = (b.c[1] + ez - g.z0) * g.inv_cell
    # off the grid, or NaN (no comparison holds): nothing to meet
    if not (fx1 >= 0.0 and fz1 >= 0.0 and fx0 < float(g.nx) and fz0 < float(g.nz)):
        return NO_OBJECT
    ix0 = int(wp.floor(wp.max(fx0, 0.0)))
    iz0 = int(wp.floor(wp.max(fz0, 0.0)))
    ix1 = int(wp.floor(wp.min(fx1, float(g.nx - 1))))  # clamped before int(): no overflow
    iz1 = int(wp.floor(wp.min(fz1, float(g.nz - 1))))
    best = int(NO_BEST)
    row = iz0 * g.nx
    row_end = iz1 * g.nx
    while row <= row_end:
        j = g.offsets[row + ix0]
        j_end = g.offsets[row + ix1 + 1]
        row += g.nx
        while j < j_end:
            it = objects.cell_items[j]
            j += 1
            if it.object < best:
                if disc_meets(wp.vec3(it.x, it.z, wp.abs(it.r)), b):
                    hit = bool(False)
                    if it.r > 0.0:  # a tree: its disc met, unless pushed over
                        hit = not (2.0 * it.r <= override_diameter)
                    else:
                        hit = piece_meets(objects, objects.item_piece[j - 1], b)
                    if hit:
                        if first == 0:
                            return it.object
                        best = it.object
    if best == NO_BEST:
        return NO_OBJECT
    return best
