"""ballmill: restitution.

Drop tests -> impacts (``restitution``), e_n(v) laws (``models``) and curve
files (``curves``) that the simulator reads.
"""

from restitution.impacts import restitution as restitution_from_tracks

__all__ = ["restitution_from_tracks"]
