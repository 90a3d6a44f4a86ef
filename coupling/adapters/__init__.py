"""Adapters that present the real solvers as coupling participants.

- :class:`SPHParticipant`: a :class:`sphfsi.Simulation` with one driven wall set.
- :class:`SolidParticipant`: a :class:`structures.Solid` seen at the nodes of a
  :class:`structures.PointEvaluator`.
"""

from coupling.adapters.solid import SolidParticipant
from coupling.adapters.sph import SPHParticipant

__all__ = ["SPHParticipant", "SolidParticipant"]
