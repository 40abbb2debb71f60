"""plants"""

# Rig files register their reader with the presets (heli_mj.plants.rigfile): presets stay
# a leaf, and --rig FILE works wherever a preset is looked up.
from heli_mj.plants import rigfile as _rigfile  # noqa: F401, E402
