"""nwnlib — Nets-within-Nets multi-robot missions and spurious-behaviour detection.

The system of Salanova et al., "High-Level Multi-Robot Trajectory Planning And Spurious Behavior
Detection" (arXiv 2510.17261): environments and missions modelled as Nets-within-Nets, trajectory
generation with exact ground truth, low-level timing from a physics simulator, and a Transformer
detector. Submodules are imported on demand so that ``import nwnlib`` stays light.
"""

__version__ = "0.1.0"
