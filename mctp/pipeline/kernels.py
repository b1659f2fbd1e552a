"""The hold loop's cached numba kernels, named once (``"module:kernel"``): those of the
holding problem's exact conflicts (:mod:`mctp.geometry.conflicts.exact`)."""

from __future__ import annotations

#: The hold loop's cached kernels.
LOOP_KERNELS = ("mctp.geometry.conflicts.exact:_candidate_segment_pairs",
                "mctp.geometry.conflicts.exact:_merge_sorted")
