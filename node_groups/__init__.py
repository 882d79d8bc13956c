"""Node trees the add-on ships, built by Python code; ``library.py`` writes them to an asset library."""
from pathlib import Path

LIBRARY = Path(__file__).resolve().parent / "multigenre_clouds.blend"
