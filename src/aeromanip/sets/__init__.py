"""Set computations for the tube LPV-MPC: zonotopes, H-polytopes, the disturbance box
W(i|k) of eq. (34), reachable tubes (35), constraint tightening (36) and the terminal set.

Pure numpy/scipy; the only LPs are HiGHS calls made offline (terminal set, redundancy) or in tests.
"""

from aeromanip.sets.disturbance import EntryMap, abs_bound, disturbance_box, disturbance_zonotope
from aeromanip.sets.invariant import cache_key, cached, maximal_rpi
from aeromanip.sets.polytope import EmptySetError, HPolytope, NotConvergedError, SetError, inner_box
from aeromanip.sets.tightening import reachable_tube, tighten_box, tighten_inputs, tube_size
from aeromanip.sets.zonotope import Zonotope, ZonotopeHull

__all__ = [
    "Zonotope",
    "ZonotopeHull",
    "HPolytope",
    "SetError",
    "EmptySetError",
    "NotConvergedError",
    "inner_box",
    "EntryMap",
    "abs_bound",
    "disturbance_box",
    "disturbance_zonotope",
    "reachable_tube",
    "tube_size",
    "tighten_box",
    "tighten_inputs",
    "maximal_rpi",
    "cached",
    "cache_key",
]
