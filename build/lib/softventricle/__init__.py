"""softventricle: simulate soft robotic heart ventricles driven by contractile actuators.

One distribution, one top-level package. The repository's folders are its subpackages:
``softventricle.models`` (physics: parameters, the reduced-order AWK3, the MuJoCo model),
``softventricle.envs`` (Gymnasium environments and rendering), ``softventricle.controllers``
(cycle controllers) and ``softventricle.scripts`` (the ``ventricle`` command line).
"""

__version__ = "0.2.0"
