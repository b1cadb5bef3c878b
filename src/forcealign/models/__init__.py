"""Robot and part models shipped with forcealign, loaded through a Drake package map.

Nothing here downloads: Drake's ``package://drake_models`` files are fetched at run
time, so the iiwa 7 is our own SDF. The hex head and socket are generated from
:class:`forcealign.scenario.FastenerConfig` because their sizes are config fields.
"""

from pathlib import Path

PACKAGE_NAME = "forcealign_models"
PACKAGE_DIR = Path(__file__).parent
IIWA7_URL = f"package://{PACKAGE_NAME}/iiwa7/iiwa7.sdf"


def register(package_map) -> None:
    """Add our models folder to a ``pydrake.multibody.parsing.PackageMap``."""
    if not package_map.Contains(PACKAGE_NAME):
        package_map.Add(PACKAGE_NAME, str(PACKAGE_DIR))
