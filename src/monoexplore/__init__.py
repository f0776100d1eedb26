"""monoexplore: monocular autonomous exploration with a low-cost quadrotor.

Layers, lowest first (enforced by import-linter contracts in ``pyproject.toml``):

* ``geometry``, ``messages``, ``config``, ``clock``, ``errors`` -- maths and types;
* ``slam``, ``fusion``, ``control``, ``explore`` -- the autonomy cores; they see sensor messages
  only and never import ``sim``, ``world`` or ``eval`` (no ground truth);
* ``drone`` -- the interface a simulated or real drone implements;
* ``world`` (room files, true floor plans), ``sim`` (rendering, flight dynamics, sensors),
  ``dataset`` (EuRoC/ASL recording), ``eval`` (metrics from ground truth);
* ``bench`` and ``cli`` -- thin harnesses at the top.
"""

__version__ = "0.1.0"
