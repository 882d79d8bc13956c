# The extension format needs the package next to blender_manifest.toml; the add-on lives in addon/.
from .addon import register, unregister  # noqa: F401
