# SPDX-License-Identifier: GPL-3.0-or-later
"""DeFT-Net for Blender: foot-contact retiming, tempo lock and predicted-pose ghosts.

The package imports without Blender: ``deftnet_addon.core`` is pure numpy, and the Blender
layer (``preferences``, ``blender.*``) is imported only when the add-on is registered.
"""
import importlib

_MODULES = ("preferences", "blender.properties", "blender.ghosts", "blender.operators",
            "blender.panels")


def _modules():
    return [importlib.import_module(f"{__package__}.{name}") for name in _MODULES]


def register():
    for module in _modules():
        module.register()


def unregister():
    for module in reversed(_modules()):
        module.unregister()
