"""Scene-specific measurements (observers for `warpvdw.runner.run_scene`)."""


def observers_for(scene: str, params) -> list:
    """The observers a scene's standard measurements need (none yet for any scene)."""
    return []
