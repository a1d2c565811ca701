"""Pure numpy core of DeFT-Net: nothing in this package imports ``bpy``."""
