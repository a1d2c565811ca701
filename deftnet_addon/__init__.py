# SPDX-License-Identifier: GPL-3.0-or-later
"""DeFT-Net for Blender: foot-contact retiming, tempo lock and predicted-pose ghosts."""
from . import preferences
from .blender import ghosts, operators, panels, properties

_modules = (preferences, properties, ghosts, operators, panels)


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()
