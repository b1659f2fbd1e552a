"""The geometry's cached numba kernels, named once.

Names are ``"module:kernel"`` (what :func:`mctp.support.kernel_loading.load_now` loads);
the module lists derive from them.
"""

from __future__ import annotations

from mctp.support.kernel_loading import kernel_modules

#: The kernels that building a leg calls from Python (cached ones are loaded on a
#: background thread as :meth:`mctp.geometry.legs.flight_data.FlightData.compute` starts).
LEG_KERNELS = tuple(f"mctp.geometry.{name}" for name in (
    "routes.route_refine:walk_back", "routes.route_refine:walk_forward",
    "routes.route_refine:polyline_time", "routes.route_refine:relevel",
    "routes.route_refine:edges_meeting", "routes.route_refine:refine",
    "flight.smoothing:_clean_route", "flight.smoothing:_smooth_in_grid",
    "flight.kinematics:_solve_profile", "flight.trajectory:_sample_in_time"))

#: Modules whose kernels the geometry commands use: the clearance's and the network's,
#: then the legs'.
KERNEL_MODULES = ("mctp.geometry.prism_clearance", "mctp.geometry.network.network_kernels",
                  *kernel_modules(LEG_KERNELS))
